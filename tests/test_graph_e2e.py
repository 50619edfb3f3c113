"""End to end over real processes: sim_node, foveation_node and grasp_node as rclpy nodes on Fast DDS,
eval_combined driving one trial (goal red -> foveate -> grasp -> lift), with the session's small models."""
import json
import os

import numpy as np
import pytest

from conftest import VENV_BIN
from eyehand_experiments.combined import NODES, GraphProcesses
from helpers import drive_graph

pytestmark = [pytest.mark.slow, pytest.mark.processes, pytest.mark.timeout(300)]


def test_one_trial_fixates_grasps_and_lifts_the_brick_and_every_process_ends(models, tmp_path):
    fov_path, grasp_path = models
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # the session's ROS_DOMAIN_ID (conftest)
    graph = GraphProcesses(tmp_path / 'logs', fov_path, grasp_path, env=env, robot_seed='ideal')
    code, out, codes = drive_graph(
        graph, [str(VENV_BIN / 'eval_combined'), '--trials', '1', '--seed', '0', '--json',
                str(tmp_path / 'combined.json'), '--timeout-s', '60', '--graph-timeout-s', '90', '--no-progress'],
        env, 240, NODES, tmp_path / 'logs')
    assert code == 0, out
    summary = json.loads((tmp_path / 'combined.json').read_text())
    assert summary['trials'] == 1 and summary['seed'] == 0
    record, = summary['records']
    assert record['fixated'] and 0 <= record['saccades'] <= 10 and record['centre_region'] == 0.0025
    assert np.all(np.isfinite(record['grasp_posture'])) and np.all(np.isfinite(record['pre_grasp_posture']))
    # judged on the simulator's ground truth: up by >= 5 cm and still there 1 s later
    assert record['grasped'] and record['outcome'] == 'grasped', {k: v for k, v in record.items() if k != 'objects'}
    assert record['hold_min_lift_m'] >= 0.05 and record['hold_samples'] >= 5
    assert summary['fixated'] == summary['grasped'] == 1
    assert 'trial' in out and 'fixated 1/1' in out
    assert all(p.poll() is not None for p in graph.procs.values())
    # each node shut down cleanly on SIGTERM (the ros2/demos main()), none was killed
    assert codes == {name: 0 for name in NODES}, codes
    for name in NODES:
        assert 'Traceback' not in (tmp_path / 'logs' / f'{name}.log').read_text(), name
