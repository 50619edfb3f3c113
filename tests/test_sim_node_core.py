"""sim_node's pure parts: trajectory parsing and validation, pan/tilt and gripper commands, timing."""
import math

import numpy as np
import pytest

from eyehand_common import messages
from eyehand_sim import config
from eyehand_sim.sim_node import (
    ARM_JOINTS, CommandRejected, _next_due, clock_cdr, parse_gripper, parse_pan_tilt, parse_trajectory,
    step_towards,
)

HOME = np.array(config.ARM_HOME)
A = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
B = np.array([-0.2, 0.4, 1.0, 0.0, -0.5, 1.2])


def test_linear_simultaneous_path_through_waypoints():
    path = parse_trajectory(ARM_JOINTS, [(A, 1.0), (B, 3.0)], HOME)
    assert path.duration == 3.0
    np.testing.assert_allclose(path.times, [0.0, 1.0, 3.0])
    q, qd = path.sample(0.5)
    np.testing.assert_allclose(q, 0.5 * (HOME + A))  # every joint halfway at half time
    np.testing.assert_allclose(qd, A - HOME)
    q, qd = path.sample(2.0)
    np.testing.assert_allclose(q, 0.5 * (A + B))
    np.testing.assert_allclose(qd, (B - A) / 2.0)
    np.testing.assert_allclose(path.sample(1.0)[0], A)
    np.testing.assert_allclose(path.sample(10.0)[0], B)
    np.testing.assert_allclose(path.sample(10.0)[1], 0.0)
    np.testing.assert_allclose(path.sample(-1.0)[0], HOME)
    assert [tuple(s[1]) for s in path.segments()] == [tuple(A), tuple(B)]


def test_joint_order_is_the_trajectorys():
    names = list(reversed(ARM_JOINTS))
    path = parse_trajectory(names, [(A[::-1], 2.0)], HOME)
    np.testing.assert_allclose(path.goal, A)


def test_all_zero_times_are_timed_by_max_velocity():
    path = parse_trajectory(ARM_JOINTS, [(A, 0.0), (B, 0.0)], HOME, max_velocity=2.0)
    first = np.max(np.abs(A - HOME)) / 2.0
    second = np.max(np.abs(B - A)) / 2.0
    np.testing.assert_allclose(path.times, [0.0, first, first + second])
    tiny = parse_trajectory(ARM_JOINTS, [(HOME + 1e-4, 0.0)], HOME)
    assert tiny.duration == pytest.approx(0.1)


def test_first_point_at_zero_equal_to_start_is_dropped():
    path = parse_trajectory(ARM_JOINTS, [(HOME + 1e-4, 0.0), (A, 1.5)], HOME)
    np.testing.assert_allclose(path.times, [0.0, 1.5])
    np.testing.assert_allclose(path.postures, [HOME, A])
    gap = math.degrees(np.max(np.abs(A - HOME)))
    with pytest.raises(CommandRejected, match=f'point 0 has time_from_start 0 s but is {gap:.2f} deg away'):
        parse_trajectory(ARM_JOINTS, [(A, 0.0), (B, 1.5)], HOME)


@pytest.mark.parametrize('names, points, reason', [
    (ARM_JOINTS[:5] + ('wrist_joint',), [(A, 1.0)], r'unknown joint name\(s\) wrist_joint; the arm joints are arm_joint_1'),
    (ARM_JOINTS[:5], [(A[:5], 1.0)], r'missing joint name\(s\) arm_joint_6: a trajectory moves all six'),
    (ARM_JOINTS[:5] + ('arm_joint_1',), [(A, 1.0)], r'joint name\(s\) given twice: arm_joint_1'),
    (ARM_JOINTS, [], 'the trajectory has no points'),
    (ARM_JOINTS, [(A[:4], 1.0)], 'point 0 has 4 positions for 6 joint names'),
    (ARM_JOINTS, [(A, 1.0), (np.where(np.arange(6) == 2, np.nan, B), 2.0)], 'point 1 has a non-finite position'),
    (ARM_JOINTS, [(np.where(np.arange(6) == 0, np.inf, A), 1.0)], 'point 0 has a non-finite position'),
    (ARM_JOINTS, [(A, math.inf)], 'point 0 has time_from_start inf s'),
    (ARM_JOINTS, [(A, -1.0)], 'point 0 has time_from_start -1.0 s'),
    (ARM_JOINTS, [(np.where(np.arange(6) == 1, 2.7, A), 1.0)],
     r'point 0: arm_joint_2 = 2.7000 rad outside its limits \[-2.6180, 2.6180\]'),
    (ARM_JOINTS, [(A, 2.0), (B, 2.0)], 'time_from_start must increase: point 1 at 2 s after point 0 at 2 s'),
    (ARM_JOINTS, [(A, 2.0), (B, 1.0)], 'time_from_start must increase: point 1 at 1 s after point 0 at 2 s'),
])
def test_bad_trajectories_are_rejected_with_one_reason(names, points, reason):
    with pytest.raises(CommandRejected, match=reason):
        parse_trajectory(names, points, HOME)


def test_limits_are_checked_after_reordering():
    names = ('arm_joint_2',) + ARM_JOINTS[:1] + ARM_JOINTS[2:]
    q = np.array([2.7, 0.0, 0.0, 0.0, 0.0, 0.0])  # 2.7 rad on arm_joint_2 (limit 150 deg), fine for joint 1
    with pytest.raises(CommandRejected, match='arm_joint_2 = 2.7000 rad'):
        parse_trajectory(names, [(q, 1.0)], HOME)
    q = np.array([0.0, 2.7, 0.0, 0.0, 0.0, 0.0])  # 2.7 rad on arm_joint_1 (limit 170 deg)
    np.testing.assert_allclose(parse_trajectory(names, [(q, 1.0)], HOME).goal, [2.7, 0, 0, 0, 0, 0])


def test_pan_tilt_commands():
    assert parse_pan_tilt([0.1, 0.5]) == (0.1, 0.5, None)
    pan, tilt, warning = parse_pan_tilt([3.0, -1.0])
    assert (pan, tilt) == (config.PAN_LIMITS[1], config.TILT_LIMITS[0])
    assert 'clamped to (1.5708, -0.3491)' in warning
    with pytest.raises(CommandRejected, match=r'3 values, expected 2 \(\[pan, tilt\] in rad\); ignored'):
        parse_pan_tilt([0.1, 0.2, 0.3])
    with pytest.raises(CommandRejected, match='0 values'):
        parse_pan_tilt([])
    with pytest.raises(CommandRejected, match='not finite'):
        parse_pan_tilt([math.nan, 0.2])


def test_gripper_commands():
    assert parse_gripper([0.04]) == (0.02, 0.02, None)
    assert parse_gripper([0.0]) == (0.0, 0.0, None)
    assert parse_gripper([0.01, 0.02]) == (0.01, 0.02, None)
    left, right, warning = parse_gripper([0.5])
    assert (left, right) == (config.FINGER_TRAVEL[1],) * 2 and 'clamped' in warning
    assert parse_gripper([-0.01])[:2] == (0.0, 0.0)
    with pytest.raises(CommandRejected, match=r'3 values, expected 1 \(\[opening\] in m\) or 2'):
        parse_gripper([0.0, 0.0, 0.0])
    with pytest.raises(CommandRejected, match='not finite'):
        parse_gripper([math.nan])


def test_step_towards_limits_speed_per_component():
    np.testing.assert_allclose(step_towards([0.0, 1.0], [1.0, 0.99], 0.1), [0.1, 0.99])
    np.testing.assert_allclose(step_towards([0.0, 0.0], [-1.0, 0.0], 0.25), [-0.25, 0.0])


def test_next_due_keeps_the_grid_and_skips_missed_periods():
    assert _next_due(0.0, 0.0, 0.1) == pytest.approx(0.1)
    assert _next_due(0.1, 0.1 + 1e-12, 0.1) == pytest.approx(0.2)
    assert _next_due(0.1, 0.37, 0.1) == pytest.approx(0.4)  # one render after a stall, not three



@pytest.mark.parametrize('t', [0.0, 1.0 / 240.0, 12345.678901234, 2.0**31 - 1.5])
def test_clock_bytes_are_what_ros2_writes(t):
    sec, nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
    msg = messages.new_message('rosgraph_msgs/msg/Clock',
                               clock=messages.new_message('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec))
    assert clock_cdr(t) == messages.serialize(msg)


def test_a_start_a_hair_past_a_limit_gives_a_path_inside_the_limits():
    from eyehand_sim import robot_model
    start = np.array([0.0, 0.5, 1.0, -math.pi - 1e-6, 0.3, math.pi + 1e-6])
    path = parse_trajectory(ARM_JOINTS, [(A, 1.0)], start)
    for t in np.linspace(0.0, 1.0, 11):
        assert robot_model.within_limits(path.sample(t)[0])
