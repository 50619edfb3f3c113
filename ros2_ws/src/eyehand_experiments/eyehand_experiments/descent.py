"""The guarded descent: how a real arm puts a held brick down on a table whose height it knows only nominally.

The arm, holding the brick, starts ``above`` the nominal grasp height (the highest start its IK branch reaches,
down to the nominal height), and lowers it along the linear joint path to the branch's posture ``below`` the
nominal height at ``speed``, streaming the path to the motors as a trajectory controller would. At every
physics step it reads its joints' effort estimates (``World.arm_efforts``: the motors' torques, with the
robot's reading noise). Before it moves it averages ``baseline_s`` of them at rest; from ``settle_s`` after it
set off (the start's acceleration moves the shoulder by about 3 N m for a few steps) the brick has touched when
any joint's effort leaves that baseline by more than ``threshold`` on two readings in a row. The arm then goes
back to the last posture it was commanded before the first of them (a position controller held below the touch
presses the brick into the table with tens of newtons, and fingers pressed so do not open) and holds it; that
posture is the grasp label. Nothing here asks the simulator
where the table, the brick or the gripper is: the nominal IK and the robot's own effort readings only.
"""
import math

import numpy as np

from eyehand_description import config

DESCENT_ABOVE = 0.010       # m above the nominal grasp height the descent starts (the arm's joint offsets put
DESCENT_BELOW = 0.010       #   the physical gripper a few mm off it); m below it, it gives up
DESCENT_SPEED = 0.010       # m/s: 0.04 mm per physics step
BASELINE_S = 0.1            # s of effort readings averaged at rest before the descent
SETTLE_S = 0.05             # s after setting off before the efforts are judged (0.5 mm of travel)
EFFORT_THRESHOLD = 0.6      # N m: a touch (6 sd of the true robot's reading noise; the brick on the table moves
                            #   the shoulder and elbow by 1-3 N m within a step, the slow descent itself < 0.1)
CONFIRM_READINGS = 2        # readings in a row over the threshold
START_STEP = 0.001          # m: the start is lowered in these steps to where the branch reaches


class GuardedDescent:
    """The guarded descent's plan (:meth:`plan`, from the nominal IK) and its run on the arm (:meth:`run`)."""

    def __init__(self, above=DESCENT_ABOVE, below=DESCENT_BELOW, speed=DESCENT_SPEED, baseline_s=BASELINE_S,
                 settle_s=SETTLE_S, threshold=EFFORT_THRESHOLD, confirm=CONFIRM_READINGS):
        if not (above >= 0.0 and below > 0.0 and speed > 0.0 and baseline_s > 0.0 and settle_s >= 0.0
                and threshold > 0.0 and confirm >= 1):
            raise ValueError('the guarded descent needs above >= 0, below, speed, baseline_s and threshold > 0, '
                             'settle_s >= 0 and confirm >= 1')
        self.above, self.below, self.speed = float(above), float(below), float(speed)
        self.baseline_s, self.settle_s = float(baseline_s), float(settle_s)
        self.threshold, self.confirm = float(threshold), int(confirm)

    def plan(self, postures_at, branch):
        """(start height, start (pre-grasp, grasp), end height, end grasp) of IK ``branch`` from ``postures_at``
        (nominal height -> {branch: (pre-grasp, grasp)}), or None when the branch reaches no start or no end."""
        end = postures_at(config.BRICK_GRASP_Z - self.below).get(branch)
        if end is None:
            return None
        for step in range(int(round(self.above / START_STEP)), -1, -1):
            height = config.BRICK_GRASP_Z + step * START_STEP
            start = postures_at(height).get(branch)
            if start is not None:
                return height, start, config.BRICK_GRASP_Z - self.below, end[1]
        return None

    def run(self, world, start, end, start_height, end_height):
        """Lower the arm from the grasp posture ``start`` (where it is, at rest) towards ``end``. (nominal height,
        posture) where it felt the touch, the arm holding that posture; or (None, why) when it felt none."""
        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        baseline = np.mean([self._reading(world) for _ in range(max(1, int(round(self.baseline_s /
                                                                              config.TIME_STEP))))], axis=0)
        n = max(1, int(math.ceil((start_height - end_height) / self.speed / config.TIME_STEP)))
        qd = (end - start) / (n * config.TIME_STEP)
        settle = int(math.ceil(self.settle_s / config.TIME_STEP))
        world.start_arm_move()
        over = 0
        for k in range(1, n + 1):
            q = start + (k / n) * (end - start)
            world.command_arm(q, qd)
            world.step()
            efforts = world.arm_efforts()
            if k <= settle:
                continue
            over = over + 1 if np.max(np.abs(efforts - baseline)) > self.threshold else 0
            if over >= self.confirm:
                if k == settle + self.confirm:
                    world.command_arm(q)
                    return None, 'descent: touched at the start'
                k -= self.confirm
                q = start + (k / n) * (end - start)
                world.command_arm(q)
                world.step(int(round(config.SETTLE_S / config.TIME_STEP)))
                return start_height + (k / n) * (end_height - start_height), q
        world.command_arm(end)
        return None, f'descent: no touch felt within {1e3 * (config.BRICK_GRASP_Z - end_height):g} mm below ' \
                     'the grasp height'

    @staticmethod
    def _reading(world):
        world.step()
        return world.arm_efforts()
