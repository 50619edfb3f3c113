"""The simulator's fast sensor mode against its parts (the head model, the true cameras), against its
measurement (docs/runs/fast_sensor_fit.json: losses near the image borders and beyond the row tolerance, the
centroid error growing near the borders) and against the rendered pipeline on the same movements (issue 11,
item 3; issue 21, item 5)."""
import json
from pathlib import Path

import numpy as np
import pytest

from eyehand_experiments.foveation_collection import collect_geometric, collect_sensor
from eyehand_description import config
from eyehand_sim import fast_sensor
from eyehand_sim.fast_sensor import CENTROID_BIAS_PX, EDGE_BINS_PX, FastSensor
from eyehand_sim.true_robot import TrueRobot
from eyehand_sim.world import World


def test_head_moves_are_the_worlds_and_observations_the_true_cameras():
    robot = TrueRobot.draw(0)
    world = World(gui=False, seed=1, num_objects=0, robot=robot)
    try:
        start = np.array(world.pan_tilt())
        rng = robot.noise_generator('motor', 1)   # the World's stream of scene 1
        play = start.copy()
        for command in ([0.3, 0.5], [0.302, 0.499], [0.1, 0.7]):
            target = world.command_pan_tilt(*command)
            play, physical = robot.head_move(play, np.array(command), rng)
            np.testing.assert_allclose(target, physical, atol=1e-12)
    finally:
        world.close()
    sensor = FastSensor.exact(robot)
    points = np.array([[0.05, -0.1, 0.02], [0.2, 0.1, 0.01]])
    physical = np.array([[0.1, 0.6], [-0.05, 0.55]])
    left, right, seen = sensor.observe(points, physical)
    head = robot.head(*config.IMAGE_SIZE)
    for i in range(2):
        np.testing.assert_allclose(left[i], head.project(points[i], *physical[i], 'left')[0][0])
        np.testing.assert_allclose(right[i], head.project(points[i], *physical[i], 'right')[0][0])
    assert seen.all()


def test_on_the_ideal_robot_without_noise_the_sensor_collection_is_the_geometric_one_in_size():
    geometric = collect_geometric(40000, seed=3, progress=False)
    sensor = collect_sensor(40000, 'ideal', seed=3, progress=False,
                            sensor=FastSensor.exact(TrueRobot.ideal()))
    assert abs(len(sensor['X']) - len(geometric['X'])) < 0.05 * len(geometric['X'])
    # the labels are the commanded changes of pan and tilt and a vergence in the allowed range
    assert np.abs(sensor['Y'][:, :2]).max() <= 0.85 + 1e-9


FIT = Path(__file__).resolve().parents[1] / 'docs' / 'runs' / 'fast_sensor_fit.json'


def _situations(robot_seed, n, seed=0):
    """n random targets on the table seen from gazes turned away from them by up to about half the field of
    view: everywhere in the images and a little beyond."""
    sensor = FastSensor.exact(robot_seed)
    rng = np.random.default_rng(seed)
    points = np.c_[rng.uniform(-0.35, 0.35, n), rng.uniform(-0.35, 0.35, n), rng.uniform(0.01, 0.025, n)]
    pan, tilt, _ = sensor.head.gaze_at(points)
    physical = np.c_[pan + rng.uniform(-0.55, 0.55, n), tilt + rng.uniform(-0.42, 0.42, n)]
    return points, physical


def test_the_constants_are_the_measured_ones_and_the_row_tolerance_the_visions():
    from eyehand_foveation.reidentification import UNCALIBRATED_ROW_TOLERANCE_PX
    assert fast_sensor.ROW_TOLERANCE_PX == UNCALIBRATED_ROW_TOLERANCE_PX
    fit = json.loads(FIT.read_text())
    for name, value in fit['constants'].items():
        np.testing.assert_allclose(np.asarray(getattr(fast_sensor, name), dtype=float),
                                   np.asarray(value, dtype=float), atol=0.011, err_msg=name)


def test_targets_near_an_image_border_are_lost_as_often_as_measured_and_their_centres_are_noisier():
    """20,000 fast-mode observations of robot 0 (well under a second): the loss by the border
    distance is the rendered pipeline's (docs/runs/fast_sensor_fit.json) where the border decides it, falls
    with the distance, and the centroid error is wider near a border. A constant loss rate fails this."""
    fit = json.loads(FIT.read_text())
    measured = {r['bin_px']: r for r in fit['loss_by_border_distance']}
    points, physical = _situations('0', 20000)
    sensor = FastSensor('0', seed=3)
    left_true, right_true, edges = sensor.true_view(points, physical)
    left, right, seen = sensor.observe(points, physical)
    edge = np.min(edges, axis=1)
    row = np.abs(right_true[:, 1] - left_true[:, 1])
    assert not seen[edge < 0].any()
    rates = []
    for lo, hi, name in ((0, 5, '0-5'), (5, 10, '5-10'), (10, 20, '10-20'), (20, 40, '20-40'), (40, np.inf, '>= 40')):
        m = (edge >= lo) & (edge < hi) & (row < 5.5)      # where the rows do not decide it
        assert m.sum() >= 150, (name, m.sum())
        rates.append(1.0 - seen[m].mean())
        if name in ('0-5', '5-10', '>= 40'):
            # the measured rate of the bin (every row difference; the border decides these bins), within
            # three of its binomial standard errors and of this sample's
            r = measured[name]
            p = r['lost_rate']
            tol = 3.0 * np.sqrt(p * (1 - p) / r['n'] + p * (1 - p) / m.sum()) + 0.02
            assert abs(rates[-1] - p) <= tol, (name, rates[-1], p, tol)
    print('fast-mode loss by border distance', np.round(rates, 3))
    assert rates[0] > 0.7 and rates[1] > 0.1 and rates[-1] < 0.02
    assert all(a >= b - 0.01 for a, b in zip(rates, rates[1:]))
    # the rows: beyond the tolerance, about half are lost, and a found one's rows end within it
    far_inside = edge >= 40
    over = far_inside & (row > 6.5)
    if over.sum() >= 30:
        assert 1.0 - seen[over].mean() > 0.25
    ok = seen & far_inside
    assert np.abs(right[ok, 1] - left[ok, 1]).max() <= fast_sensor.ROW_TOLERANCE_PX + 1e-9
    # centroid error per image by its own border distance
    err = np.stack([left - left_true, right - right_true], axis=1)[seen]
    e = edges[seen]
    near = err[(e >= 5) & (e < 10)]
    inner = err[e >= EDGE_BINS_PX[-1]]
    core = lambda x: x[np.abs(x).max(axis=1) <= 2.0]
    assert len(near) >= 50
    assert core(near).std() > 1.8 * core(inner).std(), (core(near).std(), core(inner).std())
    np.testing.assert_allclose(core(inner).mean(axis=0), CENTROID_BIAS_PX, atol=0.03)


def test_the_fast_sensor_mode_observes_350000_movements_in_seconds():
    import time
    points, physical = _situations('1', 1000)
    points, physical = np.tile(points, (350, 1)), np.tile(physical, (350, 1))
    sensor = FastSensor('1')
    t = time.perf_counter()
    sensor.observe(points, physical)
    assert time.perf_counter() - t < 30.0     # about 1-2 s on a loaded 2-core machine; a loop per row takes minutes


@pytest.mark.slow
def test_the_fast_sensor_mode_agrees_with_the_rendered_pipeline_on_the_same_movements():
    from eyehand_experiments.foveation_rendered import sensor_check
    world = World(gui=False, seed=0, num_objects=30, robot=TrueRobot.draw(0))
    try:
        s = sensor_check(60, '0', seed=11, world=world, progress=False)
    finally:
        world.close()
    assert len(s['found']) >= 40
    assert s['others'].shape == (len(s['found']), 30, 3) and s['others_same_colour'].shape == (len(s['found']), 30)
    ok = s['found'] & s['in_view']
    err = (s['measured'][ok] - s['true'][ok]).reshape(-1, 2)
    core = err[np.abs(err).max(axis=1) <= 2.0]
    # the rendered centres: the bias and about the spread the fast mode draws, few beyond 2 px
    np.testing.assert_allclose(core.mean(axis=0), CENTROID_BIAS_PX, atol=0.1)
    assert 0.15 < core.std(ddof=1) < 0.6, core.std(ddof=1)
    assert len(core) >= 0.95 * len(err)
    # the fast mode on the same physical gazes and points: seen where the rendered pipeline found the target
    fast = FastSensor(TrueRobot.draw(0), seed=11)
    _, _, seen = fast.observe(s['points'], s['physical'])
    assert np.mean(seen == s['found']) >= 0.85


@pytest.fixture(scope='module')
def robot5():
    """Robot 5's controller trained on 20,000 fast-mode movements, and the truth: its true cameras' row
    difference (right - left) at the left-image positions of points in view at random gazes."""
    from eyehand_experiments.foveation_training import train
    robot = TrueRobot.draw(5)            # +5.6..+10.1 px of vertical disparity, the most of robots 0-9
    model, _, samples = train(movements=20000, epochs=20, robot_seed='5', progress=False, log=lambda *a: None)
    head, rng = robot.head(*config.IMAGE_SIZE), np.random.default_rng(1)
    points = np.c_[rng.uniform(0.0, 0.3, 400), rng.uniform(-0.25, 0.25, 400), np.full(400, 0.02)]
    gaze = np.c_[rng.uniform(-0.3, 0.3, 400), rng.uniform(0.5, 0.8, 400)]
    left = np.array([head.project(p, *g, 'left')[0][0] for p, g in zip(points, gaze)])
    right = np.array([head.project(p, *g, 'right')[0][0] for p, g in zip(points, gaze)])
    inside = np.all((left >= 0) & (left < config.IMAGE_SIZE) & (right >= 0) & (right < config.IMAGE_SIZE), axis=1)
    assert inside.sum() > 100
    return model, samples, left[inside], right[inside, 1] - left[inside, 1]


def test_the_controller_learns_a_true_robots_vertical_disparity_from_its_collection(tmp_path, robot5):
    from eyehand_foveation.controller import FoveationController
    from eyehand_foveation.saccade import controller_vision
    from eyehand_foveation.reidentification import ROW_TOLERANCE_PX, UNCALIBRATED_ROW_TOLERANCE_PX
    model, samples, left, truth = robot5
    assert samples['stereo_rows'].shape == (len(samples['X']), 3)
    assert np.abs(truth).max() > 9.0       # far beyond the 6 px the collection's tolerance was
    assert np.abs(truth).max() < UNCALIBRATED_ROW_TOLERANCE_PX - 2.0
    learned = model.vertical_disparity_.predict(left)
    error = np.abs(learned - truth)
    print(f"vertical disparity {truth.min():+.2f}..{truth.max():+.2f} px, learned within {error.max():.3f} px "
          f"(mean {error.mean():.3f})")
    # a disparity saturated at the old 6 px tolerance would be 4 px off at the far end; the quadratic leaves
    # tenths of a pixel of the lens distortion's rows
    assert error.max() < 0.75 and error.mean() < 0.25
    # kept in the controller file, and given to the vision
    again = FoveationController.load(model.save(tmp_path / 'fov.npz'))
    np.testing.assert_allclose(again.vertical_disparity_.predict(left), learned)
    vision = controller_vision(again)
    assert vision.vertical_disparity is again.vertical_disparity_ and vision.max_row_difference_px == ROW_TOLERANCE_PX
    # a controller fitted without stereo rows (a file from before): row-aligned, the uncalibrated tolerance
    plain = FoveationController(n_hidden=4, epochs=2, vergence_geometry=model.vergence_geometry_).fit(
        samples['X'][:50], samples['Y'][:50])
    assert plain.vertical_disparity_ is None
    assert FoveationController.load(plain.save(tmp_path / 'plain.npz')).vertical_disparity_ is None
    assert controller_vision(plain).max_row_difference_px == UNCALIBRATED_ROW_TOLERANCE_PX
