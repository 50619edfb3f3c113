"""One way of timing for every part: ``time.perf_counter`` wall time around the measured call, user+system
CPU time beside it where a process's share matters, p50 and p99 of a repeated measurement."""
import os
import resource
import shutil
import sys
import time

import numpy as np


def log(text):
    """Progress on stderr: stdout is the parts' tables (and the transport children's JSON)."""
    print(text, file=sys.stderr, flush=True)


def cpu_seconds():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def page_faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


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


def console_script(name):
    """The path of one of the project's console scripts (sim_node, foveation_node), next to this Python first."""
    path = os.path.join(os.path.dirname(sys.executable), name)
    if not os.path.exists(path):
        path = shutil.which(name)
    if not path:
        raise SystemExit(f'bench: console script {name} not found next to {sys.executable}')
    return path
