"""The PyBullet world of the eye-hand setup, as an in-process API.

One :class:`World` owns one PyBullet client (DIRECT by default, GUI on
request), so several worlds can live in one process. Images are rendered
with PyBullet's EGL renderer or TinyRenderer (``renderer``, see
eyehand_sim.renderer) from the view and projection matrices of
:class:`eyehand_sim.camera_model.StereoHead`, so they agree with the
geometric camera model. The arm is moved along linear joint paths by
position-controlled motors in physics; a brick is held by the fingers'
contact and friction only.

The robot need not be its nominal model: ``World(robot=TrueRobot.draw(seed))``
renders with the true, miscalibrated cameras, varies the lighting per scene
and adds image noise per render, drives the head through backlash and motor
error (:meth:`World.command_pan_tilt`) and reports noisy head angles, and
puts each physical arm joint at the commanded angle plus a small offset
(see eyehand_sim.true_robot). Every angle the World takes or gives for the
arm (command_arm, set_joints, arm_joints, joint_states, path_collides) is a
commanded/reported one; only grasp_pose and rendering show the physical
robot. ``head`` is the nominal camera model (what the robot's owner has),
``true_head`` the real one. The default, the ideal robot, is exactly the
nominal model.
"""
import math
import threading
import time

import cv2
import numpy as np
import pybullet as pb

from eyehand_common.seeds import generator

from eyehand_description import config, joints
from . import robot_model
from eyehand_description import urdf_model
from .camera_model import EYES, StereoHead
from .renderer import connect, disconnect, egl_thread_error
from .true_robot import TrueRobot, normal_noise

_HELD_MIN_FORCE = 0.5   # N of normal force on each finger for the brick to count as held
_GRIP_SETTLE_STEPS = 30     # physics steps after a finger command before the fingers can count as stopped
_FINGER_STOPPED_SPEED = 1e-3   # m/s
_START_CONTACT_SLACK = 1e-4   # m: a path's start contacts may come this much closer (the check's resolution)


def _yaw_quaternion(yaw):
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _quaternion_of(R):
    """xyzw quaternion of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        w = math.sqrt(1.0 + t) / 2.0
        return ((R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w)
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    r = math.sqrt(max(0.0, 1.0 + R[i, i] - R[j, j] - R[k, k]))
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = r / 2.0
    q[j] = (R[j, i] + R[i, j]) / (2 * r)
    q[k] = (R[k, i] + R[i, k]) / (2 * r)
    q[3] = (R[k, j] - R[j, k]) / (2 * r)
    return tuple(q)


def _pose_matrix(position, quaternion):
    T = np.eye(4)
    T[:3, :3] = np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    T[:3, 3] = position
    return T


def _held_brick_in_grasp_frame():
    # grasp frame -> a brick held as grasped: the brick lying on the table under the nominal grasp of it
    held = np.eye(4)
    held[:3, :3] = _pose_matrix([0, 0, 0], _yaw_quaternion(math.pi / 2))[:3, :3]
    held[2, 3] = config.BRICK_SIZE[2] / 2
    return np.linalg.inv(robot_model.grasp_pose((0.0, 0.0, config.BRICK_GRASP_Z), 0.0)) @ held


def _checked_posture(q):
    q = np.asarray(q, dtype=float).reshape(6)
    if not joints.within_limits(q):
        raise ValueError(f'target posture {np.round(q, 4).tolist()} is outside the joint limits')
    return q


def _yaw_of(quaternion):
    x, y, z, w = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class World:
    """Table, arm with gripper, pan-tilt stereo head, the red brick and other objects.

    Parameters
    ----------
    gui : bool
        Open PyBullet's GUI instead of running headless.
    seed : int
        Scene seed for the first :meth:`reset`.
    num_objects : int
        Number of objects besides the brick.
    image_size : (int, int)
        Default (width, height) of rendered images.
    robot : TrueRobot
        The robot as it really is (default: the ideal robot, the nominal model).
    renderer : {'auto', 'egl', 'tiny'} or None
        PyBullet's EGL renderer plugin ('egl': RuntimeError where it does not load), TinyRenderer ('tiny'), or
        EGL where it loads and TinyRenderer elsewhere ('auto'); None: $EYEHAND_RENDERER, default 'tiny'. The
        attribute ``renderer`` is the one used, 'egl' or 'tiny'.
    """

    def __init__(self, gui=False, seed=0, num_objects=config.NUM_OBJECTS, image_size=config.IMAGE_SIZE, robot=None,
                 renderer=None):
        self.gui = bool(gui)
        self.num_objects = self._check_num_objects(num_objects)
        self.robot = TrueRobot.ideal() if robot is None else robot
        self.head = StereoHead(*image_size)
        self.true_head = self.robot.head(*image_size)
        self._heads = {tuple(image_size): self.true_head}
        self._lens = {}
        self._arm_offset = None if self.robot.is_ideal else np.array(self.robot.arm_offsets, dtype=float)
        self._move_error = np.zeros(6)
        self._arm_urdf = self.robot.arm_urdf()
        self._render_counts = (None, {})
        self.renderer, self.client = connect(renderer, self.gui)
        self._objects = {}          # name -> dict(id, colour, shape, size)
        self._steps = 0
        try:
            self.reset(seed)
        except Exception:
            self.close()
            raise

    # ----------------------------------------------------------------- setup
    @staticmethod
    def _check_num_objects(n):
        n = int(n)
        if n < 0:
            raise ValueError(f'num_objects must be >= 0, got {n}')
        return n

    def _pb(self, fn, *args, **kwargs):
        return fn(*args, physicsClientId=self.client, **kwargs)

    def _build_static(self):
        self._pb(pb.setGravity, 0.0, 0.0, config.GRAVITY)
        self._pb(pb.setTimeStep, config.TIME_STEP)
        if self.gui:
            self._pb(pb.configureDebugVisualizer, pb.COV_ENABLE_GUI, 0)
        floor_z = -config.TABLE_HEIGHT
        # The floor is not drawn: in ER_TINY_RENDERER it added ~40 ms a frame at 320 x 240.
        plane = self._pb(pb.createCollisionShape, pb.GEOM_PLANE)
        # The EGL plugin crashes drawing a plane without a visual shape: it gets a speck of one (not drawn either).
        speck = self._pb(pb.createVisualShape, pb.GEOM_BOX, halfExtents=[1e-3] * 3) if self.renderer == 'egl' else -1
        self._scene_thread = threading.get_ident()      # EGL's shapes are made in its GL context's thread only
        self.floor_id = self._pb(pb.createMultiBody, 0, plane, speck, basePosition=[0, 0, floor_z])
        self._pb(pb.changeVisualShape, self.floor_id, -1, rgbaColor=(0, 0, 0, 0))
        half = [config.TABLE_SIZE_XY[0] / 2, config.TABLE_SIZE_XY[1] / 2, config.TABLE_THICKNESS / 2]
        top_col = self._pb(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=half)
        top_vis = self._pb(pb.createVisualShape, pb.GEOM_BOX, halfExtents=half, rgbaColor=config.TABLE_RGBA)
        self.table_id = self._pb(pb.createMultiBody, 0, top_col, top_vis, basePosition=[0, 0, -half[2]])
        self._pb(pb.changeDynamics, self.table_id, -1, lateralFriction=config.OBJECT_FRICTION)

        self.arm_id = self._pb(pb.loadURDF, self._arm_urdf, config.ARM_BASE_XYZ, useFixedBase=True,
                               flags=pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_SELF_COLLISION
                               | pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT)
        self.head_id = self._pb(pb.loadURDF, urdf_model.HEAD_URDF, config.HEAD_PIVOT_XYZ, useFixedBase=True)
        arm_joints = {self._pb(pb.getJointInfo, self.arm_id, j)[1].decode(): j
                      for j in range(self._pb(pb.getNumJoints, self.arm_id))}
        head_joints = {self._pb(pb.getJointInfo, self.head_id, j)[1].decode(): j
                       for j in range(self._pb(pb.getNumJoints, self.head_id))}
        self._arm_idx = [arm_joints[n] for n in config.ARM_JOINTS]
        self._finger_idx = [arm_joints[n] for n in config.GRIPPER_JOINTS]
        self._finger_pair = set(self._finger_idx)
        self._grasp_idx = arm_joints['grasp_frame_joint']
        self._head_visuals = [(v[1], v[7]) for v in self._pb(pb.getVisualShapeData, self.head_id)]
        self._pan_idx = head_joints[config.PAN_JOINT]
        self._tilt_idx = head_joints[config.TILT_JOINT]
        for j in self._finger_idx:
            self._pb(pb.changeDynamics, self.arm_id, j, lateralFriction=config.FINGER_FRICTION,
                     spinningFriction=0.002, frictionAnchor=True)
        # No joint damping: the position motors alone shape the motion.
        for j in range(self._pb(pb.getNumJoints, self.arm_id)):
            self._pb(pb.changeDynamics, self.arm_id, j, jointDamping=0.0, linearDamping=0.0, angularDamping=0.0)

    # ------------------------------------------------------------ the scene
    def reset(self, seed, num_objects=None, brick_pose=None):
        """New scene from ``seed``: brick in the grasp rectangle at a random yaw
        (or at ``brick_pose`` (x, y, yaw) when given), ``num_objects`` others over
        the whole table, none overlapping; arm at home, gripper open, head
        gazing at the table centre."""
        for _ in self.build_scene(self.plan_scene(seed, num_objects, brick_pose)):
            pass
        return self

    def plan_scene(self, seed, num_objects=None, brick_pose=None):
        """Where :meth:`reset` puts what, drawn from ``seed`` without touching the world: a scene that cannot
        be placed raises here (RuntimeError, ValueError) and the current one stays."""
        num_objects = self.num_objects if num_objects is None else self._check_num_objects(num_objects)
        rng = generator(seed, 'scene')
        placed = []   # (x, y, bounding radius)
        bx = rng.uniform(*config.REACHABLE_RECT_X)
        by = rng.uniform(*config.REACHABLE_RECT_Y)
        byaw = rng.uniform(-math.pi, math.pi)
        if brick_pose is not None:   # the other objects keep clear of the brick where it really is
            bx, by, byaw = (float(v) for v in brick_pose)
        sx, sy, sz = config.BRICK_SIZE
        bodies = [('box', config.BRICK_NAME, 'red', config.BRICK_RGBA, (sx, sy, sz), config.BRICK_MASS,
                   config.BRICK_FRICTION, bx, by, byaw)]
        placed.append((bx, by, math.hypot(sx, sy) / 2))
        colours = list(config.OBJECT_COLOURS)
        order = rng.permutation(len(colours))
        lo, hi = config.OBJECT_SIZE_RANGE
        for i in range(num_objects):
            colour = colours[order[i % len(colours)]]
            shape = config.OBJECT_SHAPES[rng.integers(len(config.OBJECT_SHAPES))]
            height = rng.uniform(lo, hi)
            if shape == 'box':
                size = (rng.uniform(lo, hi), rng.uniform(lo, hi), height)
            else:
                d = rng.uniform(lo, hi)
                size = (d, d, height)
            radius = math.hypot(size[0], size[1]) / 2
            x, y = self._free_spot(rng, radius, placed, num_objects)
            placed.append((x, y, radius))
            yaw = rng.uniform(-math.pi, math.pi)
            bodies.append((shape, f'object_{i:02d}', colour, config.OBJECT_COLOURS[colour], size, config.OBJECT_MASS,
                           config.OBJECT_FRICTION, x, y, yaw))
        scene = (int(seed), num_objects, None if brick_pose is None else tuple(float(v) for v in brick_pose))
        return scene, bodies

    def build_scene(self, plan, bodies_per_slice=None):
        """Make the scene :meth:`plan_scene` drew, in slices: a generator that yields after the world is
        rebuilt with the arm and head at home, and then after every ``bodies_per_slice`` bodies (all at once
        when None). Between slices the world may be stepped; it holds the scene's first bodies only."""
        (seed, num_objects, brick_pose), bodies = plan
        # The whole world is rebuilt: removeBody frees neither the collision nor the visual shapes of a
        # body (about 135 kB a scene of 31 objects, never returned; removeCollisionShape refuses a shape
        # a removed body used), resetSimulation frees them all (about 9 ms more per reset).
        self._pb(pb.resetSimulation)
        self._objects = {}
        self._build_static()
        self._steps = 0
        self._held = False
        self.arm_contacts = 0
        self._touching = set()
        self.seed, self.num_objects = seed, num_objects
        self.scene = (seed, num_objects, brick_pose)
        self.lighting = self.robot.lighting(self.seed)
        self._motor_rng = self.robot.noise_generator('motor', self.seed)
        self._reading_rng = self.robot.noise_generator('joint_noise', self.seed)
        self._repeatability_rng = self.robot.noise_generator('arm_repeatability', self.seed)
        self._effort_rng = self.robot.noise_generator('arm_effort', self.seed)
        self._move_error = np.zeros(6)
        self._render_counts = (None, {})

        self._set_arm_state(config.ARM_HOME, config.GRIPPER_OPEN)
        pan, tilt, _ = self.head.gaze_at((0.0, 0.0, 0.0))
        self.set_pan_tilt(pan, tilt)
        for i, (shape, name, colour, rgba, size, mass, friction, x, y, yaw) in enumerate(bodies):
            if bodies_per_slice and i % bodies_per_slice == 0:
                yield i
            if shape == 'box':
                self._add_box(name, colour, rgba, size, mass, friction, x, y, yaw)
            else:
                self._add_cylinder(name, colour, rgba, size, x, y, yaw)

    def _free_spot(self, rng, radius, placed, num_objects, tries=2000):
        m = config.TABLE_MARGIN + radius
        for _ in range(tries):
            x = rng.uniform(config.TABLE_X[0] + m, config.TABLE_X[1] - m)
            y = rng.uniform(config.TABLE_Y[0] + m, config.TABLE_Y[1] - m)
            if all(math.hypot(x - px, y - py) >= radius + pr + config.OBJECT_CLEARANCE for px, py, pr in placed):
                return x, y
        raise RuntimeError(f'could not place object {len(placed)} without overlap after {tries} tries; '
                           f'use fewer than {num_objects} objects')

    def _add_box(self, name, colour, rgba, size, mass, friction, x, y, yaw):
        half = [s / 2 for s in size]
        col = self._pb(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=half)
        vis = self._pb(pb.createVisualShape, pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        self._add_body(name, colour, 'box', size, mass, friction, col, vis, x, y, yaw)

    def _add_cylinder(self, name, colour, rgba, size, x, y, yaw):
        r, h = size[0] / 2, size[2]
        col = self._pb(pb.createCollisionShape, pb.GEOM_CYLINDER, radius=r, height=h)
        vis = self._pb(pb.createVisualShape, pb.GEOM_CYLINDER, radius=r, length=h, rgbaColor=rgba)
        self._add_body(name, colour, 'cylinder', size, config.OBJECT_MASS, config.OBJECT_FRICTION, col, vis, x, y, yaw)

    def _add_body(self, name, colour, shape, size, mass, friction, col, vis, x, y, yaw):
        body = self._pb(pb.createMultiBody, mass, col, vis, basePosition=[x, y, size[2] / 2],
                        baseOrientation=_yaw_quaternion(yaw))
        self._pb(pb.changeDynamics, body, -1, lateralFriction=friction, spinningFriction=0.001, rollingFriction=0.0)
        self._objects[name] = {'id': body, 'colour': colour, 'shape': shape, 'size': tuple(float(s) for s in size)}

    def object_ids(self):
        """name -> PyBullet body id (the values in a segmentation image)."""
        return {name: obj['id'] for name, obj in self._objects.items()}

    def place_object(self, name, x, y, yaw):
        """Put an object (or the brick) upright on the table at (x, y) with ``yaw``, at rest."""
        if name not in self._objects:
            raise KeyError(f'no object {name!r}; objects are {", ".join(self._objects)}')
        obj = self._objects[name]
        self._pb(pb.resetBasePositionAndOrientation, obj['id'], [x, y, obj['size'][2] / 2], _yaw_quaternion(yaw))
        self._pb(pb.resetBaseVelocity, obj['id'], [0, 0, 0], [0, 0, 0])

    def place_brick(self, x, y, yaw):
        self.place_object(config.BRICK_NAME, x, y, yaw)

    def hold_brick(self):
        """Start a training cycle with the brick in the hand (a set-up step, as the paper's robot began each
        cycle holding the brick it had just put down and picked up): the brick between the fingertips as a
        grasp holds it, the fingers on it and closing, then GRIPPER_TIME_S of physics. True when the fingers
        hold it."""
        brick = self._objects[config.BRICK_NAME]['id']
        T = self.grasp_pose() @ _GRASP_FROM_HELD_BRICK
        self._pb(pb.resetBasePositionAndOrientation, brick, T[:3, 3].tolist(), _quaternion_of(T[:3, :3]))
        self._pb(pb.resetBaseVelocity, brick, [0, 0, 0], [0, 0, 0])
        touching = 0.5 * config.BRICK_SIZE[1]
        for j in self._finger_idx:
            self._pb(pb.resetJointState, self.arm_id, j, touching, 0.0)
        # held as a closed grip holds it (GRIPPER_SQUEEZE inside where the brick stops the fingers): commanding
        # both fingers shut from the brick's faces lets the pair drift to one side (11 mm seen)
        self.command_fingers(touching - config.GRIPPER_SQUEEZE, touching - config.GRIPPER_SQUEEZE)
        self.step(int(config.GRIPPER_TIME_S / config.TIME_STEP))
        return self.brick_held()

    def object_pose(self, name):
        """(position (3,), quaternion xyzw (4,)) of an object."""
        pos, quat = self._pb(pb.getBasePositionAndOrientation, self._objects[name]['id'])
        return np.array(pos), np.array(quat)

    def brick_pose(self):
        """(position (3,), yaw of the brick's long axis about z)."""
        pos, quat = self.object_pose(config.BRICK_NAME)
        return pos, _yaw_of(quat)

    def ground_truth(self):
        """Every object: dicts {name, colour, shape, position, orientation (quat xyzw), size}."""
        out = []
        for name, obj in self._objects.items():
            pos, quat = self.object_pose(name)
            out.append({'name': name, 'colour': obj['colour'], 'shape': obj['shape'], 'position': pos,
                        'orientation': quat, 'size': np.array(obj['size'])})
        return out

    # ------------------------------------------------------------- joints
    @property
    def time(self):
        """Simulated seconds since the last reset."""
        return self._steps * config.TIME_STEP

    def _physical(self, q):
        """Physical arm joint angles of commanded/reported ones (offsets and this move's repeatability error)."""
        return q if self._arm_offset is None else np.asarray(q, dtype=float) + self._arm_offset + self._move_error

    def _encoders(self, q_physical):
        """What the arm's encoders report of physical joint angles: the repeatability error of a move is where
        the joint settles, which its encoder does not see."""
        q_physical = np.asarray(q_physical, dtype=float)
        return q_physical if self._arm_offset is None else q_physical - self._arm_offset - self._move_error

    def start_arm_move(self):
        """A new arm move begins (a trajectory accepted, :meth:`move_arm`): where each joint will really settle
        is drawn anew, the robot's per-move repeatability error (normal, cut at 3 sd; none on the ideal
        robot)."""
        sd = self.robot.arm_repeatability_sd
        if sd > 0.0:
            self._move_error = np.clip(self._repeatability_rng.normal(0.0, sd, 6), -3 * sd, 3 * sd)

    def _set_arm_state(self, q, finger):
        for j, v in zip(self._arm_idx, self._physical(q)):
            self._pb(pb.resetJointState, self.arm_id, j, float(v), 0.0)
        for j in self._finger_idx:
            self._pb(pb.resetJointState, self.arm_id, j, float(finger), 0.0)
        self._arm_target = np.array(q, dtype=float)
        self._finger_command = [float(finger)] * 2
        self._finger_targets = list(self._finger_command)
        self._grip_steps = None
        self._apply_motors(self._arm_target)

    def _apply_motors(self, q, qd=None):
        self._pb(pb.setJointMotorControlArray, self.arm_id, self._arm_idx, pb.POSITION_CONTROL,
                 targetPositions=list(self._physical(q)), targetVelocities=[0.0] * 6 if qd is None else list(qd),
                 forces=[config.ARM_MAX_TORQUE] * 6, positionGains=[0.3] * 6, velocityGains=[1.0] * 6)
        self._pb(pb.setJointMotorControlArray, self.arm_id, self._finger_idx, pb.POSITION_CONTROL,
                 targetPositions=list(self._finger_targets), forces=[config.GRIPPER_FORCE] * 2,
                 positionGains=[config.FINGER_POSITION_GAIN] * 2, velocityGains=[1.0] * 2)

    def arm_joints(self):
        """Current arm joint positions (6,), as the encoders report them (physical - offset)."""
        return self._encoders([s[0] for s in self._pb(pb.getJointStates, self.arm_id, self._arm_idx)])

    def arm_efforts(self):
        """The arm motors' torque estimates (6,) in N m: the torque each motor applies, plus the robot's reading
        noise (a new draw per call; none on the ideal robot)."""
        efforts = np.array([s[3] for s in self._pb(pb.getJointStates, self.arm_id, self._arm_idx)], dtype=float)
        sd = self.robot.arm_effort_noise_sd
        return efforts + self._effort_rng.normal(0.0, sd, 6) if sd > 0.0 else efforts

    def get_joints(self):
        """name -> position for the arm, gripper, pan and tilt joints."""
        names, positions, _, _ = self.joint_states()
        return dict(zip(names, positions))

    def joint_states(self):
        """(names, positions, velocities, efforts) of the arm, gripper, pan and
        tilt joints, in the order of config.JOINT_NAMES (for sensor_msgs/JointState).
        Positions are the reported ones: arm joints without their offsets, pan and
        tilt from :meth:`reported_pan_tilt` (with a new noise draw per call); the arm's
        efforts are :meth:`arm_efforts`' estimates."""
        names = config.JOINT_NAMES
        states = list(self._pb(pb.getJointStates, self.arm_id, self._arm_idx + self._finger_idx))
        states += list(self._pb(pb.getJointStates, self.head_id, [self._pan_idx, self._tilt_idx]))
        positions = [float(s[0]) for s in states]
        efforts = [float(s[3]) for s in states]
        if not self.robot.is_ideal:
            positions[:6] = [float(v) for v in self._encoders(positions[:6])]
            positions[-2:] = self.reported_pan_tilt()
            efforts[:6] = [float(v) for v in self.arm_efforts()]
        return (list(names), positions, [float(s[1]) for s in states], efforts)

    def command_arm(self, q, qd=None):
        """Set the arm motors' targets without stepping (for a node that steps
        physics itself and interpolates a trajectory); no collision check."""
        q = _checked_posture(q)
        self._arm_target = q
        self._apply_motors(q, None if qd is None else np.asarray(qd, dtype=float).reshape(6))

    def command_fingers(self, left, right):
        """Set the finger motors' targets (m, each finger's joint position)
        without stepping.

        The grip rule: once both fingers have stopped (checked every physics
        step from _GRIP_SETTLE_STEPS steps after the command on), a finger
        that an object stopped more than config.GRIPPER_SQUEEZE short of its
        target is held config.GRIPPER_SQUEEZE inside where it stopped (see
        config for why)."""
        command = [float(left), float(right)]
        lo, hi = config.FINGER_TRAVEL
        if not all(lo <= v <= hi for v in command):
            raise ValueError(f'finger targets {command} m outside the finger travel [{lo:g}, {hi:g}] m')
        self._finger_command = command
        self._finger_targets = list(command)
        self._grip_steps = 0
        self._apply_motors(self._arm_target)

    def command_gripper(self, open=True):
        """Set both fingers' targets without stepping: open, or closed (see
        :meth:`command_fingers` for how a stopped finger grips)."""
        v = config.GRIPPER_OPEN if open else config.GRIPPER_CLOSED
        self.command_fingers(v, v)

    def _update_grip(self):
        self._grip_steps += 1
        if self._grip_steps < _GRIP_SETTLE_STEPS:
            return
        states = self._pb(pb.getJointStates, self.arm_id, self._finger_idx)
        if any(abs(s[1]) >= _FINGER_STOPPED_SPEED for s in states):
            return
        self._finger_targets = [max(config.GRIPPER_CLOSED, s[0] - config.GRIPPER_SQUEEZE)
                                if command < s[0] - config.GRIPPER_SQUEEZE else command
                                for s, command in zip(states, self._finger_command)]
        self._grip_steps = None
        self._apply_motors(self._arm_target)

    def set_joints(self, positions):
        """Teleport joints (name -> position) and hold them there; for tests and data collection."""
        unknown = [n for n in positions if n not in config.JOINT_NAMES]
        if unknown:
            raise KeyError(f'unknown joint(s) {", ".join(unknown)}; joints are {", ".join(config.JOINT_NAMES)}')
        q = self.arm_joints()
        for i, n in enumerate(config.ARM_JOINTS):
            if n in positions:
                q[i] = positions[n]
        finger = positions.get(config.GRIPPER_JOINTS[0], positions.get(config.GRIPPER_JOINTS[1], None))
        if finger is None:
            finger = self._pb(pb.getJointState, self.arm_id, self._finger_idx[0])[0]
        self._set_arm_state(q, finger)
        for n in config.GRIPPER_JOINTS:
            if n in positions:
                self._pb(pb.resetJointState, self.arm_id, self._finger_idx[config.GRIPPER_JOINTS.index(n)], float(positions[n]), 0.0)
        if config.PAN_JOINT in positions or config.TILT_JOINT in positions:
            pan, tilt = self._head_command
            self.set_pan_tilt(positions.get(config.PAN_JOINT, pan), positions.get(config.TILT_JOINT, tilt))

    # ------------------------------------------------------------- the head
    def pan_tilt(self):
        """The physical pan and tilt (where the cameras point; exact, not what the encoders say)."""
        return (float(self._pb(pb.getJointState, self.head_id, self._pan_idx)[0]),
                float(self._pb(pb.getJointState, self.head_id, self._tilt_idx)[0]))

    @staticmethod
    def _clamp_head(pan, tilt):
        return float(np.clip(pan, *config.PAN_LIMITS)), float(np.clip(tilt, *config.TILT_LIMITS))

    def move_head(self, pan, tilt):
        """Put the physical joints at (pan, tilt), clamped to the limits, keeping the command (a controller's
        step towards :meth:`command_pan_tilt`'s target); returns the clamped values."""
        pan, tilt = self._clamp_head(pan, tilt)
        for j, v in ((self._pan_idx, pan), (self._tilt_idx, tilt)):
            self._pb(pb.resetJointState, self.head_id, j, v, 0.0)
            self._pb(pb.setJointMotorControl2, self.head_id, j, pb.POSITION_CONTROL, targetPosition=v, force=50.0)
        return pan, tilt

    def set_pan_tilt(self, pan, tilt):
        """Teleport the head to exactly (pan, tilt), clamped to the unit's limits, no backlash or motor error
        (physical = commanded = reported but for noise); returns the clamped values."""
        pan, tilt = self.move_head(pan, tilt)
        here = np.array([pan, tilt])
        self._head_command = (pan, tilt)     # commanded, = the motor side at rest
        self._head_play = here.copy()        # the output after the backlash alone, at rest
        self._head_target = here.copy()      # where the physical joint goes
        self._head_start = (here.copy(), here.copy())   # (physical, motor side) when the command came
        return pan, tilt

    def command_pan_tilt(self, pan, tilt):
        """Command the head to (pan, tilt) (clamped to the limits); returns the physical target (pan, tilt):
        the output of the backlash on the side the joint came from plus a motor error drawn for each axis whose
        command changed. A controller moves the physical joint there (:meth:`move_head`); the encoders then
        report the commanded angles (:meth:`reported_pan_tilt`). The ideal robot's target is the command.
        A command that comes while the head still moves takes the backlash as the last command left it (as if
        that move had ended): a simplification of the play model."""
        command = np.array(self._clamp_head(pan, tilt))
        if self.robot.is_ideal:
            target = command
        else:
            play, moved = self.robot.head_move(self._head_play, command, self._motor_rng)
            changed = command != np.array(self._head_command)
            target = np.where(changed, moved, self._head_target)
            self._head_play = np.where(changed, play, self._head_play)
            target = np.array(self._clamp_head(*target))
        self._head_start = (np.array(self.pan_tilt()), self._reported_clean())
        self._head_command = (float(command[0]), float(command[1]))
        self._head_target = target
        return float(target[0]), float(target[1])

    def saccade_to(self, pan, tilt):
        """Command the head to (pan, tilt) and let it come to rest where the command puts it (the offline
        tools' move: sim_node drives the joint there step by step instead)."""
        self.move_head(*self.command_pan_tilt(pan, tilt))

    def head_target(self):
        """The physical (pan, tilt) the last command sends the head to."""
        return float(self._head_target[0]), float(self._head_target[1])

    def _reported_clean(self):
        """The motor side of pan and tilt without reading noise: from where it was at the command to the command,
        in proportion to the physical joint's way to its target."""
        physical = np.array(self.pan_tilt())
        if self.robot.is_ideal:
            return physical
        p0, r0 = self._head_start
        command = np.array(self._head_command)
        way = self._head_target - p0
        with np.errstate(divide='ignore', invalid='ignore'):
            fraction = np.where(way != 0.0, np.clip((physical - p0) / way, 0.0, 1.0), 1.0)
        return r0 + fraction * (command - r0)

    def reported_pan_tilt(self):
        """(pan, tilt) as the encoders report them: the commanded angles once the head is at rest, plus reading
        noise (a new draw per call); the ideal robot reports the physical angles exactly."""
        reported = self._reported_clean()
        if self.robot.joint_noise_sd > 0.0:
            reported = reported + self._reading_rng.normal(0.0, self.robot.joint_noise_sd, 2)
        return float(reported[0]), float(reported[1])

    def grasp_pose(self):
        """world_from_grasp of the gripper as PyBullet has it (4, 4)."""
        s = self._pb(pb.getLinkState, self.arm_id, self._grasp_idx, computeForwardKinematics=True)
        return _pose_matrix(s[4], s[5])

    def held_brick_touches_table(self, q):
        """The gripper's touch sensor: True when the brick, held in the gripper the way a grasp holds it (between
        the fingertips, its centre ``config.BRICK_GRASP_Z - BRICK_SIZE[2] / 2`` along the approach axis beyond the
        grasp frame, long axis across the closing axis), touches or sinks into the table with the arm at the
        commanded posture ``q`` (the physical arm: ``q`` plus the robot's joint offsets). A collision query, no
        physics step; the world is left as it was."""
        brick = self._objects[config.BRICK_NAME]['id']
        saved_brick = (self._pb(pb.getBasePositionAndOrientation, brick), self._pb(pb.getBaseVelocity, brick))
        saved_arm = [s[:2] for s in self._pb(pb.getJointStates, self.arm_id, self._arm_idx)]
        try:
            for j, v in zip(self._arm_idx, self._physical(_checked_posture(q))):
                self._pb(pb.resetJointState, self.arm_id, j, float(v), 0.0)
            T = self.grasp_pose() @ _GRASP_FROM_HELD_BRICK
            self._pb(pb.resetBasePositionAndOrientation, brick, T[:3, 3].tolist(), _quaternion_of(T[:3, :3]))
            return bool(self._pb(pb.getClosestPoints, brick, self.table_id, 0.0))
        finally:
            for j, (v, w) in zip(self._arm_idx, saved_arm):
                self._pb(pb.resetJointState, self.arm_id, j, v, w)
            self._pb(pb.resetBasePositionAndOrientation, brick, *saved_brick[0])
            self._pb(pb.resetBaseVelocity, brick, *saved_brick[1])

    def step(self, n=1):
        """Advance physics by n steps of config.TIME_STEP."""
        n = int(n)
        for _ in range(n):
            self._pb(pb.stepSimulation)
            self._steps += 1
            if self._grip_steps is not None:
                self._update_grip()
            self._count_contacts()
        if n >= 1:
            self._held = self._fingers_press_on_brick()

    # ------------------------------------------------------------ replicas
    def pose(self):
        """What a replica needs to look the same: (scene, arm joint positions, head joint positions, object
        poses, (robot seed, physics steps)). ``scene`` is (seed, num_objects, brick_pose): the replica's
        :meth:`reset` makes the same bodies and lighting; joint positions are physical; the steps key the
        image noise, so the replica's images are this world's. The replica must be built with the same robot."""
        arm = [s[0] for s in self._pb(pb.getJointStates, self.arm_id, range(self._pb(pb.getNumJoints, self.arm_id)))]
        head = [s[0] for s in self._pb(pb.getJointStates, self.head_id, range(self._pb(pb.getNumJoints, self.head_id)))]
        objects = [self._pb(pb.getBasePositionAndOrientation, obj['id']) for obj in self._objects.values()]
        return self.scene, arm, head, objects, (self.robot.seed, self._steps)

    def set_pose(self, pose):
        """Put every joint and object where :meth:`pose` of another world of the same scene and robot found
        them (no physics: for rendering)."""
        scene, arm, head, objects, (robot_seed, steps) = pose
        if robot_seed != self.robot.seed:
            raise ValueError(f'pose of robot seed {robot_seed} given to a world of robot seed {self.robot.seed}')
        if scene != self.scene:
            self.reset(*scene)
        self._steps = steps
        for body, positions in ((self.arm_id, arm), (self.head_id, head)):
            for j, v in enumerate(positions):
                self._pb(pb.resetJointState, body, j, v, 0.0)
        for obj, (position, orientation) in zip(self._objects.values(), objects):
            self._pb(pb.resetBasePositionAndOrientation, obj['id'], position, orientation)

    # ------------------------------------------------------------ rendering
    def _head_at(self, size):
        """The true head at ``size``."""
        if size is None:
            return self.true_head
        key = (int(size[0]), int(size[1]))
        if key not in self._heads:
            self._heads[key] = self.true_head.with_size(*key)
        return self._heads[key]

    def _noise_generator(self, eye):
        """Image noise of the n-th render of ``eye`` at this physics step of this scene (reproducible)."""
        key, counts = self._render_counts
        if key != self._steps:
            counts = {}
            self._render_counts = (self._steps, counts)
        n = counts.get(eye, 0)
        counts[eye] = n + 1
        return self.robot.noise_generator('image', self.seed, self._steps, EYES.index(eye), n)

    def render(self, eye='left', size=None, segmentation=False):
        """RGB image (H, W, 3) uint8 of one camera (the true one) at the current physical pan/tilt;
        with ``segmentation`` also the (H, W) body-id image. A true robot's image is lit by the scene's
        light, scaled by its gain and has noise added."""
        head = self._head_at(size)
        pan, tilt = self.pan_tilt()
        egl = self.renderer == 'egl'
        if egl and egl_thread_error(self._scene_thread):
            raise RuntimeError(egl_thread_error(self._scene_thread))
        direction = None if self.lighting is None else self.lighting.direction
        if egl and direction is None:   # the process's EGL client keeps the light the last World gave it
            direction = config.TINY_RENDERER_LIGHT_DIRECTION
        light = {} if direction is None else {'lightDirection': list(direction)}
        w, h = head.width, head.height
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        offset = config.EGL_RENDERER_SAMPLE_OFFSET if egl else config.TINY_RENDERER_SAMPLE_OFFSET
        # The tiny renderer does not clip at the near plane: the head's own
        # geometry around the lenses would stall it, so it is hidden meanwhile.
        # EGL draws invisible shapes into the segmentation mask: there the head
        # goes out of sight instead.
        hidden = () if egl else self._head_visuals
        if egl:
            head_pose = self._pb(pb.getBasePositionAndOrientation, self.head_id)
            self._pb(pb.resetBasePositionAndOrientation, self.head_id, (0.0, 0.0, -1000.0), head_pose[1])
        for link, _ in hidden:
            self._pb(pb.changeVisualShape, self.head_id, link, rgbaColor=(0, 0, 0, 0))
        try:
            _, _, rgba, _, seg = self._pb(pb.getCameraImage, w, h, head.view_matrix(pan, tilt, eye),
                                          head.projection_matrix(sample_offset=offset, eye=eye),
                                          renderer=pb.ER_BULLET_HARDWARE_OPENGL if egl else pb.ER_TINY_RENDERER,
                                          shadow=0, flags=flags, **light)
        finally:
            if egl:
                self._pb(pb.resetBasePositionAndOrientation, self.head_id, *head_pose)
            for link, rgba_link in hidden:
                self._pb(pb.changeVisualShape, self.head_id, link, rgbaColor=rgba_link)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
        seg = np.asarray(seg, dtype=np.int32).reshape(h, w) if segmentation else None
        lens = self._lens_maps(head, eye)
        if lens is not None:    # the true lens: the renderer's pinhole image, distorted
            rgb = cv2.remap(rgb, *lens, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            if segmentation:
                seg = cv2.remap(seg.astype(np.float32), *lens, cv2.INTER_NEAREST,
                                borderMode=cv2.BORDER_REPLICATE).astype(np.int32)
        if not self.robot.is_ideal:
            rng = self._noise_generator(eye)
            value = rgb.astype(np.float32)
            if self.lighting is not None:
                value *= np.float32(self.lighting.gain)
            if self.robot.image_noise_sd > 0.0:
                value += normal_noise(rng, value.shape, self.robot.image_noise_sd)
            np.rint(value, out=value)
            rgb = np.clip(value, 0, 255, out=value).astype(np.uint8)
        if segmentation:
            return rgb, seg
        return rgb

    def _lens_maps(self, head, eye):
        """cv2.remap maps from the distorted image's pixels to the pinhole image's, or None (no distortion)."""
        key = (head.width, head.height, eye)
        if key not in self._lens:
            if not head._k1[eye]:
                self._lens[key] = None
            else:
                u, v = np.meshgrid(np.arange(head.width) + 0.5, np.arange(head.height) + 0.5)  # pixel centres
                src = head.undistorted(np.stack([u, v], axis=-1), eye) - 0.5
                self._lens[key] = (src[..., 0].astype(np.float32), src[..., 1].astype(np.float32))
        return self._lens[key]

    def render_stereo(self, size=None):
        """(left, right) RGB images."""
        return self.render('left', size), self.render('right', size)

    # ------------------------------------------------------------ the arm
    def _ids_of(self, names):
        out = set()
        for n in names:
            if n not in self._objects:
                raise KeyError(f'no object {n!r} to ignore; objects are {", ".join(self._objects)}')
            out.add(self._objects[n]['id'])
        return out

    def brick_held(self):
        """True when both fingers pressed on the brick in the last physics step."""
        return self._held

    def _count_contacts(self):
        """Ground truth for evaluation: count each new touch of the arm on the brick or the table while the
        gripper is open (coming down for a grasp, before it closes): ``arm_contacts``."""
        if min(self._finger_command) < 0.5 * config.GRIPPER_OPEN:
            self._touching = set()
            return
        brick = self._objects.get(config.BRICK_NAME)
        now = set()
        for body in (self.table_id, None if brick is None else brick['id']):
            if body is not None:
                now.update((body, c[3]) for c in self._pb(pb.getContactPoints, self.arm_id, body)
                           if c[3] != -1)   # the pedestal stands beside the table
        self.arm_contacts += len(now - self._touching)
        self._touching = now

    def _fingers_press_on_brick(self):
        # Read right after a step: the contact forces are the solver's only then, as a
        # collision query (path_collides) may drop them from the contact points
        brick = self._objects[config.BRICK_NAME]['id']
        for j in self._finger_idx:
            contacts = self._pb(pb.getContactPoints, self.arm_id, brick, j, -1)
            if sum(c[9] for c in contacts) < _HELD_MIN_FORCE:
                return False
        return True

    def _colliding(self, ignore_ids, start=None):
        """True when the arm is within the margin of something; ``start`` ({(arm link, body, link):
        distance}) are the contacts a path began with, which may stay as close as they were."""
        for c in self._pb(pb.getContactPoints, bodyA=self.arm_id):
            if c[2] in ignore_ids:
                continue
            if c[2] == self.arm_id:
                # links touching themselves: only interpenetration counts, and
                # the two fingers meeting is what closing on nothing does
                if c[8] < 0.0 and {c[3], c[4]} != self._finger_pair:
                    return True
            elif c[8] < config.COLLISION_MARGIN:
                if start is not None and c[8] >= start.get((c[3], c[2], c[4]), math.inf) - _START_CONTACT_SLACK:
                    continue
                return True
        return False

    def _near_contacts(self, ignore_ids):
        """{(arm link, body, link): distance} of the arm's contacts within the margin of other bodies."""
        near = {}
        for c in self._pb(pb.getContactPoints, bodyA=self.arm_id):
            if c[2] != self.arm_id and c[2] not in ignore_ids and c[8] < config.COLLISION_MARGIN:
                key = (c[3], c[2], c[4])
                near[key] = min(c[8], near.get(key, math.inf))
        return near

    def _brick_colliding(self, ignore_ids):
        for c in self._pb(pb.getContactPoints, bodyA=self._objects[config.BRICK_NAME]['id']):
            if c[2] == self.arm_id or c[2] in ignore_ids:
                continue
            if c[8] < -config.HELD_BRICK_PENETRATION:
                return True
        return False

    def path_collides(self, q_from, q_to, ignore=()):
        """True if the linear joint path q_from -> q_to brings the arm within
        config.COLLISION_MARGIN of the table, head, floor or an object closer
        than it already is at q_from (fingertips that grasped a brick low
        within the margin of the table may lift away from it).

        Checked kinematically at steps of config.PATH_CHECK_STEP of the
        largest joint change; the objects named in ``ignore`` are ignored.
        A held brick is ignored as an obstacle of the arm but carried along
        (fixed in the grasp frame) and checked itself: it collides when it
        sinks more than config.HELD_BRICK_PENETRATION into anything, so
        setting it down on the table is allowed. The world is left as it was.
        """
        check = self.path_check([q_from, q_to], ignore)
        check.run()
        return check.collides

    def path_check(self, postures, ignore=()):
        """A :class:`PathCheck` of the linear joint path through ``postures`` (n, 6), to run in slices."""
        return PathCheck(self, postures, ignore)

    def move_arm(self, q_target, duration_s=None, check_collision=True, ignore=()):
        """Move the arm in physics along the linear joint path to ``q_target``.

        Returns True if it collided: when ``check_collision`` is set and the
        path would collide (see :meth:`path_collides`) the arm does not move;
        otherwise True if the arm touched something not ignored on the way.
        """
        q_target = _checked_posture(q_target)
        q_from = self.arm_joints()
        if check_collision and self.path_collides(q_from, q_target, ignore):
            return True
        self.start_arm_move()
        delta = q_target - q_from
        if duration_s is None:
            duration_s = max(0.1, float(np.max(np.abs(delta))) / config.ARM_MAX_VELOCITY)
        n = max(1, int(math.ceil(duration_s / config.TIME_STEP)))
        qd = delta / (n * config.TIME_STEP)
        ignore_ids = self._ids_of(ignore)
        held = self.brick_held()
        brick_id = self._objects[config.BRICK_NAME]['id']
        touched = False
        for k in range(1, n + 1):
            self._arm_target = q_from + (k / n) * delta
            self._apply_motors(self._arm_target, qd)
            self.step()
            skip = ignore_ids | ({brick_id} if held or self.brick_held() else set())
            touched = touched or self._colliding(skip)
        self._apply_motors(self._arm_target)
        self.step(int(config.SETTLE_S / config.TIME_STEP))
        return touched

    def gripper(self, open=True):
        """Open or close the fingers in physics (config.GRIPPER_TIME_S); returns
        the finger opening (m, both fingers). See :meth:`command_gripper`."""
        self.command_gripper(open)
        self.step(int(config.GRIPPER_TIME_S / config.TIME_STEP))
        return self.gripper_opening()

    def close_gripper(self):
        return self.gripper(open=False)

    def gripper_opening(self):
        return float(sum(s[0] for s in self._pb(pb.getJointStates, self.arm_id, self._finger_idx)))

    def close(self):
        if self.client is not None and self.client >= 0:
            disconnect(self.renderer, self.client)
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


class PathCheck:
    """The collision check of a linear joint path through waypoints, run in bounded slices.

    ``run(deadline_s)`` checks configurations (as :meth:`World.path_collides`
    does, segment by segment) until ``time.perf_counter()`` passes
    ``deadline_s`` (None: to the end) and puts the world back as it was
    after every slice, so physics can step between slices. A contact within
    the margin at postures[0] (where the arm is when the path starts) is no
    collision while it comes no closer. ``done`` once a collision is found (``collides``, ``segment`` its index: 0 is postures[0]
    -> postures[1]) or every segment is clear. ``configurations`` counts
    those checked. Whether the brick is held is read at each slice.
    """

    def __init__(self, world, postures, ignore=()):
        self.world = world
        self.postures = np.asarray(postures, dtype=float).reshape(-1, 6)
        if len(self.postures) < 2:
            raise ValueError(f'a path needs at least 2 postures, got {len(self.postures)}')
        self.ignore_ids = world._ids_of(ignore)
        largest = np.max(np.abs(np.diff(self.postures, axis=0)), axis=1)
        self.steps = np.maximum(1, np.ceil(largest / config.PATH_CHECK_STEP).astype(int))
        self.segment, self.k = 0, 0        # the next configuration: segment, step within it
        self.configurations = 0
        self.collides = None
        self.done = False
        self.start_contacts = None

    @property
    def total(self):
        """Configurations of the whole path (each segment's steps + 1)."""
        return int(np.sum(self.steps + 1))

    def run(self, deadline_s=None):
        """Check until ``deadline_s`` (perf_counter seconds; at least one configuration); returns ``done``."""
        if self.done:
            return True
        w = self.world
        brick = w._objects[config.BRICK_NAME]['id']
        held = w.brick_held()
        ignore_ids = set(self.ignore_ids)
        if held:
            ignore_ids.add(brick)
            saved_brick = (w._pb(pb.getBasePositionAndOrientation, brick), w._pb(pb.getBaseVelocity, brick))
            grasp_from_brick = np.linalg.inv(w.grasp_pose()) @ _pose_matrix(*saved_brick[0])
        saved = w._pb(pb.getJointStates, w.arm_id, w._arm_idx)
        try:
            while True:
                n = int(self.steps[self.segment])
                q_from, q_to = self.postures[self.segment], self.postures[self.segment + 1]
                q = q_from + (self.k / n) * (q_to - q_from)
                for j, v in zip(w._arm_idx, w._physical(q)):
                    w._pb(pb.resetJointState, w.arm_id, j, float(v), 0.0)
                if held:
                    T = w.grasp_pose() @ grasp_from_brick
                    w._pb(pb.resetBasePositionAndOrientation, brick, T[:3, 3].tolist(), _quaternion_of(T[:3, :3]))
                w._pb(pb.performCollisionDetection)
                if self.start_contacts is None:
                    self.start_contacts = w._near_contacts(ignore_ids)
                self.configurations += 1
                if w._colliding(ignore_ids, self.start_contacts) or (held and w._brick_colliding(ignore_ids - {brick})):
                    self.collides, self.done = True, True
                    return True
                self.k += 1
                if self.k > n:
                    self.segment, self.k = self.segment + 1, 0
                    if self.segment == len(self.steps):
                        self.collides, self.done = False, True
                        return True
                if deadline_s is not None and time.perf_counter() >= deadline_s:
                    return False
        finally:
            for j, s in zip(w._arm_idx, saved):
                w._pb(pb.resetJointState, w.arm_id, j, s[0], s[1])
            if held:
                w._pb(pb.resetBasePositionAndOrientation, brick, *saved_brick[0])
                w._pb(pb.resetBaseVelocity, brick, *saved_brick[1])
            w._pb(pb.performCollisionDetection)


_GRASP_FROM_HELD_BRICK = _held_brick_in_grasp_frame()
