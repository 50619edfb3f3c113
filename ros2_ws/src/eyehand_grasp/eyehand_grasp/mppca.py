"""Mixture of probabilistic principal component analysers, fitted by EM.

Tipping and Bishop (1999), "Mixtures of probabilistic principal component
analyzers", Neural Computation 11(2), section 3 and appendix C.  Unit j is a
Gaussian with mean c_j and covariance

    C_j = W_j diag(L_j) W_j' + s2_j (I - W_j W_j'),

W_j the (d, q) orthonormal principal directions, L_j their q eigenvalues
(variances along them) and s2_j the residual variance of the other d - q
directions.  Its log density at z, with x = z - c_j and y = W_j' x, is

    ln p(z | j) = -1/2 [d ln 2 pi + y' L_j^-1 y + (x'x - y'y) / s2_j
                        + sum ln L_j + (d - q) ln s2_j].

EM: the E-step computes the responsibilities R_nj = pi_j p(z_n | j) /
sum_i pi_i p(z_n | i); the M-step sets pi_j = mean_n R_nj, c_j = the
R-weighted mean, and (W_j, L_j, s2_j) by the closed-form maximum-likelihood
PPCA of the R-weighted covariance S_j (its q leading eigenvectors and
eigenvalues; s2_j = the mean of the d - q others).  That M-step maximises
the expected complete-data log-likelihood exactly, so the log-likelihood
never decreases.  ``min_variance`` floors s2_j and L_j; with the likelihood
unimodal in s2 this keeps each M-step a (constrained) maximum.

The mixture is started from given centres (the Neural Gas centres in the
abstract RNN): each pattern is assigned to its nearest centre and every
unit's PPCA is fitted to its patterns around that centre.
"""
import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from eyehand_common.seeds import check_random_state

_LOG_2PI = np.log(2 * np.pi)


class MixtureOfPPCA(BaseEstimator):
    def __init__(self, n_components=160, n_principal=3, max_iter=100, tol=1e-5, min_variance=1e-4,
                 means_init=None, random_state=None):
        self.n_components = n_components
        self.n_principal = n_principal
        self.max_iter = max_iter
        self.tol = tol
        self.min_variance = min_variance
        self.means_init = means_init
        self.random_state = random_state

    # -- fitting ---------------------------------------------------------
    def fit(self, X):
        """Fit to patterns ``X`` (n, d), starting from ``means_init`` (K, d).

        Without ``means_init`` the start is ``n_components`` patterns drawn
        at random (``random_state``).
        """
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f'MixtureOfPPCA.fit expects a 2-d array, got {X.ndim} dimensions')
        n, d = X.shape
        if not 0 < self.n_principal < d:
            raise ValueError(f'n_principal must be in 1..{d - 1} for {d} features, got {self.n_principal}')
        initial_means = self.means_init
        if initial_means is None:
            rng = check_random_state(self.random_state)
            if n < self.n_components:
                raise ValueError(f'need at least n_components={self.n_components} patterns, got {n}')
            initial_means = X[rng.choice(n, self.n_components, replace=False)]
        means = np.array(initial_means, dtype=float)
        if means.shape != (self.n_components, d):
            raise ValueError(f'means_init has shape {means.shape}, expected ({self.n_components}, {d})')
        self.n_features_in_ = d
        d2 = _chunked_sq_dist(X, means)
        resp = np.zeros((n, self.n_components))
        resp[np.arange(n), d2.argmin(1)] = 1.0
        self._m_step(X, resp, means_fixed=means)
        history = []
        self.converged_ = False
        for it in range(self.max_iter):
            log_prob = self._weighted_log_prob(X)
            top = log_prob.max(1, keepdims=True)
            log_norm = top[:, 0] + np.log(np.exp(log_prob - top).sum(1))
            history.append(float(log_norm.mean()))
            if it > 0 and abs(history[-1] - history[-2]) < self.tol:
                self.converged_ = True
                break
            resp = np.exp(log_prob - log_norm[:, None])
            self._m_step(X, resp)
        self.log_likelihoods_ = np.array(history)
        self.n_iter_ = len(history)
        return self

    def _m_step(self, X, resp, means_fixed=None):
        n, d = X.shape
        q = self.n_principal
        nk = resp.sum(0)
        # an empty unit keeps a tiny weight (it can win nothing but stays finite)
        nk_safe = np.maximum(nk, 1e-10)
        means = means_fixed if means_fixed is not None else (resp.T @ X) / nk_safe[:, None]
        cov = np.empty((self.n_components, d, d))
        for j in range(self.n_components):
            # patterns with a negligible responsibility change S_j by less than rounding
            rows = resp[:, j] > 1e-13
            xc = X[rows] - means[j]
            cov[j] = (xc * resp[rows, j:j + 1]).T @ xc / nk_safe[j]
        evals, evecs = np.linalg.eigh(cov)
        evals = evals[:, ::-1]
        evecs = evecs[:, :, ::-1]
        s2 = np.maximum(evals[:, q:].mean(1), self.min_variance)
        self.weights_ = np.maximum(nk, 1e-10) / n
        self.weights_ /= self.weights_.sum()
        self.means_ = means
        self.components_ = np.transpose(evecs[:, :, :q], (0, 2, 1)).copy()  # (K, q, d)
        self.eigenvalues_ = np.maximum(evals[:, :q], s2[:, None])
        self.noise_variance_ = s2

    def _check(self, X):
        check_is_fitted(self, 'means_')
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None]
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f'got {X.shape[-1]} features, expected {self.n_features_in_}')
        return X

    def log_det_covariance(self):
        d, q = self.n_features_in_, self.n_principal
        return np.log(self.eigenvalues_).sum(1) + (d - q) * np.log(self.noise_variance_)

    def mahalanobis(self, X):
        """(n, K) squared Mahalanobis distance of each pattern to each unit."""
        X = self._check(X)
        xx = (X ** 2).sum(1)[:, None] - 2 * X @ self.means_.T + (self.means_ ** 2).sum(1)[None]
        # y = W'(z - c) for all units: (n, K, q)
        y = np.einsum('nd,kqd->nkq', X, self.components_) - np.einsum('kd,kqd->kq', self.means_, self.components_)[None]
        yy = (y ** 2).sum(-1)
        return (y ** 2 / self.eigenvalues_[None]).sum(-1) + np.maximum(xx - yy, 0.0) / self.noise_variance_[None]

    def _log_prob(self, X):
        d = self.n_features_in_
        return -0.5 * (d * _LOG_2PI + self.mahalanobis(X) + self.log_det_covariance()[None])

    def _weighted_log_prob(self, X):
        return self._log_prob(X) + np.log(self.weights_)[None]

    def score_samples(self, X):
        """Log density of each pattern under the mixture."""
        lp = self._weighted_log_prob(self._check(X))
        top = lp.max(1, keepdims=True)
        return top[:, 0] + np.log(np.exp(lp - top).sum(1))

    def score(self, X):
        """Mean log-likelihood per pattern."""
        return float(self.score_samples(X).mean())

    def predict(self, X):
        """Index of the unit with the largest posterior responsibility."""
        return self._weighted_log_prob(self._check(X)).argmax(1)

    def covariances(self):
        """(K, d, d) full covariance matrices (for inspection and tests)."""
        W = self.components_
        s2 = self.noise_variance_[:, None, None]
        eye = np.eye(self.n_features_in_)[None]
        return np.einsum('kqd,kq,kqe->kde', W, self.eigenvalues_, W) + s2 * (eye - np.einsum('kqd,kqe->kde', W, W))


def _chunked_sq_dist(X, C, chunk=2048):
    out = np.empty((len(X), len(C)))
    cc = (C ** 2).sum(1)
    for i in range(0, len(X), chunk):
        x = X[i:i + chunk]
        out[i:i + chunk] = (x ** 2).sum(1)[:, None] - 2 * x @ C.T + cc[None]
    return out
