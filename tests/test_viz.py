"""eyehand_viz seen by an independent Foxglove WebSocket client.

eyehand_viz runs as its own process, on a live sim_node or on a bag made
here; the client is @foxglove/ws-protocol's FoxgloveClient under node
(tests/foxglove_client, installed by scripts/setup.sh with npm ci), which
decodes each payload by the schema its channel advertises (protobuf from the
FileDescriptorSet, or JSON). Nothing on the client side comes from foxglove-sdk.
"""
import json
import math
import os
import queue
import re
import shutil
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

from conftest import ROOT, VENV_BIN

CLIENT = ROOT / 'tests' / 'foxglove_client'
LAYOUT = ROOT / 'viz' / 'eyehand_layout.json'
START_TIMEOUT_S = 20.0


def _need_node():
    if shutil.which('node') is None:
        pytest.skip('node is not installed: the Foxglove client of this test is @foxglove/ws-protocol under node')
    assert (CLIENT / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir(), (
        f'{CLIENT}/node_modules is missing: run scripts/setup.sh (it runs npm ci there when node and npm exist)')


class Process:
    """A child process in its own session with its output collected line by line on a thread."""

    def __init__(self, command, env=None):
        self.proc = subprocess.Popen([str(c) for c in command], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env=env, start_new_session=True)
        self.lines = queue.Queue()
        self.log = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.log.append(line)
            self.lines.put(line)
        self.lines.put(None)

    def wait_line(self, pattern, timeout_s):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            m = re.search(pattern, line)
            if m:
                return m
        raise AssertionError(f'no line matching {pattern!r} within {timeout_s} s; output:\n' + ''.join(self.log[-40:]))

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        return self.proc.returncode


class FoxgloveClient(Process):
    """tests/foxglove_client/client.js: one JSON event per line (advertise, message)."""

    def __init__(self, url, topics):
        super().__init__(['node', CLIENT / 'client.js', url, *topics])
        self.advertised = {}
        self.messages = {}

    def wait_for(self, predicate, timeout_s, what):
        """The first message ``predicate(topic, message)`` accepts, among those kept or arriving."""
        for topic, kept in self.messages.items():
            for message in kept:
                if predicate(topic, message):
                    return message
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            if not line.startswith('{'):
                continue
            event = json.loads(line)
            if event['event'] == 'advertise':
                self.advertised.update({c['topic']: c for c in event['channels']})
            elif event['event'] == 'error':
                raise AssertionError(f'the client could not decode {event["topic"]}: {event["error"]}')
            elif event['event'] == 'message':
                self.messages.setdefault(event['topic'], []).append(event['message'])
                if predicate(event['topic'], event['message']):
                    return event['message']
        raise AssertionError(f'{what}: not received within {timeout_s} s; got '
                             f'{ {t: len(m) for t, m in self.messages.items()} }; client output:\n'
                             + ''.join(self.log[-10:])[-3000:])


def start_viz(*params):
    viz = Process([VENV_BIN / 'eyehand_viz', '--ros-args', '-p', 'port:=0', *params])
    port = int(viz.wait_line(r'on ws://127\.0\.0\.1:(\d+)', START_TIMEOUT_S).group(1))
    return viz, f'ws://127.0.0.1:{port}'


def entity_ids(update):
    return {e['id'] for e in update['entities']}


def test_live_view_of_sim_node_decoded_by_a_foxglove_client():
    _need_node()
    from eyehand_description import config
    from eyehand_foveation.controller import INPUT_SIZE

    sim = Process([VENV_BIN / 'sim_node', '--ros-args', '-p', 'num_objects:=5'])
    viz = client = None
    try:
        viz, url = start_viz()
        topics = ['/stereo/left/image_raw', '/stereo/right/image_raw', '/viz/left/annotations', '/viz/scene',
                  '/viz/tf', '/viz/gaze', '/robot_description']
        client = FoxgloveClient(url, topics)

        image = client.wait_for(lambda t, m: t == '/stereo/left/image_raw', 30.0, 'a left image')
        assert (image['width'], image['height'], image['encoding']) == (320, 240, 'rgb8')
        assert image['step'] == 960 and image['data'] == {'bytes': 320 * 240 * 3}
        assert image['frame_id'] == 'left_camera_optical_frame'

        scene = client.wait_for(lambda t, m: t == '/viz/scene' and 'object/brick' in entity_ids(m), 30.0,
                                'a scene naming the brick')
        ids = entity_ids(scene)
        assert {'table', 'robot/link_6', 'robot/finger_left', 'robot/tilt_link'} <= ids
        assert len([i for i in ids if i.startswith('object/')]) == 6   # the brick and 5 objects
        (brick,) = [e for e in scene['entities'] if e['id'] == 'object/brick']
        size = brick['cubes'][0]['size']
        assert [size['x'], size['y'], size['z']] == pytest.approx(list(config.BRICK_SIZE))
        assert brick['cubes'][0]['pose']['position']['z'] == pytest.approx(config.BRICK_SIZE[2] / 2, abs=5e-3)
        (link6,) = [e for e in scene['entities'] if e['id'] == 'robot/link_6']
        assert link6['frame_id'] == 'link_6' and link6['frame_locked']

        tf = client.wait_for(lambda t, m: t == '/viz/tf' and m['transforms'][0]['timestamp'] is not None, 20.0,
                             'transforms from /joint_states')
        children = {x['child_frame_id']: x for x in tf['transforms']}
        assert {'base_link', 'link_6', 'finger_left', 'pan_link', 'tilt_link', 'left_camera_optical_frame',
                'grasp_frame'} <= set(children)
        assert children['base_link']['translation'] == pytest.approx(dict(zip('xyz', config.ARM_BASE_XYZ)))

        annotations = client.wait_for(lambda t, m: t == '/viz/left/annotations', 20.0, 'left annotations')
        input_region, centre_region = annotations['points'][:2]
        xs = [p['x'] for p in input_region['points']]
        assert max(xs) - min(xs) == pytest.approx(INPUT_SIZE[0])
        xs = [p['x'] for p in centre_region['points']]
        assert max(xs) - min(xs) == pytest.approx(math.sqrt(0.0025 * INPUT_SIZE[0] * INPUT_SIZE[1]))

        gaze = client.wait_for(lambda t, m: t == '/viz/gaze' and m['entities'], 20.0, 'gaze rays')
        assert entity_ids(gaze) == {'gaze/left', 'gaze/right'}
        for ray in gaze['entities']:
            start, end = ray['lines'][0]['points']
            assert start['x'] == pytest.approx(config.HEAD_PIVOT_XYZ[0], abs=0.1)
            assert end['z'] == pytest.approx(config.BRICK_SIZE[2] / 2)   # it reaches the table

        description = client.wait_for(lambda t, m: t == '/robot_description', 10.0, 'the robot description')
        assert '<robot name="eyehand">' in description['data'] and 'arm_joint_6' in description['data']

        # every topic the layout file shows is served, with the schema the panel expects
        layout = LAYOUT.read_text()
        named = set(re.findall(r'"(/[a-z_/]+)(?:\.[a-z]+)?"', layout)) - {'/move_base_simple/goal', '/clicked_point',
                                                                         '/initialpose'}
        assert named and named <= set(client.advertised), named - set(client.advertised)
        assert client.advertised['/stereo/left/image_raw']['schemaName'] == 'foxglove.RawImage'
        assert client.advertised['/viz/scene']['schemaName'] == 'foxglove.SceneUpdate'
        assert client.advertised['/viz/trials']['encoding'] == 'json'
    finally:
        for p in (client, viz, sim):
            if p is not None:
                p.stop()
    assert viz.proc.returncode == 0, ''.join(viz.log[-20:])


def _bag(path):
    """A short bag of what the graph publishes during one trial, made without a graph."""
    from builtin_interfaces.msg import Time
    from eyehand_msgs.msg import FoveationResult, GazeState, GraspPlan, ObjectState, SceneState
    from geometry_msgs.msg import Point, Pose, Quaternion
    from sensor_msgs.msg import CameraInfo, JointState
    from std_msgs.msg import Float64MultiArray, Header, String

    from eyehand_common.bag import BagRecorder
    from eyehand_common.images import to_image_msg
    from eyehand_common.interfaces import TOPICS
    from eyehand_description import config

    def header(t, frame=''):
        return Header(stamp=Time(sec=int(t), nanosec=int(round((t % 1) * 1e9))), frame_id=frame)

    k = [277.0, 0.0, 160.0, 0.0, 277.0, 120.0, 0.0, 0.0, 1.0]
    image = np.zeros((240, 320, 3), np.uint8)
    names = list(config.JOINT_NAMES)
    rec = BagRecorder(path)
    for name in ('/sim/scene_state', '/joint_states', '/stereo/left/camera_info', '/stereo/right/camera_info',
                 '/stereo/left/image_raw', '/stereo/right/image_raw', '/foveation/gaze', '/pan_tilt_controller/commands',
                 '/foveation/result', '/grasp/plan', '/eval/trials'):
        rec.add_topic(name, TOPICS[name].typename, TOPICS[name].qos)
    brick = Pose(position=Point(x=0.05, y=-0.2, z=0.012), orientation=Quaternion(w=1.0))
    rec.write('/sim/scene_state', SceneState(header=header(0.0, 'world'), seed=7, brick_pose=brick, objects=[
        ObjectState(name='brick', colour='red', shape='brick', pose=brick, size=list(config.BRICK_SIZE))]), 0)
    t_ns = 0
    for i in range(20):
        t = 0.05 * i
        t_ns = int(t * 1e9) + 1
        q = [0.0] * len(names)
        q[names.index('pan_joint')], q[names.index('tilt_joint')] = 0.02 * i, 0.5
        rec.write('/joint_states', JointState(header=header(t), name=names, position=q), t_ns)
        for eye in ('left', 'right'):
            rec.write(f'/stereo/{eye}/camera_info', CameraInfo(header=header(t), width=320, height=240, k=k), t_ns)
            rec.write(f'/stereo/{eye}/image_raw', to_image_msg(image, header(t).stamp, f'{eye}_camera_optical_frame'),
                      t_ns)
        rec.write('/foveation/gaze', GazeState(header=header(t), pan=0.02 * i, tilt=0.5, vergence=0.1), t_ns)
        if i in (5, 10):
            rec.write('/pan_tilt_controller/commands', Float64MultiArray(data=[0.1 * i / 5, 0.5]), t_ns)
        if i == 12:
            rec.write('/foveation/result', FoveationResult(
                header=header(t), success=True, saccade_count=2, goal_colour='red', centre_region=0.01,
                target_left=[128.0, 96.0], target_right=[128.0, 96.0], pan=0.2, tilt=0.5, vergence=0.1), t_ns)
        if i == 14:
            rec.write('/grasp/plan', GraspPlan(header=header(t), pre_grasp_posture=list(config.ARM_HOME),
                                               grasp_posture=[-1.5, 0.5, 1.9, 0.0, 0.7, 0.0], recall_distance=0.3,
                                               winning_unit=4), t_ns)
    table = {'trials': 1, 'records': [{'trial': 0, 'fixated': True, 'saccades': 2, 'outcome': 'grasped',
                                       'grasped': True, 'hold_lift_m': 0.061, 'seconds': float('nan')}]}
    rec.write('/eval/trials', String(data=json.dumps(table)), t_ns + 1)
    rec.close()


def test_bag_replay_serves_the_same_channels(tmp_path):
    _need_node()
    from eyehand_description import config

    _bag(tmp_path / 'bag')
    viz = client = None
    try:
        viz, url = start_viz('-p', f'bag:={tmp_path / "bag"}', '-p', 'bag_loop:=true', '-p', 'bag_rate:=2.0')
        client = FoxgloveClient(url, ['/stereo/right/image_raw', '/viz/right/annotations', '/viz/postures',
                                      '/viz/trials', '/viz/scene'])
        image = client.wait_for(lambda t, m: t == '/stereo/right/image_raw', 20.0, 'a right image from the bag')
        assert (image['width'], image['height']) == (320, 240)

        postures = client.wait_for(lambda t, m: t == '/viz/postures' and m['entities'], 20.0, 'the ghost arms')
        assert entity_ids(postures) == {'ghost/pre_grasp', 'ghost/grasp'}
        for ghost in postures['entities']:
            colours = {round(c['color']['a'], 2) for c in ghost['cubes'] + ghost['cylinders'] + ghost['spheres']}
            assert colours == {0.35} and ghost['frame_id'] == 'world'
            assert ghost['texts'][0]['text'] in ('pre-grasp', 'grasp')

        trials = client.wait_for(lambda t, m: t == '/viz/trials', 20.0, 'the trial table')
        assert trials['trials'] == [{'trial': 0, 'fixated': True, 'saccades': 2, 'outcome': 'grasped',
                                     'grasped': True, 'lift_mm': 61.0, 'seconds': None}]
        assert trials['summary'] == '1 trial(s): fixated 1/1, grasped 1/1'

        # after the result: the target (green, foveated) and the saccade path (start gaze + 2 commands)
        annotations = client.wait_for(lambda t, m: t == '/viz/right/annotations' and len(m['texts']) > 3, 20.0,
                                      'annotations with the target and the saccade path')
        texts = [x['text'] for x in annotations['texts']]
        assert 'red: foveated, 2 saccades' in texts and {'0', '1', '2'} <= set(texts)
        target = [c for c in annotations['circles'] if c['diameter'] == 14.0]
        assert len(target) == 1 and target[0]['outline_color']['g'] > 0.8
        centre = annotations['points'][1]['points']
        assert max(p['x'] for p in centre) - min(p['x'] for p in centre) == pytest.approx(
            math.sqrt(0.01 * 256 * 192))   # the result's centre region, not the default

        scene = client.wait_for(lambda t, m: t == '/viz/scene' and 'object/brick' in entity_ids(m), 20.0,
                                'the scene from the bag')
        (brick,) = [e for e in scene['entities'] if e['id'] == 'object/brick']
        assert brick['cubes'][0]['pose']['position']['x'] == pytest.approx(0.05)
        assert brick['cubes'][0]['color']['r'] == pytest.approx(config.BRICK_RGBA[0])
    finally:
        for p in (client, viz):
            if p is not None:
                p.stop()
    assert viz.proc.returncode == 0, ''.join(viz.log[-20:])


def test_a_bad_start_is_one_line(tmp_path):
    proc = subprocess.run([str(VENV_BIN / 'eyehand_viz'), '--ros-args', '-p', f'bag:={tmp_path / "nope"}'],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == (f"error: eyehand_viz: parameter bag rejected: "
                                                    f"bag='{tmp_path / 'nope'}': no bag at {tmp_path / 'nope'}")
    assert 'Traceback' not in proc.stderr


def test_forward_kinematics_of_the_urdf_match_the_robot_model():
    from eyehand_description import config
    from eyehand_sim import robot_model
    from eyehand_viz.robot import eyehand_robot

    robot = eyehand_robot()
    rng = np.random.default_rng(0)
    for q in rng.uniform(-1.5, 1.5, (20, 6)):
        poses = robot.link_poses(dict(zip(config.ARM_JOINTS, q)))
        assert np.allclose(poses['grasp_frame'], robot_model.forward_kinematics(q), atol=1e-12)
