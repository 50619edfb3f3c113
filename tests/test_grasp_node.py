"""The grasp node's core step: the grasp sequence, its failure results, and determinism for replay."""
import math

import numpy as np
import pytest

from eyehand_msgs.msg import ArmControllerStatus, FoveationResult
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from eyehand_common.images import to_image_msg
from eyehand_common.interfaces import time_msg
from eyehand_common.replay import compare_streams, run_step
from eyehand_foveation.vergence import SoftwareVergence
from eyehand_grasp import grasp_node as gn
from eyehand_grasp.model import EyeArmModel
from eyehand_description import config, joints
from eyehand_sim import robot_model as rm
from eyehand_sim.camera_model import StereoHead

STATUS = {'accepted': ArmControllerStatus.ACCEPTED, 'done': ArmControllerStatus.DONE,
          'rejected': ArmControllerStatus.REJECTED, 'aborted': ArmControllerStatus.ABORTED}


def _header(t):
    return Header(stamp=time_msg(t))


@pytest.fixture(scope='module')
def scene(tmp_path_factory):
    """A tiny eye-arm model (seconds) and a left image of the brick at the foveating gaze."""
    from eyehand_experiments.grasp_collection import collect_patterns
    from eyehand_experiments.grasp_training import train
    from eyehand_sim.camera_model import StereoHead
    from eyehand_sim.world import World

    data = collect_patterns(60, seed=3, camera='foveated', progress=False)
    path = tmp_path_factory.mktemp('grasp_node') / 'tiny_model.npz'
    train(data, units=8, components=3, min_variance=1e-4, seed=3, ng_steps_per_sample=5, em_max_iter=20).save(path)
    with World(num_objects=0) as world:
        world.place_brick(0.05, -0.22, 0.4)
        pan, tilt, _ = StereoHead(*config.IMAGE_SIZE).gaze_at((0.05, -0.22, config.BRICK_SIZE[2] / 2))
        world.set_pan_tilt(pan, tilt)
        image = world.render('left')
    return {'model': path, 'image': image, 'pan': pan, 'tilt': tilt}


def joint_state(t, arm=config.ARM_HOME, opening=2 * config.GRIPPER_OPEN):
    names = list(config.ARM_JOINTS) + list(config.GRIPPER_JOINTS) + [config.PAN_JOINT, config.TILT_JOINT]
    return JointState(header=_header(t), name=names,
                      position=[float(v) for v in arm] + [opening / 2, opening / 2, 0.0, 0.5])


INPUT_SIZE = (256, 192)
HEAD = StereoHead()
VERGENCE = SoftwareVergence(config.IMAGE_SIZE, HEAD.focal_px, HEAD.cx, HEAD.cy, INPUT_SIZE)


def input_coordinates(point, pan, tilt, vergence):
    """Where eyehand_foveation's software vergence puts a world point in the left and right input images."""
    left = HEAD.project(np.asarray(point, dtype=float)[None], pan, tilt, 'left')[0][0]
    right = HEAD.project(np.asarray(point, dtype=float)[None], pan, tilt, 'right')[0][0]
    xl, xr, yl, yr = VERGENCE.to_input(left, right, vergence)
    return [float(xl), float(yl)], [float(xr), float(yr)]


def foveation_result(t, pan, tilt, success=True, colour='red', saccades=3, target=None, vergence=0.1):
    """A result whose target coordinates are those of ``target`` (default: on the line of sight)."""
    if target is None:
        left = right = [INPUT_SIZE[0] / 2, INPUT_SIZE[1] / 2]
    else:
        left, right = input_coordinates(target, pan, tilt, vergence)
    image = to_image_msg(np.zeros((INPUT_SIZE[1], INPUT_SIZE[0], 3), np.uint8), time_msg(t), 'foveated_left')
    return FoveationResult(header=_header(t), success=success, saccade_count=saccades, goal_colour=colour,
                           centre_region=0.0025, pan=float(pan), tilt=float(tilt), vergence=vergence,
                           target_left=left, target_right=right, foveated_image=image)


def left_image(t, image):
    return to_image_msg(np.ascontiguousarray(image), stamp=time_msg(t), frame_id='left_camera')


def status(word, d, reason=''):
    """The controller's status for the last trajectory the step sent."""
    trajectory = [m for t, m in d.out if t == gn.ARM_TRAJECTORY][-1]
    return ArmControllerStatus(header=_header(d.t), trajectory_stamp=trajectory.header.stamp, status=STATUS[word],
                               reason=reason)


class Driver:
    """Feeds a GraspSequence and keeps what it published, like the live node."""

    def __init__(self, step):
        self.step = step
        self.out = []
        self.t = 0.0

    def feed(self, topic, msg):
        got = run_step(self.step, topic, msg, round(self.t * 1e9))
        self.out.extend(got)
        return got

    def joints(self, dt=0.1, steps=1, **kw):
        got = []
        for _ in range(steps):
            self.t += dt
            got += self.feed(gn.JOINT_STATES, joint_state(self.t, **kw))
        return got

    def topics(self):
        return [t for t, _ in self.out]


def run_sequence(scene, opening_closed=config.BRICK_SIZE[1], opening_lifted=config.BRICK_SIZE[1], image=None):
    d = Driver(gn.GraspSequence(scene['model']))
    d.joints(steps=3)
    assert d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt'])) == []
    # an image from before the result is not the foveated view
    assert d.feed(gn.LEFT_IMAGE, left_image(d.t - 0.05, scene['image'])) == []
    d.joints()
    first = d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image'] if image is None else image))
    return d, first, opening_closed, opening_lifted


def test_successful_grasp_sends_one_trajectory_closes_lifts_and_reports(scene):
    d, first, closed, lifted = run_sequence(scene)
    assert [t for t, _ in first] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]
    plan, trajectory = first[0][1], first[1][1]
    assert list(trajectory.joint_names) == list(config.ARM_JOINTS)
    assert len(trajectory.points) == 2
    np.testing.assert_allclose(trajectory.points[0].positions, plan.pre_grasp_posture)
    np.testing.assert_allclose(trajectory.points[1].positions, plan.grasp_posture)
    times = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in trajectory.points]
    assert 0 < times[0] < times[1]
    # linear joint paths at the velocity limit: the slowest joint sets each segment's time
    expected = np.max(np.abs(np.asarray(plan.pre_grasp_posture) - config.ARM_HOME)) / config.ARM_MAX_VELOCITY
    assert times[0] == pytest.approx(max(0.1, expected), rel=1e-6)
    assert joints.within_limits(plan.grasp_posture) and 0 <= plan.winning_unit < 8
    assert math.isfinite(plan.recall_distance)
    # the grasp posture reaches down towards the table, the pre-grasp 6 cm above it
    T_pre, T_grasp = rm.forward_kinematics(np.array([plan.pre_grasp_posture, plan.grasp_posture]))
    assert T_pre[2, 3] - T_grasp[2, 3] == pytest.approx(config.PRE_GRASP_HEIGHT, abs=0.03)

    assert d.joints(steps=5, arm=plan.grasp_posture) == []          # moving: nothing until the controller is done
    assert d.feed(gn.ARM_STATUS, status('accepted', d)) == []
    assert d.feed(gn.ARM_STATUS, ArmControllerStatus(trajectory_stamp=time_msg(999.0),
                                                     status=ArmControllerStatus.DONE)) == []   # not ours
    got = d.feed(gn.ARM_STATUS, status('done', d))
    assert [t for t, _ in got] == [gn.GRIPPER_COMMANDS]
    np.testing.assert_allclose(got[0][1].data, [config.GRIPPER_CLOSED] * 2)
    got = d.joints(dt=0.1, steps=int(config.GRIPPER_TIME_S / 0.1) + 1, arm=plan.grasp_posture, opening=closed)
    assert [t for t, _ in got] == [gn.ARM_TRAJECTORY]
    lift = got[0][1]
    assert len(lift.points) == 1
    np.testing.assert_allclose(lift.points[0].positions, plan.pre_grasp_posture)
    d.joints(steps=3, arm=plan.pre_grasp_posture, opening=lifted)
    got = d.feed(gn.ARM_STATUS, status('done', d))
    assert [t for t, _ in got] == [gn.GRASP_RESULT]
    result = got[0][1]
    assert result.success and result.outcome == 'grasped'
    # the lift is the way back to the recalled pre-grasp posture: its nominal height, not a measurement
    assert result.lift_height == pytest.approx(config.PRE_GRASP_HEIGHT)
    np.testing.assert_allclose(result.plan.grasp_posture, plan.grasp_posture)
    assert d.step.phase == 'idle'


def test_empty_fingers_are_a_miss_and_a_lost_brick_is_dropped(scene):
    for closed, lifted, outcome in ((0.0, 0.0, 'missed'), (config.BRICK_SIZE[1], 0.0, 'dropped')):
        d, first, _, _ = run_sequence(scene)
        grasp = first[0][1].grasp_posture
        d.feed(gn.ARM_STATUS, status('done', d))
        d.joints(steps=int(config.GRIPPER_TIME_S / 0.1) + 1, arm=grasp, opening=closed)
        d.joints(arm=grasp, opening=lifted)
        (topic, result), = d.feed(gn.ARM_STATUS, status('done', d))
        assert topic == gn.GRASP_RESULT and not result.success and result.outcome == outcome, result.reason


def failure_of(d):
    results = [m for t, m in d.out if t == gn.GRASP_RESULT]
    assert len(results) == 1 and gn.ARM_TRAJECTORY not in d.topics()
    assert not results[0].success
    return results[0]


def test_failed_or_malformed_foveation_results_give_failure_results(scene):
    d = Driver(gn.GraspSequence(scene['model']))
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, 0.1, 0.5, success=False))
    assert failure_of(d).outcome == 'foveation_failed'
    for pan, tilt in ((math.nan, 0.5), (0.1, math.inf)):
        d = Driver(gn.GraspSequence(scene['model']))
        d.joints()
        d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, pan, tilt))
        result = failure_of(d)
        assert result.outcome == 'rejected' and 'non-finite' in result.reason
    # fields the recall does not use are checked as well: a malformed result is not acted on
    broken = [('target', lambda m: setattr(m, 'target_left', [math.nan, 1.0]), 'non-finite target (nan, 1'),
              ('vergence', lambda m: setattr(m, 'vergence', math.inf), 'or vergence inf'),
              ('empty image', lambda m: setattr(m.foveated_image, 'width', 0), 'empty image (0x'),
              ('short data', lambda m: setattr(m.foveated_image, 'data', bytes(10)), '10 bytes of data'),
              ('16UC1 image', lambda m: setattr(m.foveated_image, 'encoding', '16UC1'), "encoding '16UC1'")]
    for what, damage, reason in broken:
        d = Driver(gn.GraspSequence(scene['model']))
        d.joints()
        msg = foveation_result(d.t, 0.1, 0.5)
        damage(msg)
        d.feed(gn.FOVEATION_RESULT, msg)
        result = failure_of(d)
        assert result.outcome == 'rejected' and reason in result.reason, (what, result.reason)
    # another colour's result is not the brick: ignored, the node stays idle
    d = Driver(gn.GraspSequence(scene['model']))
    d.joints()
    assert d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, 0.1, 0.5, colour='blue')) == []
    assert d.step.phase == 'idle'


class Log:
    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)

    info = warning = lambda self, text: None


@pytest.mark.parametrize('bad, defect', [
    (lambda s, t: left_image(t, s['image'][:200, :300]), '300 x 200 pixels, the model was trained on 320 x 240'),
    (lambda s, t: left_image(t, s['image'][:, :, 0]), "encoding 'mono8', expected rgb8"),
    (lambda s, t: _with(left_image(t, s['image']), encoding='bgr8'), "encoding 'bgr8', expected rgb8"),
    (lambda s, t: _with(left_image(t, s['image']), step=100), 'step 100 < width 320'),
    (lambda s, t: _with(left_image(t, s['image']), data=s['image'].tobytes()[:1000]), '1000 bytes of data'),
])
def test_a_bad_left_image_is_dropped_with_one_error_and_the_attempt_goes_on(scene, bad, defect):
    log = Log()
    d = Driver(gn.GraspSequence(scene['model'], logger=log))
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    d.joints()
    for _ in range(3):   # a flood: one line, the rest counted
        assert d.feed(gn.LEFT_IMAGE, bad(scene, d.t)) == []
    drops = [e for e in log.errors if 'dropped' in e]
    assert len(drops) == 1 and gn.LEFT_IMAGE in drops[0] and defect in drops[0], log.errors
    assert d.step.phase == 'image' and d.step.drop.counts[gn.LEFT_IMAGE] == 3
    assert [t for t, _ in d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image']))] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]


def _with(msg, **fields):
    for k, v in fields.items():
        setattr(msg, k, v)
    return msg


def test_a_joint_state_whose_arrays_do_not_match_its_names_is_dropped_with_an_error(scene):
    log = Log()
    d = Driver(gn.GraspSequence(scene['model'], logger=log))
    d.joints()
    bad = joint_state(d.t + 0.1)
    bad.position = [0.0, 0.0]
    assert d.feed(gn.JOINT_STATES, bad) == [] and d.step.clock == pytest.approx(d.t)
    bad = joint_state(d.t + 0.1)
    bad.velocity = [0.0] * 3
    d.feed(gn.JOINT_STATES, bad)
    assert any('10 names and 2 position values' in e and gn.JOINT_STATES in e for e in log.errors), log.errors
    assert d.step.drop.counts[gn.JOINT_STATES] == 2


def test_the_image_timeout_still_ends_an_attempt_fed_only_bad_images(scene):
    d = Driver(gn.GraspSequence(scene['model'], image_timeout_s=0.5))
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    for _ in range(8):
        d.joints()
        d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image'][:, :, 0]))
    result = failure_of(d)
    assert result.outcome == 'rejected' and 'no left image' in result.reason


def test_missing_or_damaged_model_fails_the_grasp_and_recovers_when_the_file_appears(scene, tmp_path):
    missing = tmp_path / 'none.npz'
    damaged = tmp_path / 'damaged.npz'
    damaged.write_bytes(b'PK\x03\x04 not really a zip')
    for path in (damaged, missing):
        d = Driver(gn.GraspSequence(path))
        d.joints()
        d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
        result = failure_of(d)
        assert result.outcome == 'no_model' and str(path) in result.reason
    missing.write_bytes(scene['model'].read_bytes())
    d = Driver(d.step if d.step.model_path == str(missing) else gn.GraspSequence(missing))
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    d.joints()
    assert [t for t, _ in d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image']))] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]


def test_rejected_trajectory_timeouts_and_busy(scene):
    d, first, _, _ = run_sequence(scene)
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    busy = [m for t, m in d.out if t == gn.GRASP_RESULT]
    assert len(busy) == 1 and busy[0].outcome == 'busy' and d.step.phase == 'approach'
    # a rejected approach (the arm never moved) is recalled from another unit, RECALLS_PER_GRASP times in all
    units = [first[0][1].winning_unit]
    for k in range(gn.RECALLS_PER_GRASP - 1):
        got = d.feed(gn.ARM_STATUS, status('rejected', d, 'the linear joint path collides with the table'))
        assert [t for t, _ in got] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY] and d.step.phase == 'approach'
        units.append(got[0][1].winning_unit)
        assert got[1][1].header.stamp != first[1][1].header.stamp     # the controller tells them apart
    assert len(set(units)) == gn.RECALLS_PER_GRASP
    (topic, result), = d.feed(gn.ARM_STATUS, status('rejected', d, 'joint 2 outside its limits'))
    assert result.outcome == 'rejected' and 'joint 2' in result.reason and d.step.phase == 'idle'
    assert 'units tried: ' + ', '.join(str(u) for u in units) in result.reason

    d, first, _, _ = run_sequence(scene)
    d.feed(gn.ARM_STATUS, status('done', d))
    d.joints(steps=int(config.GRIPPER_TIME_S / 0.1) + 1, opening=0.02)
    (topic, result), = d.feed(gn.ARM_STATUS, status('aborted', d, 'goal not reached within goal_time 2 s'))
    assert result.outcome == 'aborted' and 'lift trajectory' in result.reason and 'goal_time' in result.reason

    d, first, _, _ = run_sequence(scene)
    got = d.joints(dt=1.0, steps=int(d.step.motion_timeout_s) + 2)
    assert [m.outcome for t, m in got if t == gn.GRASP_RESULT] == ['timeout']

    d = Driver(gn.GraspSequence(scene['model'], image_timeout_s=1.0))
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    got = d.joints(dt=0.3, steps=5)
    result, = [m for t, m in got if t == gn.GRASP_RESULT]
    assert result.outcome == 'rejected' and 'no left image' in result.reason


def test_same_inputs_same_outputs(scene):
    def episode():
        d, first, closed, lifted = run_sequence(scene)
        grasp = first[0][1].grasp_posture
        d.feed(gn.ARM_STATUS, status('done', d))
        d.joints(steps=6, arm=grasp, opening=closed)
        d.feed(gn.ARM_STATUS, status('done', d))
        streams = {}
        for t, m in d.out:
            streams.setdefault(t, []).append(m)
        return streams
    a, b = episode(), episode()
    assert set(a) == set(gn.GraspSequence.outputs)
    assert compare_streams(a, b) == []


def test_an_image_stamped_after_the_result_counts_even_when_it_arrives_first(scene):
    d = Driver(gn.GraspSequence(scene['model']))
    d.joints()
    assert d.feed(gn.LEFT_IMAGE, left_image(d.t - 0.01, scene['image'])) == []
    assert d.feed(gn.LEFT_IMAGE, left_image(d.t + 0.01, scene['image'])) == []
    got = d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    assert [t for t, _ in got] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]


def test_commands_stay_inside_the_joint_limits(scene, monkeypatch):
    step = gn.GraspSequence(scene['model'])
    step._model()
    at_limit = np.array([0.1, -0.5, 1.0, -math.pi, 0.2, math.pi])
    monkeypatch.setattr(step.model, 'predict_postures', lambda pan, tilt, image, **kw: (at_limit, at_limit, 0.5, 3))
    d = Driver(step)
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    got = dict(d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image'])))
    sent = np.array([p.positions for p in got[gn.ARM_TRAJECTORY].points])
    lo, hi = joints.JOINT_LIMITS[:, 0] + gn.LIMIT_MARGIN_RAD, joints.JOINT_LIMITS[:, 1] - gn.LIMIT_MARGIN_RAD
    assert np.all(sent >= lo - 1e-12) and np.all(sent <= hi + 1e-12)
    np.testing.assert_allclose(sent[:, 3], -math.pi + gn.LIMIT_MARGIN_RAD)
    np.testing.assert_allclose(got[gn.GRASP_PLAN].grasp_posture, sent[1])


def test_a_message_that_breaks_the_sequence_ends_the_attempt_not_the_step(scene, monkeypatch):
    step = gn.GraspSequence(scene['model'])
    step._model()

    def broken(pan, tilt, image, **kw):
        raise RuntimeError('singular covariance')

    monkeypatch.setattr(step.model, 'predict_postures', broken)
    d = Driver(step)
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    d.joints()
    (topic, result), = d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image']))
    assert topic == gn.GRASP_RESULT and result.outcome == 'error' and 'RuntimeError' in result.reason
    assert gn.LEFT_IMAGE in result.reason and d.step.phase == 'idle'
    monkeypatch.undo()
    d.joints()
    assert d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt'])) == []
    assert d.step.phase == 'image'


def test_the_recall_takes_the_foveated_pan_tilt_as_it_is(scene):
    """No camera model corrects the gaze (issue 11): the target's remaining offset changes nothing."""
    point = np.array([0.05, -0.22, config.BRICK_SIZE[2] / 2])    # where the scene's brick lies
    off_pan, off_tilt = scene['pan'] + 0.015, scene['tilt'] - 0.01
    _, _, vergence = HEAD.gaze_at(point)
    plans = []
    for target in (point, None):    # the target off the line of sight, and reported on it
        d = Driver(gn.GraspSequence(scene['model']))
        d.joints()
        d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, off_pan, off_tilt, target=target, vergence=vergence))
        plans.append(dict(d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image'])))[gn.GRASP_PLAN])
    np.testing.assert_array_equal(plans[0].grasp_posture, plans[1].grasp_posture)
    model = EyeArmModel.load(scene['model'])
    np.testing.assert_allclose(plans[0].grasp_posture, gn.nearest_postures(*model.predict_postures(
        off_pan, off_tilt, scene['image'])[:2])[1], atol=1e-9)
    assert not hasattr(gn, 'foveated_gaze')


def test_the_descent_takes_the_short_way_round():
    pre = np.array([1.221, 1.143, 2.313, -3.132, 0.302, 0.856])
    grasp = np.array([1.221, 1.381, 2.151, 3.132, 0.38, 0.856])     # wrist roll wrapped to the other side
    p, g = gn.nearest_postures(pre, grasp)
    np.testing.assert_allclose(p, pre, atol=1e-3)
    assert np.max(np.abs(g - p)) < 0.3                              # no full turn of the wrist
    # the same gripper pose but for the margin kept from the roll limit at -pi
    dp, dr = rm.pose_error(rm.forward_kinematics(g), rm.forward_kinematics(grasp))
    assert dp < 0.005 and dr < 3 * gn.LIMIT_MARGIN_RAD
    # a joint whose short way would leave its limits keeps the long way: base yaw is limited to +-170 deg
    pre[0], grasp[0] = 2.9, -2.9
    p, g = gn.nearest_postures(pre, grasp)
    assert g[0] == pytest.approx(-2.9)


def test_the_lift_starts_when_the_fingers_have_closed_and_stopped(scene):
    d, first, _, _ = run_sequence(scene)
    grasp = first[0][1].grasp_posture
    d.feed(gn.ARM_STATUS, status('done', d))
    closing = [0.060, 0.060, 0.050, 0.038, 0.027, 0.02400, 0.02401]
    sent = [d.joints(dt=0.02, arm=grasp, opening=o) for o in closing]
    assert [bool(s) for s in sent] == [False] * 6 + [True]      # moving in, then still: lift
    # fingers that never come to rest are given gripper_close_s
    d, first, _, _ = run_sequence(scene)
    d.feed(gn.ARM_STATUS, status('done', d))
    got = [bool(d.joints(dt=0.1, arm=grasp, opening=0.05 - 0.001 * i)) for i in range(25)]
    assert got.index(True) + 1 == round(d.step.gripper_close_s / 0.1)     # the sample 2 s after "done"


def test_outputs_do_not_depend_on_how_status_and_joint_states_interleave(scene):
    def episode(status_first):
        d, first, closed, lifted = run_sequence(scene)
        grasp, pre = first[0][1].grasp_posture, first[0][1].pre_grasp_posture
        d.joints(steps=3, arm=grasp)
        if status_first:
            d.feed(gn.ARM_STATUS, status('done', d))
            d.joints(arm=grasp)
        else:
            d.joints(arm=grasp)
            d.feed(gn.ARM_STATUS, status('done', d))
        d.joints(steps=4, arm=grasp, opening=closed)
        d.joints(steps=3, arm=pre, opening=closed)
        d.feed(gn.ARM_STATUS, status('done', d))
        streams = {}
        for t, m in d.out:
            streams.setdefault(t, []).append(m)
        return streams
    a, b = episode(True), episode(False)
    assert [m.outcome for m in a[gn.GRASP_RESULT]] == ['grasped']
    assert compare_streams(a, b) == []


def test_a_sim_restart_ends_the_attempt_saying_so_and_the_next_one_runs_on_the_new_clock(scene):
    d, first, _, _ = run_sequence(scene)
    assert [t for t, _ in first] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]
    d.joints(steps=100)   # 10 s into the approach
    old = d.t
    # one stale joint state is dropped, not a restart
    assert d.feed(gn.JOINT_STATES, joint_state(0.4)) == [] and d.step.phase == 'approach'
    d.joints()
    assert d.step.phase == 'approach'
    d.t = 0.4
    got = d.joints(dt=0.02, steps=4)   # the lower clock advances 0.06 s: a restart
    results = [m for t, m in got if t == gn.GRASP_RESULT]
    assert len(results) == 1 and results[0].outcome == 'clock_jump', got
    assert results[0].reason == f'sim clock jumped back from {old + 0.1:.1f} s to {d.t:.1f} s'
    assert d.step.phase == 'idle' and d.step.clock == pytest.approx(d.t)
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    d.joints()
    assert [t for t, _ in d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image']))] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]


def test_expire_ends_the_attempt_in_flight_and_replays_from_its_message(scene):
    from std_msgs.msg import String

    d, _, _, _ = run_sequence(scene)
    assert d.feed(gn.GRASP_EXPIRE, String(data='no result within 120 s of wall-clock time'))[0][1].outcome == 'timeout'
    assert d.step.phase == 'idle' and d.feed(gn.GRASP_EXPIRE, String(data='late')) == []
    assert gn.GRASP_EXPIRE in gn.GraspSequence.inputs and gn.GRASP_EXPIRE in gn.GraspSequence.internal_inputs


def test_the_target_colour_chooses_the_shape_features_colour_gate(scene):
    """A green brick grasped with target_colour green is recalled as the red one with red (same pose)."""
    plans = {}
    from test_grasp_shape_features import recoloured
    from eyehand_foveation.salience import ColourGate
    green = recoloured(scene['image'], ColourGate().hues_['green'])
    for colour, image in (('red', scene['image']), ('green', green)):
        d = Driver(gn.GraspSequence(scene['model'], target_colour=colour))
        d.joints()
        d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt'], colour=colour))
        plans[colour] = dict(d.feed(gn.LEFT_IMAGE, left_image(d.t, image)))[gn.GRASP_PLAN]
    model = EyeArmModel.load(scene['model'])
    np.testing.assert_allclose(model.shape_of(green, 'green'), model.shape_of(scene['image'], 'red'), rtol=0.01)
    np.testing.assert_allclose(plans['green'].grasp_posture, plans['red'].grasp_posture, atol=0.01)
    d = Driver(gn.GraspSequence(scene['model'], target_colour='red'))   # the red gate sees no green brick
    d.joints()
    d.feed(gn.FOVEATION_RESULT, foveation_result(d.t, scene['pan'], scene['tilt']))
    d.feed(gn.LEFT_IMAGE, left_image(d.t, green))
    assert d.step.attempt['recall_distance'] != pytest.approx(plans['red'].recall_distance, rel=1e-3)
    assert not model.shape_of(green, 'red').any()


def test_a_result_before_the_first_arm_joint_state_waits_for_one(scene):
    """Just after start-up the foveation can end before sim_node's joint states reach the node."""
    d = Driver(gn.GraspSequence(scene['model']))
    assert d.feed(gn.FOVEATION_RESULT, foveation_result(0.0, scene['pan'], scene['tilt'])) == []
    assert d.feed(gn.LEFT_IMAGE, left_image(0.05, scene['image'])) == []     # no arm to start from yet
    assert d.step.phase == 'image'
    got = d.joints()
    assert [t for t, _ in got] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]
    np.testing.assert_allclose(got[1][1].points[0].positions, got[0][1].pre_grasp_posture)

    # the image after the first joint state, as usual
    d = Driver(gn.GraspSequence(scene['model']))
    assert d.feed(gn.FOVEATION_RESULT, foveation_result(0.0, scene['pan'], scene['tilt'])) == []
    assert d.joints() == []
    assert [t for t, _ in d.feed(gn.LEFT_IMAGE, left_image(d.t, scene['image']))] == [gn.GRASP_PLAN, gn.ARM_TRAJECTORY]

    # joint states that never name the arm end the wait on the image timeout, saying what is missing
    d = Driver(gn.GraspSequence(scene['model'], image_timeout_s=0.5))
    d.feed(gn.FOVEATION_RESULT, foveation_result(0.0, scene['pan'], scene['tilt']))
    d.feed(gn.LEFT_IMAGE, left_image(0.05, scene['image']))
    head_only = JointState(header=_header(0.1), name=[config.PAN_JOINT, config.TILT_JOINT], position=[0.0, 0.5])
    got = []
    for k in range(1, 10):
        head_only.header = _header(0.1 * k)
        got += d.feed(gn.JOINT_STATES, head_only)
    assert [t for t, _ in got] == [gn.GRASP_RESULT]
    assert got[0][1].outcome == 'rejected' and 'no arm joint state' in got[0][1].reason
