"""scripts/run_graph.sh: a node that dies fails the run, every process it started is gone, bad options are refused."""
import os
import subprocess

import pytest

from conftest import ROOT

pytestmark = [pytest.mark.processes, pytest.mark.timeout(180)]

NODES = ('sim_node', 'foveation_node', 'grasp_node', 'eyehand_record', 'eval_combined')


def our_processes(marker):
    """Processes whose environment carries ``marker`` (those this test started, however deep)."""
    found = []
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{pid}/environ', 'rb') as f:
                if marker.encode() in f.read():
                    with open(f'/proc/{pid}/cmdline', 'rb') as c:
                        found.append(c.read().replace(b'\0', b' ').decode(errors='replace'))
        except OSError:
            continue
    return found


def run_graph(tmp_path, *args, **env):
    marker = f'EYEHAND_TEST_MARKER={os.getpid()}-{tmp_path.name}'
    full_env = dict(os.environ, EYEHAND_RUNS_DIR=str(tmp_path / 'runs'), ROS_DOMAIN_ID=str(200 + os.getpid() % 30),
                    EYEHAND_TRANSPORT='dds', **env)
    full_env.update([marker.split('=', 1)])
    done = subprocess.run(['bash', str(ROOT / 'scripts' / 'run_graph.sh'), *args], env=full_env,
                          capture_output=True, text=True, timeout=150)
    return done, marker


def test_a_node_that_dies_fails_the_run_and_nothing_is_left_running(tmp_path):
    # models that exist (so nothing is trained); sim_node refuses its parameter and exits
    fov, grasp = tmp_path / 'fov.npz', tmp_path / 'grasp.npz'
    fov.write_bytes(b'not a model')
    grasp.write_bytes(b'not a model')
    done, marker = run_graph(tmp_path, '--trials', '1', EYEHAND_FOVEATION_MODEL=str(fov),
                             EYEHAND_GRASP_MODEL=str(grasp), EYEHAND_PHYSICS_RATE_HZ='-1')
    assert done.returncode == 1, done.stderr
    assert 'sim_node died' in done.stderr and 'physics_rate_hz' in done.stderr
    assert 'failed: a node died' in done.stderr
    assert our_processes(marker) == []
    run_dir, = (tmp_path / 'runs').iterdir()
    assert {p.name for p in run_dir.iterdir()} >= {f'{n}.log' for n in NODES[:4]}


@pytest.mark.parametrize('args', [('--trials', '0'), ('--trials', 'many'), ('--colour', 'red')])
def test_bad_options_are_refused(tmp_path, args):
    done, marker = run_graph(tmp_path, *args)
    assert done.returncode == 2 and 'run_graph:' in done.stderr
    assert not (tmp_path / 'runs').exists()
