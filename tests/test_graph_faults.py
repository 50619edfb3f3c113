"""Faults in the graph (issue 12, item 4), over real processes: a node killed with -9 in the middle of a trial
and started again costs that trial (outcome 'node_lost' with the reason) and the driver goes on once the graph
is back; the bag recorder keeps recording through it and closes a valid bag; a recorder killed with -9 leaves
an MCAP file that the independent stream reader reads up to its last closed chunk."""
import json
import os
import re
import signal
import subprocess
import time

import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory

from conftest import VENV_BIN
from eyehand_experiments.graph_processes import NODES, GraphProcesses
from helpers import wait_for

pytestmark = [pytest.mark.processes]

RECORDED = ('/clock', '/joint_states', '/foveation/goal', '/foveation/result', '/grasp/result',
            '/sim/scene_request', '/sim/scene_state', '/arm_controller/joint_trajectory')


def stream_messages(path):
    """(topic, decoded message) of an MCAP file read as a stream (no summary, no index), up to where it ends."""
    found = []
    with open(path, 'rb') as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
                found.append((channel.topic, msg))
        except Exception:   # the torn last record of a killed writer
            pass
    return found


def start(command, log_path, env):
    with open(log_path, 'wb') as log:
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def stop(proc, signum=signal.SIGTERM, timeout_s=30):
    if proc.poll() is None:
        os.killpg(proc.pid, signum)
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.wait(10)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_nodes_killed_mid_trial_lose_that_trial_only_and_the_recorder_keeps_a_valid_bag(models, tmp_path):
    fov_path, grasp_path = models
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # the session's ROS_DOMAIN_ID (conftest)
    logs = tmp_path / 'logs'
    graph = GraphProcesses(logs, fov_path, grasp_path, env=env, robot_seed='ideal')
    recorder = driver = None
    # the trial under way from foveation_node's own log (a goal arrived; foveated): grasp_node dies in the
    # middle of trial 0's grasp, sim_node as trial 2's goal arrives; trials 1 and 3 must grasp
    kills = {0: ('grasp_node', 'foveated after'), 2: ('sim_node', '')}
    killed = []

    def due():
        log = logs / 'foveation_node.log'
        parts = log.read_text(errors='replace').split('goal: foveate') if log.exists() else ['']
        trial, since_goal = len(parts) - 2, parts[-1]
        if trial in kills and trial not in killed and kills[trial][1] in since_goal:
            return trial
        return None

    try:
        graph.start()
        recorder = start([str(VENV_BIN / 'eyehand_record'), '--output', str(tmp_path / 'bag'), '--use-sim-time',
                          '--no-progress', '--topics', *RECORDED], logs / 'eyehand_record.log', env)
        driver = start([str(VENV_BIN / 'eval_combined'), '--trials', '4', '--seed', '0', '--recorded', '--json',
                        str(tmp_path / 'combined.json'), '--timeout-s', '60', '--graph-timeout-s', '120',
                        '--no-progress'], logs / 'eval_combined.log', env)
        deadline = time.monotonic() + 800
        while driver.poll() is None and time.monotonic() < deadline:
            wait_for(lambda: due() is not None, timeout_s=1.0, interval_s=0.02)
            trial = due()
            if trial is not None:
                print(f'fault injector: trial {trial}: kill -9 and restart {kills[trial][0]}')
                graph.restart(kills[trial][0])
                killed.append(trial)
            assert recorder.poll() is None, 'the recorder ended while nodes died'
        assert driver.poll() is not None, 'the driver did not finish'
        graph.check()
        assert stop(recorder) == 0
    finally:
        for proc in (driver, recorder):
            if proc is not None:
                stop(proc, signal.SIGKILL)
        graph.stop()
        for name in NODES + ('eyehand_record', 'eval_combined'):
            path = logs / f'{name}.log'
            if path.exists():
                print(f'--- {name}.log ---\n' + path.read_text(errors='replace')[-3000:])
    assert killed == [0, 2]
    assert driver.returncode == 0
    summary = json.loads((tmp_path / 'combined.json').read_text())
    assert summary['trials'] == 4 and 'error' not in summary
    outcomes = [r['outcome'] for r in summary['records']]
    assert outcomes[0] == 'node_lost' and outcomes[2] == 'node_lost', outcomes
    first, third = summary['records'][0], summary['records'][2]
    assert first['reason'] in ('grasp_node restarted (a new grasp_node joined the graph)',
                               'grasp_node left the graph'), first['reason']
    assert first['fixated'] and not first['grasped']
    # whichever it sees first: the new sim_node's endpoints, its clock starting over, or a result stamped by it
    assert third['reason'] == 'sim_node restarted (a new sim_node joined the graph)' or re.fullmatch(
        r'sim_node restarted \(sim clock jumped back from \d+\.\d s to \d+\.\d s'
        r'(, the stamp of the (foveation|grasp) result)?\)', third['reason']), third['reason']
    # the trials between are not lost: judged as any trial is (the session's small model lifts about 97% of
    # placements with the 40 mm gripper, so one of them may be a miss)
    assert outcomes[1] != 'node_lost' and outcomes[3] != 'node_lost', outcomes
    assert summary['records'][1]['grasped'] or summary['records'][3]['grasped'], outcomes
    assert summary['outcomes']['node_lost'] == 2
    # the recorder closed a complete bag: the indexed reader reads it through its summary
    with open(tmp_path / 'bag' / 'bag.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        counts = reader.get_summary().statistics.channel_message_counts
        topics = {c.id: c.topic for c in reader.get_summary().channels.values()}
        by_topic = {topics[i]: n for i, n in counts.items()}
        results = [m.outcome for _, c, _, m in reader.iter_decoded_messages(topics=['/grasp/result'])]
    assert by_topic['/foveation/goal'] == 4 and by_topic['/sim/scene_request'] >= 4, by_topic
    assert results.count('grasped') >= 1 and len(results) >= 2, results


@pytest.mark.timeout(120)
def test_a_recorder_killed_with_sigkill_leaves_a_bag_readable_up_to_its_last_closed_chunk(ros, tmp_path):
    from std_msgs.msg import String

    env = dict(os.environ, PYTHONUNBUFFERED='1')
    node = ros.create_node('chatter')
    pub = node.create_publisher(String, '/chatter', 10)   # a topic outside the contract, given with its type
    recorder = start([str(VENV_BIN / 'eyehand_record'), '--output', str(tmp_path / 'bag'), '--no-progress',
                      '--topics', '/chatter:std_msgs/msg/String'], tmp_path / 'record.log', env)
    try:
        assert wait_for(lambda: pub.get_subscription_count() >= 1, 20), 'the recorder did not subscribe'
        time.sleep(1.0)   # discovery settles on the recorder's side too
        sent = 0
        end = time.monotonic() + 5.0   # two and a half chunk periods (CHUNK_S = 2 s)
        while time.monotonic() < end:
            pub.publish(String(data=f'message {sent}'))
            sent += 1
            time.sleep(0.01)
        mcap_file = tmp_path / 'bag' / 'bag.mcap'
        # what was sent more than one chunk period ago is in the file before the kill
        assert wait_for(lambda: len(stream_messages(mcap_file)) > 0, 5)
        assert stop(recorder, signal.SIGKILL) == -signal.SIGKILL
    finally:
        stop(recorder, signal.SIGKILL)
        node.destroy_node()
    got = [m.data for t, m in stream_messages(tmp_path / 'bag' / 'bag.mcap')]
    assert not (tmp_path / 'bag' / 'metadata.yaml').exists()   # it was not closed
    # every message of the closed chunks, in order, none torn; lost at most the last CHUNK_S = 2 s
    assert got == [f'message {i}' for i in range(len(got))]
    print(f'recorder killed with -9: {len(got)} of {sent} messages readable')
    assert len(got) >= sent * 0.4, (len(got), sent)
