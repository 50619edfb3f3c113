"""Bad input gives one clear line naming the culprit; a bad sample neither hangs nor kills a node."""
import importlib.util
import os
import subprocess
import sys
import time

import pytest

os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ['EYEHAND_TRANSPORT'] = 'dds'

from eyehand_common import messages  # noqa: E402
from eyehand_common.transport import (  # noqa: E402
    COMMAND, MessageTypeError, TransportError, create_node, select_transport,
)
from eyehand_common.transport import _cyclone  # noqa: E402

HAVE_RCLPY = importlib.util.find_spec('rclpy') is not None

NODE_MAIN = '''
import sys
from eyehand_common.transport import create_node, run_node
run_node(lambda argv: create_node('probe', argv), sys.argv)
'''


def run_main(env_update, code=NODE_MAIN):
    env = dict(os.environ)
    env.update(env_update)
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=30, env=env)


def test_unknown_transport_is_named():
    with pytest.raises(TransportError, match=r"EYEHAND_TRANSPORT='zeromq' is not a transport; use rclpy or dds"):
        select_transport({'EYEHAND_TRANSPORT': 'zeromq'})
    proc = run_main({'EYEHAND_TRANSPORT': 'zeromq'})
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "error: EYEHAND_TRANSPORT='zeromq' is not a transport; use rclpy or dds, or unset it"]


@pytest.mark.skipif(HAVE_RCLPY, reason='rclpy is importable here')
def test_forced_rclpy_without_ros_says_what_to_do():
    with pytest.raises(TransportError, match='rclpy cannot be imported'):
        select_transport({'EYEHAND_TRANSPORT': 'rclpy'})
    proc = run_main({'EYEHAND_TRANSPORT': 'rclpy'})
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert 'EYEHAND_TRANSPORT=rclpy but rclpy cannot be imported' in lines[0]
    assert 'source /opt/ros/jazzy/setup.bash' in lines[0] and 'EYEHAND_TRANSPORT=dds' in lines[0]


def test_unset_transport_picks_what_imports():
    assert select_transport({}) == ('rclpy' if HAVE_RCLPY else 'dds')
    assert select_transport({'EYEHAND_TRANSPORT': ' DDS '}) == 'dds'


def test_unknown_message_type_is_named_with_suggestions():
    node = create_node('typo_node')
    try:
        with pytest.raises(MessageTypeError, match=r"unknown message type 'sensor_msgs/msg/Imag'; did you mean "
                                                   r"sensor_msgs/msg/Image"):
            node.create_publisher('sensor_msgs/msg/Imag', '/errors/image', COMMAND)
        with pytest.raises(MessageTypeError, match="unknown message type 'eyehand_msgs/msg/Gaze'"):
            node.create_subscription('eyehand_msgs/msg/Gaze', '/errors/gaze', print, COMMAND)
        with pytest.raises(MessageTypeError, match='malformed message type'):
            node.new_message('Image')
    finally:
        node.destroy()


def test_unknown_message_type_in_a_node_main_exits_with_one_line():
    code = '''
import sys
from eyehand_common.transport import create_node, run_node, COMMAND
def make(argv):
    node = create_node('typo', argv)
    node.create_publisher('std_msgs/msg/Flaot64', '/x', COMMAND)
    return node
run_node(make, sys.argv)
'''
    proc = run_main({}, code)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: unknown message type 'std_msgs/msg/Flaot64'; did you mean std_msgs/msg/Float64")


def test_wrong_message_type_on_a_publisher_is_refused():
    node = create_node('wrong_type_node')
    try:
        pub = node.create_publisher('std_msgs/msg/Float64MultiArray', '/pan_tilt_controller/commands', COMMAND)
        with pytest.raises(MessageTypeError) as err:
            pub.publish(node.new_message('sensor_msgs/msg/JointState'))
        assert str(err.value) == ('wrong_type_node: publisher on /pan_tilt_controller/commands takes '
                                  'std_msgs/msg/Float64MultiArray, got sensor_msgs/msg/JointState')
        with pytest.raises(MessageTypeError, match='got dict'):
            pub.publish({'data': [1.0, 2.0]})
    finally:
        node.destroy()


def test_one_topic_one_type():
    node = create_node('two_types_node')
    try:
        node.create_publisher('std_msgs/msg/Float64MultiArray', '/errors/one_type', COMMAND)
        with pytest.raises(TransportError, match='already has type std_msgs/msg/Float64MultiArray'):
            node.create_subscription('sensor_msgs/msg/Image', '/errors/one_type', print, COMMAND)
        with pytest.raises(TransportError, match='invalid topic name'):
            node.create_publisher('sensor_msgs/msg/Image', 'bad//name', COMMAND)
    finally:
        node.destroy()


def test_malformed_samples_are_logged_and_dropped(capfd):
    typename = 'sensor_msgs/msg/JointState'
    node = create_node('robust_node')
    got = []
    node.create_subscription(typename, '/errors/joint_states', got.append, COMMAND)
    rogue = _cyclone.RawWriter('/errors/joint_states', typename, COMMAND)
    try:
        end = time.monotonic() + 5
        while rogue.matched_count() == 0 and time.monotonic() < end:
            time.sleep(0.02)
        good = messages.new_message(typename, name=['pan'], position=[0.5])
        good.header.frame_id = 'base'
        data = messages.serialize(good)
        # Cyclone checks the structure of every sample against the type, so a broken layout never
        # leaves the writer; what passes it but is still invalid ROS data must be caught on our side
        with pytest.raises(TransportError, match='DDS write failed on rt/errors/joint_states'):
            rogue.write(b'\x00\x01\x00\x00' + b'\xff' * 40)
        rogue.write(data.replace(b'pan', b'\xff\xfe\xfd'))        # not UTF-8
        rogue.write(data.replace(b'base', b'\xc3\x28ab'))          # not UTF-8 either
        rogue.write(data)
        t0 = time.monotonic()
        while not got and time.monotonic() - t0 < 5:
            node.spin_once(0.05)
        assert time.monotonic() - t0 < 5, 'the good sample after the bad ones never arrived'
        assert [list(m.name) for m in got] == [['pan']]
        errors = [line for line in capfd.readouterr().err.splitlines() if '[ERROR]' in line]
        assert len(errors) == 2, errors
        assert all('[robust_node]: dropped a sample on /errors/joint_states: malformed sensor_msgs/msg/JointState'
                   in line for line in errors)
    finally:
        rogue.close()
        node.destroy()


def test_bad_domain_id_is_named():
    with pytest.raises(TransportError, match=r"ROS_DOMAIN_ID='300' is not a domain id"):
        _cyclone.domain_id({'ROS_DOMAIN_ID': '300'})
    assert _cyclone.domain_id({}) == 0


def test_deserialize_names_the_type_for_any_garbage():
    from hypothesis import given, settings, strategies as st

    good = messages.serialize(messages.new_message('sensor_msgs/msg/Image', encoding='rgb8', data=bytes(12)))

    @settings(max_examples=300, deadline=None)
    @given(st.binary(max_size=80), st.integers(0, len(good)))
    def check(noise, cut):
        for data in (noise, good[:cut] + noise, b'\x00\x01\x00\x00' + noise):
            try:
                messages.deserialize(data, 'sensor_msgs/msg/Image')
            except messages.MalformedMessageError as exc:
                assert 'sensor_msgs/msg/Image' in str(exc) and '\n' not in str(exc)

    check()
    with pytest.raises(messages.MalformedMessageError, match='malformed sensor_msgs/msg/Image sample'):
        messages.deserialize(good[:-5], 'sensor_msgs/msg/Image')
