"""The eye-arm model: pattern coding + abstract RNN, as the grasp node uses it.

``EyeArmModel.predict_postures(pan, tilt, left_image)`` computes the shape
features of the left image, clamps (pan, tilt, shape) in the abstract RNN
and decodes the recalled 48 output values into the 6 pre-grasp and 6 grasp
joint angles.  Decoded angles are wrapped into [-pi, pi) and clipped to the
joint limits (forward kinematics is periodic, so wrapping changes no pose).

With ``gaze_input='controller'`` (learned-gaze patterns only) the pan and tilt the model learns and is
queried with are the foveation controller's estimate of the exact fixation
(:mod:`eyehand_grasp.fixation`): the reported pan/tilt where the foveation
ended plus the controller's saccade for the target's remaining offset
(``offsets``) at the ``vergence`` it ended with. The controller the patterns
were made with is part of the model (``fixation_controller``, saved in the
model file): the same weights at training and at run time.

With ``offset_inputs`` (learned-gaze patterns only) the target's remaining
offset in both input images at the end of the foveation (``target_offset``:
x left, y left, x right, y right, input-image px from the centre) is a
further clamped input, population-coded like pan and tilt; queries then
need it too (``offsets``).

:func:`select_complexity` chooses the principal directions per unit and the
variance floor of the mixture (``n_principal``, ``min_variance``) by the
likelihood of held-out patterns: the patterns of a fifth of the placements
are kept out, every candidate is fitted on the rest, and the one under which
the held-out patterns are likeliest is fitted on all of them. The paper
fixed 3 directions by hand.

Model file: ``eyehand_common.io`` kind ``'abstract_rnn'``, holding the
coder's ranges and scales, the density model of the RNN and the image
settings the shape features were computed with (``camera_mode``,
``image_size``, ``shape_threshold``); an image of another size is refused,
since the edge sums scale with it.
"""
import json
import os

import numpy as np
from sklearn.base import BaseEstimator, clone
from sklearn.model_selection import GroupShuffleSplit, ParameterGrid
from sklearn.utils.validation import check_is_fitted

from eyehand_common.io import ModelFileError, load_npz, save_npz
from eyehand_common.seeds import check_random_state
from eyehand_description import joints

from eyehand_foveation.controller import FoveationController

from .abstract_rnn import AbstractRNN
from .coding import PatternCoder
from .fixation import GAZE_INPUTS, controller_fixation, with_gaze_input
from .shape_features import shape_features

MODEL_KIND = 'abstract_rnn'
MODEL_VERSION = 1


def angles_to_postures(angles):
    """(n, 12) decoded angles -> wrapped and clipped pre-grasp (n, 6) and grasp (n, 6) postures."""
    angles = joints.wrap_angle(angles)
    limits = joints.JOINT_LIMITS
    pre = np.clip(angles[:, :6], limits[:, 0], limits[:, 1])
    grasp = np.clip(angles[:, 6:], limits[:, 0], limits[:, 1])
    return pre, grasp


OFFSET_NAMES = ('x_left', 'y_left', 'x_right', 'y_right')


def pattern_variables(data, offset_inputs=False):
    """(n, 14) raw variables (pre-grasp, grasp, pan, tilt) of a grasp_patterns data dict; with
    ``offset_inputs`` (n, 18): the target's four image offsets appended."""
    columns = [data['pre_grasp_postures'], data['grasp_postures'], data['pan_tilt']]
    if offset_inputs:
        if 'target_offset' not in data:
            raise ValueError("offset inputs need learned-gaze patterns (gaze 'learned' stores target_offset); "
                             "these patterns have none")
        columns.append(data['target_offset'])
    return np.hstack(columns)


# the candidates of select_complexity: the paper's 3 directions and more, under three variance floors (of the
# scaled coded patterns, variance 1 per dimension); directions whose variance is at the floor change nothing
COMPLEXITY_GRID = {'n_principal': (3, 6, 10), 'min_variance': (1e-4, 1e-3, 3e-3)}
VALIDATION_SHARE = 0.2


def pattern_rows(data, rows):
    """The patterns ``rows`` of a grasp_patterns data dict: its per-pattern arrays indexed, the rest as they are."""
    n = len(data['grasp_postures'])
    return {k: v[rows] if isinstance(v, np.ndarray) and v.ndim and len(v) == n else v for k, v in data.items()}


def validation_split(data, share=VALIDATION_SHARE, random_state=None):
    """(fitting rows, held-out rows) of a grasp_patterns data dict: the patterns of ``share`` of the placements
    held out, a placement's two solutions on the same side."""
    n = len(data['grasp_postures'])
    groups = np.asarray(data['placement']) if 'placement' in data else np.arange(n)
    seed = None if random_state is None else int(check_random_state(random_state).integers(2 ** 31))
    return next(GroupShuffleSplit(n_splits=1, test_size=share, random_state=seed).split(np.zeros(n), groups=groups))


def select_complexity(model, data, grid=COMPLEXITY_GRID, share=VALIDATION_SHARE, random_state=None):
    """The parameters of ``grid`` (of an unfitted EyeArmModel ``model``) under which the held-out patterns of
    :func:`validation_split` are likeliest, and a table of every candidate's held-out mean log-likelihood
    (list of dicts, the parameters and ``validation_log_likelihood``). Each candidate is a clone of ``model``
    fitted on the other patterns, with no more units than they are; ``model`` itself is not fitted."""
    fit_rows, held_rows = validation_split(data, share, random_state)
    fitting, held_out = pattern_rows(data, fit_rows), pattern_rows(data, held_rows)
    table = []
    for params in ParameterGrid(grid):
        # clone() would give an unfitted copy of the foveation controller: the fitted one goes with every candidate
        candidate = clone(model).set_params(n_units=min(model.n_units, len(fit_rows)),
                                            fixation_controller=model.fixation_controller, **params).fit(fitting)
        table.append({**params, 'validation_log_likelihood': candidate.score(held_out)})
    best = max(table, key=lambda row: row['validation_log_likelihood'])
    return {k: best[k] for k in grid}, table


class EyeArmModel(BaseEstimator):
    def __init__(self, n_units=160, n_principal=3, ng_steps_per_sample=20, em_max_iter=100, em_tol=1e-5,
                 min_variance=1e-4, offset_inputs=False, shape_shares=False, gaze_input='reported',
                 fixation_controller=None, random_state=None):
        self.n_units = n_units
        self.n_principal = n_principal
        self.ng_steps_per_sample = ng_steps_per_sample
        self.em_max_iter = em_max_iter
        self.em_tol = em_tol
        self.min_variance = min_variance
        self.offset_inputs = offset_inputs
        self.shape_shares = shape_shares
        self.gaze_input = gaze_input
        self.fixation_controller = fixation_controller
        self.random_state = random_state

    def fit(self, data):
        """Fit on a grasp_patterns data dict (see :mod:`eyehand_experiments.grasp_collection`); with
        ``gaze_input='controller'`` its pan/tilt are the reported ones (or already the fixation estimate,
        as :func:`~eyehand_grasp.fixation.with_gaze_input` gives them: 'reported_pan_tilt' kept)."""
        if self.gaze_input not in GAZE_INPUTS:
            raise ValueError(f'gaze_input must be one of {GAZE_INPUTS}, got {self.gaze_input!r}')
        data = self._with_gaze_input(data, self.fixation_controller)
        variables = pattern_variables(data, self.offset_inputs)
        self.coder_ = PatternCoder(n_extra=len(OFFSET_NAMES) if self.offset_inputs else 0,
                                   shape_shares=self.shape_shares).fit(variables, data['shape'])
        patterns = self.coder_.encode(variables, data['shape'])
        self.rnn_ = AbstractRNN(self.coder_.input_columns, self.n_units, self.n_principal,
                                ng_steps_per_sample=self.ng_steps_per_sample, em_max_iter=self.em_max_iter,
                                em_tol=self.em_tol, min_variance=self.min_variance,
                                random_state=check_random_state(self.random_state)).fit(patterns)
        self.image_settings_ = {k: _plain(data[k]) for k in ('camera_mode', 'image_size', 'shape_threshold')}
        # where the gaze of the patterns came from (absent in files collected before the learned gaze)
        self.image_settings_.update({k: _plain(data[k]) for k in ('gaze', 'robot_seed') if k in data})
        # how the shape features were computed (files from before: the paper's absolute redness)
        self.image_settings_['shape_redness'] = _plain(data['shape_redness']) if 'shape_redness' in data else 'absolute'
        self.fixation_controller_ = self.fixation_controller if self.gaze_input == 'controller' else None
        return self

    def _check_fitted(self):
        check_is_fitted(self, 'rnn_')

    def score(self, data):
        """Mean log-likelihood per pattern of a grasp_patterns data dict's coded patterns under the density model
        (with ``gaze_input='controller'``, its pan/tilt are made the fixation estimate as in :meth:`fit`). A model
        fitted here: a loaded one holds no mixing weights."""
        self._check_fitted()
        check_is_fitted(self.rnn_, 'mixture_')
        data = self._with_gaze_input(data, self.fixation_controller_)
        patterns = self.coder_.encode(pattern_variables(data, self.offset_inputs), data['shape'])
        return self.rnn_.mixture_.score(patterns)

    def _with_gaze_input(self, data, controller):
        """``data`` with the pan/tilt this model learns from: the fixation estimate for ``gaze_input='controller'``
        unless the patterns hold it already."""
        if self.gaze_input == 'controller' and 'reported_pan_tilt' not in data:
            return with_gaze_input(data, 'controller', controller)
        return data

    def query_inputs(self, pan_tilt, shape, offsets=None):
        self._check_fitted()
        return self.coder_.encode_inputs(pan_tilt, shape, offsets)

    def recall(self, pan_tilt, shape, offsets=None, exclude_units=()):
        """Batched recall: (n, 2) pan/tilt, (n, 4) shape (and (n, 4) target offsets for a model with offset
        inputs) -> pre-grasp (n, 6), grasp (n, 6), distance, unit; units in ``exclude_units`` do not win."""
        queries = self.query_inputs(pan_tilt, shape, offsets)
        outputs, distance, unit = self.rnn_.recall(queries, exclude=exclude_units)
        pre, grasp = angles_to_postures(self.coder_.decode_angles(outputs))
        return pre, grasp, distance, unit

    def shape_of(self, left_image, colour='red'):
        """Shape features of the ``colour`` object (the goal colour chooses the colour gate)."""
        self._check_fitted()
        image = np.asarray(left_image)
        width, height = self.image_settings_['image_size']
        if image.ndim != 3 or image.shape[:2] != (height, width):
            raise ValueError(f'left image is {image.shape[1] if image.ndim > 1 else "?"} x {image.shape[0]} px, '
                             f'the model was trained on {width} x {height} px images')
        return shape_features(image, self.image_settings_['shape_threshold'], colour,
                              redness=self.image_settings_.get('shape_redness', 'absolute'))

    def gaze(self, pan, tilt, offsets=None, vergence=None):
        """(1, 2) pan/tilt the model is queried with: the reported ones, or with ``gaze_input='controller'``
        the controller's fixation estimate for the target's remaining ``offsets`` (x left, y left, x right,
        y right, input-image px from the centre) at ``vergence``."""
        self._check_fitted()
        pan_tilt = np.array([[pan, tilt]], dtype=float)
        if self.fixation_controller_ is None:
            return pan_tilt
        if offsets is None or vergence is None:
            raise ValueError('this model takes the foveation controller\'s fixation estimate: the query needs the '
                             'target\'s remaining offsets and the vergence where the foveation ended')
        return controller_fixation(self.fixation_controller_, pan_tilt, [vergence], np.reshape(offsets, (1, 4)))

    @property
    def input_centre(self):
        """(x, y) centre of the foveation controller's input images (offsets are from it); None without one."""
        self._check_fitted()
        c = self.fixation_controller_
        return None if c is None else tuple(float(v) for v in c.vergence_geometry_.centre)

    def predict_postures(self, pan, tilt, left_image, offsets=None, colour='red', exclude_units=(), vergence=None,
                         shape=None):
        """(pre_grasp_posture (6,), grasp_posture (6,), recall_distance, winning_unit) for one view of the
        ``colour`` brick; units in ``exclude_units`` do not win. ``offsets`` and ``vergence``: the end of
        the foveation, for a model with offset inputs or the controller's gaze input. ``shape``: the view's
        :meth:`shape_of`, when it is known already."""
        shape = self.shape_of(left_image, colour) if shape is None else np.asarray(shape, dtype=float)
        extra = None if offsets is None or not self.offset_inputs else np.asarray(offsets, dtype=float).reshape(1, -1)
        pre, grasp, distance, unit = self.recall(self.gaze(pan, tilt, offsets, vergence), shape[None], extra,
                                                 exclude_units)
        return pre[0], grasp[0], float(distance[0]), int(unit[0])

    @property
    def camera_mode(self):
        self._check_fitted()
        return self.image_settings_['camera_mode']

    def save(self, path):
        self._check_fitted()
        meta = {'image_settings': self.image_settings_,
                'params': {k: getattr(self, k) for k in ('n_units', 'n_principal', 'ng_steps_per_sample',
                                                         'em_max_iter', 'em_tol', 'min_variance', 'offset_inputs',
                                                         'shape_shares', 'gaze_input')}}
        fixation = {} if self.fixation_controller_ is None else \
            {'fixation_' + k: v for k, v in self.fixation_controller_.to_arrays().items()}
        return save_npz(path, MODEL_KIND, MODEL_VERSION, meta=np.array(json.dumps(meta)),
                        **self.coder_.state(), **self.rnn_.to_arrays(), **fixation)

    @classmethod
    def load(cls, path):
        """The model saved at ``path``; ModelFileError (one line: the file, the reason, the command
        that makes a good one) when it is missing, damaged or not an eye-arm model."""
        path = os.fspath(path)
        remedy = f'train_grasp --output {path}'
        required = ('meta', 'coder_low', 'coder_high', 'coder_scale', 'coder_params') + \
            tuple('rnn_' + k for k in AbstractRNN.ARRAY_NAMES)
        arrays = load_npz(path, MODEL_KIND, MODEL_VERSION, required=required, remedy=remedy)
        try:
            meta = json.loads(str(arrays['meta']))
            model = cls(**meta['params'])
            model.image_settings_ = meta['image_settings']
            model.coder_ = PatternCoder.from_state(arrays)
            model.shape_shares = model.coder_.shape_shares   # files from before the shares: the sums
            model.rnn_ = AbstractRNN.from_arrays(arrays)
            model.fixation_controller_ = None
            if model.gaze_input == 'controller':   # files from before the controller's gaze input: 'reported'
                model.fixation_controller_ = FoveationController.from_arrays(
                    {k[len('fixation_'):]: arrays[k] for k in arrays if k.startswith('fixation_')})
                model.fixation_controller = model.fixation_controller_
            if model.rnn_.n_features_in_ != model.coder_.n_features:
                raise ValueError(f'model has {model.rnn_.n_features_in_} features, its coder {model.coder_.n_features}')
            # one recall: arrays of the wrong shape fail here, at load, not on the first grasp
            model.recall(np.zeros((1, 2)), np.zeros((1, 4)),
                         np.zeros((1, model.coder_.n_extra)) if model.coder_.n_extra else None)
        except Exception as exc:   # a damaged file can fail anywhere inside numpy
            raise ModelFileError(f'{path}: damaged {MODEL_KIND!r} file ({type(exc).__name__}: '
                                 f'{" ".join(str(exc).split())[:80]}); make a good one with: {remedy}') from None
        return model


def _plain(value):
    value = np.asarray(value)
    if value.dtype.kind in 'US':
        return str(value)
    if value.ndim == 0:
        return value.item()
    return value.tolist()
