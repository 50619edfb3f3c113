"""The machine-stall probe of the fault catalogue (tests/stall_probe.py)."""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from stall_probe import STALL_S, machine_stall

HERE = Path(__file__).resolve().parent


def test_machine_stall_is_the_time_some_cpu_was_gone_within_the_gap():
    stalls = [(0, 1.00, 1.03), (1, 1.02, 1.06), (0, 1.05, 1.07), (1, 2.0, 2.5)]
    # 1.00-1.07, overlaps counted once
    assert machine_stall(stalls, 0.9, 1.2) == pytest.approx(0.07)
    # clipped to the gap
    assert machine_stall(stalls, 1.04, 1.055) == pytest.approx(0.015)
    assert machine_stall(stalls, 2.4, 3.0) == pytest.approx(0.1)
    assert machine_stall(stalls, 1.5, 1.9) == 0.0
    assert machine_stall([], 0.0, 1.0) == 0.0


def test_the_probe_reports_a_stall_when_its_process_is_stopped():
    p = subprocess.Popen([sys.executable, str(HERE / 'stall_probe.py'), str(min(os.sched_getaffinity(0)))],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().split()[0] == 'READY'
        lines = []
        threading.Thread(target=lambda: lines.extend(p.stdout), daemon=True).start()
        time.sleep(0.3)
        t0 = time.monotonic()
        p.send_signal(signal.SIGSTOP)
        time.sleep(0.2)
        p.send_signal(signal.SIGCONT)
        t1 = time.monotonic()
        time.sleep(0.3)
    finally:
        p.stdin.close()
        p.wait(10)
    stalls = [(int(c), float(s), float(e)) for c, s, e in (line.split() for line in lines)]
    stall = machine_stall(stalls, t0, t1)
    assert stall >= 0.2 - 2 * STALL_S, stalls
