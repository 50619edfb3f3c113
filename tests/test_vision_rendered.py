"""Vision core and rendered path on simulator images; agreement with the geometric path."""
import numpy as np
import pytest

from eyehand_experiments.foveation_collection import collect_geometric, make_geometry
from eyehand_foveation.controller import FoveationController
from eyehand_experiments.foveation_rendered import RenderedFoveation, collect_rendered
from eyehand_foveation.reidentification import TargetVision
from eyehand_foveation.salience import ColourGate, blobs
from eyehand_description import config
from eyehand_sim.world import World

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def world():
    w = World(gui=False, seed=3, num_objects=30)
    yield w
    w.close()


def test_every_colour_of_the_palette_is_found_where_the_camera_model_projects_it(world):
    geom, _ = make_geometry()
    gate = ColourGate()
    assert set(gate.colours) == {'red', *config.OBJECT_COLOURS}
    world.reset(3)
    pan, tilt = world.pan_tilt()
    left = world.render('left')
    truth = world.ground_truth()
    checked = 0
    for colour in gate.colours:
        found = blobs(gate.salience(left, colour))[0]
        for obj in (o for o in truth if o['colour'] == colour):
            uv, _ = geom.project(obj['position'], pan, tilt, 'left')
            if not (20 <= uv[0] < 300 and 20 <= uv[1] < 220):
                continue
            others = [o for o in truth if o is not obj and o['colour'] == colour
                      and np.hypot(*(geom.project(o['position'], pan, tilt, 'left')[0] - uv)) < 30]
            if others:
                continue   # touching objects of one colour merge into one blob
            nearest = min(found, key=lambda b: np.hypot(b.x - uv[0], b.y - uv[1]))
            assert np.hypot(nearest.x - uv[0], nearest.y - uv[1]) < 1.0, (colour, uv, nearest)
            checked += 1
    assert checked >= 15
    # the grey table and the background never pass a colour filter
    table_only = left[5:15, 140:180]
    assert all(not gate.mask(table_only, c).any() for c in gate.colours)


def test_rendered_and_geometric_collection_agree_within_one_pixel(world):
    s = collect_rendered(24, seed=5, world=world, progress=False)
    assert len(s['X']) >= 8 and s['lost_before'] == 0
    np.testing.assert_array_less(np.abs(s['X'][:, 3:] - s['Xg'][:, 3:]), 1.0)
    np.testing.assert_array_equal(s['X'][:, :3], s['Xg'][:, :3])
    acc = s['accepted'] & s['accepted_geometric']
    assert acc.sum() >= 2
    np.testing.assert_array_less(np.abs(s['after'][acc] - s['after_geometric'][acc]), 1.0)
    assert (s['accepted'] == s['accepted_geometric']).mean() >= 0.9
    # the vergence target (optimum after the movement) agrees to a fraction of a pixel of shift
    _, sv = make_geometry()
    shift_err = sv.fx * np.abs(np.tan((s['Y'][acc, 2] + s['X'][acc, 2]) / 2) - np.tan((s['Yg'][acc, 2] + s['X'][acc, 2]) / 2))
    assert shift_err.max() < 0.5


def test_short_closed_loop_foveation_on_rendered_images(world):
    _, sv = make_geometry()
    samples = collect_geometric(40000, seed=21, progress=False)
    model = FoveationController(n_hidden=30, epochs=800, random_state=0, vergence_geometry=sv).fit(samples['X'], samples['Y'])
    runner = RenderedFoveation(model, num_objects=30, world=world)
    rng = np.random.default_rng(9)
    results = [runner.trial(int(rng.integers(1000)), rng, 0.01) for _ in range(6)]
    assert sum(r['success'] for r in results) >= 5
    assert all(r['selected_target'] for r in results)
    assert sum(r['ground_truth_success'] for r in results) >= 5
    assert np.mean([r['saccades'] for r in results if r['success']]) <= 3.0


def test_reidentification_follows_the_target_not_its_look_alikes(world):
    """After a saccade the identity comes from correlation: the re-identified blob is the same object."""
    geom, sv = make_geometry()
    vision = TargetVision()
    world.reset(7)
    truth = world.ground_truth()
    rng = np.random.default_rng(1)
    checked = 0
    for obj in truth[:12]:
        pan, tilt, _ = geom.gaze_at(obj['position'] + np.array([0.05, -0.04, 0.0]))
        world.set_pan_tilt(pan, tilt)
        left0, right0 = world.render_stereo()
        hint, _ = geom.project(obj['position'], pan, tilt, 'left')
        try:
            target = vision.select(left0, right0, obj['colour'], hint_left=hint)
        except Exception:
            continue
        if np.hypot(*(target.left - hint)) > 2.0:
            continue
        pan1, tilt1 = pan + rng.uniform(-0.1, 0.1), tilt + rng.uniform(-0.08, 0.08)
        world.set_pan_tilt(pan1, tilt1)
        left1, right1 = world.render_stereo()
        point = geom.triangulate(target.left, target.right, pan, tilt)
        predicted = (geom.project(point, pan1, tilt1, 'left')[0], geom.project(point, pan1, tilt1, 'right')[0])
        new = vision.reidentify(left0, right0, target, left1, right1, obj['colour'], predicted=predicted)
        truth_left, _ = geom.project(obj['position'], pan1, tilt1, 'left')
        truth_right, _ = geom.project(obj['position'], pan1, tilt1, 'right')
        assert np.hypot(*(new.left - truth_left)) < 1.5 and np.hypot(*(new.right - truth_right)) < 1.5
        checked += 1
    assert checked >= 6


def test_rendered_foveation_on_a_true_robot_moves_the_head_by_commands_and_judges_with_the_true_cameras():
    from eyehand_sim.true_robot import TrueRobot
    _, sv = make_geometry()
    samples = collect_geometric(40000, seed=21, progress=False)
    model = FoveationController(n_hidden=30, epochs=800, random_state=0, vergence_geometry=sv).fit(samples['X'], samples['Y'])
    robot = TrueRobot.draw(0)
    world = World(gui=False, seed=3, num_objects=30, robot=robot)
    try:
        runner = RenderedFoveation(model, num_objects=30, world=world)
        rng = np.random.default_rng(9)
        results = [runner.trial(int(rng.integers(1000)), rng, 0.01) for _ in range(6)]
        # the loop was given the encoders' pan/tilt: commanded angles plus reading noise, never exactly where
        # the backlash and the motor error left the joint
        reported = np.array(results[-1]['history'][-1][:2])
        assert 0.0 < np.abs(reported - np.array(world.pan_tilt())).max() < np.radians(1.0)
        assert sum(r['success'] for r in results) >= 4
        assert all(r['ground_truth_success'] == r['success'] for r in results if r['success'])
    finally:
        world.close()
