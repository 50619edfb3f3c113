"""``foveation_node``: the saccade loop on topics.

Subscribes ``/stereo/left/image_raw`` and ``/stereo/right/image_raw``
(sensor_msgs/Image rgb8), ``/joint_states`` (pan_joint, tilt_joint) and
the goal topic (std_msgs/String, a colour name). Publishes absolute
[pan, tilt] commands on ``/pan_tilt_controller/commands``
(std_msgs/Float64MultiArray), the gaze with the software vergence on
``/foveation/gaze`` (eyehand_msgs/GazeState) and one
eyehand_msgs/FoveationResult per goal on ``/foveation/result``.

After each command the node waits until the joint states show the head at
the commanded angles and at rest, then for a stereo pair stamped after
that joint state, before re-identifying the target: no fixed sleeps.
"""
import math
import os

import numpy as np

from eyehand_common.images import from_image_msg, to_image_msg
from eyehand_common.io import ModelFileError
from eyehand_common.transport import COMMAND, SENSOR_DATA, create_node, run_node

from .controller import FoveationController, default_model_path
from .saccade import SaccadeLoop
from .vision import TargetVision


def _stamp(header):
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _in_range(lo, hi):
    return lambda v: None if lo < v <= hi else f'must be in ({lo}, {hi}]'


class FoveationNode:
    def __init__(self, argv=None):
        node = self.node = create_node('foveation_node', argv)
        try:
            p = node.declare_parameter
            self.model_path = p('model_path', '', 'Foveation controller file (empty: $EYEHAND_DATA_DIR/'
                                'foveation_controller.npz, default ./data/)') or default_model_path()
            self.region = p('centre_region', 0.0025, 'Centre region as a fraction of the input image area',
                            validate=_in_range(0.0, 1.0))
            self.max_saccades = p('max_saccades', 10, 'Saccades before a goal fails',
                                  validate=lambda v: None if v >= 1 else 'must be >= 1')
            self.settle_tolerance = p('settle_tolerance_rad', 0.002, 'Head settled: |joint - command| below this (rad)',
                                      validate=lambda v: None if v > 0 else 'must be > 0')
            self.settle_velocity = p('settle_velocity_rad_s', 0.02, 'Head settled: |joint velocity| below this (rad/s)',
                                     validate=lambda v: None if v > 0 else 'must be > 0')
            self.settle_timeout = p('settle_timeout_s', 10.0, 'Fail the goal when the head has not settled and '
                                    'delivered fresh images within this time (s)',
                                    validate=lambda v: None if v > 0 else 'must be > 0')
            self.stereo_tolerance = p('stereo_stamp_tolerance_s', 0.005, 'Left and right images with stamps this '
                                      'close form a stereo pair (s)', validate=lambda v: None if v >= 0 else 'must be >= 0')
            goal_topic = p('goal_topic', '/foveation/goal', 'Goal colour topic (std_msgs/String)')
        except Exception:
            node.destroy()
            raise
        self.log = node.get_logger()
        self.loop = None
        self._load_model()

        node.create_subscription('sensor_msgs/msg/Image', '/stereo/left/image_raw',
                                 lambda m: self._on_image('left', m), SENSOR_DATA)
        node.create_subscription('sensor_msgs/msg/Image', '/stereo/right/image_raw',
                                 lambda m: self._on_image('right', m), SENSOR_DATA)
        node.create_subscription('sensor_msgs/msg/JointState', '/joint_states', self._on_joint_states, SENSOR_DATA)
        node.create_subscription('std_msgs/msg/String', goal_topic, self._on_goal, COMMAND)
        self.command_pub = node.create_publisher('std_msgs/msg/Float64MultiArray', '/pan_tilt_controller/commands',
                                                 COMMAND)
        self.gaze_pub = node.create_publisher('eyehand_msgs/msg/GazeState', '/foveation/gaze', COMMAND)
        self.result_pub = node.create_publisher('eyehand_msgs/msg/FoveationResult', '/foveation/result', COMMAND)
        node.create_timer(0.05, self._check_timeout)

        self.images = {'left': None, 'right': None}
        self.gaze = None            # (pan, tilt, stamp) of the last joint state
        self.settled_stamp = None   # stamp of the joint state that showed the head settled
        self.commanded = None
        self.active = False
        self.waiting_since = None
        self._nan_logged = -math.inf

    # -- model ------------------------------------------------------------
    def _load_model(self):
        try:
            model = FoveationController.load(self.model_path)
        except ModelFileError as exc:
            self.log.error(f'cannot load the foveation controller: {exc} '
                           f'(train one with train_foveation --output {self.model_path})')
            self.loop = None
            return False
        self.loop = SaccadeLoop(model, TargetVision(), self.region, self.max_saccades)
        self.log.info(f'foveation controller {os.path.abspath(self.model_path)} '
                      f'({model.info_.get("samples", "?")} samples, {model.info_.get("epochs", "?")} epochs)')
        return True

    # -- goal and result --------------------------------------------------
    def _on_goal(self, msg):
        colour = str(msg.data).strip()
        if self.active:
            self._finish(False, f'superseded by a new goal {colour!r}')
        if self.loop is None and not self._load_model():
            self._fail_now(colour, f'no foveation controller ({self.model_path})')
            return
        try:
            self.loop.start(colour)
        except ValueError as exc:
            self._fail_now(colour, str(exc))
            return
        self.active = True
        self.commanded = None
        self.settled_stamp = None
        self.waiting_since = self.node.now()
        self.log.info(f'goal: foveate the {colour} object')

    def _fail_now(self, colour, reason):
        self.log.error(f'goal {colour!r} failed: {reason}')
        self._publish_result({'success': False, 'saccade_count': 0, 'goal_colour': colour,
                              'centre_region': self.region, 'target_left': [math.nan] * 2,
                              'target_right': [math.nan] * 2, 'pan': math.nan, 'tilt': math.nan,
                              'vergence': math.nan, 'foveated_image': None})

    def _finish(self, success, reason, result=None):
        self.active = False
        if result is None:
            result = self.loop.result(False, reason, None, *(self.gaze[:2] if self.gaze else (math.nan, math.nan)))
        (self.log.info if success else self.log.error)(
            f'goal {self.loop.colour!r}: {"foveated" if success else "failed"} after {result["saccade_count"]} '
            f'saccades: {reason}')
        self._publish_result(result)

    def _publish_result(self, r):
        n = self.node
        image = r.get('foveated_image')
        if image is not None:
            image_msg = to_image_msg(n, np.ascontiguousarray(image), frame_id='foveated_left')
        else:
            image_msg = n.new_message('sensor_msgs/msg/Image', encoding='rgb8')
        msg = n.new_message('eyehand_msgs/msg/FoveationResult',
                            header=n.new_message('std_msgs/msg/Header', stamp=n.time_msg(), frame_id=''),
                            success=bool(r['success']), saccade_count=int(r['saccade_count']),
                            goal_colour=str(r['goal_colour']), centre_region=float(r['centre_region']),
                            target_left=np.asarray(r['target_left'], dtype=float),
                            target_right=np.asarray(r['target_right'], dtype=float),
                            pan=float(r['pan']), tilt=float(r['tilt']), vergence=float(r['vergence']),
                            foveated_image=image_msg)
        self.result_pub.publish(msg)

    # -- inputs -----------------------------------------------------------
    def _on_joint_states(self, msg):
        names = list(msg.name)
        try:
            i, j = names.index('pan_joint'), names.index('tilt_joint')
            pan, tilt = float(msg.position[i]), float(msg.position[j])
        except (ValueError, IndexError):
            return  # a joint state of other joints only (e.g. the arm)
        if not (math.isfinite(pan) and math.isfinite(tilt)):
            now = self.node.now()
            if self.active or now - self._nan_logged > 1.0:   # at most once a second while idle
                self.log.error(f'joint state with non-finite pan/tilt ({pan}, {tilt}): ignored')
                self._nan_logged = now
            if self.active:
                self._finish(False, 'non-finite joint state for pan/tilt')
            return
        stamp = _stamp(msg.header)
        velocity = msg.velocity if len(msg.velocity) == len(names) else None
        moving = velocity is not None and max(abs(float(velocity[i])), abs(float(velocity[j]))) > self.settle_velocity
        previous = self.gaze
        self.gaze = (pan, tilt, stamp)
        if self.loop is not None:
            self.gaze_pub.publish(self.node.new_message(
                'eyehand_msgs/msg/GazeState', header=msg.header, pan=pan, tilt=tilt, vergence=self.loop.vergence))
        if not self.active or self.settled_stamp is not None:
            return
        at_command = self.commanded is None or (abs(pan - self.commanded[0]) <= self.settle_tolerance
                                                and abs(tilt - self.commanded[1]) <= self.settle_tolerance)
        still = previous is not None and abs(pan - previous[0]) <= self.settle_tolerance / 4 \
            and abs(tilt - previous[1]) <= self.settle_tolerance / 4
        if at_command and still and not moving:
            self.settled_stamp = stamp
            self._try_step()

    def _on_image(self, eye, msg):
        if not self.active:
            self.images[eye] = msg
            return
        try:
            image = from_image_msg(msg)
            if msg.encoding != 'rgb8':
                raise ValueError(f'encoding {msg.encoding!r}, expected rgb8')
            W, H = self.loop.sv.camera_size
            if image.shape[:2] != (H, W):
                raise ValueError(f'{image.shape[1]} x {image.shape[0]} pixels, expected {W} x {H}')
        except ValueError as exc:
            self.log.error(f'{eye} image rejected: {exc}')
            self._finish(False, f'bad {eye} image: {exc}')
            return
        self.images[eye] = msg
        self._try_step()

    # -- the loop ---------------------------------------------------------
    def _try_step(self):
        if not self.active or self.settled_stamp is None:
            return
        left, right = self.images['left'], self.images['right']
        if left is None or right is None:
            return
        tl, tr = _stamp(left.header), _stamp(right.header)
        if abs(tl - tr) > self.stereo_tolerance or min(tl, tr) < self.settled_stamp:
            return
        pan, tilt, _ = self.gaze
        step = self.loop.step(from_image_msg(left).copy(), from_image_msg(right).copy(), pan, tilt)
        if step.done:
            self._finish(step.success, step.reason, step.result)
            return
        self.commanded = step.command
        self.settled_stamp = None
        self.waiting_since = self.node.now()
        self.command_pub.publish(self.node.new_message('std_msgs/msg/Float64MultiArray',
                                                       data=np.asarray(step.command, dtype=float)))

    def _check_timeout(self):
        if self.active and self.node.now() - self.waiting_since > self.settle_timeout:
            what = 'the head did not settle' if self.settled_stamp is None else 'no fresh stereo pair arrived'
            self._finish(False, f'{what} within {self.settle_timeout:g} s')


def main(argv=None):
    run_node(FoveationNode, argv)


if __name__ == '__main__':
    main()
