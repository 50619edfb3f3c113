"""Topological (population) coding of the eye-arm pattern vector.

Each of the 14 variables (6 pre-grasp angles, 6 grasp angles, pan, tilt) is
coded by four Gaussian neurons whose centres are equally spaced over the
variable's range ``[low, high]``:

    c_k = low + k (high - low) / 3,   k = 0..3
    a_k = exp(-(v - c_k)^2 / (2 sigma^2)),   sigma = width * (high - low) / 3

(``width`` = 1 by default: the tuning width equals the spacing of the
centres).  Decoding fits a Gaussian of that width to the four activations:
``ln a_k + c_k^2 / (2 sigma^2) = alpha + v c_k / sigma^2`` is linear in
``(alpha, v)``; it is solved by least squares weighted by ``a_k^2`` (the
log of a small activation carries little information), which is exact for
noise-free activations.

The range of each variable is where the training data live (the data range,
padded by ``margin`` = 2% of its span on both sides), not the joint limits.
Wrapping angles: the wrist roll and tool roll joints (4 and 6) have limits
of exactly +-pi and inverse kinematics returns them wrapped into [-pi, pi).
For a facing-down grasp the wrist roll is 0 or -pi (the approach axis lies
in the arm plane), the tool roll covers the whole circle.  Nothing is
unwrapped: the cut at +-pi is the joints' limit, so +179 deg and -179 deg
are two different postures (the linear joint path from home differs by a
full turn) and the two sides stay far apart in pattern space, where the
abstract RNN treats them like two branches of the one-to-many mapping.
Decoded angles are wrapped back into [-pi, pi) (:mod:`eyehand_grasp.model`).
Optionally (``n_extra``) more input variables follow pan and tilt, coded the
same way: with the learned gaze, the target's remaining offset in both input
images (x and y, left and right, px from the centre) as the saccade loop
measured it at the end of the foveation; the model learns what they mean.
The 4 shape values are appended, with ``shape_shares`` (off by default) as
shares of their total (``shape_features.orientation_shares``: a scene's
brightness scales the four sums alike; the paper appends the sums, which on
a robot with per-scene lighting carry the lighting gain into the pattern),
and every one of the 60 dimensions is then divided by its standard
deviation over the training patterns (``scale_``), as in the paper.
"""
import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from .shape_features import orientation_shares

NEURONS_PER_VARIABLE = 4


def _check_2d(values, columns, what):
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[None, :]
    if values.ndim != 2 or values.shape[1] != columns:
        raise ValueError(f'{what}: got {values.shape[-1] if values.ndim else 0} columns, expected {columns}')
    return values


class PopulationCode:
    """Four (``neurons``) Gaussian neurons per variable over given ranges."""

    def __init__(self, low, high, neurons=NEURONS_PER_VARIABLE, width=1.0):
        self.low = np.atleast_1d(np.asarray(low, dtype=float))
        self.high = np.atleast_1d(np.asarray(high, dtype=float))
        if self.low.shape != self.high.shape:
            raise ValueError(f'low has {self.low.size} values, high has {self.high.size}')
        if np.any(self.high <= self.low):
            raise ValueError('every range needs high > low')
        if neurons < 3:
            raise ValueError(f'decoding a Gaussian needs at least 3 neurons per variable, got {neurons}')
        self.neurons = int(neurons)
        self.width = float(width)
        steps = np.arange(self.neurons) / (self.neurons - 1)
        self.centres = self.low[:, None] + steps[None, :] * (self.high - self.low)[:, None]
        self.sigma = self.width * (self.high - self.low) / (self.neurons - 1)

    @property
    def n_variables(self):
        return self.low.size

    @property
    def n_codes(self):
        return self.low.size * self.neurons

    def encode(self, values):
        """(n, n_variables) values -> (n, n_variables * neurons) activations."""
        values = _check_2d(values, self.n_variables, 'PopulationCode.encode')
        diff = values[:, :, None] - self.centres[None]
        return np.exp(-0.5 * (diff / self.sigma[None, :, None]) ** 2).reshape(len(values), -1)

    def decode(self, activations, clip=True):
        """(n, n_variables * neurons) activations -> (n, n_variables) values.

        With ``clip`` the result is limited to ``[low - spacing, high + spacing]``
        (a recalled activation pattern far off any Gaussian can otherwise give
        an arbitrary vertex).
        """
        activations = _check_2d(activations, self.n_codes, 'PopulationCode.decode')
        a = np.clip(activations.reshape(len(activations), self.n_variables, self.neurons), 1e-12, None)
        c = self.centres[None]
        s2 = (self.sigma ** 2)[None, :, None]
        target = np.log(a) + c ** 2 / (2 * s2)
        w = a ** 2
        # weighted least squares for target = alpha + beta * c; v = beta * sigma^2
        sw = w.sum(-1)
        mc = (w * c).sum(-1) / sw
        mt = (w * target).sum(-1) / sw
        cov = (w * (c - mc[..., None]) * (target - mt[..., None])).sum(-1)
        var = (w * (c - mc[..., None]) ** 2).sum(-1)
        values = cov / np.maximum(var, 1e-300) * self.sigma[None] ** 2
        # nearly all weight on one neuron: the slope is undetermined, take that neuron's centre
        degenerate = var < 1e-12 * (self.high - self.low)[None] ** 2
        if np.any(degenerate):
            values = np.where(degenerate, mc, values)
        if clip:
            spacing = (self.high - self.low) / (self.neurons - 1)
            values = np.clip(values, self.low - spacing, self.high + spacing)
        return values


class PatternCoder(BaseEstimator):
    """The 60-d pattern: 14 coded variables (56 values) + 4 shape values, unit variance.

    Column layout of the raw variables (``fit``/``encode`` input, n x (14 + n_extra)):
    pre-grasp angles 0-5, grasp angles 6-11, pan 12, tilt 13, then the ``n_extra``
    further input variables.  The coded pattern keeps that order (4 neurons
    each), then the shape values.
    """

    n_angles = 12
    n_shape = 4

    def __init__(self, neurons=NEURONS_PER_VARIABLE, width=1.0, margin=0.02, n_extra=0, shape_shares=False):
        self.neurons = neurons
        self.width = width
        self.margin = margin
        self.n_extra = n_extra
        self.shape_shares = shape_shares

    @property
    def n_variables(self):
        return 14 + int(self.n_extra)

    @property
    def n_features(self):
        return self.n_variables * self.neurons + self.n_shape

    @property
    def input_columns(self):
        """Pattern columns of the clamped inputs: pan, tilt (and the extra inputs) and shape."""
        n, v = self.neurons, self.n_variables
        return np.r_[12 * n:v * n, v * n:v * n + self.n_shape]

    @property
    def output_columns(self):
        """Pattern columns of the free outputs: the 12 coded angles."""
        return np.arange(12 * self.neurons)

    def fit(self, variables, shape):
        variables = _check_2d(variables, self.n_variables, 'PatternCoder.fit variables')
        shape = _check_2d(shape, self.n_shape, 'PatternCoder.fit shape')
        if len(variables) != len(shape) or len(variables) < 2:
            raise ValueError(f'need >= 2 patterns and as many shape rows: got {len(variables)} and {len(shape)}')
        low, high = variables.min(0), variables.max(0)
        span = np.maximum(high - low, 1e-6)
        self.low_ = low - self.margin * span
        self.high_ = high + self.margin * span
        self.code_ = PopulationCode(self.low_, self.high_, self.neurons, self.width)
        raw = self._raw(variables, shape)
        self.scale_ = np.maximum(raw.std(0), 1e-9)
        return self

    def _check_fitted(self):
        check_is_fitted(self, 'scale_')

    def _shape(self, shape):
        return orientation_shares(shape) if self.shape_shares else shape

    def _raw(self, variables, shape):
        return np.hstack([self.code_.encode(variables), self._shape(shape)])

    def encode(self, variables, shape):
        """(n, 14 + n_extra) variables and (n, 4) shape values -> (n, 60 + 4 n_extra) scaled patterns."""
        self._check_fitted()
        variables = _check_2d(variables, self.n_variables, 'PatternCoder.encode variables')
        shape = _check_2d(shape, self.n_shape, 'PatternCoder.encode shape')
        return self._raw(variables, shape) / self.scale_

    def encode_inputs(self, pan_tilt, shape, extra=None):
        """(n, 2) pan/tilt, (n, 4) shape (and (n, n_extra) extra inputs) -> (n, 12 + 4 n_extra) scaled
        input dimensions."""
        self._check_fitted()
        pan_tilt = _check_2d(pan_tilt, 2, 'PatternCoder.encode_inputs pan_tilt')
        shape = _check_2d(shape, self.n_shape, 'PatternCoder.encode_inputs shape')
        if self.n_extra:
            if extra is None:
                raise ValueError(f'this coder takes {self.n_extra} extra inputs (the target\'s image offsets) '
                                 f'besides pan, tilt and shape; none given')
            pan_tilt = np.hstack([pan_tilt, _check_2d(extra, self.n_extra, 'PatternCoder.encode_inputs extra')])
        elif extra is not None:
            raise ValueError('this coder takes no extra inputs (fitted on pan, tilt and shape only)')
        sub = PopulationCode(self.low_[12:], self.high_[12:], self.neurons, self.width)
        return np.hstack([sub.encode(pan_tilt), self._shape(shape)]) / self.scale_[self.input_columns]

    def decode_angles(self, outputs):
        """(n, 48) scaled output dimensions -> (n, 12) angles (pre-grasp 0-5, grasp 6-11)."""
        self._check_fitted()
        outputs = _check_2d(outputs, 12 * self.neurons, 'PatternCoder.decode_angles')
        sub = PopulationCode(self.low_[:12], self.high_[:12], self.neurons, self.width)
        return sub.decode(outputs * self.scale_[self.output_columns])

    def state(self):
        self._check_fitted()
        return {'coder_low': self.low_, 'coder_high': self.high_, 'coder_scale': self.scale_,
                'coder_params': np.array([self.neurons, self.width, self.margin, self.n_extra,
                                          float(bool(self.shape_shares))], dtype=float)}

    @classmethod
    def from_state(cls, arrays):
        params = [float(v) for v in arrays['coder_params']]
        neurons, width, margin = params[:3]
        n_extra = int(params[3]) if len(params) > 3 else 0   # files from before the extra inputs: none
        shares = bool(params[4]) if len(params) > 4 else False   # files from before the shares: the sums
        coder = cls(int(neurons), width, margin, n_extra, shares)
        coder.low_ = np.asarray(arrays['coder_low'], dtype=float)
        coder.high_ = np.asarray(arrays['coder_high'], dtype=float)
        coder.scale_ = np.asarray(arrays['coder_scale'], dtype=float)
        coder.code_ = PopulationCode(coder.low_, coder.high_, coder.neurons, coder.width)
        return coder
