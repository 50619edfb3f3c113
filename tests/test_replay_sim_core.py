"""FoveationStep, the foveation node's core step, on synthetic messages: its clock is the input stamps."""
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from eyehand_common.interfaces import (
    FOVEATION_GAZE as GAZE, FOVEATION_GOAL as GOAL, FOVEATION_RESULT as RESULT, JOINT_STATES, PAN_TILT_COMMANDS,
    time_msg,
)
from eyehand_common.replay import ReplayError, compare_streams, run_step
from eyehand_foveation.node import FoveationStep, replay_step
from test_foveation_node import model_path  # noqa: F401  (the small foveation controller, trained in seconds)


def joint_state(t, pan, tilt, velocity=0.0):
    return JointState(header=Header(stamp=time_msg(t)), name=['pan_joint', 'tilt_joint'], position=[pan, tilt],
                      velocity=[velocity, velocity])


def moving_head_run(step, t_ns_offset=0):
    """A goal, then 12 s of joint states (50 Hz) of a head that never comes to rest."""
    inputs = [(GOAL, String(data='red'), 0)]
    inputs += [(JOINT_STATES, joint_state(100.0 + 0.02 * k, 0.1 + 0.001 * k, -0.5, velocity=0.05), k)
               for k in range(600)]
    out = {}
    for topic, msg, t_ns in inputs:
        for out_topic, out_msg in run_step(step, topic, msg, t_ns + t_ns_offset):
            out.setdefault(out_topic, []).append(out_msg)
    return out


def test_settle_timeout_runs_on_the_stamps_and_not_the_receive_time(model_path):  # noqa: F811
    out = moving_head_run(FoveationStep(model_path, settle_timeout_s=10.0))
    result, = out[RESULT]
    assert not result.success and result.goal_colour == 'red' and result.saccade_count == 0
    # the first joint state after the goal starts the wait; the first one more than 10 s later ends it
    stamp = result.header.stamp.sec + 1e-9 * result.header.stamp.nanosec
    assert stamp == pytest.approx(110.02, abs=1e-6)
    assert len(out[GAZE]) == 600 and PAN_TILT_COMMANDS not in out
    # receive times a day later change nothing
    again = moving_head_run(FoveationStep(model_path, settle_timeout_s=10.0), t_ns_offset=86400 * 10**9)
    assert compare_streams(out, again) == []
    assert RESULT not in moving_head_run(FoveationStep(model_path, settle_timeout_s=20.0))


def test_replay_step_loads_the_controller_or_names_the_file(model_path, tmp_path):  # noqa: F811
    step = replay_step(model_path, centre_region=0.01, goal_topic='/my/goal')
    assert step.loop is not None and step.loop.region == 0.01
    assert step.inputs[-1] == '/my/goal' and step.types['/my/goal'] is String
    with pytest.raises(ReplayError, match='missing.npz'):
        replay_step(tmp_path / 'missing.npz')


def test_node_refuses_to_overwrite_a_bag(ros, model_path, tmp_path):  # noqa: F811
    from eyehand_common.node import ParameterError
    from eyehand_foveation.node import FoveationNode

    (tmp_path / 'bag').mkdir()
    with pytest.raises(ParameterError, match='bag_path: .*exists already'):
        FoveationNode(cli_args=['--ros-args', '-p', f'model_path:={model_path}', '-p',
                                f'bag_path:={tmp_path / "bag"}'])
