"""Sweeps of an evaluation over robots: ``--robot-seed 100-104`` (or ``100,102,107``) runs the command once per
robot, one after the other here (each run uses every core itself) or, with ``--scheduler tcp://HOST:PORT``, as
tasks on a dask.distributed cluster (joblib's dask backend; each task on one core of a worker). The merged
result is one JSON: ``{"sweep": {...}, "runs": [the command's own report per robot, ...]}``, which
eyehand_results reads run by run.
"""
import argparse
import contextlib
import sys

from eyehand_common.io import ModelFileError, save_json
from eyehand_common.provenance import provenance
from eyehand_sim.true_robot import robot_seed_arg


def robot_seeds_arg(text):
    """argparse type of --robot-seed: one robot ('ideal' or a seed), a range 'A-B' (inclusive) or a list
    'A,B,C' (of seeds or ranges); a list of robot names, in order, each once."""
    names = []
    for part in str(text).split(','):
        part = part.strip()
        low, dash, high = part.partition('-')
        if dash and low.strip().isdigit() and high.strip().isdigit():
            a, b = int(low), int(high)
            if b < a:
                raise argparse.ArgumentTypeError(f'robot seed range {part!r} runs backwards')
            names += [str(s) for s in range(a, b + 1)]
        else:
            names.append(robot_seed_arg(part))
    if not names:
        raise argparse.ArgumentTypeError('no robot seed given')
    return list(dict.fromkeys(names))


def add_sweep_arguments(parser):
    parser.add_argument('--scheduler', default=None, metavar='tcp://HOST:PORT',
                        help='run a sweep over robots (--robot-seed A-B) on this dask.distributed scheduler instead '
                             'of here, one task per robot')


@contextlib.contextmanager
def _cluster(scheduler):
    from distributed import Client
    client = Client(scheduler, timeout='30s')
    try:
        yield client
    finally:
        client.close()


def run(task, robots, scheduler=None):
    """[task(robot) for robot in robots], here in turn or as tasks on the dask scheduler ``scheduler``."""
    if scheduler is None:
        return [task(robot) for robot in robots]
    import joblib
    with _cluster(scheduler), joblib.parallel_config(backend='dask'):
        return joblib.Parallel(n_jobs=-1)(joblib.delayed(task)(robot) for robot in robots)


def merged(reports, robots, scheduler, provenance):
    """The sweep's one JSON."""
    return {'sweep': {'robot_seeds': list(robots), 'scheduler': scheduler, 'provenance': provenance},
            'runs': list(reports)}


def main(prog, task, robots, scheduler, json_path, argv, describe, **seeds):
    """A command's sweep: ``task(robot)`` for every robot (:func:`run`), ``describe(robot, report)`` printed for
    each, each report with its provenance, the merged JSON written to ``json_path``; the exit code."""
    try:
        reports = run(task, robots, scheduler)
    except ModelFileError as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return 2
    for robot, report in zip(robots, reports):
        print(describe(robot, report))
        report['provenance'] = provenance(argv, prog=prog, robot_seed=robot, **seeds)
    if json_path:
        save_json(json_path, merged(reports, robots, scheduler, provenance(argv, prog=prog, robot_seeds=robots,
                                                                           **seeds)))
        print(f'wrote {json_path}')
    return 0
