#!/usr/bin/env python3
"""Where a true robot's arm puts the gripper in height for the nominal IK solutions of one grasp.

With ``--grasp-height ik`` (the paper's) the eye-arm model's labels are nominal IK postures; a true robot's arm joints sit off their
commanded angles (true_robot arm offsets), so its IK branches put the physical gripper at different heights
for the same grasp. eval_grasp judges a recall against the physical pose of the executed label; a model that
recalls another branch than the one executed (the paper's one-to-many recall cannot know which was) is off
by the difference even when its recall is perfect. For robot seeds 0..N-1 and random grasps over the
reachable rectangle: per branch the physical grasp height above its nominal one, the mean spread between
branches, and the z error a perfect recall of a random valid branch makes against a random executed one.
The default ``--grasp-height touch`` labels (a guarded descent to the table) do not have this floor.

    .venv/bin/python scripts/measure_ik_heights.py [--robots 5] [--grasps 300]
"""
import argparse

import numpy as np

from eyehand_common.seeds import generator
from eyehand_description import config
from eyehand_sim import robot_model as rm
from eyehand_sim.true_robot import TrueRobot

parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
parser.add_argument('--robots', type=int, default=5)
parser.add_argument('--first', type=int, default=0, help='first robot seed')
parser.add_argument('--grasps', type=int, default=300)
args = parser.parse_args()
for seed in range(args.first, args.first + args.robots):
    offsets = np.array(TrueRobot.draw(seed).arm_offsets)
    rng = generator(0, 'test')
    spread, blind, by_branch = [], [], {}
    for _ in range(args.grasps):
        target = (rng.uniform(*config.REACHABLE_RECT_X), rng.uniform(*config.REACHABLE_RECT_Y), config.BRICK_GRASP_Z)
        solutions, branches = rm.inverse_kinematics_down(target, rng.uniform(0.0, 2 * np.pi), return_branches=True)
        if len(solutions) < 2:
            continue
        z = rm.forward_kinematics(np.asarray(solutions) + offsets)[:, 2, 3] - config.BRICK_GRASP_Z
        for b, dz in zip(branches, z):
            by_branch.setdefault(int(b), []).append(dz)
        spread.append(z.max() - z.min())
        blind.append(np.abs(z[:, None] - z[None, :]).mean())
    per_branch = ', '.join(f'{b}: {1e3 * np.mean(v):+.1f}' for b, v in sorted(by_branch.items()))
    print(f'robot {seed}: physical grasp height above the nominal, mm, per IK branch {per_branch}; spread between '
          f'branches {1e3 * np.mean(spread):.1f} mm; z error of a perfect branch-blind recall '
          f'{1e3 * np.mean(blind):.2f} mm ({len(spread)} grasps)')
