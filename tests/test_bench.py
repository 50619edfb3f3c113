"""scripts/bench.py runs: the quick suite writes every part's figures to its JSON and every plot as a valid PNG;
every transport path at every size moves images lossless; the real nodes' rendered-image -> pan/tilt command
latency is measured (a benchmark that cannot run fails the suite)."""
import json
import math
import os
import struct
import subprocess
import sys
import zlib

import pytest

from conftest import ROOT

BENCH = ROOT / 'scripts' / 'bench.py'
SIZES = ('320x240', '640x480')
PLOTS = ('transport.png', 'sim_node.png', 'recall.png', 'fit.png', 'mlp.png', 'scaling_recall.png',
         'scaling_fit.png', 'scaling_collection.png')


def run_bench(out, *argv, timeout):
    # the bench's processes talk on this session's ROS_DOMAIN_ID (set by conftest)
    proc = subprocess.run([sys.executable, str(BENCH), *argv, '--out', str(out)], env=dict(os.environ),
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
    transport = result['transport']
    images = transport['images']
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
    assert transport['rmw'] == 'rmw_fastrtps_cpp'
    assert 'reliable, keep all' in transport['throughput_qos'] and transport['stalled'] == []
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
