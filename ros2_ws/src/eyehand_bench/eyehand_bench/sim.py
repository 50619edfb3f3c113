"""sim: sim_node's stereo rate against the raw render loop (``World.render_stereo`` in this process, before
and after the node runs), the node flat out (image_rate_hz 1000) and at its defaults (its real-time factor, image
pairs per sim second against the configured rate, the longest /joint_states gap), sim_node's physics timer flat out
against a raw ``World.step`` loop; plus 640x480 render time, camera-model projection throughput and IK branches per
brick placement. The node's CPU time is that of its process tree."""
import math
import os
import signal
import subprocess
import tempfile
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from eyehand_common.interfaces import CLOCK, IMAGE, JOINT_STATES, TOPICS, stamp_seconds
from eyehand_common.seeds import generator
from eyehand_description import config
from eyehand_sim import robot_model as rm
from eyehand_sim.camera_model import StereoHead
from eyehand_sim.world import World

from .timing import console_script, log, timed, tree_cpu_s


def raw_render(seed, size, renders, label):
    with World(seed=seed, num_objects=config.NUM_OBJECTS, image_size=size) as world:
        world.render_stereo()
        (_, wall, cpu) = timed(lambda: [world.render_stereo() for _ in range(renders)])
    log(f'  {label}: {renders / wall:.1f} pairs/s')
    return {'pairs': renders, 'seconds': wall, 'pairs_per_s': renders / wall, 'cpu_ms_per_pair': 1000 * cpu / renders,
            'size': list(size)}


def raw_physics(seed, steps):
    with World(seed=seed, num_objects=config.NUM_OBJECTS) as world:
        world.step(10)
        (_, wall, cpu) = timed(lambda: [world.step(100) for _ in range(steps // 100)])
    n = steps // 100 * 100
    log(f'  raw physics: {n / wall:.0f} steps/s')
    return {'steps': n, 'seconds': wall, 'steps_per_s': n / wall, 'cpu_ms_per_step': 1000 * cpu / n,
            'real_time_factor': n * config.TIME_STEP / wall}


def node_run(seed, size, seconds, warm_s, params, label, images=True):
    """sim_node in its own process; stereo pairs, /clock and /joint_states received here for ``seconds``."""
    cmd = [console_script('sim_node'), '--ros-args', '-p', f'seed:={seed}', '-p', f'image_width:={size[0]}',
           '-p', f'image_height:={size[1]}'] + [a for k, v in params.items() for a in ('-p', f'{k}:={v}')]
    errlog = tempfile.TemporaryFile(mode='w+')
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errlog, text=True, start_new_session=True)
    node = rclpy.create_node('bench_sim_node')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stamps = {'left': [], 'right': []}
    clock, joints = [], []

    def keep(eye):
        return lambda m: stamps[eye].append((time.perf_counter(), m.header.stamp.sec, m.header.stamp.nanosec))
    for eye in (stamps if images else ()):
        t = TOPICS[IMAGE[eye]]
        node.create_subscription(t.type, t.name, keep(eye), t.qos)
    t = TOPICS[CLOCK]
    node.create_subscription(t.type, t.name, lambda m: clock.append((time.perf_counter(), stamp_seconds(m.clock))),
                             t.qos)
    t = TOPICS[JOINT_STATES]
    # when sim_node published each (its DDS source timestamp on this process's perf_counter), not when this
    # process, busy with the images and /clock, got round to it
    node.create_subscription(t.type, t.name, lambda m, info: joints.append(
        info['source_timestamp'] * 1e-9 - (time.time() - time.perf_counter())), t.qos)
    try:
        end = time.monotonic() + 60.0
        while not ((stamps['left'] and stamps['right']) if images else clock):
            if proc.poll() is not None or time.monotonic() > end:
                errlog.seek(0)
                raise SystemExit(f'bench: sim_node gave no {"images" if images else "clock"} ({label}): '
                                 + errlog.read()[-2000:])
            executor.spin_once(timeout_sec=0.05)
        warm = time.monotonic() + warm_s
        while time.monotonic() < warm:
            executor.spin_once(timeout_sec=0.05)
        t0, c0 = time.perf_counter(), tree_cpu_s(proc.pid)
        while time.perf_counter() < t0 + seconds:
            executor.spin_once(timeout_sec=0.05)
        t1, c1 = time.perf_counter(), tree_cpu_s(proc.pid)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        errlog.close()

    def in_window(rows):
        return [r for r in rows if t0 <= r[0] <= t1]
    left = {(s, n) for _, s, n in in_window(stamps['left'])}
    right = {(s, n) for _, s, n in in_window(stamps['right'])}
    pairs = len(left & right)
    ticks = in_window(clock)
    sim_s = ticks[-1][1] - ticks[0][1] if len(ticks) > 1 else float('nan')
    rtf = sim_s / (ticks[-1][0] - ticks[0][0]) if len(ticks) > 1 else float('nan')
    gaps = np.diff([j for j in joints if t0 <= j <= t1])
    out = {'params': params, 'seconds': t1 - t0, 'pairs': pairs, 'pairs_per_s': pairs / (t1 - t0),
           'pairs_per_sim_s': pairs / sim_s if sim_s > 0 else float('nan'),
           'cpu_ms_per_pair': 1000 * (c1 - c0) / pairs if pairs else float('nan'),
           'node_cpu_fraction': (c1 - c0) / (t1 - t0), 'left_only': len(left - right),
           'right_only': len(right - left), 'real_time_factor': rtf, 'steps_per_s': rtf / config.TIME_STEP,
           'cpu_ms_per_step': 1000 * (c1 - c0) * config.TIME_STEP / sim_s if sim_s > 0 else float('nan'),
           'joint_states_max_gap_ms': float(gaps.max() * 1e3) if len(gaps) else float('nan'),
           'joint_states_per_s': (len(gaps) + 1) / (t1 - t0) if len(gaps) else 0.0}
    log(f'  {label}: {out["pairs_per_s"]:.1f} pairs/s, real-time factor {rtf:.3f}')
    return out


def project_rate(seed, n):
    head = StereoHead()
    rng = generator(seed, 'eval')
    pans = rng.uniform(*config.PAN_LIMITS, n)
    tilts = rng.uniform(0.3, 1.2, n)
    points = rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 0.05], (n, 1, 3))
    (_, wall, _) = timed(lambda: [head.project(points, pans, tilts, eye) for eye in ('left', 'right')])
    return {'movements': n, 'seconds_both_eyes': wall, 'movements_per_s': n / wall}


def ik_branches(seed, placements):
    """Facing-down IK branches within limits, and collision-free ones, per random brick placement."""
    rng = generator(seed, 'eval')
    within, free, paths_s = [], [], []
    home = np.array(config.ARM_HOME)
    with World(seed=seed, num_objects=0) as world:
        for _ in range(placements):
            x = rng.uniform(*config.REACHABLE_RECT_X)
            y = rng.uniform(*config.REACHABLE_RECT_Y)
            yaw = rng.uniform(-math.pi, math.pi)
            world.place_brick(x, y, yaw)
            closing = yaw + math.pi / 2
            pre, pb = rm.inverse_kinematics_down((x, y, config.BRICK_GRASP_Z + config.PRE_GRASP_HEIGHT), closing, True)
            grasp, gb = rm.inverse_kinematics_down((x, y, config.BRICK_GRASP_Z), closing, True)
            common = [b for b in gb if b in pb]
            within.append(len(common))
            ok = 0
            for b in common:
                q_pre, q_grasp = pre[list(pb).index(b)], grasp[list(gb).index(b)]
                (collides, wall, _) = timed(lambda: world.path_collides(home, q_pre) or
                                            world.path_collides(q_pre, q_grasp))
                ok += not collides
                paths_s.append(wall)
            free.append(ok)
    return {'placements': placements, 'branches_within_limits_mean': float(np.mean(within)),
            'branches_within_limits_min': int(np.min(within)),
            'branches_collision_free_mean': float(np.mean(free)),
            'branches_collision_free_min': int(np.min(free)),
            'placements_with_2_or_more_free': float(np.mean(np.array(free) >= 2)),
            'path_check_ms_p50': 1000 * float(np.median(paths_s)) if paths_s else float('nan')}


def run_sim(args):
    """The sim part, with this process's rclpy context (for the node runs' subscriptions) around it."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)   # Ctrl-C ends the bench
    try:
        return measure_sim(args)
    finally:
        rclpy.try_shutdown()


def measure_sim(args):
    size = (320, 240)
    out = {'size': list(size), 'num_objects': config.NUM_OBJECTS, 'seed': args.seed,
           'rmw': rclpy.get_rmw_implementation_identifier()}
    out['raw_before'] = raw_render(args.seed, size, args.renders, 'raw render loop (before)')
    out['node_flat_out'] = node_run(args.seed, size, args.node_s, args.warm_s, {'image_rate_hz': 1000.0},
                                    'sim_node flat out')
    out['node_defaults'] = node_run(args.seed, size, args.node_s, args.warm_s, {}, 'sim_node defaults')
    out['raw_after'] = raw_render(args.seed, size, args.renders, 'raw render loop (after)')
    out['physics_raw'] = raw_physics(args.seed, args.steps)
    out['physics_node'] = node_run(args.seed, size, args.node_s, args.warm_s, {'physics_rate_hz': 100000.0},
                                   'sim_node physics flat out (no image subscriber)', images=False)
    out['render_640x480'] = raw_render(args.seed, (640, 480), max(3, args.renders // 2), 'raw render 640x480')
    out['project'] = project_rate(args.seed, args.project)
    out['ik_branches'] = ik_branches(args.seed, args.placements)
    raw = 0.5 * (out['raw_before']['pairs_per_s'] + out['raw_after']['pairs_per_s'])
    raw_cpu = 0.5 * (out['raw_before']['cpu_ms_per_pair'] + out['raw_after']['cpu_ms_per_pair'])
    flat, dflt = out['node_flat_out'], out['node_defaults']
    out['raw_pairs_per_s_mean'] = raw
    out['raw_cpu_ms_per_pair_mean'] = raw_cpu
    out['node_over_raw_wall'] = flat['pairs_per_s'] / raw
    out['node_over_raw_cpu'] = raw_cpu / flat['cpu_ms_per_pair']
    out['default_image_rate_hz'] = 10.0
    out['defaults_pairs_over_configured'] = dflt['pairs_per_sim_s'] / out['default_image_rate_hz']
    out['defaults_real_time_factor'] = dflt['real_time_factor']
    out['physics_node_over_raw'] = out['physics_node']['steps_per_s'] / out['physics_raw']['steps_per_s']
    print(f'\nsim_node, stereo {size[0]}x{size[1]}, seed {args.seed}, {config.NUM_OBJECTS} objects '
          f'({out["rmw"]}; CPU of the node = its process tree)')
    print(f'{"":44s} {"pairs/s":>8s} {"/raw":>5s} {"CPU ms/pair":>11s} {"/raw":>5s} {"RTF":>6s}')
    for name, r, rtf in (('raw render loop (before)', out['raw_before'], None),
                         ('sim_node flat out (image_rate_hz 1000)', flat, flat['real_time_factor']),
                         ('sim_node defaults (10 Hz, 240 steps/s)', dflt, dflt['real_time_factor']),
                         ('raw render loop (after)', out['raw_after'], None)):
        print(f'{name:44s} {r["pairs_per_s"]:8.1f} {r["pairs_per_s"] / raw:5.2f} {r["cpu_ms_per_pair"]:11.1f} '
              f'{raw_cpu / r["cpu_ms_per_pair"]:5.2f} {"" if rtf is None else f"{rtf:6.3f}":>6s}')
    print(f'defaults: {dflt["pairs_per_sim_s"]:.2f} pairs per sim second of 10 configured, longest {JOINT_STATES} gap '
          f'{dflt["joint_states_max_gap_ms"]:.0f} ms; physics: sim_node {out["physics_node"]["steps_per_s"]:.0f} '
          f'steps/s, raw World.step {out["physics_raw"]["steps_per_s"]:.0f}')
    return out
