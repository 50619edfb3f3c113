"""End to end over real processes: sim_node, foveation_node and grasp_node on the dds transport,
eval_combined driving one trial (goal red -> foveate -> grasp -> lift), with small models trained here."""
import json
import os

import numpy as np
import pytest

from conftest import VENV_BIN
from eyehand_grasp.combined import NODES, GraphProcesses
from helpers import drive_graph

pytestmark = [pytest.mark.slow, pytest.mark.processes, pytest.mark.timeout(300)]

DOMAIN = str(160 + os.getpid() % 60)
# enough for the eye-arm model to grasp most placements (about 96% graspable on test patterns), small
# enough to collect and fit in about a minute
GRASP_PATTERNS = 1200
GRASP_UNITS = 80


@pytest.fixture(scope='module')
def models(tmp_path_factory):
    """A foveation controller and an eye-arm model small enough to train in the test (tens of seconds)."""
    from eyehand_foveation.collection import collect_geometric, make_geometry
    from eyehand_foveation.controller import FoveationController
    from eyehand_grasp.collection import collect_patterns
    from eyehand_grasp.training import train

    folder = tmp_path_factory.mktemp('graph_models')
    _, sv = make_geometry()
    s = collect_geometric(150000, seed=5, progress=False)
    fov = FoveationController(n_hidden=30, epochs=1000, random_state=0).fit(s['X'], s['Y'], sv)
    fov_path = fov.save(folder / 'foveation_controller.npz')
    data = collect_patterns(GRASP_PATTERNS, seed=5, camera='foveated', progress=False)
    grasp_path = train(data, units=GRASP_UNITS, components=3, seed=5, ng_steps_per_sample=20,
                       em_max_iter=100).save(folder / 'eye_arm_model.npz')
    return str(fov_path), str(grasp_path)



def test_one_trial_fixates_grasps_and_lifts_the_brick_and_every_process_ends(models, tmp_path):
    fov_path, grasp_path = models
    env = dict(os.environ, EYEHAND_TRANSPORT='dds', ROS_DOMAIN_ID=DOMAIN, PYTHONUNBUFFERED='1')
    graph = GraphProcesses(tmp_path / 'logs', fov_path, grasp_path, env=env)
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
    assert record['grasped'] and record['outcome'] == 'grasped', record
    assert record['hold_min_lift_m'] >= 0.05 and record['hold_samples'] >= 5
    assert summary['fixated'] == summary['grasped'] == 1
    assert 'trial' in out and 'fixated 1/1' in out
    assert all(p.poll() is not None for p in graph.procs.values())
    # each node shut down cleanly on SIGTERM (run_node's exit), none was killed
    assert codes == {name: 0 for name in NODES}, codes
