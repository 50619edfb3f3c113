"""foveation_node and grasp_node under faults: bad input dropped with one error, clock jumps, bad model files.

Model files: every kind of bad file makes both nodes exit 1 at start-up with
one line on stderr naming the file, the reason and the command that makes a
good one, and the evaluation and training commands say the same in one line.
"""
import json
import os
import random
import struct
import subprocess
import zipfile

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from eyehand_common.images import to_image_msg
from eyehand_common.interfaces import time_msg
from eyehand_common.io import FORMAT_KEY, ModelFileError, load_npz
from eyehand_common.replay import run_step
from eyehand_foveation import node as fn
from conftest import VENV_BIN
from test_foveation_node import model_path  # noqa: F401  (the small foveation controller of the node tests)


class Log:
    def __init__(self):
        self.errors, self.warnings = [], []

    def error(self, text):
        self.errors.append(text)

    def warning(self, text):
        self.warnings.append(text)

    def info(self, text):
        pass


@pytest.fixture(scope='module')
def tiny_models(tmp_path_factory):
    """A foveation controller and an eye-arm model trained in a few seconds: the good files to damage."""
    from eyehand_experiments.foveation_collection import collect_geometric, make_geometry
    from eyehand_foveation.controller import FoveationController
    from eyehand_experiments.grasp_collection import collect_patterns
    from eyehand_experiments.grasp_training import train

    folder = tmp_path_factory.mktemp('tiny_models')
    _, sv = make_geometry()
    s = collect_geometric(20000, seed=31, progress=False)
    fov = FoveationController(n_hidden=30, epochs=300, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'])
    data = collect_patterns(60, seed=3, camera='foveated', progress=False)
    grasp = train(data, units=8, components=3, min_variance=1e-4, seed=3, ng_steps_per_sample=5, em_max_iter=20)
    return {'foveation': str(fov.save(folder / 'fov.npz')), 'grasp': str(grasp.save(folder / 'arm.npz'))}


# -- bad model files ------------------------------------------------------------

def _rewrite(good, path, change):
    """``good``'s arrays, changed by ``change(arrays)``, saved uncompressed-pickle-free as ``path``."""
    with np.load(good, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez_compressed(path, **arrays)


def _retag(kind=None, version=None):
    def change(arrays):
        tag = json.loads(str(arrays[FORMAT_KEY]))
        tag.update({k: v for k, v in (('kind', kind), ('version', version)) if v is not None})
        arrays[FORMAT_KEY] = np.array(json.dumps(tag))
    return change


def _damage_member(good, path, member):
    """Flip bytes in the middle of one member's compressed data (the zip directory stays intact)."""
    data = bytearray(open(good, 'rb').read())
    info = zipfile.ZipFile(good).getinfo(member)
    name_len, extra_len = struct.unpack('<HH', data[info.header_offset + 26:info.header_offset + 30])
    start = info.header_offset + 30 + name_len + extra_len
    middle = start + info.compress_size // 2
    for i in range(middle, middle + 16):
        data[i] ^= 0xA5
    open(path, 'wb').write(bytes(data))


WEIGHTS = {'foveation': 'W1_.npy', 'grasp': 'rnn_means.npy'}


def _wrong_shape(which):
    def change(arrays):
        key = 'W1_' if which == 'foveation' else 'rnn_means'
        arrays[key] = arrays[key][..., :-1]
    return change


def bad_files(good, which, folder):
    """{case: (path, what its one line must say)} for every kind of bad file."""
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    good_bytes = open(good, 'rb').read()
    rng = random.Random(7)
    files = {}

    def put(case, content, reason):
        path = os.path.join(folder, f'{case}.npz')
        open(path, 'wb').write(content)
        files[case] = (path, reason)

    files['missing'] = (os.path.join(folder, 'missing.npz'), 'no such file')
    put('empty', b'', 'empty file')
    put('truncated', good_bytes[:len(good_bytes) // 2], 'truncated or damaged .npz archive')
    put('random', bytes(rng.getrandbits(8) for _ in range(5000)), 'not an .npz archive')
    put('random_zip_header', b'PK\x03\x04' + bytes(rng.getrandbits(8) for _ in range(5000)),
        'truncated or damaged .npz archive')
    path = os.path.join(folder, 'damaged_member.npz')
    _damage_member(good, path, WEIGHTS[which])
    files['damaged_member'] = (path, f"damaged member '{WEIGHTS[which][:-4]}'")
    for case, change, reason in (
            ('wrong_version', _retag(version=99), 'version 99, this code reads version 1'),
            ('wrong_kind', _retag(kind='grasp_patterns'), "is a 'grasp_patterns' file"),
            ('wrong_shape', _wrong_shape(which), 'damaged'),
            ('not_eyehand', lambda a: a.pop(FORMAT_KEY), 'not an eyehand file')):
        path = os.path.join(folder, f'{case}.npz')
        _rewrite(good, path, change)
        files[case] = (path, reason)
    path = os.path.join(folder, 'pickled.npz')
    np.savez(path, **{FORMAT_KEY: np.array('{}')}, objects=np.array([{'x': 1}], dtype=object))
    files['pickled'] = (path, 'pickled data')
    return files


REMEDY = {'foveation': 'train_foveation --output', 'grasp': 'train_grasp --output'}


def check_line(line, path, reason, which):
    assert path in line and reason in line, line
    assert f'make a good one with: {REMEDY[which]} {path}' in line, line
    assert len(line) < 400, line


def test_load_npz_names_every_kind_of_bad_file_in_one_line(tiny_models, tmp_path):
    from eyehand_foveation.controller import FoveationController
    from eyehand_grasp.model import EyeArmModel

    for which, load in (('foveation', FoveationController.load), ('grasp', EyeArmModel.load)):
        for case, (path, reason) in bad_files(tiny_models[which], which, tmp_path / which).items():
            with pytest.raises(ModelFileError) as err:
                load(path)
            line = str(err.value)
            assert '\n' not in line, (case, line)
            check_line(line, path, reason, which)
            if case == 'random':
                assert 'pickle' not in line, line


def test_a_damaged_compressed_member_is_a_model_file_error_not_a_zlib_error(tiny_models, tmp_path):
    good = tiny_models['foveation']
    size = zipfile.ZipFile(good).getinfo('W1_.npy').compress_size
    data = open(good, 'rb').read()
    offset = zipfile.ZipFile(good).getinfo('W1_.npy').header_offset
    hits = set()
    for k in range(12):   # damage at many places: zlib's errors and zip's CRC check both become one line
        damaged = bytearray(data)
        at = offset + 40 + k * size // 12
        damaged[at:at + 4] = bytes(b ^ 0x5A for b in damaged[at:at + 4])
        path = tmp_path / f'd{k}.npz'
        path.write_bytes(bytes(damaged))
        try:
            load_npz(path, 'foveation_controller')
        except ModelFileError as exc:
            hits.add(str(exc).split('(')[1].split(':')[0] if '(' in str(exc) else str(exc))
    assert hits & {'zlib.error', 'zipfile.BadZipFile'}, hits


def _node_exits(command, which, files, env):
    procs = {case: subprocess.Popen([str(VENV_BIN / command), '--ros-args', '-p', f'model_path:={path}'],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for case, (path, _) in files.items()}
    try:
        for case, proc in procs.items():
            out, err = proc.communicate(timeout=60)
            path, reason = files[case]
            assert proc.returncode == 1, (case, proc.returncode, out, err)
            lines = [line for line in err.splitlines() if line.strip()]
            assert len(lines) == 1 and lines[0].startswith(f'error: {command}: '), (case, err)
            check_line(lines[0], path, reason, which)
            assert 'Traceback' not in out + err, (case, out, err)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.mark.processes
@pytest.mark.timeout(300)
@pytest.mark.parametrize('command, which', [('foveation_node', 'foveation'), ('grasp_node', 'grasp')])
def test_a_node_with_a_bad_model_file_exits_1_with_one_line(tiny_models, tmp_path, command, which):
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # ROS_DOMAIN_ID: this session's (conftest)
    files = bad_files(tiny_models[which], which, tmp_path)
    cases = list(files)
    for i in range(0, len(cases), 4):   # four processes at a time: the machine's cores are shared
        _node_exits(command, which, {c: files[c] for c in cases[i:i + 4]}, env)


def test_the_evaluation_and_training_commands_say_it_in_one_line(tiny_models, tmp_path, capsys):
    from eyehand_experiments import foveation_evaluation as evaluation, foveation_training as training
    from eyehand_experiments import grasp_training

    for case, (path, reason) in bad_files(tiny_models['foveation'], 'foveation', tmp_path / 'f').items():
        assert evaluation.main(['--model', path, '--trials', '1', '--no-progress']) == 2, case
        err = capsys.readouterr().err.strip()
        assert err.count('\n') == 0 and err.startswith('eval_foveation: '), (case, err)
        check_line(err, path, reason, 'foveation')
        assert training.main(['--refine-from', path, '--movements', '10', '--no-progress']) == 2, case
        err = capsys.readouterr().err.strip()
        assert err.count('\n') == 0 and err.startswith('train_foveation: --refine-from '), (case, err)
        assert path in err and reason in err, err
    bad_data = tmp_path / 'patterns.npz'
    bad_data.write_bytes(b'\x00' * 100)
    assert grasp_training.main(['--data', str(bad_data)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and str(bad_data) in err and 'not an .npz archive' in err, err


def test_eval_grasp_says_a_damaged_cached_patterns_file_in_one_line(tmp_path, monkeypatch, capsys):
    from eyehand_experiments import grasp_evaluation as evaluation
    from eyehand_grasp.paths import default_patterns_path

    monkeypatch.setenv('EYEHAND_DATA_DIR', str(tmp_path))
    cached = default_patterns_path('train', 0, 10)
    cached.write_bytes(b'PK\x03\x04' + b'\x00' * 100)
    assert evaluation.main(['--patterns', '10', '--test-patterns', '5', '--robot-seed', 'ideal', '--gaze', 'analytic',
                            '--shape-redness', 'absolute', '--second-solution', 'stored']) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and err.startswith(f'eval_grasp: {cached}: truncated or damaged'), err


# -- bad input to the foveation step ------------------------------------------------

def joint_state(t, pan=0.1, tilt=0.5, velocity=(0.0, 0.0)):
    return JointState(header=Header(stamp=time_msg(t)), name=['pan_joint', 'tilt_joint'], position=[pan, tilt],
                      velocity=list(velocity))


def image(t, width=320, height=240, encoding='rgb8'):
    msg = to_image_msg(np.zeros((height, width, 3), np.uint8), time_msg(t), 'left')
    msg.encoding = encoding
    return msg


class FoveationDriver:
    def __init__(self, path, **kw):
        self.log = Log()
        self.step = fn.FoveationStep(path, logger=self.log, **kw).load_model()
        self.out = []

    def feed(self, topic, msg):
        got = run_step(self.step, topic, msg, 0)
        self.out += got
        return got

    def results(self):
        return [m for t, m in self.out if t == fn.FOVEATION_RESULT]


def _broken(kind, t):
    msg = image(t)
    if kind == 'bgr8':
        msg.encoding = 'bgr8'
    elif kind == '16UC1':
        msg.encoding = '16UC1'
    elif kind == 'short_data':
        msg.data = msg.data[:1000]
    elif kind == 'bad_step':
        msg.step = 10
    elif kind == 'wrong_size':
        msg = image(t, 160, 120)
    elif kind == 'bad_stamp':
        msg.header.stamp.nanosec = 2_000_000_000
    return msg


@pytest.mark.parametrize('kind, defect', [
    ('bgr8', "encoding 'bgr8', expected rgb8"), ('16UC1', "encoding '16UC1', expected rgb8"),
    ('short_data', '1000 bytes of data'), ('bad_step', 'step 10 < width 320'),
    ('wrong_size', '160 x 120 pixels, expected 320 x 240'), ('bad_stamp', 'nanosec 2000000000')])
def test_a_bad_image_while_idle_or_during_a_goal_is_dropped_and_the_goal_goes_on(tiny_models, kind, defect):
    d = FoveationDriver(tiny_models['foveation'], settle_timeout_s=5.0)
    d.feed(fn.JOINT_STATES, joint_state(1.0))
    # stored while idle, this killed the node on the next goal
    assert d.feed(fn.LEFT_IMAGE, _broken(kind, 1.0)) == [] and d.feed(fn.RIGHT_IMAGE, _broken(kind, 1.0)) == []
    assert d.step.images == {'left': None, 'right': None}
    d.feed(fn.FOVEATION_GOAL, String(data='red'))
    for k in range(5):
        t = 1.1 + 0.1 * k
        d.feed(fn.JOINT_STATES, joint_state(t))
        d.feed(fn.LEFT_IMAGE, _broken(kind, t))
        d.feed(fn.RIGHT_IMAGE, _broken(kind, t))
    assert d.results() == [] and d.step.active   # the goal survives its bad frames
    dropped = [e for e in d.log.errors if 'dropped' in e]
    # one line per topic (rate-limited): left and right
    assert len(dropped) == 2 and all(defect in e for e in dropped), d.log.errors
    assert d.step.drop.counts == {fn.LEFT_IMAGE: 6, fn.RIGHT_IMAGE: 6}
    # the next good pair is used: a blank table has no red object, so the goal ends on the target, not a frame
    d.feed(fn.LEFT_IMAGE, image(1.5))
    d.feed(fn.RIGHT_IMAGE, image(1.5))
    result, = d.results()
    assert not result.success and not d.step.active


def test_a_joint_state_with_mismatched_arrays_or_a_nan_gaze_is_dropped_with_one_error(tiny_models):
    d = FoveationDriver(tiny_models['foveation'])
    bad = JointState(header=Header(stamp=time_msg(1.0)), name=[f'j{i}' for i in range(8)] + ['pan_joint', 'tilt_joint'],
                     position=[0.1, 0.5])
    assert d.feed(fn.JOINT_STATES, bad) == []
    assert d.feed(fn.JOINT_STATES, joint_state(1.0, velocity=(0.0, 0.0, 0.0))) == []
    assert d.step.clock is None and d.step.gaze is None
    assert any('10 names and 2 position values' in e and fn.JOINT_STATES in e for e in d.log.errors), d.log.errors
    d.feed(fn.FOVEATION_GOAL, String(data='red'))
    assert d.feed(fn.JOINT_STATES, joint_state(1.1, pan=float('nan'))) == [] and d.step.active
    assert d.step.drop.counts[fn.JOINT_STATES] == 3
    assert [t for t, _ in d.feed(fn.JOINT_STATES, joint_state(1.2))] == [fn.FOVEATION_GAZE]


def test_a_huge_goal_is_dropped_with_a_short_line_and_does_not_end_the_goal_in_flight(tiny_models):
    d = FoveationDriver(tiny_models['foveation'])
    d.feed(fn.FOVEATION_GOAL, String(data='red'))
    assert d.feed(fn.FOVEATION_GOAL, String(data='x' * 1_000_000)) == [] and d.step.active
    line, = [e for e in d.log.errors if 'dropped' in e]
    assert len(line) < 200 and '1000000 characters' in line and fn.FOVEATION_GOAL in line, line
    # an unknown colour of sane length is still a goal, and a failure result
    d.feed(fn.FOVEATION_GOAL, String(data='chartreuse'))
    superseded, unknown = d.results()
    assert not unknown.success and unknown.goal_colour == 'chartreuse'


# -- time ------------------------------------------------------------------------

def test_a_sim_restart_ends_the_goal_saying_so_and_the_next_goal_runs_on_the_new_clock(tiny_models):
    d = FoveationDriver(tiny_models['foveation'])
    for k in range(5):
        d.feed(fn.JOINT_STATES, joint_state(12.0 + 0.02 * k, velocity=(0.5, 0.5)))   # moving: no step yet
    d.feed(fn.FOVEATION_GOAL, String(data='red'))
    d.feed(fn.JOINT_STATES, joint_state(12.3, velocity=(0.5, 0.5)))
    # a single stale message is dropped and changes nothing
    assert d.feed(fn.LEFT_IMAGE, image(0.2)) == [] and d.step.active
    out = []
    for k in range(4):   # the new simulator's clock, advancing
        out += d.feed(fn.JOINT_STATES, joint_state(0.4 + 0.02 * k))
    result, = d.results()
    assert not result.success
    assert any('sim clock jumped back from 12.3 s to 0.5 s' in e for e in d.log.errors), d.log.errors
    assert not d.step.active and d.step.clock == pytest.approx(0.46)
    assert result.header.stamp == time_msg(0.46)
    # carries on: the next goal uses the new clock (its settle timeout counts from it)
    d.feed(fn.FOVEATION_GOAL, String(data='red'))
    for k in range(3):
        d.feed(fn.JOINT_STATES, joint_state(0.5 + 0.02 * k))
    assert d.step.active and d.step.settled_stamp == pytest.approx(0.5)
    d.feed(fn.LEFT_IMAGE, image(0.6))
    d.feed(fn.RIGHT_IMAGE, image(0.6))
    assert len(d.results()) == 2   # the blank pair was used: no red object in it


def test_expire_ends_the_goal_and_is_an_input_of_the_step(tiny_models):
    d = FoveationDriver(tiny_models['foveation'])
    assert d.feed(fn.FOVEATION_EXPIRE, String(data='no result within 60 s of wall-clock time')) == []
    d.feed(fn.FOVEATION_GOAL, String(data='red'))
    result, = [m for t, m in d.feed(fn.FOVEATION_EXPIRE, String(data='no result within 60 s of wall-clock time'))
               if t == fn.FOVEATION_RESULT]
    assert not result.success and not d.step.active
    assert fn.FOVEATION_EXPIRE in d.step.inputs and fn.FOVEATION_EXPIRE in d.step.internal_inputs


# -- a simulator restart in the middle of a goal, over the real middleware ---------------------------------

def _sub(node, name, callback):
    from eyehand_common.interfaces import TOPICS
    t = TOPICS[name]
    return node.create_subscription(t.type, t.name, callback, t.qos)


@pytest.mark.processes
@pytest.mark.timeout(300)
def test_kill_9_of_sim_node_mid_saccade_fails_the_goal_within_its_wall_bound_and_the_next_goal_succeeds(
        ros, model_path, tmp_path):  # noqa: F811
    import signal
    import time

    from eyehand_common.interfaces import TOPICS

    env = dict(os.environ, PYTHONUNBUFFERED='1')   # ROS_DOMAIN_ID: this session's (conftest)
    wall_bound = 20.0
    logs = {name: open(tmp_path / f'{name}.log', 'w') for name in ('sim1', 'sim2', 'fov')}

    def sim(log):
        return subprocess.Popen([str(VENV_BIN / 'sim_node'), '--ros-args', '-p', 'seed:=5', '-p', 'robot_seed:=ideal'], env=env,
                                stdout=logs[log], stderr=subprocess.STDOUT)

    procs = [sim('sim1'), subprocess.Popen(
        [str(VENV_BIN / 'foveation_node'), '--ros-args', '-p', f'model_path:={model_path}',
         '-p', f'goal_wall_timeout_s:={wall_bound}'], env=env, stdout=logs['fov'], stderr=subprocess.STDOUT)]
    node = ros.create_node('test_restart')
    results, commands, gazes = [], [], []
    _sub(node, '/foveation/result', results.append)
    _sub(node, '/pan_tilt_controller/commands', commands.append)
    _sub(node, '/foveation/gaze', gazes.append)
    t = TOPICS['/foveation/goal']
    goal = node.create_publisher(t.type, t.name, t.qos)

    def spin_until(condition, timeout_s):
        end = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < end:
            ros.spin_once(node, timeout_sec=0.02)
        return condition()

    try:
        assert spin_until(lambda: gazes and goal.get_subscription_count() > 0, 60), 'no gaze: the graph is not up'
        # a clock well past the jump tolerance (1 s), as after any real run
        assert spin_until(lambda: stamp_s(gazes[-1]) > 4.0, 30), 'the sim clock does not run'
        goal.publish(String(data='red'))
        assert spin_until(lambda: commands or results, 30), 'no saccade'
        assert not results, 'the goal ended before its first saccade'
        procs[0].send_signal(signal.SIGKILL)   # mid-saccade
        procs[0].wait(10)
        killed = time.monotonic()
        procs[0] = sim('sim2')
        assert spin_until(lambda: results, wall_bound + 10), 'the goal in flight got no result'
        assert time.monotonic() - killed <= wall_bound + 1.0
        assert not results[0].success
        old_clock = stamp_s(results[0])   # stamped on the clock it ended on: the new one
        assert old_clock < 4.0, old_clock
        goal.publish(String(data='red'))
        assert spin_until(lambda: len(results) > 1, 60), 'no result for the goal after the restart'
        assert results[1].success and results[1].goal_colour == 'red'
        assert procs[1].poll() is None
    finally:
        node.destroy_node()
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    text = (tmp_path / 'fov.log').read_text()
    assert 'sim clock jumped back from' in text and 'failed after 1 saccades: sim clock jumped back' in text, text
    assert 'Traceback' not in text


def stamp_s(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_with_no_inputs_at_all_the_wall_bound_ends_the_goal_and_the_bag_replays_it(ros, model_path, tmp_path):  # noqa: F811,E501
    import time

    from rclpy.executors import SingleThreadedExecutor

    from eyehand_common.interfaces import TOPICS
    from eyehand_common.replay import replay

    bag = tmp_path / 'bag'
    fov = fn.FoveationNode(cli_args=['--ros-args', '-p', f'model_path:={model_path}', '-p',
                                     'goal_wall_timeout_s:=1.0', '-p', f'bag_path:={bag}'])
    client = ros.create_node('test_wall_bound')
    results = []
    _sub(client, '/foveation/result', results.append)
    t = TOPICS['/foveation/goal']
    goal = client.create_publisher(t.type, t.name, t.qos)
    executor = SingleThreadedExecutor()
    executor.add_node(fov)
    executor.add_node(client)
    try:
        end = time.monotonic() + 10
        while (goal.get_subscription_count() == 0 or client.count_publishers('/foveation/result') == 0) \
                and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        goal.publish(String(data='red'))
        sent = time.monotonic()
        while not results and time.monotonic() < sent + 10:
            executor.spin_once(timeout_sec=0.02)
        elapsed = time.monotonic() - sent
    finally:
        executor.shutdown()
        fov.destroy_node()
        client.destroy_node()
    assert len(results) == 1 and not results[0].success
    assert 1.0 <= elapsed <= 2.0, elapsed
    report = replay(str(bag), [fn.replay_step(model_path)])
    assert report.ok and report.inputs.get(fn.FOVEATION_EXPIRE) == 1 and len(report.replayed[fn.FOVEATION_RESULT]) == 1, \
        report.summary()


def test_a_flood_of_refused_goals_gets_a_result_each_and_one_log_line(tiny_models):
    d = FoveationDriver(tiny_models['foveation'])
    for _ in range(1000):
        d.feed(fn.FOVEATION_GOAL, String(data='no-such-colour'))
    assert len(d.results()) == 1000 and not any(r.success for r in d.results())
    assert len(d.log.errors) <= 2, d.log.errors[:3]
