"""End to end over real processes: sim_node, foveation_node and grasp_node as rclpy nodes on Fast DDS,
eval_combined driving three trials (goal red -> foveate -> grasp -> lift), with the session's small models."""
import json
import os

import numpy as np
import pytest

from conftest import VENV_BIN
from eyehand_experiments.graph_processes import NODES, GraphProcesses
from helpers import drive_graph

pytestmark = [pytest.mark.slow, pytest.mark.processes, pytest.mark.timeout(600)]   # may build the session's models


def test_trials_fixate_grasp_and_lift_the_brick_and_every_process_ends(models, tmp_path):
    """Three trials: the session's small eye-arm model lifts about 97% of test placements with the 40 mm gripper
    (conftest), so two of three must be grasped; every trial must be fixated and judged."""
    fov_path, grasp_path = models
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # the session's ROS_DOMAIN_ID (conftest)
    graph = GraphProcesses(tmp_path / 'logs', fov_path, grasp_path, env=env, robot_seed='ideal')
    code, out, codes = drive_graph(
        graph, [str(VENV_BIN / 'eval_combined'), '--trials', '3', '--seed', '0', '--json',
                str(tmp_path / 'combined.json'), '--timeout-s', '60', '--graph-timeout-s', '90', '--no-progress'],
        env, 240, NODES, tmp_path / 'logs')
    assert code == 0, out
    summary = json.loads((tmp_path / 'combined.json').read_text())
    assert summary['trials'] == 3 and summary['seed'] == 0
    for record in summary['records']:
        assert record['fixated'] and 0 <= record['saccades'] <= 10 and record['centre_region'] == 0.0025
        assert np.all(np.isfinite(record['grasp_posture'])) and np.all(np.isfinite(record['pre_grasp_posture']))
        assert record['recalls'] >= 1 and record['refusals'] == 0 and record['contacts'] >= 0
    # judged on the simulator's ground truth: up by >= 5 cm and still there 1 s later
    grasped = [r for r in summary['records'] if r['grasped']]
    assert len(grasped) >= 2, [{k: v for k, v in r.items() if k != 'objects'} for r in summary['records']]
    for record in grasped:
        assert record['outcome'] == 'grasped' and record['hold_min_lift_m'] >= 0.05 and record['hold_samples'] >= 5
    assert summary['fixated'] == 3 and summary['grasped'] == len(grasped)
    assert summary['recalls'] == sum(r['recalls'] for r in summary['records'])
    assert 'trial' in out and 'fixated 3/3' in out
    assert all(p.poll() is not None for p in graph.procs.values())
    # each node shut down cleanly on SIGTERM (the ros2/demos main()), none was killed
    assert codes == {name: 0 for name in NODES}, codes
    for name in NODES:
        assert 'Traceback' not in (tmp_path / 'logs' / f'{name}.log').read_text(), name
