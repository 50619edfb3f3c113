import math

import numpy as np
import pytest

from eyehand_common.seeds import generator
from eyehand_description import config, joints
from eyehand_sim import robot_model as rm

POS_TOL_M = 1e-5          # 0.01 mm
ANG_TOL_RAD = math.radians(0.01)


def random_joints(rng, n):
    return rng.uniform(joints.JOINT_LIMITS[:, 0], joints.JOINT_LIMITS[:, 1], size=(n, 6))


def test_forward_kinematics_shapes_and_zero_posture():
    T = rm.forward_kinematics(np.zeros(6))
    assert T.shape == (4, 4)
    top = np.array(config.ARM_BASE_XYZ) + [0, 0, config.SHOULDER_HEIGHT + config.UPPER_ARM_LENGTH
                                            + config.FOREARM_LENGTH + config.WRIST_TO_GRASP]
    np.testing.assert_allclose(T[:3, 3], top, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)
    assert rm.forward_kinematics(np.zeros((5, 6))).shape == (5, 4, 4)
    with pytest.raises(ValueError, match='5 joints, expected 6'):
        rm.forward_kinematics(np.zeros(5))
    with pytest.raises(ValueError, match='4 x 4'):
        rm.inverse_kinematics(np.eye(3))


def test_batched_forward_kinematics_matches_single():
    q = random_joints(generator(1, 'test'), 20)
    T = rm.forward_kinematics(q)
    for i in range(len(q)):
        np.testing.assert_allclose(T[i], rm.forward_kinematics(q[i]), atol=1e-14)


def test_ik_round_trip_over_1000_random_reachable_poses():
    rng = generator(0, 'test')
    q = random_joints(rng, 1000)
    T = rm.forward_kinematics(q)
    counts = []
    for i in range(len(q)):
        sols = rm.inverse_kinematics(T[i])
        counts.append(len(sols))
        assert len(sols) >= 1
        assert joints.within_limits(sols).all()
        dp, da = rm.pose_error(rm.forward_kinematics(sols), T[i])
        assert dp.max() < POS_TOL_M and da.max() < ANG_TOL_RAD, (i, dp.max(), da.max())
        # the posture that produced the pose is one of the solutions
        assert np.min(np.max(np.abs(joints.wrap_angle(sols - q[i])), axis=1)) < 1e-7
    assert max(counts) == 8 and len(set(counts)) > 1  # limits cut some branches, not all


def test_ik_down_round_trip_and_several_branches_on_the_grasp_rectangle():
    rng = generator(2, 'test')
    n = 300
    xy = np.column_stack([rng.uniform(*config.REACHABLE_RECT_X, n), rng.uniform(*config.REACHABLE_RECT_Y, n)])
    yaw = rng.uniform(0, 2 * math.pi, n)
    for height in (config.BRICK_GRASP_Z, config.BRICK_GRASP_Z + config.PRE_GRASP_HEIGHT):
        for (x, y), a in zip(xy, yaw):
            target = rm.grasp_pose((x, y, height), a)
            sols, branches = rm.inverse_kinematics_down((x, y, height), a, return_branches=True)
            # shoulder front/back x wrist flip, elbow up, everywhere on the rectangle
            assert {0, 1, 4, 5} <= set(branches.tolist()), (x, y, height, branches)
            dp, da = rm.pose_error(rm.forward_kinematics(sols), target)
            assert dp.max() < POS_TOL_M and da.max() < ANG_TOL_RAD
            T = rm.forward_kinematics(sols)
            np.testing.assert_allclose(T[:, :3, 2], np.tile([0.0, 0.0, -1.0], (len(sols), 1)), atol=1e-9)
            assert np.allclose(joints.wrap_angle(np.array([rm.grasp_yaw(t) for t in T]) - a + 1.0), 1.0)


def _numerical_ik(T_targets, starts, iterations=40):
    """Damped Newton from every start on every target; returns converged joints per target."""
    m, s = len(T_targets), len(starts)
    target = np.repeat(T_targets, s, axis=0)
    q = np.tile(starts, (m, 1))

    def residual(q):
        T = rm.forward_kinematics(q)
        dp = target[:, :3, 3] - T[:, :3, 3]
        R = target[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)
        skew = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
        sin = np.linalg.norm(skew, axis=1) / 2.0
        angle = np.arctan2(sin, (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0)
        scale = np.where(sin > 1e-12, angle / np.maximum(2.0 * sin, 1e-300), 0.5)
        return np.concatenate([dp, skew * scale[:, None]], axis=1)  # position and rotation-vector error

    eps = 1e-6
    for _ in range(iterations):
        e = residual(q)
        J = np.empty((len(q), 6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            J[:, :, j] = (residual(q - dq) - residual(q + dq)) / (2 * eps)  # = d fk / dq
        A = np.swapaxes(J, 1, 2) @ J + 1e-8 * np.eye(6)
        step = np.linalg.solve(A, (np.swapaxes(J, 1, 2) @ e[:, :, None]))[:, :, 0]
        step *= np.minimum(1.0, 1.0 / np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-12))
        q = joints.wrap_angle(q + step)
    dp, da = rm.pose_error(rm.forward_kinematics(q), target)
    ok = (dp < 1e-9) & (da < 1e-9)
    out = []
    for i in range(m):
        sel = slice(i * s, (i + 1) * s)
        qi = q[sel][ok[sel]]
        qi = qi[joints.within_limits(qi)] if len(qi) else qi
        unique = []
        for cand in qi:
            if not any(np.max(np.abs(joints.wrap_angle(cand - u))) < 1e-5 for u in unique):
                unique.append(cand)
        out.append(np.array(unique).reshape(-1, 6))
    return out


def test_solution_count_matches_brute_force_numerical_search():
    rng = generator(3, 'test')
    q = random_joints(rng, 16)
    down = [rm.grasp_pose((x, y, z), a) for x, y, z, a in
            zip(rng.uniform(*config.REACHABLE_RECT_X, 8), rng.uniform(*config.REACHABLE_RECT_Y, 8),
                rng.uniform(0.01, 0.15, 8), rng.uniform(0, 2 * math.pi, 8))]
    targets = np.concatenate([rm.forward_kinematics(q), np.array(down)])
    starts = random_joints(rng, 150)
    numeric = _numerical_ik(targets, starts)
    for T, num in zip(targets, numeric):
        ana = rm.inverse_kinematics(T)
        assert len(num) == len(ana), (len(num), len(ana))
        for cand in num:
            assert np.min(np.max(np.abs(joints.wrap_angle(ana - cand)), axis=1)) < 1e-5


def test_unreachable_pose_has_no_solution():
    far = rm.grasp_pose((2.0, 0.0, 0.0), 0.0)
    sols = rm.inverse_kinematics(far)
    assert sols.shape == (0, 6)


def test_grasp_pose_faces_down_with_closing_axis_at_yaw():
    T = rm.grasp_pose((0.1, -0.2, 0.03), math.radians(30))
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1])
    np.testing.assert_allclose(T[:3, 0], [math.cos(math.radians(30)), math.sin(math.radians(30)), 0])
    np.testing.assert_allclose(np.linalg.det(T[:3, :3]), 1.0)
    assert math.isclose(rm.grasp_yaw(T), math.radians(30))


def test_within_limits_and_home_posture():
    assert joints.within_limits(np.array(config.ARM_HOME))
    q = np.zeros((3, 6))
    q[1, 4] = math.radians(140)   # past the wrist-pitch limit
    q[2, 0] = -math.radians(175)
    np.testing.assert_array_equal(joints.within_limits(q), [True, False, False])


def test_forward_kinematics_agrees_with_pybullet_link_poses():
    pb = pytest.importorskip('pybullet')
    from eyehand_description import urdf_model
    client = pb.connect(pb.DIRECT)
    try:
        arm = pb.loadURDF(urdf_model.ARM_URDF, config.ARM_BASE_XYZ, useFixedBase=True, physicsClientId=client)
        names = {pb.getJointInfo(arm, j, physicsClientId=client)[12].decode(): j
                 for j in range(pb.getNumJoints(arm, physicsClientId=client))}
        q = random_joints(generator(4, 'test'), 200)
        T = rm.forward_kinematics(q)
        wrist = rm.wrist_centre(q)
        worst_pos = worst_rot = 0.0
        for k in range(len(q)):
            for j, v in enumerate(q[k]):
                pb.resetJointState(arm, j, v, physicsClientId=client)
            grasp = pb.getLinkState(arm, names[urdf_model.GRASP_FRAME], computeForwardKinematics=True, physicsClientId=client)
            R = np.array(pb.getMatrixFromQuaternion(grasp[5])).reshape(3, 3)
            link5 = pb.getLinkState(arm, names['link_5'], computeForwardKinematics=True, physicsClientId=client)
            worst_pos = max(worst_pos, np.linalg.norm(np.array(grasp[4]) - T[k, :3, 3]),
                            np.linalg.norm(np.array(link5[4]) - wrist[k]))
            worst_rot = max(worst_rot, np.abs(R - T[k, :3, :3]).max())
        assert worst_pos < 1e-4     # 0.1 mm
        assert worst_rot < 1e-6
    finally:
        pb.disconnect(client)


def test_shipped_urdfs_are_generated_from_the_config():
    from eyehand_description import urdf_model
    with open(urdf_model.ARM_URDF) as f:
        assert f.read() == urdf_model.arm_urdf(), 'run: python -m eyehand_description.urdf_model'
    with open(urdf_model.HEAD_URDF) as f:
        assert f.read() == urdf_model.head_urdf(), 'run: python -m eyehand_description.urdf_model'


def test_branch_codes_name_the_arm_configuration():
    rng = generator(5, 'test')
    q = random_joints(rng, 300)
    seen = set()
    for T in rm.forward_kinematics(q):
        sols, branches = rm.inverse_kinematics(T, return_branches=True)
        wrist = rm.wrist_centre(sols)
        shoulder = np.array(config.ARM_BASE_XYZ) + [0, 0, config.SHOULDER_HEIGHT]
        for s, b, w in zip(sols, branches, wrist):
            seen.add(int(b))
            elbow = shoulder + config.UPPER_ARM_LENGTH * np.array(
                [math.sin(s[1]) * math.cos(s[0]), math.sin(s[1]) * math.sin(s[0]), math.cos(s[1])])
            line = (w - shoulder) / np.linalg.norm(w - shoulder)
            up = np.array([0.0, 0.0, 1.0]) - line[2] * line
            elbow_down = float(np.dot(elbow - shoulder, up)) < 0
            # shoulder back: the base faces away from the wrist
            facing = math.cos(s[0]) * (w - shoulder)[0] + math.sin(s[0]) * (w - shoulder)[1]
            assert bool(b & 4) == (facing < 0), rm.BRANCH_NAMES[b]
            assert bool(b & 2) == elbow_down, rm.BRANCH_NAMES[b]
            assert bool(b & 1) == (s[4] < 0), rm.BRANCH_NAMES[b]
    assert seen == set(range(8))
