"""Vision core of the foveation controller (numpy/OpenCV, no ROS).

* Salience gated by a goal category: a hue filter in HSV for the goal
  colour (``ColourGate``), weighted by saturation; the most salient blob of
  that colour is the foveation target.
* Software vergence (``SoftwareVergence``): the cameras are parallel, so
  vergence is simulated by choosing equal-size input regions of the left
  and right camera images, shifted horizontally inwards by
  ``shift_px = f_x * tan(vergence / 2)``: the left region is centred at
  ``(c_x + shift_px, c_y)`` and the right one at ``(c_x - shift_px, c_y)``.
  A point straight ahead at distance ``Z`` appears at ``c_x + f_x b / (2 Z)``
  in the left camera (baseline ``b``) and at ``c_x - f_x b / (2 Z)`` in the
  right one, so it is at the centre of both input images exactly when
  ``tan(vergence / 2) = b / (2 Z)``: the angle a pair of verging eyes
  would make. Vergence is clamped to the range that keeps both regions
  inside the camera images.
* Target coordinates in the input images, and the combined height (the
  mean of the left and right y).
* Re-identification by correlation (``cv2.matchTemplate``, normalised
  correlation coefficient) of the region around the target in the previous
  images, also used to find the left target in the right image.

Coordinates are continuous pixel coordinates: the centre of pixel
(row i, column j) is at (x, y) = (j + 0.5, i + 0.5), the convention of the
pinhole camera model (``u = f_x X / Z + c_x`` with ``c_x = width / 2``).
"""
import math
from dataclasses import dataclass

import cv2
import numpy as np

from eyehand_description import config


class TargetNotFound(RuntimeError):
    """No object of the goal colour (or no match for the target) in view."""


def _hue_deg(rgb):
    r, g, b = (float(c) for c in rgb[:3])
    hsv = cv2.cvtColor(np.array([[[r, g, b]]], dtype=np.float32), cv2.COLOR_RGB2HSV)[0, 0]
    return float(hsv[0]), float(hsv[1])


def default_palette():
    """Colour names of the simulated scene: the brick's red and the other objects' colours."""
    from eyehand_description import config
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


def _patch(image, x, y, half):
    """Square patch of side 2*half+1 centred on the pixel containing (x, y), clipped to the image."""
    H, W = image.shape[:2]
    j, i = int(math.floor(x)), int(math.floor(y))
    j0, j1 = max(j - half, 0), min(j + half + 1, W)
    i0, i1 = max(i - half, 0), min(i + half + 1, H)
    if j1 - j0 < 3 or i1 - i0 < 3:
        raise TargetNotFound(f'target at ({x:.1f}, {y:.1f}) is outside the image')
    return image[i0:i1, j0:j1], (j0 - j, i0 - i)


def match(template, offset, image, predicted_xy, search_radius):
    """Best correlation match of ``template`` in ``image`` near ``predicted_xy``.

    Returns ``(x, y, score)``: the continuous position that corresponds to
    the template's anchor pixel, refined to sub-pixel by a parabola through
    the correlation peak, and the normalised correlation coefficient.
    ``search_radius`` is (rx, ry) in pixels.
    """
    H, W = image.shape[:2]
    th, tw = template.shape[:2]
    px, py = int(math.floor(predicted_xy[0])), int(math.floor(predicted_xy[1]))
    rx, ry = int(search_radius[0]), int(search_radius[1])
    # Window of anchor positions px-rx..px+rx: template top-left = anchor + offset.
    j0 = max(px - rx + offset[0], 0)
    i0 = max(py - ry + offset[1], 0)
    j1 = min(px + rx + offset[0] + tw, W)
    i1 = min(py + ry + offset[1] + th, H)
    if j1 - j0 < tw or i1 - i0 < th:
        raise TargetNotFound(f'search window around ({predicted_xy[0]:.1f}, {predicted_xy[1]:.1f}) is outside the image')
    window = image[i0:i1, j0:j1]
    scores = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
    scores = np.nan_to_num(scores, nan=-1.0)
    _, best, _, (bj, bi) = cv2.minMaxLoc(scores)

    def peak(a, b, c):
        d = a - 2 * b + c
        return 0.0 if d >= 0 else float(np.clip(0.5 * (a - c) / d, -0.5, 0.5))

    dx = peak(scores[bi, bj - 1], best, scores[bi, bj + 1]) if 0 < bj < scores.shape[1] - 1 else 0.0
    dy = peak(scores[bi - 1, bj], best, scores[bi + 1, bj]) if 0 < bi < scores.shape[0] - 1 else 0.0
    x = j0 + bj - offset[0] + dx + 0.5
    y = i0 + bi - offset[1] + dy + 0.5
    return x, y, float(best)


@dataclass
class Target:
    left: np.ndarray    # (x, y) camera coordinates in the left image
    right: np.ndarray   # (x, y) in the right image
    score: float = 1.0  # correlation of the last re-identification
    area: tuple = (0, 0)  # pixels of the target's blob (left, right), to notice merged blobs


# The true robots' cameras are not row-aligned (each camera's pitch and roll are off by tenths of a degree: up
# to ~5 px of vertical disparity on robot seed 0), where the default of 2 px lost the brick after the first
# saccade in 18 of 20 placements. A tolerance, not a correction.
TRUE_ROBOT_ROW_TOLERANCE_PX = 6.0


class TargetVision:
    """Selection and re-identification of the foveation target in a stereo pair.

    After the first selection the target's identity comes only from
    correlation with the previous images; its exact centre is then the
    centroid of the goal-colour blob at the matched place (sub-pixel),
    unless that blob grew by more than ``merge_ratio`` (the target touches a
    look-alike in this view): then the correlation peak itself. The search
    window (+-15 px) is centred on the efference-copy prediction, whose error
    was at most 0.56 px (median 0.19) over 59 rendered saccades (test stream):
    a small window keeps look-alikes out.
    """

    def __init__(self, gate=None, template_half_size=10, search_radius_px=(15, 15), min_blob_area=4,
                 min_score=0.4, max_blob_distance_px=6.0, max_disparity_px=64, max_row_difference_px=2.0,
                 merge_ratio=1.6):
        self.gate = ColourGate() if gate is None else gate
        self.template_half_size = template_half_size
        self.search_radius_px = search_radius_px
        self.min_blob_area = min_blob_area
        self.min_score = min_score
        self.max_blob_distance_px = max_blob_distance_px
        self.max_disparity_px = max_disparity_px
        self.max_row_difference_px = max_row_difference_px
        self.merge_ratio = merge_ratio

    def colour_blobs(self, image, colour):
        return blobs(self.gate.salience(image, colour), self.min_blob_area)[0]

    def _snap(self, image, colour, xy, what, expected_area=0):
        """(centre, area) of the goal-colour blob nearest to ``xy``."""
        found = self.colour_blobs(image, colour)
        if not found:
            raise TargetNotFound(f'no {colour} object in the {what} image')
        d = [math.hypot(b.x - xy[0], b.y - xy[1]) for b in found]
        k = int(np.argmin(d))
        limit = self.max_blob_distance_px + 0.5 * math.sqrt(found[k].area)
        if d[k] > limit:
            raise TargetNotFound(f'no {colour} object at the matched place in the {what} image '
                                 f'(nearest {d[k]:.1f} px away)')
        if expected_area > 0 and found[k].area > self.merge_ratio * expected_area:
            return np.array([float(xy[0]), float(xy[1])]), expected_area
        return np.array([found[k].x, found[k].y]), found[k].area

    def _stereo_partner(self, left, right, colour, left_xy, left_area=0):
        """The right-image point of the left target: correlation along its row, then the blob centroid,
        or the correlation peak itself when the blob's centroid is off the row (the object is partly
        hidden or touches a look-alike in one image only)."""
        h = self.template_half_size
        template, offset = _patch(left, left_xy[0], left_xy[1], h)
        # Parallel cameras: same row, the right-image x is smaller by the disparity (>= 0).
        r = max(self.max_disparity_px // 2, 1)
        guess = (left_xy[0] - r, left_xy[1])
        x, y, score = match(template, offset, right, guess, (r, int(math.ceil(self.max_row_difference_px))))
        if score < self.min_score:
            raise TargetNotFound(f'the {colour} target has no match in the right image (correlation {score:.2f})')
        xy, area = self._snap(right, colour, (x, y), 'right', left_area)
        if abs(xy[1] - left_xy[1]) > self.max_row_difference_px:
            xy, area = np.array([x, y]), left_area or area
        return xy, area, score

    def select(self, left, right, colour, hint_left=None):
        """Pick the target: the most salient ``colour`` blob of the left image, or the one nearest
        ``hint_left``; its partner in the right image is found by correlation."""
        self.gate.check_colour(colour)
        left, right = check_image(left, 'left image'), check_image(right, 'right image', left.shape[:2])
        found = self.colour_blobs(left, colour)
        if not found:
            raise TargetNotFound(f'no {colour} object in view')
        if hint_left is None:
            chosen = found[0]
        else:
            chosen = min(found, key=lambda b: math.hypot(b.x - hint_left[0], b.y - hint_left[1]))
        left_xy = np.array([chosen.x, chosen.y])
        right_xy, right_area, score = self._stereo_partner(left, right, colour, left_xy, chosen.area)
        return Target(left_xy, right_xy, score, (chosen.area, right_area))

    def reidentify(self, prev_left, prev_right, target, left, right, colour, predicted=None):
        """Find ``target`` (from the previous images) in the new images by correlation.

        ``predicted`` is (left_xy, right_xy), where the motor command should
        have moved the target (an efference copy); the search windows are
        centred there, or at the old positions when it is None.
        """
        left, right = check_image(left, 'left image'), check_image(right, 'right image', left.shape[:2])
        h = self.template_half_size
        if predicted is None:
            predicted = (target.left, target.right)
        out, areas = [], []
        score_min = 1.0
        for prev, new, xy, guess, area, what in (
                (prev_left, left, target.left, predicted[0], target.area[0], 'left'),
                (prev_right, right, target.right, predicted[1], target.area[1], 'right')):
            template, offset = _patch(prev, xy[0], xy[1], h)
            if not np.all(np.isfinite(guess)):
                raise TargetNotFound(f'the {colour} target is predicted outside the {what} image')
            x, y, score = match(template, offset, new, guess, self.search_radius_px)
            if score < self.min_score:
                raise TargetNotFound(f'the {colour} target was lost in the {what} image (correlation {score:.2f})')
            centre, area = self._snap(new, colour, (x, y), what, area)
            out.append(centre)
            areas.append(area)
            score_min = min(score_min, score)
        if abs(out[0][1] - out[1][1]) > self.max_row_difference_px:
            # Parallel cameras see the target on one row: the right match went to a look-alike, so find
            # the left target's partner again by stereo correlation.
            out[1], areas[1], score = self._stereo_partner(left, right, colour, out[0], areas[0])
            if abs(out[0][1] - out[1][1]) > self.max_row_difference_px:
                raise TargetNotFound(f'the {colour} target has no partner on its row in the right image')
            score_min = min(score_min, score)
        return Target(out[0], out[1], score_min, tuple(areas))
