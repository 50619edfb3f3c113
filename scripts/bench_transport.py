#!/usr/bin/env python3
"""Transport speed between two processes: the dds adapter beside raw Cyclone DDS and a TCP socket.

For each image size (rgb8) and each transport, a receiver and a sender run as
two OS processes on loopback:

Each measurement runs ``--repeat`` times (transports interleaved) and the
median run is reported; the JSON output keeps every run.

- throughput: the sender streams ``--count`` images, reliable, never more than
  ``--window`` unacknowledged (the receiver acks each image on a back channel),
  so a reliable transport must be lossless; messages/s and MB/s at the receiver.
- latency: the sender publishes at ``--rate-hz`` for ``--latency-s`` seconds
  with its wall-clock send time in the header; p50/p99 of arrival - send, after
  ``--warmup`` images that are not counted.

Transports: ``port`` (two eyehand nodes: to_image_msg + rosbags CDR + our DDS
writer, callback with from_image_msg), ``raw`` (cyclonedds-python's own C calls
for CDR bytes, ``ddspy_write`` of pre-serialised bytes and ``ddspy_take``, no
message objects), ``tcp`` (one TCP connection carrying the same bytes;
TCP's own flow control keeps it lossless, so it streams without the ack window).
The CPU column is each process's CPU time per image during the throughput run.

    .venv/bin/python scripts/bench_transport.py --out results/bench_transport.json
"""
import argparse
import json
import os
import resource
import socket
import struct
import subprocess
import sys
import time

import numpy as np

from eyehand_common.io import save_json

SIZES = {'320x240': (240, 320), '640x480': (480, 640)}
TRANSPORTS = ('port', 'raw', 'tcp')
IMAGE = 'sensor_msgs/msg/Image'
ACK = 'std_msgs/msg/UInt64'
STAMP_OFFSET = 4  # header.stamp.sec right after the CDR encapsulation
CPU_START = [0.0]  # CPU time when the measured part of a child began


def payload(size, seed):
    h, w = SIZES[size]
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def image_cdr(image):
    """Pre-serialised sensor_msgs/Image bytes (what the raw and tcp runs carry)."""
    from eyehand_common import messages

    h, w = image.shape[:2]
    msg = messages.new_message(IMAGE, height=h, width=w, encoding='rgb8', step=w * 3, data=image.reshape(-1))
    return bytearray(messages.serialize(msg))


def stamp_into(buf):
    sec, nsec = divmod(time.time_ns(), 1_000_000_000)
    struct.pack_into('<iI', buf, STAMP_OFFSET, sec, nsec)


def stamp_from(buf):
    sec, nsec = struct.unpack_from('<iI', buf, STAMP_OFFSET)
    return sec + nsec * 1e-9


def summary(received, first, last, latencies, nbytes):
    out = {'received': received}
    if received > 1 and last > first:
        out['msg_per_s'] = (received - 1) / (last - first)
        out['mb_per_s'] = out['msg_per_s'] * nbytes / 1e6
    if latencies:
        lat = np.asarray(latencies) * 1e3
        out.update(p50_ms=float(np.percentile(lat, 50)), p90_ms=float(np.percentile(lat, 90)),
                   p99_ms=float(np.percentile(lat, 99)), max_ms=float(lat.max()), samples=len(lat),
                   over_10ms=int((lat > 10).sum()), worst_at=[int(i) for i in np.argsort(lat)[-5:]])
    return out


# --- receivers --------------------------------------------------------------------------------------

def receive_port(args, expected):
    from eyehand_common.images import from_image_msg
    from eyehand_common.transport import COMMAND, create_node

    node = create_node('bench_receiver')
    ack = node.create_publisher(ACK, '/bench/ack', COMMAND)
    state = {'n': 0, 'first': None, 'last': None, 'lat': [], 'ok': True}

    def on_image(msg):
        now = time.time()
        image = from_image_msg(msg)
        state['ok'] &= image.shape == expected
        if args.mode == 'latency':
            state['lat'].append(now - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))
        state['n'] += 1
        state['first'] = state['first'] or now
        state['last'] = now
        if args.mode == 'throughput':
            ack.publish(node.new_message(ACK, data=state['n']))

    node.create_subscription(IMAGE, '/bench/image', on_image, COMMAND)
    print('ready', flush=True)
    CPU_START[0] = cpu_seconds()
    end = time.monotonic() + args.timeout
    while state['n'] < args.expect and time.monotonic() < end:
        node.spin_once(0.05)
    node.destroy()
    nbytes = int(np.prod(expected))
    return summary(state['n'], state['first'], state['last'], state['lat'][args.warmup:], nbytes) | {
        'shape_ok': bool(state['ok'])}


def receive_raw(args, expected):
    from eyehand_common import messages
    from eyehand_common.transport import COMMAND, _cyclone

    reader = _cyclone.RawReader('/bench/image', IMAGE, COMMAND)
    ack = _cyclone.RawWriter('/bench/ack', ACK, COMMAND)
    waitset = _cyclone.new_waitset()
    waitset.attach(reader.condition)
    n, first, last, lat = 0, None, None, []
    size = int(np.prod(expected))  # no deserialisation: the payload must at least hold the pixels
    ok = True
    print('ready', flush=True)
    CPU_START[0] = cpu_seconds()
    end = time.monotonic() + args.timeout
    while n < args.expect and time.monotonic() < end:
        waitset.wait(50_000_000)
        for data, info in _cyclone.ddspy_take(reader.reader._ref, _cyclone.ANY_STATE, 64):
            if not info.valid_data:
                continue
            now = time.time()
            ok &= len(data) >= size
            if args.mode == 'latency':
                lat.append(now - stamp_from(data))
            n += 1
            first = first or now
            last = now
            if args.mode == 'throughput':
                ack.write(messages.serialize(messages.new_message(ACK, data=n)))
    reader.close()
    ack.close()
    return summary(n, first, last, lat[args.warmup:], int(np.prod(expected))) | {'shape_ok': bool(ok)}


def _recv_exact(conn, n):
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = conn.recv_into(view[got:], n - got)
        if k == 0:
            raise EOFError
        got += k
    return buf


def receive_tcp(args, expected):
    server = socket.create_server(('127.0.0.1', 0))
    print('ready', server.getsockname()[1], flush=True)
    CPU_START[0] = cpu_seconds()
    server.settimeout(args.timeout)
    conn, _ = server.accept()
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    conn.settimeout(args.timeout)
    n, first, last, lat = 0, None, None, []
    try:
        while n < args.expect:
            (length,) = struct.unpack('<I', _recv_exact(conn, 4))
            data = _recv_exact(conn, length)
            now = time.time()
            if args.mode == 'latency':
                lat.append(now - stamp_from(data))
            n += 1
            first = first or now
            last = now
    except (EOFError, socket.timeout, OSError):
        pass
    conn.close()
    return summary(n, first, last, lat[args.warmup:], int(np.prod(expected))) | {'shape_ok': True}


# --- senders ----------------------------------------------------------------------------------------

def paced(args):
    """Send times for the latency run (None: as fast as the window allows)."""
    if args.mode == 'throughput':
        return None
    return [i / args.rate_hz for i in range(args.expect)]


def wait_matched(count, timeout_s=20.0):
    end = time.monotonic() + timeout_s
    while count() == 0:
        if time.monotonic() > end:
            raise SystemExit('bench: no receiver matched')
        time.sleep(0.01)


def send_port(args, image):
    from eyehand_common.images import to_image_msg
    from eyehand_common.transport import COMMAND, create_node

    node = create_node('bench_sender')
    acked = [0]
    acks = node.create_subscription(ACK, '/bench/ack', lambda m: acked.__setitem__(0, m.data), COMMAND)
    pub = node.create_publisher(IMAGE, '/bench/image', COMMAND)
    wait_matched(pub.get_subscription_count)
    wait_matched(acks.get_publisher_count)
    time.sleep(0.5)  # let discovery of the rest of the graph settle
    schedule = paced(args)
    CPU_START[0] = cpu_seconds()
    start = time.monotonic()
    for i in range(args.expect):
        if schedule is None:
            while i - acked[0] >= args.window:
                node.spin_once(0.01)
            node.spin_once(0.0)
        else:
            time.sleep(max(0.0, start + schedule[i] - time.monotonic()))
        pub.publish(to_image_msg(node, image, stamp=time.time(), frame_id='bench'))
    time.sleep(0.5)
    node.destroy()


def send_raw(args, image):
    from eyehand_common import messages
    from eyehand_common.transport import COMMAND, _cyclone

    buf = image_cdr(image)
    writer = _cyclone.RawWriter('/bench/image', IMAGE, COMMAND)
    acks = _cyclone.RawReader('/bench/ack', ACK, COMMAND)
    waitset = _cyclone.new_waitset()
    waitset.attach(acks.condition)
    wait_matched(writer.matched_count)
    wait_matched(acks.matched_count)
    time.sleep(0.5)
    acked = 0
    schedule = paced(args)
    CPU_START[0] = cpu_seconds()
    start = time.monotonic()
    for i in range(args.expect):
        if schedule is None:
            while True:
                for data, _ in acks.take():
                    acked = messages.deserialize(data, ACK).data
                if i - acked < args.window:
                    break
                waitset.wait(10_000_000)
        else:
            time.sleep(max(0.0, start + schedule[i] - time.monotonic()))
        stamp_into(buf)
        writer.write(buf)
    time.sleep(0.5)
    writer.close()
    acks.close()


def send_tcp(args, image, port):
    buf = image_cdr(image)
    conn = socket.create_connection(('127.0.0.1', port), timeout=args.timeout)
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    prefix = struct.pack('<I', len(buf))
    schedule = paced(args)
    CPU_START[0] = cpu_seconds()
    start = time.monotonic()
    for i in range(args.expect):
        if schedule is not None:
            time.sleep(max(0.0, start + schedule[i] - time.monotonic()))
        stamp_into(buf)
        conn.sendall(prefix + buf)
    conn.close()


# --- orchestration ----------------------------------------------------------------------------------

def cpu_seconds():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def child(args):
    expected = SIZES[args.size] + (3,)
    if args.child == 'receiver':
        result = {'port': receive_port, 'raw': receive_raw, 'tcp': receive_tcp}[args.transport](args, expected)
        result['receiver_cpu_s'] = cpu_seconds() - CPU_START[0]
        print(json.dumps(result), flush=True)
    else:
        image = payload(args.size, args.seed)
        if args.transport == 'port':
            send_port(args, image)
        elif args.transport == 'raw':
            send_raw(args, image)
        else:
            send_tcp(args, image, args.tcp_port)
        print(json.dumps({'sender_cpu_s': cpu_seconds() - CPU_START[0]}), flush=True)


def run_pair(args, transport, size, mode, expect, env):
    common = [sys.executable, os.path.abspath(__file__), '--transport', transport, '--size', size,
              '--mode', mode, '--expect', str(expect), '--seed', str(args.seed), '--window', str(args.window),
              '--rate-hz', str(args.rate_hz), '--timeout', str(args.timeout), '--warmup', str(args.warmup)]
    procs = []
    try:
        receiver = subprocess.Popen(common + ['--child', 'receiver'], env=env, stdout=subprocess.PIPE, text=True)
        procs.append(receiver)
        ready = receiver.stdout.readline().split()
        if not ready or ready[0] != 'ready':
            raise RuntimeError(f'{transport} receiver did not start')
        extra = ['--tcp-port', ready[1]] if transport == 'tcp' else []
        sender = subprocess.Popen(common + ['--child', 'sender'] + extra, env=env, stdout=subprocess.PIPE, text=True)
        procs.append(sender)
        out, _ = receiver.communicate(timeout=args.timeout + 30)
        sender_out, _ = sender.communicate(timeout=30)
        result = json.loads(out.strip().splitlines()[-1])
        result.update(json.loads(sender_out.strip().splitlines()[-1]))
        result['sent'] = expect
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
    chosen['all_runs'] = [{k: r.get(k) for k in ('msg_per_s', 'p50_ms', 'p99_ms', 'received', 'sent')} for r in runs]
    return chosen


def lost(run):
    """Images lost over every repeat of a measurement."""
    return sum(r['sent'] - r['received'] for r in run.get('all_runs', [run]))


def cpu_per_message(run):
    """CPU per image of each process in a throughput run (set-up excluded)."""
    send = run['sender_cpu_s'] / run['sent'] * 1e3
    recv = run['receiver_cpu_s'] / run['sent'] * 1e3
    return f'{send:.2f} + {recv:.2f}'


def table(results, sizes):
    lines = [f'{"size":8} {"transport":10} {"msg/s":>9} {"MB/s":>8} {"lost":>5} {"p50 ms":>8} {"p99 ms":>8} '
             f'{"vs raw":>7} {"cpu ms/msg (send+recv)":>23}']
    for size in sizes:
        raw = results[size]['raw']['throughput'].get('msg_per_s')
        for transport in TRANSPORTS:
            thr = results[size][transport]['throughput']
            lat = results[size][transport]['latency']
            rate = thr.get('msg_per_s', float('nan'))
            ratio = rate / raw if raw else float('nan')
            lines.append(f'{size:8} {transport:10} {rate:9.0f} {thr.get("mb_per_s", float("nan")):8.1f} '
                         f'{lost(thr):5d} {lat.get("p50_ms", float("nan")):8.2f} '
                         f'{lat.get("p99_ms", float("nan")):8.2f} {ratio:7.2f} '
                         f'{cpu_per_message(thr):>23}')
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', nargs='+', default=list(SIZES), choices=list(SIZES))
    parser.add_argument('--transports', nargs='+', default=list(TRANSPORTS), choices=TRANSPORTS)
    parser.add_argument('--count', type=int, default=3000, help='images per throughput run at 320x240 '
                        '(scaled down by pixel count for larger sizes)')
    parser.add_argument('--window', type=int, default=8, help='unacknowledged images allowed (< history depth 10)')
    parser.add_argument('--rate-hz', type=float, default=30.0)
    parser.add_argument('--latency-s', type=float, default=10.0)
    parser.add_argument('--warmup', type=int, default=0, help='latency run: images sent first and not counted')
    parser.add_argument('--repeat', type=int, default=3, help='runs of each measurement; the median is reported')
    parser.add_argument('--timeout', type=float, default=60.0)
    parser.add_argument('--seed', type=int, default=0, help='seed of the image content')
    parser.add_argument('--out', help='write the results as JSON here (atomically)')
    # child process arguments
    parser.add_argument('--child', choices=('sender', 'receiver'), help=argparse.SUPPRESS)
    parser.add_argument('--transport', choices=TRANSPORTS, help=argparse.SUPPRESS)
    parser.add_argument('--size', choices=list(SIZES), help=argparse.SUPPRESS)
    parser.add_argument('--mode', choices=('throughput', 'latency'), help=argparse.SUPPRESS)
    parser.add_argument('--expect', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--tcp-port', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(args)

    from tqdm import tqdm

    env = dict(os.environ, EYEHAND_TRANSPORT='dds')
    env.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 200))
    base_pixels = 320 * 240
    # transports interleaved within each repeat, so that a burst of load elsewhere hits all of them
    jobs = [(r, s, m, t) for r in range(args.repeat) for s in args.sizes for m in ('throughput', 'latency')
            for t in args.transports]
    runs = {s: {t: {'throughput': [], 'latency': []} for t in args.transports} for s in args.sizes}
    for _, size, mode, transport in tqdm(jobs, desc='bench_transport', unit='run'):
        h, w = SIZES[size]
        if mode == 'throughput':
            expect = max(100, args.count * base_pixels // (h * w))
        else:
            expect = max(10, int(args.latency_s * args.rate_hz)) + args.warmup
        runs[size][transport][mode].append(run_pair(args, transport, size, mode, expect, env))
    results = {s: {t: {m: median_run(r, m) for m, r in by_mode.items()} for t, by_mode in by_t.items()}
               for s, by_t in runs.items()}
    meta = {'cpu_count': os.cpu_count(), 'python': sys.version.split()[0], 'argv': sys.argv[1:],
            'machine': os.uname().nodename, 'load_average_after': os.getloadavg()}
    try:
        from eyehand_common.transport._cyclone import cyclonedds_version
        meta['cyclonedds'] = cyclonedds_version()
    except ImportError:
        pass
    if set(args.transports) == set(TRANSPORTS):
        print(table(results, args.sizes))
        print(f'median of {args.repeat} runs each; load average after: '
              f'{" ".join(f"{x:.1f}" for x in os.getloadavg())} on {os.cpu_count()} CPUs')
    else:
        print(json.dumps(results, indent=2))
    if args.out:
        save_json(args.out, {'meta': meta, 'results': results})


if __name__ == '__main__':
    main()
