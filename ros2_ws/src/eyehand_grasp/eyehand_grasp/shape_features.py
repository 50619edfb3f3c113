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


def edge_maps(image_rgb):
    """(4, h, w) absolute compass-filter responses of the smoothed red image."""
    red = red_filter(image_rgb)
    smooth = cv2.sepFilter2D(red, cv2.CV_32F, _BINOMIAL, _BINOMIAL, borderType=cv2.BORDER_REPLICATE)
    return np.stack([np.abs(cv2.filter2D(smooth, cv2.CV_32F, k, borderType=cv2.BORDER_REPLICATE))
                     for k in _COMPASS.values()])


def shape_features(image_rgb, threshold=1.5):
    """Four orientation values (0, 45, 90, 135 deg) of an RGB image.

    Pixels whose compass response exceeds ``threshold`` are the active edge
    pixels of that direction; the value is the summed response over them.
    (A step edge answers 9 x its redness contrast in its own direction and
    6 x in the two neighbouring ones, so the ratios of the four sums vary
    smoothly with the edge angle; counting only the strongest direction per
    pixel would lose that and make 15 and 165 deg look alike.)  1.5 keeps
    edges of a brick whose redness is at least about 0.2 after smoothing.
    """
    maps = edge_maps(image_rgb)
    return np.where(maps > threshold, maps, 0.0).reshape(4, -1).sum(1).astype(float)
