"""The abstract recurrent neural network: a pattern storage with constrained recall.

Density model (paper, "Eye-arm model"): Neural Gas (Martinetz et al. 1993)
places the K centres, a mixture of probabilistic PCA (Tipping and Bishop
1999) fitted by EM from those centres gives every unit j a hyper-ellipsoid:
centre c_j, q orthonormal principal directions W_j (d x q), their variances
L_j and the residual variance s2_j of the remaining d - q directions.

Recall (Hoffmann and Moeller 2003, "Unsupervised learning of a kinematic
arm model", ICANN/ICONIP 2003, LNCS 2714): the input dimensions I of the
pattern z are clamped to the query p, the output dimensions O are free, so
z lies on the constraint plane {z : z_I = p}.  Each unit's normalised
Mahalanobis distance is

    E_j(z) = y' L_j^-1 y + (x'x - y'y) / s2_j + ln det L_j + (d - q) ln s2_j,
    x = z - c_j,  y = W_j' x,

i.e. E_j(z) = x' C_j^-1 x + ln det C_j with C_j = W_j L_j W_j' + s2_j (I - W_j W_j').
On the plane, x_I = a := p - c_j,I is fixed and E_j is a quadratic in x_O;
setting its gradient to zero gives, in closed form,

    x_O* = C_j,OI C_j,II^-1 a,
    E_j* = a' C_j,II^-1 a + ln det C_j,

with C_j,II = W_j,I (L_j - s2_j) W_j,I' + s2_j I and
C_j,OI = W_j,O (L_j - s2_j) W_j,I'.  (The first is the standard
partitioned-inverse identity: the minimum over x_O of x' C^-1 x is the
Schur complement a' (C^-1 / C^-1_OO) a = a' C_II^-1 a.)  The winning unit is
the one with the smallest E_j*; the output is c_j,O + x_O* of that unit.
Unlike the conditional mean of the whole mixture, recall picks one unit and
so one branch of a one-to-many mapping.  The matrices C_j,II^-1 and
C_j,OI C_j,II^-1 are computed once after fitting; recall is vectorised over
units and queries.
"""
import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from eyehand_common.seeds import check_random_state

from .mppca import MixtureOfPPCA
from .neural_gas import NeuralGas


class AbstractRNN(BaseEstimator):
    """Neural Gas + mixture of PPCA + recall with ``input_columns`` clamped.

    ``input_columns`` are the pattern columns that are clamped in recall
    (gaze and shape in the eye-arm model); all others are outputs.
    """

    def __init__(self, input_columns, n_units=160, n_principal=3, ng_steps_per_sample=20, em_max_iter=100,
                 em_tol=1e-5, min_variance=1e-4, random_state=None):
        self.input_columns = input_columns
        self.n_units = n_units
        self.n_principal = n_principal
        self.ng_steps_per_sample = ng_steps_per_sample
        self.em_max_iter = em_max_iter
        self.em_tol = em_tol
        self.min_variance = min_variance
        self.random_state = random_state

    def fit(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f'AbstractRNN.fit expects a 2-d array, got {X.ndim} dimensions')
        rng = check_random_state(self.random_state)
        self._set_columns(X.shape[1])
        self.neural_gas_ = NeuralGas(self.n_units, steps_per_sample=self.ng_steps_per_sample,
                                     random_state=rng).fit(X)
        self.mixture_ = MixtureOfPPCA(self.n_units, self.n_principal, max_iter=self.em_max_iter, tol=self.em_tol,
                                      min_variance=self.min_variance, means_init=self.neural_gas_.cluster_centers_,
                                      random_state=rng).fit(X)
        self._set_density(self.mixture_.means_, self.mixture_.components_, self.mixture_.eigenvalues_,
                          self.mixture_.noise_variance_)
        return self

    def _set_columns(self, d):
        inputs = np.asarray(self.input_columns, dtype=int)
        if inputs.ndim != 1 or inputs.size == 0 or inputs.min() < 0 or inputs.max() >= d or \
                len(np.unique(inputs)) != inputs.size:
            raise ValueError(f'input_columns must be distinct indices in 0..{d - 1}')
        self.n_features_in_ = d
        self.input_columns_ = inputs
        self.output_columns_ = np.setdiff1d(np.arange(d), inputs)

    def _set_density(self, means, components, eigenvalues, noise_variance):
        self.means_ = np.asarray(means, dtype=float)
        self.components_ = np.asarray(components, dtype=float)
        self.eigenvalues_ = np.asarray(eigenvalues, dtype=float)
        self.noise_variance_ = np.asarray(noise_variance, dtype=float)
        K, q, d = self.components_.shape
        I, O = self.input_columns_, self.output_columns_
        W = np.transpose(self.components_, (0, 2, 1))  # (K, d, q)
        excess = self.eigenvalues_ - self.noise_variance_[:, None]  # L - s2, (K, q)
        WI, WO = W[:, I, :], W[:, O, :]
        c_ii = np.einsum('kiq,kq,kjq->kij', WI, excess, WI) + self.noise_variance_[:, None, None] * np.eye(len(I))
        c_oi = np.einsum('koq,kq,kiq->koi', WO, excess, WI)
        self.input_precision_ = np.linalg.inv(c_ii)                       # C_II^-1, (K, m, m)
        self.regression_ = np.einsum('koi,kij->koj', c_oi, self.input_precision_)  # C_OI C_II^-1
        self.log_det_ = np.log(self.eigenvalues_).sum(1) + (d - q) * np.log(self.noise_variance_)
        G, c = self.input_precision_, self.means_[:, I]
        self._precision_flat = G.reshape(K, -1).T                     # (m*m, K)
        gc = np.einsum('kij,kj->ki', G, c)
        self._precision_centre = gc.T                                 # (m, K)
        self._energy_offset = (gc * c).sum(1) + self.log_det_

    def _check_queries(self, query_inputs):
        check_is_fitted(self, 'input_precision_')
        Q = np.asarray(query_inputs, dtype=float)
        if Q.ndim == 1:
            Q = Q[None]
        m = len(self.input_columns_)
        if Q.ndim != 2 or Q.shape[1] != m:
            raise ValueError(f'got {Q.shape[-1]} input features, expected {m}')
        return Q

    def unit_distances(self, query_inputs):
        """(n, K) minimum of E_j on each query's constraint plane."""
        return self._energies(self._check_queries(query_inputs))

    def _energies(self, Q):
        """(n, m) queries -> (n, K) minimum E_j.

        a' G a with a = p - c is expanded into p'G p - 2 p'G c + c'G c so that
        all units and queries are two matrix products.
        """
        outer = (Q[:, :, None] * Q[:, None, :]).reshape(len(Q), -1)
        return outer @ self._precision_flat - 2.0 * Q @ self._precision_centre + self._energy_offset[None]

    def recall(self, query_inputs, chunk=1024, exclude=()):
        """Recall the free dimensions for clamped inputs.

        Returns ``(outputs (n, d_out), distance (n,), winning_unit (n,))``
        where ``distance`` is the winner's E_j* (normalised Mahalanobis
        distance plus log-determinant).  A single 1-d query gives arrays of
        length 1. Units in ``exclude`` do not compete: the next best one
        wins (another of the one-to-many solutions, when one was refused).
        """
        Q = self._check_queries(query_inputs)
        exclude = np.asarray(sorted(set(int(u) for u in exclude)), dtype=int)
        if exclude.size and (exclude.min() < 0 or exclude.max() >= len(self.means_) or
                             exclude.size >= len(self.means_)):
            raise ValueError(f'exclude must leave some of the {len(self.means_)} units, got {exclude.tolist()}')
        I, O = self.input_columns_, self.output_columns_
        outputs = np.empty((len(Q), len(O)))
        distance = np.empty(len(Q))
        winner = np.empty(len(Q), dtype=int)
        for s in range(0, len(Q), chunk):
            q = Q[s:s + chunk]
            e = self._energies(q)
            if exclude.size:
                e[:, exclude] = np.inf
            w = e.argmin(1)
            rows = np.arange(len(q))
            a = q - self.means_[w][:, I]
            outputs[s:s + chunk] = self.means_[w][:, O] + np.matmul(self.regression_[w], a[:, :, None])[:, :, 0]
            distance[s:s + chunk] = e[rows, w]
            winner[s:s + chunk] = w
        return outputs, distance, winner

    def predict(self, query_inputs):
        return self.recall(query_inputs)[0]

    # -- persistence (arrays for eyehand_common.io) ----------------------
    def to_arrays(self, prefix='rnn_'):
        check_is_fitted(self, 'means_')
        return {prefix + 'input_columns': self.input_columns_, prefix + 'means': self.means_,
                prefix + 'components': self.components_, prefix + 'eigenvalues': self.eigenvalues_,
                prefix + 'noise_variance': self.noise_variance_}

    @classmethod
    def from_arrays(cls, arrays, prefix='rnn_'):
        components = np.asarray(arrays[prefix + 'components'])
        K, q, d = components.shape
        rnn = cls(np.asarray(arrays[prefix + 'input_columns'], dtype=int), n_units=K, n_principal=q)
        rnn._set_columns(d)
        rnn._set_density(arrays[prefix + 'means'], components, arrays[prefix + 'eigenvalues'],
                         arrays[prefix + 'noise_variance'])
        return rnn

    ARRAY_NAMES = ('input_columns', 'means', 'components', 'eigenvalues', 'noise_variance')
