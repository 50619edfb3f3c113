"""scripts/bench_transport.py runs: every path at every size moves images lossless, and the real nodes'
rendered-image -> pan/tilt command latency is measured (a benchmark that cannot run fails the suite)."""
import json
import math
import os
import subprocess
import sys

from conftest import ROOT

BENCH = ROOT / 'scripts' / 'bench_transport.py'
SIZES = ('320x240', '640x480')


def run_bench(tmp_path, *argv, timeout):
    out = tmp_path / 'bench.json'
    # the bench's processes talk on this session's ROS_DOMAIN_ID (set by conftest)
    proc = subprocess.run([sys.executable, str(BENCH), *argv, '--json', str(out)], env=dict(os.environ),
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    assert proc.returncode == 0, f'bench_transport failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr[-3000:]}'
    return json.loads(out.read_text()), proc.stdout


def test_quick_bench_every_path_and_size(tmp_path):
    result, stdout = run_bench(tmp_path, '--quick', timeout=240)
    images = result['images']
    assert sorted(images) == sorted(SIZES)
    for size in SIZES:
        by_path = images[size]
        assert sorted(by_path) == sorted(['typed', 'raw', 'graph', 'graph@contract']), size
        for path in ('typed', 'raw', 'graph'):
            thr = by_path[path]['throughput']
            assert thr['sent'] > 0 and thr['received'] == thr['sent'] == thr['expected'], (size, path, thr)
            assert thr['lost'] == 0 and not thr['stalled'] and thr['image_ok'], (size, path, thr)
            assert thr['msg_per_s'] > 0 and thr['sender_cpu_s'] > 0 and thr['receiver_cpu_s'] > 0, (size, path)
            lat = by_path[path]['latency']
            assert lat['received'] == lat['sent'] > 0 and 0 < lat['p50_ms'] <= lat['p99_ms'], (size, path, lat)
        contract = by_path['graph@contract']
        assert 'throughput' not in contract
        assert contract['latency']['received'] > 0 and contract['latency']['p50_ms'] > 0, (size, contract)
        assert by_path['graph']['vs_best_anchor'] > 0
    assert result['meta']['rmw'] == 'rmw_fastrtps_cpp'
    assert 'reliable, keep all' in result['meta']['throughput_qos']
    for size in SIZES:   # the table has a row per path and size
        for path in ('typed', 'raw', 'graph', 'graph@contract'):
            assert any(line.split()[:2] == [size, path] for line in stdout.splitlines()), (size, path, stdout)


def test_command_latency_of_the_real_nodes(tmp_path):
    result, stdout = run_bench(tmp_path, '--command-only', '--command-s', '8', '--goal-period', '2',
                               timeout=300)
    command = result['command']
    assert command['commands'] > 0, command
    assert 0 <= command['sim_p50_ms'] <= command['sim_p99_ms'] < 1000, command
    assert command['negative'] == 0
    assert command['real_time_factor'] > 0 and math.isfinite(command['wall_equiv_p50_ms'])
    assert 'rendered stereo pair stamp -> /pan_tilt_controller/commands' in stdout
