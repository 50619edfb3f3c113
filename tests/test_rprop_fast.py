"""RProp's batch path and early stopping, against known answers: the blocked batch products give a simple
per-sample loop's error and gradient, early stopping stops where the held-out error rises and keeps the
best epoch's weights, the same seed gives the same network, and BLAS runs the threads it was given."""
import numpy as np
import pytest
from threadpoolctl import threadpool_info

from eyehand_common.io import save_npz
from eyehand_common.seeds import generator
from eyehand_foveation import rprop
from eyehand_foveation.rprop import RpropMLP, _Batch


def _per_sample_reference(theta, X, Y, n_hidden):
    """0.5 * mean((net(X) - Y)**2) and its gradient, one sample at a time."""
    W1, b1, W2, b2 = RpropMLP._unpack(theta, X.shape[1], n_hidden, Y.shape[1])
    gW1, gb1, gW2, gb2 = (np.zeros(a.shape) for a in (W1, b1, W2, b2))
    err = 0.0
    for x, t in zip(X, Y):
        h = np.tanh(x @ W1 + b1)
        r = h @ W2 + b2 - t
        err += r @ r
        gW2 += np.outer(h, r)
        gb2 += r
        dh = (W2 @ r) * (1.0 - h * h)
        gW1 += np.outer(x, dh)
        gb1 += dh
    m = Y.size
    return 0.5 * err / m, np.concatenate([gW1.ravel(), gb1, gW2.ravel(), gb2]) / m


def _problem(n, n_in=6, n_out=3, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n_in))
    Y = np.stack([np.sin(X[:, 0]) + X[:, 1] * X[:, 2], np.tanh(X[:, 3] - X[:, 4]), X[:, 5] ** 2][:n_out], axis=1)
    return X, Y + 0.1 * rng.normal(size=Y.shape)


@pytest.mark.parametrize('chunk', [rprop._CHUNK, 64, 7])
def test_the_batch_gradient_is_the_per_sample_gradient(chunk):
    X, Y = _problem(301)          # 301: the last block is a partial one for every chunk size
    theta = RpropMLP(n_hidden=9)._init_theta(6, 3, np.random.default_rng(3))
    theta[-3:] = [0.2, -0.1, 0.3]   # non-zero output biases
    err_ref, grad_ref = _per_sample_reference(theta, X, Y, 9)
    err, grad = _Batch(X, Y, 9, np.float64, chunk=chunk).error_and_gradient(theta)
    assert abs(err - err_ref) < 1e-10
    np.testing.assert_allclose(grad, grad_ref, rtol=0, atol=1e-10)
    assert np.abs(grad_ref).max() > 1e-2      # not a vacuous comparison
    assert abs(_Batch(X, Y, 9, np.float64, chunk=chunk).error(theta) - err_ref) < 1e-10
    # the public static method, and float32 (the training precision) to its own precision
    np.testing.assert_allclose(RpropMLP.error_and_gradient(theta, X, Y, 9)[1], grad_ref, rtol=0, atol=1e-10)
    err32, grad32 = RpropMLP.error_and_gradient(theta, X.astype(np.float32), Y.astype(np.float32), 9)
    assert abs(err32 - err_ref) < 1e-5 * err_ref
    np.testing.assert_allclose(grad32, grad_ref, rtol=0, atol=1e-5)


def _overfitting_problem():
    """60 samples of pure noise for 30 hidden units: the training error falls, the held-out error rises."""
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (60, 2))
    return X, rng.normal(size=(60, 1))


def test_early_stopping_stops_when_the_held_out_error_rises_and_keeps_the_best_weights():
    X, Y = _overfitting_problem()
    kw = dict(n_hidden=30, epochs=5000, early_stopping=True, validation_fraction=0.25, tol=0.0, dtype='float64')
    net = RpropMLP(n_iter_no_change=100, random_state=generator(1, 'init'), **kw).fit(X, Y)
    v = net.validation_error_history_
    assert net.stopped_early_ and net.n_epochs_ < 5000
    assert net.n_validation_samples_ == 15 and net.n_train_samples_ == 45
    assert net.best_epoch_ == int(np.argmin(v)) and net.n_epochs_ == net.best_epoch_ + 100
    assert v[-1] > v.min() and net.error_history_[-1] < net.error_history_[net.best_epoch_]   # over-fitting
    assert net.validation_error_ == pytest.approx(v.min(), abs=1e-12)
    # the weights kept are those after best_epoch_ epochs: a run of exactly that many epochs ends on them
    short = RpropMLP(n_iter_no_change=10**6, random_state=generator(1, 'init'),
                     **dict(kw, epochs=net.best_epoch_)).fit(X, Y)
    assert not short.stopped_early_ and short.n_epochs_ == net.best_epoch_
    for k in ('W1_', 'b1_', 'W2_', 'b2_'):
        np.testing.assert_array_equal(getattr(net, k), getattr(short, k))
    # tol: a fall smaller than tol is no progress, so a large tol stops sooner
    coarse = RpropMLP(n_iter_no_change=100, random_state=generator(1, 'init'), **dict(kw, tol=0.5)).fit(X, Y)
    assert coarse.n_epochs_ == 100 and coarse.stopped_early_


def test_without_early_stopping_every_epoch_runs_on_all_samples():
    X, Y = _problem(200)
    net = RpropMLP(n_hidden=5, epochs=40, random_state=0).fit(X, Y)
    assert net.n_epochs_ == 40 and not net.stopped_early_ and net.validation_error_ is None
    assert net.n_train_samples_ == 200 and net.n_validation_samples_ == 0 and len(net.validation_error_history_) == 0
    np.testing.assert_allclose(net.x_mean_, X.mean(axis=0))


def test_the_same_seed_gives_the_same_network_and_split():
    X, Y = _problem(1500)
    kw = dict(n_hidden=8, epochs=300, early_stopping=True, n_iter_no_change=20, tol=1e-3)
    a = RpropMLP(random_state=generator(4, 'init'), **kw).fit(X, Y)
    b = RpropMLP(random_state=generator(4, 'init'), **kw).fit(X, Y)
    c = RpropMLP(random_state=generator(5, 'init'), **kw).fit(X, Y)
    assert a.n_epochs_ == b.n_epochs_ and a.best_epoch_ == b.best_epoch_
    np.testing.assert_array_equal(a.validation_error_history_, b.validation_error_history_)
    for k in ('W1_', 'b1_', 'W2_', 'b2_', 'x_mean_', 'y_scale_'):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert not np.array_equal(a.x_mean_, c.x_mean_)      # another seed holds out other samples


@pytest.mark.parametrize('threads', [1, 2])
def test_blas_runs_the_threads_it_was_given_during_fit(monkeypatch, threads):
    seen = []
    original = _Batch.error_and_gradient

    def spy(self, theta):
        seen.append({i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'})
        return original(self, theta)
    monkeypatch.setattr(_Batch, 'error_and_gradient', spy)
    before = [i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas']
    X, Y = _problem(100)
    RpropMLP(n_hidden=4, epochs=3, blas_threads=threads, random_state=0).fit(X, Y)
    # every BLAS library in the process at most ``threads`` (a bundled single-threaded one, as OpenCV's, stays
    # at 1), and at least one (numpy's) at ``threads``
    assert seen and all(max(s) == threads for s in seen), seen
    assert [i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'] == before   # restored


def test_bad_early_stopping_parameters_are_rejected():
    X, Y = _problem(50)
    for bad, match in ((dict(validation_fraction=1.0), 'validation_fraction'),
                       (dict(n_iter_no_change=0), 'n_iter_no_change'), (dict(tol=-1.0), 'tol')):
        with pytest.raises(ValueError, match=match):
            RpropMLP(n_hidden=3, epochs=5, early_stopping=True, **bad).fit(X, Y)
    with pytest.raises(ValueError, match='blas_threads'):
        RpropMLP(n_hidden=3, epochs=5, blas_threads=0).fit(X, Y)
    with pytest.raises(ValueError, match='dtype'):
        RpropMLP(n_hidden=3, epochs=5, dtype='float16').fit(X, Y)


def test_the_controller_reports_its_early_stop_and_a_file_from_before_still_loads(tmp_path):
    from eyehand_experiments.foveation_training import closing_line
    from eyehand_foveation.controller import KIND, VERSION, FoveationController
    from eyehand_foveation.vergence import SoftwareVergence
    sv = SoftwareVergence((320, 240), 277.0, 160.0, 120.0, (256, 192))
    X, Y = _problem(2000)
    model = FoveationController(sv, n_hidden=6, epochs=400, early_stopping=True, n_iter_no_change=15, tol=1e-3,
                                random_state=generator(0, 'init')).fit(X, Y)
    info = model.info_
    assert info['stopped_early'] and info['epochs'] < 400 and info['validation_samples'] == 200
    line = closing_line(info)
    assert line.startswith(f"foveation controller: held-out error {info['validation_error']:.4f} after")
    assert f'after {info["epochs"]:,} epochs (early stop, best epoch {info["best_epoch"]:,})' in line
    again = FoveationController.load(model.save(tmp_path / 'new.npz'))
    assert again.info_['stopped_early'] and again.info_['best_epoch'] == info['best_epoch']
    # a file written before early stopping existed: no validation_* / best_epoch / stopped_early info
    arrays = {k: v for k, v in model.to_arrays().items()
              if k not in ('info_validation_error', 'info_validation_samples', 'info_best_epoch', 'info_stopped_early')}
    old = FoveationController.load(save_npz(tmp_path / 'old.npz', KIND, VERSION, **arrays))
    np.testing.assert_array_equal(old.predict(X[:5]), model.predict(X[:5]))
    assert 'training error' in closing_line({**old.info_, 'training_time_s': 1.0})
    plain = FoveationController(sv, n_hidden=4, epochs=5, random_state=0).fit(X[:100], Y[:100])
    assert np.isnan(plain.info_['validation_error']) and not plain.info_['stopped_early']
    assert '(no early stopping)' in closing_line(plain.info_)
