"""The learning classes follow scikit-learn's conventions (DESIGN.md section 2): hyper-parameters only in
``__init__`` (``get_params`` / ``clone`` see all of them), learned state ending in ``_``, and one not-fitted
error, scikit-learn's own, from ``check_is_fitted``."""
import inspect

import numpy as np
import pytest
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError

from eyehand_foveation.controller import FoveationController
from eyehand_foveation.rprop import RpropMLP
from eyehand_foveation.vergence import SoftwareVergence
from eyehand_grasp.abstract_rnn import AbstractRNN
from eyehand_grasp.baselines import GaussianMixtureRegression, LookUpTable, MLPBaseline
from eyehand_grasp.coding import PatternCoder
from eyehand_grasp.model import EyeArmModel
from eyehand_grasp.mppca import MixtureOfPPCA
from eyehand_grasp.neural_gas import NeuralGas

SV = SoftwareVergence((320, 240), 277.0, 160.0, 120.0, (256, 192))

ESTIMATORS = {
    'RpropMLP': (lambda: RpropMLP(n_hidden=4, epochs=7, random_state=1, warm_start=True),
                 lambda m: m.predict(np.zeros((1, 6)))),
    'FoveationController': (lambda: FoveationController(SV, n_hidden=4, epochs=7, random_state=1),
                            lambda m: m.predict(np.zeros((1, 6)))),
    'NeuralGas': (lambda: NeuralGas(5, steps_per_sample=3, random_state=2), lambda m: m.predict(np.zeros((1, 3)))),
    'MixtureOfPPCA': (lambda: MixtureOfPPCA(3, 1, means_init=np.zeros((3, 4)), random_state=2),
                      lambda m: m.predict(np.zeros((1, 4)))),
    'AbstractRNN': (lambda: AbstractRNN([0, 1], n_units=5, random_state=3), lambda m: m.recall(np.zeros((1, 2)))),
    'LookUpTable': (lambda: LookUpTable([0], leaf_size=5), lambda m: m.predict(np.zeros((1, 1)))),
    'GaussianMixtureRegression': (lambda: GaussianMixtureRegression([0], n_components=2, random_state=0),
                                  lambda m: m.predict(np.zeros((1, 1)))),
    'MLPBaseline': (lambda: MLPBaseline([0], hidden_layer_sizes=(3,), random_state=0),
                    lambda m: m.predict(np.zeros((1, 1)))),
    'PatternCoder': (lambda: PatternCoder(neurons=3, n_extra=1), lambda m: m.encode(np.zeros((1, 15)), np.zeros((1, 4)))),
    'EyeArmModel': (lambda: EyeArmModel(n_units=7, offset_inputs=True, random_state=4),
                    lambda m: m.recall(np.zeros((1, 2)), np.zeros((1, 4)), np.zeros((1, 4)))),
}


def _same(a, b):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    if hasattr(a, '__dict__') and type(a) is type(b) and not isinstance(a, type):
        return vars(a) == vars(b)
    return a == b


@pytest.mark.parametrize('name', list(ESTIMATORS))
def test_parameters_are_the_init_arguments_and_clone_keeps_them(name):
    make, _ = ESTIMATORS[name]
    est = make()
    assert isinstance(est, BaseEstimator)
    init = [p for p in inspect.signature(type(est).__init__).parameters if p != 'self']
    params = est.get_params(deep=False)
    assert sorted(params) == sorted(init)
    twin = clone(est)
    assert type(twin) is type(est) and twin is not est
    for k, v in params.items():
        assert _same(twin.get_params(deep=False)[k], v), k
    changed = clone(est).set_params(random_state=99) if 'random_state' in init else None
    if changed is not None:
        assert changed.random_state == 99 and est.get_params()['random_state'] != 99


@pytest.mark.parametrize('name', list(ESTIMATORS))
def test_an_unfitted_estimator_raises_the_one_not_fitted_error(name):
    make, use = ESTIMATORS[name]
    with pytest.raises(NotFittedError, match='not fitted yet'):
        use(make())


def test_fit_takes_data_only():
    """Configuration such as the vergence geometry, warm start and the mixture's start goes in __init__."""
    for cls in (RpropMLP, FoveationController, NeuralGas, MixtureOfPPCA, AbstractRNN, LookUpTable,
                GaussianMixtureRegression, MLPBaseline, EyeArmModel):
        fit_args = [p for p in inspect.signature(cls.fit).parameters if p != 'self']
        assert len(fit_args) <= 2 and set(fit_args) <= {'X', 'y', 'data'}, (cls.__name__, fit_args)


def test_a_warm_start_continues_from_the_weights_it_has():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 6))
    Y = np.stack([np.sin(X[:, 0]), X[:, 1] * X[:, 2], X[:, 3]], axis=1)
    cold = FoveationController(SV, n_hidden=6, epochs=30, random_state=0).fit(X, Y)
    first = cold.mlp_.W1_.copy()
    warm = cold.set_params(warm_start=True, epochs=20).fit(X, Y)
    assert warm.mlp_.n_epochs_ == 20
    again = FoveationController(SV, n_hidden=6, epochs=30, random_state=0).fit(X, Y)
    np.testing.assert_array_equal(again.mlp_.W1_, first)        # the same cold start
    assert not np.array_equal(warm.mlp_.W1_, first)              # went on from it
    assert warm.mlp_.training_error_ <= again.mlp_.training_error_


def test_a_controller_without_vergence_geometry_says_so():
    with pytest.raises(ValueError, match='vergence_geometry'):
        FoveationController(n_hidden=2, epochs=1).fit(np.zeros((10, 6)), np.zeros((10, 3)))
