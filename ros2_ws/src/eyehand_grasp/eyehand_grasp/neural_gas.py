"""Neural Gas vector quantisation (Martinetz, Berkovich and Schulten 1993).

Online rule: for a pattern x drawn at random, rank the centres by distance
(k_i = 0 for the closest) and move every centre

    w_i <- w_i + eps(t) exp(-k_i / lambda(t)) (x - w_i)

with eps(t) = eps_i (eps_f / eps_i)^(t / t_max) and
lambda(t) = lambda_i (lambda_f / lambda_i)^(t / t_max).
"""
import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from eyehand_common.seeds import check_random_state


class NeuralGas(BaseEstimator):
    """Online Neural Gas.

    ``max_steps`` defaults to ``steps_per_sample`` x the number of patterns;
    ``initial_neighbourhood`` defaults to ``n_units / 2``.
    """

    def __init__(self, n_units=160, initial_step=0.5, final_step=0.005, initial_neighbourhood=None,
                 final_neighbourhood=0.01, steps_per_sample=20, max_steps=None, random_state=None):
        self.n_units = n_units
        self.initial_step = initial_step
        self.final_step = final_step
        self.initial_neighbourhood = initial_neighbourhood
        self.final_neighbourhood = final_neighbourhood
        self.steps_per_sample = steps_per_sample
        self.max_steps = max_steps
        self.random_state = random_state

    def fit(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f'NeuralGas.fit expects a 2-d array, got {X.ndim} dimensions')
        n, d = X.shape
        if n < self.n_units:
            raise ValueError(f'NeuralGas needs at least n_units={self.n_units} patterns, got {n}')
        rng = check_random_state(self.random_state)
        t_max = int(self.max_steps if self.max_steps is not None else self.steps_per_sample * n)
        lam_i = float(self.initial_neighbourhood if self.initial_neighbourhood is not None else self.n_units / 2)
        lam_f = float(self.final_neighbourhood)
        centres = X[rng.choice(n, self.n_units, replace=False)].copy()
        order = rng.integers(0, n, size=t_max)
        frac = np.arange(t_max) / max(t_max, 1)
        eps = self.initial_step * (self.final_step / self.initial_step) ** frac
        lam = lam_i * (lam_f / lam_i) ** frac
        ranks = np.empty(self.n_units)
        for t in range(t_max):
            x = X[order[t]]
            diff = x - centres
            dist = np.einsum('ij,ij->i', diff, diff)
            ranks[np.argsort(dist)] = np.arange(self.n_units)
            h = eps[t] * np.exp(-ranks / lam[t])
            centres += h[:, None] * diff
        self.cluster_centers_ = centres
        self.n_features_in_ = d
        self.n_steps_ = t_max
        return self

    def _check(self, X):
        check_is_fitted(self, 'cluster_centers_')
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f'got {X.shape[-1]} features, expected {self.n_features_in_}')
        return X

    def predict(self, X):
        """Index of the nearest centre for each pattern."""
        X = self._check(X)
        d2 = ((X[:, None, :] - self.cluster_centers_[None]) ** 2).sum(-1)
        return d2.argmin(1)

    def quantization_error(self, X):
        """Mean squared distance of the patterns to their nearest centre."""
        X = self._check(X)
        d2 = ((X[:, None, :] - self.cluster_centers_[None]) ** 2).sum(-1)
        return float(d2.min(1).mean())
