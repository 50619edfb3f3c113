#!/usr/bin/env python3
"""One benchmark suite: every figure is a ratio against an anchor measured side by side in the same run.

    .venv/bin/python scripts/bench.py [--out runs/bench-<timestamp>] [--quick] [--only PART ...]

Writes ``bench.json`` and one PNG per figure (matplotlib Agg) into the output
folder and prints a table of the ratios at the end. Parts (in this order):

- ``transport``: the graph's image path against bare rclpy (two processes per
  run, the default middleware): lossless throughput and latency of *typed*
  and *raw* bare rclpy and of the *graph* path (``images.to_image_msg`` on the
  sender as sim_node does it, a ``replay.attach_step`` subscription calling
  ``images.from_image_msg`` on the receiver as foveation_node does it), at
  320x240 and 640x480; ``graph@contract`` is the graph path with the
  contract's own QoS (best effort), latency only. Ratio: graph msg/s over the
  best bare-rclpy path.
- ``command``: the real sim_node and foveation_node: from a rendered stereo
  pair's stamp to the /pan_tilt_controller/commands it causes (not in --quick).
- ``sim``: sim_node's stereo rate against the raw render loop
  (``World.render_stereo`` in this process, before and after the node runs),
  the node flat out (image_rate_hz 1000) and at its defaults (its real-time
  factor, image pairs per sim second against the configured rate, the longest
  /joint_states gap), sim_node's physics timer flat out against a raw
  ``World.step`` loop; plus 640x480 render time, camera-model projection
  throughput and IK branches per brick placement (what the old bench_sim.py
  measured). The node's CPU time is that of its process tree.
- ``recall``: the abstract RNN's recall (160 units, 60-d patterns, fitted here
  on the cached data/grasp_patterns_train_s0_n4069_fast_foveated.npz; missing,
  it is collected first, about 2 minutes) and
  ``EyeArmModel.recall`` (with coding and decoding) per query, single and
  batched, against its flop count at this machine's dense matmul rate
  measured in the same run.
- ``fit``: the Neural Gas + MPPCA fit against scikit-learn's GaussianMixture
  (full covariances, the same number of components) on the same coded
  patterns: time, and mean log-likelihood on 200 held-out test patterns.
- ``mlp``: the RProp MLP (6-30-3, 12,000 epochs) against scikit-learn's
  MLPRegressor (the same 30 tanh units, L-BFGS with the same budget of 12,000
  full-batch gradient evaluations; and its default Adam) on the same samples
  of the geometric foveation collection: time, and error on a held-out split.
- ``scaling``: recall against units (40 to 640), fit against patterns (1k to
  16k; above the file's 4,069 the patterns are resampled with 1% jitter; EM
  capped at 20 iterations, its time per iteration plotted too) and foveation
  data collection against movements, each with the exponent of a log-log
  least-squares fit.

One way of timing throughout: ``time.perf_counter`` wall time around the
measured call (and user+system CPU time beside it where a process's share
matters); a repeated measurement reports its median (p50) and p99. The
machine's load average before and after is in the JSON. BLAS runs on one
thread in this process (``--blas-threads``), so both sides of a comparison get
one core however busy the machine is (with two threads a GaussianMixture fit
took 10 s on the idle 2-core machine and 158 s at load 7).
"""
import argparse
import array
import datetime
import json
import os
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np
from rclpy.signals import SignalHandlerOptions

PARTS = ('transport', 'command', 'sim', 'recall', 'fit', 'mlp', 'scaling')

# ==================================================================================================
# transport: the graph's image path against bare rclpy
# ==================================================================================================


SIZES = {'320x240': (240, 320), '640x480': (480, 640)}
THROUGHPUT_PATHS = ('typed', 'raw', 'graph')
LATENCY_PATHS = ('typed', 'raw', 'graph', 'graph@contract')
ANCHORS = ('typed', 'raw')
TRIAL_PATH = 'graph+env'                 # the graph path with --graph-env added to its processes' environment
BENCH_TOPIC = '/bench/image'
GRAPH_TOPIC = '/stereo/left/image_raw'   # the graph path uses the contract's topic and type
ACK_TOPIC = '/bench/ack'
DONE_TOPIC = '/bench/done'               # the sender's last word: how many images it sent
STAMP_OFFSET = 4                         # header.stamp.sec right after the 4-byte CDR encapsulation
QOS_TEXT = 'reliable, keep all, volatile'


def cpu_seconds():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def page_faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def payload(size, seed):
    h, w = SIZES[size]
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def lossless_qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def ack_qos():
    from rclpy.qos import QoSProfile

    return QoSProfile(depth=10)  # only the newest ack matters


def done_qos():
    from rclpy.qos import DurabilityPolicy, QoSProfile

    return QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


DONE_GRACE_S = 1.0


def image_qos(path):
    from eyehand_common.interfaces import TOPICS

    return TOPICS[GRAPH_TOPIC].qos if path == 'graph@contract' else lossless_qos()


def summary(received, first, last, latencies, nbytes):
    out = {'received': received}
    if received > 1 and last > first:
        out['msg_per_s'] = (received - 1) / (last - first)
        out['mb_per_s'] = out['msg_per_s'] * nbytes / 1e6
    if latencies:
        lat = np.asarray(latencies) * 1e3
        out.update(p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)),
                   max_ms=float(lat.max()), samples=len(lat))
    return out


# --- child processes --------------------------------------------------------------------------------

class Receiver:
    """Counts images, records latencies, acks; a stall ends it."""

    def __init__(self, args, node):
        from std_msgs.msg import UInt64

        self.args, self.node, self.UInt64 = args, node, UInt64
        self.n, self.first, self.last, self.lat, self.ok = 0, None, None, [], True
        self.pixels = int(np.prod(SIZES[args.size])) * 3
        self.sent = None      # from the sender's done message
        node.create_subscription(UInt64, DONE_TOPIC, self.on_done, done_qos())

    def on_done(self, msg):
        self.sent = msg.data

    def arrived(self, stamp_s, ok):
        now = time.time()
        self.ok &= bool(ok)
        if self.args.mode == 'latency':
            self.lat.append(now - stamp_s)
        self.n += 1
        self.first = self.first or now
        self.last = now

    def ack_msg(self):
        return self.UInt64(data=self.n)

    def run(self, executor):
        print('ready', flush=True)
        cpu0, faults0 = cpu_seconds(), page_faults()
        start = time.monotonic()
        last_n, progress = 0, start
        stalled = False
        done_at = None
        while self.n < self.args.expect:
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if self.n != last_n:
                last_n, progress = self.n, now
            if self.sent is not None:
                # the sender is done: what it sent and was not here within a grace period is lost
                done_at = done_at or now
                if self.n >= self.sent or now - done_at > DONE_GRACE_S:
                    break
            # before the first image the sender is still starting and matching: allow it more time
            allowance = self.args.stall_s + (self.args.startup_s if self.n == 0 else 0.0)
            if now - progress > allowance:
                stalled = self.args.mode == 'throughput' or self.n == 0
                break
        out = summary(self.n, self.first, self.last, self.lat, self.pixels)
        out.update(receiver_cpu_s=cpu_seconds() - cpu0, receiver_page_faults=page_faults() - faults0,
                   image_ok=bool(self.ok), receiver_stalled=stalled)
        return out


def receiver_child(args):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node('bench_receiver')
    rx = Receiver(args, node)
    throughput = args.mode == 'throughput'
    ack = node.create_publisher(rx.UInt64, ACK_TOPIC, ack_qos()) if throughput else None
    if args.path == 'typed':
        from sensor_msgs.msg import Image

        def on_typed(msg):
            rx.arrived(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, len(msg.data) == rx.pixels)
            if ack:
                ack.publish(rx.ack_msg())

        node.create_subscription(Image, BENCH_TOPIC, on_typed, lossless_qos())
    elif args.path == 'raw':
        from sensor_msgs.msg import Image

        def on_raw(data):
            sec, nsec = struct.unpack_from('<iI', data, STAMP_OFFSET)
            rx.arrived(sec + 1e-9 * nsec, len(data) >= rx.pixels)
            if ack:
                ack.publish(rx.ack_msg())

        node.create_subscription(Image, BENCH_TOPIC, on_raw, lossless_qos(), raw=True)
    else:
        from eyehand_common.images import from_image_msg
        from eyehand_common.interfaces import stamp_seconds
        from eyehand_common.replay import attach_step

        expected = SIZES[args.size] + (3,)

        class ImageStep:
            """foveation_node's shape: a core step on the image topic (here: decode, check, ack)."""
            inputs = (GRAPH_TOPIC,)
            outputs = (ACK_TOPIC,) if throughput else ()
            types = {ACK_TOPIC: rx.UInt64}
            qos = {GRAPH_TOPIC: image_qos(args.path), ACK_TOPIC: ack_qos()}
            name = 'bench_image_step'

            def __call__(self, topic, msg, t_ns):
                image = from_image_msg(msg)
                rx.arrived(stamp_seconds(msg.header.stamp), image.shape == expected)
                return [(ACK_TOPIC, rx.ack_msg())] if throughput else []

        attach_step(node, ImageStep())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        result = rx.run(executor)
        print(json.dumps(result), flush=True)   # before the teardown: the parent ends a teardown that hangs
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def wait_matched(executor, count, what, timeout_s):
    end = time.monotonic() + timeout_s
    while count() == 0:
        if time.monotonic() > end:
            raise SystemExit(f'bench: {what} not matched within {timeout_s:.0f} s')
        executor.spin_once(timeout_sec=0.01)


def sender_child(args):
    import rclpy
    import rclpy.duration
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import UInt64

    from eyehand_common.interfaces import TOPICS, time_msg

    rclpy.init()
    node = rclpy.create_node('bench_sender')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    throughput = args.mode == 'throughput'
    image = payload(args.size, args.seed)
    acked = [0]
    done = node.create_publisher(UInt64, DONE_TOPIC, done_qos())
    if throughput:
        acks = node.create_subscription(UInt64, ACK_TOPIC, lambda m: acked.__setitem__(0, max(acked[0], m.data)),
                                        ack_qos())
    if args.path in ('typed', 'raw'):
        from sensor_msgs.msg import Image

        from eyehand_common import messages

        h, w = image.shape[:2]
        msg = Image(height=h, width=w, encoding='rgb8', is_bigendian=0, step=w * 3,
                    data=array.array('B', image.tobytes()))
        msg.header.frame_id = 'bench'
        pub = node.create_publisher(Image, BENCH_TOPIC, lossless_qos())
        if args.path == 'typed':
            def send():
                msg.header.stamp = time_msg(time.time_ns())
                pub.publish(msg)
        else:
            buf = bytearray(messages.serialize(msg))

            def send():
                struct.pack_into('<iI', buf, STAMP_OFFSET, *divmod(time.time_ns(), 1_000_000_000))
                pub.publish(bytes(buf))
    else:
        from eyehand_common.images import to_image_msg

        contract = TOPICS[GRAPH_TOPIC]
        pub = node.create_publisher(contract.type, contract.name, image_qos(args.path))

        def send():  # sim_node's per-frame work: a numpy image to an Image message, publish
            pub.publish(to_image_msg(image, time_msg(time.time_ns()), 'bench'))

    result = {'stalled': False}
    try:
        wait_matched(executor, pub.get_subscription_count, 'image subscription', args.startup_s)
        if throughput:
            wait_matched(executor, acks.get_publisher_count, 'ack publisher', args.startup_s)
        # reliable: once the writer has matched the reader, every later image reaches it; best effort
        # (graph@contract) may lose images the middleware drops, and they count as lost
        cpu0, faults0 = cpu_seconds(), page_faults()
        start = time.monotonic()
        sent = 0
        for i in range(args.expect):
            if throughput:
                waited = time.monotonic()
                while i - acked[0] >= args.window:
                    executor.spin_once(timeout_sec=0.05)
                    if time.monotonic() - waited > args.stall_s:
                        result['stalled'] = True
                        break
                if result['stalled']:
                    break
            else:
                time.sleep(max(0.0, start + i / args.rate_hz - time.monotonic()))
            send()
            sent += 1
        if throughput and not result['stalled']:
            waited = time.monotonic()
            while acked[0] < sent and time.monotonic() - waited < args.stall_s:
                executor.spin_once(timeout_sec=0.05)
        result.update(sent=sent, acked=acked[0], sender_cpu_s=cpu_seconds() - cpu0,
                      sender_page_faults=page_faults() - faults0)
        # reliable images: all delivered (or retransmissions given up) before the receiver hears "done";
        # best effort: returns at once, and the receiver's grace period decides
        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=args.stall_s))
        done.publish(UInt64(data=sent))
        # the done message is reliable and transient local: wait until the receiver has acknowledged it
        done.wait_for_all_acked(rclpy.duration.Duration(seconds=args.stall_s))
        print(json.dumps(result), flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


# --- orchestration ----------------------------------------------------------------------------------

def last_json(text, who):
    for line in reversed((text or '').strip().splitlines()):
        if line.startswith('{'):
            return json.loads(line)
    raise RuntimeError(f'{who} printed no result')   # run_pair runs the pair once more


TEARDOWN_S = 15.0   # a child that has printed its result gets this long to exit, then it is killed


def child_output(proc, timeout):
    """(stdout, killed): what the child printed, waiting at most ``timeout`` s for it to exit."""
    try:
        return proc.communicate(timeout=timeout)[0], False
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()[0], True


def run_pair(args, path, size, mode, expect, env, attempts=2):
    """One sender and one receiver process; a pair that gives no result is run once more."""
    for attempt in range(attempts):
        try:
            return run_pair_once(args, path, size, mode, expect, env)
        except RuntimeError as exc:
            if attempt + 1 == attempts:
                raise SystemExit(f'bench: transport {size} {path} {mode}: {exc}') from None
            log(f'  {size} {path} {mode}: {exc}; once more')


def run_pair_once(args, path, size, mode, expect, env):
    if path == TRIAL_PATH:
        env = dict(env, **dict(item.split('=', 1) for item in args.graph_env))
    common = [sys.executable, os.path.abspath(__file__), '--path', 'graph' if path == TRIAL_PATH else path,
              '--size', size, '--mode', mode, '--expect', str(expect), '--seed', str(args.seed),
              '--window', str(args.window), '--rate-hz', str(args.rate_hz), '--stall-s', str(args.stall_s),
              '--startup-s', str(args.startup_s)]
    procs = []
    limit = args.startup_s * 2 + args.stall_s * 2 + expect / min(args.rate_hz, 50) + 60
    try:
        receiver = subprocess.Popen(common + ['--child', 'receiver'], env=env, stdout=subprocess.PIPE, text=True)
        procs.append(receiver)
        ready = receiver.stdout.readline().split()
        if not ready or ready[0] != 'ready':
            raise RuntimeError(f'the receiver did not start (exit {receiver.wait()})')
        sender = subprocess.Popen(common + ['--child', 'sender'], env=env, stdout=subprocess.PIPE, text=True)
        procs.append(sender)
        sender_out, sender_killed = child_output(sender, limit)
        # the sender is done: the receiver needs at most its grace period or a stall, and its teardown
        out, receiver_killed = child_output(receiver, args.stall_s + DONE_GRACE_S + TEARDOWN_S)
        result = last_json(out, 'the receiver')
        result.update(last_json(sender_out, 'the sender'))
        result['expected'] = expect
        result['lost'] = result.get('sent', expect) - result['received']
        result['stalled'] = bool(result.get('stalled') or (mode == 'throughput' and result['receiver_stalled']))
        result['killed_after_result'] = [who for who, k in (('sender', sender_killed), ('receiver', receiver_killed))
                                         if k]
        return result
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)


def median_run(runs, mode):
    """The run with the median rate (throughput) or median p50 (latency), with every run's figures."""
    key = (lambda r: r.get('msg_per_s', 0.0)) if mode == 'throughput' else (lambda r: r.get('p50_ms', float('inf')))
    chosen = dict(sorted(runs, key=key)[len(runs) // 2])
    chosen['all_runs'] = [{k: r.get(k) for k in ('msg_per_s', 'p50_ms', 'p99_ms', 'received', 'sent', 'stalled')}
                          for r in runs]
    chosen['lost_all_runs'] = sum(r['lost'] for r in runs)
    chosen['stalled_any_run'] = any(r['stalled'] for r in runs)
    return chosen


def fmt(value, spec):
    width = int(re.match(r'\d*', spec).group() or 0)
    return format(value, spec) if isinstance(value, (int, float)) else '-'.rjust(width)


def table(results, sizes):
    head = (f'{"size":8} {"path":15} {"msg/s":>7} {"MB/s":>7} {"lost":>5} {"p50 ms":>7} {"p99 ms":>7} '
            f'{"vs best anchor":>14} {"CPU ms/msg send+recv":>21}')
    lines = [head]
    for size in sizes:
        if size not in results['images']:
            continue
        by_path = results['images'][size]
        best = max((by_path[a]['throughput'].get('msg_per_s', 0.0) for a in ANCHORS if a in by_path), default=0.0)
        for path in LATENCY_PATHS + (TRIAL_PATH,):
            if path not in by_path:
                continue
            thr = by_path[path].get('throughput')
            lat = by_path[path]['latency']
            if thr:
                rate = thr.get('msg_per_s')
                ratio = rate / best if rate and best else None
                cpu = f'{thr["sender_cpu_s"] / max(thr["sent"], 1) * 1e3:.2f} + ' \
                      f'{thr["receiver_cpu_s"] / max(thr["sent"], 1) * 1e3:.2f}'
                lost = f'{thr["lost_all_runs"]}' + (' STALL' if thr['stalled_any_run'] else '')
                mbs = thr.get('mb_per_s')
            else:
                rate = ratio = mbs = None
                cpu = '-'
                lost = f'{lat["lost_all_runs"]}*'
            lines.append(f'{size:8} {path:15} {fmt(rate, "7.0f")} {fmt(mbs, "7.1f")} {lost:>5} '
                         f'{fmt(lat.get("p50_ms"), "7.2f")} {fmt(lat.get("p99_ms"), "7.2f")} '
                         f'{fmt(ratio, "14.2f")} {cpu:>21}')
    return '\n'.join(lines)


# --- rendered image -> pan/tilt command -------------------------------------------------------------

def train_small_model(folder):
    """A small foveation controller, as tests/conftest.py's `models` fixture trains it."""
    from eyehand_experiments.foveation_collection import collect_geometric, make_geometry
    from eyehand_foveation.controller import FoveationController

    _, sv = make_geometry()
    s = collect_geometric(150000, seed=5, progress=False)
    fov = FoveationController(n_hidden=30, epochs=1000, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'])
    return str(fov.save(os.path.join(folder, 'foveation_controller.npz')))


def console_script(name):
    path = os.path.join(os.path.dirname(sys.executable), name)
    if not os.path.exists(path):
        path = shutil.which(name)
    if not path:
        raise SystemExit(f'bench: console script {name} not found next to {sys.executable}')
    return path


def command_latency(args, env):
    """p50/p99 of (sim time at a pan/tilt command's arrival) - (stamp of the stereo pair that caused it)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from eyehand_common.interfaces import TOPICS, stamp_seconds

    folder = tempfile.mkdtemp(prefix='bench_command_')
    procs, logs = [], {}
    try:
        model = args.foveation_model or train_small_model(folder)
        commands = {
            'sim_node': [console_script('sim_node')]
            + (['--ros-args'] + [a for p in args.sim_param for a in ('-p', p)] if args.sim_param else []),
            'foveation_node': [console_script('foveation_node'), '--ros-args', '-p', 'use_sim_time:=true',
                               '-p', f'model_path:={model}'],
        }
        for name, cmd in commands.items():
            logs[name] = open(os.path.join(folder, f'{name}.log'), 'w+')
            procs.append((name, subprocess.Popen(cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT,
                                                 start_new_session=True)))
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)   # Ctrl-C ends the bench
        node = rclpy.create_node('bench_command_latency')
        state = {'clock': None, 'pairs': {}, 'complete': [], 'rows': []}
        eyes = ('/stereo/left/image_raw', '/stereo/right/image_raw')

        def on_image(topic):
            def cb(msg):
                stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
                seen = state['pairs'].setdefault(stamp, set())
                seen.add(topic)
                if len(seen) == len(eyes):
                    state['complete'].append((stamp_seconds(msg.header.stamp), time.monotonic()))
                    del state['pairs'][stamp]
                    for old in [s for s in state['pairs'] if s < stamp]:
                        del state['pairs'][old]
            return cb

        def on_clock(msg):
            state['clock'] = stamp_seconds(msg.clock)
            state.setdefault('clock_first', (state['clock'], time.monotonic()))
            state['clock_last'] = (state['clock'], time.monotonic())

        def on_command(msg):
            wall = time.monotonic()
            if state['clock'] is None or not state['complete']:
                return
            pair_stamp, pair_wall = state['complete'][-1]
            state['rows'].append((state['clock'] - pair_stamp, wall - pair_wall, pair_stamp, state['clock']))

        for eye in eyes:
            t = TOPICS[eye]
            node.create_subscription(t.type, t.name, on_image(eye), t.qos)
        node.create_subscription(TOPICS['/clock'].type, '/clock', on_clock, TOPICS['/clock'].qos)
        cmd = TOPICS['/pan_tilt_controller/commands']
        node.create_subscription(cmd.type, cmd.name, on_command, cmd.qos)
        goal = TOPICS['/foveation/goal']
        goal_pub = node.create_publisher(goal.type, goal.name, goal.qos)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        end_startup = time.monotonic() + args.command_startup_s
        while not state['complete'] or goal_pub.get_subscription_count() == 0:
            for name, p in procs:
                if p.poll() is not None:
                    logs[name].seek(0)
                    raise RuntimeError(f'{name} exited with {p.returncode}: {logs[name].read()[-800:]}')
            if time.monotonic() > end_startup:
                raise RuntimeError(f'no stereo pair / goal subscriber within {args.command_startup_s:.0f} s')
            executor.spin_once(timeout_sec=0.1)
        state.pop('clock_first', None)
        end = time.monotonic() + args.command_s
        next_goal = 0.0
        colours = args.goals
        k = 0
        while time.monotonic() < end:
            if time.monotonic() >= next_goal:
                goal_pub.publish(String(data=colours[k % len(colours)]))
                k += 1
                next_goal = time.monotonic() + args.goal_period
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        rows = np.asarray([r[:2] for r in state['rows']]) * 1e3
        out = {'commands': len(state['rows']), 'goals_sent': k, 'stereo_pairs_seen': len(state['complete']),
               'model': args.foveation_model or 'trained here (small, as tests/conftest.py)', 'seconds': args.command_s,
               'rows': [dict(zip(('sim_s', 'wall_s', 'pair_stamp', 'clock'), r)) for r in state['rows']]}
        (sim0, wall0), (sim1, wall1) = state.get('clock_first', (0, 0)), state.get('clock_last', (0, 0))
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
            out.update(sim_p50_ms=float(np.percentile(rows[:, 0], 50)), sim_p99_ms=float(np.percentile(rows[:, 0], 99)),
                       wall_p50_ms=float(np.percentile(rows[:, 1], 50)), wall_p99_ms=float(np.percentile(rows[:, 1], 99)),
                       sim_max_ms=float(rows[:, 0].max()), negative=int((rows[:, 0] < 0).sum()))
        return out
    finally:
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
        shutil.rmtree(folder, ignore_errors=True)




def run_transport(args, env):
    """Every path at every size, throughput and latency, ``args.repeat`` times; the median run of each."""
    base_pixels = 320 * 240
    jobs = [(r, s, m, p) for r in range(args.repeat) for s in args.sizes for m in ('throughput', 'latency')
            for p in LATENCY_PATHS if m == 'latency' or p in THROUGHPUT_PATHS]
    if args.graph_env:
        jobs += [(r, s, m, TRIAL_PATH) for r in range(args.repeat) for s in args.sizes
                 for m in ('throughput', 'latency')]
        jobs.sort(key=lambda job: job[:3])   # interleaved with the other paths of the same repeat, size, mode
    runs = {}
    t0 = time.perf_counter()
    for k, (rep, size, mode, path) in enumerate(jobs):
        h, w = SIZES[size]
        if mode == 'throughput':
            expect = max(100, args.count * base_pixels // (h * w))
        else:
            expect = max(10, int(args.latency_s * args.rate_hz))
        result = run_pair(args, path, size, mode, expect, env)
        runs.setdefault(size, {}).setdefault(path, {}).setdefault(mode, []).append(result)
        log(f'  [{k + 1}/{len(jobs)} {time.perf_counter() - t0:5.0f} s] {size} {path} {mode}: '
            f'{result["received"]}/{result.get("sent", expect)} received'
            + (f', {result["msg_per_s"]:.0f} msg/s' if mode == 'throughput' and 'msg_per_s' in result else '')
            + (f', p50 {result["p50_ms"]:.2f} ms' if mode == 'latency' and 'p50_ms' in result else '')
            + (' STALLED' if result['stalled'] else ''))
    images = {s: {p: {m: median_run(r, m) for m, r in by_mode.items()} for p, by_mode in by_p.items()}
              for s, by_p in runs.items()}
    for size, by_path in images.items():
        best = max((by_path[a]['throughput'].get('msg_per_s', 0.0) for a in ANCHORS if a in by_path), default=0.0)
        for path in ('graph', TRIAL_PATH):
            graph = by_path.get(path, {}).get('throughput', {}).get('msg_per_s')
            if best and graph:
                by_path[path]['vs_best_anchor'] = graph / best
    import rclpy

    out = {'images': images, 'rmw': rclpy.get_rmw_implementation_identifier(), 'throughput_qos': QOS_TEXT,
           'window': args.window, 'rate_hz': args.rate_hz, 'latency_s': args.latency_s, 'count': args.count,
           'repeat': args.repeat, 'graph_env': args.graph_env,
           'stalled': [f'{s} {p}' for s, by_p in images.items() for p, by_m in by_p.items()
                       if by_m.get('throughput', {}).get('stalled_any_run')]}
    print(table(out, args.sizes))
    print(f'two processes per run on this host, {out["rmw"]}; throughput QoS for every path: {QOS_TEXT}, at most '
          f'{args.window} images unacknowledged; latency at {args.rate_hz:g} Hz for {args.latency_s:g} s with the same '
          f'QoS, graph@contract with the contract QoS of {GRAPH_TOPIC} (SENSOR_DATA: best effort, keep last 5; its '
          f'lost* count is from the latency runs); lost is the sum over all runs, the rest the median of '
          f'{args.repeat} run(s); CPU is user+system time of each process per image sent.')
    return out


def run_command(args, env):
    c = command_latency(args, env)
    if 'sim_p50_ms' in c:
        print(f'rendered stereo pair stamp -> /pan_tilt_controller/commands: p50 {c["sim_p50_ms"]:.1f} ms, '
              f'p99 {c["sim_p99_ms"]:.1f} ms of sim time; wall-clock equivalent p50 '
              f'{c.get("wall_equiv_p50_ms", float("nan")):.1f} ms, p99 {c.get("wall_equiv_p99_ms", float("nan")):.1f} '
              f'ms (real-time factor {c["real_time_factor"] or float("nan"):.2f}); wall from the pair\'s arrival in '
              f'the bench: p50 {c["wall_p50_ms"]:.1f} ms, p99 {c["wall_p99_ms"]:.1f} ms; {c["commands"]} commands, '
              f'{c["goals_sent"]} goals in {c["seconds"]:g} s; cause = the newest complete pair seen before '
              f'the command, sim time = the newest /clock seen at its arrival')
    else:
        print(f'rendered stereo pair -> command: no command in {c["seconds"]:g} s ({c["goals_sent"]} goals, '
              f'{c["stereo_pairs_seen"]} pairs seen)')
    return c


# ==================================================================================================
# one way of timing
# ==================================================================================================

def log(text):
    print(text, file=sys.stderr, flush=True)


def timings(fn, repeats, warmup=1):
    """Wall time (perf_counter) of ``repeats`` calls of ``fn`` after ``warmup`` calls: p50, p99, min, mean (s)."""
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return {'calls': int(repeats), 'p50_s': float(np.percentile(times, 50)), 'p99_s': float(np.percentile(times, 99)),
            'min_s': float(times.min()), 'mean_s': float(times.mean())}


def timed(fn):
    """(result of fn(), wall s, CPU s of this process) of one call."""
    t0, c0 = time.perf_counter(), cpu_seconds()
    result = fn()
    return result, time.perf_counter() - t0, cpu_seconds() - c0


def tree_cpu_s(pid):
    """User + system CPU seconds of a process and its live descendants (Linux /proc)."""
    total, todo, seen = 0.0, [pid], set()
    tick = os.sysconf('SC_CLK_TCK')
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            with open(f'/proc/{p}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
            for task in os.listdir(f'/proc/{p}/task'):
                with open(f'/proc/{p}/task/{task}/children') as f:
                    todo += [int(c) for c in f.read().split()]
        except (OSError, ValueError, IndexError):
            continue
    return total


def loglog_exponent(x, y):
    """Exponent b and factor a of y = a x^b, least squares on log-log."""
    b, log_a = np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)
    return float(b), float(np.exp(log_a))


# ==================================================================================================
# sim: sim_node against the raw render loop and the raw physics loop
# ==================================================================================================

def raw_render(seed, size, renders, label):
    from eyehand_description import config
    from eyehand_sim.world import World

    with World(seed=seed, num_objects=config.NUM_OBJECTS, image_size=size) as world:
        world.render_stereo()
        (_, wall, cpu) = timed(lambda: [world.render_stereo() for _ in range(renders)])
    log(f'  {label}: {renders / wall:.1f} pairs/s')
    return {'pairs': renders, 'seconds': wall, 'pairs_per_s': renders / wall, 'cpu_ms_per_pair': 1000 * cpu / renders,
            'size': list(size)}


def raw_physics(seed, steps):
    from eyehand_description import config
    from eyehand_sim.world import World

    with World(seed=seed, num_objects=config.NUM_OBJECTS) as world:
        world.step(10)
        (_, wall, cpu) = timed(lambda: [world.step(100) for _ in range(steps // 100)])
    n = steps // 100 * 100
    log(f'  raw physics: {n / wall:.0f} steps/s')
    return {'steps': n, 'seconds': wall, 'steps_per_s': n / wall, 'cpu_ms_per_step': 1000 * cpu / n,
            'real_time_factor': n * config.TIME_STEP / wall}


def node_run(seed, size, seconds, warm_s, params, label, images=True):
    """sim_node in its own process; stereo pairs, /clock and /joint_states received here for ``seconds``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from eyehand_common.interfaces import TOPICS, stamp_seconds
    from eyehand_description import config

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
        t = TOPICS[f'/stereo/{eye}/image_raw']
        node.create_subscription(t.type, t.name, keep(eye), t.qos)
    t = TOPICS['/clock']
    node.create_subscription(t.type, t.name, lambda m: clock.append((time.perf_counter(), stamp_seconds(m.clock))),
                             t.qos)
    t = TOPICS['/joint_states']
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
    from eyehand_common.seeds import generator
    from eyehand_description import config
    from eyehand_sim.camera_model import StereoHead

    head = StereoHead()
    rng = generator(seed, 'eval')
    pans = rng.uniform(*config.PAN_LIMITS, n)
    tilts = rng.uniform(0.3, 1.2, n)
    points = rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 0.05], (n, 1, 3))
    (_, wall, _) = timed(lambda: (head.project(points, pans, tilts, 'left'), head.project(points, pans, tilts, 'right')))
    return {'movements': n, 'seconds_both_eyes': wall, 'movements_per_s': n / wall}


def ik_branches(seed, placements):
    """Facing-down IK branches within limits, and collision-free ones, per random brick placement."""
    import math

    from eyehand_common.seeds import generator
    from eyehand_description import config
    from eyehand_sim import robot_model as rm
    from eyehand_sim.world import World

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
    import rclpy

    from eyehand_description import config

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
    print(f'defaults: {dflt["pairs_per_sim_s"]:.2f} pairs per sim second of 10 configured, longest /joint_states gap '
          f'{dflt["joint_states_max_gap_ms"]:.0f} ms; physics: sim_node {out["physics_node"]["steps_per_s"]:.0f} '
          f'steps/s, raw World.step {out["physics_raw"]["steps_per_s"]:.0f}')
    return out


# ==================================================================================================
# recall, fit, mlp, scaling
# ==================================================================================================

def recall_flops(units, inputs, outputs):
    """Multiply-adds x 2 of one query's recall: energies of every unit (the m x m quadratic form as one
    matrix product, the linear term, the offset), the argmin, and the winner's linear regression."""
    m, k = inputs, units
    return m * m + 2 * m * m * k + 2 * m * k + 2 * k + k + 2 * outputs * m + outputs


def matmul_rate(repeats):
    """This machine's dense float64 matmul rate (FLOP/s), 512 x 512, the anchor for the recall's flops."""
    a = np.random.default_rng(0).random((512, 512))
    t = timings(lambda: a @ a, repeats)
    return 2 * 512 ** 3 / t['p50_s']


class Grasp:
    """The paper's eye-arm data and its 160-unit model, fitted once per run (the fit part times it).

    The patterns are the project's cached collections (``eyehand_experiments.grasp_collection.patterns``: 4,069 training
    patterns, fast mode, foveated camera, seed 0, and the held-out test set), collected and cached under data/
    first when missing (about 30 ms a pattern)."""

    def __init__(self, args):
        from eyehand_experiments.grasp_collection import PAPER_PATTERNS
        from eyehand_grasp.paths import default_patterns_path

        self.args = args
        n = PAPER_PATTERNS
        if args.fit_patterns and not os.path.exists(default_patterns_path('train', 0, n, 'fast', 'foveated')):
            n = args.fit_patterns   # --quick on a fresh clone: collect only what it fits on
        self.collected = []
        self.data, self.path = self._patterns(n, 'train', seed=0)
        n = len(self.data['grasp_postures'])
        if args.fit_patterns and args.fit_patterns < n:   # --quick: the first patterns only
            self.data = {k: v[:args.fit_patterns] if np.ndim(v) and len(v) == n else v for k, v in self.data.items()}
        self._model = self._test = None
        self.fit_wall_s = None

    def _patterns(self, n, split, seed):
        from eyehand_experiments.grasp_collection import patterns
        from eyehand_grasp.paths import default_patterns_path

        path = default_patterns_path(split, seed, n, 'fast', 'foveated')
        if not os.path.exists(path):
            log(f'  collecting {n} {split} patterns into {path}')
            self.collected.append(str(path))
        return patterns(path, n, seed, split, 'fast', 'foveated', progress=False)

    def model(self):
        if self._model is None:
            from eyehand_common.seeds import generator
            from eyehand_grasp.model import EyeArmModel

            m = EyeArmModel(160, 3, ng_steps_per_sample=self.args.ng_steps, em_max_iter=self.args.em_iter,
                            random_state=generator(self.args.seed, 'init'))
            (self._model, self.fit_wall_s, self.fit_cpu_s) = timed(lambda: m.fit(self.data))
        return self._model

    def test(self):
        """Held-out test patterns (the 'test' seed stream, same mode and camera)."""
        if self._test is None:
            self._test, self.test_path = self._patterns(self.args.test_patterns, 'test', seed=self.args.seed)
        return self._test

    def coded(self, data):
        from eyehand_grasp.model import pattern_variables

        return self.model().coder_.encode(pattern_variables(data), data['shape'])


def run_recall(args, grasp):
    model = grasp.model()
    rnn = model.rnn_
    test = grasp.test()
    m, o = len(rnn.input_columns_), len(rnn.output_columns_)
    K = rnn.means_.shape[0]
    queries = model.query_inputs(test['pan_tilt'], test['shape'])
    batch = np.resize(queries, (args.batch, m))
    pt, sh = np.resize(test['pan_tilt'], (args.batch, 2)), np.resize(test['shape'], (args.batch, 4))
    flops = recall_flops(K, m, o)
    peak = matmul_rate(args.matmul_repeats)
    out = {'units': K, 'dims': rnn.n_features_in_, 'inputs': m, 'outputs': o, 'flops_per_query': flops,
           'matmul_flop_per_s': peak, 'flop_bound_us': flops / peak * 1e6, 'batch': args.batch}
    i = iter(range(10 ** 9))
    n = len(queries)
    rows = {'rnn_single': timings(lambda: rnn.recall(queries[next(i) % n]), args.single),
            'rnn_batched': timings(lambda: rnn.recall(batch), args.batched),
            'model_single': timings(lambda: model.recall(test['pan_tilt'][next(i) % n][None],
                                                         test['shape'][next(i) % n][None]), args.single),
            'model_batched': timings(lambda: model.recall(pt, sh), args.batched)}
    for name, t in rows.items():
        per = args.batch if name.endswith('batched') else 1
        t['per_query_p50_us'] = t['p50_s'] / per * 1e6
        t['per_query_p99_us'] = t['p99_s'] / per * 1e6
        t['over_flop_bound'] = t['per_query_p50_us'] / out['flop_bound_us']
        t['gflop_per_s'] = flops / (t['p50_s'] / per) / 1e9
    out.update(rows)
    print(f'\nrecall, {K} units x {rnn.n_features_in_}-d ({m} clamped, {o} recalled), {flops:,} flops per query; '
          f'dense matmul here {peak / 1e9:.1f} GFLOP/s -> flop bound {out["flop_bound_us"]:.2f} us')
    print(f'{"":28s} {"p50 us/query":>12s} {"p99":>8s} {"/flop bound":>11s} {"GFLOP/s":>8s}')
    for name, t in rows.items():
        print(f'{name:28s} {t["per_query_p50_us"]:12.2f} {t["per_query_p99_us"]:8.2f} {t["over_flop_bound"]:11.0f} '
              f'{t["gflop_per_s"]:8.2f}')
    return out


def run_fit(args, grasp):
    from sklearn.mixture import GaussianMixture

    model = grasp.model()
    X = grasp.coded(grasp.data)
    Xt = grasp.coded(grasp.test())
    mix = model.rnn_.mixture_
    K = mix.n_components
    gmm = GaussianMixture(K, covariance_type='full', reg_covar=args.min_variance, max_iter=args.em_iter,
                          tol=1e-5, random_state=args.seed)
    (_, gmm_wall, gmm_cpu) = timed(lambda: gmm.fit(X))
    out = {'patterns': len(X), 'dims': X.shape[1], 'components': K, 'principal': mix.n_principal,
           'ours': {'seconds': grasp.fit_wall_s, 'cpu_s': grasp.fit_cpu_s, 'em_iterations': int(mix.n_iter_),
                    'ng_steps': int(model.rnn_.neural_gas_.n_steps_), 'train_loglik': mix.score(X),
                    'test_loglik': mix.score(Xt),
                    'parameters': int(K * (X.shape[1] + mix.n_principal * X.shape[1] + mix.n_principal + 2))},
           'gmm': {'seconds': gmm_wall, 'cpu_s': gmm_cpu, 'em_iterations': int(gmm.n_iter_),
                   'converged': bool(gmm.converged_), 'train_loglik': float(gmm.score(X)),
                   'test_loglik': float(gmm.score(Xt)), 'reg_covar': args.min_variance,
                   'parameters': int(K * (X.shape[1] + X.shape[1] * (X.shape[1] + 1) // 2 + 1))},
           'test_patterns': len(Xt), 'ng_steps_per_sample': args.ng_steps, 'em_max_iter': args.em_iter,
           'patterns_file': str(grasp.path), 'test_patterns_file': str(grasp.test_path),
           'collected_here': grasp.collected}
    out['time_ratio'] = out['ours']['seconds'] / out['gmm']['seconds']
    out['test_loglik_difference'] = out['ours']['test_loglik'] - out['gmm']['test_loglik']
    print(f'\nfit, {len(X)} patterns x {X.shape[1]}-d, {K} components (test: {len(Xt)} held-out patterns)')
    print(f'{"":34s} {"seconds":>8s} {"EM iter":>7s} {"train loglik":>12s} {"test loglik":>11s} {"params":>8s}')
    for name, r in (('Neural Gas + MPPCA (q=3)', out['ours']), ('sklearn GaussianMixture (full)', out['gmm'])):
        print(f'{name:34s} {r["seconds"]:8.2f} {r["em_iterations"]:7d} {r["train_loglik"]:12.1f} '
              f'{r["test_loglik"]:11.1f} {r["parameters"]:8d}')
    return out


def foveation_samples(args):
    from eyehand_experiments.foveation_collection import collect_geometric

    s = collect_geometric(args.movements, seed=args.seed, progress=False)
    rng = np.random.default_rng(args.seed)
    order = rng.permutation(len(s['X']))
    need = args.mlp_train + args.mlp_test
    if len(order) < need:
        raise SystemExit(f'bench: {len(order)} samples from {args.movements} movements, need {need}')
    tr, te = order[:args.mlp_train], order[args.mlp_train:need]
    return s['X'][tr], s['Y'][tr], s['X'][te], s['Y'][te], len(s['X'])


def run_mlp(args):
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPRegressor

    from eyehand_common.seeds import generator
    from eyehand_foveation.rprop import RpropMLP

    X, Y, Xt, Yt, available = foveation_samples(args)
    x_mean, x_scale, y_mean, y_scale = X.mean(0), X.std(0), Y.mean(0), Y.std(0)

    def errors(pred):
        """Standardised MSE / 2 (RProp's own error) and RMSE per output (rad), on the held-out split."""
        r = (pred - Yt) / y_scale
        return {'test_error': float(0.5 * np.mean(r * r)),
                'test_rmse_rad': [float(v) for v in np.sqrt(np.mean((pred - Yt) ** 2, axis=0))]}

    rprop = RpropMLP(n_hidden=30, epochs=args.epochs, random_state=generator(args.seed, 'init'))
    (_, wall, cpu) = timed(lambda: rprop.fit(X, Y))
    rows = {'rprop': {'seconds': wall, 'cpu_s': cpu, 'epochs': int(rprop.n_epochs_),
                      'gradient_evaluations': int(rprop.n_epochs_), 'train_error': rprop.training_error_,
                      **errors(rprop.predict(Xt))}}
    Xs, Ys = (X - x_mean) / x_scale, (Y - y_mean) / y_scale
    for name, kw in (('sklearn_lbfgs', dict(solver='lbfgs', max_iter=args.epochs, max_fun=args.epochs, tol=0.0)),
                     ('sklearn_adam', dict(solver='adam'))):
        reg = MLPRegressor(hidden_layer_sizes=(30,), activation='tanh', alpha=0.0, random_state=args.seed, **kw)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', ConvergenceWarning)
            (_, wall, cpu) = timed(lambda: reg.fit(Xs, Ys))
        pred = reg.predict((Xt - x_mean) / x_scale) * y_scale + y_mean
        train = reg.predict(Xs) - Ys
        rows[name] = {'seconds': wall, 'cpu_s': cpu, 'epochs': int(reg.n_iter_),
                      'train_error': float(0.5 * np.mean(train * train)), **errors(pred),
                      'settings': {k: v for k, v in kw.items()}}
        # L-BFGS: at most max_fun full-batch gradient evaluations; Adam: n_iter_ epochs of mini-batches of 200
        rows[name]['gradient_evaluations'] = int(reg.n_iter_) if kw['solver'] == 'adam' else None
    out = {'train_samples': len(X), 'test_samples': len(Xt), 'movements': args.movements,
           'samples_available': available, 'hidden': 30, **rows,
           'rprop_error_history': [float(v) for v in rprop.error_history_[::max(1, len(rprop.error_history_) // 200)]]}
    out['time_ratio_lbfgs'] = rows['rprop']['seconds'] / rows['sklearn_lbfgs']['seconds']
    out['error_ratio_lbfgs'] = rows['rprop']['test_error'] / rows['sklearn_lbfgs']['test_error']
    out['time_ratio_adam'] = rows['rprop']['seconds'] / rows['sklearn_adam']['seconds']
    out['error_ratio_adam'] = rows['rprop']['test_error'] / rows['sklearn_adam']['test_error']
    print(f'\nMLP 6-30-3, {len(X)} training / {len(Xt)} held-out samples (geometric collection, {args.movements} '
          f'movements)')
    print(f'{"":36s} {"seconds":>8s} {"epochs":>7s} {"train err":>9s} {"test err":>9s} {"RMSE pan/tilt/verg mrad":>24s}')
    for name, label in (('rprop', f'RProp (iRprop+, {args.epochs} epochs)'),
                        ('sklearn_lbfgs', f'MLPRegressor L-BFGS ({args.epochs} evals)'),
                        ('sklearn_adam', 'MLPRegressor Adam (defaults)')):
        r = rows[name]
        rmse = '/'.join(f'{1000 * v:.2f}' for v in r['test_rmse_rad'])
        print(f'{label:36s} {r["seconds"]:8.2f} {r["epochs"]:7d} {r["train_error"]:9.5f} {r["test_error"]:9.5f} '
              f'{rmse:>24s}')
    return out


def jittered(data, n, seed):
    """``n`` patterns: all of ``data`` as often as it fits, the rest drawn from it; the copies jittered by
    1% of each column's spread (8k and 16k: the file has 4,069 and collecting more takes ~30 ms a pattern)."""
    rng = np.random.default_rng(seed)
    if n <= len(data):
        return data[rng.choice(len(data), n, replace=False)]
    idx = np.concatenate([np.arange(len(data))] * (n // len(data)) + [rng.choice(len(data), n % len(data), False)])
    out = data[idx].copy()
    copies = np.arange(n) >= len(data)
    out[copies] += rng.normal(0.0, 0.01, (copies.sum(), data.shape[1])) * data.std(0)
    return out


def run_scaling(args, grasp):
    from eyehand_common.seeds import generator
    from eyehand_experiments.foveation_collection import collect_geometric
    from eyehand_grasp.abstract_rnn import AbstractRNN
    from eyehand_grasp.mppca import MixtureOfPPCA
    from eyehand_grasp.neural_gas import NeuralGas

    model = grasp.model()
    X = grasp.coded(grasp.data)
    inputs = model.coder_.input_columns
    queries = model.query_inputs(grasp.test()['pan_tilt'], grasp.test()['shape'])
    batch = np.resize(queries, (args.batch, len(inputs)))
    out = {'recall_units': [], 'fit_patterns': [], 'collection_movements': [], 'file_patterns': len(X)}
    # recall against units: models of K units fitted quickly (recall's cost does not depend on the fit's quality)
    for K in args.units:
        rnn = AbstractRNN(inputs, K, 3, ng_steps_per_sample=1, em_max_iter=2, random_state=generator(args.seed, 'init')
                          ).fit(X)
        i = iter(range(10 ** 9))
        single = timings(lambda: rnn.recall(queries[next(i) % len(queries)]), args.single)
        batched = timings(lambda: rnn.recall(batch), args.batched)
        out['recall_units'].append({'units': K, 'flops_per_query': recall_flops(K, len(inputs), X.shape[1] - len(inputs)),
                                    'single_p50_us': single['p50_s'] * 1e6,
                                    'batched_per_query_us': batched['p50_s'] / args.batch * 1e6})
        log(f'  recall, {K} units: {single["p50_s"] * 1e6:.1f} us single, '
            f'{batched["p50_s"] / args.batch * 1e6:.2f} us/query batched')
    # fit against patterns: Neural Gas and EM timed apart, paper settings, 160 units
    for n in args.patterns:
        P = jittered(X, n, args.seed)
        rng = generator(args.seed, 'init')
        (ng, ng_s, _) = timed(lambda: NeuralGas(160, steps_per_sample=args.ng_steps, random_state=rng).fit(P))
        mix = MixtureOfPPCA(160, 3, max_iter=min(args.em_iter, args.scaling_em_iter), tol=1e-5,
                            means_init=ng.cluster_centers_, random_state=rng)
        (_, em_s, _) = timed(lambda: mix.fit(P))
        out['fit_patterns'].append({'patterns': n, 'resampled': n > len(X), 'neural_gas_s': ng_s, 'em_s': em_s,
                                    'em_iterations': int(mix.n_iter_), 'em_s_per_iteration': em_s / max(mix.n_iter_, 1),
                                    'seconds': ng_s + em_s})
        log(f'  fit, {n} patterns: Neural Gas {ng_s:.2f} s, EM {em_s:.2f} s ({mix.n_iter_} iterations)')
    for n in args.movement_counts:
        (s, wall, _) = timed(lambda: collect_geometric(n, seed=args.seed, progress=False))
        out['collection_movements'].append({'movements': n, 'seconds': wall, 'samples': int(len(s['X']))})
    fits = {'recall_single_vs_units': ('recall_units', 'units', 'single_p50_us'),
            'recall_batched_vs_units': ('recall_units', 'units', 'batched_per_query_us'),
            'fit_vs_patterns': ('fit_patterns', 'patterns', 'seconds'),
            'neural_gas_vs_patterns': ('fit_patterns', 'patterns', 'neural_gas_s'),
            'em_iteration_vs_patterns': ('fit_patterns', 'patterns', 'em_s_per_iteration'),
            'collection_vs_movements': ('collection_movements', 'movements', 'seconds')}
    out['exponents'] = {}
    for name, (rows, x, y) in fits.items():
        b, a = loglog_exponent([r[x] for r in out[rows]], [r[y] for r in out[rows]])
        out['exponents'][name] = {'exponent': b, 'factor': a, 'x': x, 'y': y}
    print('\nscaling (log-log least-squares exponent b of y = a x^b)')
    for name, e in out['exponents'].items():
        print(f'  {name:28s} b = {e["exponent"]:.2f}')
    return out


# ==================================================================================================
# plots
# ==================================================================================================

def plots(results, folder):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    written = []

    def save(fig, name):
        path = os.path.join(folder, name)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(name)

    def bars(ax, labels, values, ref=1.0, fmt='{:.2f}'):
        b = ax.bar(range(len(values)), values, color=['tab:gray' if v is None else 'tab:blue' for v in values])
        ax.set_xticks(range(len(values)), labels, rotation=20, ha='right', fontsize=8)
        if ref is not None:
            ax.axhline(ref, color='k', lw=0.8, ls='--')
        for rect, v in zip(b, values):
            ax.annotate(fmt.format(v), (rect.get_x() + rect.get_width() / 2, rect.get_height()), ha='center',
                        va='bottom', fontsize=8)

    if 'transport' in results:
        t = results['transport']['images']
        sizes = list(t)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        paths = [p for p in THROUGHPUT_PATHS]
        for k, size in enumerate(sizes):
            best = max(t[size][p]['throughput'].get('msg_per_s', 0.0) for p in ANCHORS)
            vals = [t[size][p]['throughput'].get('msg_per_s', 0.0) / best for p in paths]
            a1.bar(np.arange(len(paths)) + 0.4 * k, vals, 0.4, label=size)
            lat = [t[size][p]['latency'].get('p50_ms', np.nan) for p in LATENCY_PATHS]
            a2.bar(np.arange(len(LATENCY_PATHS)) + 0.4 * k, lat, 0.4, label=size)
        a1.set_xticks(np.arange(len(paths)) + 0.2, paths)
        a1.axhline(1.0, color='k', lw=0.8, ls='--')
        a1.set_ylabel('lossless msg/s / best bare rclpy')
        a1.set_title('image throughput against bare rclpy')
        a1.legend()
        a2.set_xticks(np.arange(len(LATENCY_PATHS)) + 0.2, LATENCY_PATHS, fontsize=8)
        a2.set_ylabel('p50 latency (ms)')
        a2.set_yscale('log')
        a2.set_title(f'latency at {results["transport"]["rate_hz"]:g} Hz')
        a2.legend()
        save(fig, 'transport.png')
    if 'sim' in results:
        s = results['sim']
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        bars(a1, ['node flat out\n/ raw (wall)', 'node flat out\n/ raw (CPU)', 'physics node\n/ raw World.step'],
             [s['node_over_raw_wall'], s['node_over_raw_cpu'], s['physics_node_over_raw']])
        a1.set_title('sim_node against the raw loops')
        bars(a2, ['real-time factor\nat defaults', 'pairs per sim s\n/ configured 10 Hz'],
             [s['defaults_real_time_factor'], s['defaults_pairs_over_configured']])
        a2.axhline(0.99, color='tab:red', lw=0.8, ls=':', label='goal 0.99')
        a2.set_ylim(0, 1.15)
        a2.legend(loc='lower right')
        a2.set_title('sim_node at default settings')
        save(fig, 'sim_node.png')
    if 'recall' in results:
        r = results['recall']
        names = ['rnn_single', 'rnn_batched', 'model_single', 'model_batched']
        fig, ax = plt.subplots(figsize=(7, 4))
        bars(ax, ['AbstractRNN\nsingle', f'AbstractRNN\nbatched {r["batch"]}', 'EyeArmModel\nsingle',
                  f'EyeArmModel\nbatched {r["batch"]}'], [r[n]['over_flop_bound'] for n in names], ref=None,
             fmt='{:.1f}x')
        ax.set_yscale('log')
        ax.set_ylabel('p50 time per query / flop-bound time')
        ax.set_title(f'recall, {r["units"]} units x {r["dims"]}-d: {r["flops_per_query"]:,} flops per query, '
                     f'{r["flop_bound_us"]:.2f} us at {r["matmul_flop_per_s"] / 1e9:.1f} GFLOP/s', fontsize=9)
        save(fig, 'recall.png')
    if 'fit' in results:
        f = results['fit']
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 4))
        labels = ['Neural Gas\n+ MPPCA', 'sklearn\nGaussianMixture']
        bars(a1, ['fit time\nNG + MPPCA / GaussianMixture'], [f['time_ratio']])
        a1.set_title(f'{f["patterns"]} patterns, {f["components"]} components: {f["ours"]["seconds"]:.1f} s / '
                     f'{f["gmm"]["seconds"]:.1f} s', fontsize=9)
        x = np.arange(2)
        a2.bar(x - 0.2, [f['ours']['train_loglik'], f['gmm']['train_loglik']], 0.4, label='training patterns')
        a2.bar(x + 0.2, [f['ours']['test_loglik'], f['gmm']['test_loglik']], 0.4, label=f'{f["test_patterns"]} held out')
        a2.set_xticks(x, labels)
        a2.set_ylabel('mean log-likelihood per pattern')
        a2.legend(fontsize=8)
        save(fig, 'fit.png')
    if 'mlp' in results:
        m = results['mlp']
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        bars(a1, ['time\n/ L-BFGS', 'held-out error\n/ L-BFGS', 'time\n/ Adam', 'held-out error\n/ Adam'],
             [m['time_ratio_lbfgs'], m['error_ratio_lbfgs'], m['time_ratio_adam'], m['error_ratio_adam']])
        a1.set_yscale('log')
        a1.set_ylabel('RProp / sklearn MLPRegressor')
        a1.set_title(f'RProp {m["rprop"]["epochs"]} epochs ({m["rprop"]["seconds"]:.1f} s), {m["train_samples"]} '
                     f'training / {m["test_samples"]} held-out samples', fontsize=9)
        h = m['rprop_error_history']
        a2.semilogy(np.linspace(0, m['rprop']['epochs'], len(h)), h)
        a2.set_xlabel('epoch')
        a2.set_ylabel('RProp training error')
        save(fig, 'mlp.png')
    if 'scaling' in results:
        sc = results['scaling']
        ex = sc['exponents']
        specs = (('scaling_recall.png', 'recall_units', 'units', 'units',
                  (('single_p50_us', 'recall_single_vs_units', 'single query (us)'),
                   ('batched_per_query_us', 'recall_batched_vs_units', 'batched, per query (us)'))),
                 ('scaling_fit.png', 'fit_patterns', 'patterns', f'patterns (above {sc["file_patterns"]:,}: resampled)',
                  (('seconds', 'fit_vs_patterns', 'NG + MPPCA fit (s)'), ('neural_gas_s', 'neural_gas_vs_patterns',
                                                                         'Neural Gas (s)'),
                   ('em_s_per_iteration', 'em_iteration_vs_patterns', 'one EM iteration (s)'))),
                 ('scaling_collection.png', 'collection_movements', 'movements', 'movements',
                  (('seconds', 'collection_vs_movements', 'geometric collection (s)'),)))
        for name, rows, xkey, xlabel, series in specs:
            fig, ax = plt.subplots(figsize=(6, 4))
            xs = np.array([r[xkey] for r in sc[rows]], float)
            for ykey, fit, label in series:
                ys = np.array([r[ykey] for r in sc[rows]], float)
                e = ex[fit]
                line, = ax.loglog(xs, ys, 'o', label=f'{label}: exponent {e["exponent"]:.2f}')
                ax.loglog(xs, e['factor'] * xs ** e['exponent'], '-', color=line.get_color(), lw=0.8)
            ax.set_xlabel(xlabel)
            ax.set_ylabel('wall time (unit in the legend)')
            ax.legend(fontsize=8)
            ax.grid(True, which='both', lw=0.3)
            save(fig, name)
    return written


# ==================================================================================================
# the ratio table
# ==================================================================================================

def ratios(results):
    rows = []
    if 'transport' in results:
        for size, by_path in results['transport']['images'].items():
            if 'vs_best_anchor' in by_path.get('graph', {}):
                rows.append((f'graph image path / best bare rclpy, {size} (msg/s)', by_path['graph']['vs_best_anchor']))
            lat = by_path.get('graph', {}).get('latency', {}).get('p50_ms')
            typed = by_path.get('typed', {}).get('latency', {}).get('p50_ms')
            if lat and typed:
                rows.append((f'graph / typed rclpy p50 latency, {size}', lat / typed))
    if 'command' in results and 'sim_p50_ms' in results['command']:
        c = results['command']
        rows.append(('rendered pair -> pan/tilt command p50 (ms sim time)', c['sim_p50_ms']))
    if 'sim' in results:
        s = results['sim']
        rows += [('sim_node flat out / raw render loop (pairs/s)', s['node_over_raw_wall']),
                 ('sim_node flat out / raw render loop (CPU per pair)', s['node_over_raw_cpu']),
                 ('sim_node real-time factor at defaults (goal >= 0.99)', s['defaults_real_time_factor']),
                 ('sim_node pairs per sim s / configured 10 Hz', s['defaults_pairs_over_configured']),
                 ('sim_node physics / raw World.step (steps/s)', s['physics_node_over_raw'])]
    if 'recall' in results:
        r = results['recall']
        for n, label in (('rnn_single', 'AbstractRNN recall, single'), ('rnn_batched', 'AbstractRNN recall, batched'),
                         ('model_single', 'EyeArmModel.recall, single'),
                         ('model_batched', 'EyeArmModel.recall, batched')):
            rows.append((f'{label} / flop bound ({r[n]["per_query_p50_us"]:.2f} us)', r[n]['over_flop_bound']))
    if 'fit' in results:
        f = results['fit']
        rows.append(('NG + MPPCA fit / sklearn GaussianMixture (time)', f['time_ratio']))
        rows.append(('NG + MPPCA - GaussianMixture, held-out loglik per pattern', f['test_loglik_difference']))
    if 'mlp' in results:
        m = results['mlp']
        rows += [('RProp / MLPRegressor L-BFGS (time)', m['time_ratio_lbfgs']),
                 ('RProp / MLPRegressor L-BFGS (held-out error)', m['error_ratio_lbfgs']),
                 ('RProp / MLPRegressor Adam (time)', m['time_ratio_adam']),
                 ('RProp / MLPRegressor Adam (held-out error)', m['error_ratio_adam'])]
    if 'scaling' in results:
        for name, e in results['scaling']['exponents'].items():
            rows.append((f'exponent: {name}', e['exponent']))
    return rows


# ==================================================================================================
# main
# ==================================================================================================

QUICK = dict(count=300, latency_s=1.0, repeat=1, stall_s=5.0, command_s=8.0, goal_period=2.0, renders=4, steps=480,
             node_s=1.5, warm_s=0.5, project=20000, placements=3, test_patterns=20, single=200, batched=5,
             matmul_repeats=3, fit_patterns=1000, ng_steps=2, em_iter=5, epochs=200, movements=40000, mlp_train=1000,
             mlp_test=300,
             units=[40, 80, 160], patterns=[500, 1000, 2000], movement_counts=[5000, 10000, 20000])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], epilog=__doc__.split('\n\n', 1)[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', help='output folder (default runs/bench-<timestamp>)')
    parser.add_argument('--only', nargs='+', choices=PARTS, help='run only these parts')
    parser.add_argument('--quick', action='store_true', help='a few seconds per part (the test); no command part')
    parser.add_argument('--seed', type=int, default=0)
    g = parser.add_argument_group('transport')
    g.add_argument('--sizes', nargs='+', default=list(SIZES), choices=list(SIZES))
    g.add_argument('--count', type=int, default=2000, help='images per throughput run at 320x240 '
                   '(scaled down by pixel count for larger sizes, at least 100)')
    g.add_argument('--window', type=int, default=8, help='unacknowledged images allowed in a throughput run')
    g.add_argument('--rate-hz', type=float, default=30.0, help='latency run rate')
    g.add_argument('--latency-s', type=float, default=3.0, help='latency run length')
    g.add_argument('--repeat', type=int, default=3, help='runs of each measurement; the median is reported')
    g.add_argument('--stall-s', type=float, default=10.0, help='no progress this long = a stall')
    g.add_argument('--startup-s', type=float, default=20.0, help='time allowed for discovery and matching')
    g.add_argument('--graph-env', action='append', default=[], metavar='NAME=VALUE',
                   help=f'also measure the graph path with this in its processes\' environment, as path {TRIAL_PATH!r}')
    g = parser.add_argument_group('command')
    g.add_argument('--command-s', type=float, default=20.0, help='wall seconds measured')
    g.add_argument('--command-startup-s', type=float, default=90.0, help='start-up allowance')
    g.add_argument('--goal-period', type=float, default=3.0, help='a new goal every S s')
    g.add_argument('--goals', nargs='+', default=['red', 'green', 'blue'], help='goal colours, in turn')
    g.add_argument('--foveation-model', help='foveation controller .npz (default: train a small one)')
    g.add_argument('--sim-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='a sim_node parameter, e.g. image_width:=640 (repeatable)')
    g = parser.add_argument_group('sim')
    g.add_argument('--renders', type=int, default=30, help='stereo pairs per raw render loop')
    g.add_argument('--steps', type=int, default=2400, help='steps of the raw physics loop')
    g.add_argument('--node-s', type=float, default=6.0, help='measured window per sim_node run')
    g.add_argument('--warm-s', type=float, default=2.0, help='wait after the first message before measuring')
    g.add_argument('--project', type=int, default=100000, help='gazes projected by the camera model')
    g.add_argument('--placements', type=int, default=50, help='brick placements for the IK branch count')
    g = parser.add_argument_group('recall, fit, mlp, scaling')
    g.add_argument('--fit-patterns', type=int, default=0, help='fit the model on the first N patterns of the file '
                   '(default 0: all 4,069)')
    g.add_argument('--test-patterns', type=int, default=200, help='held-out eye-arm patterns collected here')
    g.add_argument('--single', type=int, default=2000, help='single-query recalls timed')
    g.add_argument('--batched', type=int, default=30, help='batched recalls timed')
    g.add_argument('--batch', type=int, default=1024, help='queries per batched recall')
    g.add_argument('--matmul-repeats', type=int, default=20)
    g.add_argument('--ng-steps', type=int, default=20, help='Neural Gas steps per pattern (the paper: 20)')
    g.add_argument('--em-iter', type=int, default=100, help='largest number of EM iterations')
    g.add_argument('--min-variance', type=float, default=1e-4, help="MPPCA's variance floor = GMM's reg_covar")
    g.add_argument('--epochs', type=int, default=12000, help='RProp epochs = L-BFGS gradient evaluations')
    g.add_argument('--movements', type=int, default=350000, help='foveation movements collected for the MLP samples')
    g.add_argument('--mlp-train', type=int, default=3000, help='MLP training samples')
    g.add_argument('--mlp-test', type=int, default=1000, help='MLP held-out samples')
    g.add_argument('--scaling-em-iter', type=int, default=20, help='EM iterations at most in the fit scaling '
                   '(its time per iteration is plotted too)')
    g.add_argument('--blas-threads', type=int, default=1, help='BLAS threads in this process (default 1: on a '
                   'shared 2-core machine multi-threaded OpenBLAS spins against other work; 0: leave as is)')
    g.add_argument('--units', type=int, nargs='+', default=[40, 80, 160, 320, 640])
    g.add_argument('--patterns', type=int, nargs='+', default=[1000, 2000, 4000, 8000, 16000])
    g.add_argument('--movement-counts', type=int, nargs='+', default=[10000, 40000, 160000, 640000, 1280000])
    # child process arguments (transport)
    parser.add_argument('--child', choices=('sender', 'receiver'), help=argparse.SUPPRESS)
    parser.add_argument('--path', choices=LATENCY_PATHS, help=argparse.SUPPRESS)
    parser.add_argument('--size', choices=list(SIZES), help=argparse.SUPPRESS)
    parser.add_argument('--mode', choices=('throughput', 'latency'), help=argparse.SUPPRESS)
    parser.add_argument('--expect', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child == 'receiver':
        return receiver_child(args)
    if args.child == 'sender':
        return sender_child(args)
    if args.quick:
        given = {a.lstrip('-').split('=')[0].replace('-', '_') for a in (sys.argv[1:] if argv is None else argv)}
        for k, v in QUICK.items():
            if k not in given:
                setattr(args, k, v)
    bad = [item for item in args.graph_env if '=' not in item or item.startswith('=')]
    if bad:
        parser.error(f'--graph-env {bad[0]!r}: expected NAME=VALUE')
    if (min(args.units) < 1 or min(args.patterns) < 160 or 0 < args.fit_patterns < 160 or args.mlp_train < 2
            or args.mlp_test < 1):
        parser.error('--units must be >= 1, --patterns and --fit-patterns >= 160 (the units), --mlp-train >= 2, '
                     '--mlp-test >= 1')
    parts = args.only or [p for p in PARTS if not (args.quick and p == 'command')]
    folder = args.out or os.path.join('runs', 'bench-' + datetime.datetime.now().strftime('%Y%m%d-%H%M%S'))
    os.makedirs(folder, exist_ok=True)

    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update(ROS_DOMAIN_ID=env['ROS_DOMAIN_ID'], ROS_AUTOMATIC_DISCOVERY_RANGE=env['ROS_AUTOMATIC_DISCOVERY_RANGE'])
    import rclpy

    from eyehand_common.io import save_json

    if args.blas_threads:
        from threadpoolctl import threadpool_limits

        threadpool_limits(args.blas_threads)
    results = {}
    meta = {'argv': sys.argv[1:] if argv is None else list(argv), 'quick': args.quick, 'parts': parts,
            'machine': os.uname().nodename, 'cpu_count': os.cpu_count(), 'python': sys.version.split()[0],
            'rmw': rclpy.get_rmw_implementation_identifier(), 'ros_domain_id': env['ROS_DOMAIN_ID'],
            'started': datetime.datetime.now().isoformat(timespec='seconds'), 'load_before': os.getloadavg(),
            'part_seconds': {}, 'timing': 'time.perf_counter wall time; p50/p99 of repeated calls'}
    try:
        from threadpoolctl import threadpool_info

        meta['blas'] = [{k: i.get(k) for k in ('internal_api', 'num_threads', 'version')} for i in threadpool_info()]
    except ImportError:
        pass
    grasp = Grasp(args) if {'recall', 'fit', 'scaling'} & set(parts) else None
    t_all = time.perf_counter()
    for part in parts:
        log(f'[{time.perf_counter() - t_all:6.0f} s] {part}')
        t0 = time.perf_counter()
        if part in ('sim',):
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)   # Ctrl-C ends the bench
            try:
                results[part] = run_sim(args)
            finally:
                rclpy.try_shutdown()
        elif part == 'transport':
            results[part] = run_transport(args, env)
        elif part == 'command':
            results[part] = run_command(args, env)
        elif part == 'recall':
            results[part] = run_recall(args, grasp)
        elif part == 'fit':
            results[part] = run_fit(args, grasp)
        elif part == 'mlp':
            results[part] = run_mlp(args)
        elif part == 'scaling':
            results[part] = run_scaling(args, grasp)
        meta['part_seconds'][part] = time.perf_counter() - t0
    meta['wall_s'] = time.perf_counter() - t_all
    meta['load_after'] = os.getloadavg()
    results['meta'] = meta
    results['ratios'] = [{'figure': name, 'value': value} for name, value in ratios(results)]
    save_json(os.path.join(folder, 'bench.json'), results)   # the figures even when a plot fails
    results['plots'] = plots(results, folder)
    path = save_json(os.path.join(folder, 'bench.json'), results)
    print(f'\nratios against their anchors, measured side by side ({meta["wall_s"]:.0f} s, load '
          f'{meta["load_before"][0]:.1f} -> {meta["load_after"][0]:.1f}, {os.cpu_count()} cpus)')
    width = max((len(r['figure']) for r in results['ratios']), default=10)
    for r in results['ratios']:
        print(f'  {r["figure"]:{width}s} {r["value"]:10.3f}')
    print(f'wrote {path} and {", ".join(results["plots"])} in {folder}')
    stalled = results.get('transport', {}).get('stalled')
    if stalled:
        print(f'bench: transport stalled: {", ".join(stalled)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
