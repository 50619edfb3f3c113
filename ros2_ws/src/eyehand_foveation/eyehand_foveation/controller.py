"""The foveation controller: a 6-30-3 MLP from gaze and target coordinates to a saccade.

Inputs (the paper's six): pan, tilt, vergence (rad), target x in the left
input image, target x in the right input image, and the combined target y
(mean of left and right y), in input-image pixels. Outputs: change of pan,
tilt and vergence (rad).
"""
import os
from pathlib import Path

import numpy as np

from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from eyehand_common.io import ModelFileError, load_npz, save_npz
from eyehand_description import config

from .reidentification import VerticalDisparity
from .rprop import RpropMLP
from .vergence import SoftwareVergence

KIND = 'foveation_controller'
VERSION = 1
INPUT_NAMES = ('pan', 'tilt', 'vergence', 'target_x_left', 'target_x_right', 'target_y')
OUTPUT_NAMES = ('delta_pan', 'delta_tilt', 'delta_vergence')
# Input images of 256 x 192 inside 320 x 240 camera images: as large as the
# vergence shift allows, so the input images still show most of the table;
# +-32 px of shift admits vergence up to 13 deg (objects down to 0.43 m,
# the table needs 11-19 px).
INPUT_SIZE = (256, 192)


def data_dir():
    """``$EYEHAND_DATA_DIR``, else ``data/`` at the repository root (a source checkout), else ``./data/``."""
    env = os.environ.get('EYEHAND_DATA_DIR')
    if env:
        return Path(env)
    # source checkout: <repo>/ros2_ws/src/eyehand_foveation/eyehand_foveation/controller.py
    here = Path(__file__).resolve()
    if len(here.parents) > 4 and here.parents[3].name == 'ros2_ws':
        return here.parents[4] / 'data'
    return Path.cwd() / 'data'


def robot_dir(robot=config.DEFAULT_ROBOT_SEED):
    """The folder of the models learned on the robot named ``robot`` (a true robot's seed, or 'ideal'):
    ``data/robot_<seed>/``; ``data/`` itself for the ideal robot (the files of the earlier results)."""
    return data_dir() if str(robot) == 'ideal' else data_dir() / f'robot_{robot}'


def default_model_path(robot=config.DEFAULT_ROBOT_SEED):
    """The controller learned on ``robot``: ``robot_dir(robot)/foveation_controller.npz``."""
    return robot_dir(robot) / 'foveation_controller.npz'


def controller_inputs(pan, tilt, vergence, x_left, x_right, y_left, y_right):
    """The six controller inputs, (n, 6), combining the left and right height into one value."""
    cols = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (pan, tilt, vergence, x_left, x_right,
                                                                       0.5 * (np.asarray(y_left, dtype=float)
                                                                              + np.asarray(y_right, dtype=float)))))
    return np.stack([c.ravel() for c in cols], axis=1)


class FoveationController(BaseEstimator):
    """The MLP plus the software-vergence geometry (``SoftwareVergence``) of its input images.

    With ``warm_start=True`` a fitted controller continues training from its weights. It keeps the
    ``vertical_disparity`` of its cameras (a fitted ``VerticalDisparity``, learned from the same collection;
    None: row-aligned cameras) in its file, for the vision that finds a target's partner on a true robot.
    ``early_stopping``, ``validation_fraction``, ``n_iter_no_change``, ``tol`` and ``blas_threads`` are
    :class:`RpropMLP`'s (without early stopping: exactly ``epochs`` epochs on all samples).
    """

    def __init__(self, vergence_geometry=None, n_hidden=30, epochs=12000, variant='irprop+', random_state=None,
                 progress=False, warm_start=False, vertical_disparity=None, early_stopping=False,
                 validation_fraction=0.1, n_iter_no_change=500, tol=1e-4, blas_threads=1):
        self.vergence_geometry = vergence_geometry
        self.vertical_disparity = vertical_disparity
        self.n_hidden = n_hidden
        self.epochs = epochs
        self.variant = variant
        self.random_state = random_state
        self.progress = progress
        self.warm_start = warm_start
        self.early_stopping = early_stopping
        self.validation_fraction = validation_fraction
        self.n_iter_no_change = n_iter_no_change
        self.tol = tol
        self.blas_threads = blas_threads

    def _mlp_params(self):
        return dict(epochs=self.epochs, progress=self.progress, early_stopping=self.early_stopping,
                    validation_fraction=self.validation_fraction, n_iter_no_change=self.n_iter_no_change,
                    tol=self.tol, blas_threads=self.blas_threads)

    def fit(self, X, y):
        if self.vergence_geometry is None:
            raise ValueError('FoveationController needs vergence_geometry (the SoftwareVergence of its input '
                             'images) to be fitted')
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != len(INPUT_NAMES):
            raise ValueError(f'got {X.shape[-1] if X.ndim else 0} features, expected {len(INPUT_NAMES)}')
        if self.warm_start and hasattr(self, 'mlp_'):
            self.mlp_.set_params(warm_start=True, **self._mlp_params())
            if self.random_state is not None:
                self.mlp_.set_params(random_state=self.random_state)
            self.mlp_.fit(X, y)
        else:
            self.mlp_ = RpropMLP(n_hidden=self.n_hidden, variant=self.variant, random_state=self.random_state,
                                 **self._mlp_params()).fit(X, y)
        self.vergence_geometry_ = self.vergence_geometry
        self.vertical_disparity_ = self.vertical_disparity
        m = self.mlp_
        self.info_ = {'training_error': m.training_error_, 'epochs': m.n_epochs_,
                      'training_time_s': m.training_time_s_, 'samples': len(X),
                      # nan without early stopping (a file keeps no None)
                      'validation_error': np.nan if m.validation_error_ is None else m.validation_error_,
                      'validation_samples': m.n_validation_samples_, 'best_epoch': m.best_epoch_,
                      'stopped_early': bool(m.stopped_early_)}
        return self

    def _check_fitted(self):
        check_is_fitted(self, 'mlp_')

    def predict(self, X):
        self._check_fitted()
        return self.mlp_.predict(X)

    def saccade(self, pan, tilt, vergence, x_left, x_right, y_left, y_right):
        """(delta_pan, delta_tilt, delta_vergence) arrays for one or many gazes."""
        out = self.predict(controller_inputs(pan, tilt, vergence, x_left, x_right, y_left, y_right))
        return out[:, 0], out[:, 1], out[:, 2]

    def to_arrays(self, **metadata):
        """The fitted controller as named arrays (its file's contents; an eye-arm model file embeds them)."""
        self._check_fitted()
        g = self.vergence_geometry_
        geometry = np.array([g.camera_size[0], g.camera_size[1], g.fx, g.cx, g.cy, g.input_size[0], g.input_size[1]])
        info = {f'info_{k}': np.asarray(v) for k, v in {**self.info_, **metadata}.items()}
        rows = {} if self.vertical_disparity_ is None else self.vertical_disparity_.to_arrays()
        return {**self.mlp_.state_arrays(), 'vergence_geometry': geometry,
                'n_hidden': np.asarray(self.mlp_.W1_.shape[1]), **rows, **info}

    def save(self, path, **metadata):
        return save_npz(path, KIND, VERSION, **self.to_arrays(**metadata))

    @classmethod
    def load(cls, path):
        """The controller saved at ``path``; ModelFileError (one line: the file, the reason, the
        command that makes a good one) when it is missing, damaged or not a controller."""
        path = os.fspath(path)
        remedy = f'train_foveation --output {path}'
        arrays = load_npz(path, KIND, VERSION, required=('W1_', 'vergence_geometry'), remedy=remedy)
        try:
            return cls.from_arrays(arrays)
        except (KeyError, ValueError, TypeError, IndexError, OverflowError) as exc:
            raise ModelFileError(f'{path}: damaged {KIND!r} file ({" ".join(str(exc).split())[:80]}); make a good '
                                 f'one with: {remedy}') from None

    @classmethod
    def from_arrays(cls, arrays):
        """The controller of :meth:`to_arrays`'s arrays; ValueError/KeyError when they are not one."""
        mlp = RpropMLP.from_state_arrays(arrays)
        if mlp.W1_.ndim != 2 or mlp.W1_.shape[0] != len(INPUT_NAMES) or mlp.W2_.shape[1] != len(OUTPUT_NAMES):
            raise ValueError(f'network is {"-".join(str(n) for n in mlp.W1_.shape + mlp.W2_.shape[1:])}, '
                             f'expected {len(INPUT_NAMES)}-n-{len(OUTPUT_NAMES)}')
        W, H, fx, cx, cy, w, h = (float(v) for v in np.asarray(arrays['vergence_geometry']).ravel())
        geometry = SoftwareVergence((int(W), int(H)), fx, cx, cy, (int(w), int(h)))
        rows = VerticalDisparity.from_arrays(arrays)
        model = cls(vergence_geometry=geometry, n_hidden=mlp.W1_.shape[1], vertical_disparity=rows)
        model.mlp_ = mlp
        model.vergence_geometry_ = geometry
        model.vertical_disparity_ = rows
        model.info_ = {k[5:]: arrays[k].item() if np.ndim(arrays[k]) == 0 else arrays[k]
                       for k in arrays if k.startswith('info_')}
        return model
