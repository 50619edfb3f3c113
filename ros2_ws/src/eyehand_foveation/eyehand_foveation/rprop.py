"""Multi-layer perceptron (one tanh hidden layer, linear outputs) trained
full-batch with resilient propagation.

The variant is iRprop+ (Igel and Huesken 2000): Riedmiller and Braun's
(1993) Rprop with weight-backtracking that is only undone when the total
error grew, and with the gradient of a sign-changed weight set to zero for
the next epoch. ``variant='irprop-'`` gives the simpler iRprop- (no
backtracking). Inputs and outputs are standardised (zero mean, unit
variance); the scaling is part of the learned state and saved with the
weights.

Each epoch is one full-batch gradient: one matrix product per layer and
direction for a block of samples (the biases ride in the products as a
column of ones), blocks of ``_CHUNK`` samples so that the hidden layer's
activations stay in cache, no loop over samples. With
``early_stopping=True`` a seeded ``validation_fraction`` of the samples is
held out, training stops when their error has not fallen by more than
``tol`` for ``n_iter_no_change`` epochs (``epochs`` stays the maximum), and
the weights of the best held-out epoch are kept. The BLAS library runs
``blas_threads`` threads during ``fit`` (threadpoolctl): the products are
too small to gain from a second thread, and two learning processes that
share the cores do not fight over them.
"""
import time

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from eyehand_common.io import load_npz, save_npz
from eyehand_common.seeds import check_random_state

VARIANTS = ('irprop+', 'irprop-')
# Samples per block of the batch products: 30 x 2,048 hidden activations (240 kB in float32) stay in the
# L2 cache; one product over all 40,000 samples was a third slower on this machine's cores.
_CHUNK = 2048
_STATE = ('x_mean_', 'x_scale_', 'y_mean_', 'y_scale_', 'W1_', 'b1_', 'W2_', 'b2_')


class _Batch:
    """Standardised samples laid out for the batch products, one sample per column: inputs with a row of ones
    (the hidden biases' gradient comes out of the same product as the weights'), targets, and work buffers,
    in ``dtype``, in contiguous blocks of ``chunk`` samples. Samples in columns put the long axis last in
    every product and element-wise pass (about 15% faster here than one sample per row)."""

    def __init__(self, Xs, Ys, n_hidden, dtype, chunk=_CHUNK):
        dtype = np.dtype(dtype)
        n, n_in = Xs.shape
        self.n_in, self.n_hidden, self.n_out = n_in, int(n_hidden), Ys.shape[1]
        self.dtype = dtype
        self.size = Ys.size
        self.blocks = []
        for s in range(0, n, chunk):
            Xa = np.ones((n_in + 1, min(chunk, n - s)), dtype=dtype)
            Xa[:n_in] = Xs[s:s + chunk].T
            self.blocks.append((Xa, np.ascontiguousarray(Ys[s:s + chunk].T, dtype=dtype)))
        c = min(chunk, n)
        self._H = np.empty((self.n_hidden, c), dtype=dtype)
        self._dH = np.empty((self.n_hidden, c), dtype=dtype)
        self._R = np.empty((self.n_out, c), dtype=dtype)

    def _weights(self, theta):
        W1, b1, W2, b2 = RpropMLP._unpack(theta, self.n_in, self.n_hidden, self.n_out)
        W1aT = np.ascontiguousarray(np.vstack([W1, b1]).T, dtype=self.dtype)      # (n_hidden, n_in + 1)
        return (W1aT, np.ascontiguousarray(W2.T, dtype=self.dtype), np.ascontiguousarray(W2, dtype=self.dtype),
                b2.astype(self.dtype)[:, None])

    def _forward(self, Xa, Y, W1aT, W2T, b2):
        """Hidden activations and residuals of one block (views of the work buffers)."""
        m = Xa.shape[1]
        H, R = self._H[:, :m], self._R[:, :m]
        np.matmul(W1aT, Xa, out=H)
        np.tanh(H, out=H)
        np.matmul(W2T, H, out=R)
        R += b2
        R -= Y
        return H, R

    def error(self, theta):
        """``0.5 * mean((net(X) - Y)**2)`` at the flat weights ``theta``."""
        W1aT, W2T, _, b2 = self._weights(theta)
        err = 0.0
        for Xa, Y in self.blocks:
            r = self._forward(Xa, Y, W1aT, W2T, b2)[1].ravel()
            err += float(r @ r)
        return 0.5 * err / self.size

    def error_and_gradient(self, theta):
        """The error and its gradient w.r.t. ``theta`` (float64, ``theta``'s layout)."""
        W1aT, W2T, W2, b2 = self._weights(theta)
        gW1aT = np.zeros(W1aT.shape)
        gW2T = np.zeros(W2T.shape)
        gb2 = np.zeros(self.n_out)
        err = 0.0
        for Xa, Y in self.blocks:
            H, R = self._forward(Xa, Y, W1aT, W2T, b2)
            m = Xa.shape[1]
            r = R.ravel()
            err += float(r @ r)
            gW2T += R @ H.T
            gb2 += R.sum(axis=1)
            dH = self._dH[:, :m]
            np.matmul(W2, R, out=dH)
            np.multiply(H, H, out=H)          # tanh' = 1 - tanh**2
            np.subtract(1.0, H, out=H)
            dH *= H
            gW1aT += dH @ Xa.T
        grad = np.concatenate([gW1aT[:, :-1].T.ravel(), gW1aT[:, -1], gW2T.T.ravel(), gb2])
        return 0.5 * err / self.size, grad / self.size


class RpropMLP(BaseEstimator):
    """``n_inputs`` -> ``n_hidden`` tanh -> ``n_outputs`` linear, fit by Rprop.

    The error minimised is the mean squared error on standardised outputs,
    ``0.5 * mean((y_hat - y)**2)``, over the whole training set each epoch.

    ``early_stopping``: hold out ``validation_fraction`` of the samples (drawn from ``random_state``
    after the initial weights) and stop when their error has not fallen by more than ``tol`` below its
    best for ``n_iter_no_change`` consecutive epochs; the weights of the best epoch are kept. Without
    it, exactly ``epochs`` epochs on all samples (``tol`` and ``n_iter_no_change`` unused).
    ``blas_threads``: BLAS threads during ``fit`` (None: leave the process's setting).
    ``dtype``: precision of the batch products (Rprop uses only the gradient's sign; float32 is about
    twice as fast); the gradient is summed and the weights are kept in float64.
    """

    def __init__(self, n_hidden=30, epochs=12000, variant='irprop+', eta_plus=1.2, eta_minus=0.5,
                 delta_init=0.01, delta_min=1e-8, delta_max=1.0, early_stopping=False, validation_fraction=0.1,
                 n_iter_no_change=500, tol=1e-4, random_state=None, dtype='float32', blas_threads=1,
                 progress=False, warm_start=False):
        self.n_hidden = n_hidden
        self.epochs = epochs
        self.variant = variant
        self.eta_plus = eta_plus
        self.eta_minus = eta_minus
        self.delta_init = delta_init
        self.delta_min = delta_min
        self.delta_max = delta_max
        self.early_stopping = early_stopping
        self.validation_fraction = validation_fraction
        self.n_iter_no_change = n_iter_no_change
        self.tol = tol
        self.random_state = random_state
        self.dtype = dtype
        self.blas_threads = blas_threads
        self.progress = progress
        self.warm_start = warm_start

    # -- shapes and state -------------------------------------------------
    def _check_fitted(self):
        check_is_fitted(self, 'W1_')

    def _check_X(self, X, n_expected=None):
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2:
            raise ValueError(f'expected a 2-d array of samples, got {X.ndim} dimensions')
        if n_expected is not None and X.shape[1] != n_expected:
            raise ValueError(f'got {X.shape[1]} features, expected {n_expected}')
        if not np.all(np.isfinite(X)):
            raise ValueError('input contains NaN or infinity')
        return X

    @property
    def n_inputs_(self):
        self._check_fitted()
        return self.W1_.shape[0]

    @property
    def n_outputs_(self):
        self._check_fitted()
        return self.W2_.shape[1]

    # -- network ----------------------------------------------------------
    @staticmethod
    def _unpack(theta, n_in, n_hid, n_out):
        i = 0
        W1 = theta[i:i + n_in * n_hid].reshape(n_in, n_hid)
        i += n_in * n_hid
        b1 = theta[i:i + n_hid]
        i += n_hid
        W2 = theta[i:i + n_hid * n_out].reshape(n_hid, n_out)
        i += n_hid * n_out
        b2 = theta[i:i + n_out]
        return W1, b1, W2, b2

    @staticmethod
    def error_and_gradient(theta, Xs, Ys, n_hidden):
        """Error ``0.5 * mean((net(Xs) - Ys)**2)`` and its gradient w.r.t. the flat weights ``theta``
        (``W1``, ``b1``, ``W2``, ``b2`` raveled), in the precision of ``Xs``.

        ``Xs`` and ``Ys`` are already standardised.
        """
        Xs = np.asarray(Xs)
        dtype = Xs.dtype if Xs.dtype in (np.float32, np.float64) else np.float64
        return _Batch(Xs, np.asarray(Ys), n_hidden, dtype).error_and_gradient(theta)

    def _init_theta(self, n_in, n_out, rng):
        # Fan-in scaled uniform initialisation keeps tanh units out of saturation.
        W1 = rng.uniform(-1, 1, (n_in, self.n_hidden)) / np.sqrt(n_in)
        b1 = rng.uniform(-1, 1, self.n_hidden) * 0.5
        W2 = rng.uniform(-1, 1, (self.n_hidden, n_out)) / np.sqrt(self.n_hidden)
        b2 = np.zeros(n_out)
        return np.concatenate([W1.ravel(), b1, W2.ravel(), b2])

    def _check_params(self):
        if self.variant not in VARIANTS:
            raise ValueError(f'unknown Rprop variant {self.variant!r}; one of {", ".join(VARIANTS)}')
        if int(self.n_hidden) < 1 or int(self.epochs) < 0:
            raise ValueError(f'n_hidden must be >= 1 and epochs >= 0, got {self.n_hidden} and {self.epochs}')
        if np.dtype(self.dtype) not in (np.float32, np.float64):
            raise ValueError(f'dtype must be float32 or float64, got {self.dtype!r}')
        if self.early_stopping:
            if not 0.0 < float(self.validation_fraction) < 1.0:
                raise ValueError(f'validation_fraction must be in (0, 1), got {self.validation_fraction}')
            if int(self.n_iter_no_change) < 1 or float(self.tol) < 0:
                raise ValueError(f'n_iter_no_change must be >= 1 and tol >= 0, got {self.n_iter_no_change} '
                                 f'and {self.tol}')
        if self.blas_threads is not None and int(self.blas_threads) < 1:
            raise ValueError(f'blas_threads must be >= 1 or None, got {self.blas_threads}')

    def fit(self, X, y):
        """Train on ``X`` (n, n_inputs) and ``y`` (n, n_outputs); returns ``self``.

        With ``warm_start=True`` a fitted network continues from its weights
        and keeps its scaling.
        """
        self._check_params()
        warm_start = self.warm_start and hasattr(self, 'W1_')
        X = self._check_X(X, self.W1_.shape[0] if warm_start else None)
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        if y.shape[0] != X.shape[0]:
            raise ValueError(f'got {y.shape[0]} targets for {X.shape[0]} samples')
        if not np.all(np.isfinite(y)):
            raise ValueError('targets contain NaN or infinity')
        if X.shape[0] < 2:
            raise ValueError(f'need at least 2 samples, got {X.shape[0]}')
        n_in, n_out = X.shape[1], y.shape[1]
        rng = check_random_state(self.random_state)
        if warm_start:
            if self.W2_.shape[1] != n_out:
                raise ValueError(f'got {n_out} outputs, expected {self.W2_.shape[1]}')
            theta = np.concatenate([self.W1_.ravel(), self.b1_, self.W2_.ravel(), self.b2_])
        else:
            theta = self._init_theta(n_in, n_out, rng)
        train = np.arange(len(X))
        held_out = None
        if self.early_stopping:
            n_val = int(round(float(self.validation_fraction) * len(X)))
            if n_val < 1 or n_val >= len(X):
                raise ValueError(f'validation_fraction {self.validation_fraction} of {len(X)} samples leaves '
                                 f'{n_val} held out; need at least 1 on each side')
            order = rng.permutation(len(X))
            train, held_out = np.sort(order[n_val:]), np.sort(order[:n_val])
        if not warm_start:
            Xt, yt = X[train], y[train]
            self.x_mean_ = Xt.mean(axis=0)
            self.x_scale_ = np.where(Xt.std(axis=0) > 0, Xt.std(axis=0), 1.0)
            self.y_mean_ = yt.mean(axis=0)
            self.y_scale_ = np.where(yt.std(axis=0) > 0, yt.std(axis=0), 1.0)
        Xs = (X - self.x_mean_) / self.x_scale_
        Ys = (y - self.y_mean_) / self.y_scale_
        start = time.perf_counter()
        with threadpool_limits(limits=None if self.blas_threads is None else int(self.blas_threads),
                               user_api='blas'):
            theta = self._rprop(theta, _Batch(Xs[train], Ys[train], self.n_hidden, self.dtype),
                                None if held_out is None else _Batch(Xs[held_out], Ys[held_out], self.n_hidden,
                                                                     self.dtype))
            self.training_error_ = float(_Batch(Xs[train], Ys[train], self.n_hidden, np.float64).error(theta))
            self.validation_error_ = (None if held_out is None else
                                      float(_Batch(Xs[held_out], Ys[held_out], self.n_hidden, np.float64).error(theta)))
        self.training_time_s_ = time.perf_counter() - start
        self.n_train_samples_ = int(len(train))
        self.n_validation_samples_ = 0 if held_out is None else int(len(held_out))
        self.W1_, self.b1_, self.W2_, self.b2_ = (a.copy() for a in self._unpack(theta, n_in, self.n_hidden, n_out))
        return self

    def _rprop(self, theta, batch, held_out):
        """The Rprop epochs from ``theta``; returns the final (or, with a held-out batch, the best) weights
        and sets the histories, ``n_epochs_``, ``best_epoch_`` and ``stopped_early_``."""
        delta = np.full_like(theta, self.delta_init)
        g_prev = np.zeros_like(theta)
        step_prev = np.zeros_like(theta)
        err_prev = np.inf
        history, val_history = [], []
        best_theta, best_err, best_epoch = theta, np.inf, -1
        reference, since = np.inf, 0       # the best held-out error that counted as progress, epochs since
        stopped = False
        what = 'held-out error' if held_out is not None else 'error'
        bar = tqdm(total=int(self.epochs), desc='RProp epochs', unit='epoch', disable=not self.progress,
                   mininterval=0.5)
        try:
            for epoch in range(int(self.epochs)):
                if held_out is not None:
                    val = held_out.error(theta)
                    val_history.append(val)
                    if val < best_err:
                        best_theta, best_err, best_epoch = theta, val, epoch
                    if val < reference - self.tol:
                        reference, since = val, 0
                    else:
                        since += 1
                        if since >= self.n_iter_no_change:
                            stopped = True
                            break
                err, g = batch.error_and_gradient(theta)
                history.append(err)
                prod = g * g_prev
                grow = prod > 0
                shrink = prod < 0
                delta[grow] = np.minimum(delta[grow] * self.eta_plus, self.delta_max)
                delta[shrink] = np.maximum(delta[shrink] * self.eta_minus, self.delta_min)
                step = -np.sign(g) * delta
                if self.variant == 'irprop+':
                    # Backtrack the sign-changed weights only when the error went up.
                    step[shrink] = -step_prev[shrink] if err > err_prev else 0.0
                else:
                    step[shrink] = 0.0
                g = np.where(shrink, 0.0, g)
                theta = theta + step
                g_prev, step_prev, err_prev = g, step, err
                bar.update(1)
                if epoch % 20 == 0:
                    bar.set_postfix_str(f'{what} {best_err if held_out is not None else err:.4f}', refresh=False)
            if held_out is not None and not stopped:
                val = held_out.error(theta)      # the weights after the last step
                val_history.append(val)
                if val < best_err:
                    best_theta, best_err, best_epoch = theta, val, len(history)
            if held_out is not None:
                bar.set_postfix_str(f'{what} {best_err:.4f} at epoch {best_epoch}'
                                    + (', early stop' if stopped else ''), refresh=False)
            elif history:
                bar.set_postfix_str(f'{what} {history[-1]:.4f}', refresh=False)
        finally:
            bar.close()
        self.error_history_ = np.asarray(history)
        self.validation_error_history_ = np.asarray(val_history)
        self.n_epochs_ = len(history)
        self.stopped_early_ = stopped
        if held_out is None:
            self.best_epoch_ = len(history)
            return theta
        self.best_epoch_ = int(best_epoch)
        return best_theta

    def predict(self, X):
        self._check_fitted()
        X = self._check_X(X, self.W1_.shape[0])
        H = np.tanh(((X - self.x_mean_) / self.x_scale_) @ self.W1_ + self.b1_)
        return (H @ self.W2_ + self.b2_) * self.y_scale_ + self.y_mean_

    # -- persistence ------------------------------------------------------
    def state_arrays(self):
        self._check_fitted()
        return {k: getattr(self, k) for k in _STATE}

    @classmethod
    def from_state_arrays(cls, arrays, **params):
        W1 = np.asarray(arrays['W1_'])
        model = cls(n_hidden=W1.shape[1], **params)
        for k in _STATE:
            setattr(model, k, np.asarray(arrays[k], dtype=float))
        n_in, n_hid = model.W1_.shape
        n_out = model.W2_.shape[1]
        shapes = {'x_mean_': (n_in,), 'x_scale_': (n_in,), 'y_mean_': (n_out,), 'y_scale_': (n_out,),
                  'b1_': (n_hid,), 'W2_': (n_hid, n_out), 'b2_': (n_out,)}
        for k, shape in shapes.items():
            if getattr(model, k).shape != shape:
                raise ValueError(f'{k} has shape {getattr(model, k).shape}, expected {shape}')
        return model

    def save(self, path, kind='rprop_mlp', version=1, **extra):
        return save_npz(path, kind, version, **self.state_arrays(), **extra)

    @classmethod
    def load(cls, path, kind='rprop_mlp', version=1):
        from eyehand_common.io import ModelFileError
        arrays = load_npz(path, kind, version, required=_STATE)
        try:
            return cls.from_state_arrays(arrays)
        except ValueError as exc:
            raise ModelFileError(f'{path}: damaged {kind!r} file ({exc})') from None
