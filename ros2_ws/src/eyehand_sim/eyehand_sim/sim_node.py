"""``sim_node``: the PyBullet world of the eye-hand setup as an rclpy node.

What it publishes and subscribes, its parameters, how it treats bad input and how it keeps real time are in
the package README (eyehand_sim/README.md, "sim_node"); topic names, types and QoS come from
eyehand_common.interfaces.TOPICS. In short: it is the clock (/clock every physics step, paced at
``physics_rate_hz`` per wall second), renders the true cameras in a process of its own (renderer.RenderProcess)
and publishes what a robot's drivers would: images, the nominal camera_info, encoder joint states (no
efforts), and the arm controller's status. Its arm controller checks a trajectory as ros2_controllers'
JointTrajectoryController does, on the message alone, and physics decides what the arm meets. Nothing it
publishes but the images and /sim/scene_state (ground truth, for evaluation) shows the true robot.
"""
import array
import functools
import gc
import math
import os
import time

import numpy as np
from eyehand_common.images import to_image_msg
from eyehand_common.interfaces import (
    ARM_STATUS, ARM_TRAJECTORY, CAMERA_INFO, CLOCK, GRIPPER_COMMANDS, IMAGE, JOINT_STATES, PAN_TILT_COMMANDS,
    SCENE_REQUEST, SCENE_STATE, TOPICS, time_msg,
)
from eyehand_common.log import LogThrottle, short_text
from eyehand_common.node import EyehandNode, ParameterError, non_negative, positive, run
from eyehand_msgs.msg import ArmControllerStatus, ObjectState, SceneState
from geometry_msgs.msg import Point, Pose, Quaternion
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Header

from eyehand_description import config
from .pacing import RateSchedule, RealTimePacer, _period
from .renderer import RenderError, RenderProcess
from .trajectory import (
    MAX_TRAJECTORY_POINTS, CommandRejected, PendingTrajectory, TrajectoryReader, _fmt_deg, num, parse_gripper,
    parse_pan_tilt, parse_trajectory, stamp_text,
)
from .true_robot import TrueRobot
from eyehand_description.urdf_model import OPTICAL_FRAMES

ARM_JOINTS = config.ARM_JOINTS
JOINT_STATE_NAMES = config.JOINT_NAMES
EYES = ('left', 'right')
GC_PAUSE_LOG_S = 0.005       # a garbage collection this long is logged
STALL_LOG_S = 0.03           # a physics timer that comes this much after its last run is logged
MAX_BURST_S = 0.02           # wall s of catch-up steps in one timer callback: commands are handled in between
BODIES_PER_SLICE = 8         # of a scene built between physics steps: about 3 ms of createMultiBody
CHECK_SLICE_S = 0.002        # wall s of trajectory reading per physics timer callback
MAX_SCENE_OBJECTS = 200      # largest num_objects of a scene request (as the num_objects parameter)
LOG_BURST = 10               # log lines per topic at once; then LOG_RATE_HZ, the rest counted
LOG_RATE_HZ = 1.0
MAX_LOG_CHARS = 400          # characters of one log line


def step_towards(current, target, max_step):
    """``current`` moved towards ``target`` by at most ``max_step`` per component."""
    current = np.asarray(current, dtype=float)
    return current + np.clip(np.asarray(target, dtype=float) - current, -max_step, max_step)


def camera_info_msg(head, eye, frame_id):
    """The nominal sensor_msgs/CameraInfo of one eye (the stamp is set per publication)."""
    info = head.camera_info(eye)
    return CameraInfo(header=Header(frame_id=frame_id), height=info['height'], width=info['width'],
                      distortion_model=info['distortion_model'], d=[float(v) for v in info['d']],
                      k=np.asarray(info['k'], dtype=float), r=np.asarray(info['r'], dtype=float),
                      p=np.asarray(info['p'], dtype=float))


# ------------------------------------------------------------------ node
class SimNode(EyehandNode):
    """The world as an rclpy node (see the module docstring)."""

    def __init__(self, middleware_note='', **kwargs):
        super().__init__('sim_node', **kwargs)
        self.middleware_note = middleware_note
        self.world = None
        self.renderer = None
        steps_per_s = 1.0 / config.TIME_STEP
        self.physics_rate_hz = self.declare(
            'physics_rate_hz', steps_per_s,
            f'Physics steps per wall-clock second; each step advances sim time by {config.TIME_STEP:.6g} s, '
            f'so {steps_per_s:g} runs in real time', check=positive)
        self.declare('image_rate_hz', 10.0, 'Stereo image (and camera_info) rate in sim time (Hz); at most one '
                     'render per physics step', check=positive, read_only=False)
        self.declare('joint_state_rate_hz', 50.0, f'{JOINT_STATES} rate in sim time (Hz)', check=positive,
                     read_only=False)
        width = self.declare('image_width', int(config.IMAGE_SIZE[0]), 'Rendered image width (px)',
                             range=(16, 4096))
        height = self.declare('image_height', int(config.IMAGE_SIZE[1]), 'Rendered image height (px)',
                              range=(16, 4096))
        self.declare('pan_tilt_max_speed', 3.0, 'Largest pan and tilt speed of the head (rad/s)', check=positive,
                     read_only=False)
        self.declare('arm_max_velocity', float(config.ARM_MAX_VELOCITY), 'Joint speed (rad/s) timing trajectories '
                     'whose time_from_start are all zero (applies to the next trajectory)', check=positive,
                     read_only=False)
        self.declare('goal_tolerance', 1e-3, 'Largest joint error (rad) for a trajectory to be done',
                     check=positive, read_only=False)
        self.declare('goal_time', 2.0, "Sim seconds after a trajectory's end to come within goal_tolerance before "
                     'it is aborted', check=non_negative, read_only=False)
        self.declare('scene_state_rate_hz', 1.0, f'Ground-truth {SCENE_STATE} rate in sim time (Hz); 0: only at '
                     'start-up and after a scene request', check=non_negative, read_only=False)
        self.seed = self.declare('seed', 0, 'Scene seed at start-up', range=(0, 2**32 - 1))
        self.num_objects = self.declare('num_objects', int(config.NUM_OBJECTS), 'Objects besides the brick at '
                                        'start-up and in scene requests with num_objects 0', range=(0, 200))
        gui = self.declare('gui', False, 'Open the PyBullet GUI')
        self.thread_priority = self.declare(
            'thread_priority', 50, 'SCHED_FIFO priority of the physics thread, as ros2_control\'s controller_manager '
            'gives its control loop (0: the normal scheduler); without the permission (root, CAP_SYS_NICE or an '
            'rtprio limit) a warning and the normal scheduler', range=(0, 99))
        robot = self.declare_robot()
        if self.get_parameter('use_sim_time').value:
            raise ParameterError('sim_node: parameter use_sim_time=True rejected: sim_node is the clock; '
                                 f'it publishes {CLOCK} and runs on wall time')
        self.add_on_set_parameters_callback(self.refuse_sim_time)
        from .world import World  # PyBullet starts only after the parameters are accepted
        try:
            self.world = World(gui=gui, seed=self.seed, num_objects=self.num_objects, image_size=(width, height),
                               robot=robot)
        except RuntimeError as exc:
            raise ParameterError(f'sim_node: parameters seed={self.seed}, num_objects={self.num_objects} '
                                 f'rejected: {exc}') from None
        try:
            self.renderer = RenderProcess(self.world)
            self._start()
        except BaseException:
            self.close_world()
            raise

    def declare_robot(self):
        """The TrueRobot of parameter robot_seed (a string, or an integer as ``-p robot_seed:=3`` gives it)."""
        description = (f'The simulated robot: a non-negative integer seed (default {config.DEFAULT_ROBOT_SEED}) that '
                       'draws a true robot differing from the nominal model (camera rotation, focal length, '
                       'principal point and baseline errors, pan/tilt backlash and motor error, joint-state and '
                       'image noise, lighting per scene, arm joint offsets; logged at start-up), or \'ideal\' (the '
                       'nominal model exactly). The learners never see it: camera_info stays nominal, '
                       f'{JOINT_STATES} are what the encoders report')
        value = self.declare_parameter('robot_seed', config.DEFAULT_ROBOT_SEED, ParameterDescriptor(
            description=description, read_only=True, dynamic_typing=True)).value
        try:
            if type(value) not in (str, int):
                raise ValueError(f"robot seed {value!r} is neither 'ideal' nor a non-negative integer")
            return TrueRobot.parse(str(value))
        except ValueError as exc:
            self.destroy_node()
            raise ParameterError(f'sim_node: parameter robot_seed rejected: {exc}') from None

    def _start(self):
        self.dt = config.TIME_STEP
        self.steps = 0
        self.sim_time = 0.0
        self.pan_tilt_target = np.array(self.world.pan_tilt())
        self.pan_tilt_velocity = np.zeros(2)
        self.path = None
        self.path_stamp = None
        self.path_start = 0.0
        self.pending = None          # the trajectory being read between physics steps
        self.building = self.building_msg = None   # the scene being built between physics steps
        self.scene_request_id = 0    # of the request that made the scene (SceneState.request_id)
        self.last_timer_end = self.last_timer_took = 0.0   # perf_counter s: the physics timer's last run
        self.slowest = (0.0, 'nothing')  # (s, what): the slowest part of the current run
        self.callbacks_between = []  # (topic, s) of the subscription callbacks since
        self.next_frame = None       # (stamp, eyes, world pose) waiting for the render process
        self.frames_dropped = 0
        self.log_throttle = LogThrottle(LOG_BURST, LOG_RATE_HZ)
        self.joint_state_schedule = RateSchedule(self.param('joint_state_rate_hz'), 0.0)
        self.image_schedule = RateSchedule(self.param('image_rate_hz'), 0.0)
        scene_rate = self.param('scene_state_rate_hz')
        self.scene_state_schedule = RateSchedule(scene_rate, _period(scene_rate))

        def publisher(name):
            t = TOPICS[name]
            return self.create_publisher(t.type, t.name, t.qos)

        def subscribe(name, callback, raw=False):
            t = TOPICS[name]
            return self.create_subscription(t.type, t.name, self.guarded(name, callback), t.qos, raw=raw)

        self.image_pubs = {e: publisher(IMAGE[e]) for e in EYES}
        self.info_pubs = {e: publisher(CAMERA_INFO[e]) for e in EYES}
        self.joint_pub = publisher(JOINT_STATES)
        self.clock_pub = publisher(CLOCK)
        self.status_pub = publisher(ARM_STATUS)
        self.scene_pub = publisher(SCENE_STATE)
        subscribe(ARM_TRAJECTORY, self.on_trajectory, raw=True)   # its length is read before rclpy parses it
        subscribe(PAN_TILT_COMMANDS, self.on_pan_tilt)
        subscribe(GRIPPER_COMMANDS, self.on_gripper)
        subscribe(SCENE_REQUEST, self.on_scene_request)
        self.camera_info = {e: camera_info_msg(self.world.head, e, f) for e, f in zip(EYES, OPTICAL_FRAMES)}
        self.publish_scene_state()
        self.wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.pacer = RealTimePacer(self.physics_rate_hz, self.wall_s())
        self.create_timer(1.0 / self.physics_rate_hz, self.on_physics_timer, clock=self.wall_clock)
        self.set_thread_priority()
        self.watch_gc()
        self.get_logger().info(
            f'{self.world.head.width}x{self.world.head.height} images at {self.param("image_rate_hz"):g} Hz, '
            f'physics at {self.physics_rate_hz:g} steps/s, scene seed {self.seed}, {self.num_objects} objects')
        if self.middleware_note:
            self.get_logger().info(self.middleware_note)
        for line in self.world.robot.describe().splitlines():
            self.get_logger().info(line)
        if self.world.lighting is not None:
            self.get_logger().info(f'scene seed {self.seed} {self.world.lighting.describe()}')

    def watch_gc(self):
        """What exists after start-up (modules, rclpy, the world) is frozen out of the garbage collector's
        scans: a generation-2 collection of it paused the physics thread 21 ms (in a fault catalogue run,
        where gaps of 58-120 ms came with no command at all). Pauses that are still long are logged."""
        gc.collect()
        gc.freeze()
        started = {}

        def callback(phase, info):
            if phase == 'start':
                started['t'] = time.perf_counter()
            elif 't' in started:
                took = time.perf_counter() - started.pop('t')
                if took > GC_PAUSE_LOG_S:
                    self.get_logger().warning(f'garbage collection of generation {info["generation"]} paused '
                                              f'physics {took * 1e3:.0f} ms ({info["collected"]} collected)')
        self.gc_callback = callback
        gc.callbacks.append(callback)

    def set_thread_priority(self):
        """Physics, /clock and /joint_states before other processes' work: on 2 cores a flood of messages to the
        other nodes starved this thread for 100 ms and more. The render process started before keeps the normal
        scheduler (and resets it, when it is restarted later)."""
        if self.thread_priority == 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.thread_priority))
        except (PermissionError, OSError, AttributeError) as exc:
            self.get_logger().warning(f'could not give the physics thread SCHED_FIFO priority {self.thread_priority} '
                                      f'({exc}); it runs on the normal scheduler (thread_priority:=0 says so quietly)')

    def refuse_sim_time(self, parameters):
        for p in parameters:
            if p.name == 'use_sim_time' and p.value:
                return SetParametersResult(successful=False,
                                           reason='use_sim_time=True: sim_node is the clock; it runs on wall time')
        return SetParametersResult(successful=True)

    def wall_s(self):
        return self.wall_clock.now().nanoseconds * 1e-9

    def sim_stamp(self):
        return time_msg(self.sim_time)

    # ------------------------------------------------------------ commands
    def publish_status(self, trajectory_stamp, status, reason=''):
        self.status_pub.publish(ArmControllerStatus(header=Header(stamp=self.sim_stamp()),
                                                    trajectory_stamp=trajectory_stamp, status=status, reason=reason))

    def report(self, topic, text, level='error'):
        """One bounded log line about a message on ``topic``, at most LOG_BURST at once and LOG_RATE_HZ after."""
        allowed, suppressed = self.log_throttle.allow(topic)
        if not allowed:
            return
        line = short_text(f'{topic}: {text}', MAX_LOG_CHARS)
        if suppressed:
            line += f' ({suppressed} more on {topic} not logged)'
        # one call site per severity: rclpy refuses a severity change at one call site
        if level == 'warning':
            self.get_logger().warning(line)
        else:
            self.get_logger().error(line)

    def guarded(self, topic, callback):
        """``callback`` that logs, and does not raise, what a message makes go wrong (nothing a peer sends ends the node)."""
        def run(msg):
            start = time.perf_counter()
            try:
                callback(msg)
            except Exception as exc:   # a defect no check foresaw: the message is dropped, the node runs on
                try:
                    self.report(topic, f'message dropped: {type(exc).__name__}: {short_text(exc)}')
                except Exception:
                    pass
            self.callbacks_between.append((topic, time.perf_counter() - start))
        return run

    def reject_trajectory(self, stamp, reason):
        self.report(ARM_TRAJECTORY, f'trajectory {stamp_text(stamp)} rejected: {reason}')
        self.publish_status(stamp, ArmControllerStatus.REJECTED, short_text(reason, MAX_LOG_CHARS))

    def on_trajectory(self, data):
        """A serialised JointTrajectory: refused at once when too long; read, parsed and checked in slices."""
        try:
            reader = TrajectoryReader(data)
        except CommandRejected as exc:
            self.report(ARM_TRAJECTORY, f'trajectory dropped: {exc}')
            return
        if reader.count > MAX_TRAJECTORY_POINTS:
            self.reject_trajectory(reader.stamp, f'{reader.count} points, more than the limit of '
                                                 f'{MAX_TRAJECTORY_POINTS}')
            return
        self.cancel_check(f'replaced by trajectory {stamp_text(reader.stamp)} before its check finished')
        self.pending = PendingTrajectory(reader)
        if self.building is None:   # else checked once the scene is whole
            self.advance_check(time.perf_counter() + CHECK_SLICE_S)

    def cancel_check(self, reason):
        if self.pending is not None:
            self.reject_trajectory(self.pending.stamp, reason)
            self.pending = None

    def advance_check(self, deadline_s):
        """The pending trajectory read and parsed until ``deadline_s``; accepted or rejected once that is done."""
        p = self.pending
        try:
            if not p.reader.read(deadline_s):
                return
            p.start = self.world.arm_joints()
            path = parse_trajectory(p.reader.joint_names, p.reader.points, p.start, self.param('arm_max_velocity'))
        except CommandRejected as exc:
            self.pending = None
            self.reject_trajectory(p.stamp, str(exc))
            return
        self.pending = None
        if self.path is not None:
            self.publish_status(self.path_stamp, ArmControllerStatus.ABORTED,
                                f'replaced by trajectory {stamp_text(p.stamp)}')
        self.path, self.path_stamp, self.path_start = path, p.stamp, self.sim_time
        self.world.start_arm_move()
        self.publish_status(p.stamp, ArmControllerStatus.ACCEPTED)

    def parsed_command(self, topic, parse, data):
        """``parse(data)`` without its warning (logged), or None when rejected (the reason logged)."""
        try:
            *values, warning = parse(data)
        except CommandRejected as exc:
            self.report(topic, str(exc))
            return None
        if warning:
            self.report(topic, warning, 'warning')
        return values

    def on_pan_tilt(self, msg):
        values = self.parsed_command(PAN_TILT_COMMANDS, parse_pan_tilt, msg.data)
        if values is not None:   # the physical target: backlash and motor error of the true robot
            self.pan_tilt_target = np.array(self.world.command_pan_tilt(*values))

    def on_gripper(self, msg):
        values = self.parsed_command(GRIPPER_COMMANDS, parse_gripper, msg.data)
        if values is not None:
            self.world.command_fingers(*values)

    def on_scene_request(self, msg):
        brick = (float(msg.brick_x), float(msg.brick_y), float(msg.brick_yaw))
        if msg.place_brick:
            half = 0.5 * max(config.BRICK_SIZE[:2])
            on_table = (config.TABLE_X[0] + half <= brick[0] <= config.TABLE_X[1] - half
                        and config.TABLE_Y[0] + half <= brick[1] <= config.TABLE_Y[1] - half)
            if not (all(math.isfinite(v) for v in brick) and on_table):
                self.report(SCENE_REQUEST, f'scene request rejected: brick pose ({num(brick[0])}, '
                            f'{num(brick[1])}, {num(brick[2])}) is not finite or not on the table '
                            f'(x in {config.TABLE_X}, y in {config.TABLE_Y} m, {half:.3f} m from the edge)')
                return
        if msg.num_objects > MAX_SCENE_OBJECTS:
            self.report(SCENE_REQUEST, f'scene request rejected: num_objects {msg.num_objects}, more than '
                        f'{MAX_SCENE_OBJECTS}')
            return
        num_objects = int(msg.num_objects) or self.num_objects
        try:
            plan = self.world.plan_scene(int(msg.seed), num_objects, brick if msg.place_brick else None)
        except (RuntimeError, ValueError) as exc:
            self.report(SCENE_REQUEST, f'scene request rejected: {short_text(exc, 200)}; '
                        f'the scene stays seed {self.world.seed}')
            return
        self.cancel_check('scene reset before its check finished')
        # built in slices between physics steps (World.build_scene): rebuilt at once it stalled physics,
        # /clock and /joint_states for 25-33 ms (85 ms seen on a loaded machine)
        self.building = self.world.build_scene(plan, BODIES_PER_SLICE)
        self.building_msg = msg
        next(self.building)          # the world rebuilt with the arm and head at home: commands apply to it
        self.abort_for_reset()

    def build_slice(self):
        """The scene being built: its next bodies; once it is whole, the scene state is published."""
        try:
            next(self.building)
            return
        except StopIteration:
            pass
        msg = self.building_msg
        brick = (msg.brick_x, msg.brick_y, msg.brick_yaw)
        self.building = self.building_msg = None
        self.scene_request_id = int(msg.request_id)
        self.get_logger().info(
            f'scene reset: seed {msg.seed}, {self.world.num_objects} objects'
            + (f', brick at ({num(brick[0])}, {num(brick[1])}, {num(brick[2])})' if msg.place_brick else '')
            + ('' if self.world.lighting is None else f'; {self.world.lighting.describe()}'))
        self.publish_scene_state()

    def abort_for_reset(self):
        if self.path is not None:
            self.publish_status(self.path_stamp, ArmControllerStatus.ABORTED, 'scene reset')
            self.path = None
        self.pan_tilt_target = np.array(self.world.pan_tilt())
        self.pan_tilt_velocity = np.zeros(2)

    # ------------------------------------------------------------- physics
    def on_physics_timer(self):
        """Every physics step wall time says is due, for at most MAX_BURST_S of wall time."""
        start = time.perf_counter()
        since = start - self.last_timer_end
        if since > STALL_LOG_S and self.last_timer_end > 0.0:
            between = sorted(self.callbacks_between, key=lambda c: -c[1])[:3]
            self.get_logger().warning(
                f'physics timer ran {since * 1e3:.0f} ms after its last run ({self.last_timer_took * 1e3:.0f} ms long); '
                f'{len(self.callbacks_between)} callbacks between, longest: '
                + (', '.join(f'{t} {d * 1e3:.1f} ms' for t, d in between) or 'none'), throttle_duration_sec=1.0)
        self.callbacks_between = []
        self.slowest = (0.0, 'nothing')
        try:
            self._physics_timer()
        finally:
            self.last_timer_end = time.perf_counter()
            self.last_timer_took = self.last_timer_end - start
        if self.last_timer_took > STALL_LOG_S:
            took, what = self.slowest
            self.get_logger().warning(f'physics timer run took {self.last_timer_took * 1e3:.0f} ms; its slowest '
                                      f'part: {what} {took * 1e3:.1f} ms', throttle_duration_sec=1.0)

    def timed(self, what, t0):
        """Keep the slowest part of this physics timer run (for the warning of a long run)."""
        took = time.perf_counter() - t0
        if took > self.slowest[0]:
            self.slowest = (took, what)

    def _physics_timer(self):
        t0 = time.perf_counter()
        self.collect_images()
        self.timed('collecting and publishing images', t0)
        now = self.wall_s()
        dropped = self.pacer.dropped
        due = self.pacer.due(now)
        if self.pacer.dropped > dropped:
            self.get_logger().warning(
                f'physics falls behind physics_rate_hz {self.physics_rate_hz:g}: {self.pacer.dropped} steps '
                f'dropped so far (sim time runs slower than asked)', throttle_duration_sec=10.0)
        end = now + MAX_BURST_S
        if self.building is not None:
            self.build_slice()
        for k in range(due):
            self.physics_step()
            self.pacer.done()
            if k + 1 < due and self.wall_s() > end:
                break
        if self.pending is not None and self.building is None:   # behind wall time: the smallest slice
            self.advance_check(time.perf_counter() + (CHECK_SLICE_S if due <= 1 else 0.0))

    def physics_step(self):
        current = self.world.pan_tilt()
        if current[0] != self.pan_tilt_target[0] or current[1] != self.pan_tilt_target[1]:
            max_step = self.param('pan_tilt_max_speed') * self.dt
            moved = self.world.move_head(*step_towards(current, self.pan_tilt_target, max_step))
            self.pan_tilt_velocity = (np.array(moved) - current) / self.dt
        else:
            self.pan_tilt_velocity = np.zeros(2)
        if self.path is not None:
            q, qd = self.path.sample(self.sim_time + self.dt - self.path_start)
            self.world.command_arm(q, qd)
        t0 = time.perf_counter()
        self.world.step(1)
        self.timed('a physics step', t0)
        self.steps += 1
        self.sim_time = self.steps * self.dt
        stamp = self.sim_stamp()
        t0 = time.perf_counter()
        self.clock_pub.publish(ClockMsg(clock=stamp))
        self.timed(f'publishing {CLOCK}', t0)
        if self.path is not None:
            self.check_goal()
        if self.joint_state_schedule.is_due(self.sim_time, self.param('joint_state_rate_hz')):
            t0 = time.perf_counter()
            self.publish_joint_states(stamp)
            self.timed(f'publishing {JOINT_STATES}', t0)
        # a scene half built is neither shown nor reported (a frame is lost to a scene reset)
        if self.image_schedule.is_due(self.sim_time, self.param('image_rate_hz')) and self.building is None:
            self.request_images(stamp)
        if self.scene_state_schedule.is_due(self.sim_time, self.param('scene_state_rate_hz')) \
                and self.building is None:
            self.publish_scene_state()

    def check_goal(self):
        elapsed = self.sim_time - self.path_start
        if elapsed < self.path.duration:
            return
        error = np.abs(self.world.arm_joints() - self.path.goal)
        goal_time = self.param('goal_time')
        if float(error.max()) <= self.param('goal_tolerance'):
            self.publish_status(self.path_stamp, ArmControllerStatus.DONE)
            self.path = None
        elif elapsed > self.path.duration + goal_time:
            j = int(np.argmax(error))
            reason = f'goal not reached within goal_time {goal_time:g} s: {ARM_JOINTS[j]} is {_fmt_deg(error[j])} off'
            self.get_logger().error(f'trajectory {stamp_text(self.path_stamp)} aborted: {reason}')
            self.publish_status(self.path_stamp, ArmControllerStatus.ABORTED, reason)
            self.path = None

    def publish_joint_states(self, stamp):
        names, position, velocity, _ = self.world.joint_states()
        velocity = array.array('d', velocity)
        # the head is set, not driven, in physics (World.move_head): its speed is this node's (physical)
        velocity[-2:] = array.array('d', self.pan_tilt_velocity.tolist())
        self.joint_pub.publish(JointState(header=Header(stamp=stamp), name=names,
                                          position=array.array('d', position), velocity=velocity))

    def request_images(self, stamp):
        """Render the images of this instant in the render process. Physics never waits for it: while a frame
        is still being rendered (a starved render process, a replica building a new scene) this instant's
        pose waits its turn, and a newer one replaces it (the older frame is dropped, with a warning)."""
        eyes = [e for e in EYES if self.image_pubs[e].get_subscription_count() > 0]
        if not eyes:
            self.publish_frame(stamp, {})
            return
        if self.next_frame is not None:
            self.frames_dropped += 1
            self.get_logger().warning(f'rendering falls behind image_rate_hz {self.param("image_rate_hz"):g}: '
                                      f'{self.frames_dropped} frames dropped so far', throttle_duration_sec=10.0)
        self.next_frame = (stamp, eyes, self.world.pose())
        self.send_frame()

    def send_frame(self):
        if self.next_frame is None or self.renderer.busy:
            return
        frame, self.next_frame = self.next_frame, None
        try:
            self.renderer.request(*frame)
        except RenderError as exc:
            self.restart_renderer(exc)

    def collect_images(self):
        try:
            frame = self.renderer.result()
        except RenderError as exc:
            self.restart_renderer(exc)
            return
        if frame is not None:
            self.publish_frame(*frame)
        self.send_frame()

    def restart_renderer(self, exc):
        self.get_logger().error(f'{exc}; starting a new render process (the frame is lost)')
        self.renderer.close()
        self.renderer = RenderProcess(self.world)

    def publish_frame(self, stamp, images):
        for eye, frame in zip(EYES, OPTICAL_FRAMES):
            if eye in images:
                self.image_pubs[eye].publish(to_image_msg(images[eye], stamp, frame))
            info = self.camera_info[eye]
            info.header.stamp = stamp
            self.info_pubs[eye].publish(info)

    def publish_scene_state(self):
        objects, brick_pose = [], None
        for obj in self.world.ground_truth():
            pose = Pose(position=Point(**dict(zip('xyz', map(float, obj['position'])))),
                        orientation=Quaternion(**dict(zip('xyzw', map(float, obj['orientation'])))))
            if obj['name'] == config.BRICK_NAME:
                brick_pose = pose
            objects.append(ObjectState(name=obj['name'], colour=obj['colour'], shape=obj['shape'], pose=pose,
                                       size=np.asarray(obj['size'], dtype=float)))
        self.scene_pub.publish(SceneState(header=Header(stamp=self.sim_stamp(), frame_id='world'),
                                          seed=int(self.world.seed), request_id=self.scene_request_id,
                                          brick_pose=brick_pose, objects=objects,
                                          arm_contacts=int(self.world.arm_contacts)))

    def close_world(self):
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
        if self.world is not None:
            self.world.close()
            self.world = None

    def destroy_node(self):
        if getattr(self, 'gc_callback', None) in gc.callbacks:   # the collections of shutting down are not physics'
            gc.callbacks.remove(self.gc_callback)
        self.close_world()
        return super().destroy_node()


FASTDDS_PROFILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'fastdds_profile.xml')
FASTDDS_SETTINGS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_BUILTIN_TRANSPORTS')


def middleware_profile(environ=os.environ, cwd='.'):
    """The Fast DDS profile sim_node's participant takes (set in ``environ`` before rclpy starts), and why.

    Its 16 MiB shared-memory segment (fastdds_profile.xml) keeps a slow image subscriber from stalling
    physics; a Fast DDS configuration of the user's own (FASTRTPS_DEFAULT_PROFILES_FILE,
    FASTDDS_BUILTIN_TRANSPORTS, DEFAULT_FASTRTPS_PROFILES.xml in the working directory) or another
    middleware is left alone."""
    rmw = environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps_cpp'
    if rmw != 'rmw_fastrtps_cpp':
        return None, f'middleware {rmw}: no Fast DDS profile'
    for name in FASTDDS_SETTINGS:
        if environ.get(name):
            return None, f'{name}={environ[name]} is kept (Fast DDS shared-memory segment as it says; ' \
                         f'the default 512 KiB holds two stereo images)'
    if os.path.exists(os.path.join(cwd, 'DEFAULT_FASTRTPS_PROFILES.xml')):
        return None, 'DEFAULT_FASTRTPS_PROFILES.xml of the working directory is kept'
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = FASTDDS_PROFILE
    return FASTDDS_PROFILE, f'Fast DDS profile {FASTDDS_PROFILE} (16 MiB shared-memory segment)'


def main(args=None):
    note = middleware_profile()[1]
    run(functools.partial(SimNode, middleware_note=note), args)


if __name__ == '__main__':
    main()
