import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from eyehand_common.io import ModelFileError, save_npz
from eyehand_foveation.rprop import RpropMLP


def _smooth_problem(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 3))
    Y = np.stack([np.sin(2 * X[:, 0]) + 0.5 * X[:, 1], X[:, 1] * X[:, 2]], axis=1)
    return X, Y


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 4))
    Y = rng.normal(size=(50, 2))
    net = RpropMLP(n_hidden=5)
    theta = net._init_theta(4, 2, rng)
    err, grad = RpropMLP.error_and_gradient(theta, X, Y, 5)
    eps = 1e-6
    numeric = np.empty_like(theta)
    for i in range(theta.size):
        d = np.zeros_like(theta)
        d[i] = eps
        numeric[i] = (RpropMLP.error_and_gradient(theta + d, X, Y, 5)[0]
                      - RpropMLP.error_and_gradient(theta - d, X, Y, 5)[0]) / (2 * eps)
    assert err > 0
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize('variant', ['irprop+', 'irprop-'])
def test_fits_a_known_smooth_function(variant):
    X, Y = _smooth_problem()
    net = RpropMLP(n_hidden=20, epochs=1500, variant=variant, random_state=0).fit(X, Y)
    Xt, Yt = _smooth_problem(500, seed=1)
    rmse = np.sqrt(np.mean((net.predict(Xt) - Yt) ** 2))
    # The targets have an RMS of about 0.6; a linear fit leaves about 0.25.
    assert rmse < 0.03, rmse
    assert net.error_history_[-1] < net.error_history_[0] / 100


def test_irprop_plus_error_decreases_monotonically_enough():
    X, Y = _smooth_problem(500)
    net = RpropMLP(n_hidden=10, epochs=300, random_state=3).fit(X, Y)
    h = net.error_history_
    # Backtracking undoes steps that raised the error, so any rise is undone next epoch.
    assert h[-1] < h[0]
    assert np.all(h[2:] <= np.maximum.accumulate(h)[:-2] + 1e-12)


def test_same_seed_same_weights_different_seed_different_weights():
    X, Y = _smooth_problem(300)
    a = RpropMLP(n_hidden=8, epochs=50, random_state=7).fit(X, Y)
    b = RpropMLP(n_hidden=8, epochs=50, random_state=7).fit(X, Y)
    c = RpropMLP(n_hidden=8, epochs=50, random_state=8).fit(X, Y)
    np.testing.assert_array_equal(a.W1_, b.W1_)
    np.testing.assert_array_equal(a.W2_, b.W2_)
    assert not np.allclose(a.W1_, c.W1_)


def test_scaling_is_learned_state_and_survives_save_load(tmp_path):
    X, Y = _smooth_problem(400)
    X = X * 100 + 5
    Y = Y * 0.01
    net = RpropMLP(n_hidden=8, epochs=200, random_state=0).fit(X, Y)
    np.testing.assert_allclose(net.x_mean_, X.mean(axis=0))
    path = net.save(tmp_path / 'net.npz')
    again = RpropMLP.load(path)
    np.testing.assert_array_equal(again.predict(X[:20]), net.predict(X[:20]))


def test_errors_unfitted_wrong_shape_and_foreign_file(tmp_path):
    with pytest.raises(NotFittedError):
        RpropMLP().predict(np.zeros((1, 6)))
    X, Y = _smooth_problem(100)
    net = RpropMLP(n_hidden=4, epochs=5, random_state=0).fit(X, Y)
    with pytest.raises(ValueError, match='got 4 features, expected 3'):
        net.predict(np.zeros((2, 4)))
    with pytest.raises(ValueError, match='variant'):
        RpropMLP(variant='quickprop').fit(X, Y)
    with pytest.raises(ValueError, match='NaN'):
        net.predict(np.full((1, 3), np.nan))
    foreign = save_npz(tmp_path / 'other.npz', 'neural_gas', 1, centres=np.zeros(3))
    with pytest.raises(ModelFileError, match='other.npz'):
        RpropMLP.load(foreign)
    damaged = tmp_path / 'damaged.npz'
    damaged.write_bytes(b'not a zip')
    with pytest.raises(ModelFileError, match='damaged.npz'):
        RpropMLP.load(damaged)
