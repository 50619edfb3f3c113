"""Baselines for the eye-arm test, all on the same scaled 60-d patterns.

- :class:`LookUpTable` — the paper's baseline: the whole training set as a
  table, answer = outputs of the training pattern nearest in the input
  dimensions (scikit-learn KD-tree).
- :class:`GaussianMixtureRegression` — the conditional mean E[z_O | z_I] of
  a full-covariance Gaussian mixture (scikit-learn GaussianMixture): the
  responsibility-weighted average of the units' linear regressions, which
  averages over the branches of a one-to-many mapping.
- :class:`MLPBaseline` — scikit-learn's MLPRegressor from inputs to
  outputs, a function approximator (also averages branches).

Each has ``fit(X)`` on full patterns and ``predict(query_inputs)`` giving
the output dimensions, like :meth:`AbstractRNN.predict`.
"""
import numpy as np
from scipy.special import logsumexp
from sklearn.base import BaseEstimator
from sklearn.mixture import GaussianMixture
from sklearn.neighbors import KDTree
from sklearn.neural_network import MLPRegressor
from sklearn.utils.validation import check_is_fitted

from eyehand_common.seeds import check_random_state


class _Partitioned(BaseEstimator):
    def _split(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f'{type(self).__name__}.fit expects a 2-d array, got {X.ndim} dimensions')
        inputs = np.asarray(self.input_columns, dtype=int)
        if inputs.min() < 0 or inputs.max() >= X.shape[1]:
            raise ValueError(f'input_columns must be in 0..{X.shape[1] - 1}')
        self.input_columns_ = inputs
        self.output_columns_ = np.setdiff1d(np.arange(X.shape[1]), inputs)
        self.n_features_in_ = X.shape[1]
        return X[:, inputs], X[:, self.output_columns_]

    def _check_queries(self, Q):
        check_is_fitted(self, 'input_columns_')
        Q = np.asarray(Q, dtype=float)
        if Q.ndim == 1:
            Q = Q[None]
        if Q.ndim != 2 or Q.shape[1] != len(self.input_columns_):
            raise ValueError(f'got {Q.shape[-1]} input features, expected {len(self.input_columns_)}')
        return Q


class LookUpTable(_Partitioned):
    def __init__(self, input_columns, leaf_size=30):
        self.input_columns = input_columns
        self.leaf_size = leaf_size

    def fit(self, X):
        inputs, self.outputs_ = self._split(X)
        self.tree_ = KDTree(inputs, leaf_size=self.leaf_size)
        return self

    def predict(self, query_inputs):
        Q = self._check_queries(query_inputs)
        _, index = self.tree_.query(Q, k=1)
        return self.outputs_[index[:, 0]]


class GaussianMixtureRegression(_Partitioned):
    def __init__(self, input_columns, n_components=32, reg_covar=1e-4, max_iter=200, random_state=None):
        self.input_columns = input_columns
        self.n_components = n_components
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.random_state = random_state

    def fit(self, X):
        inputs, outputs = self._split(X)
        seed = int(check_random_state(self.random_state).integers(2 ** 31 - 1))
        self.mixture_ = GaussianMixture(self.n_components, covariance_type='full', reg_covar=self.reg_covar,
                                        max_iter=self.max_iter, random_state=seed).fit(np.hstack([inputs, outputs]))
        m = inputs.shape[1]
        mu, cov = self.mixture_.means_, self.mixture_.covariances_
        c_ii, c_oi = cov[:, :m, :m], cov[:, m:, :m]
        self.input_precision_ = np.linalg.inv(c_ii)
        self.regression_ = np.einsum('koi,kij->koj', c_oi, self.input_precision_)
        self.means_in_, self.means_out_ = mu[:, :m], mu[:, m:]
        _, logdet = np.linalg.slogdet(c_ii)
        self.log_norm_ = np.log(self.mixture_.weights_) - 0.5 * (logdet + m * np.log(2 * np.pi))
        return self

    def predict(self, query_inputs):
        Q = self._check_queries(query_inputs)
        a = Q[:, None, :] - self.means_in_[None]
        log_h = self.log_norm_[None] - 0.5 * np.einsum('nki,kij,nkj->nk', a, self.input_precision_, a)
        h = np.exp(log_h - logsumexp(log_h, axis=1, keepdims=True))
        branch = self.means_out_[None] + np.einsum('koi,nki->nko', self.regression_, a)
        return np.einsum('nk,nko->no', h, branch)


class MLPBaseline(_Partitioned):
    def __init__(self, input_columns, hidden_layer_sizes=(100,), max_iter=2000, alpha=1e-4, random_state=None):
        self.input_columns = input_columns
        self.hidden_layer_sizes = hidden_layer_sizes
        self.max_iter = max_iter
        self.alpha = alpha
        self.random_state = random_state

    def fit(self, X):
        inputs, outputs = self._split(X)
        seed = int(check_random_state(self.random_state).integers(2 ** 31 - 1))
        self.mlp_ = MLPRegressor(hidden_layer_sizes=self.hidden_layer_sizes, alpha=self.alpha, max_iter=self.max_iter,
                                 random_state=seed).fit(inputs, outputs)
        return self

    def predict(self, query_inputs):
        Q = self._check_queries(query_inputs)
        out = self.mlp_.predict(Q)
        return out.reshape(len(Q), -1)
