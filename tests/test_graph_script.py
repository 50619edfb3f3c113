"""scripts/run_graph.sh (the main job): a full run records a bag that independent readers decode, a node that
dies fails the run, every process it started is gone, bad options are refused."""
import json
import os
import re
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
    done, marker = run_graph(tmp_path, '--trials', '1', '--robot-seed', 'ideal', '--bag-without-images', timeout_s=380,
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
    assert '/stereo/left/image_raw' not in counts and counts.get('/stereo/left/camera_info', 0) >= 1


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


def our_pid(marker, executable):
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{pid}/environ', 'rb') as f:
                ours = marker.encode() in f.read()
            with open(f'/proc/{pid}/cmdline', 'rb') as c:
                argv = c.read().split(b'\0')
        except OSError:
            continue
        if ours and any(a.endswith(b'/' + executable.encode()) for a in argv[:2]):
            return int(pid)
    return None


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_node_killed_mid_run_is_named_with_its_signal_and_the_summary_still_prints(ros, models, tmp_path):
    import signal
    import time

    from eyehand_common.interfaces import TOPICS
    from helpers import spin_until

    fov, grasp = models
    marker = f'EYEHAND_TEST_MARKER={os.getpid()}-{tmp_path.name}'
    env = dict(os.environ, EYEHAND_RUNS_DIR=str(tmp_path / 'runs'), EYEHAND_FOVEATION_MODEL=fov,
               EYEHAND_GRASP_MODEL=grasp)
    env.update([marker.split('=', 1)])
    client = ros.create_node('run_graph_watcher')
    goals = []
    client.create_subscription(TOPICS['/foveation/goal'].type, '/foveation/goal', goals.append,
                               TOPICS['/foveation/goal'].qos)
    script = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'run_graph.sh'), '--trials', '3', '--robot-seed', 'ideal', '--no-bag'],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the second trial's goal: one trial is done, so there is a summary to print
        assert spin_until(client, lambda: len(goals) >= 2, timeout_s=300), 'no second goal'
        time.sleep(0.5)
        pid = our_pid(marker, 'grasp_node')
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        out, err = script.communicate(timeout=60)
    finally:
        if script.poll() is None:
            script.kill()
            script.communicate()
        client.destroy_node()
    assert script.returncode == 1, err
    assert 'run_graph: grasp_node died (killed by signal 9 (SIGKILL)); its log, ' in err, err
    assert 'grasp_node.log, ends with:' in err and 'failed: a node died' in err
    # the driver's table and summary of the trials done before the kill (the watcher may have
    # matched the goal topic late and seen the second goal only as the third)
    done = re.search(r'eval_combined: stopped after (\d) of 3 trials', err)
    assert done and 1 <= int(done.group(1)) <= 2, err
    assert 'fixated' in out and f'{done.group(1)} trials, seed 0' in out, out
    assert our_processes(marker) == []
