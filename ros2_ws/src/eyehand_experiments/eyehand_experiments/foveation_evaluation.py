"""``eval_foveation``: the paper's foveation test.

A scene of >= 30 objects over the 800 x 800 mm table, a random start gaze
(fixating a random point of the table) and a randomly selected target
object among those in both input images; saccades are counted until the
target centre lies within the centre region (a centred square of
``region`` x the input-image area) of both input images; more than 10
saccades is a failure. The default path renders the images and runs the
vision core (selection, then correlation re-identification after every
saccade); ``--geometric`` uses the camera model instead. Seeds come from
the 'eval' and 'scene' streams, which never coincide with training's.
"""
import argparse
import os
import sys
import time

import numpy as np
from tqdm import tqdm

from eyehand_common.io import ModelFileError
from eyehand_common.provenance import provenance
from eyehand_common.seeds import generator, seed_sequence
from eyehand_description import config
from eyehand_common.io import save_json

from .foveation_collection import make_geometry, random_table_points, target_view
from .foveation_rendered import START_VERGENCES
from . import sweep
from eyehand_foveation.controller import FoveationController, default_model_path
from .foveation_training import trained_model_path
from eyehand_foveation.reidentification import TargetNotFound
from eyehand_foveation.saccade import SaccadeLoop

MAX_SACCADES = 10
TRIALS_PER_TASK = 5   # rendered trials a worker runs per task
PAPER = {0.01: (99, 2.05, 1.42), 0.0025: (69, 3.61, 2.19)}


def random_scene(rng, n_objects):
    """Object centres spread over the table (geometric path), like the simulator's scenes."""
    sizes = rng.uniform(*config.OBJECT_SIZE_RANGE, n_objects)
    points = random_table_points(rng, n_objects, z_range=None)
    points[:, 2] = sizes / 2.0
    return points


def _start(rng, geom, sv, points):
    """Random start gaze with at least one object in both input images; returns gaze and visible indices."""
    for _ in range(1000):
        pan, tilt, verg = geom.gaze_at(random_table_points(rng, 1, margin=0.0, z_range=None)[0])
        _, _, _, visible = target_view(geom, sv, points, pan, tilt, verg)
        if visible.any():
            return float(pan), float(tilt), float(verg), np.flatnonzero(visible)
    raise RuntimeError('no start gaze sees an object')


class GeometricObserver:
    """The target's camera-image positions from the camera model: fed the world point, it projects it at the
    gaze; a point outside either input image is not found."""

    def __init__(self, geom, sv):
        self.geom = geom
        self.sv = sv

    def start(self, colour, hint_left=None):
        pass

    def check(self, point):
        return point

    def left_image(self, point):
        return None

    def locate(self, point, gaze, predicted):
        left, right, _, visible = target_view(self.geom, self.sv, point[None], *gaze)
        if not visible[0]:
            raise TargetNotFound('the target is outside the input images')
        return left[0], right[0]


def foveate_geometric(model, geom, sv, point, pan, tilt, verg, region, max_saccades=MAX_SACCADES):
    """Closed-loop foveation of a world point with the camera model; returns (success, saccades, gaze)."""
    loop = SaccadeLoop(model, GeometricObserver(geom, sv), region, max_saccades)
    loop.start(None, vergence=verg)
    while True:
        step = loop.step(point, pan, tilt)
        if step.done:
            return step.success, step.result['saccade_count'], (pan, tilt, loop.vergence)
        pan, tilt = step.command


def trial_rng(seed, trial):
    """The Generator of rendered trial ``trial`` (its scene, start and target): the same whichever process runs
    it."""
    return np.random.default_rng(np.random.SeedSequence(list(seed_sequence(seed, 'eval').entropy) + [int(trial)]))


_RUNNERS = {}


def rendered_trials(model, model_key, indices, region, seed, objects, image_size, robot_seed, start_vergence):
    """Results of rendered trials ``indices`` (one RenderedFoveation kept per worker process and ``model_key``)."""
    from threadpoolctl import threadpool_limits
    from .foveation_rendered import RenderedFoveation
    key = (model_key, objects, tuple(image_size), str(robot_seed), start_vergence)
    with threadpool_limits(1):
        if key not in _RUNNERS:
            for old in _RUNNERS.values():
                old.close()
            _RUNNERS.clear()
            _RUNNERS[key] = RenderedFoveation(model, num_objects=objects, image_size=image_size,
                                              robot_seed=robot_seed, start_vergence=start_vergence)
        runner = _RUNNERS[key]
        out = []
        for k in indices:
            rng = trial_rng(seed, k)
            r = runner.trial(int(rng.integers(2**31)), rng, region)
            if k == 0 and r['history']:   # eyehand_report draws trial 0's saccade path on it
                r['first_left'] = runner.scene.look(*r['history'][0][:2])[0]
            out.append(r)
    return out


def evaluate(model, trials=100, region=0.01, seed=0, objects=30, geometric=False, progress=True,
             image_size=config.IMAGE_SIZE, robot_seed='ideal', start_vergence='mean', jobs=1):
    """The foveation test; rendered trials run in ``jobs`` processes (None: every core), each trial from its own
    seed (:func:`trial_rng`), so the result does not depend on ``jobs``."""
    geom, sv = make_geometry(image_size, model.vergence_geometry_.input_size)
    rng = generator(seed, 'eval')
    scene_rng = generator(seed, 'scene')
    results = []
    start = time.perf_counter()
    if geometric:
        for trial in tqdm(range(int(trials)), desc='trials (geometric)', disable=not progress, mininterval=0.5):
            points = random_scene(scene_rng, objects)
            pan, tilt, verg, visible = _start(rng, geom, sv, points)
            target = int(rng.choice(visible))
            ok, n, _ = foveate_geometric(model, geom, sv, points[target], pan, tilt, verg, region)
            results.append({'success': ok, 'saccades': n})
    else:
        from .parallel import resolve_jobs
        jobs = resolve_jobs(jobs)
        chunks = [range(k, min(int(trials), k + TRIALS_PER_TASK)) for k in range(0, int(trials), TRIALS_PER_TASK)]
        key = f'{os.getpid()}:{id(model)}:{time.monotonic()}'    # this evaluation's model, in any worker
        args = (region, seed, objects, tuple(image_size), robot_seed, start_vergence)
        bar = tqdm(total=int(trials), desc=f'trials (rendered, {jobs} job{"s" if jobs > 1 else ""})',
                   disable=not progress, mininterval=0.5)
        if jobs == 1:
            done = (rendered_trials(model, key, c, *args) for c in chunks)
        else:
            import joblib
            done = joblib.Parallel(n_jobs=jobs, return_as='generator')(
                joblib.delayed(rendered_trials)(model, key, c, *args) for c in chunks)
        for batch in done:
            results.extend(batch)
            bar.update(len(batch))
        bar.close()
        if jobs == 1:
            for runner in _RUNNERS.values():
                runner.close()
            _RUNNERS.clear()
    ok = [r for r in results if r['success']]
    sacc = np.array([r['saccades'] for r in ok], dtype=float)
    summary = {'trials': int(trials), 'successes': len(ok),
               'mean_saccades': float(sacc.mean()) if len(sacc) else float('nan'),
               'sd_saccades': float(sacc.std(ddof=1)) if len(sacc) > 1 else float('nan'),
               'region': float(region), 'seed': int(seed), 'objects': int(objects),
               'path': 'geometric' if geometric else 'rendered', 'robot_seed': str(robot_seed),
               'start_vergence': None if geometric else start_vergence,
               'seconds': time.perf_counter() - start}
    # per trial, for eyehand_report: rendered trials add the gaze and the target's left/right input-image
    # position at every stereo pair (pan, tilt, vergence, x_left, x_right, y_left, y_right)
    summary['records'] = [{'success': bool(r['success']), 'saccades': int(r['saccades']),
                           **({'reason': r.get('reason', ''), 'history': [list(h) for h in r['history']]}
                              if 'history' in r else {})} for r in results]
    summary['camera'] = {'camera_size': list(sv.camera_size), 'input_size': list(sv.input_size),
                         'fx': sv.fx, 'cx': sv.cx, 'cy': sv.cy}
    if not geometric:
        summary['ground_truth_successes'] = sum(1 for r in results if r.get('ground_truth_success'))
        summary['lost'] = sum(1 for r in results if r.get('lost'))
    return summary, results


def table(summary):
    paper = PAPER.get(round(summary['region'], 6))
    lines = [f'{"":<28}{"successes":>12}{"mean saccades":>16}{"SD":>8}',
             f'{"this model (" + summary["path"] + ")":<28}{summary["successes"]:>8}/{summary["trials"]:<3}'
             f'{summary["mean_saccades"]:>16.2f}{summary["sd_saccades"]:>8.2f}']
    if paper:
        lines.append(f'{"paper":<28}{paper[0]:>8}/100{paper[1]:>16.2f}{paper[2]:>8.2f}')
    return '\n'.join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(prog='eval_foveation', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--trials', type=int, default=100)
    p.add_argument('--region', type=float, default=0.01, help='centre region as a fraction of the input image area')
    p.add_argument('--seed', type=int, default=0, help='evaluation seed (eval/scene streams)')
    p.add_argument('--objects', type=int, default=30)
    p.add_argument('--model', default=None,
                   help=f'controller file (default: the one learned on the robot, {default_model_path("S")}, trained '
                        'first when missing; with --geometric ' + str(default_model_path('ideal')) + ')')
    p.add_argument('--geometric', action='store_true',
                   help='the nominal camera model instead of rendered images (the ideal robot only)')
    p.add_argument('--robot-seed', type=sweep.robot_seeds_arg, default=None,
                   help="the simulated robot of the rendered path: the seed of a true robot (camera calibration "
                        f"errors, backlash, motor error, noise; default {config.DEFAULT_ROBOT_SEED}) or 'ideal' "
                        "(the nominal model)")
    p.add_argument('--start-vergence', choices=START_VERGENCES, default='mean',
                   help="rendered trials start at the mean of the vergence range as the graph's foveation node does "
                        "('mean', default) or at the start point's exact nominal vergence ('nominal': kinder)")
    p.add_argument('--jobs', type=int, default=None,
                   help='worker processes for the rendered trials (default: every core); the result is the same '
                        'for any number')
    p.add_argument('--json', default=None, help='write the summary as JSON here')
    p.add_argument('--no-progress', action='store_true')
    sweep.add_sweep_arguments(p)
    a = p.parse_args(argv)
    if a.trials < 1 or a.objects < 1 or a.seed < 0:
        p.error('--trials and --objects must be >= 1 and --seed >= 0')
    if not 0.0 < a.region <= 1.0:
        p.error(f'--region must be in (0, 1], got {a.region}')
    if a.geometric and a.robot_seed not in (None, ['ideal']):
        p.error('--geometric is the nominal camera model: it has no true robot (leave out --robot-seed)')
    robots = ['ideal'] if a.geometric else a.robot_seed or [config.DEFAULT_ROBOT_SEED]
    if len(robots) > 1 or a.scheduler:
        if a.model:
            p.error('a sweep over robots uses each robot\'s own controller: leave out --model')
        return sweep_main(a, robots, argv, p.prog)
    a.robot_seed = robots[0]
    try:
        path = trained_model_path(a.model, a.robot_seed)
        model = FoveationController.load(path)
    except ModelFileError as exc:
        print(f'eval_foveation: {exc}', file=sys.stderr)
        return 2
    summary, results = evaluate(model, a.trials, a.region, a.seed, a.objects, a.geometric,
                                progress=not a.no_progress, robot_seed=a.robot_seed,
                                start_vergence=a.start_vergence, jobs=a.jobs)
    print(f'foveation test: region {a.region:g} of the input image '
          f'(square of {2 * model.vergence_geometry_.centre_region_half_side(a.region):.1f} px), '
          f'{a.objects} objects, seed {a.seed}, {summary["path"]} path, robot {a.robot_seed}, model {path}')
    print(table(summary))
    if 'ground_truth_successes' in summary:
        print(f'ground truth check (projected object centre inside the region at the end): '
              f'{summary["ground_truth_successes"]}/{a.trials}; target lost: {summary["lost"]}')
    for i, r in enumerate(results):
        if not r['success']:
            print(f'  trial {i}: failed after {r["saccades"]} saccades{": " + r["reason"] if r.get("reason") else ""}')
    if a.json:
        if results and 'first_left' in results[0]:
            from matplotlib.image import imsave
            image_file = os.path.splitext(a.json)[0] + '_trial0_first_left.png'
            imsave(image_file, results[0]['first_left'])
            summary['first_image_file'] = os.path.basename(image_file)   # beside the JSON
        summary['provenance'] = provenance(argv, prog=p.prog, robot_seed=a.robot_seed, eval_seed=a.seed)
        save_json(a.json, summary)
    return 0


def sweep_task(options, robot):
    """One robot's summary of a sweep (its own controller, trained first when missing)."""
    model = FoveationController.load(trained_model_path(None, robot))
    summary, _ = evaluate(model, robot_seed=robot, progress=False, **options)
    return summary


def sweep_main(a, robots, argv, prog):
    import functools
    options = dict(trials=a.trials, region=a.region, seed=a.seed, objects=a.objects, geometric=a.geometric,
                   start_vergence=a.start_vergence, jobs=1 if a.scheduler else a.jobs)
    return sweep.main(prog, functools.partial(sweep_task, options), robots, a.scheduler, a.json, argv,
                      lambda robot, s: (f'robot {robot}: {s["successes"]}/{s["trials"]} foveated to the {a.region:g} '
                                        f'region, {s["mean_saccades"]:.2f} saccades (SD {s["sd_saccades"]:.2f})'),
                      eval_seed=a.seed)


if __name__ == '__main__':
    sys.exit(main())
