#!/usr/bin/env python3
"""Stereo image rate of sim_node beside the raw render loop, in one run.

    .venv/bin/python scripts/bench_sim_node.py [--seed 0] [--size 320x240] [--renders 30]
                                               [--seconds 10] [--steps 2400]
                                               [--out bench_sim_node.json]

Rows, measured one after the other on the same scene (seed, 30 objects):

- raw: ``World.render_stereo()`` in a tight loop in this process, before and
  after the node runs (the ratio uses their mean, so load drift shows);
- node, flat out: ``sim_node`` in its own process with ``image_rate_hz``
  far above what rendering allows (one stereo pair per physics step),
  complete stereo pairs (both eyes, same stamp) received here by an rclpy
  node (the contract's topics and QoS; rmw_fastrtps_cpp);
- node, defaults: the node at its default rates (10 Hz stereo 320x240,
  50 Hz joint states, 240 physics steps per wall second), for the
  real-time factor it keeps;
- plain timer, defaults: the same node with one physics step per timer
  callback instead of the steps wall time says are due (what a bare rclpy
  timer gives: it skips the periods a render overruns);
- physics: ``World.step()`` in a tight loop beside the node's physics
  timer flat out with no image subscriber (so nothing is rendered).

The real-time factor is sim seconds (/clock) per wall second. On a shared
machine wall-clock rates swing with other processes' load, so each row also
gives CPU time per stereo pair (this process's for the raw loop, the node
process's from /proc for the node) and the rate that CPU time allows; the
ratio to raw is given on both bases. Target: the flat-out node keeps >= 0.85
of the raw rate. Results are printed as a table and, with --out, written
atomically as JSON.
"""
import argparse
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time

from tqdm import tqdm

os.environ.setdefault('ROS_DOMAIN_ID', str(30 + os.getpid() % 60))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from eyehand_common.interfaces import TOPICS, stamp_seconds  # noqa: E402
from eyehand_common.io import save_json  # noqa: E402
from eyehand_sim import config  # noqa: E402
from eyehand_sim.world import World  # noqa: E402

SIM_NODE = [os.path.join(os.path.dirname(sys.executable), 'sim_node')]
# the node with one physics step per timer callback, for comparison
PLAIN_TIMER_NODE = [sys.executable, '-c', 'import sys; from eyehand_sim import sim_node; '
                    'sim_node.SimNode.on_physics_timer = sim_node.SimNode.physics_step; sim_node.main(sys.argv)']


def process_cpu_s(pid):
    """User + system CPU seconds of a process (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def raw_rate(seed, size, renders, label):
    with World(seed=seed, num_objects=config.NUM_OBJECTS, image_size=size) as world:
        world.render_stereo()
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in tqdm(range(renders), desc=label, unit='pair', leave=False):
            world.render_stereo()
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {'pairs': renders, 'seconds': dt, 'pairs_per_s': renders / dt, 'cpu_ms_per_pair': 1000 * cpu / renders}


def raw_physics(seed, steps, label):
    with World(seed=seed, num_objects=config.NUM_OBJECTS) as world:
        world.step(10)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in tqdm(range(steps // 100), desc=label, unit='x100 steps', leave=False):
            world.step(100)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = steps // 100 * 100
    return {'steps': n, 'seconds': dt, 'steps_per_s': n / dt, 'cpu_ms_per_step': 1000 * cpu / n}


def node_rate(seed, size, seconds, params, label, images=True, command=SIM_NODE):
    args = command + ['--ros-args', '-p', f'seed:={seed}', '-p', f'image_width:={size[0]}',
                      '-p', f'image_height:={size[1]}'] + [a for k, v in params.items() for a in ('-p', f'{k}:={v}')]
    log = tempfile.TemporaryFile(mode='w+')
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=log, text=True)
    node = rclpy.create_node('bench_sim_node')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stamps = {'left': [], 'right': []}
    clock = []

    def keep(eye):
        return lambda m: stamps[eye].append((time.perf_counter(), m.header.stamp.sec, m.header.stamp.nanosec))
    for eye in (stamps if images else ()):
        t = TOPICS[f'/stereo/{eye}/image_raw']
        node.create_subscription(t.type, t.name, keep(eye), t.qos)
    t = TOPICS['/clock']
    node.create_subscription(t.type, t.name, lambda m: clock.append((time.perf_counter(), stamp_seconds(m.clock))),
                             t.qos)
    try:
        end = time.monotonic() + 60.0
        while not ((stamps['left'] and stamps['right']) if images else clock):
            if proc.poll() is not None or time.monotonic() > end:
                log.seek(0)
                raise SystemExit(f'sim_node gave no {"images" if images else "clock"} ({label}): ' + log.read()[-2000:])
            executor.spin_once(timeout_sec=0.05)
        warm = time.monotonic() + 2.0
        while time.monotonic() < warm:
            executor.spin_once(timeout_sec=0.05)
        t0, c0 = time.perf_counter(), process_cpu_s(proc.pid)
        with tqdm(total=int(seconds), desc=label, unit='s', leave=False) as bar:
            while (now := time.perf_counter()) < t0 + seconds:
                executor.spin_once(timeout_sec=0.05)
                if int(now - t0) > bar.n:
                    bar.update(int(now - t0) - bar.n)
        t1, c1 = time.perf_counter(), process_cpu_s(proc.pid)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()

    def in_window(rows):
        return [r for r in rows if t0 <= r[0] <= t1]
    left = {(s, n) for _, s, n in in_window(stamps['left'])}
    right = {(s, n) for _, s, n in in_window(stamps['right'])}
    pairs = len(left & right)
    ticks = in_window(clock)
    rtf = (ticks[-1][1] - ticks[0][1]) / (ticks[-1][0] - ticks[0][0]) if len(ticks) > 1 else float('nan')
    sim_s = ticks[-1][1] - ticks[0][1] if len(ticks) > 1 else float('nan')
    return {'steps_per_s': rtf / config.TIME_STEP, 'cpu_ms_per_step': 1000 * (c1 - c0) * config.TIME_STEP / sim_s,
            'params': params, 'seconds': t1 - t0, 'pairs': pairs, 'pairs_per_s': pairs / (t1 - t0),
            'cpu_ms_per_pair': 1000 * (c1 - c0) / pairs if pairs else float('nan'),
            'node_cpu_fraction': (c1 - c0) / (t1 - t0),
            'left_only': len(left - right), 'right_only': len(right - left), 'real_time_factor': rtf}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--size', default='320x240', help='WIDTHxHEIGHT')
    ap.add_argument('--renders', type=int, default=30, help='stereo pairs per raw loop')
    ap.add_argument('--steps', type=int, default=2400, help='physics steps of the raw physics loop')
    ap.add_argument('--seconds', type=float, default=10.0, help='measured window per node run')
    ap.add_argument('--out', default=None, help='write the results to this JSON file')
    args = ap.parse_args(argv)
    try:
        size = tuple(int(v) for v in args.size.lower().split('x'))
        assert len(size) == 2 and min(size) > 0
    except (ValueError, AssertionError):
        ap.error(f'--size must be WIDTHxHEIGHT, got {args.size!r}')

    rclpy.init()
    results = {'seed': args.seed, 'size': list(size), 'rmw': rclpy.get_rmw_implementation_identifier(),
               'machine': f'{platform.node()} {platform.machine()}, {os.cpu_count()} cpus',
               'load_before': os.getloadavg()[0]}
    results['raw_before'] = raw_rate(args.seed, size, args.renders, 'raw render loop')
    results['node_flat_out'] = node_rate(args.seed, size, args.seconds, {'image_rate_hz': 1000.0}, 'node flat out')
    results['node_defaults'] = node_rate(args.seed, size, args.seconds, {}, 'node defaults')
    results['plain_timer_defaults'] = node_rate(args.seed, size, args.seconds, {}, 'plain timer defaults',
                                                command=PLAIN_TIMER_NODE)
    results['raw_after'] = raw_rate(args.seed, size, args.renders, 'raw render loop')
    results['physics_raw'] = raw_physics(args.seed, args.steps, 'raw physics loop')
    results['physics_node'] = node_rate(args.seed, size, args.seconds, {'physics_rate_hz': 100000.0},
                                        'node physics flat out', images=False)
    results['load_after'] = os.getloadavg()[0]
    rclpy.try_shutdown()
    raw = 0.5 * (results['raw_before']['pairs_per_s'] + results['raw_after']['pairs_per_s'])
    raw_cpu = 0.5 * (results['raw_before']['cpu_ms_per_pair'] + results['raw_after']['cpu_ms_per_pair'])
    flat = results['node_flat_out']
    results['raw_pairs_per_s_mean'] = raw
    results['raw_cpu_ms_per_pair_mean'] = raw_cpu
    results['node_over_raw_wall'] = flat['pairs_per_s'] / raw
    results['node_over_raw_cpu'] = raw_cpu / flat['cpu_ms_per_pair']

    rows = [('raw render loop (before)', results['raw_before'], None),
            ('sim_node flat out (image_rate_hz 1000)', flat, flat['real_time_factor']),
            ('sim_node defaults (10 Hz, 240 steps/s)', results['node_defaults'],
             results['node_defaults']['real_time_factor']),
            ('plain timer defaults (1 step/callback)', results['plain_timer_defaults'],
             results['plain_timer_defaults']['real_time_factor']),
            ('raw render loop (after)', results['raw_after'], None)]
    print(f'\nstereo pairs {size[0]}x{size[1]}, seed {args.seed}, {config.NUM_OBJECTS} objects, '
          f'load {results["load_before"]:.1f} -> {results["load_after"]:.1f}')
    print(f'{"":40s} {"pairs/s":>8s} {"/raw":>5s} {"CPU ms/pair":>11s} {"pairs/CPU-s":>11s} {"/raw":>5s} {"RTF":>5s}')
    for name, r, rtf in rows:
        print(f'{name:40s} {r["pairs_per_s"]:8.1f} {r["pairs_per_s"] / raw:5.2f} {r["cpu_ms_per_pair"]:11.1f} '
              f'{1000.0 / r["cpu_ms_per_pair"]:11.1f} {raw_cpu / r["cpu_ms_per_pair"]:5.2f} '
              f'{"" if rtf is None else f"{rtf:5.2f}":>5s}')
    print(f'\nphysics steps ({config.NUM_OBJECTS} objects; the node without image subscribers, '
          f'physics_rate_hz 100000)')
    print(f'{"":40s} {"steps/s":>8s} {"/raw":>5s} {"CPU ms/step":>11s} {"/raw":>5s}')
    pr, pn = results['physics_raw'], results['physics_node']
    for name, r in (('raw World.step loop', pr), ('sim_node physics timer', pn)):
        print(f'{name:40s} {r["steps_per_s"]:8.0f} {r["steps_per_s"] / pr["steps_per_s"]:5.2f} '
              f'{r["cpu_ms_per_step"]:11.2f} {pr["cpu_ms_per_step"] / r["cpu_ms_per_step"]:5.2f}')
    ok = results['node_over_raw_cpu'] >= 0.85
    print(f'target: node flat out >= 0.85 of raw: {results["node_over_raw_cpu"]:.2f} by CPU time per pair, '
          f'{results["node_over_raw_wall"]:.2f} by wall-clock rate ({"met" if ok else "NOT met"} by CPU time)')
    if args.out:
        save_json(args.out, results)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
