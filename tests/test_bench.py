"""eyehand_bench: its parts imported directly (the transport pair as `python -m eyehand_bench.transport` processes,
the numeric helpers, the command line that scripts/bench.py had), and the console script's runs: the quick suite
writes every part's figures to its JSON and every plot as a valid PNG; every transport path at every size moves
images lossless; the real nodes' rendered-image -> pan/tilt command latency is measured (a benchmark that cannot
run fails the suite)."""
import json
import math
import os
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest

from conftest import ROOT, VENV_BIN
from eyehand_bench import cli, learners, ratios, timing, transport

BENCH = VENV_BIN / 'eyehand_bench'
SIZES = ('320x240', '640x480')
PLOTS = ('transport.png', 'sim_node.png', 'recall.png', 'fit.png', 'mlp.png', 'scaling_recall.png',
         'scaling_fit.png', 'scaling_collection.png')
# scripts/bench.py's command line before it became this package: an interface, every name kept
OPTIONS = ('--out', '--only', '--quick', '--seed', '--sizes', '--count', '--window', '--rate-hz', '--latency-s',
           '--repeat', '--stall-s', '--startup-s', '--graph-env', '--command-s', '--command-startup-s',
           '--goal-period', '--goals', '--foveation-model', '--sim-param', '--renders', '--steps', '--node-s',
           '--warm-s', '--project', '--placements', '--fit-patterns', '--test-patterns', '--single', '--batched',
           '--batch', '--matmul-repeats', '--ng-steps', '--em-iter', '--min-variance', '--epochs', '--movements',
           '--mlp-train', '--mlp-test', '--scaling-em-iter', '--blas-threads', '--units', '--patterns',
           '--movement-counts')


def run_bench(out, *argv, timeout):
    # the bench's processes talk on this session's ROS_DOMAIN_ID (set by conftest)
    proc = subprocess.run([str(BENCH), *argv, '--out', str(out)], env=dict(os.environ),
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    assert proc.returncode == 0, f'bench failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}'
    return json.loads((out / 'bench.json').read_text()), proc.stdout


def png_size(path):
    """(width, height) of a PNG whose every chunk's CRC checks and that ends with IEND; AssertionError if not."""
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', f'{path.name}: not a PNG signature'
    pos, chunks, idat = 8, [], b''
    while pos < len(data):
        length, kind = struct.unpack_from('>I4s', data, pos)
        body = data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack_from('>I', data, pos + 8 + length)
        assert zlib.crc32(kind + body) == crc, f'{path.name}: bad CRC in {kind}'
        chunks.append(kind)
        if kind == b'IDAT':
            idat += body
        pos += 12 + length
    assert chunks[0] == b'IHDR' and chunks[-1] == b'IEND' and b'IDAT' in chunks, (path.name, chunks)
    width, height = struct.unpack_from('>II', data, 16)
    assert len(zlib.decompress(idat)) > height, f'{path.name}: image data does not decompress'
    return width, height


# --- the parts, imported ----------------------------------------------------------------------------

def test_command_line_keeps_every_option_of_scripts_bench_py():
    names = {o for a in cli.build_parser()._actions for o in a.option_strings}
    missing = [o for o in OPTIONS if o not in names]
    assert not missing, f'eyehand_bench lost options of scripts/bench.py: {missing}'
    assert '--child' not in names   # the transport children are `python -m eyehand_bench.transport` now
    quick = cli.parse_args(['--quick', '--units', '40', '80'])
    assert quick.units == [40, 80] and quick.count == cli.QUICK['count'] and quick.repeat == 1
    with pytest.raises(SystemExit):
        cli.parse_args(['--graph-env', 'NO_EQUALS_SIGN'])


@pytest.mark.parametrize('command', [[str(BENCH)], [sys.executable, str(ROOT / 'scripts' / 'bench.py')],
                                     [sys.executable, '-m', 'eyehand_bench']], ids=['console', 'shim', 'module'])
def test_help_of_each_way_in(command):
    proc = subprocess.run(command + ['--help'], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert all(o in proc.stdout for o in OPTIONS), proc.stdout


def test_transport_child_takes_every_value_from_its_parent():
    args = cli.parse_args(['--quick'])
    argv = transport.child_command(args, 'sender', 'raw', '320x240', 'throughput', 123)
    assert argv[:4] == [sys.executable, '-m', 'eyehand_bench.transport', 'sender']
    child = transport.child_parser().parse_args(argv[3:])
    assert (child.role, child.path, child.size, child.mode, child.expect) == ('sender', 'raw', '320x240',
                                                                              'throughput', 123)
    assert (child.window, child.rate_hz, child.stall_s, child.startup_s) == (args.window, args.rate_hz, args.stall_s,
                                                                             args.startup_s)
    with pytest.raises(SystemExit):   # no defaults of its own: a value left out is an error
        transport.child_parser().parse_args(['sender', '--path', 'raw', '--size', '320x240'])


@pytest.mark.processes
@pytest.mark.parametrize('path', ['raw', 'graph'])
def test_transport_pair_of_python_m_processes_is_lossless(path):
    args = cli.parse_args(['--quick'])
    result = transport.run_pair(args, path, '320x240', 'throughput', 100, dict(os.environ))
    assert result['received'] == result['sent'] == 100 and result['lost'] == 0, result
    assert result['image_ok'] and not result['stalled'] and result['msg_per_s'] > 0, result


def test_transport_summary_median_and_table():
    s = transport.summary(3, 10.0, 11.0, [0.001, 0.002, 0.003], 1000)
    assert s['msg_per_s'] == pytest.approx(2.0) and s['mb_per_s'] == pytest.approx(0.002)
    assert s['p50_ms'] == pytest.approx(2.0) and s['max_ms'] == pytest.approx(3.0) and s['samples'] == 3
    assert transport.summary(1, 10.0, 10.0, [], 1000) == {'received': 1}
    runs = [{'msg_per_s': r, 'lost': lost, 'stalled': False} for r, lost in ((5.0, 0), (1.0, 2), (3.0, 1))]
    chosen = transport.median_run(runs, 'throughput')
    assert chosen['msg_per_s'] == 3.0 and chosen['lost_all_runs'] == 3 and not chosen['stalled_any_run']
    thr = dict(msg_per_s=100.0, mb_per_s=23.0, sent=10, sender_cpu_s=0.01, receiver_cpu_s=0.02, lost_all_runs=0,
               stalled_any_run=False)
    images = {'320x240': {'typed': {'throughput': dict(thr, msg_per_s=200.0), 'latency': {'p50_ms': 1.0}},
                          'graph': {'throughput': thr, 'latency': {'p50_ms': 2.0, 'p99_ms': 3.0}}}}
    lines = transport.table({'images': images}, ['320x240', '640x480']).splitlines()
    assert len(lines) == 3 and lines[2].split()[:3] == ['320x240', 'graph', '100'] and '0.50' in lines[2].split()


def test_timing_and_scaling_helpers():
    b, a = timing.loglog_exponent([1, 10, 100], [3, 300, 30000])
    assert b == pytest.approx(2.0) and a == pytest.approx(3.0)
    t = timing.timings(lambda: None, 5)
    assert t['calls'] == 5 and 0 <= t['min_s'] <= t['p50_s'] <= t['p99_s']
    assert timing.tree_cpu_s(os.getpid()) > 0
    data = np.arange(40, dtype=float).reshape(20, 2)
    few = learners.jittered(data, 10, seed=0)
    assert len(few) == 10 and len({tuple(r) for r in few}) == 10 and set(map(tuple, few)) <= set(map(tuple, data))
    many = learners.jittered(data, 50, seed=0)
    assert many.shape == (50, 2) and np.array_equal(many[:20], data)   # every pattern once, exactly
    assert not np.isin(many[20:], data).all()                            # the copies are jittered
    assert learners.recall_flops(160, 12, 48) > 2 * 12 * 12 * 160


def test_ratio_rows_name_their_figures():
    rows = ratios.ratios({'fit': {'time_ratio': 0.5, 'test_loglik_difference': -3.0}})
    assert rows == [('NG + MPPCA fit / sklearn GaussianMixture (time)', 0.5),
                    ('NG + MPPCA - GaussianMixture, held-out loglik per pattern', -3.0)]
    table = ratios.ratio_table([{'figure': name, 'value': value} for name, value in rows])
    assert table.splitlines()[0].split()[-1] == '0.500'


def test_transport_child_does_not_load_the_learners_or_the_simulator():
    code = 'import sys, eyehand_bench.transport; print(sorted({"sklearn", "pybullet", "matplotlib"} & set(sys.modules)))'
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120, check=True)
    assert proc.stdout.strip().splitlines()[-1] == '[]', proc.stdout


# --- the console script's runs ------------------------------------------------------------------------

@pytest.fixture(scope='module')
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp('bench')
    result, stdout = run_bench(out, '--quick', timeout=300)
    return out, result, stdout


def test_quick_suite_writes_every_figure_and_plot(quick):
    out, result, stdout = quick
    assert set(result) == {'transport', 'sim', 'recall', 'fit', 'mlp', 'scaling', 'meta', 'ratios', 'plots'}
    assert sorted(result['plots']) == sorted(PLOTS)
    for name in PLOTS:
        width, height = png_size(out / name)
        assert width >= 400 and height >= 300, (name, width, height)
    # each ratio is a finite number and printed in the table at the end
    table = stdout[stdout.index('ratios against their anchors'):]
    assert len(result['ratios']) >= 20
    for row in result['ratios']:
        assert math.isfinite(row['value']), row
        assert row['figure'] in table, row
    meta = result['meta']
    assert meta['quick'] and meta['rmw'] == 'rmw_fastrtps_cpp' and meta['parts'] == list(meta['part_seconds'])

    sim = result['sim']
    for run in ('node_flat_out', 'node_defaults'):
        assert sim[run]['pairs'] > 0 and sim[run]['left_only'] <= 2 and sim[run]['right_only'] <= 2, sim[run]
        assert 0 < sim[run]['real_time_factor'] < 2 and sim[run]['cpu_ms_per_pair'] > 0, sim[run]
    assert sim['raw_before']['pairs_per_s'] > 0 and sim['physics_raw']['steps_per_s'] > 0
    assert 0 < sim['node_over_raw_wall'] and 0 < sim['defaults_real_time_factor'] < 2
    assert sim['physics_node']['pairs'] == 0 and sim['physics_node']['steps_per_s'] > 0
    assert sim['ik_branches']['placements'] == 3 and sim['project']['movements_per_s'] > 0

    recall = result['recall']
    assert (recall['units'], recall['dims'], recall['inputs'], recall['outputs']) == (160, 60, 12, 48)
    for name in ('rnn_single', 'rnn_batched', 'model_single', 'model_batched'):
        assert 0 < recall[name]['per_query_p50_us'] <= recall[name]['per_query_p99_us'], (name, recall[name])
        assert recall[name]['over_flop_bound'] > 0
    assert recall['rnn_batched']['per_query_p50_us'] < recall['rnn_single']['per_query_p50_us']

    fit = result['fit']
    assert fit['components'] == 160 and fit['ours']['seconds'] > 0 and fit['gmm']['seconds'] > 0
    assert all(math.isfinite(fit[k]['test_loglik']) for k in ('ours', 'gmm'))

    mlp = result['mlp']
    assert mlp['rprop']['epochs'] == 200 and mlp['train_samples'] == 1000 and mlp['test_samples'] == 300
    for name in ('rprop', 'sklearn_lbfgs', 'sklearn_adam'):
        assert 0 < mlp[name]['test_error'] < 1, (name, mlp[name])  # better than predicting the mean (0.5)

    scaling = result['scaling']
    assert [r['units'] for r in scaling['recall_units']] == [40, 80, 160]
    assert [r['patterns'] for r in scaling['fit_patterns']] == [500, 1000, 2000]
    assert scaling['fit_patterns'][-1]['resampled'] and not scaling['fit_patterns'][0]['resampled']
    # collecting is linear in the movements; a fitted exponent far from it means the fit or the timing is wrong
    assert 0.5 < scaling['exponents']['collection_vs_movements']['exponent'] < 1.5, scaling['exponents']


def test_quick_transport_every_path_and_size(quick):
    _, result, stdout = quick
    transport_result = result['transport']
    images = transport_result['images']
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
    assert transport_result['rmw'] == 'rmw_fastrtps_cpp'
    assert 'reliable, keep all' in transport_result['throughput_qos'] and transport_result['stalled'] == []
    for size in SIZES:   # the table has a row per path and size
        for path in ('typed', 'raw', 'graph', 'graph@contract'):
            assert any(line.split()[:2] == [size, path] for line in stdout.splitlines()), (size, path, stdout)


def test_command_latency_of_the_real_nodes(tmp_path):
    result, stdout = run_bench(tmp_path, '--quick', '--only', 'command', timeout=300)
    assert set(result) == {'command', 'meta', 'ratios', 'plots'} and result['plots'] == []
    command = result['command']
    assert command['commands'] > 0, command
    assert 0 <= command['sim_p50_ms'] <= command['sim_p99_ms'] < 1000, command
    assert command['negative'] == 0
    assert command['real_time_factor'] > 0 and math.isfinite(command['wall_equiv_p50_ms'])
    assert 'rendered stereo pair stamp -> /pan_tilt_controller/commands' in stdout
