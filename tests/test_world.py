import colorsys
import math

import numpy as np
import pytest

pb = pytest.importorskip('pybullet')

from eyehand_description import config  # noqa: E402
from eyehand_sim import robot_model as rm  # noqa: E402
from eyehand_sim.world import World  # noqa: E402


@pytest.fixture(scope='module')
def world():
    w = World(seed=0)
    yield w
    w.close()


def test_scene_contents_follow_the_issue(world):
    world.reset(3)
    gt = world.ground_truth()
    assert len(gt) == 1 + config.NUM_OBJECTS
    red = [o for o in gt if o['colour'] == 'red']
    assert [o['name'] for o in red] == [config.BRICK_NAME]
    brick = red[0]
    np.testing.assert_allclose(brick['size'], config.BRICK_SIZE)
    assert math.isclose(brick['size'][0], 0.074)
    assert brick['size'][1] + 0.01 < 2 * config.GRIPPER_OPEN   # fits the open gripper with margin
    others = [o for o in gt if o['name'] != config.BRICK_NAME]
    assert len({o['colour'] for o in others}) >= 6
    assert {o['shape'] for o in others} == {'box', 'cylinder'}
    # rendered colours are hue-distinct from red (the colour gate's target)
    for name, rgba in config.OBJECT_COLOURS.items():
        hue = colorsys.rgb_to_hsv(*rgba[:3])[0] * 360
        assert min(hue, 360 - hue) >= 45, name
    xy = np.array([o['position'][:2] for o in gt])
    radius = np.array([math.hypot(*o['size'][:2]) / 2 for o in gt])
    assert (np.abs(xy) + radius[:, None] <= 0.4).all()
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert (d >= radius[:, None] + radius[None] - 1e-9).all()   # footprints do not overlap
    assert config.REACHABLE_RECT_X[0] <= brick['position'][0] <= config.REACHABLE_RECT_X[1]
    assert config.REACHABLE_RECT_Y[0] <= brick['position'][1] <= config.REACHABLE_RECT_Y[1]
    for o in gt:   # resting on the table
        assert math.isclose(o['position'][2], o['size'][2] / 2, abs_tol=1e-9)


def test_reset_is_determined_by_the_seed(world):
    def scene(seed):
        world.reset(seed, num_objects=10)
        return [(o['name'], o['colour'], o['shape'], tuple(np.round(o['position'], 9)), tuple(o['size']))
                for o in world.ground_truth()]
    a, b, c = scene(5), scene(6), scene(5)
    assert a == c and a != b
    assert len(a) == 11
    world.reset(0, num_objects=config.NUM_OBJECTS)


def test_a_scene_built_in_slices_is_the_reset_scene_and_an_impossible_plan_leaves_the_world_be(world):
    def scene():
        return [(o['name'], o['colour'], o['shape'], tuple(np.round(o['position'], 9)), tuple(o['size']))
                for o in world.ground_truth()]
    world.reset(5, num_objects=20)
    whole = scene()
    world.reset(0, num_objects=3)
    slices = world.build_scene(world.plan_scene(5, 20), bodies_per_slice=8)
    sizes = []
    for _ in slices:
        sizes.append(len(world.ground_truth()))
    assert sizes == [0, 8, 16] and scene() == whole and world.scene == (5, 20, None)
    with pytest.raises(RuntimeError, match='without overlap'):
        world.plan_scene(1, 500)
    assert scene() == whole and world.num_objects == 20
    world.reset(0, num_objects=config.NUM_OBJECTS)


def test_joints_get_set_and_pan_tilt_clamping(world):
    world.reset(0)
    j = world.get_joints()
    assert set(j) == set(config.ARM_JOINTS + config.GRIPPER_JOINTS + (config.PAN_JOINT, config.TILT_JOINT))
    np.testing.assert_allclose([j[n] for n in config.ARM_JOINTS], config.ARM_HOME, atol=1e-9)
    q = np.array([0.3, 0.5, 1.0, -0.2, 0.4, 0.1])
    world.set_joints(dict(zip(config.ARM_JOINTS, q)))
    np.testing.assert_allclose(world.arm_joints(), q, atol=1e-12)
    world.step(60)   # the motors hold a teleported posture
    np.testing.assert_allclose(world.arm_joints(), q, atol=1e-3)
    np.testing.assert_allclose(world.grasp_pose(), rm.forward_kinematics(world.arm_joints()), atol=1e-6)
    pan, tilt = world.set_pan_tilt(5.0, -5.0)
    assert (pan, tilt) == (config.PAN_LIMITS[1], config.TILT_LIMITS[0])
    assert world.pan_tilt() == (pan, tilt)
    with pytest.raises(KeyError, match='elbow'):
        world.set_joints({'elbow': 0.0})
    names, pos, vel, eff = world.joint_states()
    assert names == list(world.get_joints()) and len(pos) == len(vel) == len(eff) == 10
    assert pos == list(world.get_joints().values())
    # a node drives the motors and steps physics itself
    target = q + 0.1
    world.command_arm(target)
    world.step(240)
    np.testing.assert_allclose(world.arm_joints(), target, atol=1e-3)
    with pytest.raises(ValueError, match='outside the joint limits'):
        world.command_arm([4.0, 0, 0, 0, 0, 0])
    t0 = world.time
    world.step(24)
    assert math.isclose(world.time - t0, 24 * config.TIME_STEP)
    world.reset(0)
    assert world.time == 0.0


def test_finger_commands_reach_their_targets_when_nothing_is_in_the_way(world):
    world.reset(0, num_objects=0)
    world.command_fingers(0.01, 0.02)
    world.step(240)
    fingers = [world.get_joints()[n] for n in config.GRIPPER_JOINTS]
    np.testing.assert_allclose(fingers, [0.01, 0.02], atol=5e-4)   # not squeezed: nothing stopped them
    world.command_gripper(open=False)
    world.step(240)
    assert world.gripper_opening() < 1e-3
    assert not world.brick_held()
    with pytest.raises(ValueError, match='outside the finger travel'):
        world.command_fingers(0.04, 0.0)
    world.reset(0)


@pytest.mark.parametrize('size', [None, (640, 480)])
def test_render_agrees_with_the_camera_model(world, size):
    world.reset(1, num_objects=0)
    head = world.head if size is None else world.head.with_size(*size)
    shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.008, rgbaColor=[1, 1, 0, 1], physicsClientId=world.client)
    marker = pb.createMultiBody(0, -1, shape, physicsClientId=world.client)
    try:
        errors = []
        for k, (point, aim) in enumerate([((0.1, 0.1, 0.02), (0.0, 0.0, 0.0)), ((-0.3, 0.25, 0.05), (-0.2, 0.2, 0.0)),
                                           ((0.3, -0.3, 0.01), (0.35, -0.2, 0.0)), ((0.0, -0.1, 0.1), (0.1, 0.0, 0.0))]):
            pb.resetBasePositionAndOrientation(marker, point, [0, 0, 0, 1], physicsClientId=world.client)
            pan, tilt = world.set_pan_tilt(*head.gaze_at(aim)[:2])
            eye = ('left', 'right')[k % 2]
            rgb, seg = world.render(eye, size=size, segmentation=True)
            assert rgb.shape == (head.height, head.width, 3) and rgb.dtype == np.uint8
            rows, cols = np.nonzero(seg == marker)
            assert len(rows) >= 4
            uv, front = head.project(np.array([point]), pan, tilt, eye)
            errors.append(np.abs(np.array([cols.mean() + 0.5, rows.mean() + 0.5]) - uv[0]).max())
        assert max(errors) < 1.0, errors
    finally:
        pb.removeBody(marker, physicsClientId=world.client)
    left, right = world.render_stereo(size)
    assert left.shape == right.shape and not np.array_equal(left, right)


def test_brick_is_red_in_the_image_where_the_model_projects_it(world):
    world.reset(2)
    pos, _ = world.brick_pose()
    pan, tilt = world.set_pan_tilt(*world.head.gaze_at(pos)[:2])
    rgb = world.render('left').astype(int)
    uv, _ = world.head.project(pos[None], pan, tilt, 'left')
    u, v = np.floor(uv[0]).astype(int)
    r, g, b = rgb[v, u]
    assert r > 100 and r > 2 * g and r > 2 * b


def test_home_posture_leaves_the_table_in_view(world):
    world.reset(0, num_objects=0)
    xs, ys = np.meshgrid(np.linspace(-0.39, 0.39, 40), np.linspace(-0.39, 0.39, 40))
    table = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    seen = 0
    for aim in [(-0.3, -0.35, 0.0), (0.3, -0.35, 0.0), (0.0, -0.3, 0.0), (0.0, 0.0, 0.0)]:
        pan, tilt = world.set_pan_tilt(*world.head.gaze_at(aim)[:2])
        _, seg = world.render('left', segmentation=True)
        uv, front = world.head.project(table, pan, tilt, 'left')
        inside = front & world.head.in_image(uv)
        px = np.floor(uv[inside]).astype(int)
        ids = seg[px[:, 1], px[:, 0]]
        seen += len(ids)
        assert not (ids == world.arm_id).any()
        assert np.isin(ids, [world.table_id, world.object_ids()[config.BRICK_NAME]]).all()
    assert seen > 1000


def test_path_collision_checking(world):
    world.reset(0, num_objects=0)
    pos, yaw = world.brick_pose()
    above = rm.inverse_kinematics_down(pos + [0.0, 0.0, 0.10], yaw + math.pi / 2)[0]
    into_table = rm.inverse_kinematics_down((pos[0] + 0.1, pos[1], -0.02), yaw + math.pi / 2)[0]
    world.set_joints(dict(zip(config.ARM_JOINTS, above)))
    before = world.arm_joints()
    assert not world.path_collides(above, above)
    assert world.path_collides(above, into_table)
    np.testing.assert_allclose(world.arm_joints(), before)  # the check leaves the arm where it was
    # coming down onto the brick with the closing axis along it hits the brick...
    on_brick = rm.inverse_kinematics_down(pos + [0.0, 0.0, 0.006], yaw)[0]
    assert world.path_collides(above, on_brick)
    assert not world.path_collides(above, on_brick, ignore=(config.BRICK_NAME,))
    # ...and a refused move does not move the arm
    assert world.move_arm(on_brick) is True
    np.testing.assert_allclose(world.arm_joints(), before, atol=1e-9)
    # folding the forearm into the upper arm is a collision too (self-collision)
    home = np.array(config.ARM_HOME)
    folded = home.copy()
    folded[2] = math.radians(160)
    assert not world.path_collides(home, home)
    assert world.path_collides(folded, folded)
    # across the brick the fingers clear it; turned, the brick is in the way again
    across = rm.inverse_kinematics_down(pos + [0.0, 0.0, 0.006], yaw + math.pi / 2)[0]
    assert not world.path_collides(above, across)
    world.place_brick(pos[0], pos[1], yaw + math.pi / 2)
    assert world.path_collides(above, across)


def test_a_path_may_leave_a_contact_it_starts_in_but_not_come_closer(world):
    # fingertips that grasped low come to rest within the margin of the table: lifting away is no collision
    world.reset(0, num_objects=0)
    pos, yaw = world.brick_pose()
    xy = (pos[0] + 0.1, pos[1])

    def down_to(z):
        return rm.inverse_kinematics_down((*xy, z), yaw)[0]
    above = down_to(0.10)
    clear, into = 0.05, -0.02
    for _ in range(30):                 # the lowest height the way down from above is clear to (within 0.1 mm)
        mid = 0.5 * (clear + into)
        clear, into = (mid, into) if not world.path_collides(above, down_to(mid)) else (clear, mid)
    low = down_to(clear - 0.0005)       # 0.5 mm lower: within the margin, not touching
    assert world.path_collides(above, low)
    assert not world.path_collides(low, above)                  # lifting away from the table
    assert not world.path_collides(low, low)
    assert world.path_collides(low, down_to(clear - 0.0015))    # 1 mm closer
    assert world.path_collides(low, down_to(-0.02))


def test_the_touch_sensor_feels_a_held_brick_reach_the_table(world):
    # a brick held as grasped lies on the table exactly at the nominal grasp of the ideal robot
    world.reset(0, num_objects=0)
    xy, yaw = (0.05, -0.2), 0.7

    def at(dz):
        return rm.inverse_kinematics_down((*xy, config.BRICK_GRASP_Z + dz), yaw)[0]
    before = (world.arm_joints(), world.brick_pose())
    assert not world.held_brick_touches_table(at(0.0005))
    assert world.held_brick_touches_table(at(-0.0005))
    assert world.held_brick_touches_table(at(-0.01))
    assert not world.held_brick_touches_table(at(0.05))
    after = (world.arm_joints(), world.brick_pose())
    assert np.allclose(before[0], after[0]) and np.allclose(before[1][0], after[1][0]) and before[1][1] == after[1][1]


def test_the_touch_sensor_feels_the_physical_arm():
    # a true robot's arm joints sit off their commands: the nominal posture's brick may hang above the table or
    # press into it, and not the same for every IK branch
    from eyehand_sim.true_robot import TrueRobot
    with World(seed=0, num_objects=0, robot=TrueRobot.draw(1)) as w:
        touched = [w.held_brick_touches_table(q)
                   for q in rm.inverse_kinematics_down((0.0, -0.225, config.BRICK_GRASP_Z + 0.0015), 0.3)]
    assert any(touched) and not all(touched)


def test_pick_and_place_lifts_the_brick_by_friction():
    with World(seed=4, num_objects=1) as w:
        w.place_object('object_00', 0.35, 0.35, 0.0)   # out of the way until needed
        pos, yaw = w.brick_pose()
        closing_yaw = yaw + math.pi / 2      # fingers close across the brick's width
        pre, pre_branch = rm.inverse_kinematics_down(pos[:2].tolist() + [config.BRICK_GRASP_Z + config.PRE_GRASP_HEIGHT],
                                                     closing_yaw, return_branches=True)
        grasp, grasp_branch = rm.inverse_kinematics_down(pos[:2].tolist() + [config.BRICK_GRASP_Z], closing_yaw,
                                                         return_branches=True)
        pairs = [(pre[i], grasp[list(grasp_branch).index(b)]) for i, b in enumerate(pre_branch) if b in grasp_branch]
        free = [(p, g) for p, g in pairs
                if not w.path_collides(w.arm_joints(), p) and not w.path_collides(p, g)]
        assert free, 'no collision-free IK branch to the brick'
        q_pre, q_grasp = free[0]
        w.gripper(open=True)
        assert w.move_arm(q_pre) is False
        assert w.move_arm(q_grasp) is False
        np.testing.assert_allclose(w.grasp_pose()[:3, 3], rm.forward_kinematics(q_grasp)[:3, 3], atol=5e-4)
        opening = w.close_gripper()
        assert abs(opening - config.BRICK_SIZE[1]) < 0.002     # stopped by the brick
        assert w.brick_held()
        z0 = w.brick_pose()[0][2]
        assert w.move_arm(q_pre) is False
        w.step(120)
        lifted = w.brick_pose()[0]
        assert lifted[2] - z0 > 0.05
        # held by contact and friction: no constraint ties the brick to the gripper
        assert pb.getNumConstraints(physicsClientId=w.client) == 0
        assert w.brick_held()
        # a collision query (a long one: pybullet drops the finger contacts' forces on it) leaves
        # the brick held, so the next query carries the brick along too
        assert not w.path_collides(q_pre, config.ARM_HOME)
        assert w.brick_held()
        # the held brick is carried along in the path check: an object under its
        # end (well clear of the fingers) blocks the way down, the table does not
        assert not w.path_collides(q_pre, q_grasp)
        size = w.ground_truth()[-1]['size']
        along = np.array([math.cos(yaw), math.sin(yaw)])
        spot = pos[:2] + along * (config.BRICK_SIZE[0] / 2 + size[0] / 2 - 0.008)
        w.place_object('object_00', spot[0], spot[1], yaw)
        held_at = w.brick_pose()[0]
        assert w.path_collides(q_pre, q_grasp)
        np.testing.assert_allclose(w.brick_pose()[0], held_at)   # the check put the brick back
        w.place_object('object_00', 0.35, 0.35, 0.0)
        # put it back down
        assert w.move_arm(q_grasp) is False
        w.gripper(open=True)
        assert not w.brick_held()
        assert w.move_arm(q_pre) is False
        placed, _ = w.brick_pose()
        assert abs(placed[2] - config.BRICK_SIZE[2] / 2) < 1e-3
        assert np.linalg.norm(placed[:2] - pos[:2]) < 0.01


def test_two_worlds_in_one_process_are_independent():
    with World(seed=1, num_objects=5) as a, World(seed=2, num_objects=5) as b:
        assert a.client != b.client
        a.set_joints({config.ARM_JOINTS[0]: 0.5})
        assert b.get_joints()[config.ARM_JOINTS[0]] == pytest.approx(config.ARM_HOME[0])
        assert not np.allclose(a.brick_pose()[0], b.brick_pose()[0])
