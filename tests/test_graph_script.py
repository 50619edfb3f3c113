"""scripts/run_graph.sh (the main job): a full run records a bag that independent readers decode, a node that
dies fails the run, every process it started is gone, bad options are refused."""
import json
import os
import subprocess

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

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


def run_graph(tmp_path, *args, timeout_s=150, **env):
    marker = f'EYEHAND_TEST_MARKER={os.getpid()}-{tmp_path.name}'
    # the session's ROS_DOMAIN_ID (conftest)
    full_env = dict(os.environ, EYEHAND_RUNS_DIR=str(tmp_path / 'runs'), **env)
    full_env.update([marker.split('=', 1)])
    done = subprocess.run(['bash', str(ROOT / 'scripts' / 'run_graph.sh'), *args], env=full_env,
                          capture_output=True, text=True, timeout=timeout_s)
    return done, marker


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_run_grasps_records_a_bag_and_says_where_everything_went(models, tmp_path):
    fov, grasp = models
    done, marker = run_graph(tmp_path, '--trials', '1', '--bag-without-images', timeout_s=380,
                             EYEHAND_FOVEATION_MODEL=fov, EYEHAND_GRASP_MODEL=grasp)
    assert done.returncode == 0, done.stdout + done.stderr
    assert our_processes(marker) == []
    run_dir, = (tmp_path / 'runs').iterdir()
    summary = json.loads((run_dir / 'combined.json').read_text())
    assert summary['trials'] == 1 and 'error' not in summary
    assert 'fixated 1/1' in done.stdout
    assert f'run_graph: bag {run_dir / "bag"} (mcap' in done.stdout
    assert f'run_graph: results {run_dir / "combined.json"}, node logs in {run_dir}' in done.stdout
    assert 'run_graph: recorded ' in done.stdout and 'rmw_fastrtps_cpp' in done.stderr
    with open(run_dir / 'bag' / 'bag.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        counts = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == '/foveation/result':
                assert msg.goal_colour == 'red'
    # the driver's request and goal, the nodes' answers, the arm's typed status: all in the bag
    for topic in ('/sim/scene_request', '/foveation/goal', '/foveation/result', '/grasp/result',
                  '/arm_controller/joint_trajectory', '/arm_controller/status', '/joint_states', '/clock'):
        assert counts.get(topic, 0) >= 1, (topic, counts)
    assert '/stereo/left/image_raw' not in counts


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
