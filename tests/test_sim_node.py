"""sim_node in its own process, driven from this one by an rclpy client node (contract types and QoS)."""
import math
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from eyehand_common.images import from_image_msg
from eyehand_common.interfaces import TOPICS, stamp_seconds
from eyehand_msgs.msg import ArmControllerStatus, SceneRequest
from eyehand_description import config
from eyehand_sim import robot_model
from eyehand_sim.camera_model import StereoHead
from eyehand_sim.sim_node import ARM_JOINTS, JOINT_STATE_NAMES

pytestmark = pytest.mark.processes

SIM_NODE = pathlib.Path(sys.executable).parent / 'sim_node'
PAN_TILT_SPEED = 2.0
DEG = math.radians(1.0)
WAIT_S = 60.0   # wall-clock bound on any one wait (the node runs faster than real time when it can)
ACCEPTED, DONE, REJECTED, ABORTED = (ArmControllerStatus.ACCEPTED, ArmControllerStatus.DONE,
                                     ArmControllerStatus.REJECTED, ArmControllerStatus.ABORTED)
FINISHED = (DONE, REJECTED, ABORTED)


class Client:
    """This process's side: subscriptions that keep what arrives, publishers for commands, parameter clients."""

    def __init__(self, proc, stderr_lines):
        import rclpy

        self.proc, self.stderr = proc, stderr_lines
        self.node = n = rclpy.create_node('sim_node_test')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self.joint_states, self.status, self.clock, self.scene = [], [], [], []
        self.images = {'left': [], 'right': []}
        self.info = {'left': [], 'right': []}

        def subscribe(name, keep):
            t = TOPICS[name]
            n.create_subscription(t.type, t.name, keep.append, t.qos)

        def publisher(name):
            t = TOPICS[name]
            return n.create_publisher(t.type, t.name, t.qos)

        subscribe('/joint_states', self.joint_states)
        subscribe('/arm_controller/status', self.status)
        subscribe('/clock', self.clock)
        subscribe('/sim/scene_state', self.scene)
        for eye in ('left', 'right'):
            subscribe(f'/stereo/{eye}/image_raw', self.images[eye])
            subscribe(f'/stereo/{eye}/camera_info', self.info[eye])
        self.trajectory_pub = publisher('/arm_controller/joint_trajectory')
        self.pan_tilt_pub = publisher('/pan_tilt_controller/commands')
        self.gripper_pub = publisher('/gripper_controller/commands')
        self.scene_pub = publisher('/sim/scene_request')
        self.set_parameters = n.create_client(SetParameters, '/sim_node/set_parameters')
        self.get_parameters = n.create_client(GetParameters, '/sim_node/get_parameters')
        self.describe_parameters = n.create_client(DescribeParameters, '/sim_node/describe_parameters')
        self.next_id = 1

    def destroy(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()

    def spin_until(self, predicate, timeout_s=WAIT_S, what='condition'):
        end = time.monotonic() + timeout_s
        while not predicate():
            if self.proc.poll() is not None:
                raise AssertionError(f'sim_node exited with {self.proc.returncode}:\n' + ''.join(self.stderr[-30:]))
            if time.monotonic() > end:
                raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}; sim_node stderr:\n'
                                     + ''.join(self.stderr[-30:]))
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for_sim(self, seconds):
        """Spin until ``seconds`` of sim time have passed on /joint_states."""
        t0 = self.sim_now()
        self.spin_until(lambda: self.sim_now() >= t0 + seconds, what=f'{seconds} s of sim time')

    def sim_now(self):
        return stamp_seconds(self.joint_states[-1].header.stamp) if self.joint_states else -1.0

    def call(self, client, request):
        assert client.wait_for_service(timeout_sec=WAIT_S), f'no service {client.srv_name}'
        future = client.call_async(request)
        self.spin_until(future.done, what=f'an answer from {client.srv_name}')
        return future.result()

    def set_parameter(self, name, value):
        """The SetParametersResult of one parameter set through /sim_node/set_parameters."""
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self.call(self.set_parameters, request).results[0]

    def parameter(self, name):
        return parameter_value_to_python(self.call(self.get_parameters, GetParameters.Request(names=[name])).values[0])

    def joints(self, msg=None):
        msg = msg or self.joint_states[-1]
        return dict(zip(msg.name, np.asarray(msg.position, dtype=float)))

    def arm(self, msg=None):
        j = self.joints(msg)
        return np.array([j[n] for n in ARM_JOINTS])

    def send_pan_tilt(self, data):
        self.pan_tilt_pub.publish(Float64MultiArray(data=[float(v) for v in data]))

    def send_gripper(self, data):
        self.gripper_pub.publish(Float64MultiArray(data=[float(v) for v in data]))

    def send_trajectory(self, names, points):
        """points: [(positions, time_from_start_s)]; returns the trajectory's header.stamp.sec (its id)."""
        sec = self.next_id
        self.next_id += 1
        msg = JointTrajectory(joint_names=list(names))
        msg.header.stamp = Time(sec=sec)
        for q, t in points:
            ns = int(round(t * 1e9))
            msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in q],
                                                   time_from_start=Duration(sec=ns // 10**9, nanosec=ns % 10**9)))
        self.trajectory_pub.publish(msg)
        return sec

    def statuses(self, tid, kinds=(ACCEPTED,) + FINISHED):
        return [s for s in self.status if (s.trajectory_stamp.sec, s.trajectory_stamp.nanosec) == (tid, 0)
                and s.status in kinds]

    def wait_status(self, tid, kinds=FINISHED):
        """The first status of trajectory ``tid`` among ``kinds`` (by default: how it finished)."""
        self.spin_until(lambda: self.statuses(tid, kinds), what=f'status of trajectory {tid}')
        status = self.statuses(tid, kinds)[0]
        after = stamp_seconds(status.header.stamp) + 0.05
        self.spin_until(lambda: self.sim_now() >= after, what='a joint state published after the status')
        return status

    def wait_log(self, text, start):
        self.spin_until(lambda: any(text in line for line in self.stderr[start:]), what=f'log line with {text!r}')
        return [line for line in self.stderr[start:] if text in line][0]

    def brick(self, scene=None):
        pose = (scene or self.scene[-1]).brick_pose
        x, y, z, w = pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.array([pose.position.x, pose.position.y, pose.position.z]), yaw


def _grasp_postures(position, yaw):
    """(pre-grasp, grasp) of one IK branch that both reach, closing across the brick."""
    x, y = position[:2]
    closing = yaw + math.pi / 2
    pre, pre_b = robot_model.inverse_kinematics_down((x, y, config.BRICK_GRASP_Z + config.PRE_GRASP_HEIGHT),
                                                     closing, True)
    grasp, grasp_b = robot_model.inverse_kinematics_down((x, y, config.BRICK_GRASP_Z), closing, True)
    common = [b for b in grasp_b if b in pre_b]
    assert common, 'no IK branch reaches the brick'
    b = common[0]
    return pre[list(pre_b).index(b)], grasp[list(grasp_b).index(b)]


@pytest.fixture(scope='module')
def sim(ros):
    args = [str(SIM_NODE), '--ros-args', '-p', 'robot_seed:=ideal', '-p', 'physics_rate_hz:=720.0', '-p', 'image_rate_hz:=5.0',
            '-p', 'num_objects:=8', '-p', 'seed:=4', '-p', f'pan_tilt_max_speed:={PAN_TILT_SPEED}',
            '-p', 'scene_state_rate_hz:=2.0']
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, '')), daemon=True)
    reader.start()
    client = None
    try:
        client = Client(proc, lines)
        client.spin_until(lambda: client.joint_states and client.scene, what='first joint states and scene state')
        yield client
    finally:
        if client is not None:
            client.destroy()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        reader.join(timeout=5)


def test_publishes_stereo_images_camera_info_clock_joint_states_and_scene(sim):
    sim.spin_until(lambda: len(sim.images['left']) >= 2 and len(sim.images['right']) >= 2
                   and sim.info['left'] and sim.info['right'], what='two images of each eye')
    head = StereoHead()
    for eye, frame in (('left', 'left_camera_optical_frame'), ('right', 'right_camera_optical_frame')):
        img = sim.images[eye][-1]
        assert (img.encoding, img.height, img.width, img.header.frame_id) == ('rgb8', 240, 320, frame)
        assert from_image_msg(img).std() > 5.0, 'a blank image'
        info = sim.info[eye][-1]
        assert info.header.frame_id == frame and (info.width, info.height) == (320, 240)
        np.testing.assert_allclose(np.asarray(info.k).reshape(3, 3), head.K_pixel_centre)
        tx = -head.focal_px * head.baseline if eye == 'right' else 0.0
        np.testing.assert_allclose(np.asarray(info.p).reshape(3, 4)[:, 3], [tx, 0.0, 0.0])
    left, right = from_image_msg(sim.images['left'][-1]), from_image_msg(sim.images['right'][-1])
    assert not np.array_equal(left, right), 'left and right images are the same'
    # images at image_rate_hz (5) of sim time, stamped on the physics grid
    stamps = np.array([stamp_seconds(m.header.stamp) for m in sim.images['left']])
    np.testing.assert_allclose(np.diff(stamps)[np.diff(stamps) < 0.25], 0.2, atol=config.TIME_STEP + 1e-9)
    seen = len(sim.clock)
    sim.spin_until(lambda: len(sim.clock) > seen + 10, what='ten more /clock messages')
    clock = [stamp_seconds(c.clock) for c in sim.clock]
    assert np.all(np.diff(clock) > 0), 'the sim clock does not advance'
    steps = np.diff(clock) / config.TIME_STEP
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)   # /clock moves in whole physics steps
    assert tuple(sim.joint_states[-1].name) == JOINT_STATE_NAMES
    assert len(sim.joint_states[-1].velocity) == len(JOINT_STATE_NAMES)
    np.testing.assert_allclose(sim.arm(), config.ARM_HOME, atol=0.1 * DEG)
    scene = sim.scene[-1]
    assert scene.seed == 4 and len(scene.objects) == 9
    assert [o.name for o in scene.objects if o.colour == 'red'] == ['brick']


def test_pan_tilt_converges_at_the_max_speed_and_bad_commands_are_ignored(sim):
    pan0, tilt0 = (sim.joints()[n] for n in ('pan_joint', 'tilt_joint'))
    target = (pan0 + 0.6, tilt0 - 0.3)
    start = len(sim.joint_states)
    sim.send_pan_tilt(target)
    sim.spin_until(lambda: abs(sim.joints()['pan_joint'] - target[0]) < 1e-9
                   and abs(sim.joints()['tilt_joint'] - target[1]) < 1e-9, what='pan/tilt at the target')
    moving = sim.joint_states[start:]
    pans = np.array([sim.joints(m)['pan_joint'] for m in moving])
    times = np.array([stamp_seconds(m.header.stamp) for m in moving])
    assert np.sum((pans > pan0 + 0.01) & (pans < target[0] - 0.01)) >= 3, 'the head jumped instead of moving'
    speeds = np.abs(np.diff(pans)) / np.diff(times)
    assert speeds.max() <= PAN_TILT_SPEED * 1.001
    # the velocities are the head's: the max speed while it moves, zero once it is there
    pan_index, tilt_index = JOINT_STATE_NAMES.index('pan_joint'), JOINT_STATE_NAMES.index('tilt_joint')
    reported = np.array([m.velocity[pan_index] for m in moving])
    np.testing.assert_allclose(reported[(pans > pan0 + 0.01) & (pans < target[0] - 0.01)], PAN_TILT_SPEED, rtol=1e-6)
    sim.spin_for_sim(0.05)
    assert [sim.joint_states[-1].velocity[i] for i in (pan_index, tilt_index)] == [0.0, 0.0]

    mark = len(sim.stderr)
    sim.send_pan_tilt([5.0, 0.5])
    assert '[WARN]' in sim.wait_log('pan/tilt command (5.0000, 0.5000) rad clamped', mark)
    sim.spin_until(lambda: abs(sim.joints()['pan_joint'] - config.PAN_LIMITS[1]) < 1e-9, what='pan at its limit')

    for bad, text in (([0.1], '1 values, expected 2'), ([0.1, 0.2, 0.3], '3 values, expected 2'),
                      ([math.nan, 0.2], 'is not finite')):
        mark = len(sim.stderr)
        sim.send_pan_tilt(bad)
        assert '[ERROR]' in sim.wait_log(text, mark)
    sim.spin_for_sim(0.2)
    assert sim.joints()['pan_joint'] == pytest.approx(config.PAN_LIMITS[1], abs=1e-9)
    assert sim.joints()['tilt_joint'] == pytest.approx(0.5, abs=1e-9)


def test_trajectory_is_linear_in_joint_space_and_arrives_within_a_tenth_of_a_degree(sim):
    pre, grasp = _grasp_postures(*sim.brick())
    home = np.array(config.ARM_HOME)
    start = len(sim.joint_states)
    tid = sim.send_trajectory(ARM_JOINTS, [(pre, 2.0)])
    done = sim.wait_status(tid)
    assert (done.status, done.reason) == (DONE, '')
    accepted = sim.statuses(tid, (ACCEPTED,))
    assert len(accepted) == 1 and accepted[0].reason == ''
    # status stamps are sim time: done once the 2 s path has run, not before
    took = stamp_seconds(done.header.stamp) - stamp_seconds(accepted[0].header.stamp)
    assert 2.0 - config.TIME_STEP <= took < 2.5, took
    np.testing.assert_allclose(sim.arm(), pre, atol=0.1 * DEG)
    moving = np.array([sim.arm(m) for m in sim.joint_states[start:]])
    big = np.abs(pre - home) > 20 * DEG
    assert big.sum() >= 3
    progress = (moving[:, big] - home[big]) / (pre - home)[big]   # every joint the same fraction of its way
    midway = (progress.mean(axis=1) > 0.1) & (progress.mean(axis=1) < 0.9)
    assert midway.sum() >= 5
    spread = progress[midway].max(axis=1) - progress[midway].min(axis=1)
    assert spread.max() < 0.03
    # the arm's velocities are the physics': about the path's constant joint speed midway, zero at the end
    velocities = np.array([m.velocity[:6] for m in sim.joint_states[start:]])
    np.testing.assert_allclose(velocities[midway], np.tile((pre - home) / 2.0, (midway.sum(), 1)),
                               atol=0.01 * np.abs(pre - home).max() / 2.0)
    # at rest a moment after DONE (physics still settles the last 1e-3 rad right at it)
    settled = stamp_seconds(done.header.stamp) + 0.2
    sim.spin_until(lambda: sim.sim_now() >= settled, what='a joint state 0.2 s after done')
    assert np.abs(np.asarray(sim.joint_states[-1].velocity[:6])).max() < 1e-3

    # joint names in another order, two waypoints, all times zero (timed by the max velocity)
    names = list(reversed(ARM_JOINTS))
    tid = sim.send_trajectory(names, [(grasp[::-1], 0.0), (pre[::-1], 0.0)])
    assert sim.wait_status(tid).status == DONE
    np.testing.assert_allclose(sim.arm(), pre, atol=0.1 * DEG)


def test_bad_trajectories_are_rejected_without_motion_while_the_node_keeps_publishing(sim):
    position, yaw = sim.brick()
    pre, grasp = _grasp_postures(position, yaw)
    tid = sim.send_trajectory(ARM_JOINTS, [(pre, 1.0)])
    sim.wait_status(tid)
    # the gripper pushed 25 mm into the table top beside the brick
    into_table = robot_model.inverse_kinematics_down((position[0], position[1], config.BRICK_GRASP_Z - 0.025),
                                                     yaw + math.pi / 2)[0]
    outside = pre.copy()
    outside[1] = config.ARM_JOINT_LIMITS[1][1] + 0.05
    bad = [
        ('unknown', ARM_JOINTS[:5] + ('gripper_joint',), [(pre, 1.0)], 'unknown joint name(s) gripper_joint'),
        ('missing', ARM_JOINTS[1:], [(pre[1:], 1.0)], 'missing joint name(s) arm_joint_1'),
        ('nan', ARM_JOINTS, [(np.where(np.arange(6) == 3, np.nan, pre), 1.0)], 'non-finite position'),
        ('inf', ARM_JOINTS, [(np.where(np.arange(6) == 0, np.inf, pre), 1.0)], 'non-finite position'),
        ('limits', ARM_JOINTS, [(outside, 1.0)], 'arm_joint_2 = '),
    ]
    before = sim.arm()
    images_before = len(sim.images['left'])
    for kind, names, points, reason in bad:
        mark = len(sim.stderr)
        tid = sim.send_trajectory(names, points)
        status = sim.wait_status(tid)
        assert status.status == REJECTED and reason in status.reason, (kind, status)
        log = sim.wait_log(f'trajectory {tid}.000000000 rejected', mark)
        assert '[ERROR]' in log and reason in log
        assert not sim.statuses(tid, (ACCEPTED,))
    sim.spin_for_sim(0.3)
    np.testing.assert_allclose(sim.arm(), before, atol=0.01 * DEG)

    # a path into the table is the controller's to execute, not to judge (a JointTrajectoryController checks the
    # message alone): accepted, and physics stops the arm short of the goal
    tid = sim.send_trajectory(ARM_JOINTS, [(grasp, 1.0), (into_table, 2.0)])
    assert sim.wait_status(tid, (ACCEPTED, REJECTED)).status == ACCEPTED
    assert sim.wait_status(tid).status in (DONE, ABORTED)
    sim.spin_until(lambda: sim.scene[-1].arm_contacts >= 1, what='the arm touching the table, in the ground truth')

    mark = len(sim.stderr)
    sim.send_gripper([0.0, 0.0, 0.0])
    assert '[ERROR]' in sim.wait_log('gripper command has 3 values', mark)
    t_last = sim.sim_now()
    sim.spin_until(lambda: len(sim.images['left']) >= images_before + 2 and sim.sim_now() > t_last + 0.5,
                   what='images and joint states after the bad commands')


def test_gripper_closes_on_nothing_and_opens(sim):
    pre, _ = _grasp_postures(*sim.brick())
    tid = sim.send_trajectory(ARM_JOINTS, [(pre, 1.0)])
    sim.wait_status(tid)

    def opening():
        j = sim.joints()
        return j['finger_left_joint'] + j['finger_right_joint']
    sim.send_gripper([0.0])
    sim.spin_until(lambda: opening() < 0.001, what='fingers closed')
    sim.send_gripper([0.05])
    sim.spin_until(lambda: abs(opening() - 0.05) < 0.001, what='fingers open to 50 mm')


@pytest.mark.slow
def test_a_grasp_holds_the_brick_by_friction_and_lifts_it(sim):
    position, yaw = sim.brick()
    pre, grasp = _grasp_postures(position, yaw)
    sim.send_gripper([2 * config.GRIPPER_OPEN])
    tid = sim.send_trajectory(ARM_JOINTS, [(pre, 1.5), (grasp, 2.5)])
    assert sim.wait_status(tid).status == DONE
    sim.send_gripper([0.0])
    sim.spin_for_sim(config.GRIPPER_TIME_S)
    j = sim.joints()
    assert j['finger_left_joint'] + j['finger_right_joint'] == pytest.approx(config.BRICK_SIZE[1], abs=0.004)
    tid = sim.send_trajectory(ARM_JOINTS, [(pre, 1.0)])
    assert sim.wait_status(tid).status == DONE
    seen = len(sim.scene)
    sim.spin_until(lambda: len(sim.scene) > seen, what='a scene state after the lift')
    lifted, _ = sim.brick()
    assert lifted[2] - position[2] == pytest.approx(config.PRE_GRASP_HEIGHT, abs=0.01)
    j = sim.joints()
    assert j['finger_left_joint'] + j['finger_right_joint'] == pytest.approx(config.BRICK_SIZE[1], abs=0.004)


def test_a_new_trajectory_replaces_a_running_one(sim):
    pre, _ = _grasp_postures(*sim.brick())
    above = pre.copy()
    above[1] -= 10 * DEG
    first = sim.send_trajectory(ARM_JOINTS, [(above, 4.0)])
    sim.wait_status(first, (ACCEPTED,))
    sim.spin_for_sim(0.5)
    second = sim.send_trajectory(ARM_JOINTS, [(pre, 1.0)])
    aborted = sim.wait_status(first)
    assert (aborted.status, aborted.reason) == (ABORTED, f'replaced by trajectory {second}.000000000')
    assert sim.wait_status(second).status == DONE
    np.testing.assert_allclose(sim.arm(), pre, atol=0.1 * DEG)


def test_scene_request_resets_the_scene_and_aborts_a_running_trajectory(sim):
    pre, _ = _grasp_postures(*sim.brick())
    tid = sim.send_trajectory(ARM_JOINTS, [(np.array(config.ARM_HOME), 3.0), (pre, 6.0)])
    sim.wait_status(tid, (ACCEPTED,))
    seen = len(sim.scene)
    sim.scene_pub.publish(SceneRequest(seed=11, num_objects=3, place_brick=True, brick_x=0.05, brick_y=-0.2,
                                       brick_yaw=0.3))
    aborted = sim.wait_status(tid)
    assert (aborted.status, aborted.reason) == (ABORTED, 'scene reset')
    sim.spin_until(lambda: len(sim.scene) > seen and sim.scene[-1].seed == 11, what='the new scene state')
    reset = [s for s in sim.scene[seen:] if s.seed == 11][0]   # published at the reset, before the brick settles
    assert len(reset.objects) == 4
    position, yaw = sim.brick(reset)
    np.testing.assert_allclose([position[0], position[1], yaw], [0.05, -0.2, 0.3], atol=1e-5)
    sim.spin_for_sim(0.2)
    np.testing.assert_allclose(sim.arm(), config.ARM_HOME, atol=0.1 * DEG)

    mark = len(sim.stderr)
    sim.scene_pub.publish(SceneRequest(seed=12, place_brick=True, brick_x=math.nan, brick_y=0.0, brick_yaw=0.0))
    assert '[ERROR]' in sim.wait_log('scene request rejected', mark)
    assert sim.scene[-1].seed == 11


def test_parameters_are_described_and_set_at_run_time_or_refused_with_the_reason(sim):
    described = sim.call(sim.describe_parameters,
                         DescribeParameters.Request(names=['image_width', 'pan_tilt_max_speed']))
    width, speed = described.descriptors
    assert width.read_only and width.description == 'Rendered image width (px)'
    assert (width.integer_range[0].from_value, width.integer_range[0].to_value) == (16, 4096)
    assert not speed.read_only and 'rad/s' in speed.description

    refused = sim.set_parameter('pan_tilt_max_speed', -1.0)
    assert not refused.successful and 'pan_tilt_max_speed=-1.0: must be a finite number > 0' in refused.reason
    refused = sim.set_parameter('image_width', 640)
    assert not refused.successful and 'read-only' in refused.reason
    refused = sim.set_parameter('use_sim_time', True)
    assert not refused.successful and 'sim_node is the clock' in refused.reason
    assert sim.parameter('pan_tilt_max_speed') == PAN_TILT_SPEED
    assert sim.parameter('image_width') == 320 and sim.parameter('use_sim_time') is False

    # a good value takes effect: the head now turns at 1 rad/s, joint states come at 10 Hz
    pan_index = JOINT_STATE_NAMES.index('pan_joint')
    try:
        assert sim.set_parameter('pan_tilt_max_speed', 1.0).successful
        assert sim.set_parameter('joint_state_rate_hz', 10.0).successful
        assert sim.parameter('pan_tilt_max_speed') == 1.0
        sim.spin_for_sim(0.2)
        pan0 = sim.joints()['pan_joint']
        target = pan0 - 0.5 if pan0 > 0 else pan0 + 0.5
        start = len(sim.joint_states)
        sim.send_pan_tilt([target, 0.0])
        sim.spin_until(lambda: abs(sim.joints()['pan_joint'] - target) < 1e-9, what='pan at the target')
        moving = sim.joint_states[start:]
        reported = np.array([m.velocity[pan_index] for m in moving])
        assert np.sum(np.abs(reported) > 0) >= 3
        np.testing.assert_allclose(np.abs(reported[np.abs(reported) > 0]), 1.0, rtol=1e-6)
        sim.spin_for_sim(0.5)
        # joint states published before the change may still arrive after the answer: 50 Hz, then 10 Hz
        gaps = np.diff([stamp_seconds(m.header.stamp) for m in sim.joint_states[start:]])
        slow = np.flatnonzero(gaps > 0.05)
        assert slow.size >= 8, gaps
        np.testing.assert_allclose(gaps[slow[0]:], 0.1, atol=config.TIME_STEP + 1e-9)
        np.testing.assert_allclose(gaps[:slow[0]], 0.02, atol=config.TIME_STEP)
    finally:
        assert sim.set_parameter('pan_tilt_max_speed', PAN_TILT_SPEED).successful
        assert sim.set_parameter('joint_state_rate_hz', 50.0).successful


def test_stops_cleanly_on_sigint(sim):
    sim.proc.send_signal(signal.SIGINT)
    assert sim.proc.wait(timeout=15) == 0
    assert not any('Traceback' in line for line in sim.stderr), ''.join(sim.stderr)


@pytest.mark.parametrize('param, reason', [
    ('image_rate_hz:=0.0', 'image_rate_hz rejected: image_rate_hz=0.0: must be a finite number > 0'),
    ('physics_rate_hz:=-5.0', 'physics_rate_hz rejected: physics_rate_hz=-5.0: must be a finite number > 0'),
    ('image_width:=8', 'image_width rejected: image_width=8: must be in [16, 4096]'),
    ('image_height:=tall', "image_height rejected: image_height='tall': expected int, got str"),
    ('seed:=-1', 'seed rejected: seed=-1: must be in [0, 4294967295]'),
    ('use_sim_time:=true', 'use_sim_time=True rejected: sim_node is the clock'),
    ('robot_seed:=bogus', "robot_seed rejected: robot seed 'bogus' is neither 'ideal' nor a non-negative integer"),
    ('robot_seed:=-3', "robot_seed rejected: robot seed '-3' is neither 'ideal' nor a non-negative integer"),
])
def test_bad_parameters_exit_with_code_2_and_one_line(param, reason):
    proc = subprocess.run([str(SIM_NODE), '--ros-args', '-p', param], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: sim_node: parameter ') and reason in lines[0], lines


def test_a_true_robot_is_drawn_logged_and_reported_through_its_encoders(ros):
    """robot_seed 3: the drawn robot is logged at start-up; camera_info stays nominal; the head reports the
    commanded angles (plus reading noise) once at rest, whatever backlash and motor error did to it."""
    from eyehand_sim.true_robot import TrueRobot
    robot = TrueRobot.draw(3)
    args = [str(SIM_NODE), '--ros-args', '-p', 'robot_seed:=3', '-p', 'num_objects:=4', '-p', 'image_rate_hz:=5.0',
            '-p', f'pan_tilt_max_speed:={PAN_TILT_SPEED}', '-p', 'physics_rate_hz:=720.0']
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, '')), daemon=True)
    reader.start()
    client = Client(proc, lines)
    try:
        client.spin_until(lambda: client.joint_states and client.info['right'], what='joint states and camera_info')
        logged = ''.join(lines)
        for line in robot.describe().splitlines():
            assert line.strip() in logged, (line, logged)
        assert '[INFO]' in next(ln for ln in lines if 'robot seed 3' in ln)
        info = client.info['right'][-1]
        head = StereoHead()
        np.testing.assert_allclose(np.asarray(info.k).reshape(3, 3), head.K_pixel_centre)
        np.testing.assert_allclose(np.asarray(info.p).reshape(3, 4)[0, 3], -head.focal_px * config.STEREO_BASELINE)
        pan0 = client.joints()['pan_joint']
        target = (pan0 + 0.3, 0.7)
        client.send_pan_tilt(target)
        start = len(client.joint_states)
        client.spin_until(lambda: len(client.joint_states) > start + 30 and all(
            abs(client.joints(m)['pan_joint'] - target[0]) < 5 * robot.joint_noise_sd
            and abs(client.joints(m)['tilt_joint'] - target[1]) < 5 * robot.joint_noise_sd
            for m in client.joint_states[-10:]), what='the head at rest at the target')
        client.spin_for_sim(0.3)
        rest = np.array([[client.joints(m)['pan_joint'], client.joints(m)['tilt_joint']]
                         for m in client.joint_states[-10:]])
        error = rest - target
        assert np.abs(error).max() < 5 * robot.joint_noise_sd, error
        assert error.std() > 0.2 * robot.joint_noise_sd, 'no reading noise'    # a new draw per reading
        arm = client.arm()
        np.testing.assert_allclose(arm, config.ARM_HOME, atol=0.1 * DEG)   # reported: without the offsets
    finally:
        client.destroy()
        proc.send_signal(signal.SIGINT)
        try:
            assert proc.wait(timeout=15) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    assert not any('Traceback' in line for line in lines), ''.join(lines)
