"""sim_node's pure parts: trajectory parsing and validation, pan/tilt and gripper commands, timing, pacing;
and, with the node made in this process (not spun), which eyes it renders and that it closes its world."""
import math
import time

import numpy as np
import pytest

from builtin_interfaces.msg import Time

from eyehand_description import config, joints
from eyehand_sim.pacing import RateSchedule, RealTimePacer, _next_due
from eyehand_sim.sim_node import camera_info_msg, step_towards
from eyehand_sim.trajectory import (
    ARM_JOINTS, MAX_JOINT_NAMES, CommandRejected, TrajectoryReader, num, parse_gripper, parse_pan_tilt,
    parse_trajectory, stamp_text, trajectory_points, values_text,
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
    assert _next_due(0.3, 0.3 - 1e-12, 0.1) == pytest.approx(0.4)   # due within is_due's tolerance: the next



def _published(schedule, times, rates):
    return [t for t, r in zip(times, rates) if schedule.is_due(t, r)]


def test_rate_schedule_keeps_the_rate_on_the_physics_grid():
    dt = config.TIME_STEP
    times = dt * np.arange(1, 2401)             # 10 s of physics steps
    published = _published(RateSchedule(50.0, 0.0), times, [50.0] * len(times))
    # the grid 0, 0.02, .., 10 s (501 points; the one at 0 comes at the first step): 50 Hz although 1/50 s
    # is 4.8 steps
    assert len(published) == 501 and published[0] == dt and published[-1] == pytest.approx(10.0)
    assert set(np.round(np.diff(published) / dt).astype(int)) == {4, 5}


@pytest.mark.parametrize('rate_hz', [50.0, 10.0, 30.0])
def test_rate_schedule_keeps_the_rate_through_long_runs(rate_hz):
    # between 175 and 290 s of sim time the rounding errors of the steps and the grid once made every grid
    # point that falls on a step (one in 0.1 s) publish twice: 60 Hz /joint_states (30 Hz: 36.5 Hz)
    dt = config.TIME_STEP
    times = dt * np.arange(1, int(round(400.0 / dt)) + 1)
    schedule = RateSchedule(rate_hz, 0.0)
    published = np.array([t for t in times if schedule.is_due(t, rate_hz)])
    steps = set(np.round(np.diff(published[1:]) / dt).astype(int))   # the first comes at the first step
    period_steps = 1.0 / (rate_hz * dt)
    assert steps <= {math.floor(period_steps), math.ceil(period_steps)}, sorted(steps)
    for start in range(0, 400, 25):
        inside = (published >= start) & (published < start + 25)
        assert abs(inside.sum() - 25 * rate_hz) <= 1, (start, inside.sum())


def test_rate_schedule_applies_a_new_rate_from_the_last_publication():
    dt = config.TIME_STEP
    times = dt * np.arange(1, 2401)
    rates = np.where(times < 5.0, 1.0, 10.0)     # 1 Hz, then 10 Hz from t = 5 s
    published = _published(RateSchedule(1.0, 1.0), times, rates)
    assert published[:4] == pytest.approx([1.0, 2.0, 3.0, 4.0], abs=dt)
    assert published[4] == pytest.approx(5.0, abs=dt)            # 4 s (last) + 0.1 s is overdue: at once
    np.testing.assert_allclose(np.diff(published[4:]), 0.1, atol=dt + 1e-9)
    off = RateSchedule(0.0, math.inf)            # 0 Hz: never; 0 -> 2 Hz starts half a second later
    assert _published(off, times[:240], [0.0] * 240) == []
    later = _published(off, times[240:720], [2.0] * 480)     # 2 Hz from the step after t = 1 s
    assert later == pytest.approx([1.5 + dt, 2.0 + dt, 2.5 + dt], abs=1e-9)
    assert _published(off, times[720:], [0.0] * len(times[720:])) == []


def test_real_time_pacer_owes_the_steps_of_elapsed_wall_time():
    pacer = RealTimePacer(240.0, now_s=100.0)
    assert pacer.due(100.0) == 0
    assert pacer.due(100.1) == 24
    pacer.done(24)
    assert pacer.due(100.1) == 0
    assert pacer.due(100.15) == 12              # a slow step is caught up, not lost
    pacer.done(12)
    assert pacer.dropped == 0


def test_real_time_pacer_drops_a_backlog_beyond_its_bound():
    pacer = RealTimePacer(240.0, now_s=0.0, max_backlog_s=0.25)
    assert pacer.due(10.0) == 60                 # a 10 s stall owes 2400 steps; 0.25 s of them are kept
    assert pacer.dropped == 2340
    pacer.done(60)
    assert pacer.due(10.0) == 0
    assert pacer.due(10.2) == 48 and pacer.dropped == 2340   # and it keeps real time from there
    fast = RealTimePacer(1e5, now_s=0.0, max_backlog_s=0.25)
    assert fast.due(0.001) == 100 and fast.due(1.0) == 25000


def test_stamp_text_and_camera_info():
    assert stamp_text(Time(sec=3, nanosec=5)) == '3.000000005'
    from eyehand_sim.camera_model import StereoHead
    head = StereoHead()
    info = camera_info_msg(head, 'right', 'right_camera_optical_frame')
    assert (info.width, info.height, info.header.frame_id) == (head.width, head.height, 'right_camera_optical_frame')
    np.testing.assert_allclose(np.asarray(info.k).reshape(3, 3), head.K_pixel_centre)
    assert info.p[3] == pytest.approx(-head.focal_px * head.baseline)


def test_a_start_a_hair_past_a_limit_gives_a_path_inside_the_limits():
    from eyehand_sim import robot_model
    start = np.array([0.0, 0.5, 1.0, -math.pi - 1e-6, 0.3, math.pi + 1e-6])
    path = parse_trajectory(ARM_JOINTS, [(A, 1.0)], start)
    for t in np.linspace(0.0, 1.0, 11):
        assert joints.within_limits(path.sample(t)[0])


def test_an_eye_nobody_subscribes_to_is_not_rendered_and_the_render_process_draws_the_world(ros):
    from rclpy.executors import SingleThreadedExecutor

    from eyehand_common.images import from_image_msg
    from eyehand_common.interfaces import TOPICS, stamp_seconds, time_msg
    from eyehand_sim.sim_node import SimNode

    from rclpy.parameter import Parameter
    node = SimNode(parameter_overrides=[Parameter('robot_seed', value='ideal')])   # images without noise
    client = ros.create_node('render_probe')
    executor = SingleThreadedExecutor()
    executor.add_node(client)
    requested, received = [], {'left': [], 'right': []}
    renderer = node.renderer
    request = renderer.request
    renderer.request = lambda token, eyes, pose: requested.append(tuple(eyes)) or request(token, eyes, pose)
    world = node.world

    def subscribe(eye):
        t = TOPICS[f'/stereo/{eye}/image_raw']
        client.create_subscription(t.type, t.name, received[eye].append, t.qos)
        end = time.monotonic() + 10.0
        while node.image_pubs[eye].get_subscription_count() < 1 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    def publish_and_receive(t, eyes):
        node.request_images(time_msg(t))
        frame = renderer.wait()
        assert frame is not None and stamp_seconds(frame[0]) == t
        node.publish_frame(*frame)
        end = time.monotonic() + 10.0
        while not all(received[e] and stamp_seconds(received[e][-1].header.stamp) == t for e in eyes) \
                and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    try:
        node.request_images(time_msg(0.5))
        assert requested == [] and not renderer.busy
        subscribe('left')
        publish_and_receive(1.0, ['left'])
        assert requested == [('left',)] and received['right'] == []
        assert from_image_msg(received['left'][-1]).shape == (240, 320, 3)
        world.set_pan_tilt(0.2, 0.4)     # the replica is posed from the world at each request
        world.place_brick(0.1, -0.2, 0.7)
        subscribe('right')
        publish_and_receive(2.0, ['left', 'right'])
        assert requested == [('left',), ('left', 'right')]
        for eye in ('left', 'right'):
            np.testing.assert_array_equal(from_image_msg(received[eye][-1]), world.render(eye))
        # physics never waits for the render process: a frame due while one is rendered waits its turn, and a
        # newer one replaces it
        for t in (3.0, 3.1, 3.2):
            node.request_images(time_msg(t))
        assert node.frames_dropped == 1 and stamp_seconds(node.next_frame[0]) == 3.2
        assert stamp_seconds(renderer.wait()[0]) == 3.0
        node.send_frame()
        assert stamp_seconds(renderer.wait()[0]) == 3.2 and node.next_frame is None
    finally:
        executor.remove_node(client)
        client.destroy_node()
        executor.shutdown()
        node.destroy_node()
    assert node.world is None and world.client is None   # PyBullet disconnected
    assert renderer.process.poll() == 0                  # and the render process ended with it


def test_a_lost_render_process_is_replaced_with_one_error(ros):
    from eyehand_common.interfaces import time_msg
    from eyehand_sim.sim_node import SimNode

    node = SimNode()
    errors = []
    node.get_logger = lambda: type('L', (), {'error': lambda self, text, **kw: errors.append(text),
                                             'warning': lambda self, *a, **kw: None,
                                             'info': lambda self, *a, **kw: None})()
    try:
        first = node.renderer
        first.process.kill()
        first.process.wait()
        node.image_pubs['left'].get_subscription_count = lambda: 1
        node.request_images(time_msg(1.0))
        node.collect_images()
        node.request_images(time_msg(1.1))
        assert node.renderer is not first and node.renderer.process.poll() is None
        assert len(errors) == 1 and 'render process' in errors[0], errors
        assert node.renderer.wait() is not None
    finally:
        node.destroy_node()


def _random_trajectory(rng):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=['j' * int(rng.integers(0, 9)) for _ in range(int(rng.integers(0, 8)))])
    msg.header.stamp = Time(sec=int(rng.integers(-5, 10**6)), nanosec=int(rng.integers(0, 10**9)))
    msg.header.frame_id = 'f' * int(rng.integers(0, 9))
    for _ in range(int(rng.integers(0, 12))):
        msg.points.append(JointTrajectoryPoint(
            positions=rng.normal(size=int(rng.integers(0, 8))), velocities=rng.normal(size=int(rng.integers(0, 3))),
            accelerations=[1.0] * int(rng.integers(0, 2)), effort=[2.0] * int(rng.integers(0, 2)),
            time_from_start=Duration(sec=int(rng.integers(0, 100)), nanosec=int(rng.integers(0, 10**9)))))
    return msg


def test_trajectory_reader_reads_what_rclpy_deserialises_in_slices_or_at_once():
    from rclpy.serialization import serialize_message
    rng = np.random.default_rng(0)
    for _ in range(200):        # odd string lengths and empty sequences move every alignment
        msg = _random_trajectory(rng)
        reader = TrajectoryReader(serialize_message(msg))
        assert reader.read(deadline_s=0.0 if len(msg.points) % 2 else None) or reader.read()
        assert (reader.stamp.sec, reader.stamp.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
        assert reader.joint_names == list(msg.joint_names) and reader.count == len(msg.points)
        for (p, t), (q, u) in zip(reader.points, trajectory_points(msg)):
            np.testing.assert_array_equal(p, np.asarray(q))
            assert t == u


def test_trajectory_reader_refuses_cut_or_foreign_bytes_and_too_many_names():
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=list(ARM_JOINTS), points=[JointTrajectoryPoint(positions=A)] * 3)
    data = serialize_message(msg)
    points_at = 4 + TrajectoryReader(data).pos           # the first point's byte
    reader = TrajectoryReader(data[:points_at + 20])    # the header is whole, the points are not
    with pytest.raises(CommandRejected, match='malformed message'):
        reader.read()
    for bad in (b'', b'\x07\x07' + data[2:], data[:20]):
        with pytest.raises(CommandRejected, match='malformed message'):
            TrajectoryReader(bad)
    many = serialize_message(JointTrajectory(joint_names=['a'] * (MAX_JOINT_NAMES + 1)))
    with pytest.raises(CommandRejected, match=f'{MAX_JOINT_NAMES + 1} joint names, more than {MAX_JOINT_NAMES}'):
        TrajectoryReader(many)


def test_log_texts_are_short():
    assert num(1e308) == '1e+308' and num(0.5) == '0.5000' and num(-1.0, None) == '-1.0'
    assert values_text(np.zeros(100_000)) == '[0, 0, 0, 0, 0, 0, ... (100000 values)]'
    assert values_text([math.nan, 1e308]) == '[nan, 1e+308]'
    with pytest.raises(CommandRejected) as info:
        parse_trajectory(['q' * 10_000] + list(ARM_JOINTS[1:]), [(A, 1.0)], HOME)
    assert len(str(info.value)) < 200
    _, _, warning = parse_pan_tilt([1e308, -1e308])
    assert 'clamped' in warning and len(warning) < 200
