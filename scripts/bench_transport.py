#!/usr/bin/env python3
"""Image transport on rclpy (Fast DDS): the graph's own image path against bare rclpy, and the
rendered-image -> pan/tilt command latency of the real nodes.

Every measurement runs a receiver and a sender as two OS processes (rclpy,
the default middleware, this host). Paths:

- ``typed``: bare rclpy. The sender builds one sensor_msgs/Image (array.array
  data) and publishes it again and again (only its stamp changes); a typed
  subscription receives it.
- ``raw``: bare rclpy, serialised. The sender publishes CDR bytes prepared once
  (the stamp patched in place); a ``raw=True`` subscription receives bytes.
- ``graph``: what the graph does. The sender does what sim_node does per frame
  (``eyehand_common.images.to_image_msg`` of a numpy array, a publisher of the
  contract type of /stereo/left/image_raw); the receiver does what
  foveation_node does (a subscription made by ``eyehand_common.replay.attach_step``
  around a core step that calls ``eyehand_common.images.from_image_msg``).
- ``graph@contract``: the graph path with the contract's own QoS (SENSOR_DATA:
  best effort, keep last 5), latency run only (the contract QoS is not
  lossless, so it has no lossless throughput).

Throughput: ``--count`` images (scaled down by pixel count above 320x240) as
fast as the receiver acknowledges them: the receiver acks each image on a
back channel and the sender keeps at most ``--window`` images unacknowledged.
All paths use the same QoS for it (reliable, keep all, volatile), so every
image must arrive; msg/s and MB/s at the receiver, lost = sent - received. A
run with no progress for ``--stall-s`` seconds is stopped and reported as a
stall. Latency: ``--rate-hz`` images per second for ``--latency-s`` seconds,
the wall-clock send time in header.stamp, p50/p99 of callback time - stamp.
CPU ms/msg: each process's user+system CPU time (getrusage) over its measured
part, divided by the images sent; the JSON also has each process's minor page
faults over the same part (an image-sized buffer that glibc maps afresh for
every message costs one fault per 4 kB page).

Command latency (``--no-command`` skips it): the real sim_node and
foveation_node (``.venv/bin`` console scripts, use_sim_time on the
foveation node) with a small foveation model (``--foveation-model``, else one
trained here in a few seconds as tests/conftest.py's fixture trains it). The
bench sends a goal colour on /foveation/goal every ``--goal-period`` wall
seconds (in turn ``--goals``) and subscribes to both stereo image topics,
/clock and /pan_tilt_controller/commands with the contract's QoS. The command
message has no header, so its cause is inferred: for each command, the newest
stereo pair (both images of one stamp) that the bench had received before the
command arrived; the foveation node computes a command from a complete pair,
so this is the pair that caused it unless the node lags a whole pair behind
the bench (then the figure is too small by a pair period). Latency = the sim
time of the newest /clock message at the command's arrival - the pair's
stamp, in ms of sim time (resolution: one physics step). The wall-clock
equivalent divides it by the real-time factor measured over the run (sim
seconds per wall second from /clock); the output also gives the wall time
from the pair's arrival in the bench to the command's arrival.

    .venv/bin/python scripts/bench_transport.py --repeat 3 --json results/bench_transport.json
"""
import argparse
import array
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
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(result), flush=True)


def wait_matched(executor, count, what, timeout_s):
    end = time.monotonic() + timeout_s
    while count() == 0:
        if time.monotonic() > end:
            raise SystemExit(f'bench_transport: {what} not matched within {timeout_s:.0f} s')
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
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(result), flush=True)


# --- orchestration ----------------------------------------------------------------------------------

def last_json(text, who):
    for line in reversed((text or '').strip().splitlines()):
        if line.startswith('{'):
            return json.loads(line)
    raise RuntimeError(f'{who} printed no result')


def run_pair(args, path, size, mode, expect, env):
    if path == TRIAL_PATH:
        env = dict(env, **dict(item.split('=', 1) for item in args.graph_env))
    common = [sys.executable, os.path.abspath(__file__), '--path', 'graph' if path == TRIAL_PATH else path, '--size', size, '--mode', mode,
              '--expect', str(expect), '--seed', str(args.seed), '--window', str(args.window),
              '--rate-hz', str(args.rate_hz), '--stall-s', str(args.stall_s), '--startup-s', str(args.startup_s)]
    procs = []
    limit = args.startup_s * 2 + args.stall_s * 2 + expect / min(args.rate_hz, 50) + 60
    try:
        receiver = subprocess.Popen(common + ['--child', 'receiver'], env=env, stdout=subprocess.PIPE, text=True)
        procs.append(receiver)
        ready = receiver.stdout.readline().split()
        if not ready or ready[0] != 'ready':
            raise RuntimeError(f'{path} receiver did not start (exit {receiver.wait()})')
        sender = subprocess.Popen(common + ['--child', 'sender'], env=env, stdout=subprocess.PIPE, text=True)
        procs.append(sender)
        sender_out, _ = sender.communicate(timeout=limit)
        out, _ = receiver.communicate(timeout=limit)
        result = last_json(out, f'{path} receiver')
        result.update(last_json(sender_out, f'{path} sender'))
        result['expected'] = expect
        result['lost'] = result.get('sent', expect) - result['received']
        result['stalled'] = bool(result.get('stalled') or (mode == 'throughput' and result['receiver_stalled']))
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
    from eyehand_foveation.collection import collect_geometric, make_geometry
    from eyehand_foveation.controller import FoveationController

    _, sv = make_geometry()
    s = collect_geometric(150000, seed=5, progress=False)
    fov = FoveationController(n_hidden=30, epochs=1000, random_state=0).fit(s['X'], s['Y'], sv)
    return str(fov.save(os.path.join(folder, 'foveation_controller.npz')))


def console_script(name):
    path = os.path.join(os.path.dirname(sys.executable), name)
    if not os.path.exists(path):
        path = shutil.which(name)
    if not path:
        raise SystemExit(f'bench_transport: console script {name} not found next to {sys.executable}')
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
        rclpy.init()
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


# --- main -------------------------------------------------------------------------------------------

def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                     epilog=__doc__.split('\n\n', 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sizes', nargs='+', default=list(SIZES), choices=list(SIZES))
    parser.add_argument('--paths', nargs='+', default=list(LATENCY_PATHS), choices=LATENCY_PATHS)
    parser.add_argument('--count', type=int, default=3000, help='images per throughput run at 320x240 '
                        '(scaled down by pixel count for larger sizes, at least 100)')
    parser.add_argument('--window', type=int, default=8, help='unacknowledged images allowed in a throughput run')
    parser.add_argument('--rate-hz', type=float, default=30.0, help='latency run rate')
    parser.add_argument('--latency-s', type=float, default=5.0, help='latency run length')
    parser.add_argument('--repeat', type=int, default=1, help='runs of each measurement; the median is reported')
    parser.add_argument('--stall-s', type=float, default=10.0, help='no progress this long = a stall')
    parser.add_argument('--startup-s', type=float, default=20.0, help='time allowed for discovery and matching')
    parser.add_argument('--seed', type=int, default=0, help='seed of the image content')
    parser.add_argument('--json', help='write every result as JSON to this file')
    parser.add_argument('--quick', action='store_true', help='a few seconds: 300 images, 1 s latency runs, '
                        'one repeat, no command latency')
    parser.add_argument('--no-command', action='store_true', help='skip the rendered-image -> command latency')
    parser.add_argument('--command-only', action='store_true', help='only the rendered-image -> command latency')
    parser.add_argument('--command-s', type=float, default=30.0, help='command latency: wall seconds measured')
    parser.add_argument('--command-startup-s', type=float, default=90.0, help='command latency: start-up allowance')
    parser.add_argument('--goal-period', type=float, default=3.0, help='command latency: a new goal every S s')
    parser.add_argument('--goals', nargs='+', default=['red', 'green', 'blue'], help='goal colours, in turn')
    parser.add_argument('--foveation-model', help='foveation controller .npz (default: train a small one)')
    parser.add_argument('--graph-env', action='append', default=[], metavar='NAME=VALUE',
                        help=f'also measure the graph path with this in its processes\' environment, as path '
                             f'{TRIAL_PATH!r} (to try a change such as glibc malloc tuning without editing the graph)')
    parser.add_argument('--sim-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='command latency: a sim_node parameter, e.g. image_width:=640 (repeatable)')
    # child process arguments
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
        args.count, args.latency_s, args.repeat, args.no_command = min(args.count, 300), 1.0, 1, True
        args.stall_s = min(args.stall_s, 5.0)

    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update(ROS_DOMAIN_ID=env['ROS_DOMAIN_ID'], ROS_AUTOMATIC_DISCOVERY_RANGE=env['ROS_AUTOMATIC_DISCOVERY_RANGE'])
    base_pixels = 320 * 240
    jobs = [(r, s, m, p) for r in range(args.repeat) for s in args.sizes for m in ('throughput', 'latency')
            for p in args.paths if m == 'latency' or p in THROUGHPUT_PATHS]
    if args.graph_env:
        bad = [item for item in args.graph_env if '=' not in item or item.startswith('=')]
        if bad:
            parser.error(f'--graph-env {bad[0]!r}: expected NAME=VALUE')
        jobs += [(r, s, m, TRIAL_PATH) for r in range(args.repeat) for s in args.sizes
                 for m in ('throughput', 'latency')]
        jobs.sort(key=lambda job: job[:3])   # interleaved with the other paths of the same repeat, size, mode
    if args.command_only:
        jobs, args.no_command = [], False
    runs = {}
    t0 = time.monotonic()
    for k, (rep, size, mode, path) in enumerate(jobs):
        h, w = SIZES[size]
        if mode == 'throughput':
            expect = max(100, args.count * base_pixels // (h * w))
        else:
            expect = max(10, int(args.latency_s * args.rate_hz))
        result = run_pair(args, path, size, mode, expect, env)
        runs.setdefault(size, {}).setdefault(path, {}).setdefault(mode, []).append(result)
        print(f'[{k + 1}/{len(jobs)} {time.monotonic() - t0:5.0f} s] {size} {path} {mode}: '
              f'{result["received"]}/{result.get("sent", expect)} received'
              + (f', {result["msg_per_s"]:.0f} msg/s' if mode == 'throughput' and 'msg_per_s' in result else '')
              + (f', p50 {result["p50_ms"]:.2f} ms' if mode == 'latency' and 'p50_ms' in result else '')
              + (' STALLED' if result['stalled'] else ''), file=sys.stderr, flush=True)
    images = {s: {p: {m: median_run(r, m) for m, r in by_mode.items()} for p, by_mode in by_p.items()}
              for s, by_p in runs.items()}
    results = {'images': images}
    for size, by_path in images.items():
        best = max((by_path[a]['throughput'].get('msg_per_s', 0.0) for a in ANCHORS if a in by_path), default=0.0)
        for path in ('graph', TRIAL_PATH):
            graph = by_path.get(path, {}).get('throughput', {}).get('msg_per_s')
            if best and graph:
                by_path[path]['vs_best_anchor'] = graph / best
    import rclpy
    meta = {'cpu_count': os.cpu_count(), 'python': sys.version.split()[0], 'argv': sys.argv[1:] if argv is None else argv,
            'machine': os.uname().nodename, 'rmw': rclpy.get_rmw_implementation_identifier()
            if hasattr(rclpy, 'get_rmw_implementation_identifier') else None,
            'throughput_qos': QOS_TEXT, 'window': args.window, 'rate_hz': args.rate_hz,
            'latency_s': args.latency_s, 'repeat': args.repeat, 'ros_domain_id': env['ROS_DOMAIN_ID'],
            'graph_env': args.graph_env}
    if images:
        print(table(results, args.sizes))
        print(f'two processes per run on this host, {meta["rmw"]}; throughput QoS for every path: {QOS_TEXT}, '
              f'at most {args.window} images unacknowledged; latency at {args.rate_hz:g} Hz for {args.latency_s:g} s '
              f'with the same QoS, graph@contract with the contract QoS of {GRAPH_TOPIC} (SENSOR_DATA: best '
              f'effort, keep last 5; its lost* count is from the latency runs); lost is the sum over all runs, the rest the median of {args.repeat} run(s); '
              f'CPU is user+system time of each process per image sent.'
              + (f' {TRIAL_PATH}: the graph path with {" ".join(args.graph_env)}.' if args.graph_env else ''))
    if not args.no_command:
        results['command'] = command_latency(args, env)
        c = results['command']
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
    meta['load_average_after'] = os.getloadavg()
    results['meta'] = meta
    if args.json:
        from eyehand_common.io import save_json

        save_json(args.json, results)
    failed = [f'{s} {p}' for s, by_p in images.items() for p, by_m in by_p.items()
              if by_m.get('throughput', {}).get('stalled_any_run')]
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
