"""Multi-layer perceptron (one tanh hidden layer, linear outputs) trained
full-batch with resilient propagation.

The variant is iRprop+ (Igel and Huesken 2000): Riedmiller and Braun's
(1993) Rprop with weight-backtracking that is only undone when the total
error grew, and with the gradient of a sign-changed weight set to zero for
the next epoch. ``variant='irprop-'`` gives the simpler iRprop- (no
backtracking). Inputs and outputs are standardised (zero mean, unit
variance); the scaling is part of the learned state and saved with the
weights.
"""
import time

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted
from tqdm import tqdm

from eyehand_common.io import load_npz, save_npz
from eyehand_common.seeds import check_random_state

VARIANTS = ('irprop+', 'irprop-')
_CHUNK = 4096
_STATE = ('x_mean_', 'x_scale_', 'y_mean_', 'y_scale_', 'W1_', 'b1_', 'W2_', 'b2_')


class RpropMLP(BaseEstimator):
    """``n_inputs`` -> ``n_hidden`` tanh -> ``n_outputs`` linear, fit by Rprop.

    The error minimised is the mean squared error on standardised outputs,
    ``0.5 * mean((y_hat - y)**2)``, over the whole training set each epoch.
    """

    def __init__(self, n_hidden=30, epochs=12000, variant='irprop+', eta_plus=1.2, eta_minus=0.5,
                 delta_init=0.01, delta_min=1e-8, delta_max=1.0, tol=0.0, random_state=None,
                 dtype='float32', progress=False, warm_start=False):
        self.n_hidden = n_hidden
        self.epochs = epochs
        self.variant = variant
        self.eta_plus = eta_plus
        self.eta_minus = eta_minus
        self.delta_init = delta_init
        self.delta_min = delta_min
        self.delta_max = delta_max
        self.tol = tol
        self.random_state = random_state
        self.dtype = dtype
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
        """Error ``0.5 * mean((net(Xs) - Ys)**2)`` and its gradient w.r.t. the flat weights ``theta``.

        ``Xs`` and ``Ys`` are already standardised.
        """
        n, n_in = Xs.shape
        n_out = Ys.shape[1]
        W1, b1, W2, b2 = (a.astype(Xs.dtype, copy=False)
                          for a in RpropMLP._unpack(theta, n_in, n_hidden, n_out))
        gW1, gb1, gW2, gb2 = (np.zeros(a.shape, dtype=np.float64) for a in (W1, b1, W2, b2))
        m = Ys.size
        err = 0.0
        # Chunks that stay in cache are faster than one pass over all samples.
        for s in range(0, n, _CHUNK):
            Xc, Yc = Xs[s:s + _CHUNK], Ys[s:s + _CHUNK]
            H = Xc @ W1
            H += b1
            np.tanh(H, out=H)
            R = H @ W2
            R += b2
            R -= Yc
            err += float(np.sum(R * R, dtype=np.float64))
            gW2 += H.T @ R
            gb2 += R.sum(axis=0)
            dH = R @ W2.T
            H *= H
            np.subtract(1.0, H, out=H)
            dH *= H
            gW1 += Xc.T @ dH
            gb1 += dH.sum(axis=0)
        err = 0.5 * err / m
        return err, np.concatenate([gW1.ravel(), gb1, gW2.ravel(), gb2]) / m

    def _init_theta(self, n_in, n_out, rng):
        # Fan-in scaled uniform initialisation keeps tanh units out of saturation.
        W1 = rng.uniform(-1, 1, (n_in, self.n_hidden)) / np.sqrt(n_in)
        b1 = rng.uniform(-1, 1, self.n_hidden) * 0.5
        W2 = rng.uniform(-1, 1, (self.n_hidden, n_out)) / np.sqrt(self.n_hidden)
        b2 = np.zeros(n_out)
        return np.concatenate([W1.ravel(), b1, W2.ravel(), b2])

    def fit(self, X, y):
        """Train on ``X`` (n, n_inputs) and ``y`` (n, n_outputs); returns ``self``.

        With ``warm_start=True`` a fitted network continues from its weights
        and keeps its scaling.
        """
        warm_start = self.warm_start
        if self.variant not in VARIANTS:
            raise ValueError(f'unknown Rprop variant {self.variant!r}; one of {", ".join(VARIANTS)}')
        if int(self.n_hidden) < 1 or int(self.epochs) < 0:
            raise ValueError(f'n_hidden must be >= 1 and epochs >= 0, got {self.n_hidden} and {self.epochs}')
        X = self._check_X(X, self.W1_.shape[0] if warm_start and hasattr(self, 'W1_') else None)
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
        if warm_start and hasattr(self, 'W1_'):
            if self.W2_.shape[1] != n_out:
                raise ValueError(f'got {n_out} outputs, expected {self.W2_.shape[1]}')
            theta = np.concatenate([self.W1_.ravel(), self.b1_, self.W2_.ravel(), self.b2_])
        else:
            self.x_mean_ = X.mean(axis=0)
            self.x_scale_ = np.where(X.std(axis=0) > 0, X.std(axis=0), 1.0)
            self.y_mean_ = y.mean(axis=0)
            self.y_scale_ = np.where(y.std(axis=0) > 0, y.std(axis=0), 1.0)
            theta = self._init_theta(n_in, n_out, rng)
        # Rprop uses only the sign of the gradient, so single precision is
        # enough for training and about twice as fast as double.
        Xs = ((X - self.x_mean_) / self.x_scale_).astype(self.dtype)
        Ys = ((y - self.y_mean_) / self.y_scale_).astype(self.dtype)

        delta = np.full_like(theta, self.delta_init)
        g_prev = np.zeros_like(theta)
        step_prev = np.zeros_like(theta)
        err_prev = np.inf
        history = []
        start = time.perf_counter()
        bar = tqdm(range(int(self.epochs)), desc='RProp epochs', unit='epoch', disable=not self.progress,
                   mininterval=0.5)
        for epoch in bar:
            err, g = self.error_and_gradient(theta, Xs, Ys, self.n_hidden)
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
            if self.progress and epoch % 100 == 0:
                bar.set_postfix(error=f'{err:.3g}')
            if err < self.tol:
                break
        self.training_error_ = float(self.error_and_gradient(theta, Xs.astype(float), Ys.astype(float),
                                                             self.n_hidden)[0])
        self.error_history_ = np.asarray(history)
        self.n_epochs_ = len(history)
        self.training_time_s_ = time.perf_counter() - start
        self.W1_, self.b1_, self.W2_, self.b2_ = (a.copy() for a in self._unpack(theta, n_in, self.n_hidden, n_out))
        return self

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
