"""Data generation invariants, on the PyBullet world (a few placements only)."""
import math

import numpy as np
import pytest

from eyehand_common.io import ModelFileError
from eyehand_grasp.collection import collect_patterns, load_patterns, postures_for, save_patterns
from eyehand_grasp.graspability import orientation_error
from eyehand_sim import config
from eyehand_sim import robot_model as rm
from eyehand_sim.camera_model import StereoHead

world_module = pytest.importorskip('eyehand_sim.world')


@pytest.fixture(scope='module')
def world():
    w = world_module.World(gui=False, seed=0, num_objects=0)
    yield w
    w.close()


@pytest.fixture(scope='module')
def data(world):
    return collect_patterns(8, seed=3, split='train', world=world, progress=False)


def test_postures_reach_grasp_and_pre_grasp_poses():
    position = np.array([0.05, -0.2, config.BRICK_GRASP_Z])
    options = postures_for(position, 2.0)
    assert len(options) >= 2
    for pre, grasp in options.values():
        assert rm.within_limits(pre) and rm.within_limits(grasp)
        dp, da = rm.pose_error(rm.forward_kinematics(grasp), rm.grasp_pose(position, 2.0))
        assert dp < 1e-6 and da < 1e-6
        dp, da = rm.pose_error(rm.forward_kinematics(pre), rm.grasp_pose(position + [0, 0, 0.06], 2.0))
        assert dp < 1e-6 and da < 1e-6
        assert np.abs(pre - grasp).max() < math.radians(60)  # a short vertical move, no wrist turn


def test_fk_of_stored_grasp_posture_is_the_brick_pose(data):
    T = rm.forward_kinematics(data['grasp_postures'])
    brick = data['brick_pose']
    assert np.allclose(T[:, :2, 3], brick[:, :2], atol=1e-6)
    assert np.allclose(T[:, 2, 3], brick[:, 2] + config.BRICK_GRASP_Z - config.BRICK_SIZE[2] / 2, atol=1e-6)
    assert np.allclose(T[:, 2, 2], -1.0, atol=1e-9)  # facing down
    yaw = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    assert np.all(orientation_error(yaw + math.pi / 2, brick[:, 3]) < 1e-6)  # closing axis across the brick
    lo, hi = np.array([config.REACHABLE_RECT_X, config.REACHABLE_RECT_Y]).T
    assert np.all((brick[:, :2] >= lo) & (brick[:, :2] <= hi))


def test_two_different_ik_solutions_per_placement_with_one_view(data):
    assert len(data['grasp_postures']) == 8
    for p in np.unique(data['placement']):
        rows = np.flatnonzero(data['placement'] == p)
        assert len(rows) == 2
        a, b = data['grasp_postures'][rows]
        assert np.abs(rm.wrap_angle(a - b)).max() > 0.1
        assert data['branch'][rows[0]] != data['branch'][rows[1]]
        assert data['executed'][rows].tolist() == [True, False]
        assert np.array_equal(data['shape'][rows[0]], data['shape'][rows[1]])
        assert np.array_equal(data['brick_pose'][rows[0]], data['brick_pose'][rows[1]])


def test_pan_tilt_foveate_the_brick_and_shape_sees_it(data):
    head = StereoHead()
    for (pan, tilt), brick in zip(data['pan_tilt'], data['brick_pose']):
        uv, _ = head.project(brick[None, :3], pan, tilt, 'left')
        # the cyclopean line of sight hits the brick: the left image has it half a baseline off centre
        assert abs(uv[0, 1] - head.cy) < 1.0 and abs(uv[0, 0] - head.cx) < 40
    assert np.all(data['shape'].sum(1) > 100)


def test_same_seed_same_data_and_splits_differ(world, data):
    again = collect_patterns(8, seed=3, split='train', world=world, progress=False)
    assert np.array_equal(again['grasp_postures'], data['grasp_postures'])
    assert np.allclose(again['shape'], data['shape'])
    test = collect_patterns(2, seed=3, split='test', world=world, progress=False)
    assert not np.allclose(test['brick_pose'][0], data['brick_pose'][0])


def test_file_round_trip_and_wrong_kind(tmp_path, data):
    path = save_patterns(tmp_path / 'p.npz', data)
    back = load_patterns(path)
    assert np.array_equal(back['grasp_postures'], data['grasp_postures'])
    assert str(back['camera_mode']) == 'fixed'
    from eyehand_common.io import save_npz
    other = save_npz(tmp_path / 'o.npz', 'abstract_rnn', 1, x=np.zeros(1))
    with pytest.raises(ModelFileError, match='o.npz'):
        load_patterns(other)


def test_faithful_mode_executes_the_sequence(world):
    d = collect_patterns(2, seed=4, split='train', mode='faithful', world=world, progress=False)
    fast = collect_patterns(2, seed=4, split='train', mode='fast', world=world, progress=False)
    # same placements and labels; the image is taken of the brick re-placed at the labelled pose
    assert np.array_equal(d['grasp_postures'], fast['grasp_postures'])
    assert np.allclose(d['shape'], fast['shape'])


def test_rendered_brick_orientations_give_distinct_shape_features(world):
    from eyehand_grasp.collection import FIXED_GAZE_POINT
    from eyehand_grasp.shape_features import shape_features
    world.set_joints(dict(zip(config.ARM_JOINTS, config.ARM_HOME)))
    world.set_pan_tilt(*StereoHead().gaze_at(FIXED_GAZE_POINT)[:2])
    feats = []
    for yaw_deg in (0, 45, 90, 135, 180):
        world.place_brick(0.0, -0.22, math.radians(yaw_deg))
        feats.append(shape_features(world.render('left', config.IMAGE_SIZE)))
    feats = np.array(feats)
    assert np.all(feats.sum(1) > 100)
    # 0 and 180 deg look the same (the brick's symmetry), every 45 deg step differs clearly
    assert np.allclose(feats[0], feats[4], rtol=0.05, atol=5)
    for i in range(4):
        for j in range(i + 1, 4):
            assert np.linalg.norm(feats[i] - feats[j]) > 0.1 * np.linalg.norm(feats[i]), (i, j)
