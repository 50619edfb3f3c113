"""The graph across hosts: sim_node, foveation_node, grasp_node and eval_combined each in its own network
namespace (tests/netns.py), joined by veth pairs to a bridge, on stock Fast DDS discovery (multicast, no peer
lists) with shared memory off, so every message crosses a veth. Three combined trials must each foveate and
reach a grasp, at least one must end grasped (the session's small model lifts about 97% of placements with the
40 mm gripper, and one placement can sit on its edge), and the veth counters must show the camera images
arriving at the foveation and grasp namespaces."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import netns
from conftest import VENV_BIN
from eyehand_experiments.graph_processes import NODES, GraphProcesses
from eyehand_description import config
from helpers import drive_graph

pytestmark = [pytest.mark.slow, pytest.mark.processes, pytest.mark.timeout(420)]

HOSTS = NODES + ('driver',)
IMAGE_BYTES = config.IMAGE_SIZE[0] * config.IMAGE_SIZE[1] * 3    # one rgb8 camera image's data
# a trial (foveation, approach, grasp, lift, 1 s hold) spans several seconds of sim time at 10 images/s per eye;
# 2 s of it is a safe floor: the foveation node subscribes both eyes, the grasp node the left one
MIN_IMAGES = {'foveation_node': 2 * 10 * 2, 'grasp_node': 10 * 2}


TALKER = """
import sys, time, rclpy
from sensor_msgs.msg import Image
from rclpy.qos import QoSProfile
rclpy.init()
node = rclpy.create_node(sys.argv[1])
qos = QoSProfile(depth=10)
if sys.argv[1] == 'talker':
    pub = node.create_publisher(Image, '/netns_probe', qos)
    msg = Image(height=240, width=320, encoding='rgb8', step=960, data=bytes(230400))
    while True:
        if pub.get_subscription_count():
            pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.05)
else:
    got = []
    node.create_subscription(Image, '/netns_probe', got.append, qos)
    end = time.monotonic() + 30
    while len(got) < 20 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(len(got))
"""


def _net(tag, hosts):
    try:
        return netns.Subnet(tag, hosts)
    except netns.NetnsError as exc:
        pytest.fail(str(exc), pytrace=False)


def _namespaces():
    return {line.split()[0] for line in netns.ip('netns', 'list').splitlines() if line.split()}


def test_two_namespaces_talk_over_the_veths_with_stock_discovery_and_leave_nothing_behind():
    net = _net('probe', ('a', 'b'))
    made = set(net.namespaces.values()) | {net.hub}
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS='UDPv4', ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    talker = None
    try:
        assert made <= _namespaces()
        before = net.counters('b')
        talker = subprocess.Popen(net.prefix('a') + [sys.executable, '-c', TALKER, 'talker'], env=env)
        listener = subprocess.run(net.prefix('b') + [sys.executable, '-c', TALKER, 'listener'], env=env,
                                  capture_output=True, text=True, timeout=60)
        assert listener.stdout.strip() == '20', listener.stdout + listener.stderr
        grown = net.counters('b')['rx_bytes'] - before['rx_bytes']
        assert grown >= 20 * 230400, grown
    finally:
        if talker is not None:
            talker.kill()
            talker.wait(10)
        assert net.close() == []
    assert not made & _namespaces()


@pytest.fixture
def subnet():
    net = _net('graph', HOSTS)
    try:
        yield net
    finally:
        left = net.close()
        assert not left, f'network namespaces left behind: {left}'


def test_graph_over_network_namespaces_grasps_and_the_images_cross_the_veths(models, subnet, tmp_path):
    fov_path, grasp_path = models
    # every process on its own "host": UDP only (the namespaces share /dev/shm, so shared memory would
    # bypass the veths), discovery beyond localhost, no peer lists
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS='UDPv4', ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
               PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    log_dir = tmp_path / 'logs'
    graph = GraphProcesses(log_dir, fov_path, grasp_path, env=env, robot_seed='ideal',
                           command_prefix={name: subnet.prefix(name) for name in NODES})
    before = {h: subnet.counters(h) for h in HOSTS}
    code, out, codes = drive_graph(
        graph, subnet.prefix('driver') + [
            str(VENV_BIN / 'eval_combined'), '--trials', '3', '--seed', '0', '--json', str(tmp_path / 'combined.json'),
            '--timeout-s', '90', '--graph-timeout-s', '90', '--no-progress'],
        env, 300, NODES, log_dir)
    after = {h: subnet.counters(h) for h in HOSTS}
    grown = {h: {k: after[h][k] - before[h][k] for k in after[h]} for h in HOSTS}
    print('veth counters grown by:', json.dumps(grown))
    assert code == 0, out
    summary = json.loads((tmp_path / 'combined.json').read_text())
    records = summary['records']
    assert len(records) == 3 and 'error' not in summary, json.dumps(summary)
    for record in records:
        assert record['fixated'] and np.all(np.isfinite(record['grasp_posture'])), json.dumps(record)
        assert record['outcome'] in ('grasped', 'not_lifted', 'missed', 'dropped'), json.dumps(record)
    grasped = [r for r in records if r['outcome'] == 'grasped']
    assert grasped and all(r['grasped'] for r in grasped), json.dumps(records)
    assert summary['grasped'] == len(grasped)
    # the images really went over the wire: the sim's veth sent them, the consumers' veths received them
    for name, images in MIN_IMAGES.items():
        assert grown[name]['rx_bytes'] >= images * IMAGE_BYTES, (name, grown[name])
    assert grown['sim_node']['tx_bytes'] >= sum(MIN_IMAGES.values()) * IMAGE_BYTES, grown['sim_node']
    # the driver exchanged its scene requests, goals and results over its veth too
    assert grown['driver']['rx_packets'] > 0 and grown['driver']['tx_packets'] > 0, grown['driver']
    assert codes == {name: 0 for name in NODES}, codes
