"""Training and test patterns for the eye-arm model, from IK-guided movements.

As in the paper: a random grasp position in the reachable 400 x 250 mm
rectangle (``REACHABLE_RECT_X/Y``), a gripper yaw uniform in 0-360 deg,
gripper facing down; one inverse-kinematics solution chosen at random and
the pre-grasp posture 60 mm above it (same IK branch); the sequence
home -> pre-grasp -> grasp -> release -> pre-grasp -> home, each move a
linear joint path; then the left camera image of the brick.  Sequences that
would collide are skipped.  Stored per pattern: the 12 angles (pre-grasp,
grasp), the pan and tilt that foveate the brick (computed analytically by
``StereoHead.gaze_at``) and the shape features.  For every placement a
second, different IK solution (drawn at random from the others) is stored
as a second pattern without executing it — the one-to-many mapping.

The brick lies with its long axis across the finger-closing axis, as if
released from the gripper: brick yaw = grasp yaw + 90 deg.

Modes:
- ``fast``: the brick is placed directly at the grasp position; collisions
  of the sequence are checked geometrically on the linear joint paths
  (``World.path_collides``); the image is rendered exactly as in the
  faithful mode.
- ``faithful``: the movements are executed in physics; a sequence is
  skipped when a move reports a collision or the brick was disturbed.

Camera: ``fixed`` (the paper: one fixed direction, looking at the centre of
the reachable rectangle) or ``foveated`` (looking at the brick, as the
combined system sees it after foveation).

Seeds: the training set draws from ``generator(seed, 'train')``, the test
set from ``generator(seed, 'test')``, so a test set never repeats training
placements.  Files: ``eyehand_common.io`` kind ``'grasp_patterns'``.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
from tqdm import tqdm

from eyehand_common.io import load_npz, save_npz
from eyehand_common.seeds import generator
from eyehand_sim import config
from eyehand_sim import robot_model as rm
from eyehand_sim.camera_model import StereoHead

from .graspability import brick_yaw_for_grasp_yaw
from .paths import default_patterns_path
from .shape_features import shape_features

KIND = 'grasp_patterns'
VERSION = 1
PAPER_PATTERNS = 4069
PAPER_TEST_PATTERNS = 200
SPLITS = {'train': 'train', 'test': 'test'}
MODES = ('fast', 'faithful')
CAMERAS = ('fixed', 'foveated')
SHAPE_THRESHOLD = 1.5
ARM_HOME = np.array(config.ARM_HOME, dtype=float)
BRICK_CENTRE_Z = config.BRICK_SIZE[2] / 2
FIXED_GAZE_POINT = (float(np.mean(config.REACHABLE_RECT_X)), float(np.mean(config.REACHABLE_RECT_Y)), 0.0)
ARRAYS = ('pre_grasp_postures', 'grasp_postures', 'pan_tilt', 'shape', 'brick_pose', 'grasp_position',
          'grasp_yaw', 'branch', 'placement', 'executed')


def postures_for(position, yaw):
    """{branch: (pre_grasp (6,), grasp (6,))} for the IK branches that reach both poses.

    The pre-grasp angles are taken nearest to the grasp angles (modulo 2 pi)
    so that the vertical move is a short joint path; a branch whose
    pre-grasp then leaves the joint limits is dropped.
    """
    grasp, branches = rm.inverse_kinematics_down(position, yaw, return_branches=True)
    above = np.asarray(position, dtype=float) + [0.0, 0.0, config.PRE_GRASP_HEIGHT]
    pre, pre_branches = rm.inverse_kinematics_down(above, yaw, return_branches=True)
    pre_by_branch = dict(zip(pre_branches.tolist(), pre))
    out = {}
    for b, q in zip(branches.tolist(), grasp):
        if b not in pre_by_branch:
            continue
        p = q + rm.wrap_angle(pre_by_branch[b] - q)
        if rm.within_limits(p):
            out[b] = (p, q)
    return out


class PatternCollector:
    """Runs the IK-guided sequences in a ``eyehand_sim.world.World``."""

    def __init__(self, world, mode='fast', camera='fixed', image_size=config.IMAGE_SIZE,
                 shape_threshold=SHAPE_THRESHOLD):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        if camera not in CAMERAS:
            raise ValueError(f'camera must be one of {CAMERAS}, got {camera!r}')
        self.world = world
        self.mode = mode
        self.camera = camera
        self.image_size = tuple(int(v) for v in image_size)
        self.shape_threshold = shape_threshold
        self.head = StereoHead(*self.image_size)
        self.fixed_gaze = self.head.gaze_at(FIXED_GAZE_POINT)[:2]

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

    def view(self, brick_xyz):
        """(pan, tilt) foveating the brick and the shape features of the left image."""
        pan, tilt, _ = self.head.gaze_at(brick_xyz)
        look = self.fixed_gaze if self.camera == 'fixed' else (pan, tilt)
        self.world.set_joints(self._joints(ARM_HOME))
        self.world.set_pan_tilt(*look)
        image = self.world.render('left', self.image_size)
        return (pan, tilt), shape_features(image, self.shape_threshold)

    def placement(self, rng):
        """One placement: a list of 0 or 2 pattern dicts, and why it was skipped (or None)."""
        x = rng.uniform(*config.REACHABLE_RECT_X)
        y = rng.uniform(*config.REACHABLE_RECT_Y)
        yaw = rng.uniform(0.0, 2 * math.pi)
        position = np.array([x, y, config.BRICK_GRASP_Z])
        options = postures_for(position, yaw)
        branches = sorted(options)
        if len(branches) < 2:
            return [], 'fewer than 2 IK solutions'
        first, second = rng.choice(branches, 2, replace=False)
        brick_yaw = brick_yaw_for_grasp_yaw(yaw)
        brick_xyz = np.array([x, y, BRICK_CENTRE_Z])
        self.world.place_brick(x, y, brick_yaw)
        pre, grasp = options[first]
        why = self.sequence_fails(pre, grasp)
        if why is not None:
            return [], why
        if self.mode == 'faithful':
            self.world.place_brick(x, y, brick_yaw)  # exactly where the labels say
        pan_tilt, shape = self.view(brick_xyz)
        patterns = []
        for b, executed in ((first, True), (second, False)):
            pre, grasp = options[b]
            patterns.append({'pre_grasp_postures': pre, 'grasp_postures': grasp, 'pan_tilt': pan_tilt,
                             'shape': shape, 'brick_pose': [x, y, BRICK_CENTRE_Z, brick_yaw],
                             'grasp_position': position, 'grasp_yaw': yaw, 'branch': b, 'executed': executed})
        return patterns, None


def collect_patterns(n_patterns, seed=0, split='train', mode='fast', camera='fixed', image_size=config.IMAGE_SIZE,
                     world=None, progress=True):
    """Collect ``n_patterns`` patterns (two per placement); returns the data dict."""
    if split not in SPLITS:
        raise ValueError(f'split must be one of {tuple(SPLITS)}, got {split!r}')
    if n_patterns < 1:
        raise ValueError(f'n_patterns must be >= 1, got {n_patterns}')
    rng = generator(seed, SPLITS[split])
    own_world = world is None
    if own_world:
        from eyehand_sim.world import World
        world = World(gui=False, seed=seed, num_objects=0, image_size=tuple(image_size))
    collector = PatternCollector(world, mode, camera, image_size)
    rows, skipped, placements = [], {}, 0
    start = time.perf_counter()
    try:
        with tqdm(total=n_patterns, desc=f'collect_grasp {split} ({mode}, {camera})', unit='pattern',
                  disable=not progress, file=sys.stderr) as bar:
            while len(rows) < n_patterns:
                patterns, why = collector.placement(rng)
                if why is not None:
                    skipped[why] = skipped.get(why, 0) + 1
                for p in patterns[:n_patterns - len(rows)]:
                    p['placement'] = placements
                    rows.append(p)
                    bar.update(1)
                placements += 1
    finally:
        if own_world and hasattr(world, 'close'):
            world.close()
    data = {k: np.array([r[k] for r in rows]) for k in ARRAYS}
    data.update(seed=np.array(seed), split=np.array(split), mode=np.array(mode), camera_mode=np.array(camera),
                image_size=np.array(image_size, dtype=int), shape_threshold=np.array(SHAPE_THRESHOLD),
                placements=np.array(placements), skipped=np.array(json.dumps(skipped)),
                seconds=np.array(time.perf_counter() - start))
    return data


def save_patterns(path, data):
    return save_npz(path, KIND, VERSION, **data)


def load_patterns(path):
    return load_npz(path, KIND, VERSION, required=ARRAYS + ('camera_mode', 'image_size', 'shape_threshold'))


def patterns(path=None, n_patterns=PAPER_PATTERNS, seed=0, split='train', mode='fast', camera='fixed',
             image_size=config.IMAGE_SIZE, progress=True):
    """Load the patterns file, collecting (and saving) it first when missing."""
    path = path or default_patterns_path(split, seed, n_patterns, mode, camera)
    if os.path.exists(path):
        data = load_patterns(path)
        if tuple(data['image_size']) != tuple(image_size):
            raise ValueError(f'{path}: patterns of {tuple(int(v) for v in data["image_size"])} px images, asked for '
                             f'{tuple(image_size)}; delete the file or name another one')
        return data, path
    data = collect_patterns(n_patterns, seed, split, mode, camera, image_size, progress=progress)
    save_patterns(path, data)
    return data, path


def main(argv=None):
    parser = argparse.ArgumentParser(prog='collect_grasp', description=__doc__.split('\n\n')[0])
    parser.add_argument('--split', choices=tuple(SPLITS), default='train',
                        help="'train' or 'test' (independent seed streams)")
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--patterns', type=int, default=None,
                        help=f'number of patterns (default {PAPER_PATTERNS} for train, {PAPER_TEST_PATTERNS} for test)')
    parser.add_argument('--mode', choices=MODES, default='fast')
    parser.add_argument('--camera', choices=CAMERAS, default='fixed')
    parser.add_argument('--image-size', type=int, nargs=2, default=list(config.IMAGE_SIZE), metavar=('W', 'H'))
    parser.add_argument('--output', default=None, help='npz file (default under data/, $EYEHAND_DATA_DIR overrides)')
    args = parser.parse_args(argv)
    n = args.patterns or (PAPER_PATTERNS if args.split == 'train' else PAPER_TEST_PATTERNS)
    path = args.output or default_patterns_path(args.split, args.seed, n, args.mode, args.camera)
    data = collect_patterns(n, args.seed, args.split, args.mode, args.camera, tuple(args.image_size))
    save_patterns(path, data)
    print(f'{path}: {n} patterns from {int(data["placements"])} placements, skipped {data["skipped"]}, '
          f'{float(data["seconds"]):.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
