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

The World's parts are in modules of their own, one class each that World is made of: the scene's objects
(:mod:`.scene_objects`), the arm and gripper (:mod:`.arm_and_gripper`), the pan-tilt unit (:mod:`.head_joints`),
the cameras (:mod:`.cameras`) and the contacts and collision queries (:mod:`.contacts`); :mod:`.poses` holds the
pose arithmetic they share.
"""
import threading

import numpy as np
import pybullet as pb

from eyehand_description import config, urdf_model
from .arm_and_gripper import ArmAndGripper
from .camera_model import StereoHead
from .cameras import Cameras
from .contacts import Contacts
from .head_joints import HeadJoints
from .poses import GRASP_FROM_HELD_BRICK, quaternion_of
from .renderer import connect, disconnect
from .scene_objects import SceneObjects
from .true_robot import TrueRobot


class World(SceneObjects, ArmAndGripper, HeadJoints, Cameras, Contacts):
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

    def hold_brick(self):
        """Start a training cycle with the brick in the hand (a set-up step, as the paper's robot began each
        cycle holding the brick it had just put down and picked up): the brick between the fingertips as a
        grasp holds it, the fingers on it and closing, then GRIPPER_TIME_S of physics. True when the fingers
        hold it."""
        brick = self._objects[config.BRICK_NAME]['id']
        T = self.grasp_pose() @ GRASP_FROM_HELD_BRICK
        self._pb(pb.resetBasePositionAndOrientation, brick, T[:3, 3].tolist(), quaternion_of(T[:3, :3]))
        self._pb(pb.resetBaseVelocity, brick, [0, 0, 0], [0, 0, 0])
        touching = 0.5 * config.BRICK_SIZE[1]
        for j in self._finger_idx:
            self._pb(pb.resetJointState, self.arm_id, j, touching, 0.0)
        # held as a closed grip holds it (GRIPPER_SQUEEZE inside where the brick stops the fingers): commanding
        # both fingers shut from the brick's faces lets the pair drift to one side (11 mm seen)
        self.command_fingers(touching - config.GRIPPER_SQUEEZE, touching - config.GRIPPER_SQUEEZE)
        self.step(int(config.GRIPPER_TIME_S / config.TIME_STEP))
        return self.brick_held()

    # ------------------------------------------------------------- joints
    @property
    def time(self):
        """Simulated seconds since the last reset."""
        return self._steps * config.TIME_STEP

    # ------------------------------------------------------------- the head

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

    # ------------------------------------------------------------ the arm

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
