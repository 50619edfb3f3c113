"""Shape pre-processing of the left camera image (paper, figure 4).

red filter -> binomial filter -> four compass edge filters (0, 45, 90 and
135 deg) -> threshold -> number of active edge pixels per orientation.
The four counts are the shape part of the 60-d pattern; how they are
distributed over the orientations tells the brick's orientation in the
image.  The red brick is the only red object, so the red filter removes
everything else.
"""
import cv2
import numpy as np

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


def red_filter(image_rgb):
    """Redness in [0, 1]: how much the red channel exceeds the larger of green and blue."""
    image = np.asarray(image_rgb)
    if image.ndim != 3 or image.shape[2] < 3:
        raise ValueError(f'expected an RGB image of shape (h, w, 3), got shape {image.shape}')
    rgb = image[..., :3].astype(np.float32)
    if image.dtype == np.uint8:
        rgb /= 255.0
    return np.clip(rgb[..., 0] - np.maximum(rgb[..., 1], rgb[..., 2]), 0.0, 1.0)


# Redness of the target's brightest part brought to this level by ``shape_features(..., redness='target')``:
# the ideal robot's brick (0.749 under PyBullet's default light), so its values and the threshold stay as they were.
REFERENCE_REDNESS = 0.75
REDNESS_FLOOR = 0.1        # pixels below it are not the target
REDNESS_QUANTILE = 0.9     # the target's level: this quantile of its pixels' redness
REDNESS_MODES = ('target', 'absolute')


def target_redness(red):
    """The target's own redness level in a redness image: the 90th percentile of the pixels above
    REDNESS_FLOOR (nan when there are none)."""
    on = np.asarray(red)[np.asarray(red) > REDNESS_FLOOR]
    return float(np.quantile(on, REDNESS_QUANTILE)) if on.size else float('nan')


def edge_maps(image_rgb, redness='absolute'):
    """(4, h, w) absolute compass-filter responses of the smoothed red image.

    ``redness='target'``: the red image is first scaled so that the target's own redness level
    (:func:`target_redness`) is REFERENCE_REDNESS: a scene's brightness (a true robot's lighting gain,
    0.85-1.15, and light direction) then no longer scales the responses, nor moves edges across the threshold.
    """
    if redness not in REDNESS_MODES:
        raise ValueError(f'redness must be one of {REDNESS_MODES}, got {redness!r}')
    red = red_filter(image_rgb)
    if redness == 'target':
        level = target_redness(red)
        if np.isfinite(level) and level > 0:
            red = red * np.float32(REFERENCE_REDNESS / level)
    smooth = cv2.sepFilter2D(red, cv2.CV_32F, _BINOMIAL, _BINOMIAL, borderType=cv2.BORDER_REPLICATE)
    return np.stack([np.abs(cv2.filter2D(smooth, cv2.CV_32F, k, borderType=cv2.BORDER_REPLICATE))
                     for k in _COMPASS.values()])


def shape_features(image_rgb, threshold=1.5, redness='absolute'):
    """Four orientation values (0, 45, 90, 135 deg) of an RGB image.

    Pixels whose compass response exceeds ``threshold`` are the active edge
    pixels of that direction; the value is the summed response over them.
    (A step edge answers 9 x its redness contrast in its own direction and
    6 x in the two neighbouring ones, so the ratios of the four sums vary
    smoothly with the edge angle; counting only the strongest direction per
    pixel would lose that and make 15 and 165 deg look alike.)  1.5 keeps
    edges of a brick whose redness is at least about 0.2 after smoothing. ``redness``: 'absolute' (the
    paper's) or 'target' (normalised by the target's own redness level, see :func:`edge_maps`).
    """
    maps = edge_maps(image_rgb, redness)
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
