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
that joint state, before re-identifying the target: no fixed sleeps.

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
from std_msgs.msg import Float64MultiArray, Header

from eyehand_common.images import from_image_msg, to_image_msg
from eyehand_common.interfaces import TOPICS, stamp_seconds, time_msg
from eyehand_common.io import ModelFileError
from eyehand_common.node import EyehandNode, log_at, positive, run
from eyehand_common.replay import ReplayError, attach_step, step_recorder

from .controller import FoveationController, default_model_path
from .saccade import SaccadeLoop
from .vision import TargetVision

LEFT_IMAGE = '/stereo/left/image_raw'
RIGHT_IMAGE = '/stereo/right/image_raw'
JOINT_STATES = '/joint_states'
GOAL = '/foveation/goal'
PAN_TILT_COMMANDS = '/pan_tilt_controller/commands'
GAZE = '/foveation/gaze'
RESULT = '/foveation/result'


def _stamp(header):
    return stamp_seconds(header.stamp)


class FoveationStep:
    """The foveation node's work as a core step (see :mod:`eyehand_common.replay`).

    ``step(topic, msg, t_ns)`` returns the ``(topic, message)`` pairs to
    publish. Timeouts and output stamps come from the stamps of the input
    joint states and images (``t_ns``, the receive time, is not used), so
    the same inputs in the same order give the same outputs.
    """

    name = 'foveation_node'
    outputs = (PAN_TILT_COMMANDS, GAZE, RESULT)

    def __init__(self, model_path=None, centre_region=0.0025, max_saccades=10, settle_tolerance_rad=0.002,
                 settle_velocity_rad_s=0.02, settle_timeout_s=10.0, stereo_stamp_tolerance_s=0.005,
                 goal_topic=GOAL, logger=None):
        self.model_path = os.fspath(model_path) if model_path else os.fspath(default_model_path())
        self.centre_region = float(centre_region)
        self.max_saccades = int(max_saccades)
        self.settle_tolerance = float(settle_tolerance_rad)
        self.settle_velocity = float(settle_velocity_rad_s)
        self.settle_timeout = float(settle_timeout_s)
        self.stereo_tolerance = float(stereo_stamp_tolerance_s)
        self.goal_topic = goal_topic
        self.logger = logger
        self.inputs = (LEFT_IMAGE, RIGHT_IMAGE, JOINT_STATES, goal_topic)
        # every topic is in the interface contract but a renamed goal topic: it takes the goal's type and QoS
        self.types = {goal_topic: TOPICS[GOAL].type}
        self.qos = {goal_topic: TOPICS[GOAL].qos}
        self.loop = None
        self.images = {'left': None, 'right': None}
        self.gaze = None            # (pan, tilt, stamp) of the last joint state
        self.settled_stamp = None   # stamp of the joint state that showed the head settled
        self.commanded = None
        self.active = False
        self.clock = None           # stamp (s) of the latest joint state or image: the step's clock
        self.waiting_since = None
        self._nan_logged = -math.inf

    def _log(self, level, text):
        log_at(self.logger, level, text)

    # -- model ------------------------------------------------------------
    def load_model(self):
        """Load the controller; raises ModelFileError naming the file."""
        model = FoveationController.load(self.model_path)
        self.loop = SaccadeLoop(model, TargetVision(), self.centre_region, self.max_saccades)
        self._log('info', f'foveation controller {os.path.abspath(self.model_path)} '
                          f'({model.info_.get("samples", "?")} samples, {model.info_.get("epochs", "?")} epochs)')
        return self

    def _try_load_model(self):
        try:
            self.load_model()
        except ModelFileError as exc:
            self._log('error', f'cannot load the foveation controller: {exc} '
                               f'(train one with train_foveation --output {self.model_path})')
            self.loop = None
        return self.loop is not None

    # -- the step -----------------------------------------------------------
    def __call__(self, topic, msg, t_ns):
        if topic == self.goal_topic:
            return self._on_goal(msg)
        if topic not in (JOINT_STATES, LEFT_IMAGE, RIGHT_IMAGE):
            return []
        self.clock = _stamp(msg.header)
        out = self._check_timeout()
        if topic == JOINT_STATES:
            return out + self._on_joint_states(msg)
        return out + self._on_image('left' if topic == LEFT_IMAGE else 'right', msg)

    def _header(self, frame_id=''):
        """Stamped with the input clock, never the wall clock: replays give the same stamps."""
        return Header(stamp=time_msg(0 if self.clock is None else self.clock), frame_id=frame_id)

    # -- goal and result --------------------------------------------------
    def _on_goal(self, msg):
        colour = str(msg.data).strip()
        out = []
        if self.active:
            out = self._finish(False, f'superseded by a new goal {colour!r}')
        if self.loop is None and not self._try_load_model():
            return out + self._fail_now(colour, f'no foveation controller ({self.model_path})')
        try:
            self.loop.start(colour)
        except ValueError as exc:
            return out + self._fail_now(colour, str(exc))
        self.active = True
        self.commanded = None
        self.settled_stamp = None
        self.waiting_since = None   # from the first stamped input after the goal
        self._log('info', f'goal: foveate the {colour} object')
        return out

    def _fail_now(self, colour, reason):
        self._log('error', f'goal {colour!r} failed: {reason}')
        return self._result({'success': False, 'saccade_count': 0, 'goal_colour': colour,
                             'centre_region': self.centre_region, 'target_left': [math.nan] * 2,
                             'target_right': [math.nan] * 2, 'pan': math.nan, 'tilt': math.nan,
                             'vergence': math.nan, 'foveated_image': None})

    def _finish(self, success, reason, result=None):
        self.active = False
        if result is None:
            result = self.loop.result(False, reason, None, *(self.gaze[:2] if self.gaze else (math.nan, math.nan)))
        self._log('info' if success else 'error',
                  f'goal {self.loop.colour!r}: {"foveated" if success else "failed"} after '
                  f'{result["saccade_count"]} saccades: {reason}')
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
        return [(RESULT, msg)]

    def _check_timeout(self):
        if not self.active:
            return []
        if self.waiting_since is None:
            self.waiting_since = self.clock
        if self.clock - self.waiting_since > self.settle_timeout:
            what = 'the head did not settle' if self.settled_stamp is None else 'no fresh stereo pair arrived'
            return self._finish(False, f'{what} within {self.settle_timeout:g} s')
        return []

    # -- inputs -----------------------------------------------------------
    def _on_joint_states(self, msg):
        names = list(msg.name)
        try:
            i, j = names.index('pan_joint'), names.index('tilt_joint')
            pan, tilt = float(msg.position[i]), float(msg.position[j])
        except (ValueError, IndexError):
            return []   # a joint state of other joints only (e.g. the arm)
        if not (math.isfinite(pan) and math.isfinite(tilt)):
            if self.active or self.clock - self._nan_logged > 1.0:   # at most once a second while idle
                self._log('error', f'joint state with non-finite pan/tilt ({pan}, {tilt}): ignored')
                self._nan_logged = self.clock
            return self._finish(False, 'non-finite joint state for pan/tilt') if self.active else []
        stamp = _stamp(msg.header)
        velocity = msg.velocity if len(msg.velocity) == len(names) else None
        moving = velocity is not None and max(abs(float(velocity[i])), abs(float(velocity[j]))) > self.settle_velocity
        previous = self.gaze
        self.gaze = (pan, tilt, stamp)
        out = []
        if self.loop is not None:
            out.append((GAZE, GazeState(header=msg.header, pan=pan, tilt=tilt, vergence=float(self.loop.vergence))))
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
        if not self.active:
            self.images[eye] = msg
            return []
        try:
            image = from_image_msg(msg)
            if msg.encoding != 'rgb8':
                raise ValueError(f'encoding {msg.encoding!r}, expected rgb8')
            W, H = self.loop.sv.camera_size
            if image.shape[:2] != (H, W):
                raise ValueError(f'{image.shape[1]} x {image.shape[0]} pixels, expected {W} x {H}')
        except ValueError as exc:
            self._log('error', f'{eye} image rejected: {exc}')
            return self._finish(False, f'bad {eye} image: {exc}')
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
        step = self.loop.step(from_image_msg(left).copy(), from_image_msg(right).copy(), pan, tilt)
        if step.done:
            return self._finish(step.success, step.reason, step.result)
        self.commanded = step.command
        self.settled_stamp = None
        self.waiting_since = self.clock
        return [(PAN_TILT_COMMANDS, Float64MultiArray(data=[float(v) for v in step.command]))]


def replay_step(model_path=None, centre_region=0.0025, max_saccades=10, settle_tolerance_rad=0.002,
                settle_velocity_rad_s=0.02, settle_timeout_s=10.0, stereo_stamp_tolerance_s=0.005, goal_topic=GOAL):
    """The foveation node's core step with its controller loaded, for ``eyehand_replay --step foveation``;
    the keywords are the node's parameters."""
    step = FoveationStep(model_path, centre_region, max_saccades, settle_tolerance_rad, settle_velocity_rad_s,
                         settle_timeout_s, stereo_stamp_tolerance_s, goal_topic)
    try:
        return step.load_model()
    except ModelFileError as exc:
        raise ReplayError(f'foveation: {exc}') from None


class FoveationNode(EyehandNode):
    """The saccade loop on topics: :class:`FoveationStep` attached to the contract's topics.

    The parameters are read once, at start (read-only): a change during a
    run would not be in the node's bag, and its replay could not match.
    """

    def __init__(self, **kwargs):
        super().__init__('foveation_node', **kwargs)
        self.recorder = None
        try:
            model_path = self.declare('model_path', '', 'Foveation controller file (empty: $EYEHAND_DATA_DIR/'
                                      'foveation_controller.npz, default ./data/)') or default_model_path()
            region = self.declare('centre_region', 0.0025, 'Centre region as a fraction of the input image area',
                                  check=positive, range=(0.0, 1.0))
            max_saccades = self.declare('max_saccades', 10, 'Saccades before a goal fails', range=(1, 1000))
            settle_tolerance = self.declare('settle_tolerance_rad', 0.002,
                                            'Head settled: |joint - command| below this (rad)', check=positive)
            settle_velocity = self.declare('settle_velocity_rad_s', 0.02,
                                           'Head settled: |joint velocity| below this (rad/s)', check=positive)
            settle_timeout = self.declare('settle_timeout_s', 10.0, 'Fail the goal when the head has not settled '
                                          'and delivered fresh images within this time (s, stamps of the joint '
                                          'states and images)', check=positive)
            stereo_tolerance = self.declare('stereo_stamp_tolerance_s', 0.005, 'Left and right images with stamps '
                                            'this close form a stereo pair (s)', range=(0.0, 1.0))
            goal_topic = self.declare('goal_topic', GOAL, 'Goal colour topic (std_msgs/String)',
                                      check=lambda v: None if v.startswith('/') else 'must be an absolute topic name')
            bag_path = self.declare('bag_path', '', 'Record the inputs and outputs in the order this node saw them '
                                    'to a new rosbag2 (MCAP) bag here, for an exact offline replay (empty: off)')
            self.step = FoveationStep(model_path, region, max_saccades, settle_tolerance, settle_velocity,
                                      settle_timeout, stereo_tolerance, goal_topic, logger=self.get_logger())
            self.step._try_load_model()
            self.recorder = step_recorder(bag_path)
            attach_step(self, self.step, recorder=self.recorder)
        except Exception:
            self.destroy_node()
            raise
        if bag_path:
            self.get_logger().info(f'recording inputs and outputs to {bag_path}')

    def destroy_node(self):
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        return super().destroy_node()


def main(args=None):
    run(FoveationNode, args)


if __name__ == '__main__':
    main()
