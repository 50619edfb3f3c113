import cv2
import numpy as np
import pytest

from eyehand_foveation.salience import ColourGate
from eyehand_grasp.shape_features import colour_filter, orientation_shares, shape_features, target_redness


def _brick_image(angle_deg, centre=(160, 120), size=(60, 20), colour=(220, 15, 15), clutter=True):
    image = np.full((240, 320, 3), 140, np.uint8)
    if clutter:  # non-red objects must not count
        cv2.rectangle(image, (20, 20), (70, 60), (20, 200, 30), -1)
        cv2.circle(image, (270, 190), 25, (230, 230, 230), -1)
        cv2.rectangle(image, (250, 20), (300, 90), (30, 40, 220), -1)
    box = cv2.boxPoints((centre, size, angle_deg)).astype(np.int32)
    cv2.fillConvexPoly(image, box, colour)
    return image


def test_red_filter_keeps_only_red():
    image = _brick_image(0)
    red = colour_filter(image, 'red')
    assert red[120, 160] > 0.7
    assert red[40, 45] == 0 and red[190, 270] == 0 and red[50, 275] == 0
    green = colour_filter(image, 'green')
    assert green[40, 45] > 0.6 and green[120, 160] == 0


def recoloured(image, hue_deg):
    """The image with its red pixels turned to ``hue_deg`` (HSV hue rotation; saturation and value kept)."""
    hsv = cv2.cvtColor(image.astype(np.float32) / 255.0, cv2.COLOR_RGB2HSV)
    red = (hsv[..., 1] > 0.02) & ((hsv[..., 0] < 30) | (hsv[..., 0] > 330))
    hsv[..., 0] = np.where(red, (hsv[..., 0] + hue_deg) % 360.0, hsv[..., 0])
    return np.clip(np.round(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB) * 255.0), 0, 255).astype(np.uint8)


def test_shape_features_follow_the_goal_colour():
    """A green brick seen with the goal colour green gives the features a red brick gives with red (the same
    pose, the image recoloured), and the red filter ignores the green brick."""
    red_brick = _brick_image(30, colour=(220, 15, 15), clutter=False)
    green_hue = ColourGate().hues_['green']
    green_brick = recoloured(red_brick, green_hue)
    red = shape_features(red_brick, colour='red')
    assert red.sum() > 0
    # the same measure turned round the colour circle: equal up to the recoloured image's rounding to uint8
    np.testing.assert_allclose(shape_features(green_brick, colour='green'), red, rtol=0.01)
    assert shape_features(green_brick, colour='red').sum() == 0
    assert shape_features(red_brick, colour='green').sum() == 0
    # exactly equal where the green of the palette is the red with two channels swapped
    palette = {'red': (1.0, 0.0, 0.0, 1.0), 'green': (0.0, 1.0, 0.0, 1.0), 'blue': (0.0, 0.0, 1.0, 1.0)}
    swapped = np.ascontiguousarray(red_brick[..., [1, 0, 2]])
    gate = ColourGate(palette)
    np.testing.assert_allclose(shape_features(swapped, colour='green', gate=gate),
                               shape_features(red_brick, colour='red', gate=gate), rtol=1e-6)
    # with another object beside it, the goal colour picks which one is described
    both = red_brick.copy()
    box = cv2.boxPoints(((80, 60), (60, 20), 100.0)).astype(np.int32)
    cv2.fillConvexPoly(both, box, (15, 220, 15))
    np.testing.assert_allclose(shape_features(both, colour='red'), red, rtol=1e-6)
    assert np.abs(shape_features(both, colour='green') - red).sum() > 0.3 * red.sum()
    with pytest.raises(ValueError, match='unknown colour'):
        shape_features(red_brick, colour='scarlet')


def test_the_red_filter_of_the_paper_is_the_red_case():
    """For red the colour strength is the paper's red filter, R - max(G, B), near the gated pixels."""
    image = _brick_image(20)
    rng = np.random.default_rng(1)
    noisy = np.clip(image + rng.normal(0, 3, image.shape), 0, 255).astype(np.uint8)
    for im in (image, noisy):
        rgb = im.astype(np.float32) / 255.0
        redness = np.clip(rgb[..., 0] - np.maximum(rgb[..., 1], rgb[..., 2]), 0.0, 1.0)
        strength = colour_filter(im, 'red')
        near = strength > 0
        assert near.sum() > 500
        np.testing.assert_allclose(strength[near], redness[near], atol=1e-6)


def test_features_distinguish_brick_orientations():
    feats = np.array([shape_features(_brick_image(a)) for a in (0, 45, 90, 135)])
    # the long edges dominate the compass direction they run along, and it moves with the brick
    dominant = feats.argmax(1)
    assert len(set(dominant)) == 4
    for i in range(4):
        for j in range(4):
            if i != j:
                assert np.linalg.norm(feats[i] - feats[j]) > 0.25 * np.linalg.norm(feats[i])
    # mirror-image orientations (15 and 165 deg) are told apart too
    a, b = shape_features(_brick_image(15)), shape_features(_brick_image(165))
    assert np.linalg.norm(a - b) > 0.2 * np.linalg.norm(a)


def test_nearby_orientations_are_resolved():
    """Nearest neighbour in feature space recovers the angle of a small brick to a few degrees."""
    angles = np.arange(0, 180, 2.0)
    small = dict(size=(24, 8), clutter=False)
    table = np.array([shape_features(_brick_image(a, **small)) for a in angles])
    probe_angles = angles[::5] + 1.0
    probes = np.array([shape_features(_brick_image(a, centre=(150, 110), **small)) for a in probe_angles])
    scale = table.std(0)
    nearest = angles[(((probes[:, None] - table[None]) / scale) ** 2).sum(-1).argmin(1)]
    err = np.abs(nearest - probe_angles) % 180
    assert np.minimum(err, 180 - err).mean() < 3.0


def test_features_ignore_position_and_clutter_but_depend_on_orientation():
    a = shape_features(_brick_image(30, centre=(100, 150)))
    b = shape_features(_brick_image(30, centre=(200, 100), clutter=False))
    c = shape_features(_brick_image(75, centre=(100, 150)))
    assert np.abs(a - b).sum() < 0.1 * a.sum()
    assert np.abs(a - c).sum() > 0.3 * a.sum()


def test_no_brick_gives_zero_and_bad_shape_is_an_error():
    image = _brick_image(0, colour=(140, 140, 140))
    assert shape_features(image).sum() == 0
    with pytest.raises(ValueError, match='RGB'):
        shape_features(np.zeros((10, 10)))


def _lit(image, gain):
    """The image of a scene ``gain`` times as bright (a true robot's per-scene lighting)."""
    return np.clip(image.astype(np.float32) * gain, 0, 255).astype(np.uint8)


def test_target_redness_makes_the_features_independent_of_the_brightness():
    image = _brick_image(30, colour=(200, 20, 20))
    dim, bright = (shape_features(_lit(image, g)) for g in (0.85, 1.15))
    # the paper's sums scale with the lighting gain and edges cross the threshold: their shares move too
    assert bright.sum() > 1.25 * dim.sum()
    assert np.abs(orientation_shares(bright) - orientation_shares(dim)).max() > 0.03
    # normalised by the brick's own redness they stay within 1 %, and still tell the orientation
    dim_t, bright_t = (shape_features(_lit(image, g), redness='target') for g in (0.85, 1.15))
    assert np.abs(bright_t - dim_t).max() < 0.01 * dim_t.max()
    other = shape_features(_lit(_brick_image(75, colour=(200, 20, 20)), 0.85), redness='target')
    assert np.abs(other - dim_t).sum() > 0.3 * dim_t.sum()


def test_target_redness_level_and_modes():
    red = np.zeros((10, 10), np.float32)
    assert np.isnan(target_redness(red))
    red[:2] = 0.6
    red[2, :] = 0.05      # below the floor: not the target
    assert np.isclose(target_redness(red), 0.6)
    blank = _brick_image(0, colour=(140, 140, 140))
    assert shape_features(blank, redness='target').sum() == 0
    with pytest.raises(ValueError, match='redness'):
        shape_features(blank, redness='relative')
    # an image at the reference redness keeps its values
    image = _brick_image(30, colour=(200, 9, 9))   # redness (200 - 9) / 255 = 0.749
    assert np.allclose(shape_features(image, redness='target'), shape_features(image), rtol=0.01)


def test_shares_sum_to_one_a_blank_image_stays_zero_and_rows_work():
    values = np.array([[120.0, 48.0, 40.0, 99.0], [0.0, 0.0, 0.0, 0.0]])
    shares = orientation_shares(values)
    assert np.allclose(shares[0], values[0] / 307.0) and np.isclose(shares[0].sum(), 1.0)
    assert np.array_equal(shares[1], np.zeros(4))
    assert np.allclose(orientation_shares(values[0]), shares[0])
    with pytest.raises(ValueError, match='orientation values'):
        orientation_shares(np.zeros(3))
