"""Sweeps over robots (issue 22 item 4): --robot-seed ranges, here and on a dask.distributed cluster."""
import argparse
import json

import pytest

from eyehand_experiments import sweep


def test_robot_seed_ranges_and_lists():
    assert sweep.robot_seeds_arg('3') == ['3']
    assert sweep.robot_seeds_arg('100-103') == ['100', '101', '102', '103']
    assert sweep.robot_seeds_arg('1,4-5,1,ideal') == ['1', '4', '5', 'ideal']
    for bad in ('5-3', 'x', '-1', ''):
        with pytest.raises(argparse.ArgumentTypeError):
            sweep.robot_seeds_arg(bad)


def _square(robot):
    import os
    return {'robot': robot, 'value': int(robot) ** 2, 'pid': os.getpid()}


def test_a_sweep_runs_on_a_local_cluster_of_two_workers_as_it_runs_here():
    distributed = pytest.importorskip('distributed')
    robots = ['2', '3', '4', '5']
    here = sweep.run(_square, robots)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        there = sweep.run(_square, robots, scheduler=c.scheduler_address)
    assert [r['value'] for r in there] == [r['value'] for r in here] == [4, 9, 16, 25]
    assert len({r['pid'] for r in there}) == 2                       # both workers took tasks
    assert not {r['pid'] for r in there} & {r['pid'] for r in here}  # none ran here


def test_eval_foveation_sweeps_two_robots_on_a_local_cluster_into_one_json(tmp_path, monkeypatch):
    """The command end to end: two robots' controllers (small, trained here), rendered trials on the cluster's
    workers, one merged JSON that eyehand_results reads run by run."""
    distributed = pytest.importorskip('distributed')
    from eyehand_experiments.foveation_evaluation import main
    from eyehand_experiments.foveation_training import main as train
    from eyehand_experiments.results import find_inputs
    monkeypatch.setenv('EYEHAND_DATA_DIR', str(tmp_path / 'data'))
    for robot in ('2', '3'):
        assert train(['--robot-seed', robot, '--movements', '40000', '--epochs', '300', '--no-progress']) == 0
    out = tmp_path / 'sweep.json'
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        assert main(['--robot-seed', '2-3', '--trials', '3', '--objects', '6', '--region', '0.01', '--json',
                     str(out), '--no-progress', '--scheduler', c.scheduler_address]) == 0
    data = json.loads(out.read_text())
    assert data['sweep']['robot_seeds'] == ['2', '3'] and data['sweep']['scheduler'].startswith('tcp://')
    assert [r['robot_seed'] for r in data['runs']] == ['2', '3'] and all(r['trials'] == 3 for r in data['runs'])
    found, _ = find_inputs([out])
    assert [k for _, k, _ in found] == ['foveation', 'foveation']
