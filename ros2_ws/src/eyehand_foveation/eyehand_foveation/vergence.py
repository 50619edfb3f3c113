"""Software vergence (numpy, no ROS).

The cameras are parallel, so vergence is simulated by choosing equal-size
input regions of the left and right camera images, shifted horizontally
inwards by ``shift_px = f_x * tan(vergence / 2)``: the left region is
centred at ``(c_x + shift_px, c_y)`` and the right one at
``(c_x - shift_px, c_y)``. A point straight ahead at distance ``Z`` appears
at ``c_x + f_x b / (2 Z)`` in the left camera (baseline ``b``) and at
``c_x - f_x b / (2 Z)`` in the right one, so it is at the centre of both
input images exactly when ``tan(vergence / 2) = b / (2 Z)``: the angle a
pair of verging eyes would make. Vergence is clamped to the range that
keeps both regions inside the camera images.

Target coordinates in the input images, and the combined height (the mean
of the left and right y); camera coordinates are continuous pixel
coordinates (:mod:`.salience`).
"""
import math

import numpy as np

from .salience import check_image


class SoftwareVergence:
    """Choice of the left and right input regions for a vergence angle (see module docstring).

    ``input_size`` is (width, height) of the input images; the regions are
    vertically centred at ``c_y``.
    """

    def __init__(self, camera_size, fx, cx, cy, input_size):
        self.camera_size = tuple(int(v) for v in camera_size)
        self.fx = float(fx)
        self.cx = float(cx)
        self.cy = float(cy)
        self.input_size = tuple(int(v) for v in input_size)
        W, H = self.camera_size
        w, h = self.input_size
        if not (0 < w <= W and 0 < h <= H):
            raise ValueError(f'input images of {w} x {h} do not fit camera images of {W} x {H}')
        # Both regions inside [0, W]: left edge cx + s - w/2 >= 0 and right edge cx + s + w/2 <= W,
        # and the mirror conditions for the right region at cx - s.
        self.max_shift_px = min(W - self.cx - w / 2.0, self.cx - w / 2.0)
        self.min_shift_px = max(w / 2.0 - self.cx, self.cx + w / 2.0 - W, 0.0)
        if self.max_shift_px < self.min_shift_px:
            raise ValueError(f'no vergence keeps {w}-px-wide input regions inside {W}-px-wide camera images')
        self.vergence_range = (2.0 * math.atan(self.min_shift_px / self.fx), 2.0 * math.atan(self.max_shift_px / self.fx))
        self.y0 = self.cy - h / 2.0

    @property
    def centre(self):
        """Centre of an input image in its own coordinates."""
        return np.array([self.input_size[0] / 2.0, self.input_size[1] / 2.0])

    def clamp(self, vergence):
        return np.clip(vergence, *self.vergence_range)

    def shift_px(self, vergence):
        return self.fx * np.tan(self.clamp(vergence) / 2.0)

    def vergence_for_shift(self, shift_px):
        return 2.0 * np.arctan(np.asarray(shift_px, dtype=float) / self.fx)

    def origins(self, vergence):
        """Continuous (x0_left, x0_right, y0) of the input regions in camera coordinates."""
        s = self.shift_px(vergence)
        w = self.input_size[0] / 2.0
        return self.cx + s - w, self.cx - s - w, self.y0

    def input_centres(self, vergence):
        """Camera coordinates (left_xy, right_xy) of the centres of the input images."""
        x0l, x0r, y0 = self.origins(vergence)
        w, h = self.input_size
        return np.array([x0l + w / 2.0, y0 + h / 2.0]), np.array([x0r + w / 2.0, y0 + h / 2.0])

    def to_input(self, left_xy, right_xy, vergence):
        """Camera coordinates of a target -> (x_left, x_right, y_left, y_right) in the input images."""
        x0l, x0r, y0 = self.origins(vergence)
        left_xy = np.asarray(left_xy, dtype=float)
        right_xy = np.asarray(right_xy, dtype=float)
        return left_xy[..., 0] - x0l, right_xy[..., 0] - x0r, left_xy[..., 1] - y0, right_xy[..., 1] - y0

    def optimum_vergence(self, left_xy, right_xy):
        """Vergence that puts the target at the same x in both input images (the paper's optimum vergence).

        Left and right input x are equal when ``2 shift_px = x_left_cam - x_right_cam``; the result is
        clamped to the allowed range.
        """
        disparity = np.asarray(left_xy, dtype=float)[..., 0] - np.asarray(right_xy, dtype=float)[..., 0]
        return self.clamp(self.vergence_for_shift(disparity / 2.0))

    def crop(self, left, right, vergence):
        """The left and right input images (integer-pixel crops at the nearest origins)."""
        x0l, x0r, y0 = self.origins(vergence)
        w, h = self.input_size
        W, H = self.camera_size
        out = []
        for image, x0 in ((left, x0l), (right, x0r)):
            image = check_image(image, shape=(H, W))
            j = int(np.clip(round(float(x0)), 0, W - w))
            i = int(np.clip(round(float(y0)), 0, H - h))
            out.append(image[i:i + h, j:j + w])
        return out[0], out[1]

    def centre_region_half_side(self, region):
        """Half side (px) of the centred square with ``region`` x the input image area."""
        if not 0.0 < region <= 1.0:
            raise ValueError(f'centre region must be a fraction in (0, 1], got {region}')
        return math.sqrt(region * self.input_size[0] * self.input_size[1]) / 2.0

    def in_centre_region(self, left_xy, right_xy, vergence, region):
        """True where the target lies inside the centred square of both input images."""
        xl, xr, yl, yr = self.to_input(left_xy, right_xy, vergence)
        half = self.centre_region_half_side(region)
        c = self.centre
        return ((np.abs(xl - c[0]) <= half) & (np.abs(xr - c[0]) <= half)
                & (np.abs(yl - c[1]) <= half) & (np.abs(yr - c[1]) <= half))
