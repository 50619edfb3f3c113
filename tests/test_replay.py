"""Offline replay of a recorded synthetic episode into a small deterministic core step."""
import array
import json
import math

import numpy as np
import pytest
from eyehand_msgs.msg import FoveationResult, ObjectState, SceneState
from geometry_msgs.msg import Point
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64MultiArray, Header, Int32

from eyehand_common.bag import BagRecorder, read_bag
from eyehand_common.replay import Mismatch, ReplayError, compare_messages, compare_streams, main, replay, run_step

TARGET, JOINTS = '/target/pixel', '/joint_states'
COMMAND, RESULT = '/pan_tilt_controller/commands', '/foveation/result'


class CoreStep:
    """A plain function ``step(topic, msg, t_ns) -> [(topic, msg), ...]`` as a core step."""

    def __init__(self, inputs, outputs, step, name=''):
        self.inputs, self.outputs, self.step, self.name = tuple(inputs), tuple(outputs), step, name

    def __call__(self, topic, msg, t_ns):
        return self.step(topic, msg, t_ns)


class SaccadeStep:
    """A toy foveation core: turns the gaze by gain * pixel offset; reports after each saccade.

    Stateful (it counts saccades and keeps the latest gaze) and deterministic.
    """

    inputs = (TARGET, JOINTS)
    outputs = (COMMAND, RESULT)

    def __init__(self, gain=0.002, centre_px=2.0, bug_at=None):
        self.gain, self.centre_px, self.bug_at = gain, centre_px, bug_at
        self.pan = self.tilt = 0.0
        self.saccades = 0

    def __call__(self, topic, msg, t_ns):
        if topic == JOINTS:
            gaze = dict(zip(msg.name, msg.position))
            self.pan, self.tilt = gaze['pan'], gaze['tilt']
            return None
        dx, dy = msg.x - 160.0, msg.y - 120.0
        self.saccades += 1
        gain = self.gain * (1.5 if self.saccades == self.bug_at else 1.0)
        command = Float64MultiArray(data=[self.pan - gain * dx, self.tilt - gain * dy])
        result = FoveationResult(header=Header(frame_id='left'), success=math.hypot(dx, dy) < self.centre_px,
                                 saccade_count=self.saccades, goal_colour='red', centre_region=0.01,
                                 target_left=[msg.x, msg.y], target_right=[msg.x - 3.0, msg.y], pan=self.pan,
                                 tilt=self.tilt, vergence=0.05)
        return [(COMMAND, command), (RESULT, result)]


def live_episode(path, step, saccades=6, seed=3):
    """A toy closed loop standing in for sim + node, recorded like eyehand_record would."""
    rng = np.random.default_rng(seed)
    target = np.array([230.0, 70.0])
    pan = tilt = 0.0
    t = 10**9
    with BagRecorder(path) as bag:
        for topic, typename in ((JOINTS, 'sensor_msgs/msg/JointState'), (TARGET, 'geometry_msgs/msg/Point'),
                                (COMMAND, 'std_msgs/msg/Float64MultiArray'),
                                (RESULT, 'eyehand_msgs/msg/FoveationResult')):
            bag.add_topic(topic, typename)
        for _ in range(saccades):
            joints = JointState(name=['pan', 'tilt'], position=[pan, tilt])
            pixel = Point(x=float(target[0]), y=float(target[1]))
            outputs = {}
            for topic, msg in ((JOINTS, joints), (TARGET, pixel)):
                bag.write(topic, msg, t)
                for out_topic, out in step(topic, msg, t) or ():
                    t += 1000
                    bag.write(out_topic, out, t)
                    outputs[out_topic] = out
            # the head reaches the commanded gaze with a little slip; the target image moves accordingly
            new_pan, new_tilt = np.asarray(outputs[COMMAND].data) + rng.normal(0.0, 1e-3, 2)
            target = target + np.array([new_pan - pan, new_tilt - tilt]) / 0.002
            pan, tilt = float(new_pan), float(new_tilt)
            t += 50_000_000
    return path


@pytest.fixture
def recorded(tmp_path):
    return live_episode(tmp_path / 'episode', SaccadeStep())


def test_replay_of_the_same_core_matches_the_recording(recorded):
    report = replay(recorded, [SaccadeStep()])
    assert report.ok, report.summary()
    assert report.inputs == {TARGET: 6, JOINTS: 6}
    assert len(report.replayed[COMMAND]) == len(report.recorded[COMMAND]) == 6
    assert 'replay matches the recording' in report.summary()


def test_a_changed_core_is_caught_with_topic_index_field_and_values(recorded):
    report = replay(recorded, [SaccadeStep(bug_at=4)])
    assert not report.ok
    topics = {(m.topic, m.index) for m in report.mismatches}
    assert topics == {(COMMAND, 3)}  # the result of saccade 4 reports the gaze before it: unchanged
    (m0, m1) = report.mismatches
    recorded_cmd = [m for _, m in report.recorded[COMMAND]][3]
    assert m0.field == 'data[0]' and m0.recorded == recorded_cmd.data[0] and m0.replayed != m0.recorded
    assert m1.field == 'data[1]'
    assert f'{COMMAND}[3] data[0]: recorded' in report.summary()


def test_a_core_that_stops_early_gives_a_count_mismatch(recorded):
    class Stops(SaccadeStep):
        def __call__(self, topic, msg, t_ns):
            return None if self.saccades >= 4 and topic == TARGET else super().__call__(topic, msg, t_ns)

    report = replay(recorded, [Stops()])
    assert Mismatch(COMMAND, None, '<count>', 6, 4) in report.mismatches
    assert Mismatch(RESULT, None, '<count>', 6, 4) in report.mismatches
    assert len(report.mismatches) == 2  # the four common messages match


def test_each_step_gets_the_recorded_inputs_even_when_another_step_replays_them(recorded):
    seen = []
    downstream = CoreStep(inputs=[RESULT], outputs=[], step=lambda topic, msg, t: seen.append(msg.target_left[0]),
                          name='downstream')
    report = replay(recorded, [SaccadeStep(gain=0.0), downstream])
    recorded_x = [m.target_left[0] for m in (msg for topic, _, _, msg in read_bag(recorded) if topic == RESULT)]
    assert seen == recorded_x
    assert report.inputs[RESULT] == 6
    assert any(m.topic == COMMAND for m in report.mismatches)


def test_inputs_missing_from_the_bag_are_named(recorded):
    report = replay(recorded, [CoreStep(inputs=['/never', TARGET], outputs=[], step=lambda *a: None, name='x')])
    assert report.missing_inputs == ('/never',) and report.ok
    assert 'never fed (not in the bag): /never' in report.summary()


def test_steps_registered_as_entry_points_load_by_name(monkeypatch):
    from importlib import metadata

    import eyehand_common.replay as replay_module

    point = metadata.EntryPoint('toy', 'test_replay:SaccadeStep', replay_module.STEP_ENTRY_POINTS)
    monkeypatch.setattr(metadata, 'entry_points', lambda group=None: [point] if group == point.group else [])
    steps = replay_module.load_steps('toy', {'gain': 0.5})
    assert len(steps) == 1 and isinstance(steps[0], SaccadeStep) and steps[0].gain == 0.5
    with pytest.raises(ReplayError, match='no such replay step; registered: toy'):
        replay_module.load_steps('other')


def test_replay_takes_an_iterable_of_messages_too(recorded):
    items = [m for m in read_bag(recorded)]
    calls = []
    report = replay(items, [SaccadeStep()], progress=lambda: calls.append(1))
    assert report.ok and len(calls) == len(items) == 24


def test_compare_messages_fields_tolerance_and_ignore():
    a = FoveationResult(saccade_count=2, pan=0.5, target_left=[1.0, float('nan')],
                        foveated_image=Image(data=array.array('B', range(10))))
    b = FoveationResult(saccade_count=2, pan=0.5 + 1e-12, target_left=[1.0, float('nan')],
                        foveated_image=Image(data=array.array('B', range(10))))
    assert compare_messages(a, b) == [('pan', 0.5, 0.5 + 1e-12)]
    assert compare_messages(a, b, atol=1e-9) == []
    b.foveated_image.data[7] = 0
    b.foveated_image.header.stamp.sec = 3
    b.goal_colour = 'blue'
    assert compare_messages(a, b, atol=1e-9) == [
        ('goal_colour', '', 'blue'), ('foveated_image.header.stamp.sec', 0, 3), ('foveated_image.data[7]', 7, 0)]
    assert compare_messages(a, b, atol=1e-9, ignore=('foveated_image.header', 'goal_colour')) == [
        ('foveated_image.data[7]', 7, 0)]
    b.foveated_image.data = array.array('B', bytes(10))
    assert compare_messages(a, b, ignore=('foveated_image.header', 'goal_colour', 'pan')) == [
        ('foveated_image.data[1]', 1, 0), ('foveated_image.data[2]', 2, 0), ('foveated_image.data[3]', 3, 0),
        ('foveated_image.data[...]', '6 more of 10 elements differ', '')]
    b.foveated_image.data = array.array('B', range(11))
    assert ('foveated_image.data.shape', (10,), (11,)) in compare_messages(a, b)
    assert compare_messages(a, Int32()) == [
        ('<type>', 'eyehand_msgs/msg/FoveationResult', 'std_msgs/msg/Int32')]


def test_compare_nested_message_lists():
    def scene(*names):
        return SceneState(objects=[ObjectState(name=n) for n in names])

    assert compare_messages(scene('a', 'b'), scene('a', 'c')) == [('objects[1].name', 'b', 'c')]
    assert compare_messages(scene('a', 'b'), scene('a')) == [('objects.<length>', 2, 1)]
    assert compare_messages(scene('a', 'b'), scene('a', 'c'), ignore=('objects.name',)) == []
    assert compare_streams({'/s': [scene('a')]}, {'/t': [scene('a')]}) == [
        Mismatch('/s', None, '<count>', 1, 0), Mismatch('/t', None, '<count>', 0, 1)]


def test_steps_are_checked():
    step = CoreStep(inputs=['/a'], outputs=['/b'], step=lambda topic, msg, t: [('/c', msg)], name='wrong')
    with pytest.raises(ReplayError, match='wrong produced /c, not one of its declared outputs /b'):
        run_step(step, '/a', None, 0)
    bad = CoreStep(inputs=['/a'], outputs=['/b'], step=lambda topic, msg, t: [42], name='bad')
    with pytest.raises(ReplayError, match='bad returned 42 for /a'):
        run_step(bad, '/a', None, 0)
    assert run_step(CoreStep(['/a'], ['/b'], lambda *a: ('/b', 1)), '/a', None, 0) == [('/b', 1)]
    with pytest.raises(ReplayError, match='/b is an output of both x and y'):
        replay([], [CoreStep(['/a'], ['/b'], print, 'x'), CoreStep(['/a'], ['/b'], print, 'y')])
    with pytest.raises(ReplayError, match='has no inputs tuple'):
        replay([], [print])


def test_command_line(recorded, tmp_path, monkeypatch, capsys):
    (tmp_path / 'toy_steps.py').write_text(
        'from test_replay import SaccadeStep\n'
        'def good():\n    return SaccadeStep()\n'
        'def buggy(bug_at=4):\n    return [SaccadeStep(bug_at=bug_at)]\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(__import__('pathlib').Path(__file__).parent))
    assert main([str(recorded), '--step', 'toy_steps:good', '--no-progress']) == 0
    assert 'replay matches the recording' in capsys.readouterr().out
    report_path = tmp_path / 'out' / 'report.json'
    assert main([str(recorded), '--step', 'toy_steps:buggy', '--param', 'bug_at=2', '--no-progress',
                 '--report', str(report_path)]) == 1
    report = json.loads(report_path.read_text())
    assert report['ok'] is False
    assert {(m['topic'], m['index'], m['field']) for m in report['mismatches']} == {
        (COMMAND, 1, 'data[0]'), (COMMAND, 1, 'data[1]')}
    assert main([str(tmp_path / 'absent'), '--step', 'toy_steps:good', '--no-progress']) == 2
    assert 'absent: no such bag' in capsys.readouterr().err
    assert main([str(recorded), '--step', 'toy_steps:nothing', '--no-progress']) == 2
    assert "toy_steps has no 'nothing'" in capsys.readouterr().err

