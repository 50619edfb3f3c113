"""Training and test patterns for the eye-arm model, from IK-guided movements.

As in the paper: a random grasp position in the reachable 400 x 250 mm
rectangle (``REACHABLE_RECT_X/Y``), a gripper yaw uniform in 0-360 deg,
gripper facing down; one inverse-kinematics solution chosen at random and
the pre-grasp posture 60 mm above it (same IK branch); the sequence
home -> pre-grasp -> grasp -> release -> pre-grasp -> home, each move a
linear joint path; then the left camera image of the brick.  Stored per pattern: the 12 angles (pre-grasp,
grasp), the pan and tilt that foveate the brick (computed analytically by
``StereoHead.gaze_at``) and the shape features.  For every placement a
second, different IK solution (drawn at random from the others) is stored
as a second pattern without executing it — the one-to-many mapping.

The brick lies with its long axis across the finger-closing axis, as if
released from the gripper: brick yaw = grasp yaw + 90 deg.

Modes:
- ``physical`` (the commands' default; the paper's robot's training cycle): the brick starts in the
  gripper (:meth:`World.hold_brick`, a set-up step) with the arm at home; in physics the arm moves to the
  pre-grasp posture, then the grasp posture, the gripper opens and the brick drops and settles, and the arm
  moves back to the pre-grasp and home. The robot then looks at the brick where it actually lies; the
  label is the commanded posture. Nothing is teleported and nothing is checked against the scene: a
  placement is skipped only for what the robot senses (the brick lost from the gripper on the way, its
  fingers closing on nothing; the learned gaze not foveating it). The ground truth kept for evaluation is
  the brick's pose after it settled (``brick_pose``, and ``grasp_position`` / ``grasp_yaw``: where a grasp
  of it as it lies would be) and where the physical gripper let it go (``release_position``).
- ``fast``: the brick is placed directly at the grasp position; collisions
  of the sequence are checked geometrically on the linear joint paths
  (``World.path_collides``); the image is rendered exactly as in the
  faithful mode.
- ``faithful``: the movements are executed in physics; a sequence is
  skipped when a move reports a collision or the brick was disturbed.

Camera: ``fixed`` (the paper: one fixed direction, looking at the centre of
the reachable rectangle) or ``foveated`` (looking at the brick, as the
combined system sees it after foveation).

Gaze (``gaze``):
- ``analytic`` (the paper's training): the pan and tilt that fixate the
  brick's centre, computed with the nominal camera model
  (``StereoHead.gaze_at``); the image is taken at the fixed or at that gaze
  (``camera``).
- ``learned`` (the paper's Discussion: "we could use the pre-trained
  foveation controller to produce these values"): after the sequence, with
  the arm at home, the trained foveation controller foveates the brick on
  the robot with eyehand_foveation's saccade loop (selection,
  re-identification, centre region; :class:`LearnedGaze`) to the 0.25%
  criterion, from the fixed camera's gaze as the start command. Every
  saccade is a command through the head's backlash and motor error
  (``World.command_pan_tilt``), every stereo pair is rendered by the true
  cameras and read with the encoders' pan/tilt (``World.reported_pan_tilt``).
  The pattern's input is the reported pan/tilt the loop ends at and the shape
  features of the left image there (so ``camera`` is ``foveated``); the
  target's remaining offset in both input images (``target_offset``, input
  px from the centre: x left, y left, x right, y right, as the loop measured
  it) is stored beside it for models with offset inputs. A placement whose
  foveation fails is skipped with the loop's reason counted
  (``foveation: ...``).

Robot (``robot_seed``): ``'ideal'`` (default: the nominal model) or the seed
of a true robot (eyehand_sim.true_robot), whose arm joints sit off their
commanded angles: the brick is then placed where the PHYSICAL gripper is at
the executed grasp posture (``World.grasp_pose``: where it would release the
brick), so image and commanded postures agree as on a real robot, and
``grasp_position``/``grasp_yaw``/``brick_pose`` are that physical pose
(ground truth for the evaluation only; the learners see postures, pan/tilt
and images).

Grasp height (``grasp_height``): on a true robot the nominal height's IK posture puts the physical gripper a few
mm above or below the grasp, differently per IK branch (``scripts/measure_ik_heights.py``).
- ``'ik'`` (the paper) executes the IK posture at the nominal grasp height: a brick let go above the table drops,
  one below it presses the fingertips on the table (and the gripper may not open).
- ``'descent'`` (physical mode only): the guarded descent of :mod:`eyehand_experiments.descent`: holding the
  brick, the arm lowers it in physics from 10 mm above that height until its joints' effort estimates (with the
  robot's noise) feel the table; the posture commanded there is the grasp label, the pre-grasp 60 mm above it.
- ``'touch'`` (an oracle, off by default): the same descent without motion, force or noise, along nominal IK
  postures in 1 mm steps and then halved to 0.1 mm until the simulator's collision query
  (``World.held_brick_touches_table``) says the held brick touches the table.
On the ideal robot the three are the same posture (files say 'ik'). A stored (unexecuted) second solution keeps
the nominal height.

Learned gaze, ``precise_region``: the loop foveates on towards this smaller region before the pattern is taken
(``SaccadeLoop``'s precise region; None: it stops in the centre region).

Seeds: placement k of a collection draws from its own Generator
(:func:`placement_rng`: the seed, the split, the robot and k), so a test set
never repeats training placements, each robot gets placements of its own, and
the patterns are the same whatever the number of processes collecting them
(``jobs``, joblib; every core by default).  Files: ``eyehand_common.io`` kind ``'grasp_patterns'``.
"""
import json
import math
import re
import sys
import time
import warnings
import zlib

import numpy as np
from tqdm import tqdm

from eyehand_common.seeds import seed_sequence
from eyehand_description import config, joints
from eyehand_sim import robot_model as rm
from eyehand_sim.camera_model import StereoHead
from eyehand_sim.true_robot import TrueRobot

from .descent import GuardedDescent
from .graspability import brick_yaw_for_grasp_yaw
from .learned_gaze import BRICK_COLOUR, FOVEATION_REGION, LearnedGaze
from .parallel import resolve_jobs, worker_world
from eyehand_grasp.paths import default_foveation_model_path
from eyehand_grasp.shape_features import REDNESS_MODES, shape_features

KIND = 'grasp_patterns'
VERSION = 2   # 2: placements drawn per placement and robot (placement_rng); a file of 1 is refused by name
PAPER_PATTERNS = 4069
PAPER_TEST_PATTERNS = 200
SPLITS = {'train': 'train', 'test': 'test'}
MODES = ('physical', 'fast', 'faithful')
MODE = 'physical'              # the commands' and the library's default: the training cycle in physics
SETTLE_STEPS = 60              # physics steps for the released brick to settle before the arm moves away
LOST_OPENING = 0.5 * config.BRICK_SIZE[1]   # m: fingers closer than this hold nothing (the brick was lost)
OPEN_SLACK = 0.002             # m: a release whose fingers open less than this short of GRIPPER_OPEN each failed
CAMERAS = ('fixed', 'foveated')
GAZES = ('analytic', 'learned')
SHAPE_THRESHOLD = 1.5
SHAPE_REDNESS = 'absolute'    # the paper's; 'target': normalised by the target's own redness (shape_features.edge_maps)
SECOND_SOLUTIONS = ('stored', 'executed')
SECOND_SOLUTION = 'stored'    # the paper: the second IK solution stored with the first one's view, not executed
GRASP_HEIGHTS = ('touch', 'ik', 'descent')
GRASP_HEIGHT = 'ik'           # the paper: the IK posture at the nominal grasp height
TOUCH_START = 0.005           # m: the guarded descent starts this far above the nominal grasp height (or lower, within
TOUCH_STEP = 0.001            #    reach, in its steps down of this), gives up TOUCH_RANGE below it
TOUCH_RANGE = 0.01
TOUCH_RESOLUTION = 1e-4       # m: it stops where the held brick touches the table within this
ARM_HOME = np.array(config.ARM_HOME, dtype=float)
BRICK_CENTRE_Z = config.BRICK_SIZE[2] / 2
FIXED_GAZE_POINT = (float(np.mean(config.REACHABLE_RECT_X)), float(np.mean(config.REACHABLE_RECT_Y)), 0.0)
ARRAYS = ('pre_grasp_postures', 'grasp_postures', 'pan_tilt', 'shape', 'brick_pose', 'grasp_position',
          'grasp_yaw', 'branch', 'placement', 'executed')
RELEASE_ARRAYS = ('release_position',)   # files from before the physical cycle lack it
HEIGHT_ARRAYS = ('grasp_height',)   # files from before the guarded descent lack it
LEARNED_ARRAYS = ('target_offset', 'vergence', 'saccades')


def load_foveation_model(path=None, robot_seed=None):
    """The trained foveation controller (``path``, else :func:`foveation_model_path`'s); ModelFileError (one
    line with the fix) when missing or bad."""
    from eyehand_foveation.controller import FoveationController
    return FoveationController.load(foveation_model_path(path, robot_seed))


def foveation_model_path(path=None, robot_seed=None):
    """``path``, or the foveation controller learned on the robot of ``robot_seed`` (the default; on a true
    robot trained first when it is missing: :func:`.foveation_training.trained_model_path`)."""
    from .foveation_training import trained_model_path
    robot = parse_robot(robot_seed).name
    return trained_model_path(path, robot, default_foveation_model_path(robot))


def postures_for(position, yaw):
    """{branch: (pre_grasp (6,), grasp (6,))} for the IK branches that reach both poses.

    The pre-grasp is the IK solution of the pose above nearest to the grasp angles (modulo 2 pi), so that the
    vertical move is a short joint path: with the gripper facing down the wrist is near its singularity, and
    the solution of the same branch label may turn joints 4 and 6 by half a turn each (the fingers would sweep
    round over the brick on the way down). A branch whose pre-grasp then leaves the joint limits is dropped.
    """
    grasp, branches = rm.inverse_kinematics_down(position, yaw, return_branches=True)
    above = np.asarray(position, dtype=float) + [0.0, 0.0, config.PRE_GRASP_HEIGHT]
    pre = rm.inverse_kinematics_down(above, yaw)
    out = {}
    if len(pre) == 0:
        return out
    for b, q in zip(branches.tolist(), grasp):
        steps = joints.wrap_angle(pre - q)
        p = q + steps[int(np.argmin(np.max(np.abs(steps), axis=1)))]
        if joints.within_limits(p):
            out[b] = (p, q)
    return out


class PatternCollector:
    """Runs the IK-guided sequences in a ``eyehand_sim.world.World``."""

    def __init__(self, world, mode=MODE, camera='fixed', image_size=config.IMAGE_SIZE,
                 shape_threshold=SHAPE_THRESHOLD, gaze='analytic', foveation_controller=None,
                 region=FOVEATION_REGION, shape_redness=SHAPE_REDNESS, second_solution=SECOND_SOLUTION,
                 grasp_height=GRASP_HEIGHT, precise_region=None):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        if camera not in CAMERAS:
            raise ValueError(f'camera must be one of {CAMERAS}, got {camera!r}')
        if gaze not in GAZES:
            raise ValueError(f'gaze must be one of {GAZES}, got {gaze!r}')
        if gaze == 'learned' and camera != 'foveated':
            raise ValueError("the learned gaze takes the image where the foveation ends: camera must be 'foveated'")
        self.world = world
        self.mode = mode
        self.camera = camera
        self.gaze = gaze
        self.image_size = tuple(int(v) for v in image_size)
        self.shape_threshold = shape_threshold
        if shape_redness not in REDNESS_MODES:
            raise ValueError(f'shape_redness must be one of {REDNESS_MODES}, got {shape_redness!r}')
        self.shape_redness = shape_redness
        if second_solution not in SECOND_SOLUTIONS:
            raise ValueError(f'second_solution must be one of {SECOND_SOLUTIONS}, got {second_solution!r}')
        self.second_solution = second_solution
        self.head = StereoHead(*self.image_size)
        self.fixed_gaze = self.head.gaze_at(FIXED_GAZE_POINT)[:2]
        robot = getattr(world, 'robot', None)
        self.ideal = robot is None or robot.is_ideal
        self.grasp_height = resolve_grasp_height(grasp_height, robot)
        if self.grasp_height == 'descent' and mode != 'physical':
            raise ValueError("the guarded descent ('descent') runs in physics: mode must be 'physical'")
        self.descent = GuardedDescent()
        self.learned = None
        if gaze == 'learned':
            if foveation_controller is None:
                raise ValueError('the learned gaze needs a trained foveation controller')
            size = tuple(int(v) for v in foveation_controller.vergence_geometry_.camera_size)
            if size != self.image_size:
                raise ValueError(f'the foveation controller was trained on {size[0]} x {size[1]} px images, the '
                                 f'patterns are of {self.image_size[0]} x {self.image_size[1]} px images')
            self.learned = LearnedGaze(world, foveation_controller, self.fixed_gaze, region,
                                       precise_region=precise_region)

    def _joints(self, q):
        return dict(zip(config.ARM_JOINTS, (float(v) for v in q)))

    def sequence_fails(self, pre, grasp):
        """None when the sequence home -> pre-grasp -> grasp -> pre-grasp -> home is free, else why not."""
        moves = [(ARM_HOME, pre), (pre, grasp), (grasp, pre), (pre, ARM_HOME)]
        if self.mode == 'fast':
            return 'collision' if any(self.world.path_collides(a, b) for a, b in moves) else None
        self.world.set_joints(self._joints(ARM_HOME))
        self.world.gripper(open=True)
        start = np.asarray(self.world.brick_pose()[0], dtype=float)
        for i, (_, target) in enumerate(moves):
            if self.world.move_arm(target):
                return 'collision'
            if i == 1:
                self.world.gripper(open=False)   # the brick is held ...
                self.world.gripper(open=True)    # ... and released
        moved = np.linalg.norm(np.asarray(self.world.brick_pose()[0], dtype=float) - start)
        return 'brick disturbed' if moved > 0.002 else None

    def release_pose(self, grasp, x, y, yaw):
        """(x, y, gripper yaw, grasp position (3,)) where the physical gripper is at the commanded ``grasp``
        posture: the nominal pose for the ideal robot (exactly), PyBullet's grasp link for a true one."""
        if self.ideal:
            return x, y, yaw, np.array([x, y, config.BRICK_GRASP_Z])
        self.world.set_joints(self._joints(grasp))
        T = self.world.grasp_pose()
        return float(T[0, 3]), float(T[1, 3]), float(math.atan2(T[1, 0], T[0, 0])), np.array(T[:3, 3], dtype=float)

    def touch_down(self, x, y, yaw, branch):
        """The guarded descent of IK ``branch`` to the grasp at (x, y, yaw): the arm, holding the brick, lowers it
        along nominal IK postures in steps of TOUCH_STEP from TOUCH_START above the nominal grasp height (the
        highest step the branch reaches, pre-grasp included, down to the nominal height) until the gripper's
        touch sensor (``World.held_brick_touches_table``) reports the table, then halves the last step to
        TOUCH_RESOLUTION. (nominal height, (pre-grasp, grasp)) of the lowest posture tried that does not touch,
        or None when the brick touches already at the start, not even TOUCH_RANGE below, or the branch leaves
        the joint limits before it touches."""
        def at(height):
            return postures_for((x, y, height), yaw).get(branch)

        def touches(found):
            return self.world.held_brick_touches_table(found[1])
        for step in range(int(round(TOUCH_START / TOUCH_STEP)), -1, -1):
            high = config.BRICK_GRASP_Z + step * TOUCH_STEP
            above = at(high)
            if above is not None:
                break
        if above is None or touches(above):
            return None
        while True:
            low = high - TOUCH_STEP
            below = at(low)
            if below is None or low < config.BRICK_GRASP_Z - TOUCH_RANGE:
                return None
            if touches(below):
                break
            high, above = low, below
        while high - low > TOUCH_RESOLUTION:
            middle = 0.5 * (high + low)
            found = at(middle)
            if found is None:
                return None
            if touches(found):
                low = middle
            else:
                high, above = middle, found
        return high, above

    def grasp_for(self, options, branch, x, y, yaw):
        """(nominal height, (pre-grasp, grasp)) of an IK branch to execute: the IK posture at the nominal grasp
        height (``grasp_height`` 'ik', the paper; :func:`resolve_grasp_height` makes it so on the ideal robot)
        or where the guarded descent touches ('touch'); None when it found no touch."""
        if self.grasp_height == 'ik':
            return config.BRICK_GRASP_Z, options[branch]
        return self.touch_down(x, y, yaw, branch)

    def learned_view(self, teleport_home=True):
        """Foveate the brick with the trained controller (arm at home: put there first unless the cycle moved
        it there); (the loop's result, shape features, target offset) or (result, None, None) when it failed."""
        if teleport_home:
            self.world.set_joints(self._joints(ARM_HOME))
        result, left = self.learned.foveate()
        if not result['success']:
            return result, None, None
        return (result, shape_features(left, self.shape_threshold, BRICK_COLOUR, redness=self.shape_redness),
                self.learned.target_offset(result))

    def view(self, brick_xyz):
        """(pan, tilt) foveating the brick and the shape features of the left image."""
        pan, tilt, _ = self.head.gaze_at(brick_xyz)
        look = self.fixed_gaze if self.camera == 'fixed' else (pan, tilt)
        self.world.set_joints(self._joints(ARM_HOME))
        self.world.set_pan_tilt(*look)
        image = self.world.render('left', self.image_size)
        return (pan, tilt), shape_features(image, self.shape_threshold, BRICK_COLOUR, redness=self.shape_redness)

    def _execute(self, pre, grasp, x, y, yaw):
        """Run one IK solution: the training cycle in physics (mode 'physical'), or the brick released where its
        gripper is (the physical one on a true robot) and the sequence; then the view. (the pattern's view and
        pose fields, None) or (None, why it was skipped)."""
        if self.mode == 'physical':
            truth, _, why = self.cycle(pre, grasp)
            if why is not None:
                return None, why
            return self._view(np.array(truth['brick_pose'][:3]), truth)
        x, y, yaw, position = self.release_pose(grasp, x, y, yaw)
        brick_yaw = brick_yaw_for_grasp_yaw(yaw)
        brick_xyz = np.array([x, y, BRICK_CENTRE_Z])
        self.world.place_brick(x, y, brick_yaw)
        why = self.sequence_fails(pre, grasp)
        if why is not None:
            return None, why
        if self.mode == 'faithful':
            self.world.place_brick(x, y, brick_yaw)  # exactly where the labels say
        return self._view(brick_xyz, {'brick_pose': [x, y, BRICK_CENTRE_Z, brick_yaw], 'grasp_position': position,
                                      'grasp_yaw': yaw, 'release_position': position})

    def cycle(self, pre, grasp, descent=None):
        """The paper's training cycle in physics, from home with the brick in the hand: pre-grasp, grasp, open,
        settle, pre-grasp, home. With ``descent`` (the start and end heights and the end posture of a
        :class:`~eyehand_experiments.descent.GuardedDescent` plan), ``grasp`` is where the descent starts and
        the arm lowers the brick from there until it feels the touch. (the ground truth of where the brick lies
        and where it was let go, the touch's (nominal height, posture) or None, None) or (None, None, why it was
        skipped, from what the robot senses)."""
        w = self.world
        if not w.hold_brick():
            return None, None, 'brick not held at the start'
        w.move_arm(pre, check_collision=False)
        w.move_arm(grasp, check_collision=False)
        touched = None
        if descent is not None:
            height, found = self.descent.run(w, grasp, descent[2], descent[0], descent[1])
            if height is None:
                w.gripper(open=True)
                w.move_arm(ARM_HOME, check_collision=False)
                return None, None, found
            touched = (height, found)
        if w.gripper_opening() < LOST_OPENING:
            w.gripper(open=True)
            w.move_arm(ARM_HOME, check_collision=False)
            return None, None, 'brick lost on the way'
        release = w.grasp_pose()[:3, 3].copy()
        if w.gripper(open=True) < 2 * config.GRIPPER_OPEN - OPEN_SLACK:
            # fingertips pressed on the table cannot slide open, and a brick that turned can wedge between them:
            # the finger joints say so, and a brick carried off in an open hand is no label
            w.move_arm(ARM_HOME, check_collision=False)
            return None, None, 'gripper did not open at the release'
        w.step(SETTLE_STEPS)
        w.move_arm(pre, check_collision=False)
        w.move_arm(ARM_HOME, check_collision=False)
        (bx, by, bz), brick_yaw = w.brick_pose()
        brick_yaw = float(brick_yaw)
        grasp_yaw = float(np.mod(brick_yaw - math.pi / 2, 2 * math.pi))
        position = np.array([bx, by, bz + config.BRICK_GRASP_Z - BRICK_CENTRE_Z])
        return {'brick_pose': [float(bx), float(by), float(bz), brick_yaw], 'grasp_position': position,
                'grasp_yaw': grasp_yaw, 'release_position': release}, touched, None

    def descend(self, branch, x, y, yaw):
        """Execute IK ``branch`` of the grasp at (x, y, yaw) with the guarded descent: ((nominal height,
        (pre-grasp, grasp)) of the touch, the pattern's view and pose fields, None) or (None, None, why).
        The grasp label is the posture commanded where the touch was felt, the pre-grasp label the branch's
        pre-grasp above that height."""
        def at(height):
            return postures_for((x, y, height), yaw)
        plan = self.descent.plan(at, branch)
        if plan is None:
            return None, None, 'descent: the IK branch reaches no start or end'
        start_height, (pre, start), end_height, end = plan
        truth, touched, why = self.cycle(pre, start, descent=(start_height, end_height, end))
        if why is not None:
            return None, None, why
        height, grasp = touched
        label_pre = at(height).get(branch, (pre,))[0]
        seen, why = self._view(np.array(truth['brick_pose'][:3]), truth)
        if why is not None:
            return None, None, why
        return (height, (label_pre, grasp)), seen, None

    def run_branch(self, options, branch, x, y, yaw):
        """Execute IK ``branch``: (its label (nominal height, (pre-grasp, grasp)), the view, None) or
        (None, None, why it was skipped)."""
        if self.grasp_height == 'descent':
            return self.descend(branch, x, y, yaw)
        label = self.grasp_for(options, branch, x, y, yaw)
        if label is None:
            return None, None, f'no touch within {TOUCH_RANGE * 1e3:g} mm of the grasp height'
        seen, why = self._execute(*label[1], x, y, yaw)
        return (None, None, why) if why is not None else (label, seen, None)

    def _view(self, brick_xyz, truth):
        """The pattern's view (learned or analytic gaze) of the brick at ``brick_xyz`` and the ground truth:
        (the pattern's view and pose fields, None) or (None, why it was skipped)."""
        extra = {}
        if self.learned is not None:
            result, shape, offset = self.learned_view(teleport_home=self.mode != 'physical')
            if shape is None:
                return None, 'foveation: ' + re.sub(r'[-+]?\d+(\.\d+)?', '#', result['reason'])
            pan_tilt = (result['pan'], result['tilt'])
            extra = {'target_offset': offset, 'vergence': result['vergence'], 'saccades': result['saccade_count']}
        else:
            pan_tilt, shape = self.view(brick_xyz)
        return {'pan_tilt': pan_tilt, 'shape': shape, **truth, **extra}, None

    def placement(self, rng):
        """One placement: a list of 0, 1 or 2 pattern dicts, and why (part of) it was skipped (or None).

        The second IK solution is stored with the first one's view without executing it (``second_solution``
        'stored', the paper), or executed too ('executed': the brick released where ITS gripper is and viewed
        again; 1 pattern, and the reason prefixed 'second solution: ', when that sequence is skipped). An
        executed solution's posture is :meth:`grasp_for`'s; a stored one is the IK posture at the nominal
        grasp height."""
        x = rng.uniform(*config.REACHABLE_RECT_X)
        y = rng.uniform(*config.REACHABLE_RECT_Y)
        yaw = rng.uniform(0.0, 2 * math.pi)
        position = np.array([x, y, config.BRICK_GRASP_Z])
        options = postures_for(position, yaw)
        branches = sorted(options)
        if len(branches) < 2:
            return [], 'fewer than 2 IK solutions'
        first, second = rng.choice(branches, 2, replace=False)
        labels = {second: (config.BRICK_GRASP_Z, options[second])}
        labels[first], seen, why = self.run_branch(options, first, x, y, yaw)
        if why is not None:
            return [], why

        def pattern(b, executed, view):
            height, (pre, grasp) = labels[b]
            return {'pre_grasp_postures': pre, 'grasp_postures': grasp, 'branch': b, 'executed': executed,
                    'grasp_height': height, **view}
        patterns = [pattern(first, True, seen)]
        if self.second_solution == 'executed':
            label, seen_second, why = self.run_branch(options, second, x, y, yaw)
            if why is not None:
                return patterns, 'second solution: ' + why
            labels[second] = label
            patterns.append(pattern(second, True, seen_second))
        else:
            patterns.append(pattern(second, False, seen))
        return patterns, None


BATCH_PLACEMENTS = 8   # placements a worker collects per task


def placement_rng(seed, split, robot_name, placement):
    """The Generator of placement ``placement`` of a collection: from its seed, split (train and test never
    share placements), robot (each robot gets its own placements) and number."""
    base = seed_sequence(seed, SPLITS[split])
    return np.random.default_rng(np.random.SeedSequence(
        list(base.entropy) + [zlib.crc32(str(robot_name).encode()), int(placement)]))


def collect_placements(placements, settings, world=None):
    """[(k, patterns, why)] for placement numbers ``placements``: each in a scene of its own, reset first, with its
    own Generator, so a placement's patterns are the same whichever process collects it and whatever it
    collected before."""
    from threadpoolctl import threadpool_limits
    with threadpool_limits(1):      # one BLAS thread a process: the processes share the cores
        world = world if world is not None else worker_world(settings['robot'], settings['image_size'])
        collector = PatternCollector(world, **settings['collector'])
        out = []
        fresh = settings['collector']['mode'] == 'physical' or not settings['robot'].is_ideal
        for k in placements:
            if fresh:   # a scene per placement: a true robot's lighting differs between scenes
                world.reset(scene_seed(settings['seed'], settings['split'], k), num_objects=0)
            patterns, why = collector.placement(placement_rng(settings['seed'], settings['split'],
                                                              settings['robot'].name, k))
            out.append((k, patterns, why))
    return out


def placement_results(n_patterns, settings, jobs=1, world=None):
    """(k, patterns, why) of placements 0, 1, 2, ... in order, collected ``jobs`` processes at a time (joblib),
    as long as the caller takes them."""
    first = 0
    if jobs == 1:
        while True:
            yield from collect_placements(range(first, first + BATCH_PLACEMENTS), settings, world)
            first += BATCH_PLACEMENTS
    import joblib
    # the last round's placements past the caller's need are cancelled: joblib warns of that, rightly, each time
    warnings.filterwarnings('ignore', message='.*tasks which were still being processed by the workers have been '
                                              'cancelled', category=UserWarning)
    with joblib.Parallel(n_jobs=jobs, return_as='generator') as parallel:
        while True:
            count = max(jobs * BATCH_PLACEMENTS, int(math.ceil(0.6 * n_patterns / BATCH_PLACEMENTS)) * BATCH_PLACEMENTS)
            batches = [range(k, k + BATCH_PLACEMENTS) for k in range(first, first + count, BATCH_PLACEMENTS)]
            first += count
            for batch in parallel(joblib.delayed(collect_placements)(b, settings) for b in batches):
                yield from batch


def resolve_grasp_height(grasp_height, robot_seed):
    """'ik' on the ideal robot whatever was asked (its touched grasps are the nominal height's postures, so its
    files are the same), else ``grasp_height``."""
    if grasp_height not in GRASP_HEIGHTS:
        raise ValueError(f'grasp_height must be one of {GRASP_HEIGHTS}, got {grasp_height!r}')
    return 'ik' if parse_robot(robot_seed).is_ideal else grasp_height


def resolve_camera(camera, gaze):
    """The camera mode for ``gaze`` when none is given: 'fixed' (the paper) for the analytic gaze,
    'foveated' (the only one it has) for the learned gaze."""
    if camera is None:
        return 'foveated' if gaze == 'learned' else 'fixed'
    return camera


def parse_robot(robot_seed):
    """TrueRobot of 'ideal' / None (the nominal robot) or a seed (int or text); ValueError otherwise."""
    if isinstance(robot_seed, TrueRobot):
        return robot_seed
    return TrueRobot.ideal() if robot_seed is None else TrueRobot.parse(robot_seed)


def scene_seed(seed, split, placement):
    """The World scene of a placement on a true robot (its lighting, motor and image noise draws): from the
    collection's seed, split and placement number, outside the placement stream (same placements as ideal)."""
    base = seed_sequence(seed, 'scene')
    return int(np.random.SeedSequence(list(base.entropy) + [zlib.crc32(split.encode()), int(placement)])
               .generate_state(1)[0] % 2**31)


def collect_patterns(n_patterns, seed=0, split='train', mode=MODE, camera='fixed', image_size=config.IMAGE_SIZE,
                     world=None, progress=True, gaze='analytic', robot_seed=None, foveation_controller=None,
                     foveation_model=None, region=FOVEATION_REGION, max_failed_placements=100,
                     shape_redness=SHAPE_REDNESS, second_solution=SECOND_SOLUTION, grasp_height=GRASP_HEIGHT,
                     precise_region=None, jobs=None):
    """Collect ``n_patterns`` patterns (two per placement); returns the data dict.

    Placement k draws from its own seed (:func:`placement_rng`) in its own scene (:func:`scene_seed`), so the
    data do not depend on ``jobs``, the number of processes collecting them (None: every core; a given
    ``world`` is used in this process alone).

    ``robot_seed``: 'ideal' / None or a true robot's seed (the World built here is that robot; a given
    ``world`` must be it). The learned gaze needs ``foveation_controller`` (a fitted FoveationController)
    or ``foveation_model`` (its file). RuntimeError when the first ``max_failed_placements`` placements all
    fail (a foveation controller that never foveates would otherwise run forever)."""
    if split not in SPLITS:
        raise ValueError(f'split must be one of {tuple(SPLITS)}, got {split!r}')
    if n_patterns < 1:
        raise ValueError(f'n_patterns must be >= 1, got {n_patterns}')
    if gaze not in GAZES:
        raise ValueError(f'gaze must be one of {GAZES}, got {gaze!r}')
    camera = resolve_camera(camera, gaze)
    robot = parse_robot(robot_seed)
    if world is not None:
        world_robot = getattr(world, 'robot', TrueRobot.ideal())
        if robot_seed is None:
            robot = world_robot
        elif world_robot.seed != robot.seed:
            raise ValueError(f'the given world is robot {world_robot.name}, asked for robot {robot.name}')
    grasp_height = resolve_grasp_height(grasp_height, robot)
    if gaze == 'learned' and foveation_controller is None:
        foveation_controller = load_foveation_model(foveation_model)
    settings = {'seed': seed, 'split': split, 'robot': robot, 'image_size': tuple(image_size),
                'collector': dict(mode=mode, camera=camera, image_size=tuple(image_size), gaze=gaze,
                                  foveation_controller=foveation_controller, region=region,
                                  shape_redness=shape_redness, second_solution=second_solution,
                                  grasp_height=grasp_height, precise_region=precise_region)}
    jobs = 1 if world is not None else resolve_jobs(jobs)
    rows, skipped, placements = [], {}, 0
    start = time.perf_counter()
    with tqdm(total=n_patterns, desc=f'collect_grasp {split} ({mode}, {camera}, {gaze} gaze, robot {robot.name}, '
              f'{jobs} job{"s" if jobs > 1 else ""})', unit='pattern', disable=not progress, file=sys.stderr) as bar:
        for k, patterns, why in placement_results(n_patterns, settings, jobs, world):
            if why is not None:
                skipped[why] = skipped.get(why, 0) + 1
            for p in patterns[:n_patterns - len(rows)]:
                p['placement'] = k
                rows.append(p)
                bar.update(1)
            placements = k + 1
            if len(rows) >= n_patterns:
                break
            if not rows and placements >= max_failed_placements:
                raise RuntimeError(f'no pattern from the first {placements} placements (skipped: '
                                   f'{json.dumps(skipped)})')
    keys = ARRAYS + HEIGHT_ARRAYS + RELEASE_ARRAYS + (LEARNED_ARRAYS if gaze == 'learned' else ())
    data = {k: np.array([r[k] for r in rows]) for k in keys}
    data.update(seed=np.array(seed), split=np.array(split), mode=np.array(mode), camera_mode=np.array(camera),
                image_size=np.array(image_size, dtype=int), shape_threshold=np.array(SHAPE_THRESHOLD),
                placements=np.array(placements), skipped=np.array(json.dumps(skipped)),
                seconds=np.array(time.perf_counter() - start), gaze=np.array(gaze),
                robot_seed=np.array(robot.name), shape_redness=np.array(shape_redness),
                second_solution=np.array(second_solution), grasp_height_mode=np.array(grasp_height))
    if gaze == 'learned':
        data.update(foveation_region=np.array(float(region)),
                    precise_region=np.array(np.nan if precise_region is None else float(precise_region)),
                    foveation_failures=np.array(sum(v for k, v in skipped.items() if k.startswith('foveation'))))
        if foveation_model is not None:
            data['foveation_model'] = np.array(str(foveation_model))
    return data
