"""Selection and re-identification of the foveation target (numpy/OpenCV, no ROS).

The first stereo pair's target is the most salient blob of the goal colour
(:mod:`.salience`); after that its identity comes from correlation
(``cv2.matchTemplate``, normalised correlation coefficient) of the region
around the target in the previous images, which also finds the left target
in the right image. Coordinates are continuous pixel coordinates
(:mod:`.salience`).
"""
import math
from dataclasses import dataclass

import cv2
import numpy as np

from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from .salience import ColourGate, blobs, check_image


class TargetNotFound(RuntimeError):
    """No object of the goal colour (or no match for the target) in view."""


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


# Without a learned vertical disparity (the foveation collection, which learns it, or a controller file from
# before it was learned): the true robots' cameras are not row-aligned (each camera's pitch and roll are off
# by tenths of a degree: 4-6 px of vertical disparity on robot seed 0, up to 10 px on robots 0-9 and 12.5 px
# among 60 others), where 2 px lost the brick after the first saccade in 18 of 20 placements. At 6 px the
# collection lost or mis-paired every target beyond it, so robots past it learned a disparity saturated near
# 6 px and foveated the 0.25% region in 79 and 90 of 100 trials: the tolerance covers the whole spread.
UNCALIBRATED_ROW_TOLERANCE_PX = 14.0
# Around the learned vertical disparity, which leaves 0.3 px (sd) of the centroids' noise: the aligned
# cameras' 2 px (a partly hidden target's centroids differ between the views) plus a pixel for the fit.
ROW_TOLERANCE_PX = 3.0


class VerticalDisparity(BaseEstimator):
    """Where the right camera sees a point's row, relative to the left camera's: right y - left y as a
    quadratic function of the left-image position.

    Row-aligned cameras have none; a true robot's cameras, each off by tenths of a degree in pitch and roll,
    have up to 13 px (0.3-7.4 px at the image centre, varying by 1.4-8.8 px across the image; robots 0-7). The quadratic leaves the centroids' own
    noise (0.3 px sd). It is learned from the target's centres in both images during the foveation
    collection (``fit``: left (x, y), right y), the outliers (a centroid off by a look-alike) left out by a
    few rounds of trimming at ``outlier_sd`` robust standard deviations.
    """

    def __init__(self, image_size=(320, 240), outlier_sd=3.0, min_samples=20):
        self.image_size = image_size
        self.outlier_sd = outlier_sd
        self.min_samples = min_samples

    def _features(self, left_xy):
        xy = np.asarray(left_xy, dtype=float).reshape(-1, 2)
        w, h = (float(v) for v in self.image_size)
        u, v = (xy[:, 0] - 0.5 * w) / w, (xy[:, 1] - 0.5 * h) / w
        return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=1)

    def fit(self, left_xy, right_y):
        F = self._features(left_xy)
        d = np.asarray(right_y, dtype=float).ravel() - np.asarray(left_xy, dtype=float).reshape(-1, 2)[:, 1]
        finite = np.isfinite(d) & np.all(np.isfinite(F), axis=1)
        keep = finite
        for _ in range(4):
            if keep.sum() < self.min_samples:
                raise ValueError(f'{int(keep.sum())} stereo rows to learn the vertical disparity from, '
                                 f'need {self.min_samples}')
            coef = np.linalg.lstsq(F[keep], d[keep], rcond=None)[0]
            res = np.abs(d - F @ coef)
            scale = 1.4826 * float(np.median(res[keep]))
            keep = finite & (res <= max(self.outlier_sd * scale, 0.5))
        self.coef_, self.scale_, self.n_samples_ = coef, scale, int(keep.sum())
        return self

    def predict(self, left_xy):
        """right y - left y at the left-image positions ``left_xy`` ((n, 2), or one (x, y): a float)."""
        check_is_fitted(self, 'coef_')
        out = self._features(left_xy) @ self.coef_
        return float(out[0]) if np.ndim(left_xy) == 1 else out

    def rectify(self, left_xy, right_xy):
        """The pair's positions with the rows made to agree, half the predicted disparity from each: the
        right image's row minus the disparity is the left's. Its mean row is the measured mean."""
        left, right = np.array(left_xy, dtype=float), np.array(right_xy, dtype=float)
        half = 0.5 * self.predict(left)
        left[..., 1] += half
        right[..., 1] -= half
        return left, right

    def to_arrays(self, prefix='vertical_disparity_'):
        check_is_fitted(self, 'coef_')
        return {f'{prefix}coef': self.coef_, f'{prefix}scale': np.asarray(self.scale_),
                f'{prefix}image_size': np.asarray(self.image_size, dtype=float)}

    @classmethod
    def from_arrays(cls, arrays, prefix='vertical_disparity_'):
        """The fitted model of :meth:`to_arrays`'s arrays, None when they hold none."""
        if f'{prefix}coef' not in arrays:
            return None
        model = cls(tuple(int(v) for v in np.asarray(arrays[f'{prefix}image_size']).ravel()))
        coef = np.asarray(arrays[f'{prefix}coef'], dtype=float).ravel()
        if coef.shape != (6,) or not np.all(np.isfinite(coef)):
            raise ValueError(f'vertical disparity has {coef.size} coefficients, expected 6 finite ones')
        model.coef_, model.scale_ = coef, float(arrays[f'{prefix}scale'])
        return model


class TargetVision:
    """Selection and re-identification of the foveation target in a stereo pair.

    After the first selection the target's identity comes only from
    correlation with the previous images; its exact centre is then the
    centroid of the goal-colour blob at the matched place (sub-pixel),
    unless that blob grew by more than ``merge_ratio`` (the target touches a
    look-alike in this view): then the correlation peak itself. The search
    window is centred on the saccade loop's efference copy, the centre of the
    input images the saccade was to bring the target to; the target was up
    to 69 px (x) and 31 px (y) from it after a saccade of the true robots'
    controllers (rendered test, robots 0 and 1, 100 trials each), hence
    +-75 x +-30 px, and a template of 33 x 33 px, whose surroundings tell the
    target from the look-alikes such a window takes in (with 21 x 21 px the
    loop ended on a look-alike in 1-3 more of each 100 trials).

    The left target's partner in the right image lies on the row the
    ``vertical_disparity`` (a fitted :class:`VerticalDisparity`, None:
    row-aligned cameras) predicts, within ``max_row_difference_px``.
    """

    def __init__(self, gate=None, template_half_size=16, search_radius_px=(75, 30), min_blob_area=4,
                 min_score=0.4, max_blob_distance_px=6.0, max_disparity_px=64, max_row_difference_px=2.0,
                 merge_ratio=1.6, vertical_disparity=None):
        self.gate = ColourGate() if gate is None else gate
        self.template_half_size = template_half_size
        self.search_radius_px = search_radius_px
        self.min_blob_area = min_blob_area
        self.min_score = min_score
        self.max_blob_distance_px = max_blob_distance_px
        self.max_disparity_px = max_disparity_px
        self.max_row_difference_px = max_row_difference_px
        self.merge_ratio = merge_ratio
        self.vertical_disparity = vertical_disparity

    def partner_row(self, left_xy):
        """The right-image row of the point at ``left_xy`` in the left image."""
        vd = self.vertical_disparity
        return float(left_xy[1]) + (0.0 if vd is None else vd.predict(np.asarray(left_xy, dtype=float)))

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
        # The right-image x is smaller by the disparity (>= 0), the row the vertical disparity's.
        r = max(self.max_disparity_px // 2, 1)
        row = self.partner_row(left_xy)
        guess = (left_xy[0] - r, row)
        x, y, score = match(template, offset, right, guess, (r, int(math.ceil(self.max_row_difference_px))))
        if score < self.min_score:
            raise TargetNotFound(f'the {colour} target has no match in the right image (correlation {score:.2f})')
        xy, area = self._snap(right, colour, (x, y), 'right', left_area)
        if abs(xy[1] - row) > self.max_row_difference_px:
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
        if abs(out[1][1] - self.partner_row(out[0])) > self.max_row_difference_px:
            # The right match is off the target's row: it went to a look-alike, so find the left target's
            # partner again by stereo correlation.
            out[1], areas[1], score = self._stereo_partner(left, right, colour, out[0], areas[0])
            if abs(out[1][1] - self.partner_row(out[0])) > self.max_row_difference_px:
                raise TargetNotFound(f'the {colour} target has no partner on its row in the right image')
            score_min = min(score_min, score)
        return Target(out[0], out[1], score_min, tuple(areas))
