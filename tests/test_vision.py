"""Vision core on synthetic images: salience, software vergence, re-identification (rendered images:
test_vision_rendered.py)."""
import math

import cv2
import numpy as np
import pytest

from eyehand_foveation.reidentification import TargetNotFound, TargetVision, VerticalDisparity, match
from eyehand_foveation.salience import ColourGate, blobs
from eyehand_foveation.vergence import SoftwareVergence

PALETTE = {'red': (0.85, 0.05, 0.05), 'yellow': (0.9, 0.85, 0.1), 'green': (0.1, 0.75, 0.15),
           'blue': (0.1, 0.2, 0.9), 'magenta': (0.85, 0.1, 0.75), 'white': (0.95, 0.95, 0.95)}


def _rgb(name, shade=1.0):
    return tuple(int(round(255 * c * shade)) for c in PALETTE[name])


def _scene(W=320, H=240, objects=()):
    image = np.full((H, W, 3), 140, np.uint8)   # grey table
    for colour, (x, y), r, shade in objects:
        cv2.circle(image, (int(x), int(y)), r, _rgb(colour, shade), -1)
    return image


def test_colour_gate_separates_palette_colours_and_ignores_grey():
    gate = ColourGate(PALETTE)
    objects = [(c, (30 + 50 * i, 60), 8, 1.0 if c == "white" else 0.7) for i, c in enumerate(PALETTE)]
    image = _scene(objects=objects)
    for i, colour in enumerate(PALETTE):
        found = blobs(gate.salience(image, colour))[0]
        assert len(found) == 1, colour
        assert abs(found[0].x - (30 + 50 * i + 0.5)) < 0.6 and abs(found[0].y - 60.5) < 0.6
    with pytest.raises(ValueError, match='unknown colour'):
        gate.mask(image, 'chartreuse')


def test_red_filter_wraps_around_hue_zero():
    gate = ColourGate(PALETTE)
    image = np.zeros((10, 20, 3), np.uint8)
    image[:, :10] = (220, 10, 40)   # hue just below 360
    image[:, 10:] = (220, 40, 10)   # hue just above 0
    assert gate.mask(image, 'red').all()


def test_most_salient_blob_is_the_biggest_of_the_goal_colour():
    gate = ColourGate(PALETTE)
    image = _scene(objects=[('green', (50, 50), 5, 0.8), ('green', (200, 120), 11, 0.8),
                            ('blue', (100, 100), 20, 0.8)])
    found = blobs(gate.salience(image, 'green'))[0]
    assert [round(b.x) for b in found] == [200, 50]
    target = TargetVision(gate).select(image, image, 'green')
    assert abs(target.left[0] - 200.5) < 0.5


def test_software_vergence_mapping_and_clamp():
    fx = 160 / math.tan(math.radians(30))
    sv = SoftwareVergence((320, 240), fx, 160.0, 120.0, (256, 192))
    assert sv.max_shift_px == pytest.approx(32.0)
    lo, hi = sv.vergence_range
    assert lo == 0.0 and hi == pytest.approx(2 * math.atan(32 / fx))
    # A point straight ahead at Z with baseline b: the vergence 2 atan(b / 2Z) centres it in both.
    b, Z = 0.10, 0.9
    left_xy = np.array([160 + fx * (b / 2) / Z, 120.0])
    right_xy = np.array([160 - fx * (b / 2) / Z, 120.0])
    v = sv.optimum_vergence(left_xy, right_xy)
    assert v == pytest.approx(2 * math.atan(b / 2 / Z))
    xl, xr, yl, yr = sv.to_input(left_xy, right_xy, v)
    assert xl == pytest.approx(128.0) and xr == pytest.approx(128.0) and yl == pytest.approx(96.0)
    assert sv.in_centre_region(left_xy, right_xy, v, 0.0025)
    assert not sv.in_centre_region(left_xy, right_xy, 0.0, 0.0025)
    np.testing.assert_allclose(sv.input_centres(v), (left_xy, right_xy))   # the input images' centres
    assert sv.clamp(1.0) == pytest.approx(hi)
    # The regions never leave the camera image, even at the clamp.
    x0l, x0r, _ = sv.origins(5.0)
    assert x0l + 256 <= 320 + 1e-9 and x0r >= -1e-9
    left, right = sv.crop(np.zeros((240, 320, 3), np.uint8), np.zeros((240, 320, 3), np.uint8), 5.0)
    assert left.shape == right.shape == (192, 256, 3)
    # The 0.25 % centre region of a 256 x 192 input image is a square of side sqrt(0.0025 * 49152).
    assert sv.centre_region_half_side(0.0025) == pytest.approx(math.sqrt(122.88) / 2)


def test_crop_moves_inwards_with_vergence():
    sv = SoftwareVergence((320, 240), 277.0, 160.0, 120.0, (256, 192))
    ramp = np.repeat(np.repeat(np.arange(320, dtype=np.uint8)[None, :, None], 240, 0), 3, 2)
    l0, r0 = sv.crop(ramp, ramp, 0.0)
    l1, r1 = sv.crop(ramp, ramp, sv.vergence_for_shift(20.0))
    assert l1[0, 0, 0] - l0[0, 0, 0] == 20 and r0[0, 0, 0] - r1[0, 0, 0] == 20


def test_match_finds_subpixel_shift_of_a_blurred_blob():
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (120, 160, 3)).astype(np.uint8)
    base = cv2.GaussianBlur(base, (0, 0), 2.0)
    M = np.float32([[1, 0, 7.3], [0, 1, -4.6]])
    moved = cv2.warpAffine(base, M, (160, 120), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    template = base[50:71, 70:91]
    x, y, score = match(template, (-10, -10), moved, (80.5, 60.5), (20, 20))
    assert score > 0.95
    assert abs(x - (80.5 + 7.3)) < 0.25 and abs(y - (60.5 - 4.6)) < 0.25


def test_reidentification_keeps_the_target_among_same_colour_objects():
    gate = ColourGate(PALETTE)
    vision = TargetVision(gate, search_radius_px=(60, 40))
    # Three yellow discs; the target is the middle one, recognisable by its blue neighbour.
    objs = [('yellow', (100, 100), 6, 0.8), ('yellow', (160, 100), 6, 0.8), ('yellow', (220, 100), 6, 0.8),
            ('blue', (160, 115), 5, 0.8)]
    before = _scene(objects=objs)
    target = vision.select(before, before, 'yellow', hint_left=(158, 99))
    assert abs(target.left[0] - 160.5) < 0.5
    # After a "saccade" everything moves by (-37, +12); the prediction is off by 25 px, so the
    # other yellow discs are inside the search window too.
    shifted = [(c, (x - 37, y + 12), r, s) for c, (x, y), r, s in objs]
    after = _scene(objects=shifted)
    guess = target.left + (-12.0, 12.0)
    new = vision.reidentify(before, before, target, after, after, 'yellow', predicted=(guess, guess))
    assert abs(new.left[0] - (160.5 - 37)) < 0.5 and abs(new.left[1] - 112.5) < 0.5
    assert new.score > 0.9


def test_stereo_partner_found_along_the_row_with_disparity():
    gate = ColourGate(PALETTE)
    left = _scene(objects=[('green', (180, 90), 7, 0.8), ('white', (190, 95), 4, 1.0)])
    right = _scene(objects=[('green', (150, 90), 7, 0.8), ('white', (160, 95), 4, 1.0),
                            ('green', (250, 90), 7, 0.8)])
    target = TargetVision(gate).select(left, right, 'green')
    assert abs(target.right[0] - 150.5) < 0.5 and abs(target.right[1] - 90.5) < 0.5


def test_vertical_disparity_recovers_a_known_quadratic_through_noise_and_outliers():
    rng = np.random.default_rng(3)
    xy = rng.uniform((0, 0), (320, 240), (3000, 2))
    u, v = (xy[:, 0] - 160) / 320, (xy[:, 1] - 120) / 320
    truth = -6.5 - 0.2 * u + 7.6 * v + 1.9 * u * v - 3.9 * v * v
    right_y = xy[:, 1] + truth + rng.normal(0, 0.3, len(xy))
    bad = rng.uniform(size=len(xy)) < 0.03
    right_y[bad] += rng.choice([-1, 1], bad.sum()) * rng.uniform(4, 30, bad.sum())   # look-alikes' centroids
    vd = VerticalDisparity((320, 240)).fit(xy, right_y)
    np.testing.assert_allclose(vd.predict(xy), truth, atol=0.1)      # 0.3 px noise on 3,000 rows
    assert 0.25 < vd.scale_ < 0.35 and vd.n_samples_ < len(xy) - bad.sum() * 0.9
    assert vd.predict(np.array([160.0, 120.0])) == pytest.approx(-6.5, abs=0.05)
    again = VerticalDisparity.from_arrays(vd.to_arrays())
    np.testing.assert_allclose(again.predict(xy), vd.predict(xy))
    assert VerticalDisparity.from_arrays({}) is None
    with pytest.raises(ValueError, match='need 20'):
        VerticalDisparity().fit(xy[:10], right_y[:10])


class _Shift:
    """A fitted vertical disparity of a constant shift (rows in the right image ``dy`` px lower)."""

    def __init__(self, dy):
        self.dy = dy

    def predict(self, left_xy):
        return self.dy


def test_stereo_partner_and_reidentification_on_rows_the_vertical_disparity_predicts():
    gate = ColourGate(PALETTE)
    # cameras 9 px apart in row: the right image's partner 9 px lower, a look-alike on the left target's row
    left = _scene(objects=[('green', (180, 90), 7, 0.8), ('white', (190, 95), 4, 1.0)])
    right = _scene(objects=[('green', (150, 99), 7, 0.8), ('white', (160, 104), 4, 1.0),
                            ('green', (140, 90), 7, 0.4)])
    aligned = TargetVision(gate).select(left, right, 'green')      # row-aligned cameras assumed: the look-alike
    assert abs(aligned.right[1] - 90.5) < 1.0
    vision = TargetVision(gate, vertical_disparity=_Shift(9.0))
    target = vision.select(left, right, 'green')
    assert abs(target.right[0] - 150.5) < 0.5 and abs(target.right[1] - 99.5) < 0.5
    # re-identified after everything moved by (-20, +10); a right-image guess on a look-alike's row is put
    # back on the target's row
    def moved(objs):
        return [(c, (x - 20, y + 10), r, s) for c, (x, y), r, s in objs]
    left1 = _scene(objects=moved([('green', (180, 90), 7, 0.8), ('white', (190, 95), 4, 1.0)]))
    right1 = _scene(objects=moved([('green', (150, 99), 7, 0.8), ('white', (160, 104), 4, 1.0),
                                   ('green', (140, 90), 7, 0.4)]))
    new = vision.reidentify(left, right, target, left1, right1, 'green',
                            predicted=(target.left + (-20, 10), target.right + (-20, 10)))
    assert abs(new.right[1] - new.left[1] - 9.0) < 0.5 and abs(new.right[0] - 130.5) < 0.5


def test_no_object_of_the_colour_and_bad_images_are_clear_errors():
    gate = ColourGate(PALETTE)
    vision = TargetVision(gate)
    image = _scene(objects=[('green', (50, 50), 5, 0.8)])
    with pytest.raises(TargetNotFound, match='no magenta object'):
        vision.select(image, image, 'magenta')
    with pytest.raises(ValueError, match='uint8 RGB'):
        vision.select(image[:, :, 0], image, 'green')
    with pytest.raises(ValueError, match='expected 320 x 240'):
        vision.select(image, image[:100], 'green')
