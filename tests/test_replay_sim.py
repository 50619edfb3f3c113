"""Offline replay of a simulator episode: sim_node, foveation_node and grasp_node run as rclpy processes
(one combined-experiment trial, goal red, the controller nodes on sim time), the two controller nodes record their own
inputs and outputs (``bag_path``), and each bag is replayed into the same core without the simulator."""
import os
import time

import numpy as np
import pytest

from conftest import VENV_BIN
from eyehand_common.bag import read_bag
from eyehand_common.interfaces import (
    ARM_TRAJECTORY, FOVEATION_RESULT, GRASP_PLAN, GRASP_RESULT, GRIPPER_COMMANDS, PAN_TILT_COMMANDS,
)
from eyehand_common.replay import compare_messages, main as replay_main, replay
from eyehand_foveation.controller import FoveationController
from eyehand_foveation.node import replay_step as foveation_step
from eyehand_experiments.graph_processes import NODES, GraphProcesses
from helpers import drive_graph
from eyehand_grasp.grasp_node import replay_step as grasp_step
from test_foveation_node import model_path  # noqa: F401  (the small foveation controller, trained in seconds)

pytestmark = [pytest.mark.slow, pytest.mark.processes, pytest.mark.timeout(120)]

CENTRE_REGION = 0.0025
# a poor eye-arm model, but one that recalls postures inside the joint limits: enough for a plan,
# a trajectory, a grip and a lift to replay (about 10 s to collect)
GRASP_PATTERNS = 300
GRASP_UNITS = 20


@pytest.fixture(scope='module')
def grasp_data():
    from eyehand_experiments.grasp_collection import collect_patterns
    return collect_patterns(GRASP_PATTERNS, seed=7, camera='foveated', progress=False)


def _grasp_model(data, path, seed):
    from eyehand_experiments.grasp_training import train
    return str(train(data, units=GRASP_UNITS, components=3, min_variance=1e-4, seed=seed, ng_steps_per_sample=10,
                     em_max_iter=50).save(path))


def _wait_for_log(graph, name, text, timeout_s):
    log = graph.log_dir / f'{name}.log'
    end = time.monotonic() + timeout_s
    while text not in log.read_text(errors='replace'):
        graph.check()
        assert time.monotonic() < end, f'{name} did not log {text!r} within {timeout_s} s'
        time.sleep(0.1)


@pytest.fixture(scope='module')
def episode(model_path, grasp_data, tmp_path_factory):  # noqa: F811
    """One trial on the real graph with both controller nodes recording; the bags and the models."""
    folder = tmp_path_factory.mktemp('replay_sim')
    grasp_path = _grasp_model(grasp_data, folder / 'eye_arm_model.npz', seed=7)
    bags = {'foveation_node': folder / 'foveation_bag', 'grasp_node': folder / 'grasp_bag'}
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # ROS_DOMAIN_ID: this session's (conftest)
    graph = GraphProcesses(folder / 'logs', model_path, grasp_path, centre_region=CENTRE_REGION, env=env, robot_seed='ideal',
                           extra_args={name: ['-p', f'bag_path:={bag}'] for name, bag in bags.items()})

    def nodes_ready():
        # the trial's goal goes out as soon as the goal topic is matched: the grasp node must be listening by then
        _wait_for_log(graph, 'grasp_node', 'grasp node ready', 40)
        _wait_for_log(graph, 'foveation_node', 'recording inputs and outputs', 40)

    code, out, codes = drive_graph(
        graph, [str(VENV_BIN / 'eval_combined'), '--trials', '1', '--seed', '0', '--timeout-s', '40',
                '--graph-timeout-s', '40', '--hold-s', '0.2', '--no-progress'],
        env, 90, NODES, folder / 'logs', when_started=nodes_ready)
    assert code == 0, out
    # a clean SIGTERM exit closes the bags (index and metadata written)
    assert codes == {name: 0 for name in NODES}, codes
    return {'bags': bags, 'foveation_model': model_path, 'grasp_model': grasp_path, 'folder': folder}


def _messages(bag, topic):
    return [m.msg for m in read_bag(bag, topics={topic})]


def test_recorded_episode_replays_identically_without_the_simulator(episode):
    fov_bag, grasp_bag = episode['bags']['foveation_node'], episode['bags']['grasp_node']

    report = replay(fov_bag, [foveation_step(episode['foveation_model'], centre_region=CENTRE_REGION)])
    assert report.ok, report.summary()
    assert not report.missing_inputs, report.summary()
    result, = [m for _, m in report.recorded[FOVEATION_RESULT]]
    assert result.success and result.goal_colour == 'red', result
    commands = report.recorded[PAN_TILT_COMMANDS]
    assert 1 <= len(commands) == result.saccade_count == len(report.replayed[PAN_TILT_COMMANDS])
    assert report.inputs['/stereo/left/image_raw'] > 2 * result.saccade_count

    report = replay(grasp_bag, [grasp_step(episode['grasp_model'])])
    assert report.ok, report.summary()
    assert not report.missing_inputs, report.summary()
    plan, = [m for _, m in report.recorded[GRASP_PLAN]]
    assert np.all(np.isfinite(plan.grasp_posture)) and np.all(np.isfinite(plan.pre_grasp_posture))
    # approach and lift trajectories, one grip command: the whole sequence ran
    assert len(report.recorded[ARM_TRAJECTORY]) == 2 and len(report.recorded[GRIPPER_COMMANDS]) == 1
    grasp_result, = [m for _, m in report.recorded[GRASP_RESULT]]
    assert grasp_result.outcome in ('grasped', 'missed', 'dropped'), grasp_result

    # the result the foveation node published is the one the grasp node received over DDS
    received, = _messages(grasp_bag, FOVEATION_RESULT)
    assert compare_messages(result, received) == []


def test_a_perturbed_model_or_changed_parameter_is_caught(episode, grasp_data):
    fov_bag, grasp_bag = episode['bags']['foveation_node'], episode['bags']['grasp_node']

    model = FoveationController.load(episode['foveation_model'])
    model.mlp_.W2_ = model.mlp_.W2_ * 1.001
    perturbed = str(model.save(episode['folder'] / 'perturbed_foveation.npz'))
    report = replay(fov_bag, [foveation_step(perturbed, centre_region=CENTRE_REGION)])
    assert not report.ok
    assert any(m.topic == PAN_TILT_COMMANDS and m.index == 0 for m in report.mismatches), report.summary()

    report = replay(fov_bag, [foveation_step(episode['foveation_model'], centre_region=0.01)])
    assert not report.ok and any(m.topic == FOVEATION_RESULT for m in report.mismatches), report.summary()

    other = _grasp_model(grasp_data, episode['folder'] / 'other_eye_arm_model.npz', seed=8)
    for step in (grasp_step(other),):
        report = replay(grasp_bag, [step])
        assert not report.ok
        assert any(m.topic == GRASP_PLAN and m.field.startswith('grasp_posture') for m in report.mismatches), \
            report.summary()


def test_eyehand_replay_command_on_the_recorded_bags(episode, capsys):
    fov_bag, grasp_bag = (str(b) for b in episode['bags'].values())
    fov_params = ['--param', f'model_path={episode["foveation_model"]}', '--param', f'centre_region={CENTRE_REGION}']
    assert replay_main([fov_bag, '--step', 'foveation', '--no-progress'] + fov_params) == 0
    assert 'replay matches the recording' in capsys.readouterr().out
    assert replay_main([grasp_bag, '--step', 'grasp', '--param', f'model_path={episode["grasp_model"]}',
                        '--no-progress']) == 0
    assert replay_main([fov_bag, '--step', 'foveation', '--no-progress', '--param',
                        f'model_path={episode["foveation_model"]}', '--param', 'centre_region=0.01']) == 1
    assert 'mismatches' in capsys.readouterr().out
    # a missing model is one clear line, not a failed comparison
    assert replay_main([fov_bag, '--step', 'foveation', '--no-progress', '--param',
                        f'model_path={episode["folder"] / "none.npz"}']) == 2
    assert 'none.npz' in capsys.readouterr().err
