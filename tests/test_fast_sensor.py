"""The simulator's fast sensor mode against its parts (the head model, the true cameras) and against the
rendered pipeline on the same movements (issue 11, item 3)."""
import numpy as np
import pytest

from eyehand_experiments.foveation_collection import collect_geometric, collect_sensor
from eyehand_description import config
from eyehand_sim.fast_sensor import CENTROID_BIAS_PX, CENTROID_NOISE_PX, LOST_RATE, FastSensor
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
    sensor = FastSensor(robot, centroid_noise_px=0.0, lost_rate=0.0, outlier_share=0.0, bias_px=(0.0, 0.0))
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
                            sensor=FastSensor(TrueRobot.ideal(), centroid_noise_px=0.0, lost_rate=0.0,
                                              outlier_share=0.0, bias_px=(0.0, 0.0)))
    assert abs(len(sensor['X']) - len(geometric['X'])) < 0.05 * len(geometric['X'])
    # the labels are the commanded changes of pan and tilt and a vergence in the allowed range
    assert np.abs(sensor['Y'][:, :2]).max() <= 0.85 + 1e-9


@pytest.mark.slow
def test_the_fast_sensor_mode_agrees_with_the_rendered_pipeline_on_the_same_movements():
    from eyehand_experiments.foveation_rendered import sensor_check
    world = World(gui=False, seed=0, num_objects=30, robot=TrueRobot.draw(0))
    try:
        s = sensor_check(60, '0', seed=11, world=world, progress=False)
    finally:
        world.close()
    assert len(s['found']) >= 40
    ok = s['found'] & s['in_view']
    err = (s['measured'][ok] - s['true'][ok]).reshape(-1, 2)
    core = err[np.abs(err).max(axis=1) <= 2.0]
    # the rendered centres: the bias and the spread the fast mode draws, few beyond 2 px
    np.testing.assert_allclose(core.mean(axis=0), CENTROID_BIAS_PX, atol=0.1)
    assert 0.5 * CENTROID_NOISE_PX < core.std(ddof=1) < 2.0 * CENTROID_NOISE_PX, core.std(ddof=1)
    assert len(core) >= 0.95 * len(err)
    assert 1.0 - ok.sum() / s['in_view'].sum() <= 3 * LOST_RATE
    # the fast mode on the same physical gazes and points: seen where the rendered pipeline found the target
    fast = FastSensor(TrueRobot.draw(0), seed=11)
    _, _, seen = fast.observe(s['points'], s['physical'])
    assert np.mean(seen == s['found']) >= 0.85


def test_the_controller_learns_a_true_robots_vertical_disparity_from_its_collection(tmp_path):
    from eyehand_experiments.foveation_training import train
    from eyehand_foveation.controller import FoveationController
    from eyehand_foveation.saccade import controller_vision
    from eyehand_foveation.reidentification import ROW_TOLERANCE_PX, UNCALIBRATED_ROW_TOLERANCE_PX
    robot = TrueRobot.draw(4)            # 4-10 px of vertical disparity: beyond the uncalibrated tolerance
    model, _, samples = train(movements=20000, epochs=20, robot_seed='4', progress=False, log=lambda *a: None)
    assert samples['stereo_rows'].shape == (len(samples['X']), 3)
    # the truth: where the true cameras see points in view at random gazes
    head, rng = robot.head(*config.IMAGE_SIZE), np.random.default_rng(1)
    points = np.c_[rng.uniform(0.0, 0.3, 400), rng.uniform(-0.25, 0.25, 400), np.full(400, 0.02)]
    gaze = np.c_[rng.uniform(-0.3, 0.3, 400), rng.uniform(0.5, 0.8, 400)]
    left = np.array([head.project(p, *g, 'left')[0][0] for p, g in zip(points, gaze)])
    right = np.array([head.project(p, *g, 'right')[0][0] for p, g in zip(points, gaze)])
    inside = np.all((left >= 0) & (left < config.IMAGE_SIZE) & (right >= 0) & (right < config.IMAGE_SIZE), axis=1)
    assert inside.sum() > 100
    truth = right[inside, 1] - left[inside, 1]
    assert np.abs(truth).max() > UNCALIBRATED_ROW_TOLERANCE_PX
    learned = model.vertical_disparity_.predict(left[inside])
    print(f"vertical disparity {truth.min():+.2f}..{truth.max():+.2f} px, learned within {np.abs(learned - truth).max():.3f} px")
    assert np.abs(learned - truth).max() < 0.5      # the centroid bias is the same in both images
    # kept in the controller file, and given to the vision
    again = FoveationController.load(model.save(tmp_path / 'fov.npz'))
    np.testing.assert_allclose(again.vertical_disparity_.predict(left[inside]), learned)
    vision = controller_vision(again)
    assert vision.vertical_disparity is again.vertical_disparity_ and vision.max_row_difference_px == ROW_TOLERANCE_PX
    # a controller fitted without stereo rows (a file from before): row-aligned, the uncalibrated tolerance
    plain = FoveationController(n_hidden=4, epochs=2, vergence_geometry=model.vergence_geometry_).fit(
        samples['X'][:50], samples['Y'][:50])
    assert plain.vertical_disparity_ is None
    assert FoveationController.load(plain.save(tmp_path / 'plain.npz')).vertical_disparity_ is None
    assert controller_vision(plain).max_row_difference_px == UNCALIBRATED_ROW_TOLERANCE_PX
