"""grasp_node as an OS process on rclpy: bad input gives failure results, the node keeps running."""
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
    from sensor_msgs.msg import JointState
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
    end = time.monotonic() + 40
    while (fov.get_subscription_count() == 0 or joints.get_subscription_count() == 0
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
        end = time.monotonic() + 20
        while len(results) == before and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        out.append([[r.success, r.outcome, r.reason] for r in results[before:]])
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()
''')


def test_bad_input_gives_failure_results_and_the_node_keeps_running(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # ROS_DOMAIN_ID: this session's (conftest)
    missing = tmp_path / 'no_model.npz'
    log = open(tmp_path / 'grasp_node.log', 'wb')
    node = subprocess.Popen([str(VENV_BIN / 'grasp_node'), '--ros-args', '-p', f'model_path:={missing}'],
                            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        talker = subprocess.run([sys.executable, '-c', TALKER], env=env, capture_output=True, text=True, timeout=90)
        assert talker.returncode == 0, talker.stderr
        failed, nan_gaze, no_model = json.loads(talker.stdout.strip().splitlines()[-1])
        assert [r[:2] for r in failed] == [[False, 'foveation_failed']]
        assert [r[:2] for r in nan_gaze] == [[False, 'rejected']] and 'non-finite' in nan_gaze[0][2]
        assert [r[:2] for r in no_model] == [[False, 'no_model']] and str(missing) in no_model[0][2]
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


def test_a_bad_parameter_is_one_line_and_exit_code_2(tmp_path):
    for bad in ('gripper_close_s:=-1.0', 'target_colour:= ', f'bag_path:={tmp_path}'):
        done = subprocess.run([str(VENV_BIN / 'grasp_node'), '--ros-args', '-p', bad], capture_output=True,
                              text=True, timeout=60, env=dict(os.environ, PYTHONUNBUFFERED='1'))
        assert done.returncode == 2, (bad, done.stdout, done.stderr)
        errors = [line for line in done.stderr.splitlines() if line.startswith('error: ')]
        assert len(errors) == 1 and bad.split(':=')[0] in errors[0], done.stderr
        assert 'Traceback' not in done.stderr
