#!/usr/bin/env python3
"""How far true robots are from the nominal model: for robot seeds 0..N-1, the nominal vs the true cameras'
projection of the table centre (px) and the head's pointing error (physical - commanded, deg).

    .venv/bin/python scripts/measure_robot.py [--robots 5]
"""
import argparse
import math
import numpy as np
from eyehand_common.seeds import generator
from eyehand_sim.true_robot import TrueRobot
from eyehand_sim.world import World

ORIGIN = np.zeros((1, 3))
parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
parser.add_argument('--robots', type=int, default=5)
for seed in range(parser.parse_args().robots):
    robot = TrueRobot.draw(seed)
    with World(seed=0, num_objects=0, robot=robot) as w:
        pan, tilt, _ = w.head.gaze_at((0.0, 0.0, 0.0))   # the start-up gaze, by the nominal model
        d = {}
        for eye in ('left', 'right'):
            uv_true = w.true_head.project(ORIGIN, pan, tilt, eye)[0][0]
            uv_nom = w.head.project(ORIGIN, pan, tilt, eye)[0][0]
            d[eye] = float(np.linalg.norm(uv_true - uv_nom))
        rng = generator(seed, 'test')
        errors = []
        for _ in range(300):
            c = (rng.uniform(-0.5, 0.5), rng.uniform(0.5, 1.2))
            target = w.command_pan_tilt(*c)
            w.move_head(*target)
            errors.append(np.subtract(w.pan_tilt(), c))
        e = np.degrees(np.abs(errors))
        print(f'robot {seed}: table centre nominal vs true projection left {d["left"]:.2f} px, right {d["right"]:.2f} px; '
              f'head pointing |physical - commanded| over 300 random moves: pan mean {e[:, 0].mean():.3f} max '
              f'{e[:, 0].max():.3f} deg, tilt mean {e[:, 1].mean():.3f} max {e[:, 1].max():.3f} deg '
              f'(backlash pan {math.degrees(robot.backlash[0]):.3f}, tilt {math.degrees(robot.backlash[1]):.3f} deg)')
