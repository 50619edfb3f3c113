"""foveation_node over the real (dds) transport: closed loop with a rendered head, and bad input."""
import math
import os
import time

import numpy as np
import pytest

os.environ.setdefault('ROS_DOMAIN_ID', str(100 + (os.getpid() + 37) % 100))
os.environ['EYEHAND_TRANSPORT'] = 'dds'

from eyehand_common.images import from_image_msg, to_image_msg  # noqa: E402
from eyehand_common.transport import COMMAND, SENSOR_DATA, create_node  # noqa: E402
from eyehand_foveation.collection import collect_geometric, make_geometry  # noqa: E402
from eyehand_foveation.controller import FoveationController  # noqa: E402
from eyehand_foveation.node import FoveationNode  # noqa: E402
from eyehand_sim.world import World  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def model_path(tmp_path_factory):
    _, sv = make_geometry()
    s = collect_geometric(40000, seed=31, progress=False)
    model = FoveationController(n_hidden=30, epochs=800, random_state=0).fit(s['X'], s['Y'], sv)
    return str(model.save(tmp_path_factory.mktemp('fov') / 'fov.npz'))


class Head:
    """A test head on the transport: renders the World, publishes joint states and images, obeys commands."""

    def __init__(self, world, encoding='rgb8'):
        self.world = world
        self.node = create_node('test_head')
        self.js = self.node.create_publisher('sensor_msgs/msg/JointState', '/joint_states', SENSOR_DATA)
        self.left = self.node.create_publisher('sensor_msgs/msg/Image', '/stereo/left/image_raw', SENSOR_DATA)
        self.right = self.node.create_publisher('sensor_msgs/msg/Image', '/stereo/right/image_raw', SENSOR_DATA)
        self.goal = self.node.create_publisher('std_msgs/msg/String', '/foveation/goal', COMMAND)
        self.results, self.gazes, self.commands = [], [], []
        self.node.create_subscription('eyehand_msgs/msg/FoveationResult', '/foveation/result', self.results.append,
                                      COMMAND)
        self.node.create_subscription('eyehand_msgs/msg/GazeState', '/foveation/gaze', self.gazes.append, COMMAND)
        self.node.create_subscription('std_msgs/msg/Float64MultiArray', '/pan_tilt_controller/commands',
                                      self.on_command, COMMAND)
        self.t = 1.0
        self.encoding = encoding
        self.nan = False

    def on_command(self, msg):
        self.commands.append(list(msg.data))
        self.world.set_pan_tilt(*msg.data)

    def tick(self, images=True):
        self.t += 0.05
        stamp = self.node.time_msg(self.t)
        pan, tilt = self.world.pan_tilt()
        if self.nan:
            pan = math.nan
        header = self.node.new_message('std_msgs/msg/Header', stamp=stamp, frame_id='')
        self.js.publish(self.node.new_message('sensor_msgs/msg/JointState', header=header,
                                              name=['pan_joint', 'tilt_joint'], position=np.array([pan, tilt]),
                                              velocity=np.zeros(2), effort=np.zeros(0)))
        if images:
            left, right = self.world.render_stereo()
            if self.encoding == 'mono8':
                left, right = left[:, :, 0].copy(), right[:, :, 0].copy()
            self.left.publish(to_image_msg(self.node, left, stamp=stamp, frame_id='left'))
            self.right.publish(to_image_msg(self.node, right, stamp=stamp, frame_id='right'))


def run(head, fov, until, timeout_s=30.0):
    end = time.monotonic() + timeout_s
    n = 0
    while not until() and time.monotonic() < end:
        head.tick(images=n % 2 == 1)
        n += 1
        for _ in range(3):
            fov.node.spin_once(0.005)
            head.node.spin_once(0.005)
    return until()


@pytest.fixture()
def world():
    w = World(gui=False, seed=4, num_objects=30)
    yield w
    w.close()


def _wait_matched(head):
    end = time.monotonic() + 10
    while head.goal.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.02)


def test_node_foveates_the_goal_colour_in_closed_loop(model_path, world):
    fov = FoveationNode(['--ros-args', '-p', f'model_path:={model_path}', '-p', 'centre_region:=0.01'])
    head = Head(world)
    try:
        _wait_matched(head)
        # gaze near the brick so that the red brick is in both input images
        pan, tilt, _ = make_geometry()[0].gaze_at(world.brick_pose()[0] + np.array([0.08, 0.06, 0.0]))
        world.set_pan_tilt(pan, tilt)
        run(head, fov, lambda: len(head.gazes) > 2, 10)
        head.goal.publish(head.node.new_message('std_msgs/msg/String', data='red'))
        assert run(head, fov, lambda: head.results, 60), 'no foveation result'
        r = head.results[0]
        assert r.success, r
        assert 1 <= r.saccade_count <= 10 and len(head.commands) == r.saccade_count
        assert r.goal_colour == 'red' and r.centre_region == pytest.approx(0.01)
        half = math.sqrt(0.01 * 256 * 192) / 2
        assert np.all(np.abs(np.asarray(r.target_left) - [128, 96]) <= half)
        assert np.all(np.abs(np.asarray(r.target_right) - [128, 96]) <= half)
        img = from_image_msg(r.foveated_image)
        assert img.shape == (192, 256, 3)
        assert (img[:, :, 0] > 150).sum() > 50   # the red brick is in the foveated image
        assert r.pan == pytest.approx(world.pan_tilt()[0], abs=1e-6)
        assert head.gazes[-1].vergence == pytest.approx(r.vergence)
    finally:
        fov.node.destroy()
        head.node.destroy()


def test_bad_input_gives_failure_results_and_the_node_keeps_running(model_path, world, tmp_path):
    fov = FoveationNode(['--ros-args', '-p', f'model_path:={model_path}', '-p', 'centre_region:=0.01'])
    head = Head(world)
    try:
        _wait_matched(head)
        run(head, fov, lambda: len(head.gazes) > 2, 10)

        def goal(colour):
            n = len(head.results)
            head.goal.publish(head.node.new_message('std_msgs/msg/String', data=colour))
            assert run(head, fov, lambda: len(head.results) > n, 30), f'no result for {colour!r}'
            return head.results[-1]

        r = goal('chartreuse')
        assert not r.success and r.goal_colour == 'chartreuse'
        head.encoding = 'mono8'
        assert not goal('red').success
        head.encoding = 'rgb8'
        head.nan = True
        assert not goal('red').success
        head.nan = False
        # no object of that colour in view: look away from the table
        world.set_pan_tilt(0.0, -0.3)
        assert not goal('red').success
        pan, tilt, _ = make_geometry()[0].gaze_at(world.brick_pose()[0])
        world.set_pan_tilt(pan + 0.05, tilt)
        assert goal('red').success   # still running and working after all that
    finally:
        fov.node.destroy()
        head.node.destroy()
    missing = FoveationNode(['--ros-args', '-p', f'model_path:={tmp_path / "none.npz"}'])
    head = Head(world)
    try:
        _wait_matched(head)
        head.goal.publish(head.node.new_message('std_msgs/msg/String', data='red'))
        assert run(head, missing, lambda: head.results, 20)
        assert not head.results[0].success
    finally:
        missing.node.destroy()
        head.node.destroy()


@pytest.mark.processes
def test_node_and_sim_node_in_separate_processes(model_path):
    import subprocess
    import sys
    env = dict(os.environ, EYEHAND_TRANSPORT='dds', ROS_DOMAIN_ID=os.environ['ROS_DOMAIN_ID'])
    bin_dir = os.path.dirname(sys.executable)
    procs = [subprocess.Popen([os.path.join(bin_dir, 'sim_node'), '--ros-args', '-p', 'seed:=5'], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
             subprocess.Popen([os.path.join(bin_dir, 'foveation_node'), '--ros-args', '-p',
                               f'model_path:={model_path}', '-p', 'centre_region:=0.0025'], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)]
    node = create_node('test_goal')
    results, commands = [], []
    node.create_subscription('eyehand_msgs/msg/FoveationResult', '/foveation/result', results.append, COMMAND)
    node.create_subscription('std_msgs/msg/Float64MultiArray', '/pan_tilt_controller/commands',
                             lambda m: commands.append(list(m.data)), COMMAND)
    goal = node.create_publisher('std_msgs/msg/String', '/foveation/goal', COMMAND)
    gazes = []
    node.create_subscription('eyehand_msgs/msg/GazeState', '/foveation/gaze', gazes.append, COMMAND)
    try:
        end = time.monotonic() + 60
        while (not gazes or goal.get_subscription_count() == 0) and time.monotonic() < end:
            node.spin_once(0.05)
        assert gazes, 'no gaze state: sim_node and foveation_node did not connect'
        goal.publish(node.new_message('std_msgs/msg/String', data='red'))
        end = time.monotonic() + 60
        while not results and time.monotonic() < end:
            node.spin_once(0.05)
        assert results, 'no foveation result'
        r = results[0]
        assert r.success and r.goal_colour == 'red', r
        assert r.saccade_count == len(commands) and r.saccade_count <= 10
        half = math.sqrt(0.0025 * 256 * 192) / 2
        assert np.all(np.abs(np.asarray(r.target_left) - [128, 96]) <= half)
        assert abs(r.pan - commands[-1][0]) < 0.01 and abs(r.tilt - commands[-1][1]) < 0.01
    finally:
        node.destroy()
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                out, _ = p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
            print(out[-3000:])


def test_bad_parameters_are_rejected_loudly(model_path):
    from eyehand_common.transport import ParameterError
    for bad in ('centre_region:=1.5', 'max_saccades:=0', 'settle_timeout_s:=-1.0'):
        with pytest.raises(ParameterError, match=bad.split(':=')[0]):
            FoveationNode(['--ros-args', '-p', f'model_path:={model_path}', '-p', bad])
