"""sim_node in its own process, driven over the real (dds) transport from this one."""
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

os.environ['EYEHAND_TRANSPORT'] = 'dds'
os.environ.setdefault('ROS_DOMAIN_ID', str(20 + os.getpid() % 80))

from eyehand_common.images import from_image_msg  # noqa: E402
from eyehand_common.transport import COMMAND, LATCHED, SENSOR_DATA, create_node  # noqa: E402
from eyehand_sim import config, robot_model  # noqa: E402
from eyehand_sim.camera_model import StereoHead  # noqa: E402
from eyehand_sim.sim_node import ARM_JOINTS, JOINT_STATE_NAMES  # noqa: E402

pytestmark = pytest.mark.processes

SIM_NODE = pathlib.Path(sys.executable).parent / 'sim_node'
PAN_TILT_SPEED = 2.0
DEG = math.radians(1.0)
WAIT_S = 60.0   # wall-clock bound on any one wait (the node runs faster than real time when it can)


class Client:
    """This process's side: subscriptions that keep what arrives, publishers for commands."""

    def __init__(self, proc, stderr_lines):
        self.proc, self.stderr = proc, stderr_lines
        self.node = n = create_node('sim_node_test')
        self.joint_states, self.status, self.clock, self.scene = [], [], [], []
        self.images = {'left': [], 'right': []}
        self.info = {'left': [], 'right': []}
        n.create_subscription('sensor_msgs/msg/JointState', '/joint_states', self.joint_states.append, SENSOR_DATA)
        n.create_subscription('std_msgs/msg/String', '/arm_controller/status', lambda m: self.status.append(m.data),
                              COMMAND)
        n.create_subscription('rosgraph_msgs/msg/Clock', '/clock', self.clock.append, SENSOR_DATA)
        n.create_subscription('eyehand_msgs/msg/SceneState', '/sim/scene_state', self.scene.append, LATCHED)
        for eye in ('left', 'right'):
            n.create_subscription('sensor_msgs/msg/Image', f'/stereo/{eye}/image_raw', self.images[eye].append,
                                  SENSOR_DATA)
            n.create_subscription('sensor_msgs/msg/CameraInfo', f'/stereo/{eye}/camera_info', self.info[eye].append,
                                  SENSOR_DATA)
        self.trajectory_pub = n.create_publisher('trajectory_msgs/msg/JointTrajectory',
                                                 '/arm_controller/joint_trajectory', COMMAND)
        self.pan_tilt_pub = n.create_publisher('std_msgs/msg/Float64MultiArray', '/pan_tilt_controller/commands',
                                               COMMAND)
        self.gripper_pub = n.create_publisher('std_msgs/msg/Float64MultiArray', '/gripper_controller/commands',
                                              COMMAND)
        self.scene_pub = n.create_publisher('eyehand_msgs/msg/SceneRequest', '/sim/scene_request', COMMAND)
        self.next_id = 1

    def spin_until(self, predicate, timeout_s=WAIT_S, what='condition'):
        end = time.monotonic() + timeout_s
        while not predicate():
            if self.proc.poll() is not None:
                raise AssertionError(f'sim_node exited with {self.proc.returncode}:\n' + ''.join(self.stderr[-30:]))
            if time.monotonic() > end:
                raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}; sim_node stderr:\n'
                                     + ''.join(self.stderr[-30:]))
            self.node.spin_once(0.02)

    def spin_for_sim(self, seconds):
        """Spin until ``seconds`` of sim time have passed on /joint_states."""
        t0 = self.sim_now()
        self.spin_until(lambda: self.sim_now() >= t0 + seconds, what=f'{seconds} s of sim time')

    def sim_now(self):
        if not self.joint_states:
            return -1.0
        s = self.joint_states[-1].header.stamp
        return s.sec + 1e-9 * s.nanosec

    def joints(self, msg=None):
        msg = msg or self.joint_states[-1]
        return dict(zip(msg.name, np.asarray(msg.position, dtype=float)))

    def arm(self, msg=None):
        j = self.joints(msg)
        return np.array([j[n] for n in ARM_JOINTS])

    def send_pan_tilt(self, data):
        self.pan_tilt_pub.publish(self.node.new_message('std_msgs/msg/Float64MultiArray', data=np.asarray(data, float)))

    def send_gripper(self, data):
        self.gripper_pub.publish(self.node.new_message('std_msgs/msg/Float64MultiArray', data=np.asarray(data, float)))

    def send_trajectory(self, names, points):
        """points: [(positions, time_from_start_s)]; returns the status id."""
        sec = self.next_id
        self.next_id += 1
        n = self.node
        msgs = []
        for q, t in points:
            ns = int(round(t * 1e9))
            msgs.append(n.new_message('trajectory_msgs/msg/JointTrajectoryPoint', positions=np.asarray(q, float),
                                      time_from_start=n.new_message('builtin_interfaces/msg/Duration',
                                                                    sec=ns // 10**9, nanosec=ns % 10**9)))
        header = n.new_message('std_msgs/msg/Header', stamp=n.new_message('builtin_interfaces/msg/Time', sec=sec),
                               frame_id='')
        self.trajectory_pub.publish(n.new_message('trajectory_msgs/msg/JointTrajectory', header=header,
                                                  joint_names=list(names), points=msgs))
        return f'{sec}.000000000'

    def wait_status(self, tid, kinds=('done', 'rejected', 'aborted')):
        def found():
            return [s for s in self.status if s.split(':')[0].split() [1:] == [tid] and s.split()[0] in kinds]
        self.spin_until(lambda: found(), what=f'status of trajectory {tid}')
        self.spin_for_sim(0.05)  # a joint state published after the status
        return found()[0]

    def wait_log(self, text, start):
        self.spin_until(lambda: any(text in line for line in self.stderr[start:]), what=f'log line with {text!r}')
        return [line for line in self.stderr[start:] if text in line][0]

    def brick(self):
        pose = self.scene[-1].brick_pose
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
def sim():
    args = [str(SIM_NODE), '--ros-args', '-p', 'physics_rate_hz:=720.0', '-p', 'image_rate_hz:=5.0',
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
            client.node.destroy()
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
    stamps = [c.clock.sec + 1e-9 * c.clock.nanosec for c in sim.clock]
    assert len(stamps) > 10 and np.all(np.diff(stamps) > 0), 'the sim clock does not advance'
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
    times = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in moving])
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
    assert 'clamped' in sim.wait_log('pan/tilt command (5.0000, 0.5000) rad clamped', mark)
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
    assert sim.wait_status(tid) == f'done {tid}'
    assert f'accepted {tid}' in sim.status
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
    assert np.abs(velocities[-1]).max() < 1e-3

    # joint names in another order, two waypoints, all times zero (timed by the max velocity)
    names = list(reversed(ARM_JOINTS))
    tid = sim.send_trajectory(names, [(grasp[::-1], 0.0), (pre[::-1], 0.0)])
    assert sim.wait_status(tid) == f'done {tid}'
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
        ('collision', ARM_JOINTS, [(grasp, 1.0), (into_table, 2.0)], 'from point 0 to point 1 collides'),
    ]
    before = sim.arm()
    images_before = len(sim.images['left'])
    for kind, names, points, reason in bad:
        mark = len(sim.stderr)
        tid = sim.send_trajectory(names, points)
        status = sim.wait_status(tid)
        assert status.startswith(f'rejected {tid}: ') and reason in status, (kind, status)
        log = sim.wait_log(f'trajectory {tid} rejected', mark)
        assert '[ERROR]' in log and reason in log
        assert f'accepted {tid}' not in sim.status
    sim.spin_for_sim(0.3)
    np.testing.assert_allclose(sim.arm(), before, atol=0.01 * DEG)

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
    assert sim.wait_status(tid) == f'done {tid}'
    sim.send_gripper([0.0])
    sim.spin_for_sim(config.GRIPPER_TIME_S)
    j = sim.joints()
    assert j['finger_left_joint'] + j['finger_right_joint'] == pytest.approx(config.BRICK_SIZE[1], abs=0.004)
    tid = sim.send_trajectory(ARM_JOINTS, [(pre, 1.0)])
    assert sim.wait_status(tid) == f'done {tid}'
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
    sim.spin_until(lambda: f'accepted {first}' in sim.status, what='the first trajectory accepted')
    sim.spin_for_sim(0.5)
    second = sim.send_trajectory(ARM_JOINTS, [(pre, 1.0)])
    assert sim.wait_status(first) == f'aborted {first}: replaced by trajectory {second}'
    assert sim.wait_status(second) == f'done {second}'
    np.testing.assert_allclose(sim.arm(), pre, atol=0.1 * DEG)


def test_scene_request_resets_the_scene_and_aborts_a_running_trajectory(sim):
    pre, _ = _grasp_postures(*sim.brick())
    tid = sim.send_trajectory(ARM_JOINTS, [(np.array(config.ARM_HOME), 3.0), (pre, 6.0)])
    sim.spin_until(lambda: f'accepted {tid}' in sim.status, what='the trajectory accepted')
    seen = len(sim.scene)
    n = sim.node
    sim.scene_pub.publish(n.new_message('eyehand_msgs/msg/SceneRequest', seed=11, num_objects=3, place_brick=True,
                                        brick_x=0.05, brick_y=-0.2, brick_yaw=0.3))
    assert sim.wait_status(tid) == f'aborted {tid}: scene reset'
    sim.spin_until(lambda: len(sim.scene) > seen and sim.scene[-1].seed == 11, what='the new scene state')
    assert len(sim.scene[-1].objects) == 4
    position, yaw = sim.brick()
    np.testing.assert_allclose([position[0], position[1], yaw], [0.05, -0.2, 0.3], atol=1e-6)
    sim.spin_for_sim(0.2)
    np.testing.assert_allclose(sim.arm(), config.ARM_HOME, atol=0.1 * DEG)

    mark = len(sim.stderr)
    sim.scene_pub.publish(n.new_message('eyehand_msgs/msg/SceneRequest', seed=12, place_brick=True,
                                        brick_x=math.nan, brick_y=0.0, brick_yaw=0.0))
    assert '[ERROR]' in sim.wait_log('scene request rejected', mark)
    assert sim.scene[-1].seed == 11


def test_stops_cleanly_on_sigint(sim):
    sim.proc.send_signal(signal.SIGINT)
    assert sim.proc.wait(timeout=15) == 0
    assert not any('Traceback' in line for line in sim.stderr), ''.join(sim.stderr)


@pytest.mark.parametrize('param, reason', [
    ('image_rate_hz:=0.0', 'image_rate_hz=0.0 rejected: must be a finite number > 0'),
    ('physics_rate_hz:=-5.0', 'physics_rate_hz=-5.0 rejected: must be a finite number > 0'),
    ('image_width:=8', 'image_width=8 rejected: must be an integer in [16, 4096]'),
    ('image_height:=tall', "image_height='tall' rejected: expected int, got str"),
    ('use_sim_time:=true', 'use_sim_time=True rejected: sim_node is the clock'),
])
def test_bad_parameters_exit_with_code_2_and_one_line(param, reason):
    proc = subprocess.run([str(SIM_NODE), '--ros-args', '-p', param], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: sim_node: parameter ') and reason in lines[0], lines
