"""Shape pre-processing of the left camera image (paper, figure 4).

colour filter of the goal colour -> binomial filter -> four compass edge
filters (0, 45, 90 and 135 deg) -> threshold -> number of active edge pixels
per orientation. The four counts are the shape part of the 60-d pattern; how
they are distributed over the orientations tells the brick's orientation in
the image. The brick is the only object of its colour (red in the paper), so
the colour filter removes everything else. The filter's colour gate is the
foveation vision's (:class:`eyehand_foveation.salience.ColourGate`): the
grasp node's ``target_colour`` chooses it.
"""
import functools

import cv2
import numpy as np

from eyehand_foveation.salience import ColourGate

# 5x5 binomial kernel (rows of Pascal's triangle), normalised
_BINOMIAL = np.array([1, 4, 6, 4, 1], dtype=np.float32) / 16.0

# Kirsch compass kernels; the response magnitude of a kernel and of its
# opposite direction are the same edge orientation, so four suffice.
_COMPASS = {
    0: np.array([[-3, -3, -3], [0, 0, 0], [3, 3, 3]], dtype=np.float32),      # horizontal edge
    45: np.array([[-3, -3, 0], [-3, 0, 3], [0, 3, 3]], dtype=np.float32),
    90: np.array([[-3, 0, 3], [-3, 0, 3], [-3, 0, 3]], dtype=np.float32),     # vertical edge
    135: np.array([[0, 3, 3], [-3, 0, 3], [-3, -3, 0]], dtype=np.float32),
}
ORIENTATIONS_DEG = tuple(_COMPASS)
_REACH = len(_BINOMIAL) // 2   # pixels the binomial filter spreads an edge


@functools.lru_cache(maxsize=1)
def _default_gate():
    return ColourGate()


def colour_filter(image_rgb, colour='red', gate=None):
    """Strength of the goal colour in [0, 1], near where the colour gate accepts it (``gate``: the foveation
    vision's default ColourGate), zero elsewhere. The strength is the pixel's chroma C (max - min of R, G, B)
    times 1 - d / 60 deg, d the distance of its hue from the colour's palette hue: for red (hue 0) that is the red
    filter of the paper, R - max(G, B), and for any hue the same measure turned round the colour circle. "Near"
    is within the binomial filter's reach of the gate's mask, so that the blended rim of the brick, too pale for
    the gate, still shades its edges while an object of another colour elsewhere adds nothing."""
    image = np.asarray(image_rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f'expected an RGB uint8 image of shape (h, w, 3), got shape {image.shape} dtype {image.dtype}')
    gate = _default_gate() if gate is None else gate
    near = cv2.dilate(gate.mask(image, colour), np.ones((2 * _REACH + 1, 2 * _REACH + 1), np.uint8)) > 0
    rgb = image.astype(np.float32) / 255.0
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    top, bottom = rgb.max(axis=2), rgb.min(axis=2)
    chroma = top - bottom
    hue = gate.hues_[colour]
    if hue is None:     # an achromatic goal (white): its brightness where the gate accepts it
        return np.where(near, bottom, np.float32(0.0))
    with np.errstate(divide='ignore', invalid='ignore'):
        h = np.where(top == r, 60.0 * (g - b) / chroma,
                     np.where(top == g, 60.0 * (b - r) / chroma + 120.0, 60.0 * (r - g) / chroma + 240.0))
    d = np.abs((np.nan_to_num(h) - hue + 180.0) % 360.0 - 180.0).astype(np.float32)
    strength = np.where(d == 0, chroma, chroma * np.clip(1.0 - d / np.float32(60.0), 0.0, 1.0))
    return np.where(near & (chroma > 0), strength, np.float32(0.0)).astype(np.float32)


# Colour strength of the target's brightest part brought to this level by ``shape_features(..., redness='target')``:
# the ideal robot's red brick (0.749 under PyBullet's default light), so its values and the threshold stay as they were.
REFERENCE_REDNESS = 0.75
REDNESS_FLOOR = 0.1        # pixels below it are not the target
REDNESS_QUANTILE = 0.9     # the target's level: this quantile of its pixels' colour strength
REDNESS_MODES = ('target', 'absolute')


def target_redness(red):
    """The target's own level in a colour-strength image (its redness for red): the 90th percentile of the
    pixels above REDNESS_FLOOR (nan when there are none)."""
    on = np.asarray(red)[np.asarray(red) > REDNESS_FLOOR]
    return float(np.quantile(on, REDNESS_QUANTILE)) if on.size else float('nan')


def edge_maps(image_rgb, colour='red', gate=None, redness='absolute'):
    """(4, h, w) absolute compass-filter responses of the smoothed colour-filtered image.

    ``redness='target'``: the colour-strength image is first scaled so that the target's own level
    (:func:`target_redness`) is REFERENCE_REDNESS: a scene's brightness (a true robot's lighting gain,
    0.85-1.15, and light direction) then no longer scales the responses, nor moves edges across the threshold.
    """
    if redness not in REDNESS_MODES:
        raise ValueError(f'redness must be one of {REDNESS_MODES}, got {redness!r}')
    strength = colour_filter(image_rgb, colour, gate)
    if redness == 'target':
        level = target_redness(strength)
        if np.isfinite(level) and level > 0:
            strength = strength * np.float32(REFERENCE_REDNESS / level)
    smooth = cv2.sepFilter2D(strength, cv2.CV_32F, _BINOMIAL, _BINOMIAL, borderType=cv2.BORDER_REPLICATE)
    return np.stack([np.abs(cv2.filter2D(smooth, cv2.CV_32F, k, borderType=cv2.BORDER_REPLICATE))
                     for k in _COMPASS.values()])


def shape_features(image_rgb, threshold=1.5, colour='red', gate=None, redness='absolute'):
    """Four orientation values (0, 45, 90, 135 deg) of the ``colour`` object in an RGB image.

    Pixels whose compass response exceeds ``threshold`` are the active edge
    pixels of that direction; the value is the summed response over them.
    (A step edge answers 9 x its colour contrast in its own direction and
    6 x in the two neighbouring ones, so the ratios of the four sums vary
    smoothly with the edge angle; counting only the strongest direction per
    pixel would lose that and make 15 and 165 deg look alike.)  1.5 keeps
    edges of a brick whose colour strength is at least about 0.2 after smoothing. ``redness``: 'absolute'
    (the paper's) or 'target' (normalised by the target's own level, see :func:`edge_maps`).
    """
    maps = edge_maps(image_rgb, colour, gate, redness)
    return np.where(maps > threshold, maps, 0.0).reshape(4, -1).sum(1).astype(float)


def orientation_shares(values):
    """The four orientation values as shares of their total, (..., 4) -> (..., 4), rows summing to 1.

    A scene's brightness scales every compass response, and so each of the four sums, by the same
    factor (a true robot's lighting gain of 0.85-1.15); their shares do not change with it. How the edge
    energy is spread over the orientations is what tells the brick's orientation. The total (the
    brick's apparent size and contrast) is dropped: where the brick is, pan and tilt say. A row with no
    edge at all stays zero.
    """
    values = np.asarray(values, dtype=float)
    if values.shape[-1:] != (4,):
        raise ValueError(f'expected (..., 4) orientation values, got shape {values.shape}')
    total = values.sum(-1, keepdims=True)
    return np.divide(values, total, out=np.zeros_like(values), where=total > 0)
