import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from eyehand_grasp.neural_gas import NeuralGas


def _clusters(rng, k=8, per=60, d=5):
    centres = rng.uniform(-10, 10, (k, d))
    return centres, np.vstack([c + rng.normal(0, 0.1, (per, d)) for c in centres])


def test_centres_find_planted_clusters():
    rng = np.random.default_rng(0)
    centres, X = _clusters(rng)
    ng = NeuralGas(8, steps_per_sample=10, random_state=1).fit(X)
    # every planted cluster has a centre close to it, and every centre sits on a cluster
    d = np.linalg.norm(centres[:, None] - ng.cluster_centers_[None], axis=-1)
    assert d.min(1).max() < 0.3
    assert d.min(0).max() < 0.3


def test_quantization_error_drops_below_random_initial_centres():
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (2000, 2))
    ng = NeuralGas(25, steps_per_sample=5, random_state=0).fit(X)
    start = NeuralGas(25, max_steps=0, random_state=0).fit(X)
    assert ng.quantization_error(X) < 0.6 * start.quantization_error(X)


def test_same_seed_same_centres_other_seed_differs():
    X = np.random.default_rng(2).normal(size=(300, 3))
    a = NeuralGas(10, steps_per_sample=3, random_state=5).fit(X).cluster_centers_
    b = NeuralGas(10, steps_per_sample=3, random_state=5).fit(X).cluster_centers_
    c = NeuralGas(10, steps_per_sample=3, random_state=6).fit(X).cluster_centers_
    assert np.array_equal(a, b) and not np.allclose(a, c)


def test_errors():
    with pytest.raises(ValueError, match='at least n_units=10'):
        NeuralGas(10).fit(np.zeros((5, 2)))
    ng = NeuralGas(3, steps_per_sample=1, random_state=0).fit(np.random.default_rng(0).normal(size=(20, 4)))
    with pytest.raises(ValueError, match='got 3 features, expected 4'):
        ng.predict(np.zeros((1, 3)))
    with pytest.raises(NotFittedError):
        NeuralGas(3).predict(np.zeros((1, 3)))
