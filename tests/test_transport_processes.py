"""Two OS processes over loopback on the dds adapter, with eyehand's default Cyclone configuration."""
import json
import os
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET

import pytest

from eyehand_common.transport import _cyclone

pytestmark = pytest.mark.processes

COUNT = 40

COMMON = '''
import hashlib, json, sys, time
import numpy as np
from eyehand_common.transport import create_node, COMMAND
from eyehand_common.images import to_image_msg, from_image_msg

def image(i):
    return np.random.default_rng(i).integers(0, 256, (240, 320, 3), dtype=np.uint8)
'''

PUBLISHER = COMMON + '''
node = create_node('image_talker')
pub = node.create_publisher('sensor_msgs/msg/Image', '/proc_test/image', COMMAND)
end = time.monotonic() + 20
while pub.get_subscription_count() == 0 and time.monotonic() < end:
    time.sleep(0.01)
if pub.get_subscription_count() == 0:
    sys.exit('no subscriber matched')
sums = []
for i in range(COUNT):
    img = image(i)
    sums.append(hashlib.sha256(img.tobytes()).hexdigest())
    pub.publish(to_image_msg(node, img, frame_id=str(i)))
    time.sleep(0.02)
print(json.dumps(sums))
time.sleep(1.0)  # stay until the last samples are acknowledged
node.destroy()
'''

SUBSCRIBER = COMMON + '''
node = create_node('image_listener')
got = []
def on_image(msg):
    img = from_image_msg(msg)
    got.append([int(msg.header.frame_id), msg.encoding, list(img.shape), hashlib.sha256(img.tobytes()).hexdigest()])
node.create_subscription('sensor_msgs/msg/Image', '/proc_test/image', on_image, COMMAND)
print('ready', flush=True)
end = time.monotonic() + 25
while len(got) < COUNT and time.monotonic() < end:
    node.spin_once(0.05)
print(json.dumps(got))
node.destroy()
'''


def child_env(domain):
    env = dict(os.environ, EYEHAND_TRANSPORT='dds', ROS_DOMAIN_ID=str(domain))
    env.pop('CYCLONEDDS_URI', None)
    env.pop('EYEHAND_DDS_LOCAL', None)
    return env


def test_images_cross_processes_intact_and_in_order():
    env = child_env(150 + os.getpid() % 60)
    procs = []
    try:
        sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER.replace('COUNT', str(COUNT))], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(sub)
        assert sub.stdout.readline().strip() == 'ready', sub.stderr.read()
        pub = subprocess.Popen([sys.executable, '-c', PUBLISHER.replace('COUNT', str(COUNT))], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(pub)
        pub_out, pub_err = pub.communicate(timeout=40)
        sub_out, sub_err = sub.communicate(timeout=40)
        assert pub.returncode == 0, pub_err
        assert sub.returncode == 0, sub_err
        sent = json.loads(pub_out.strip().splitlines()[-1])
        received = json.loads(sub_out.strip().splitlines()[-1])
        assert [r[0] for r in received] == list(range(COUNT)), 'lost or reordered images'
        assert all(r[1] == 'rgb8' and r[2] == [240, 320, 3] for r in received)
        assert [r[3] for r in received] == sent, 'image bytes changed in transit'
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)


def test_local_configuration_is_loopback_unicast():
    root = ET.parse(_cyclone.LOCAL_CONFIG).getroot()
    ns = {'c': 'https://cdds.io/config'}
    domain = root.find('c:Domain', ns)
    assert domain.find('c:General/c:Interfaces/c:NetworkInterface', ns).get('name') == 'lo'
    assert domain.find('c:General/c:AllowMulticast', ns).text == 'false'
    assert domain.find('c:Discovery/c:ParticipantIndex', ns).text == 'auto'
    assert domain.find('c:Discovery/c:Peers/c:Peer', ns).get('address') == '127.0.0.1'


def test_users_cyclonedds_uri_wins_and_local_config_can_be_disabled():
    env = {}
    assert _cyclone.apply_local_config(env) == _cyclone.LOCAL_CONFIG.as_uri()
    assert env['CYCLONEDDS_URI'] == _cyclone.LOCAL_CONFIG.as_uri()
    env = {'CYCLONEDDS_URI': 'file:///etc/my_cyclone.xml'}
    assert _cyclone.apply_local_config(env) == 'file:///etc/my_cyclone.xml'
    assert env['CYCLONEDDS_URI'] == 'file:///etc/my_cyclone.xml'
    env = {'EYEHAND_DDS_LOCAL': '0'}
    assert _cyclone.apply_local_config(env) is None
    assert 'CYCLONEDDS_URI' not in env


def test_a_node_process_starts_with_a_users_configuration(tmp_path):
    config = tmp_path / 'user.xml'
    config.write_text(textwrap.dedent('''\
        <CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any"><General>
        <Interfaces><NetworkInterface name="lo"/></Interfaces><AllowMulticast>false</AllowMulticast>
        </General><Discovery><ParticipantIndex>auto</ParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers>
        </Discovery></Domain></CycloneDDS>'''))
    env = dict(child_env(210), CYCLONEDDS_URI=config.as_uri())
    code = ('import os; from eyehand_common.transport import create_node; n = create_node("cfg"); '
            'print(os.environ["CYCLONEDDS_URI"]); n.destroy()')
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == config.as_uri()


ROGUE = '''
import time
from eyehand_common import messages
from eyehand_common.transport import COMMAND, _cyclone
typename = 'sensor_msgs/msg/JointState'
writer = _cyclone.RawWriter('/proc_test/joint_states', typename, COMMAND)
end = time.monotonic() + 20
while writer.matched_count() == 0 and time.monotonic() < end:
    time.sleep(0.01)
good = messages.new_message(typename, name=['pan'], position=[0.25])
data = messages.serialize(good)
writer.write(data.replace(b'pan', b'\\xff\\xfe\\xfd'))
writer.write(data)
time.sleep(1.0)
'''

LISTENER = '''
import sys, time
from eyehand_common.transport import create_node, COMMAND
node = create_node('joint_listener')
got = []
node.create_subscription('sensor_msgs/msg/JointState', '/proc_test/joint_states', got.append, COMMAND)
print('ready', flush=True)
end = time.monotonic() + 20
while not got and time.monotonic() < end:
    node.spin_once(0.05)
print('received', [list(m.name) for m in got], flush=True)
node.destroy()
'''


def test_a_node_process_survives_a_malformed_sample_from_another_process():
    env = child_env(215 + os.getpid() % 15)
    procs = []
    try:
        listener = subprocess.Popen([sys.executable, '-c', LISTENER], env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
        procs.append(listener)
        assert listener.stdout.readline().strip() == 'ready', listener.stderr.read()
        rogue = subprocess.Popen([sys.executable, '-c', ROGUE], env=env, stderr=subprocess.PIPE, text=True)
        procs.append(rogue)
        out, err = listener.communicate(timeout=40)
        assert rogue.wait(timeout=30) == 0, rogue.stderr.read()
        assert listener.returncode == 0, err
        assert out.strip().splitlines()[-1] == "received [['pan']]"
        errors = [line for line in err.splitlines() if '[ERROR]' in line]
        assert len(errors) == 1, err
        assert '[joint_listener]: dropped a sample on /proc_test/joint_states: malformed sensor_msgs/msg/JointState' \
            in errors[0]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
