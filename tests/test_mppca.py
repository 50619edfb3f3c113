import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from eyehand_grasp.mppca import MixtureOfPPCA


def _planted(rng, k=3, q=2, d=8, per=400, noise=0.05):
    means = rng.uniform(-20, 20, (k, d))
    bases, X = [], []
    for j in range(k):
        basis = np.linalg.qr(rng.normal(size=(d, q)))[0]
        scales = np.array([3.0, 1.5])[:q]
        latent = rng.normal(size=(per, q)) * scales
        X.append(means[j] + latent @ basis.T + rng.normal(0, noise, (per, d)))
        bases.append(basis)
    return means, bases, np.vstack(X)


def test_em_log_likelihood_never_decreases():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(600, 6)) @ rng.normal(size=(6, 6))
    m = MixtureOfPPCA(7, 2, max_iter=40, tol=0, random_state=1).fit(X)
    ll = m.log_likelihoods_
    assert len(ll) == 40
    assert np.all(np.diff(ll) >= -1e-9 * np.abs(ll[:-1]))
    assert ll[-1] > ll[0]
    assert m.score(X) >= ll[-1] - 1e-9  # the fitted parameters come after one more M-step


def test_planted_low_dimensional_mixture_is_recovered():
    rng = np.random.default_rng(4)
    means, bases, X = _planted(rng)
    start = means + rng.normal(0, 2.0, means.shape)
    m = MixtureOfPPCA(3, 2, max_iter=200, min_variance=1e-6, means_init=start).fit(X)
    order = np.linalg.norm(means[:, None] - m.means_[None], axis=-1).argmin(1)
    assert sorted(order) == [0, 1, 2]
    for j, u in enumerate(order):
        assert np.linalg.norm(m.means_[u] - means[j]) < 0.5
        # the principal subspace: projector distance
        P_true = bases[j] @ bases[j].T
        W = m.components_[u].T
        assert np.linalg.norm(W @ W.T - P_true, 2) < 0.05
        assert np.allclose(np.sort(m.eigenvalues_[u])[::-1], [9.0, 2.25], rtol=0.25)
        assert np.isclose(m.noise_variance_[u], 0.05 ** 2, rtol=0.2)
    assert np.allclose(m.weights_, 1 / 3, atol=0.01)


def test_log_density_matches_full_covariance_gaussian():
    from scipy.stats import multivariate_normal
    rng = np.random.default_rng(2)
    X = rng.normal(size=(200, 5))
    m = MixtureOfPPCA(2, 2, max_iter=5, random_state=0).fit(X)
    C = m.covariances()
    direct = np.log(sum(m.weights_[j] * multivariate_normal(m.means_[j], C[j]).pdf(X[:10]) for j in range(2)))
    assert np.allclose(m.score_samples(X[:10]), direct)


def test_errors():
    with pytest.raises(ValueError, match='n_principal'):
        MixtureOfPPCA(2, 5).fit(np.zeros((10, 5)))
    with pytest.raises(ValueError, match=r'shape \(3, 4\), expected \(2, 4\)'):
        MixtureOfPPCA(2, 1, means_init=np.zeros((3, 4))).fit(np.random.default_rng(0).normal(size=(10, 4)))
    with pytest.raises(NotFittedError):
        MixtureOfPPCA(2, 1).score(np.zeros((1, 4)))
