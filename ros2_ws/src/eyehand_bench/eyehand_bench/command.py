"""command: the real sim_node and foveation_node, from a rendered stereo pair's stamp to the
/pan_tilt_controller/commands it causes (sim time, and its wall-clock equivalent at the measured real-time factor)."""
import os
import shutil
import signal
import subprocess
import tempfile
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from eyehand_common.interfaces import CLOCK, FOVEATION_GOAL, IMAGE, PAN_TILT_COMMANDS, TOPICS, stamp_seconds
from eyehand_experiments.foveation_collection import collect_geometric, make_geometry
from eyehand_foveation.controller import FoveationController

from .timing import console_script

EYES = tuple(IMAGE.values())


def train_small_model(folder):
    """A small foveation controller, as tests/conftest.py's `models` fixture trains it."""
    _, sv = make_geometry()
    s = collect_geometric(150000, seed=5, progress=False)
    fov = FoveationController(n_hidden=30, epochs=1000, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'])
    return str(fov.save(os.path.join(folder, 'foveation_controller.npz')))


class CommandProbe:
    """The bench's node: complete stereo pairs, /clock, and each pan/tilt command with the newest pair before it."""

    def __init__(self, node):
        self.node = node
        self.clock, self.pairs, self.complete, self.rows = None, {}, [], []
        self.clock_first = self.clock_last = None
        for eye in EYES:
            t = TOPICS[eye]
            node.create_subscription(t.type, t.name, self.on_image(eye), t.qos)
        node.create_subscription(TOPICS[CLOCK].type, CLOCK, self.on_clock, TOPICS[CLOCK].qos)
        cmd = TOPICS[PAN_TILT_COMMANDS]
        node.create_subscription(cmd.type, cmd.name, self.on_command, cmd.qos)
        goal = TOPICS[FOVEATION_GOAL]
        self.goal_pub = node.create_publisher(goal.type, goal.name, goal.qos)

    def on_image(self, topic):
        def cb(msg):
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            seen = self.pairs.setdefault(stamp, set())
            seen.add(topic)
            if len(seen) == len(EYES):
                self.complete.append((stamp_seconds(msg.header.stamp), time.monotonic()))
                del self.pairs[stamp]
                for old in [s for s in self.pairs if s < stamp]:
                    del self.pairs[old]
        return cb

    def on_clock(self, msg):
        self.clock = stamp_seconds(msg.clock)
        self.clock_first = self.clock_first or (self.clock, time.monotonic())
        self.clock_last = (self.clock, time.monotonic())

    def on_command(self, msg):
        wall = time.monotonic()
        if self.clock is None or not self.complete:
            return
        pair_stamp, pair_wall = self.complete[-1]
        self.rows.append((self.clock - pair_stamp, wall - pair_wall, pair_stamp, self.clock))


def start_nodes(args, env, model, folder):
    """sim_node and foveation_node in their own sessions, their output in log files: (procs, logs)."""
    commands = {
        'sim_node': [console_script('sim_node')]
        + (['--ros-args'] + [a for p in args.sim_param for a in ('-p', p)] if args.sim_param else []),
        'foveation_node': [console_script('foveation_node'), '--ros-args', '-p', 'use_sim_time:=true',
                           '-p', f'model_path:={model}'],
    }
    procs, logs = [], {}
    for name, cmd in commands.items():
        logs[name] = open(os.path.join(folder, f'{name}.log'), 'w+')
        procs.append((name, subprocess.Popen(cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT,
                                             start_new_session=True)))
    return procs, logs


def stop_nodes(procs, logs):
    for name, p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    for name, p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    for log in logs.values():
        log.close()


def probe(args, procs, logs):
    """Wait for a stereo pair and the goal subscriber, then send goals for ``args.command_s`` s: (probe, goals)."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)   # Ctrl-C ends the bench
    node = rclpy.create_node('bench_command_latency')
    p = CommandProbe(node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        end_startup = time.monotonic() + args.command_startup_s
        while not p.complete or p.goal_pub.get_subscription_count() == 0:
            for name, proc in procs:
                if proc.poll() is not None:
                    logs[name].seek(0)
                    raise RuntimeError(f'{name} exited with {proc.returncode}: {logs[name].read()[-800:]}')
            if time.monotonic() > end_startup:
                raise RuntimeError(f'no stereo pair / goal subscriber within {args.command_startup_s:.0f} s')
            executor.spin_once(timeout_sec=0.1)
        p.clock_first = None
        end = time.monotonic() + args.command_s
        next_goal = 0.0
        k = 0
        while time.monotonic() < end:
            if time.monotonic() >= next_goal:
                p.goal_pub.publish(String(data=args.goals[k % len(args.goals)]))
                k += 1
                next_goal = time.monotonic() + args.goal_period
            executor.spin_once(timeout_sec=0.05)
        return p, k
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def command_latency(args, env):
    """p50/p99 of (sim time at a pan/tilt command's arrival) - (stamp of the stereo pair that caused it)."""
    folder = tempfile.mkdtemp(prefix='bench_command_')
    procs, logs = [], {}
    try:
        model = args.foveation_model or train_small_model(folder)
        procs, logs = start_nodes(args, env, model, folder)
        p, goals = probe(args, procs, logs)
        rows = np.asarray([r[:2] for r in p.rows]) * 1e3
        out = {'commands': len(p.rows), 'goals_sent': goals, 'stereo_pairs_seen': len(p.complete),
               'model': args.foveation_model or 'trained here (small, as tests/conftest.py)', 'seconds': args.command_s,
               'rows': [dict(zip(('sim_s', 'wall_s', 'pair_stamp', 'clock'), r)) for r in p.rows]}
        (sim0, wall0), (sim1, wall1) = p.clock_first or (0, 0), p.clock_last or (0, 0)
        rtf = (sim1 - sim0) / (wall1 - wall0) if wall1 > wall0 else None
        out['real_time_factor'] = rtf
        if len(rows) and rtf:
            out.update(wall_equiv_p50_ms=float(np.percentile(rows[:, 0], 50)) / rtf,
                       wall_equiv_p99_ms=float(np.percentile(rows[:, 0], 99)) / rtf)
        if not len(rows):   # say why: the nodes' own words
            for name, log in logs.items():
                log.seek(0)
                out[f'{name}_log_tail'] = log.read()[-800:]
        if len(rows):
            sim, wall = rows[:, 0], rows[:, 1]
            out.update(sim_p50_ms=float(np.percentile(sim, 50)), sim_p99_ms=float(np.percentile(sim, 99)),
                       wall_p50_ms=float(np.percentile(wall, 50)), wall_p99_ms=float(np.percentile(wall, 99)),
                       sim_max_ms=float(sim.max()), negative=int((sim < 0).sum()))
        return out
    finally:
        stop_nodes(procs, logs)
        shutil.rmtree(folder, ignore_errors=True)


def run_command(args, env):
    c = command_latency(args, env)
    if 'sim_p50_ms' in c:
        print(f'rendered stereo pair stamp -> {PAN_TILT_COMMANDS}: p50 {c["sim_p50_ms"]:.1f} ms, '
              f'p99 {c["sim_p99_ms"]:.1f} ms of sim time; wall-clock equivalent p50 '
              f'{c.get("wall_equiv_p50_ms", float("nan")):.1f} ms, p99 {c.get("wall_equiv_p99_ms", float("nan")):.1f} '
              f'ms (real-time factor {c["real_time_factor"] or float("nan"):.2f}); wall from the pair\'s arrival in '
              f'the bench: p50 {c["wall_p50_ms"]:.1f} ms, p99 {c["wall_p99_ms"]:.1f} ms; {c["commands"]} commands, '
              f'{c["goals_sent"]} goals in {c["seconds"]:g} s; cause = the newest complete pair seen before '
              f'the command, sim time = the newest {CLOCK} seen at its arrival')
    else:
        print(f'rendered stereo pair -> command: no command in {c["seconds"]:g} s ({c["goals_sent"]} goals, '
              f'{c["stereo_pairs_seen"]} pairs seen)')
    return c
