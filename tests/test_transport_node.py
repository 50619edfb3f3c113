"""The port's node API on the dds adapter: ROS arguments, parameters, timers, clock, messages, run_node."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ['EYEHAND_TRANSPORT'] = 'dds'

from eyehand_common import messages  # noqa: E402
from eyehand_common.images import from_image_msg, to_image_msg  # noqa: E402
from eyehand_common.transport import (  # noqa: E402
    CLOCK, COMMAND, SENSOR_DATA, ParameterError, create_node, finite_positive,
)
from eyehand_common.transport._common import parse_ros_args, parse_value, ros_args_of  # noqa: E402

def POSITIVE(v):
    return None if v > 0 else 'must be > 0'


def spin_until(node, predicate, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < end:
        node.spin_once(0.02)
    return predicate()


def test_ros_args_are_parsed_like_rcl():
    argv = ['prog', 'positional', '-p', 'ignored:=1', '--ros-args', '-p', 'a:=1', '-p', 'b:=2.5', '--param',
            'c:=true', '-r', '__node:=other', '-p', 'd:=[1.0, 2, 3e-1]', '-p', 'e:=hello', '-p', "f:='42'",
            '-p', 'n:g:=-3', '--log-level', 'debug', '--', '-p', 'h:=9']
    overrides, level = parse_ros_args(argv)
    assert overrides == {'a': 1, 'b': 2.5, 'c': True, 'd': [1.0, 2, 0.3], 'e': 'hello', 'f': '42', 'n:g': -3}
    assert level == 'debug'
    assert ros_args_of(argv) == ['--ros-args', '-p', 'a:=1', '-p', 'b:=2.5', '--param', 'c:=true', '-r',
                                 '__node:=other', '-p', 'd:=[1.0, 2, 3e-1]', '-p', 'e:=hello', '-p', "f:='42'",
                                 '-p', 'n:g:=-3', '--log-level', 'debug']
    assert parse_value('False') is False and parse_value('[]') == [] and parse_value('.inf') == float('inf')


def test_parameters_typed_described_and_validated():
    node = create_node('sim_node', ['--ros-args', '-p', 'image_rate_hz:=20', '-p', 'sim_node:camera:=left',
                                    '-p', 'other_node:camera:=right'])
    try:
        assert node.declare_parameter('image_rate_hz', 10.0, 'Stereo image publish rate (Hz)', POSITIVE) == 20.0
        assert isinstance(node.get_parameter('image_rate_hz'), float)  # an int given for a float is a float
        assert node.declare_parameter('camera', 'both', 'Which camera') == 'left'
        assert node.declare_parameter('gains', [1.0, 2.0], 'Gains') == [1.0, 2.0]
        assert node.declare_parameter('steps', 3, 'Steps') == 3
        assert node.get_parameter('use_sim_time') is False
        with pytest.raises(ParameterError) as err:
            node.set_parameter('image_rate_hz', -1.0)
        assert str(err.value) == 'sim_node: parameter image_rate_hz=-1.0 rejected: must be > 0'
        assert node.get_parameter('image_rate_hz') == 20.0
        with pytest.raises(ParameterError, match=r"steps=2.5 rejected: expected int, got float"):
            node.set_parameter('steps', 2.5)
        with pytest.raises(ParameterError, match=r"gains=\['a'\] rejected"):
            node.set_parameter('gains', ['a'])
        with pytest.raises(ParameterError, match='not declared'):
            node.get_parameter('nope')
        assert finite_positive(float('nan')) and finite_positive(0.0) and finite_positive(2.0) is None
    finally:
        node.destroy()


@pytest.mark.parametrize('value, reason', [('-1.0', 'must be > 0'), ('fast', 'expected float, got str'),
                                           ('true', 'expected float, got bool')])
def test_bad_parameter_given_on_the_command_line(value, reason):
    with pytest.raises(ParameterError) as err:
        node = create_node('sim_node', ['--ros-args', '-p', f'image_rate_hz:={value}'])
        try:
            node.declare_parameter('image_rate_hz', 10.0, 'rate', POSITIVE)
        finally:
            node.destroy()
    assert str(err.value) == f'sim_node: parameter image_rate_hz={parse_value(value)!r} rejected: {reason}'


RUN_NODE = '''
import sys
from eyehand_common.transport import create_node, run_node

class Talker:
    def __init__(self, argv):
        self.node = create_node('talker', argv)
        rate = self.node.declare_parameter('rate_hz', 50.0, 'Tick rate (Hz)',
                                           validate=lambda v: None if v > 0 else 'must be > 0')
        self.node.create_timer(1.0 / rate, self.tick)
        self.ticks = 0

    def tick(self):
        self.ticks += 1
        if self.ticks == 3:
            print('ticking', flush=True)

run_node(Talker, sys.argv)
print('clean exit', flush=True)
'''


def test_run_node_rejects_a_bad_parameter_with_one_line_and_code_2():
    proc = subprocess.run([sys.executable, '-c', RUN_NODE, '--ros-args', '-p', 'rate_hz:=-5.0'],
                          capture_output=True, text=True, timeout=30, env=dict(os.environ))
    assert proc.returncode == 2
    assert proc.stderr.strip() == 'error: talker: parameter rate_hz=-5.0 rejected: must be > 0'


SLOW_CALLBACK = r'''
import sys, time
from eyehand_common.transport import create_node, run_node

class Slow:
    def __init__(self, argv):
        self.node = create_node('slow', argv)
        self.node.create_timer(0.05, self.tick)

    def tick(self):
        print('callback started', flush=True)
        time.sleep(0.5)
        print('callback finished', flush=True)

run_node(Slow, sys.argv)
print('clean exit', flush=True)
'''



def signalled(script, first_line, sig):
    """Run ``script`` until it prints ``first_line``, send ``sig``; its return code, later stdout lines, stderr."""
    proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ))
    try:
        assert proc.stdout.readline().strip() == first_line
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=15)
        return proc.returncode, out.strip().splitlines(), err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_run_node_spins_and_shuts_down_cleanly(sig):
    code, out, err = signalled(RUN_NODE, 'ticking', sig)
    assert code == 0 and 'Traceback' not in err, err
    assert out == ['clean exit']


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_during_a_callback_lets_it_finish(sig):
    # a callback cut short leaves half its work done (an input recorded without its outputs)
    code, out, err = signalled(SLOW_CALLBACK, 'callback started', sig)
    assert code == 0 and 'Traceback' not in err, err
    assert out == ['callback finished', 'clean exit']


def test_timer_period_and_spin_once_timeout():
    node = create_node('timer_node')
    try:
        ticks = []
        node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
        start = time.monotonic()
        while time.monotonic() - start < 0.5:
            node.spin_once(0.1)
        assert 20 <= len(ticks) <= 26
        late = node.create_timer(0.01, lambda: ticks.append(None))
        late.cancel()
        assert late.is_canceled()
        node.spin_once(0.05)
        assert None not in ticks
        quiet = create_node('quiet_node')
        t0 = time.monotonic()
        assert quiet.spin_once(0.2) is False
        assert 0.18 <= time.monotonic() - t0 < 0.6
        quiet.destroy()
    finally:
        node.destroy()


def test_sim_time_follows_clock_and_drives_timers():
    sim = create_node('clock_source')
    node = create_node('sim_timed', ['--ros-args', '-p', 'use_sim_time:=true'])
    try:
        assert node.get_parameter('use_sim_time') is True
        assert node.now() == 0.0
        ticks = []
        node.create_timer(1.0, lambda: ticks.append(node.now()))
        clock = sim.create_publisher('rosgraph_msgs/msg/Clock', '/clock', CLOCK)
        assert spin_until(node, lambda: clock.get_subscription_count() > 0)

        def publish(t):
            clock.publish(sim.new_message('rosgraph_msgs/msg/Clock', clock=sim.time_msg(t)))
            return spin_until(node, lambda: abs(node.now() - t) < 1e-9, 2.0)

        assert publish(100.0)
        time.sleep(0.3)  # wall time passes, sim time does not: no tick
        node.spin_once(0.05)
        assert ticks == []
        for t in (100.5, 101.0, 101.5, 102.0, 105.0):
            assert publish(t)
            node.spin_once(0.01)
        assert ticks == [101.0, 102.0, 105.0]
        assert node.time_msg().sec == 105
    finally:
        node.destroy()
        sim.destroy()


def test_time_msg_and_wall_clock():
    node = create_node('clock_node')
    try:
        assert abs(node.now() - time.time()) < 0.5
        t = node.time_msg(12.25)
        assert (t.sec, t.nanosec) == (12, 250_000_000)
        assert messages.typename_of(t) == 'builtin_interfaces/msg/Time'
    finally:
        node.destroy()


def test_new_message_defaults_and_nested_values():
    node = create_node('msg_node')
    try:
        info = node.new_message('sensor_msgs/msg/CameraInfo', width=320, k=np.eye(3))
        assert info.height == 0 and info.distortion_model == '' and info.d.shape == (0,)
        assert info.k.dtype == np.float64 and list(info.k[[0, 4, 8]]) == [1.0, 1.0, 1.0]
        assert info.roi.do_rectify is False
        assert node.new_message('geometry_msgs/msg/Pose').orientation.w == 1.0  # the .msg default, as in rclpy
        plan = node.new_message('eyehand_msgs/msg/GraspPlan', grasp_posture=[0.1] * 6, winning_unit=-1)
        result = node.new_message('eyehand_msgs/msg/GraspResult', plan=plan, outcome='grasped')
        assert result.plan.winning_unit == -1 and result.header.frame_id == ''
        with pytest.raises(messages.MessageTypeError, match='got 5 elements, expected 6'):
            node.new_message('eyehand_msgs/msg/GraspPlan', grasp_posture=[0.1] * 5)
        with pytest.raises(messages.MessageTypeError, match="GraspResult.plan: expected a eyehand_msgs/msg/GraspPlan"):
            node.new_message('eyehand_msgs/msg/GraspResult', plan=info)
        with pytest.raises(messages.MessageTypeError, match="has no field 'colour'"):
            node.new_message('eyehand_msgs/msg/GazeState', colour='red')
    finally:
        node.destroy()


def test_images_round_trip_without_copy():
    node = create_node('image_node')
    pub = node.create_publisher('sensor_msgs/msg/Image', '/node_test/image', SENSOR_DATA)
    got = []
    node.create_subscription('sensor_msgs/msg/Image', '/node_test/image', got.append, SENSOR_DATA)
    try:
        image = np.random.default_rng(3).integers(0, 256, (240, 320, 3), dtype=np.uint8)
        msg = to_image_msg(node, image, stamp=5.5, frame_id='left_camera_optical_frame')
        assert (msg.height, msg.width, msg.step, msg.encoding) == (240, 320, 960, 'rgb8')
        assert np.shares_memory(msg.data, image)
        assert spin_until(node, lambda: pub.get_subscription_count() > 0)
        pub.publish(msg)
        assert spin_until(node, lambda: got)
        back = from_image_msg(got[0])
        assert np.shares_memory(back, got[0].data)
        assert np.array_equal(back, image)
        assert got[0].header.stamp.sec == 5 and got[0].header.frame_id == 'left_camera_optical_frame'
        mono = from_image_msg(to_image_msg(node, image[:, :, 0]))
        assert mono.shape == (240, 320)
        with pytest.raises(ValueError, match='got shape'):
            to_image_msg(node, np.zeros((4, 4, 2), np.uint8))
    finally:
        node.destroy()


def test_endpoints_generate_their_serialisers_up_front():
    # otherwise the first message on a topic pays rosbags' code generation (tens of ms)
    node = create_node('prepared_node')
    names = ('sensor_msgs/msg/CameraInfo', 'sensor_msgs/msg/RegionOfInterest',
             'trajectory_msgs/msg/JointTrajectory', 'trajectory_msgs/msg/JointTrajectoryPoint')
    cache = messages.typestore().cache
    for name in names:
        cache.pop(name, None)
    try:
        node.create_subscription('sensor_msgs/msg/CameraInfo', '/node_test/info', print, COMMAND)
        node.create_publisher('trajectory_msgs/msg/JointTrajectory', '/node_test/traj', COMMAND)
        for name in names:
            assert name in cache, name
    finally:
        node.destroy()


def test_destroyed_endpoints_stop_delivering():
    node = create_node('endpoints_node')
    try:
        got = []
        pub = node.create_publisher('std_msgs/msg/Float64MultiArray', '/node_test/cmd', COMMAND)
        sub = node.create_subscription('std_msgs/msg/Float64MultiArray', '/node_test/cmd', got.append, COMMAND)
        assert spin_until(node, lambda: pub.get_subscription_count() == 1)
        pub.publish(node.new_message('std_msgs/msg/Float64MultiArray', data=[1.0]))
        assert spin_until(node, lambda: got)
        node.destroy_subscription(sub)
        assert spin_until(node, lambda: pub.get_subscription_count() == 0)
        pub.publish(node.new_message('std_msgs/msg/Float64MultiArray', data=[2.0]))
        node.spin_once(0.1)
        assert [list(m.data) for m in got] == [[1.0]]
        node.destroy_publisher(pub)
    finally:
        node.destroy()
