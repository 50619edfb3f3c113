"""A machine-stall probe: one process per CPU, pinned to it at SCHED_FIFO priority PRIORITY (above sim_node's
physics thread, 50), that sleeps SLEEP_S in a loop and prints each oversleep of STALL_S or more as
``<cpu> <start> <end>`` (time.monotonic(), the clock of the /joint_states monitor). STALL_S is small: the
host takes a CPU away mostly in pieces of a few ms (with both cores busy here, 4.9 s of 24 CPU-seconds went
to the host by /proc/stat's steal time, and oversleeps of 10 ms or more added up to 0.73 s of it).

No process of the graph can keep it from running: normal-priority work never preempts it, and a physics
thread that runs long or waits on a lock sits below it. What does stop it is the machine itself: the
hypervisor taking the virtual CPU away (steal time), or the kernel. The fault catalogue uses its stalls to
tell a /joint_states gap the graph made from one the machine made (CI once saw physics steps of 13-17 ms,
not 1, with sim_node's physics thread at SCHED_FIFO, and gaps of 54-118 ms in every attempt of 4 cases).

    python tests/stall_probe.py <cpu>      (prints READY <scheduler>; ends at EOF on stdin)
"""
import os
import sys
import threading
import time

PRIORITY = 60
SLEEP_S = 0.002
STALL_S = 0.001


def machine_stall(stalls, a, b):
    """Seconds of [a, b] during which the probe of some CPU stalled: the union of the stall intervals
    ``(cpu, start, end)`` clipped to [a, b]. The union, not one CPU's: while the host took half of the
    machine's CPU time, a physics thread at SCHED_FIFO was runnable all through each of 38 gaps of 50-314 ms,
    moving between the CPUs; the union of both CPUs' stalls left at most 45 ms of 36 of them (52 and 93 ms
    of the other two), one CPU's alone covered 0-144 ms."""
    spans = sorted((max(s, a), min(e, b)) for _, s, e in stalls if e > a and s < b)
    covered, end = 0.0, a
    for s, e in spans:
        if e > end:
            covered += e - max(s, end)
            end = e
    return covered


def steal_s():
    """{cpu: seconds the hypervisor ran something else while this CPU had work} since boot, from
    /proc/stat; {} where there is none."""
    try:
        with open('/proc/stat') as f:
            rows = [line.split() for line in f if line.startswith('cpu') and line[3].isdigit()]
    except OSError:
        return {}
    tick = os.sysconf('SC_CLK_TCK')
    return {int(r[0][3:]): int(r[8]) / tick for r in rows if len(r) > 8}


def main():
    cpu = int(sys.argv[1])
    os.sched_setaffinity(0, {cpu})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
        scheduler = 'fifo'
    except (PermissionError, OSError):
        scheduler = 'other'   # then in-machine load stalls it too: its stalls explain nothing
    done = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
    out = sys.stdout
    out.write(f'READY {scheduler}\n')
    out.flush()
    before = time.monotonic()
    while not done.is_set():
        time.sleep(SLEEP_S)
        now = time.monotonic()
        if now - before >= STALL_S + SLEEP_S:
            out.write(f'{cpu} {before + SLEEP_S:.6f} {now:.6f}\n')
            out.flush()
        before = now


if __name__ == '__main__':
    main()
