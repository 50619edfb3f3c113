"""One benchmark suite: every figure is a ratio against an anchor measured side by side in the same run.

    eyehand_bench [--out runs/bench-<timestamp>] [--quick] [--only PART ...]

(``.venv/bin/eyehand_bench``; ``scripts/bench.py`` and ``python -m eyehand_bench`` run the same.)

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
  measured); one 320x240 image with the EGL renderer plugin against
  TinyRenderer, on a 30-object scene and the empty grasp scene, interleaved
  (also ``python -m eyehand_bench.render``). The node's CPU time is that of
  its process tree.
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
import datetime
import os
import sys
import time

import rclpy
from threadpoolctl import threadpool_info, threadpool_limits

from eyehand_common.io import save_json

from .command import run_command
from .learners import Grasp, run_fit, run_mlp, run_recall, run_scaling
from .plots import plots
from .ratios import ratio_table, ratios
from .render import measure_render, table as render_table
from .sim import run_sim
from .timing import log
from .transport import SIZES, TRIAL_PATH, run_transport

PARTS = ('transport', 'command', 'sim', 'recall', 'fit', 'mlp', 'scaling')
GRASP_PARTS = {'recall', 'fit', 'scaling'}   # the parts that share one fitted eye-arm model
QUICK = dict(count=300, latency_s=1.0, repeat=1, stall_s=5.0, command_s=8.0, goal_period=2.0, renders=4, steps=480,
             node_s=1.5, warm_s=0.5, project=20000, placements=3, render_images=6, test_patterns=20, single=200,
             batched=5, matmul_repeats=3, fit_patterns=1000, ng_steps=2, em_iter=5, epochs=200, movements=40000,
             mlp_train=1000, mlp_test=300,
             units=[40, 80, 160], patterns=[500, 1000, 2000], movement_counts=[5000, 10000, 20000])


def build_parser():
    parser = argparse.ArgumentParser(prog='eyehand_bench', description=__doc__.split('\n\n')[0],
                                     epilog=__doc__.split('\n\n', 1)[1],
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
    g.add_argument('--render-images', type=int, default=40, help='images per renderer (EGL, TinyRenderer) and scene '
                   '(30 objects, the empty grasp scene)')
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
    return parser


def parse_args(argv=None):
    """The options, with --quick's values for every option not given, checked."""
    parser = build_parser()
    args = parser.parse_args(argv)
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
    return args


def ros_environment():
    """The environment of the bench's ROS processes (and of this one): a domain of its own unless one is set, and
    discovery on this host."""
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    return env


def run_part(part, args, env, grasp):
    if part == 'transport':
        return run_transport(args, env)
    if part == 'command':
        return run_command(args, env)
    if part == 'sim':
        out = run_sim(args)
        out['render'] = measure_render(args.render_images, tuple(out['size']), args.seed, log=log)
        print(render_table(out['render']))
        return out
    if part == 'recall':
        return run_recall(args, grasp)
    if part == 'fit':
        return run_fit(args, grasp)
    if part == 'mlp':
        return run_mlp(args)
    return run_scaling(args, grasp)


def main(argv=None):
    args = parse_args(argv)
    parts = args.only or [p for p in PARTS if not (args.quick and p == 'command')]
    folder = args.out or os.path.join('runs', 'bench-' + datetime.datetime.now().strftime('%Y%m%d-%H%M%S'))
    os.makedirs(folder, exist_ok=True)
    env = ros_environment()
    if args.blas_threads:
        threadpool_limits(args.blas_threads)
    results = {}
    meta = {'argv': sys.argv[1:] if argv is None else list(argv), 'quick': args.quick, 'parts': parts,
            'machine': os.uname().nodename, 'cpu_count': os.cpu_count(), 'python': sys.version.split()[0],
            'rmw': rclpy.get_rmw_implementation_identifier(), 'ros_domain_id': env['ROS_DOMAIN_ID'],
            'started': datetime.datetime.now().isoformat(timespec='seconds'), 'load_before': os.getloadavg(),
            'part_seconds': {}, 'timing': 'time.perf_counter wall time; p50/p99 of repeated calls',
            'blas': [{k: i.get(k) for k in ('internal_api', 'num_threads', 'version')} for i in threadpool_info()]}
    grasp = Grasp(args) if GRASP_PARTS & set(parts) else None
    t_all = time.perf_counter()
    for part in parts:
        log(f'[{time.perf_counter() - t_all:6.0f} s] {part}')
        t0 = time.perf_counter()
        results[part] = run_part(part, args, env, grasp)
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
    print(ratio_table(results['ratios']))
    print(f'wrote {path} and {", ".join(results["plots"])} in {folder}')
    stalled = results.get('transport', {}).get('stalled')
    if stalled:
        print(f'bench: transport stalled: {", ".join(stalled)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
