"""``foveation_node``: the saccade loop on topics.

Subscribes ``/stereo/left/image_raw`` and ``/stereo/right/image_raw``
(sensor_msgs/Image rgb8), ``/joint_states`` (pan_joint, tilt_joint) and
the goal topic (std_msgs/String, a colour name). Publishes absolute
[pan, tilt] commands on ``/pan_tilt_controller/commands``
(std_msgs/Float64MultiArray), the gaze with the software vergence on
``/foveation/gaze`` (eyehand_msgs/GazeState) and one
eyehand_msgs/FoveationResult per goal on ``/foveation/result``. Types
and QoS come from the interface contract (:mod:`eyehand_common.interfaces`);
``use_sim_time:=true`` runs the node on sim_node's ``/clock``.

After each command the node waits until the joint states show the head at
the commanded angles and at rest, then for a stereo pair stamped after
that joint state, before re-identifying the target: no fixed sleeps. A
malformed input is dropped with a rate-limited error and the goal goes on;
a goal ends on its settle timeout (input stamps), its wall-clock bound
(``goal_wall_timeout_s``, a timer in the node) or a restarted simulator
(the input clock jumping back), and a controller file the node cannot load
stops it at start-up with one line and exit code 1.

The per-message work is :class:`FoveationStep`, a core step for
:mod:`eyehand_common.replay`: deterministic given its input messages (its
clock is the stamps of the joint states and images, never the wall
clock), so ``eyehand_replay BAG --step foveation --param model_path=...``
reproduces a run recorded with the ``bag_path`` parameter offline.
"""
import math
import os

import numpy as np
from eyehand_msgs.msg import FoveationResult, GazeState
from sensor_msgs.msg import Image
from std_msgs.msg import Float64MultiArray, Header, String

from eyehand_common.images import check_image_msg, from_image_msg, to_image_msg
from eyehand_common.interfaces import (
    FOVEATION_EXPIRE, FOVEATION_GAZE, FOVEATION_GOAL, FOVEATION_RESULT, JOINT_STATES, LEFT_IMAGE, PAN_TILT_COMMANDS,
    RIGHT_IMAGE, TOPICS, stamp_seconds, time_msg,
)
from eyehand_common.io import ModelFileError
from eyehand_common.log import DropLog, log_at, short_text
from eyehand_common.node import StepNode, non_negative, positive, run
from eyehand_common.params import Parameter, defaults, step_keywords
from eyehand_common.replay import ClockRestart, ReplayError

from .controller import FoveationController, default_model_path
from .reidentification import ROW_TOLERANCE_PX, UNCALIBRATED_ROW_TOLERANCE_PX
from .saccade import PRECISE_REGION, ImageObserver, SaccadeLoop, controller_vision

MAX_GOAL_CHARS = 64                # a colour name; a longer goal is malformed and dropped


def _stamp(header):
    return stamp_seconds(header.stamp)


def _stamp_defect(header):
    if not 0 <= header.stamp.nanosec < 1_000_000_000:
        return f'header stamp nanosec {header.stamp.nanosec} outside [0, 1e9)'
    return None


def _absolute_topic(value):
    return None if value.startswith('/') else 'must be an absolute topic name'


def _below_centre_region(value, values):
    region = values['centre_region']
    return None if value == 0 or value < region else f'must be 0 (off) or smaller than centre_region ({region:g})'


PARAMETERS = (
    Parameter('model_path', '', f'Foveation controller file (empty: {default_model_path()}, the one learned on the '
                                'default robot; $EYEHAND_DATA_DIR overrides data/)'),
    Parameter('centre_region', 0.0025, 'Centre region as a fraction of the input image area', check=positive,
              range=(0.0, 1.0)),
    Parameter('max_saccades', 10, 'Saccades before a goal fails', range=(1, 1000)),
    Parameter('settle_tolerance_rad', 0.002, 'Head settled: |joint - command| below this (rad)', check=positive),
    Parameter('settle_velocity_rad_s', 0.02, 'Head settled: |joint velocity| below this (rad/s)', check=positive),
    Parameter('settle_timeout_s', 10.0, 'Fail the goal when the head has not settled and delivered fresh images '
                                        'within this time (s, stamps of the joint states and images)',
              check=positive),
    Parameter('stereo_stamp_tolerance_s', 0.005, 'Left and right images with stamps this close form a stereo pair '
                                                 '(s)', range=(0.0, 1.0)),
    Parameter('goal_topic', FOVEATION_GOAL, 'Goal colour topic (std_msgs/String)', check=_absolute_topic),
    Parameter('goal_wall_timeout_s', 60.0, 'Fail a goal that has no result after this much wall-clock time (s), '
                                           'whatever the inputs and their clock', check=positive, step=False),
    Parameter('clock_jump_tolerance_s', 1.0, 'Input stamps lower than the latest by more than this (s) are a clock '
                                             'jump or a stale message', check=positive),
    Parameter('clock_jump_confirm_s', 0.05, 'Joint states on a lower clock that advance this much (s) are a '
                                            'restarted simulator: the goal in flight fails and the node carries on '
                                            'with the new clock', check=non_negative),
    Parameter('max_row_difference_px', ROW_TOLERANCE_PX, "Largest distance (px) of the target in the right image "
              "from the row the controller file's learned vertical disparity predicts (without one: at least "
              f'{UNCALIBRATED_ROW_TOLERANCE_PX:g} px around the same row)', check=positive),
    Parameter('precise_region', PRECISE_REGION, 'Foveate on towards this smaller centre region before the result '
              '(at most a few more saccades; it succeeds in the centre region all the same; the eye-arm model '
              'learned on this one: train_grasp --precise-region); 0: off, stop at the centre region (the paper)',
              range=(0.0, 1.0), relation=_below_centre_region),
    Parameter('bag_path', '', 'Record the inputs and outputs in the order this node saw them to a new rosbag2 '
                              '(MCAP) bag here, for an exact offline replay (empty: off)', step=False),
)
DEFAULTS = defaults(PARAMETERS)


class FoveationStep:
    """The foveation node's work as a core step (see :mod:`eyehand_common.replay`).

    ``step(topic, msg, t_ns)`` returns the ``(topic, message)`` pairs to
    publish. Timeouts and output stamps come from the stamps of the input
    joint states and images (``t_ns``, the receive time, is not used), so
    the same inputs in the same order give the same outputs.

    A malformed input (an image that is not a whole rgb8 image of the
    camera's size, a joint state whose arrays do not match its names, a
    non-finite gaze, an over-long goal) is dropped with a rate-limited
    error; a goal goes on with the next good message. Input stamps lower
    than the step's clock by more than ``clock_jump_tolerance_s`` are
    dropped too, unless the joint states keep coming on the lower clock
    (advancing ``clock_jump_confirm_s``): then the simulator restarted, the
    goal in flight fails saying so, and the step carries on with the new
    clock. The node's wall-clock bound arrives as a message on
    :data:`FOVEATION_EXPIRE` (``internal_inputs``), so it is in the bag and replays.
    """

    name = 'foveation_node'
    outputs = (PAN_TILT_COMMANDS, FOVEATION_GAZE, FOVEATION_RESULT)
    internal_inputs = (FOVEATION_EXPIRE,)

    def __init__(self, model_path=None, centre_region=DEFAULTS['centre_region'],
                 max_saccades=DEFAULTS['max_saccades'], settle_tolerance_rad=DEFAULTS['settle_tolerance_rad'],
                 settle_velocity_rad_s=DEFAULTS['settle_velocity_rad_s'],
                 settle_timeout_s=DEFAULTS['settle_timeout_s'],
                 stereo_stamp_tolerance_s=DEFAULTS['stereo_stamp_tolerance_s'], goal_topic=DEFAULTS['goal_topic'],
                 logger=None, clock_jump_tolerance_s=DEFAULTS['clock_jump_tolerance_s'],
                 clock_jump_confirm_s=DEFAULTS['clock_jump_confirm_s'],
                 max_row_difference_px=DEFAULTS['max_row_difference_px'],
                 precise_region=DEFAULTS['precise_region']):
        self.model_path = os.fspath(model_path) if model_path else os.fspath(default_model_path())
        self.centre_region = float(centre_region)
        self.precise_region = float(precise_region) or None   # 0: off
        self.max_row_difference_px = float(max_row_difference_px)
        self.max_saccades = int(max_saccades)
        self.settle_tolerance = float(settle_tolerance_rad)
        self.settle_velocity = float(settle_velocity_rad_s)
        self.settle_timeout = float(settle_timeout_s)
        self.stereo_tolerance = float(stereo_stamp_tolerance_s)
        self.jump_tolerance = float(clock_jump_tolerance_s)
        self.goal_topic = goal_topic
        self.logger = logger
        self.drop = DropLog(logger, self.name)
        self.inputs = (LEFT_IMAGE, RIGHT_IMAGE, JOINT_STATES, FOVEATION_EXPIRE, goal_topic)
        # every topic is in the interface contract but a renamed goal topic: it takes the goal's type and QoS
        self.types = {goal_topic: TOPICS[FOVEATION_GOAL].type, FOVEATION_EXPIRE: String}
        self.qos = {goal_topic: TOPICS[FOVEATION_GOAL].qos}
        self.loop = None
        self.goal_id = 0            # counts goals started: the node's wall-clock bound follows it
        self.clock = None           # stamp (s) of the latest joint state or image: the step's clock
        self.jump = ClockRestart(clock_jump_confirm_s)   # joint states on a lower clock, not yet confirmed
        self._forget()
        self.active = False

    def _forget(self):
        """Drop everything seen on the clock so far (a new goal keeps the head's last gaze)."""
        self.images = {'left': None, 'right': None}
        self.gaze = None            # (pan, tilt, stamp) of the last joint state
        self.settled_stamp = None   # stamp of the joint state that showed the head settled
        self.commanded = None
        self.waiting_since = None

    def _log(self, level, text):
        log_at(self.logger, level, text)

    # -- model ------------------------------------------------------------
    def load_model(self):
        """Load the controller; raises ModelFileError naming the file and the command that makes one."""
        model = FoveationController.load(self.model_path)
        vision = controller_vision(model, self.max_row_difference_px)
        if model.vertical_disparity_ is None:
            self._log('warning', f'{self.model_path} has no learned vertical disparity (trained before it was '
                              f'learned): taking the cameras as row-aligned within '
                              f'{vision.max_row_difference_px:g} px; train_foveation makes a file that has one')
        self.loop = SaccadeLoop(model, ImageObserver(model.vergence_geometry_.camera_size, vision),
                                region=self.centre_region, max_saccades=self.max_saccades,
                                precise_region=self.precise_region)
        self._log('info', f'foveation controller {os.path.abspath(self.model_path)} '
                          f'({model.info_.get("samples", "?")} samples, {model.info_.get("epochs", "?")} epochs)')
        return self

    def _try_load_model(self):
        try:
            self.load_model()
        except ModelFileError as exc:
            self._log('error', f'cannot load the foveation controller: {exc}')
            self.loop = None
        return self.loop is not None

    # -- the step -----------------------------------------------------------
    def __call__(self, topic, msg, t_ns):
        if topic == self.goal_topic:
            return self._on_goal(msg)
        if topic == FOVEATION_EXPIRE:
            return self.expire(str(msg.data))
        if topic not in (JOINT_STATES, LEFT_IMAGE, RIGHT_IMAGE):
            return []
        defect = _stamp_defect(msg.header) or (self._joint_state_defect(msg) if topic == JOINT_STATES
                                               else self._image_defect(msg))
        if defect:
            self.drop(topic, defect)
            return []
        out, stamp = [], _stamp(msg.header)
        if self.clock is not None and stamp < self.clock - self.jump_tolerance:
            if topic != JOINT_STATES or not self.jump.confirmed(stamp):
                self.drop(topic, f'stamp {stamp:.3f} s is older than the clock ({self.clock:.3f} s)')
                return []
            out = self._clock_jumped(stamp)
        self.jump.reset()
        self.clock = stamp
        out += self._check_timeout()
        if topic == JOINT_STATES:
            return out + self._on_joint_states(msg)
        return out + self._on_image('left' if topic == LEFT_IMAGE else 'right', msg)

    def expire(self, reason):
        """End the goal in flight with a failure result giving ``reason`` (the node's wall-clock bound)."""
        if not self.active:
            return []
        return self._finish(False, reason)

    def _clock_jumped(self, stamp):
        old = self.clock
        self._log('warning', f'sim clock jumped back from {old:.1f} s to {stamp:.1f} s: '
                             f'the simulator restarted; carrying on with the new clock')
        self.clock = stamp
        out = self._finish(False, f'sim clock jumped back from {old:.1f} s to {stamp:.1f} s') if self.active else []
        self._forget()
        return out

    def _header(self, frame_id=''):
        """Stamped with the input clock, never the wall clock: replays give the same stamps."""
        return Header(stamp=time_msg(0 if self.clock is None else self.clock), frame_id=frame_id)

    # -- checks of arriving messages ------------------------------------------
    def _joint_state_defect(self, msg):
        n = len(msg.name)
        for field in ('position', 'velocity', 'effort'):   # each empty or one value per name (sensor_msgs)
            m = len(getattr(msg, field))
            if m and m != n:
                return f'{n} names and {m} {field} values'
        names = list(msg.name)
        if 'pan_joint' in names and 'tilt_joint' in names and len(msg.position) == n:
            i, j = names.index('pan_joint'), names.index('tilt_joint')
            pan, tilt = float(msg.position[i]), float(msg.position[j])
            if not (math.isfinite(pan) and math.isfinite(tilt)):
                return f'non-finite pan/tilt ({pan}, {tilt})'
        return None

    def _image_defect(self, msg):
        defect = check_image_msg(msg, encodings=('rgb8',))
        if defect is None and self.loop is not None:
            W, H = self.loop.sv.camera_size
            if (int(msg.width), int(msg.height)) != (W, H):
                defect = f'{msg.width} x {msg.height} pixels, expected {W} x {H}'
        return defect

    # -- goal and result --------------------------------------------------
    def _on_goal(self, msg):
        colour = str(msg.data).strip()
        if len(colour) > MAX_GOAL_CHARS or not colour.isprintable():
            self.drop(self.goal_topic, f'goal of {len(msg.data)} characters is no colour name: '
                                       f'{short_text(msg.data, 40)}')
            return []
        out = []
        if self.active:
            out = self._finish(False, f'superseded by a new goal {colour!r}')
        if self.loop is None and not self._try_load_model():
            return out + self._fail_now(colour, f'no foveation controller ({self.model_path})')
        try:
            self.loop.start(colour)
        except ValueError as exc:
            return out + self._fail_now(colour, short_text(str(exc), 200))
        self.active = True
        self.goal_id += 1
        self.commanded = None
        self.settled_stamp = None
        self.waiting_since = None   # from the first stamped input after the goal
        self._log('info', f'goal: foveate the {colour} object')
        return out

    def _fail_now(self, colour, reason):
        self.drop.error('refused goal', f'goal {colour!r} failed: {reason}')   # a flood of bad goals: 1 line/s
        return self._result({'success': False, 'saccade_count': 0, 'goal_colour': colour,
                             'centre_region': self.centre_region, 'target_left': [math.nan] * 2,
                             'target_right': [math.nan] * 2, 'pan': math.nan, 'tilt': math.nan,
                             'vergence': math.nan, 'foveated_image': None})

    def _finish(self, success, reason, result=None):
        self.active = False
        if result is None:
            result = self.loop.result(False, reason, None, *(self.gaze[:2] if self.gaze else (math.nan, math.nan)))
        text = (f'goal {self.loop.colour!r}: {"foveated" if success else "failed"} after '
                f'{result["saccade_count"]} saccades: {reason}')
        if success:
            self._log('info', text)
        else:   # a flood of goals superseding each other: one line a second
            self.drop.error('failed goal', text)
        return self._result(result)

    def _result(self, r):
        image = r.get('foveated_image')
        if image is not None:
            header = self._header('foveated_left')
            image_msg = to_image_msg(np.ascontiguousarray(image), stamp=header.stamp, frame_id=header.frame_id)
        else:
            image_msg = Image(encoding='rgb8')
        msg = FoveationResult(
            header=self._header(), success=bool(r['success']),
            saccade_count=int(r['saccade_count']), goal_colour=str(r['goal_colour']),
            centre_region=float(r['centre_region']), target_left=np.asarray(r['target_left'], dtype=float),
            target_right=np.asarray(r['target_right'], dtype=float), pan=float(r['pan']), tilt=float(r['tilt']),
            vergence=float(r['vergence']), foveated_image=image_msg)
        return [(FOVEATION_RESULT, msg)]

    def _check_timeout(self):
        if not self.active:
            return []
        if self.waiting_since is None:
            self.waiting_since = self.clock
        if self.clock - self.waiting_since > self.settle_timeout:
            what = 'the head did not settle' if self.settled_stamp is None else 'no fresh stereo pair arrived'
            return self._finish(False, f'{what} within {self.settle_timeout:g} s')
        return []

    # -- inputs (checked already) --------------------------------------------
    def _on_joint_states(self, msg):
        names = list(msg.name)
        try:
            i, j = names.index('pan_joint'), names.index('tilt_joint')
        except ValueError:
            return []   # a joint state of other joints only (e.g. the arm)
        if len(msg.position) != len(names):
            return []   # velocities or efforts only
        pan, tilt = float(msg.position[i]), float(msg.position[j])
        stamp = _stamp(msg.header)
        velocity = msg.velocity if len(msg.velocity) == len(names) else None
        moving = velocity is not None and max(abs(float(velocity[i])), abs(float(velocity[j]))) > self.settle_velocity
        previous = self.gaze
        self.gaze = (pan, tilt, stamp)
        out = []
        if self.loop is not None:
            out.append((FOVEATION_GAZE, GazeState(header=msg.header, pan=pan, tilt=tilt,
                                                  vergence=float(self.loop.vergence))))
        if not self.active or self.settled_stamp is not None:
            return out
        at_command = self.commanded is None or (abs(pan - self.commanded[0]) <= self.settle_tolerance
                                                and abs(tilt - self.commanded[1]) <= self.settle_tolerance)
        still = previous is not None and abs(pan - previous[0]) <= self.settle_tolerance / 4 \
            and abs(tilt - previous[1]) <= self.settle_tolerance / 4
        if at_command and still and not moving:
            self.settled_stamp = stamp
            out += self._try_step()
        return out

    def _on_image(self, eye, msg):
        self.images[eye] = msg
        return self._try_step()

    # -- the loop ---------------------------------------------------------
    def _try_step(self):
        if not self.active or self.settled_stamp is None:
            return []
        left, right = self.images['left'], self.images['right']
        if left is None or right is None:
            return []
        tl, tr = _stamp(left.header), _stamp(right.header)
        if abs(tl - tr) > self.stereo_tolerance or min(tl, tr) < self.settled_stamp:
            return []
        pan, tilt, _ = self.gaze
        step = self.loop.step((from_image_msg(left).copy(), from_image_msg(right).copy()), pan, tilt)
        if step.done:
            return self._finish(step.success, step.reason, step.result)
        self.commanded = step.command
        self.settled_stamp = None
        self.waiting_since = self.clock
        return [(PAN_TILT_COMMANDS, Float64MultiArray(data=[float(v) for v in step.command]))]


def replay_step(model_path=None, **params):
    """The foveation node's core step with its controller loaded, for ``eyehand_replay --step foveation``;
    the keywords are the node's step parameters (:data:`PARAMETERS`)."""
    step = FoveationStep(**step_keywords(PARAMETERS, {'model_path': model_path or '', **params}))
    try:
        return step.load_model()
    except ModelFileError as exc:
        raise ReplayError(f'foveation: {exc}') from None


class FoveationNode(StepNode):
    """The saccade loop on topics: :class:`FoveationStep` attached to the contract's topics."""

    def __init__(self, **kwargs):
        super().__init__('foveation_node', **kwargs)
        try:
            values = self.declare_table(PARAMETERS)
            self.step = FoveationStep(**{p.name: values[p.name] for p in PARAMETERS if p.step},
                                      logger=self.get_logger())
            bag_path = values['bag_path']
            try:
                self.step.load_model()
            except ModelFileError as exc:
                raise ModelFileError(f'foveation_node: cannot load the foveation controller: {exc}') from None
            self.attach(self.step, bag_path, values['goal_wall_timeout_s'], lambda: self.step.goal_id if self.step.active else None,
                        FOVEATION_EXPIRE)
        except Exception:
            self.destroy_node()
            raise
        if bag_path:
            self.get_logger().info(f'recording inputs and outputs to {bag_path}')


def main(args=None):
    run(FoveationNode, args)


if __name__ == '__main__':
    main()
