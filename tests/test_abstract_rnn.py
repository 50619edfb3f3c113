import numpy as np
import pytest
from scipy.optimize import minimize
from sklearn.exceptions import NotFittedError

from eyehand_grasp.abstract_rnn import AbstractRNN
from eyehand_grasp.baselines import GaussianMixtureRegression, LookUpTable, MLPBaseline


def _two_branches(rng, n=1500, noise=0.01):
    """Input u; output v on one of two branches +-(0.5 + u); a third coordinate w = 0.3 u^2."""
    u = rng.uniform(0, 1, n)
    branch = rng.choice([-1.0, 1.0], n)
    v = branch * (0.5 + u) + rng.normal(0, noise, n)
    w = 0.3 * u ** 2 + rng.normal(0, noise, n)
    return np.c_[u, v, w]


def test_closed_form_minimum_matches_numerical_minimum_on_the_constraint_plane():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 5)) @ rng.normal(size=(5, 5))
    rnn = AbstractRNN([0, 3], n_units=6, n_principal=2, ng_steps_per_sample=2, em_max_iter=10,
                      random_state=1).fit(X)
    query = X[:3, [0, 3]] + 0.3
    energies = rnn.unit_distances(query)
    C = rnn.mixture_.covariances()
    for i, p in enumerate(query):
        for j in range(6):
            P = np.linalg.inv(C[j])

            def energy(free):
                z = np.empty(5)
                z[[0, 3]], z[[1, 2, 4]] = p, free
                x = z - rnn.means_[j]
                return x @ P @ x + np.linalg.slogdet(C[j])[1]
            best = minimize(energy, rnn.means_[j, [1, 2, 4]], method='BFGS', options={'gtol': 1e-10})
            assert np.isclose(energies[i, j], best.fun, rtol=1e-6, atol=1e-6)
    out, dist, win = rnn.recall(query)
    assert np.array_equal(win, energies.argmin(1))
    assert np.allclose(dist, energies.min(1))


def test_recall_lands_on_one_branch_where_conditional_means_average():
    rng = np.random.default_rng(1)
    X = _two_branches(rng)
    query = np.linspace(0.05, 0.95, 40)[:, None]
    branch = 0.5 + query[:, 0]
    rnn = AbstractRNN([0], n_units=20, n_principal=1, random_state=0).fit(X)
    out, dist, win = rnn.recall(query)
    rnn_miss = np.abs(np.abs(out[:, 0]) - branch)         # distance to the nearest branch
    gmr = GaussianMixtureRegression([0], n_components=20, random_state=0).fit(X).predict(query)
    mlp = MLPBaseline([0], random_state=0).fit(X).predict(query)
    gmr_miss = np.abs(np.abs(gmr[:, 0]) - branch)
    mlp_miss = np.abs(np.abs(mlp[:, 0]) - branch)
    print(f'distance to nearest branch: rnn {rnn_miss.mean():.3f}, gmr {gmr_miss.mean():.3f}, mlp {mlp_miss.mean():.3f}')
    assert rnn_miss.max() < 0.05
    # the averages sit between the branches (near v = 0), far from both
    assert gmr_miss.mean() > 0.4 and np.abs(gmr[:, 0]).mean() < 0.3
    assert mlp_miss.mean() > 0.4 and np.abs(mlp[:, 0]).mean() < 0.3
    # the third coordinate is the same on both branches and recalled well
    assert np.abs(out[:, 1] - 0.3 * query[:, 0] ** 2).max() < 0.05


def test_small_fit_beats_the_look_up_table():
    rng = np.random.default_rng(2)
    train, test = _two_branches(rng, n=300, noise=0.0), _two_branches(rng, n=200, noise=0.0)
    rnn = AbstractRNN([0], n_units=12, n_principal=1, random_state=0).fit(train)
    lut = LookUpTable([0]).fit(train)
    truth = 0.5 + test[:, 0]
    rnn_err = np.abs(np.abs(rnn.predict(test[:, :1])[:, 0]) - truth).mean()
    lut_err = np.abs(np.abs(lut.predict(test[:, :1])[:, 0]) - truth).mean()
    assert rnn_err < lut_err


def test_batch_equals_single_queries_and_save_load_round_trip():
    rng = np.random.default_rng(3)
    X = _two_branches(rng, n=400)
    rnn = AbstractRNN([0], n_units=8, n_principal=1, random_state=0).fit(X)
    q = rng.uniform(0, 1, (30, 1))
    out, dist, win = rnn.recall(q, chunk=7)
    one = [rnn.recall(x) for x in q]
    assert np.allclose(out, np.vstack([o[0] for o in one]))
    assert np.array_equal(win, np.concatenate([o[2] for o in one]))
    again = AbstractRNN.from_arrays(rnn.to_arrays())
    out2, dist2, win2 = again.recall(q)
    assert np.allclose(out, out2) and np.allclose(dist, dist2) and np.array_equal(win, win2)


def test_same_seed_same_model():
    X = _two_branches(np.random.default_rng(4), n=300)
    a = AbstractRNN([0], n_units=6, n_principal=1, random_state=3).fit(X)
    b = AbstractRNN([0], n_units=6, n_principal=1, random_state=3).fit(X)
    assert np.array_equal(a.means_, b.means_)


def test_an_excluded_unit_does_not_win_and_the_next_best_does():
    X = _two_branches(np.random.default_rng(6), n=300)
    rnn = AbstractRNN([0], n_units=6, n_principal=1, random_state=0).fit(X)
    q = X[:5, :1]
    energies = rnn.unit_distances(q)
    _, d0, w0 = rnn.recall(q)
    _, d1, w1 = rnn.recall(q, exclude=[int(w0[0])])
    order = np.argsort(energies[0])
    assert w0[0] == order[0] and w1[0] == order[1] and d1[0] == pytest.approx(energies[0, order[1]])
    _, _, w2 = rnn.recall(q, exclude=order[:2])
    assert w2[0] == order[2] and not np.isin(w1, [w0[0]])[0]
    with pytest.raises(ValueError, match='exclude must leave some'):
        rnn.recall(q, exclude=range(6))


def test_errors():
    with pytest.raises(NotFittedError):
        AbstractRNN([0]).recall(np.zeros((1, 1)))
    X = _two_branches(np.random.default_rng(5), n=100)
    rnn = AbstractRNN([0], n_units=4, n_principal=1, random_state=0).fit(X)
    with pytest.raises(ValueError, match='got 2 input features, expected 1'):
        rnn.recall(np.zeros((1, 2)))
    with pytest.raises(ValueError, match='input_columns'):
        AbstractRNN([5], n_units=4, n_principal=1).fit(X)
