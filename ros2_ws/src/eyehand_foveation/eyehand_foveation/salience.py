"""Salience gated by a goal category (numpy/OpenCV, no ROS).

A hue filter in HSV for the goal colour (``ColourGate``), weighted by
saturation; the most salient blob of that colour (``blobs``) is the
foveation target.

Coordinates are continuous pixel coordinates: the centre of pixel
(row i, column j) is at (x, y) = (j + 0.5, i + 0.5), the convention of the
pinhole camera model (``u = f_x X / Z + c_x`` with ``c_x = width / 2``).
"""
import math
from dataclasses import dataclass

import cv2
import numpy as np

from eyehand_description import config


def _hue_deg(rgb):
    r, g, b = (float(c) for c in rgb[:3])
    hsv = cv2.cvtColor(np.array([[[r, g, b]]], dtype=np.float32), cv2.COLOR_RGB2HSV)[0, 0]
    return float(hsv[0]), float(hsv[1])


def default_palette():
    """Colour names of the simulated scene: the brick's red and the other objects' colours."""
    palette = {'red': config.BRICK_RGBA}
    palette.update(config.OBJECT_COLOURS)
    return palette


def check_image(image, name='image', shape=None):
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f'{name}: expected an H x W x 3 uint8 RGB image, got shape {image.shape} dtype {image.dtype}')
    if shape is not None and image.shape[:2] != tuple(shape):
        raise ValueError(f'{name}: got {image.shape[1]} x {image.shape[0]} pixels, expected {shape[1]} x {shape[0]}')
    return image


class ColourGate:
    """Hue-based colour filters for the goal categories of a palette.

    A chromatic colour accepts pixels whose hue lies within ``hue_tolerance``
    of its palette hue, capped at half the distance to the nearest other
    palette hue (so the filters never overlap), with saturation and value
    above the minimums. An achromatic palette entry (saturation below 0.2,
    e.g. white) accepts low-saturation pixels brighter than
    ``min_white_value``.
    """

    def __init__(self, palette=None, hue_tolerance_deg=20.0, min_saturation=0.45, min_value=0.20,
                 max_white_saturation=0.12, min_white_value=0.80):
        self.palette = palette
        self.hue_tolerance_deg = hue_tolerance_deg
        self.min_saturation = min_saturation
        self.min_value = min_value
        self.max_white_saturation = max_white_saturation
        self.min_white_value = min_white_value
        palette = default_palette() if palette is None else palette
        hues = {}
        for name, rgba in palette.items():
            hue, sat = _hue_deg(rgba)
            hues[name] = hue if sat >= 0.2 else None
        self.hues_ = hues
        self.tolerance_ = {}
        for name, hue in hues.items():
            if hue is None:
                continue
            others = [abs((hue - h + 180.0) % 360.0 - 180.0) for n, h in hues.items() if n != name and h is not None]
            self.tolerance_[name] = min([self.hue_tolerance_deg] + [d / 2.0 for d in others])

    @property
    def colours(self):
        return tuple(self.hues_)

    def check_colour(self, colour):
        if colour not in self.hues_:
            raise ValueError(f'unknown colour {colour!r}; known colours: {", ".join(self.hues_)}')

    def mask(self, image, colour):
        """uint8 mask (0/255) of the pixels of ``colour`` in an RGB image."""
        self.check_colour(colour)
        hsv = cv2.cvtColor(check_image(image), cv2.COLOR_RGB2HSV_FULL)  # hue 0..255 for 0..360 deg
        hue = self.hues_[colour]
        if hue is None:
            return cv2.inRange(hsv, (0, 0, int(round(self.min_white_value * 255))),
                               (255, int(round(self.max_white_saturation * 255)), 255))
        s_min = int(round(self.min_saturation * 255))
        v_min = int(round(self.min_value * 255))
        tol = self.tolerance_[colour]
        lo = (hue - tol) % 360.0 * 256.0 / 360.0
        hi = (hue + tol) % 360.0 * 256.0 / 360.0
        lo_i, hi_i = int(math.ceil(lo)), int(math.floor(hi))
        if lo_i <= hi_i:
            return cv2.inRange(hsv, (lo_i, s_min, v_min), (hi_i, 255, 255))
        return cv2.inRange(hsv, (lo_i, s_min, v_min), (255, 255, 255)) | cv2.inRange(hsv, (0, s_min, v_min),
                                                                                     (hi_i, 255, 255))

    def salience(self, image, colour):
        """Goal-gated salience map: saturation (0..1) inside the colour's mask, zero elsewhere."""
        hsv = cv2.cvtColor(check_image(image), cv2.COLOR_RGB2HSV_FULL)
        sat = hsv[:, :, 1].astype(np.float32) / 255.0
        if self.hues_.get(colour, 0.0) is None:
            sat = hsv[:, :, 2].astype(np.float32) / 255.0
        return np.where(self.mask(image, colour) > 0, sat, np.float32(0.0))


@dataclass
class Blob:
    x: float        # centroid, continuous pixel coordinates
    y: float
    area: int       # pixels
    salience: float
    bbox: tuple     # (x0, y0, width, height) in pixel indices
    label: int


def blobs(salience_map, min_area=4):
    """Connected regions of a salience map, most salient first."""
    mask = (np.asarray(salience_map) > 0).astype(np.uint8)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return [], labels
    sums = np.bincount(labels.ravel(), weights=np.asarray(salience_map, dtype=np.float64).ravel(), minlength=n)
    found = []
    for i in range(1, n):
        area = int(stats[i, cv2.CC_STAT_AREA])
        if area < min_area:
            continue
        found.append(Blob(float(centroids[i, 0]) + 0.5, float(centroids[i, 1]) + 0.5, area, float(sums[i]),
                          tuple(int(v) for v in stats[i, :4]), i))
    found.sort(key=lambda b: -b.salience)
    return found, labels
