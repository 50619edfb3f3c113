"""``grasp_node``: foveated brick -> recalled postures -> grasp and lift in the arm controller.

On a successful ``/foveation/result`` (eyehand_msgs/FoveationResult) for
the brick's colour, the node takes the foveated pan/tilt as it is (the
paper's input: no camera model corrects it), takes the first left
camera image stamped at or after the result (the head rests at the
foveated gaze), recalls the pre-grasp and grasp postures with the abstract RNN
(:class:`eyehand_grasp.model.EyeArmModel`), publishes them on
``/grasp/plan`` and sends one trajectory_msgs/JointTrajectory home ->
pre-grasp -> grasp (linear joint paths) on ``/arm_controller/joint_trajectory``.
When the controller reports the trajectory done on ``/arm_controller/status``
(eyehand_msgs/ArmControllerStatus DONE whose ``trajectory_stamp`` is the
trajectory's header stamp) it closes the gripper
(``/gripper_controller/commands``), waits for the fingers, lifts back to the recalled pre-grasp posture and publishes one
eyehand_msgs/GraspResult on ``/grasp/result``. An approach the controller
refuses (its check of the message: the arm never moved) is recalled again with
the units tried so far excluded, so another of the one-to-many model's
solutions wins (RECALLS_PER_GRASP in all); the result counts the recalls and
the refusals. The controller does not look at the scene: the node checks
nothing against it either (it knows no more of the scene than the view). Every failure (a failed or
malformed foveation result, a rejected trajectory, a timeout on the
joint-state clock or on the wall clock, a restarted simulator) is logged and
ends in a failure result; a malformed input message is dropped with a
rate-limited error; the node keeps running. A model file it cannot load
stops it at start-up (one line, exit code 1). Types and QoS come from the
interface contract (:mod:`eyehand_common.interfaces`); ``use_sim_time:=true``
runs the node on sim_node's ``/clock``.

The per-message work is :class:`GraspSequence`, a core step for
:mod:`eyehand_common.replay`: deterministic given its input messages (its
clock is the stamps of ``/joint_states``), so ``eyehand_replay BAG --step
grasp --param model_path=...`` reproduces a run recorded with the
``bag_path`` parameter offline.
"""
import array
import collections
import math
import os

import numpy as np
from builtin_interfaces.msg import Duration
from eyehand_msgs.msg import ArmControllerStatus, GraspPlan, GraspResult
from std_msgs.msg import Float64MultiArray, Header, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from eyehand_common.images import check_image_msg, from_image_msg
from eyehand_common.interfaces import (
    ARM_STATUS, ARM_TRAJECTORY, FOVEATION_RESULT, GRASP_EXPIRE, GRASP_PLAN, GRASP_RESULT, GRIPPER_COMMANDS,
    JOINT_STATES, LEFT_IMAGE, stamp_seconds, time_msg,
)
from eyehand_common.io import ModelFileError
from eyehand_common.log import DropLog, log_at, short_text
from eyehand_common.node import StepNode, non_negative, positive, run
from eyehand_common.params import Parameter, defaults, step_keywords
from eyehand_common.replay import ClockRestart
from eyehand_description import config, joints
from eyehand_foveation.salience import ColourGate

from .model import EyeArmModel
from .paths import default_model_path

# Both fingers pressing on the 24 mm brick leave about 24 mm between the pads;
# an empty grip closes to GRIPPER_CLOSED.
HELD_MIN_OPENING = 0.5 * config.BRICK_SIZE[1]
# a posture right at a limit (the wrist rolls reach +-pi) leaves the controller's tracking error no room
LIMIT_MARGIN_RAD = 0.01
# fingers that moved in by this much and then by less than FINGERS_STILL_M between two joint states
FINGERS_MOVED_M = 0.002
FINGERS_STILL_M = 2e-5
# The lift goes back to the recalled pre-grasp posture, which the training sequences put this far above the
# grasp: the result reports that height (the node has no kinematic model to measure the lift with).
LIFT_HEIGHT_M = config.PRE_GRASP_HEIGHT
RECALLS_PER_GRASP = 3   # an approach the arm controller refuses is recalled again from another unit


STATUS_WORDS = {ArmControllerStatus.ACCEPTED: 'accepted', ArmControllerStatus.DONE: 'done',
                ArmControllerStatus.REJECTED: 'rejected', ArmControllerStatus.ABORTED: 'aborted'}


def _stamp_s(header):
    return stamp_seconds(header.stamp)


def _duration(seconds):
    ns = int(round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _doubles(values):
    """A float64 sequence field's value (array.array 'd') from any array-like, through the buffer."""
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def move_duration(q_from, q_to, max_velocity=config.ARM_MAX_VELOCITY, minimum_s=0.1):
    """Seconds of a linear joint move at ``max_velocity`` on the joint that moves most."""
    delta = float(np.max(np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))))
    return max(minimum_s, delta / max_velocity)


def nearest_postures(pre_grasp, grasp):
    """The pre-grasp and grasp postures as commanded: LIMIT_MARGIN_RAD inside the joint limits, and
    each grasp joint the turn (modulo 2 pi) nearest its pre-grasp value where the limits allow.

    The recall wraps angles into [-pi, pi): a wrist roll near +-pi can come out as -3.13 before
    and +3.13 after the descent, and the linear joint path between them would spin the fingers a
    full turn around the brick. The data collection pairs the postures the same way.
    """
    inner = joints.JOINT_LIMITS + [LIMIT_MARGIN_RAD, -LIMIT_MARGIN_RAD]
    pre = np.clip(pre_grasp, inner[:, 0], inner[:, 1])
    near = pre + joints.wrap_angle(np.asarray(grasp, dtype=float) - pre)
    # a joint whose nearest turn leaves the limits (by more than a wrist roll at +-pi) keeps its value
    fits = (near >= inner[:, 0] - 2 * LIMIT_MARGIN_RAD) & (near <= inner[:, 1] + 2 * LIMIT_MARGIN_RAD)
    grasp = np.clip(np.where(fits, near, grasp), inner[:, 0], inner[:, 1])
    return pre, grasp


def joint_trajectory(postures, start, header, max_velocity=config.ARM_MAX_VELOCITY):
    """A JointTrajectory through ``postures`` from ``start`` (not a point itself): each
    segment a linear joint path timed by :func:`move_duration`."""
    points, t, previous = [], 0.0, np.asarray(start, dtype=float)
    for q in postures:
        q = np.asarray(q, dtype=float)
        t += move_duration(previous, q, max_velocity)
        points.append(JointTrajectoryPoint(positions=_doubles(q), time_from_start=_duration(t)))
        previous = q
    return JointTrajectory(header=header, joint_names=list(config.ARM_JOINTS), points=points)


def _known_colour(value):
    colours = ColourGate().colours
    return None if value.strip() in colours else f'unknown colour {value!r}; known colours: {", ".join(colours)}'


PARAMETERS = (
    Parameter('model_path', '', f'Eye-arm model file (empty: {default_model_path()}; $EYEHAND_DATA_DIR overrides '
                                'the folder)'),
    Parameter('target_colour', 'red', 'Goal colour of the brick: foveation results for it are grasped, and it '
                                      'chooses the colour gate of the shape features', check=_known_colour),
    Parameter('gripper_close_s', 2.0, 'Longest wait for the closing fingers to stop before the lift (s)',
              check=positive),
    Parameter('image_timeout_s', 2.0, 'Fail when no left image comes within this time after the foveation result '
                                      '(s, joint-state clock)', check=positive),
    Parameter('motion_timeout_s', 30.0, 'Fail when the arm controller reports nothing within this time (s, '
                                        'joint-state clock)', check=positive),
    Parameter('attempt_wall_timeout_s', 120.0, 'Fail a grasp attempt that has no result after this much '
                                               'wall-clock time (s), whatever the inputs and their clock',
              check=positive, step=False),
    Parameter('clock_jump_tolerance_s', 1.0, 'Joint states stamped lower than the latest by more than this (s) are '
                                             'a clock jump or a stale message', check=positive),
    Parameter('clock_jump_confirm_s', 0.05, 'Joint states on a lower clock that advance this much (s) are a '
                                            'restarted simulator: the attempt in flight fails and the node '
                                            'carries on with the new clock', check=non_negative),
    Parameter('bag_path', '', 'Record the inputs and outputs in the order this node saw them to a new rosbag2 '
                              '(MCAP) bag here, for an exact offline replay (empty: off)', step=False),
)
DEFAULTS = defaults(PARAMETERS)


class GraspSequence:
    """The grasp node's work as a core step (see :mod:`eyehand_common.replay`).

    ``step(topic, msg, t_ns)`` returns the ``(topic, message)`` pairs to
    publish. Phases: idle -> image (waiting for the left image after a
    successful foveation, and for the first arm joint state when the result
    came before it) -> approach (trajectory to the grasp posture sent)
    -> close (fingers closing) -> lift (trajectory to the pre-grasp posture
    sent) -> idle, with one GraspResult at the end of every attempt.

    A malformed input (a left image that is not a whole rgb8 image, a joint
    state whose arrays do not match its names, a bad stamp) is dropped with
    a rate-limited error and the attempt goes on with the next good one.
    Joint states stamped lower than the clock by more than
    ``clock_jump_tolerance_s`` are dropped, unless they keep coming and
    advance ``clock_jump_confirm_s`` on the lower clock: the simulator
    restarted, the attempt in flight fails (outcome ``clock_jump``) and the
    step carries on with the new clock. The node's wall-clock bound arrives
    on :data:`GRASP_EXPIRE` (``internal_inputs``), so it is in the bag and replays.
    """

    name = 'grasp_node'
    inputs = (FOVEATION_RESULT, LEFT_IMAGE, ARM_STATUS, JOINT_STATES, GRASP_EXPIRE)
    internal_inputs = (GRASP_EXPIRE,)
    types = {GRASP_EXPIRE: String}
    outputs = (ARM_TRAJECTORY, GRIPPER_COMMANDS, GRASP_PLAN, GRASP_RESULT)

    def __init__(self, model_path=None, target_colour=DEFAULTS['target_colour'],
                 gripper_close_s=DEFAULTS['gripper_close_s'], image_timeout_s=DEFAULTS['image_timeout_s'],
                 motion_timeout_s=DEFAULTS['motion_timeout_s'], held_min_opening=HELD_MIN_OPENING,
                 max_velocity=config.ARM_MAX_VELOCITY, logger=None,
                 clock_jump_tolerance_s=DEFAULTS['clock_jump_tolerance_s'],
                 clock_jump_confirm_s=DEFAULTS['clock_jump_confirm_s']):
        self.model_path = os.fspath(model_path) if model_path else os.fspath(default_model_path())
        self.target_colour = target_colour.strip()
        self.gripper_close_s = float(gripper_close_s)
        self.image_timeout_s = float(image_timeout_s)
        self.motion_timeout_s = float(motion_timeout_s)
        self.held_min_opening = float(held_min_opening)
        self.max_velocity = float(max_velocity)
        self.logger = logger
        self.drop = DropLog(logger, self.name)
        self.jump_tolerance = float(clock_jump_tolerance_s)
        self.jump = ClockRestart(clock_jump_confirm_s)   # joint states on a lower clock, not yet confirmed
        self.attempts = 0          # counts attempts started: the node's wall-clock bound follows it
        self.model = None
        self.phase = 'idle'
        self.arm = None            # latest arm joint positions (6,)
        self.opening = None        # latest finger opening (m, both fingers)
        self.clock = None          # latest /joint_states stamp (s): the step's clock
        self.attempt = None
        # a few recent left images: the one after the result may arrive before the result itself
        self.recent_images = collections.deque(maxlen=3)

    # -- logging and messages ----------------------------------------------
    def _log(self, level, text):
        log_at(self.logger, level, text)

    def _header(self, t=None):
        """Stamped at ``t`` s or at the joint-state clock, never the wall clock: replays give the same stamps."""
        t = self.clock if t is None else t
        return Header(stamp=time_msg(0 if t is None else t), frame_id='')

    def _plan_msg(self, a):
        nan6 = np.full(6, math.nan)
        return GraspPlan(
            header=self._header(a.get('recalled_at')),
            pre_grasp_posture=np.asarray(a.get('pre_grasp', nan6), dtype=np.float64),
            grasp_posture=np.asarray(a.get('grasp', nan6), dtype=np.float64),
            recall_distance=float(a.get('recall_distance', math.nan)), winning_unit=int(a.get('winning_unit', -1)))

    def _finish(self, a, success, outcome, reason='', lift_height=0.0, t=None):
        self.phase = 'idle'
        self.attempt = None
        text = f'grasp {outcome}' + (f': {reason}' if reason else '')
        if success:
            self._log('info', text)
        else:   # a flood of refused foveation results: one line a second per outcome
            self.drop.error(outcome, text)
        msg = GraspResult(header=self._header(t), success=bool(success), outcome=outcome, reason=reason,
                          plan=self._plan_msg(a), lift_height=float(lift_height), recalls=len(a.get('tried', ())),
                          refusals=int(a.get('refusals', 0)))
        return [(GRASP_RESULT, msg)]

    # -- the model ----------------------------------------------------------
    def _model(self):
        if self.model is None:
            try:
                self.model = EyeArmModel.load(self.model_path)
            except ModelFileError as exc:
                raise ModelFileError(f'no usable eye-arm model: {exc}') from None
            self._log('info', f'eye-arm model {os.path.abspath(self.model_path)} '
                              f'({self.model.rnn_.n_units} units, camera {self.model.camera_mode}, gaze input {self.model.gaze_input})')
        return self.model

    # -- the step -------------------------------------------------------------
    def __call__(self, topic, msg, t_ns):
        if topic == GRASP_EXPIRE:
            return self.expire(str(msg.data))
        handler = {JOINT_STATES: self._on_joint_states, FOVEATION_RESULT: self._on_foveation,
                   LEFT_IMAGE: self._on_image, ARM_STATUS: self._on_status}.get(topic)
        if handler is None:
            return []
        defect = self._defect(topic, msg)
        if defect:
            self.drop(topic, defect)
            return []
        try:
            return handler(msg)
        except Exception as exc:   # a message that breaks the sequence ends the attempt, not the node
            reason = f'{topic} message could not be used: {type(exc).__name__}: {short_text(str(exc))}'
            if self.attempt is None:
                self._log('error', reason)
                return []
            return self._finish(self.attempt, False, 'error', reason)

    def expire(self, reason):
        """End the attempt in flight with a failure result (outcome ``timeout``) giving ``reason``."""
        if self.attempt is None:
            return []
        return self._finish(self.attempt, False, 'timeout', reason)

    def _defect(self, topic, msg):
        stamp = msg.header.stamp
        if not 0 <= stamp.nanosec < 1_000_000_000:
            return f'header stamp nanosec {stamp.nanosec} outside [0, 1e9)'
        if topic == JOINT_STATES:
            n = len(msg.name)
            for field in ('position', 'velocity', 'effort'):   # each empty or one value per name (sensor_msgs)
                m = len(getattr(msg, field))
                if m and m != n:
                    return f'{n} names and {m} {field} values'
        elif topic == LEFT_IMAGE:
            defect = check_image_msg(msg, encodings=('rgb8',))
            if defect is None and self.model is not None:
                width, height = self.model.image_settings_['image_size']
                if (int(msg.width), int(msg.height)) != (width, height):
                    defect = f'{msg.width} x {msg.height} pixels, the model was trained on {width} x {height}'
            return defect
        return None

    def _on_joint_states(self, msg):
        names = list(msg.name)
        position = np.asarray(msg.position, dtype=float)
        if len(position) != len(names):
            return []   # velocities or efforts only
        stamp, out = _stamp_s(msg.header), []
        if self.clock is not None and stamp < self.clock - self.jump_tolerance:
            if not self.jump.confirmed(stamp):
                self.drop(JOINT_STATES, f'stamp {stamp:.3f} s is older than the clock ({self.clock:.3f} s)')
                return []
            old, self.clock = self.clock, stamp
            self._log('warning', f'sim clock jumped back from {old:.1f} s to {stamp:.1f} s: the simulator '
                                 f'restarted; carrying on with the new clock')
            self.arm = self.opening = None
            self.recent_images.clear()
            if self.attempt is not None:
                out = self._finish(self.attempt, False, 'clock_jump',
                                   f'sim clock jumped back from {old:.1f} s to {stamp:.1f} s')
        self.jump.reset()
        index = {n: i for i, n in enumerate(names)}
        if all(n in index for n in config.ARM_JOINTS):
            arm = position[[index[n] for n in config.ARM_JOINTS]]
            if np.all(np.isfinite(arm)):
                self.arm = arm
        if all(n in index for n in config.GRIPPER_JOINTS):
            self.opening = float(sum(position[index[n]] for n in config.GRIPPER_JOINTS))
        self.clock = stamp
        return out + self._advance()

    def _on_foveation(self, msg):
        a = {'goal_colour': short_text(str(msg.goal_colour), 64)}
        if str(msg.goal_colour) != self.target_colour:
            self._log('info', f'foveation result for {short_text(str(msg.goal_colour), 40)}: not the brick '
                              f'({self.target_colour}), ignored')
            return []
        if self.phase != 'idle':
            return self._refuse(a, 'busy', f'a grasp is in progress ({self.phase})')
        if not msg.success:
            return self._finish(a, False, 'foveation_failed',
                                f'foveation did not succeed after {int(msg.saccade_count)} saccades')
        gaze = (float(msg.pan), float(msg.tilt))
        if not all(math.isfinite(v) for v in gaze):
            return self._finish(a, False, 'rejected', f'foveation result with non-finite gaze pan={gaze[0]} '
                                                      f'tilt={gaze[1]}')
        # the fields the recall does not use are checked too: a result that is malformed is not acted on
        target = [float(v) for v in (*msg.target_left, *msg.target_right)]
        if not (all(math.isfinite(v) for v in target) and math.isfinite(msg.vergence)):
            return self._finish(a, False, 'rejected', 'foveation result with non-finite target ('
                                                      + ', '.join(f'{v:.4g}' for v in target)
                                                      + f') or vergence {msg.vergence:.4g}')
        image = msg.foveated_image    # not used by the recall: checked when one is given
        given = bool(image.encoding) or image.width or image.height or len(image.data)
        defect = check_image_msg(image, encodings=('rgb8',)) if given else None
        if defect is not None:
            return self._finish(a, False, 'rejected', f'foveation result with a malformed foveated image: {defect}')
        try:
            self._model()
        except ModelFileError as exc:
            return self._finish(a, False, 'no_model', str(exc))
        # the end of the foveation: a model on the controller's fixation estimate takes the target's
        # remaining offset from the centre of the input images and the vergence
        centre = self.model.input_centre or (0.0, 0.0)
        offsets = (target[0] - centre[0], target[1] - centre[1], target[2] - centre[0], target[3] - centre[1])
        a.update(pan=gaze[0], tilt=gaze[1], offsets=offsets, vergence=float(msg.vergence),
                 after=_stamp_s(msg.header), since=self.clock)
        self.attempt = a
        self.attempts += 1
        self.phase = 'image'
        if self.arm is None:
            # just started: sim_node's joint states have not reached us yet; the trajectory starts from them
            self._log('info', f'foveation result before the first arm joint state on {JOINT_STATES}: waiting for one')
            return []
        return self._recall_recent()

    def _recall_recent(self):
        for image in self.recent_images:
            if _stamp_s(image.header) >= self.attempt['after']:
                return self._recall(image)
        return []

    def _refuse(self, a, outcome, reason):
        # a refused request must not end the attempt in progress
        self.drop.error(outcome, f'grasp {outcome}: {reason}')
        msg = GraspResult(header=self._header(), success=False, outcome=outcome, reason=reason, plan=self._plan_msg(a), lift_height=0.0)
        return [(GRASP_RESULT, msg)]

    def _on_image(self, msg):
        if self.phase != 'image':
            self.recent_images.append(msg)
            return []
        if _stamp_s(msg.header) < self.attempt['after']:
            return []
        if self.arm is None:
            self.recent_images.append(msg)
            return []
        return self._recall(msg)

    def _recall(self, msg):
        a = self.attempt
        self.recent_images.clear()
        try:
            if msg.encoding != 'rgb8':
                raise ValueError(f'encoding {msg.encoding!r}, expected rgb8')
            image = np.array(from_image_msg(msg))
            shape = self.model.shape_of(image, self.target_colour)     # a refused image ends the attempt here
        except ValueError as exc:
            return self._finish(a, False, 'rejected', f'left image refused: {exc}')
        a.update(image=image, shape=shape, tried=[], recalled_at=_stamp_s(msg.header))
        return self._plan(a)

    def _plan(self, a):
        """Recall postures for the attempt's view (no unit it tried before wins) and send the approach."""
        pre, grasp, distance, unit = self.model.predict_postures(a['pan'], a['tilt'], a['image'], offsets=a['offsets'],
                                                                 colour=self.target_colour, exclude_units=a['tried'],
                                                                 vergence=a['vergence'], shape=a['shape'])
        a['tried'].append(unit)
        a.update(pre_grasp=pre, grasp=grasp, recall_distance=distance, winning_unit=unit)
        if not (np.all(np.isfinite(pre)) and np.all(np.isfinite(grasp)) and math.isfinite(distance)):
            return self._finish(a, False, 'recall_failed', 'the abstract RNN recalled non-finite postures')
        if not (joints.within_limits(pre) and joints.within_limits(grasp)):
            return self._finish(a, False, 'recall_failed', 'recalled postures outside the joint limits')
        pre, grasp = nearest_postures(pre, grasp)
        a.update(pre_grasp=pre, grasp=grasp)
        self._log('info', f'recalled grasp posture {np.round(grasp, 3).tolist()} (unit {unit}, '
                          f'distance {distance:.3f})')
        self.phase = 'approach'
        a['since'] = self.clock
        # stamps from the inputs' stamps, not from when they arrived: a replay of a bag recorded
        # elsewhere (other arrival order) sends the same trajectories; a later recall's a nanosecond on
        trajectory = self._trajectory(a, [pre, grasp], self.arm, a['recalled_at'] + 1e-9 * (len(a['tried']) - 1))
        return [(GRASP_PLAN, self._plan_msg(a)), (ARM_TRAJECTORY, trajectory)]

    def _trajectory(self, a, postures, start, t):
        header = self._header(t)
        # the controller names a trajectory in its status by the header stamp
        a['trajectory_stamp'] = (header.stamp.sec, header.stamp.nanosec)
        return joint_trajectory(postures, start, header, self.max_velocity)

    def _on_status(self, msg):
        word = STATUS_WORDS.get(msg.status)
        if word is None:
            self.drop(ARM_STATUS, f'status {msg.status} unknown')
            return []
        if self.phase not in ('approach', 'lift'):
            return []
        a = self.attempt
        if (msg.trajectory_stamp.sec, msg.trajectory_stamp.nanosec) != a['trajectory_stamp']:
            return []       # about another trajectory
        if word in ('rejected', 'aborted'):
            reason = f': {short_text(str(msg.reason), 200)}' if msg.reason else ''
            if word == 'rejected' and self.phase == 'approach':
                a['refusals'] = a.get('refusals', 0) + 1
            if word == 'rejected' and self.phase == 'approach' and len(a['tried']) < RECALLS_PER_GRASP:
                # the arm never moved: another unit's solution (the model is one-to-many) may be reachable
                self._log('info', f'approach from unit {a["tried"][-1]} rejected{reason}; recalling from another unit')
                return self._plan(a)
            tried = f' (units tried: {", ".join(str(u) for u in a["tried"])})' if len(a.get('tried', ())) > 1 else ''
            return self._finish(a, False, word, f'the arm controller {word} the {self.phase} trajectory{reason}{tried}')
        if word != 'done':
            return []
        if self.phase == 'approach':
            self.phase = 'close'
            a['since'] = self.clock
            a['previous_opening'] = None
            return [(GRIPPER_COMMANDS, Float64MultiArray(
                data=_doubles(np.full(len(config.GRIPPER_JOINTS), config.GRIPPER_CLOSED))))]
        a['opening_after_lift'] = self.opening
        held = self.opening is not None and self.opening >= self.held_min_opening
        if held:
            lift = LIFT_HEIGHT_M
            # stamped when the controller saw the arm up (its status stamp): the planned end was too early
            # when the trajectory reached the controller late, and the arrival time differs in a replay
            return self._finish(a, True, 'grasped', '', lift, t=_stamp_s(msg.header))
        if a.get('closed_on_brick'):
            return self._finish(a, False, 'dropped', f'finger opening {self.opening:.4f} m after the lift')
        return self._finish(a, False, 'missed', f'the fingers closed to {a.get("opening_closed", math.nan):.4f} m: '
                                                f'nothing between them')

    def _advance(self):
        """Time-driven transitions, on the joint-state clock."""
        if self.phase == 'idle' or self.clock is None or self.attempt is None:
            return []
        a = self.attempt
        waited = self.clock - a['since'] if a.get('since') is not None else 0.0
        if a.get('since') is None:
            a['since'] = self.clock
        if self.phase == 'image' and self.arm is not None and self.recent_images:
            recalled = self._recall_recent()     # an image that came before the first arm joint state
            if recalled:
                return recalled
        if self.phase == 'image' and waited > self.image_timeout_s:
            missing = f'arm joint state on {JOINT_STATES}' if self.arm is None else \
                'left image stamped after the foveation result'
            return self._finish(a, False, 'rejected', f'no {missing} within {self.image_timeout_s:g} s')
        if self.phase in ('approach', 'lift') and waited > self.motion_timeout_s:
            return self._finish(a, False, 'timeout', f'the arm controller reported nothing within '
                                                     f'{self.motion_timeout_s:g} s of the {self.phase} trajectory')
        if self.phase == 'close' and self.opening is not None:
            previous, a['previous_opening'] = a.get('previous_opening'), self.opening
            # the fingers have closed when they moved in and stopped (on the brick or on each other);
            # judged on the joint states alone, so the lift starts on the same sample in a replay
            closed = (self.opening <= 2 * config.GRIPPER_OPEN - FINGERS_MOVED_M and previous is not None
                      and abs(self.opening - previous) <= FINGERS_STILL_M)
            if closed or waited >= self.gripper_close_s:
                a['opening_closed'] = self.opening
                a['closed_on_brick'] = self.opening >= self.held_min_opening
                self.phase = 'lift'
                a['since'] = self.clock
                return [(ARM_TRAJECTORY, self._trajectory(a, [a['pre_grasp']], a['grasp'], self.clock))]
        return []


def replay_step(model_path=None, **params):
    """The grasp node's core step, for ``eyehand_replay --step grasp``; the keywords are the node's step
    parameters (:data:`PARAMETERS`)."""
    return GraspSequence(**step_keywords(PARAMETERS, {'model_path': model_path or '', **params}))


class GraspNode(StepNode):
    """The grasp sequence on topics: :class:`GraspSequence` attached to the contract's topics."""

    def __init__(self, **kwargs):
        super().__init__('grasp_node', **kwargs)
        try:
            values = self.declare_table(PARAMETERS)
            self.step = GraspSequence(**{p.name: values[p.name] for p in PARAMETERS if p.step},
                                      logger=self.get_logger())
            bag_path, colour = values['bag_path'], self.step.target_colour
            try:
                self.step._model()
            except ModelFileError as exc:
                raise ModelFileError(f'grasp_node: {exc}') from None
            self.attach(self.step, bag_path, values['attempt_wall_timeout_s'],
                        lambda: None if self.step.attempt is None else self.step.attempts, GRASP_EXPIRE)
        except Exception:
            self.destroy_node()
            raise
        self.get_logger().info(f'grasp node ready: grasping foveated {colour!r} objects'
                               + (f'; recording to {bag_path}' if bag_path else ''))


def main(args=None):
    run(GraspNode, args)


if __name__ == '__main__':
    main()
