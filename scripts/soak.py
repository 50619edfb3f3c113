"""Soak run: the whole graph for N combined trials, watching every node's memory and open files.

Starts sim_node, foveation_node and grasp_node (eyehand_experiments.combined.GraphProcesses; sim_node with
``physics_rate_hz`` above real time where the machine allows: the simulator drops what it cannot step
and says so in its log) and drives N trials with eval_combined's TrialDriver in this process. Every
``--sample-every`` trials it reads each node's resident memory (VmRSS in /proc/<pid>/status) and its open
file descriptors (/proc/<pid>/fd), those of their child processes (sim_node's render process) and the
driver's own (after malloc_trim; untrimmed too). After ``--warmup`` trials it fits a line to
each and prints one line per node: the slope in MB and descriptors per 100 trials, pass when the memory
slope is at most ``--threshold-mb`` (1 MB per 100 trials) and the descriptors do not grow
(``--threshold-fds``). ``--json`` writes every sample, the fits and the trial outcomes (atomically,
after every sample). Exit code 0 when every node passes, 1 otherwise (also when a node died), 2 on a
usage error.

    .venv/bin/python scripts/soak.py --trials 300 --json runs/soak.json
"""
import argparse
import datetime
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def proc_sample(pid):
    """(RSS MB, open file descriptors) of process ``pid``; None if it is gone."""
    try:
        with open(f'/proc/{pid}/status') as f:
            rss_kb = next(int(line.split()[1]) for line in f if line.startswith('VmRSS:'))
        fds = len(os.listdir(f'/proc/{pid}/fd'))
    except (FileNotFoundError, ProcessLookupError, StopIteration):
        return None
    return rss_kb / 1024.0, fds


def children(pid):
    """[(program name, pid)] of the child processes of ``pid`` (sim_node's render process)."""
    try:
        with open(f'/proc/{pid}/task/{pid}/children') as f:
            kids = [int(v) for v in f.read().split()]
    except (FileNotFoundError, ProcessLookupError):
        return []
    out = []
    for kid in kids:
        try:
            with open(f'/proc/{kid}/cmdline', 'rb') as f:
                argv = f.read().split(b'\0')
        except (FileNotFoundError, ProcessLookupError):
            continue
        name = argv[argv.index(b'-m') + 1] if b'-m' in argv[:-1] else os.path.basename(argv[0])
        out.append((name.decode(), kid))
    return out


def trim_heap():
    """Give glibc's free heap pages back before this process's own sample: eyehand_common.images keeps up
    to 64 MB of freed heap untrimmed in every process that handles images (the driver receives the
    foveated image of every trial), which is the allocator's cache, not memory in use."""
    try:
        import ctypes
        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):
        pass


def slope_per_100(trials, values):
    """Least-squares slope of ``values`` over ``trials``, per 100 trials (None with fewer than 3 points)."""
    if len(trials) < 3 or len(set(trials)) < 2:
        return None
    return float(np.polyfit(np.asarray(trials, float), np.asarray(values, float), 1)[0] * 100.0)


def fits(samples, warmup, threshold_mb, threshold_fds):
    """{process: fit} over the samples taken at or after trial ``warmup``."""
    out = {}
    for name in samples[0]['processes'] if samples else ():
        points = [(s['trial'], *s['processes'][name]) for s in samples
                  if s['trial'] >= warmup and s['processes'].get(name) is not None]
        trials = [p[0] for p in points]
        mb, fds = slope_per_100(trials, [p[1] for p in points]), slope_per_100(trials, [p[2] for p in points])
        first, last = (points[0][1:], points[-1][1:]) if points else (None, None)
        ok = mb is not None and mb <= threshold_mb and fds <= threshold_fds
        out[name] = {'samples_fitted': len(points), 'rss_mb_per_100_trials': mb, 'fds_per_100_trials': fds,
                     'rss_mb_first': first and first[0], 'rss_mb_last': last and last[0],
                     'fds_first': first and first[1], 'fds_last': last and last[1], 'pass': bool(ok)}
    return out


def format_fit(name, f, threshold_mb):
    if f['rss_mb_per_100_trials'] is None:
        return f'{name:<16} too few samples after the warm-up ({f["samples_fitted"]}): FAIL'
    return (f'{name:<16} RSS (fitted) {f["rss_mb_first"]:7.1f} -> {f["rss_mb_last"]:7.1f} MB, '
            f'{f["rss_mb_per_100_trials"]:+7.2f} MB/100 trials; fds {f["fds_first"]} -> {f["fds_last"]}, '
            f'{f["fds_per_100_trials"]:+6.2f}/100 trials: {"pass" if f["pass"] else "FAIL"} '
            f'(threshold {threshold_mb:g} MB/100 trials)')


def main(argv=None):
    parser = argparse.ArgumentParser(prog='soak.py', description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=300)
    parser.add_argument('--seed', type=int, default=0, help='brick poses and scene seeds (as eval_combined)')
    parser.add_argument('--num-objects', type=int, default=0, help="objects besides the brick; 0 = the sim's default")
    parser.add_argument('--physics-rate-hz', type=float, default=720.0,
                        help="sim_node's physics steps per wall second (240 = real time)")
    parser.add_argument('--sample-every', type=int, default=None, help='trials between samples (default trials/60)')
    parser.add_argument('--warmup', type=int, default=None, help='trials before the fit (default trials/6)')
    parser.add_argument('--threshold-mb', type=float, default=1.0, help='largest RSS slope, MB per 100 trials')
    parser.add_argument('--threshold-fds', type=float, default=1.0, help='largest fd slope, per 100 trials')
    parser.add_argument('--timeout-s', type=float, default=120.0, help='per step of a trial (wall clock)')
    parser.add_argument('--foveation-model', default=str(ROOT / 'data' / 'graph' / 'foveation_controller.npz'))
    parser.add_argument('--grasp-model', default=str(ROOT / 'data' / 'graph' / 'eye_arm_model.npz'))
    parser.add_argument('--log-dir', default=None, help='node logs (default runs/soak-<time>/)')
    parser.add_argument('--json', default=None, metavar='PATH')
    parser.add_argument('--no-progress', action='store_true')
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error(f'--trials must be >= 1, got {args.trials}')
    if not args.physics_rate_hz > 0:
        parser.error(f'--physics-rate-hz must be > 0, got {args.physics_rate_hz}')
    sample_every = args.sample_every or max(1, args.trials // 60)
    warmup = args.trials // 6 if args.warmup is None else args.warmup
    if sample_every < 1 or warmup < 0 or warmup >= args.trials:
        parser.error(f'need --sample-every >= 1 and 0 <= --warmup < --trials, got {sample_every}, {warmup}')
    for path, make in ((args.foveation_model, 'bash scripts/run_graph.sh --trials 1 (or train_foveation --output '
                                               'PATH)'),
                       (args.grasp_model, 'bash scripts/run_graph.sh --trials 1 (or train_grasp --model PATH)')):
        if not os.path.isfile(path):
            print(f'soak.py: model file {path} not found: make it with {make}', file=sys.stderr)
            return 2

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from tqdm import tqdm

    from eyehand_common.node import StopRequest
    from eyehand_experiments.combined import TrialDriver, brick_poses, write_json
    from eyehand_experiments.graph_processes import GraphError, GraphProcesses

    log_dir = Path(args.log_dir or ROOT / 'runs' / datetime.datetime.now().strftime('soak-%Y%m%d-%H%M%S'))
    graph = GraphProcesses(log_dir, args.foveation_model, args.grasp_model,
                           extra_args={'sim_node': ['-p', f'physics_rate_hz:={args.physics_rate_hz:g}']})
    poses, scene_seeds = brick_poses(args.trials, args.seed)
    stop = StopRequest()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    samples, outcomes, error, driver = [], {}, None, None
    report = {'trials_requested': args.trials, 'seed': args.seed, 'physics_rate_hz': args.physics_rate_hz,
              'sample_every': sample_every, 'warmup': warmup, 'threshold_mb_per_100_trials': args.threshold_mb,
              'threshold_fds_per_100_trials': args.threshold_fds, 'log_dir': str(log_dir), 'samples': samples,
              'outcomes': outcomes}

    def sample(trial):
        pids = {n: p.pid for n, p in graph.procs.items()}
        pids.update({f'{n}/{child}': pid for n, p in graph.procs.items() for child, pid in children(p.pid)})
        processes = {n: proc_sample(pid) for n, pid in pids.items()}
        processes['eval_combined (untrimmed)'] = proc_sample(os.getpid())
        trim_heap()
        processes['eval_combined'] = proc_sample(os.getpid())
        samples.append({'trial': trial, 'wall_s': round(time.monotonic() - start, 2), 'processes': processes})
        if args.json:
            write_json(args.json, dict(report, fits=fits(samples, warmup, args.threshold_mb, args.threshold_fds)))

    start = time.monotonic()
    done, sim_start, wall_start = 0, None, None
    rclpy.init(args=['soak'], signal_handler_options=SignalHandlerOptions.NO)
    try:
        graph.start()
        print(f'soak.py: graph started (physics_rate_hz {args.physics_rate_hz:g}); logs in {log_dir}', file=sys.stderr)
        driver = TrialDriver(liveness=graph.check, stop=stop)
        driver.wait_for_graph(120)
        sim_start, wall_start = driver.sim_time(), time.monotonic()
        sample(0)
        with tqdm(total=args.trials, desc='soak', unit='trial', disable=args.no_progress, file=sys.stderr) as bar:
            for i in range(args.trials):
                try:
                    record = driver.trial(i, scene_seeds[i], poses[i], args.num_objects, timeout_s=args.timeout_s)
                    outcome = record['outcome']
                except GraphError as exc:
                    graph.check()          # a dead node ends the soak; a timeout is a failed trial
                    outcome = 'graph_error'
                    driver.get_logger().error(f'trial {i}: {exc}')
                outcomes[outcome] = outcomes.get(outcome, 0) + 1
                done = i + 1
                bar.set_postfix(outcomes)
                bar.update(1)
                if done % sample_every == 0 or done == args.trials:
                    sample(done)
    except GraphError as exc:
        error = str(exc)
    except KeyboardInterrupt:
        error = 'interrupted'
    finally:
        if driver is not None:
            if sim_start is not None and driver.sim_time() is not None:
                speed = (driver.sim_time() - sim_start) / max(time.monotonic() - wall_start, 1e-9)
                report['sim_speed'] = round(speed, 2)   # sim seconds per wall second over the trials
            driver.destroy()
        rclpy.try_shutdown()
        codes = graph.stop()
    report.update(trials_done=done, seconds=round(time.monotonic() - start, 1), exit_codes=codes,
                  fits=fits(samples, warmup, args.threshold_mb, args.threshold_fds))
    if error:
        report['error'] = error
    if args.json:
        write_json(args.json, report)
    print(f'soak.py: {done} of {args.trials} trials in {report["seconds"]:g} s, outcomes {outcomes}; '
          f'sim time at {report.get("sim_speed", "?")}x real time (physics_rate_hz {args.physics_rate_hz:g}); '
          f'fit over trials {warmup}..{done}, {len(samples)} samples every {sample_every} trial(s)')
    for name, f in report['fits'].items():
        print(format_fit(name, f, args.threshold_mb))
    if args.json:
        print(f'soak.py: results in {os.path.abspath(args.json)}')
    if error:
        print(f'soak.py: stopped early: {error}', file=sys.stderr)
    passed = not error and report['fits'] and all(f['pass'] for n, f in report['fits'].items()
                                                  if not n.endswith('(untrimmed)'))   # shown, not judged
    print(f'soak.py: {"PASS" if passed else "FAIL"}')
    return 0 if passed else 1


if __name__ == '__main__':
    sys.exit(main())
