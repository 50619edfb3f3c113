"""transport: the graph's image path against bare rclpy, two processes per run.

Paths: *typed* and *raw* bare rclpy, and the *graph* path (``images.to_image_msg`` on the sender as sim_node
does it, a ``replay.attach_step`` subscription calling ``images.from_image_msg`` on the receiver as
foveation_node does it); ``graph@contract`` is the graph path with the contract's own QoS (best effort),
latency only. The parent (``run_transport``) starts each side as

    python -m eyehand_bench.transport {receiver,sender} --path P --size S --mode M --expect N ...

and reads the JSON line each side prints last.
"""
import argparse
import array
import json
import re
import struct
import subprocess
import sys
import time

import numpy as np
import rclpy
import rclpy.duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import UInt64

from eyehand_common import messages
from eyehand_common.images import from_image_msg, to_image_msg
from eyehand_common.interfaces import BENCH_ACK, BENCH_DONE, BENCH_IMAGE, LEFT_IMAGE, TOPICS, stamp_seconds, time_msg
from eyehand_common.replay import attach_step

from .timing import cpu_seconds, log, page_faults

SIZES = {'320x240': (240, 320), '640x480': (480, 640)}
THROUGHPUT_PATHS = ('typed', 'raw', 'graph')
LATENCY_PATHS = ('typed', 'raw', 'graph', 'graph@contract')
ANCHORS = ('typed', 'raw')
MODES = ('throughput', 'latency')
ROLES = ('receiver', 'sender')
TRIAL_PATH = 'graph+env'                 # the graph path with --graph-env added to its processes' environment
GRAPH_TOPIC = LEFT_IMAGE   # the graph path uses the contract's topic and type
STAMP_OFFSET = 4                         # header.stamp.sec right after the 4-byte CDR encapsulation
QOS_TEXT = 'reliable, keep all, volatile'
DONE_GRACE_S = 1.0
TEARDOWN_S = 15.0   # a child that has printed its result gets this long to exit, then it is killed


def payload(size, seed):
    h, w = SIZES[size]
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def lossless_qos():
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def ack_qos():
    return QoSProfile(depth=10)  # only the newest ack matters


def done_qos():
    return QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def image_qos(path):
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


# --- the child processes ----------------------------------------------------------------------------

class Receiver:
    """Counts images, records latencies, acks; a stall ends it."""

    def __init__(self, args, node):
        self.args, self.node = args, node
        self.n, self.first, self.last, self.lat, self.ok = 0, None, None, [], True
        self.pixels = int(np.prod(SIZES[args.size])) * 3
        self.sent = None      # from the sender's done message
        node.create_subscription(UInt64, BENCH_DONE, self.on_done, done_qos())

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
        return UInt64(data=self.n)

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
    rclpy.init()
    node = rclpy.create_node('bench_receiver')
    rx = Receiver(args, node)
    throughput = args.mode == 'throughput'
    ack = node.create_publisher(UInt64, BENCH_ACK, ack_qos()) if throughput else None
    if args.path == 'typed':
        def on_typed(msg):
            rx.arrived(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, len(msg.data) == rx.pixels)
            if ack:
                ack.publish(rx.ack_msg())

        node.create_subscription(Image, BENCH_IMAGE, on_typed, lossless_qos())
    elif args.path == 'raw':
        def on_raw(data):
            sec, nsec = struct.unpack_from('<iI', data, STAMP_OFFSET)
            rx.arrived(sec + 1e-9 * nsec, len(data) >= rx.pixels)
            if ack:
                ack.publish(rx.ack_msg())

        node.create_subscription(Image, BENCH_IMAGE, on_raw, lossless_qos(), raw=True)
    else:
        expected = SIZES[args.size] + (3,)

        class ImageStep:
            """foveation_node's shape: a core step on the image topic (here: decode, check, ack)."""
            inputs = (GRAPH_TOPIC,)
            outputs = (BENCH_ACK,) if throughput else ()
            types = {BENCH_ACK: UInt64}
            qos = {GRAPH_TOPIC: image_qos(args.path), BENCH_ACK: ack_qos()}
            name = 'bench_image_step'

            def __call__(self, topic, msg, t_ns):
                image = from_image_msg(msg)
                rx.arrived(stamp_seconds(msg.header.stamp), image.shape == expected)
                return [(BENCH_ACK, rx.ack_msg())] if throughput else []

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


def image_sender(node, args, image):
    """(publisher, send()): one image published per call, stamped with the wall time of the call."""
    if args.path in ('typed', 'raw'):
        h, w = image.shape[:2]
        msg = Image(height=h, width=w, encoding='rgb8', is_bigendian=0, step=w * 3,
                    data=array.array('B', image.tobytes()))
        msg.header.frame_id = 'bench'
        pub = node.create_publisher(Image, BENCH_IMAGE, lossless_qos())
        if args.path == 'typed':
            def send():
                msg.header.stamp = time_msg(time.time_ns())
                pub.publish(msg)
        else:
            buf = bytearray(messages.serialize(msg))

            def send():
                struct.pack_into('<iI', buf, STAMP_OFFSET, *divmod(time.time_ns(), 1_000_000_000))
                pub.publish(bytes(buf))
        return pub, send
    contract = TOPICS[GRAPH_TOPIC]
    pub = node.create_publisher(contract.type, contract.name, image_qos(args.path))

    def send():  # sim_node's per-frame work: a numpy image to an Image message, publish
        pub.publish(to_image_msg(image, time_msg(time.time_ns()), 'bench'))
    return pub, send


def sender_child(args):
    rclpy.init()
    node = rclpy.create_node('bench_sender')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    throughput = args.mode == 'throughput'
    acked = [0]
    done = node.create_publisher(UInt64, BENCH_DONE, done_qos())
    if throughput:
        acks = node.create_subscription(UInt64, BENCH_ACK, lambda m: acked.__setitem__(0, max(acked[0], m.data)),
                                        ack_qos())
    pub, send = image_sender(node, args, payload(args.size, args.seed))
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


def child_parser():
    """The children's command line: every value comes from the parent (``child_command``), none has a default."""
    parser = argparse.ArgumentParser(prog='python -m eyehand_bench.transport',
                                     description='One side of a transport run (started by eyehand_bench).')
    parser.add_argument('role', choices=ROLES)
    parser.add_argument('--path', choices=LATENCY_PATHS, required=True)
    parser.add_argument('--size', choices=list(SIZES), required=True)
    parser.add_argument('--mode', choices=MODES, required=True)
    parser.add_argument('--expect', type=int, required=True, help='images to send / to wait for')
    parser.add_argument('--seed', type=int, required=True)
    parser.add_argument('--window', type=int, required=True)
    parser.add_argument('--rate-hz', type=float, required=True)
    parser.add_argument('--stall-s', type=float, required=True)
    parser.add_argument('--startup-s', type=float, required=True)
    return parser


def child_command(args, role, path, size, mode, expect):
    """The argv of one child, ``args`` being eyehand_bench's options."""
    return [sys.executable, '-m', 'eyehand_bench.transport', role, '--path', path, '--size', size, '--mode', mode,
            '--expect', str(expect), '--seed', str(args.seed), '--window', str(args.window),
            '--rate-hz', str(args.rate_hz), '--stall-s', str(args.stall_s), '--startup-s', str(args.startup_s)]


def main(argv=None):
    args = child_parser().parse_args(argv)
    return receiver_child(args) if args.role == 'receiver' else sender_child(args)


# --- orchestration ----------------------------------------------------------------------------------

def last_json(text, who):
    for line in reversed((text or '').strip().splitlines()):
        if line.startswith('{'):
            return json.loads(line)
    raise RuntimeError(f'{who} printed no result')   # run_pair runs the pair once more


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
    child_path = 'graph' if path == TRIAL_PATH else path
    procs = []
    limit = args.startup_s * 2 + args.stall_s * 2 + expect / min(args.rate_hz, 50) + 60
    try:
        receiver = subprocess.Popen(child_command(args, 'receiver', child_path, size, mode, expect), env=env,
                                    stdout=subprocess.PIPE, text=True)
        procs.append(receiver)
        ready = receiver.stdout.readline().split()
        if not ready or ready[0] != 'ready':
            raise RuntimeError(f'the receiver did not start (exit {receiver.wait()})')
        sender = subprocess.Popen(child_command(args, 'sender', child_path, size, mode, expect), env=env,
                                  stdout=subprocess.PIPE, text=True)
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


def best_anchor(by_path):
    """The best bare-rclpy throughput (msg/s) of one size."""
    return max((by_path[a]['throughput'].get('msg_per_s', 0.0) for a in ANCHORS if a in by_path), default=0.0)


def table(results, sizes):
    head = (f'{"size":8} {"path":15} {"msg/s":>7} {"MB/s":>7} {"lost":>5} {"p50 ms":>7} {"p99 ms":>7} '
            f'{"vs best anchor":>14} {"CPU ms/msg send+recv":>21}')
    lines = [head]
    for size in sizes:
        if size not in results['images']:
            continue
        by_path = results['images'][size]
        best = best_anchor(by_path)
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


def jobs(args):
    """(repeat, size, mode, path) of every run, the trial path's interleaved with the others'."""
    out = [(r, s, m, p) for r in range(args.repeat) for s in args.sizes for m in MODES
           for p in LATENCY_PATHS if m == 'latency' or p in THROUGHPUT_PATHS]
    if args.graph_env:
        out += [(r, s, m, TRIAL_PATH) for r in range(args.repeat) for s in args.sizes for m in MODES]
        out.sort(key=lambda job: job[:3])   # interleaved with the other paths of the same repeat, size, mode
    return out


def run_transport(args, env):
    """Every path at every size, throughput and latency, ``args.repeat`` times; the median run of each."""
    base_pixels = 320 * 240
    todo = jobs(args)
    runs = {}
    t0 = time.perf_counter()
    for k, (rep, size, mode, path) in enumerate(todo):
        h, w = SIZES[size]
        if mode == 'throughput':
            expect = max(100, args.count * base_pixels // (h * w))
        else:
            expect = max(10, int(args.latency_s * args.rate_hz))
        result = run_pair(args, path, size, mode, expect, env)
        runs.setdefault(size, {}).setdefault(path, {}).setdefault(mode, []).append(result)
        log(f'  [{k + 1}/{len(todo)} {time.perf_counter() - t0:5.0f} s] {size} {path} {mode}: '
            f'{result["received"]}/{result.get("sent", expect)} received'
            + (f', {result["msg_per_s"]:.0f} msg/s' if mode == 'throughput' and 'msg_per_s' in result else '')
            + (f', p50 {result["p50_ms"]:.2f} ms' if mode == 'latency' and 'p50_ms' in result else '')
            + (' STALLED' if result['stalled'] else ''))
    images = {s: {p: {m: median_run(r, m) for m, r in by_mode.items()} for p, by_mode in by_p.items()}
              for s, by_p in runs.items()}
    for size, by_path in images.items():
        best = best_anchor(by_path)
        for path in ('graph', TRIAL_PATH):
            graph = by_path.get(path, {}).get('throughput', {}).get('msg_per_s')
            if best and graph:
                by_path[path]['vs_best_anchor'] = graph / best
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


if __name__ == '__main__':
    sys.exit(main())
