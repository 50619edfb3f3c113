#!/usr/bin/env python3
"""Speed of the simulator cores, and how many IK branches reach the brick.

    .venv/bin/python scripts/bench_sim.py [--seed 0] [--steps 2400] [--renders 20]
                                          [--placements 50] [--out bench_sim.json]

Measures: physics steps per second (arm holding, 30 objects), stereo render
time (ER_TINY_RENDERER) at 320 x 240 and 640 x 480, camera-model projection
throughput, and for random brick placements in the grasp rectangle the
number of facing-down IK branches within limits and the number whose
home -> pre-grasp -> grasp joint paths are collision-free. Results are
printed and, with --out, written atomically as JSON.
"""
import argparse
import json
import math
import os
import platform
import time

import numpy as np
from tqdm import tqdm

from eyehand_common.io import save_json
from eyehand_common.seeds import generator
from eyehand_sim import config
from eyehand_sim import robot_model as rm
from eyehand_sim.world import World


def bench_physics(world, steps):
    world.step(10)
    t0 = time.perf_counter()
    for _ in tqdm(range(steps // 100), desc='physics', unit='x100 steps', leave=False):
        world.step(100)
    dt = time.perf_counter() - t0
    return {'steps': steps // 100 * 100, 'seconds': dt, 'steps_per_s': steps // 100 * 100 / dt,
            'real_time_factor': steps // 100 * 100 * config.TIME_STEP / dt}


def bench_render(world, size, renders):
    world.render_stereo(size)
    times = []
    for _ in tqdm(range(renders), desc=f'stereo {size[0]}x{size[1]}', leave=False):
        t0 = time.perf_counter()
        world.render_stereo(size)
        times.append(time.perf_counter() - t0)
    return {'size': list(size), 'renders': renders, 'stereo_ms_median': 1000 * float(np.median(times)),
            'stereo_ms_min': 1000 * float(np.min(times))}


def bench_project(world, seed):
    rng = generator(seed, 'eval')
    n = 100_000
    pans = rng.uniform(*config.PAN_LIMITS, n)
    tilts = rng.uniform(0.3, 1.2, n)
    points = rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 0.05], (n, 1, 3))
    t0 = time.perf_counter()
    world.head.project(points, pans, tilts, 'left')
    world.head.project(points, pans, tilts, 'right')
    dt = time.perf_counter() - t0
    return {'movements': n, 'seconds_both_eyes': dt, 'movements_per_s': n / dt}


def bench_branches(world, placements, seed):
    rng = generator(seed, 'eval')
    within, free, paths_s = [], [], []
    for _ in tqdm(range(placements), desc='IK branches', leave=False):
        x = rng.uniform(*config.REACHABLE_RECT_X)
        y = rng.uniform(*config.REACHABLE_RECT_Y)
        yaw = rng.uniform(-math.pi, math.pi)
        world.place_brick(x, y, yaw)
        closing = yaw + math.pi / 2
        pre, pb_ = rm.inverse_kinematics_down((x, y, config.BRICK_GRASP_Z + config.PRE_GRASP_HEIGHT), closing, True)
        grasp, gb = rm.inverse_kinematics_down((x, y, config.BRICK_GRASP_Z), closing, True)
        common = [b for b in gb if b in pb_]
        within.append(len(common))
        home = np.array(config.ARM_HOME)
        ok = 0
        for b in common:
            q_pre, q_grasp = pre[list(pb_).index(b)], grasp[list(gb).index(b)]
            t0 = time.perf_counter()
            if not world.path_collides(home, q_pre) and not world.path_collides(q_pre, q_grasp):
                ok += 1
            paths_s.append(time.perf_counter() - t0)
        free.append(ok)
    return {'placements': placements, 'branches_within_limits_mean': float(np.mean(within)),
            'branches_within_limits_min': int(np.min(within)),
            'branches_collision_free_mean': float(np.mean(free)),
            'branches_collision_free_min': int(np.min(free)),
            'placements_with_2_or_more_free': float(np.mean(np.array(free) >= 2)),
            'path_check_ms_median': 1000 * float(np.median(paths_s))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--steps', type=int, default=2400)
    ap.add_argument('--renders', type=int, default=20)
    ap.add_argument('--placements', type=int, default=50)
    ap.add_argument('--out', default=None, help='write the results to this JSON file')
    args = ap.parse_args(argv)

    results = {'seed': args.seed, 'machine': f'{platform.node()} {platform.processor() or platform.machine()}, '
               f'{os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}', 'renderer': 'ER_TINY_RENDERER'}
    with World(seed=args.seed, num_objects=config.NUM_OBJECTS) as world:
        results['physics'] = bench_physics(world, args.steps)
        results['render'] = [bench_render(world, size, args.renders) for size in ((320, 240), (640, 480))]
        results['project'] = bench_project(world, args.seed)
    with World(seed=args.seed, num_objects=0) as world:
        results['ik_branches'] = bench_branches(world, args.placements, args.seed)
    results['load_after'] = os.getloadavg()[0]
    print(json.dumps(results, indent=2))
    if args.out:
        save_json(args.out, results)


if __name__ == '__main__':
    main()
