"""grasp_node as an OS process on rclpy: bad input gives failure results or is dropped with one error, the node
keeps running, and an attempt without inputs ends on its wall-clock bound."""
import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from conftest import VENV_BIN

pytestmark = [pytest.mark.processes, pytest.mark.timeout(120)]

TALKER = textwrap.dedent('''
    import json, math, sys, time
    import rclpy
    from eyehand_msgs.msg import FoveationResult
    from sensor_msgs.msg import Image, JointState
    from eyehand_common.interfaces import TOPICS
    rclpy.init()
    node = rclpy.create_node('grasp_node_talker')
    results = []
    t = TOPICS['/grasp/result']
    node.create_subscription(t.type, t.name, results.append, t.qos)
    t = TOPICS['/foveation/result']
    fov = node.create_publisher(t.type, t.name, t.qos)
    t = TOPICS['/joint_states']
    joints = node.create_publisher(t.type, t.name, t.qos)
    t = TOPICS['/stereo/left/image_raw']
    left = node.create_publisher(t.type, t.name, t.qos)
    end = time.monotonic() + 40
    while (fov.get_subscription_count() == 0 or joints.get_subscription_count() == 0
           or left.get_subscription_count() == 0
           or node.count_publishers('/grasp/result') == 0) and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    if fov.get_subscription_count() == 0:
        sys.exit('grasp_node did not subscribe /foveation/result')
    names = ['arm_joint_%d' % i for i in range(1, 7)] + ['finger_left_joint', 'finger_right_joint']
    joints.publish(JointState(name=names, position=[0.0] * 8))
    cases = [dict(success=False, goal_colour='red', pan=0.1, tilt=0.5),
             dict(success=True, goal_colour='red', pan=math.nan, tilt=0.5),
             dict(success=True, goal_colour='red', pan=0.1, tilt=0.5)]
    out = []
    for fields in cases:
        before = len(results)
        fov.publish(FoveationResult(**fields))
        if fields['success'] and fields['pan'] == fields['pan']:
            # the attempt waits for a left image: it gets only malformed input, dropped, and no clock
            bad = Image(height=240, width=320, encoding='bgr8', step=960, data=bytes(240 * 960))
            bad.header.stamp.sec = 5
            left.publish(bad)
            joints.publish(JointState(name=names + ['pan_joint', 'tilt_joint'], position=[0.0, 0.0]))
        end = time.monotonic() + 20
        while len(results) == before and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        out.append([[r.success, r.outcome, r.reason] for r in results[before:]])
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()
''')


@pytest.fixture(scope='module')
def tiny_model(tmp_path_factory):
    from eyehand_experiments.grasp_collection import collect_patterns
    from eyehand_experiments.grasp_training import train

    data = collect_patterns(60, seed=3, camera='foveated', progress=False)
    path = tmp_path_factory.mktemp('grasp_process') / 'tiny_model.npz'
    train(data, units=8, components=3, min_variance=1e-4, seed=3, ng_steps_per_sample=5, em_max_iter=20).save(path)
    return path


def test_bad_input_gives_failure_results_and_the_node_keeps_running(tmp_path, tiny_model):
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # ROS_DOMAIN_ID: this session's (conftest)
    log = open(tmp_path / 'grasp_node.log', 'wb')
    node = subprocess.Popen([str(VENV_BIN / 'grasp_node'), '--ros-args', '-p', f'model_path:={tiny_model}',
                             '-p', 'attempt_wall_timeout_s:=3.0'],
                            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        talker = subprocess.run([sys.executable, '-c', TALKER], env=env, capture_output=True, text=True, timeout=90)
        assert talker.returncode == 0, talker.stderr
        failed, nan_gaze, starved = json.loads(talker.stdout.strip().splitlines()[-1])
        assert [r[:2] for r in failed] == [[False, 'foveation_failed']]
        assert [r[:2] for r in nan_gaze] == [[False, 'rejected']] and 'non-finite' in nan_gaze[0][2]
        assert starved == [[False, 'timeout', 'no result within 3 s of wall-clock time']]
        assert node.poll() is None, 'grasp_node exited on bad input'
        node.send_signal(signal.SIGTERM)
        assert node.wait(20) == 0
    finally:
        if node.poll() is None:
            os.killpg(node.pid, signal.SIGKILL)
            node.wait(10)
        log.close()
    text = (tmp_path / 'grasp_node.log').read_text()
    assert '[ERROR]' in text and 'foveation did not succeed' in text and 'Traceback' not in text
    assert "dropped a message on /stereo/left/image_raw: encoding 'bgr8', expected rgb8" in text, text
    assert 'dropped a message on /joint_states: 10 names and 2 position values' in text, text


def test_a_bad_parameter_is_one_line_and_exit_code_2(tmp_path, tiny_model):
    for bad in ('gripper_close_s:=-1.0', 'target_colour:= ', f'bag_path:={tmp_path}', 'attempt_wall_timeout_s:=0.0'):
        done = subprocess.run([str(VENV_BIN / 'grasp_node'), '--ros-args', '-p', f'model_path:={tiny_model}',
                               '-p', bad], capture_output=True,
                              text=True, timeout=60, env=dict(os.environ, PYTHONUNBUFFERED='1'))
        assert done.returncode == 2, (bad, done.stdout, done.stderr)
        errors = [line for line in done.stderr.splitlines() if line.startswith('error: ')]
        assert len(errors) == 1 and bad.split(':=')[0] in errors[0], done.stderr
        assert 'Traceback' not in done.stderr
