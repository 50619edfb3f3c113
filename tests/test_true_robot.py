"""The true robot (eyehand_sim.true_robot): drawn per seed, within its bounds, and really not its nominal model."""
import dataclasses
import math

import numpy as np
import pytest

pb = pytest.importorskip('pybullet')

from eyehand_common.seeds import generator  # noqa: E402
from eyehand_description import config  # noqa: E402
from eyehand_sim import robot_model as rm  # noqa: E402
from eyehand_sim.camera_model import EYES, EyeCalibration, StereoHead  # noqa: E402
from eyehand_sim.true_robot import MAGNITUDES, TrueRobot  # noqa: E402
from eyehand_sim.world import World  # noqa: E402

DEG = math.radians(1.0)


def test_a_seed_always_draws_the_same_robot_and_seeds_differ():
    assert TrueRobot.draw(5) == TrueRobot.draw(5)
    assert TrueRobot.draw(5) != TrueRobot.draw(6)
    assert TrueRobot.draw(5).describe() == TrueRobot.draw(5).describe()
    assert TrueRobot.parse('7') == TrueRobot.draw(7) and TrueRobot.parse(' 7 ') == TrueRobot.draw(7)
    assert TrueRobot.parse('ideal') == TrueRobot.ideal() == TrueRobot() and TrueRobot.parse('IDEAL').is_ideal
    for bad in ('bogus', '-1', '1.5', ''):
        with pytest.raises(ValueError, match="neither 'ideal' nor a non-negative integer"):
            TrueRobot.parse(bad)
    text = TrueRobot.draw(3).describe()
    assert text.startswith('robot seed 3') and len(text.splitlines()) == 9
    for unit in ('deg', 'px', 'mm', 'left camera', 'right camera', 'backlash', 'arm joint offsets'):
        assert unit in text
    assert 'ideal' in TrueRobot.ideal().describe()
    # the lighting is drawn per scene, the same for the same robot and scene
    robot = TrueRobot.draw(3)
    assert robot.lighting(1) == robot.lighting(1) != robot.lighting(2)
    assert robot.lighting(1) != TrueRobot.draw(4).lighting(1)
    assert TrueRobot.ideal().lighting(1) is None


def test_magnitudes_stay_within_their_documented_bounds():
    m = MAGNITUDES
    robots = [TrueRobot.draw(s) for s in range(200)]
    rotations = np.array([c.rotation for r in robots for c in r.cameras])
    assert np.abs(rotations).max() <= m['camera_rotation_max'] <= 1.0 * DEG + 1e-12
    assert 0.2 * DEG < rotations.std() < 0.5 * DEG          # a few tenths of a degree
    scales = np.array([c.focal_scale for r in robots for c in r.cameras])
    assert np.abs(scales - 1.0).max() <= 0.02 and np.abs(scales - 1.0).max() > 0.015
    offsets = np.array([c.principal_offset for r in robots for c in r.cameras])
    assert np.abs(offsets).max() <= 3.0 and np.abs(offsets).max() > 2.5
    baselines = np.array([r.baseline for r in robots])
    assert np.abs(baselines - config.STEREO_BASELINE).max() <= 0.002
    backlash = np.array([r.backlash for r in robots])
    assert backlash.min() >= 0.1 * DEG and backlash.max() <= 0.4 * DEG
    arm = np.array([r.arm_offsets for r in robots])
    assert np.abs(arm).max() <= 0.6 * DEG and 0.2 * DEG < arm.std() < 0.4 * DEG
    r = robots[0]
    assert math.isclose(r.motor_error_sd, 0.1 * DEG) and math.isclose(r.joint_noise_sd, 0.05 * DEG)
    assert r.image_noise_sd == 2.0
    gains = np.array([r.lighting(s).gain for s in range(200)])
    assert gains.min() >= 0.85 and gains.max() <= 1.15
    directions = np.array([r.lighting(s).direction for s in range(200)])
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    elevation = np.arcsin(directions[:, 2])
    assert elevation.min() >= 40 * DEG - 1e-9 and elevation.max() <= 80 * DEG + 1e-9


def test_the_ideal_robot_is_the_nominal_model_exactly():
    nominal = StereoHead()
    ideal = TrueRobot.ideal().head()
    assert ideal.is_nominal and ideal.baseline == nominal.baseline
    for eye in EYES:
        assert ideal.view_matrix(0.2, 0.7, eye) == nominal.view_matrix(0.2, 0.7, eye)
        assert ideal.projection_matrix(eye=eye) == nominal.projection_matrix()
    with World(seed=2) as world, World(seed=2, robot=TrueRobot.ideal()) as same:
        # today's rendering: the nominal matrices, PyBullet's default light, no post-processing
        head = StereoHead()
        pan, tilt = world.set_pan_tilt(0.1, 0.8)
        same.set_pan_tilt(0.1, 0.8)
        for link, _ in world._head_visuals:
            pb.changeVisualShape(world.head_id, link, rgbaColor=(0, 0, 0, 0), physicsClientId=world.client)
        _, _, rgba, _, _ = pb.getCameraImage(head.width, head.height, head.view_matrix(pan, tilt, 'right'),
                                             head.projection_matrix(sample_offset=config.TINY_RENDERER_SAMPLE_OFFSET),
                                             renderer=pb.ER_TINY_RENDERER, shadow=0,
                                             flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=world.client)
        for link, rgba_link in world._head_visuals:
            pb.changeVisualShape(world.head_id, link, rgbaColor=rgba_link, physicsClientId=world.client)
        today = np.asarray(rgba, dtype=np.uint8).reshape(head.height, head.width, 4)[:, :, :3]
        np.testing.assert_array_equal(world.render('right'), today)
        np.testing.assert_array_equal(world.render('right'), world.render('right'))   # no noise
        np.testing.assert_array_equal(same.render('left'), world.render('left'))
        # the head goes exactly where it is told and reports exactly where it is
        assert world.command_pan_tilt(0.3, 0.5) == (0.3, 0.5)
        world.move_head(0.3, 0.5)
        assert world.reported_pan_tilt() == world.pan_tilt() == (0.3, 0.5)
        q = np.array([0.3, 0.5, 1.0, -0.2, 0.4, 0.1])
        world.set_joints(dict(zip(config.ARM_JOINTS, q)))
        assert world.arm_joints().tolist() == q.tolist()
        np.testing.assert_allclose(world.grasp_pose(), rm.forward_kinematics(q), atol=1e-6)


def _marker(world, radius=0.008):
    shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=radius, rgbaColor=[1, 1, 0, 1], physicsClientId=world.client)
    return pb.createMultiBody(0, -1, shape, physicsClientId=world.client)


@pytest.mark.parametrize('robot_seed', [0, 1])
def test_a_true_camera_projects_where_it_renders_and_the_nominal_model_does_not(robot_seed):
    with World(seed=1, num_objects=0, robot=TrueRobot.draw(robot_seed)) as world:
        marker = _marker(world)
        rng = generator(robot_seed, 'test')
        true_errors, nominal_errors = [], []
        for k in range(10):
            point = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.08])
            pb.resetBasePositionAndOrientation(marker, point.tolist(), [0, 0, 0, 1], physicsClientId=world.client)
            pan, tilt = world.set_pan_tilt(*world.head.gaze_at(point + rng.uniform(-0.15, 0.15, 3) * [1, 1, 0])[:2])
            eye = EYES[k % 2]
            _, seg = world.render(eye, segmentation=True)
            rows, cols = np.nonzero(seg == marker)
            assert len(rows) >= 4
            centroid = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
            true_errors.append(np.abs(centroid - world.true_head.project(point[None], pan, tilt, eye)[0][0]).max())
            nominal_errors.append(np.abs(centroid - world.head.project(point[None], pan, tilt, eye)[0][0]).max())
        assert max(true_errors) < 0.5, true_errors
        assert np.mean(nominal_errors) > 1.0 and np.mean(nominal_errors) > 4 * np.mean(true_errors), nominal_errors
        # the same at another resolution: the principal-point offset scales with the image size
        head = world.true_head.with_size(640, 480)
        pan, tilt = world.set_pan_tilt(*world.head.gaze_at((0.05, 0.0, 0.0))[:2])
        pb.resetBasePositionAndOrientation(marker, [0.0, 0.02, 0.01], [0, 0, 0, 1], physicsClientId=world.client)
        _, seg = world.render('left', size=(640, 480), segmentation=True)
        rows, cols = np.nonzero(seg == marker)
        centroid = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
        assert np.abs(centroid - head.project(np.array([[0.0, 0.02, 0.01]]), pan, tilt)[0][0]).max() < 0.5


def test_true_cameras_differ_from_each_other_and_back_project_their_projections():
    head = TrueRobot.draw(2).head()
    points = np.array([[0.1, -0.2, 0.0], [-0.2, 0.25, 0.05]])
    for eye in EYES:
        uv, front = head.project(points, 0.05, 0.75, eye)
        origins, d = head.back_project(uv, 0.05, 0.75, eye)
        t = np.sum((points - origins) * d, axis=1)
        np.testing.assert_allclose(origins + t[:, None] * d, points, atol=1e-9)
        T = head.camera_pose(0.05, 0.75, eye)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert not np.allclose(head.camera_rotation(0.05, 0.75, 'left'), head.camera_rotation(0.05, 0.75, 'right'))
    np.testing.assert_allclose(np.linalg.norm(head.camera_centre(0, 0, 'left') - head.camera_centre(0, 0, 'right')),
                               TrueRobot.draw(2).baseline)
    # the camera_info a head publishes is the design's, whatever the truth
    assert head.camera_info('right') == StereoHead().camera_info('right')


def test_images_get_noise_per_render_and_scene_lighting_reproducibly():
    robot = TrueRobot.draw(4)
    with World(seed=3, robot=robot) as world, World(seed=3, robot=robot) as twin, World(seed=3) as ideal:
        first, second = world.render('left'), world.render('left')
        assert not np.array_equal(first, second)                      # noise per render
        np.testing.assert_array_equal(twin.render('left'), first)     # the same robot, scene and step: same image
        diff = first.astype(float) - second
        assert 2.0 < diff.std() < 3.5   # two draws of sd 2 grey levels (sqrt 2 * 2 = 2.8, rounding and clipping aside)
        world.step(1)
        assert not np.array_equal(world.render('left'), first)
        # the replica of the render process: posed from a snapshot, it renders this world's image
        twin.step(5)
        world.set_pan_tilt(0.1, 0.9)
        np.testing.assert_array_equal(twin.set_pose(world.pose()) or twin.render('right'), world.render('right'))
        with pytest.raises(ValueError, match='robot seed 4 given to a world of robot seed None'):
            ideal.set_pose(world.pose())
        # lighting differs between scenes, and from the ideal robot's
        grey = world.render('left', segmentation=True)
        table = grey[1] == world.table_id
        bright = {}
        for scene in (3, 4, 5):
            world.reset(scene)
            ideal.reset(scene)
            rgb, seg = world.render('left', segmentation=True)
            base, seg0 = ideal.render('left', segmentation=True)
            table = (seg == world.table_id) & (seg0 == ideal.table_id)
            bright[scene] = rgb[table].mean() / base[table].mean()
        assert len({round(v, 3) for v in bright.values()}) == 3, bright
        assert all(0.6 < v < 1.5 for v in bright.values()), bright


def _settle(world, pan, tilt):
    target = world.command_pan_tilt(pan, tilt)
    world.move_head(*target)
    return target


def test_backlash_ends_each_side_of_the_target_and_the_encoder_reports_the_command():
    drawn = TrueRobot.draw(3)
    exact = dataclasses.replace(drawn, motor_error_sd=0.0, joint_noise_sd=0.0)
    c_pan, c_tilt = 0.2, 0.8
    with World(seed=0, robot=exact) as world:
        _settle(world, c_pan - 2 * DEG, c_tilt - 2 * DEG)
        from_below = _settle(world, c_pan, c_tilt)
        assert world.reported_pan_tilt() == (c_pan, c_tilt)
        _settle(world, c_pan + 2 * DEG, c_tilt + 2 * DEG)
        from_above = _settle(world, c_pan, c_tilt)
        assert world.reported_pan_tilt() == (c_pan, c_tilt)
        np.testing.assert_allclose(np.subtract(from_above, from_below), drawn.backlash, atol=1e-12)
        np.testing.assert_allclose(from_below, np.array([c_pan, c_tilt]) - np.array(drawn.backlash) / 2, atol=1e-12)
        # reversing by less than the dead band does not move the output
        _settle(world, c_pan + 0.02 * DEG, c_tilt)
        assert world.pan_tilt()[0] == from_above[0]
        # on the way, the encoder goes from where it was to the command with the joint
        world.set_pan_tilt(0.0, c_tilt)
        target = world.command_pan_tilt(0.1, c_tilt)
        world.move_head((0.0 + target[0]) / 2, c_tilt)
        assert math.isclose(world.reported_pan_tilt()[0], 0.05, abs_tol=1e-12)
        assert world.joint_states()[1][-2:] == list(world.reported_pan_tilt())
        # set_pan_tilt is the exact teleport
        assert world.set_pan_tilt(0.3, 0.4) == world.pan_tilt() == world.reported_pan_tilt() == (0.3, 0.4)
    with World(seed=0, robot=drawn) as world:   # with motor error and reading noise: per move and per reading
        below, above, reported = [], [], []
        for k in range(30):
            _settle(world, c_pan - 2 * DEG, c_tilt - 2 * DEG)
            below.append(_settle(world, c_pan, c_tilt))
            reported.append(world.reported_pan_tilt())
            _settle(world, c_pan + 2 * DEG, c_tilt + 2 * DEG)
            above.append(_settle(world, c_pan, c_tilt))
            reported.append(world.reported_pan_tilt())
        below, above, reported = np.array(below), np.array(above), np.array(reported)
        np.testing.assert_allclose((above - below).mean(axis=0), drawn.backlash, atol=0.08 * DEG)
        assert 0.05 * DEG < (above - below).std(axis=0).min() < 0.25 * DEG   # motor error sd 0.1 deg, twice
        error = reported - [c_pan, c_tilt]
        assert np.abs(error.mean(axis=0)).max() < 0.03 * DEG and 0.03 * DEG < error.std() < 0.07 * DEG
        # the same command again is no new move: no new motor error
        target = world.head_target()
        assert world.command_pan_tilt(c_pan, c_tilt) == target


def test_arm_joint_offsets_show_in_the_gripper_pose_but_not_in_the_reported_posture():
    robot = dataclasses.replace(TrueRobot.draw(1), link_errors=(0.0,) * 4, arm_repeatability_sd=0.0)
    offsets = np.array(robot.arm_offsets)
    with World(seed=0, robot=robot) as world:
        np.testing.assert_allclose(world.arm_joints(), config.ARM_HOME, atol=1e-12)
        q = np.array([-1.2, 0.6, 1.1, 0.2, 1.2, 0.3])
        world.set_joints(dict(zip(config.ARM_JOINTS, q)))
        np.testing.assert_allclose(world.arm_joints(), q, atol=1e-12)
        np.testing.assert_allclose(world.joint_states()[1][:6], q, atol=1e-12)
        physical = world.grasp_pose()
        np.testing.assert_allclose(physical, rm.forward_kinematics(q + offsets), atol=1e-6)
        assert np.linalg.norm(physical[:3, 3] - rm.forward_kinematics(q)[:3, 3]) > 0.002   # mm off
        target = q + 0.05
        world.command_arm(target)
        world.step(240)
        np.testing.assert_allclose(world.arm_joints(), target, atol=1e-3)
        np.testing.assert_allclose(world.grasp_pose(), rm.forward_kinematics(world.arm_joints() + offsets), atol=1e-6)
        # the collision check takes reported angles and leaves the world as it was
        before = world.arm_joints()
        assert not world.path_collides(before, before + 0.02)
        np.testing.assert_allclose(world.arm_joints(), before, atol=1e-12)


def test_the_render_process_renders_the_true_robot_as_the_world_would():
    from eyehand_sim.renderer import RenderProcess
    robot = TrueRobot.draw(2)
    with World(seed=6, num_objects=5, robot=robot) as world:
        renderer = RenderProcess(world)
        try:
            world.step(3)
            world.move_head(*world.command_pan_tilt(0.05, 0.8))
            renderer.request('frame', ('left', 'right'), world.pose())
            token, images = renderer.wait()
            assert token == 'frame'
            for eye in EYES:
                np.testing.assert_array_equal(images[eye], world.render(eye))
        finally:
            renderer.close()
    with World(seed=6, num_objects=5) as ideal:
        assert not np.array_equal(images['left'], ideal.render('left'))


def test_link_lengths_and_repeatability_move_the_physical_gripper_but_not_the_reported_posture():
    q = np.array([-1.2, 0.6, 1.1, 0.2, 1.2, 0.3])
    longer = dataclasses.replace(TrueRobot.draw(1), arm_offsets=(0.0,) * 6, arm_repeatability_sd=0.0,
                                 link_errors=(0.0, 0.0, 0.0, 0.001))
    with World(seed=0, robot=longer) as world:
        world.set_joints(dict(zip(config.ARM_JOINTS, q)))
        np.testing.assert_allclose(world.arm_joints(), q, atol=1e-12)
        # 1 mm more from the wrist to the grasp point: the grasp point 1 mm further along the approach axis
        expected = rm.forward_kinematics(q) @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.001], [0, 0, 0, 1]])
        np.testing.assert_allclose(world.grasp_pose(), expected, atol=1e-6)
    sd = math.radians(0.03)
    shaky = dataclasses.replace(TrueRobot.draw(1), arm_repeatability_sd=sd)
    offsets = np.array(shaky.arm_offsets)
    with World(seed=0, robot=shaky) as world:
        ends = []
        for k in range(8):
            world.move_arm(q if k % 2 else q + 0.1, check_collision=False)
            if k % 2:
                np.testing.assert_allclose(world.arm_joints(), q, atol=2e-3)    # the encoders: where it was sent
                ends.append(world._pb(pb.getJointStates, world.arm_id, world._arm_idx))
        physical = np.array([[s[0] for s in e] for e in ends]) - offsets - q
        spread = physical.std(axis=0)
        assert 0.2 * sd < spread.mean() < 3 * sd, np.degrees(spread)   # it settles elsewhere each move


def test_a_distorting_lens_moves_the_brick_in_the_image_as_the_true_camera_projects_it():
    """The renderer's pinhole image is warped by the true camera's radial distortion: a brick near the image
    edge lands where the true head's project() says, not where the pinhole camera would put it."""
    lens = EyeCalibration(k1=-0.05)
    robot = dataclasses.replace(TrueRobot.ideal(), seed=99, cameras=(lens, lens), image_noise_sd=0.0)
    with World(seed=0, num_objects=0, robot=robot) as world:
        head, pinhole = world.true_head, StereoHead()
        pan, tilt = world.pan_tilt()
        found = 0
        origins, rays = head.back_project(np.array([[45.0, 40.0], [275.0, 45.0], [50.0, 195.0], [270.0, 200.0]]),
                                          pan, tilt, 'left')
        height = config.BRICK_SIZE[2]
        for o, d in zip(origins, rays):     # the brick's top centre seen near the image's corners
            x, y, _ = o + d * (height - o[2]) / d[2]
            world.place_brick(x, y, 0.0)
            top = np.array([[x, y, config.BRICK_SIZE[2]]])
            image, seg = world.render('left', segmentation=True)
            mask = seg == world._objects[config.BRICK_NAME]['id']
            if mask.sum() < 30 or not head.in_image(head.project(top, pan, tilt, 'left')[0])[0]:
                continue
            vs, us = np.nonzero(mask)
            centroid = np.array([us.mean() + 0.5, vs.mean() + 0.5])
            true_uv = head.project(top, pan, tilt, 'left')[0][0]
            plain_uv = pinhole.project(top, pan, tilt, 'left')[0][0]
            assert np.linalg.norm(plain_uv - true_uv) > 1.0                  # the lens moves it by pixels
            assert np.linalg.norm(centroid - true_uv) < np.linalg.norm(centroid - plain_uv)
            found += 1
        assert found >= 2
        # the inverse of the distortion
        uv = np.array([[3.0, 4.0], [300.0, 200.0], [160.0, 120.0]])
        back = head.undistorted(uv, 'left')
        ray_o, ray_d = head.back_project(uv, pan, tilt, 'left')
        again = head.project(ray_o + 0.5 * ray_d, pan, tilt, 'left')[0]
        np.testing.assert_allclose(again, uv, atol=1e-6)
        assert np.abs(back - uv).max() > 1.0
