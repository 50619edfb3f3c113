"""``train_foveation``: collect samples without a teacher, train the 6-30-3 RProp MLP, refine.

Paper scale by default: 350,000 random movements, 30 hidden units, 12,000
epochs of full-batch RProp on all samples (the paper's run; about a minute
on 2 cores). --early-stopping holds a tenth of the samples out (seeded) and
stops when their error has not fallen by more than --tol for
--n-iter-no-change epochs, keeping the best epoch's weights: about 10 s, but
that error (standardised MSE over all movements) stops falling long before
the saccades' precision near the centre does: on robot 0, 1,602 epochs
foveated 90/100 to the 0.25% region and 12,000 epochs 99/100. ``--refine-rounds N`` adds the paper's future-work iteration:
each round collects samples from the current controller's commands plus
noise and continues training on all samples so far.
"""
import argparse
import os
import sys
import time

import numpy as np

from eyehand_common.io import ModelFileError
from eyehand_common.seeds import generator

from eyehand_description import config
from eyehand_sim.true_robot import robot_seed_arg

from .foveation_collection import collect_geometric, collect_sensor, load_samples, make_geometry, save_samples
from eyehand_foveation.controller import FoveationController, default_model_path
from eyehand_foveation.reidentification import VerticalDisparity


def learn_vertical_disparity(sv, stereo_rows):
    """The cameras' VerticalDisparity learned from a collection's stereo rows (None without them)."""
    if stereo_rows is None:
        return None
    rows = np.asarray(stereo_rows, dtype=float).reshape(-1, 3)
    return VerticalDisparity(sv.camera_size).fit(rows[:, :2], rows[:, 2])


EARLY_STOPPING = dict(early_stopping=True, validation_fraction=0.1, n_iter_no_change=500, tol=1e-4)


def closing_line(info, what='foveation controller'):
    """One line on what was learned and how well: the held-out error (the training error without early
    stopping), the epochs that ran, why training stopped, its seconds and the samples."""
    held_out = float(info.get('validation_error', np.nan))
    epochs = int(info['epochs'])
    samples = f'{int(info["samples"]):,} samples'
    if np.isfinite(held_out):
        how = (f'early stop, best epoch {int(info["best_epoch"]):,}' if info.get('stopped_early')
               else 'the maximum, no early stop')
        error = f'held-out error {held_out:.4f}'
        samples += f', {int(info["validation_samples"]):,} held out'
    else:
        how, error = 'no early stopping', f'training error {float(info["training_error"]):.4f}'
    return f'{what}: {error} after {epochs:,} epochs ({how}), {float(info["training_time_s"]):.1f} s; {samples}'


def train(movements=350000, epochs=12000, n_hidden=30, seed=0, refine_rounds=0, refine_movements=None,
          refine_noise=1.5, refine_epochs=None, variant='irprop+', progress=True, log=print, init_model=None,
          robot_seed=None, samples=None, early_stopping=None, blas_threads=1):
    """Collect, train and refine; returns (controller, report dict, initial samples). ``robot_seed`` None
    collects on the nominal camera model (collect_geometric), else on that true robot through the
    simulator's fast sensor mode (collect_sensor). ``early_stopping``: the controller's early-stopping
    parameters (:data:`EARLY_STOPPING`; None or {} trains exactly ``epochs`` epochs on all samples);
    ``blas_threads``: BLAS threads while training (None: the process's setting)."""
    stopping = dict(early_stopping or {'early_stopping': False})
    wall = time.perf_counter()
    _, sv = make_geometry()
    if robot_seed is None:
        collect = collect_geometric
    else:
        from eyehand_sim.fast_sensor import FastSensor
        sensor = FastSensor(robot_seed, seed=seed)

        def collect(n, **kwargs):
            return collect_sensor(n, robot_seed, sensor=sensor, **kwargs)
    if samples is None:
        samples = collect(movements, seed=seed, progress=progress)
        log(f'collected {len(samples["X"])} samples from {movements} random movements in {samples["seconds"]:.1f} s')
    else:
        movements = int(samples['movements'])
        log(f'{len(samples["X"])} samples from {movements} movements given')
    X, Y, rows = samples['X'], samples['Y'], samples.get('stereo_rows')
    if len(X) < 10:
        raise RuntimeError(f'only {len(X)} samples accepted from {movements} movements; use more movements')
    if init_model is not None:
        # Continue from a model trained with the same settings (its samples are collected again, seeded).
        model = FoveationController.load(init_model)
        model.set_params(progress=progress, blas_threads=blas_threads, random_state=generator(seed, 'validation'),
                         **stopping)
        base_epochs = int(model.info_.get('epochs', 0))
        log(f'starting from {init_model} ({base_epochs} epochs, training error {model.info_.get("training_error", float("nan")):.5f})')
        model.info_['epochs'] = base_epochs
    else:
        model = FoveationController(n_hidden=n_hidden, epochs=epochs, variant=variant,
                                    random_state=generator(seed, 'init'), progress=progress,
                                    vergence_geometry=sv, vertical_disparity=learn_vertical_disparity(sv, rows),
                                    blas_threads=blas_threads, **stopping).fit(X, Y)
        log(closing_line(model.info_))
        vd = model.vertical_disparity_
        if vd is None:
            log('no stereo rows in the samples: the vision will take the cameras as row-aligned')
        else:
            grid = vd.predict(np.array([[x, y] for x in (0, sv.camera_size[0]) for y in (0, sv.camera_size[1])]))
            log(f'vertical disparity learned from {vd.n_samples_} stereo rows: {vd.coef_[0]:+.2f} px at the '
                f'image centre, {grid.min():+.2f} to {grid.max():+.2f} px at the corners, {vd.scale_:.2f} px left')
    rounds = []
    total_epochs = model.info_['epochs']
    for r in range(int(refine_rounds)):
        extra = collect(refine_movements or movements, seed=seed * 1000 + r, controller=model,
                        noise=refine_noise, stream='refine', progress=progress)
        X = np.concatenate([X, extra['X']])
        Y = np.concatenate([Y, extra['Y']])
        rows = None if rows is None else np.concatenate([rows, extra['stereo_rows']])
        model.set_params(epochs=refine_epochs or epochs, progress=progress, warm_start=True, vergence_geometry=sv,
                         vertical_disparity=learn_vertical_disparity(sv, rows) if rows is not None else model.vertical_disparity)
        model.fit(X, Y)
        total_epochs += model.info_['epochs']
        rounds.append({'round': r + 1, 'new_samples': len(extra['X']), 'samples': len(X),
                       'training_error': model.info_['training_error'],
                       'validation_error': float(model.info_['validation_error']), 'epochs': int(model.info_['epochs'])})
        log(f'refinement round {r + 1}: +{len(extra["X"])} samples from {refine_movements or movements} noisy '
            f'controller movements (noise {refine_noise}); ' + closing_line(model.info_, 'controller'))
    report = {'movements': int(movements), 'samples': int(len(X)), 'initial_samples': int(len(samples['X'])),
              'epochs': int(total_epochs), 'hidden': int(n_hidden), 'seed': int(seed), 'refine_rounds': int(refine_rounds),
              'refine_noise': float(refine_noise), 'training_error': float(model.info_['training_error']),
              'validation_error': float(model.info_['validation_error']),
              'stopped_early': bool(model.info_['stopped_early']), 'best_epoch': int(model.info_['best_epoch']),
              'training_time_s': float(model.info_['training_time_s']), 'blas_threads': blas_threads,
              **{k: v for k, v in stopping.items() if stopping['early_stopping']},
              'robot_seed': 'nominal model' if robot_seed is None else str(robot_seed),
              'wall_time_s': time.perf_counter() - wall, 'rounds': rounds}
    model.info_.update({'samples': len(X), 'epochs': total_epochs, 'seed': seed, 'movements': movements,
                        'refine_rounds': refine_rounds, 'refine_noise': refine_noise,
                        'collection': 'geometric' if robot_seed is None else f'fast sensor, robot {robot_seed}',
                        'wall_time_s': report['wall_time_s']})
    return model, report, samples


def trained_model_path(path=None, robot=config.DEFAULT_ROBOT_SEED, default=None):
    """``path`` as given, else ``default`` (the controller learned on ``robot``: ``default_model_path(robot)``).
    On a true robot a missing default is trained first with this command's defaults (its fast sensor
    mode, 12,000 epochs: a minute or two on 2 cores); ModelFileError when that fails."""
    if path:
        return str(path)
    robot = str(robot)
    default = str(default or default_model_path(robot))
    if robot != 'ideal' and not os.path.exists(default):
        command = ['--robot-seed', robot, '--output', default, '--no-progress']
        print(f'no foveation controller for robot {robot} at {default}: training one first '
              f'(train_foveation {" ".join(command)})', file=sys.stderr, flush=True)
        os.makedirs(os.path.dirname(default), exist_ok=True)
        if main(command) != 0:
            raise ModelFileError(f'{default}: training the foveation controller of robot {robot} failed')
    return default


def main(argv=None):
    p = argparse.ArgumentParser(prog='train_foveation', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--movements', type=int, default=350000, help='random movements to collect (default 350000)')
    p.add_argument('--epochs', type=int, default=12000, help='RProp epochs, at most (default 12000, the paper\'s)')
    p.add_argument('--hidden', type=int, default=30, help='hidden units (default 30)')
    p.add_argument('--variant', choices=('irprop+', 'irprop-'), default='irprop+')
    p.add_argument('--seed', type=int, default=0, help='training seed (train/refine streams; default 0)')
    p.add_argument('--refine-rounds', type=int, default=0, help='refinement rounds (default 0)')
    p.add_argument('--refine-movements', type=int, default=None, help='movements per round (default: --movements)')
    p.add_argument('--refine-noise', type=float, default=1.5,
                   help='uniform noise half-width as a fraction of the command (default 1.5: the noise box '
                        'covers the whole disc of improving movements, so their mean is not pulled to the command)')
    p.add_argument('--refine-epochs', type=int, default=None, help='epochs per round (default: --epochs)')
    p.add_argument('--output', '--model', dest='output', default=None,
                   help=f'model file (default {default_model_path("S")} for robot S, {default_model_path("ideal")} with '
                        '--geometric; $EYEHAND_DATA_DIR overrides data/)')
    p.add_argument('--refine-from', default=None,
                   help='skip the initial training: refine this model (trained with the same --movements and --seed)')
    p.add_argument('--samples', default=None, help='also write the initial samples to this npz')
    p.add_argument('--robot-seed', type=robot_seed_arg, default=config.DEFAULT_ROBOT_SEED,
                   help="collect on this robot (a true robot's seed, default "
                        f"{config.DEFAULT_ROBOT_SEED}, or 'ideal') through the simulator's fast sensor mode: "
                        "encoders and the vision pipeline's target centres")
    p.add_argument('--geometric', action='store_true',
                   help="collect the nominal camera model's ground-truth projections instead (a harness tool, "
                        "for comparison; no robot)")
    p.add_argument('--from-samples', default=None, metavar='NPZ',
                   help='train on these samples (collect_foveation --output) instead of collecting')
    p.add_argument('--early-stopping', action='store_true',
                   help='hold --validation-fraction of the samples out and stop when their error stops falling '
                        '(about 10 s instead of a minute; less precise saccades near the centre)')
    p.add_argument('--no-early-stopping', action='store_true',
                   help='train exactly --epochs epochs on all samples (the default, the paper\'s run)')
    p.add_argument('--validation-fraction', type=float, default=EARLY_STOPPING['validation_fraction'],
                   help='fraction of the samples held out for early stopping (default %(default)s; seeded by --seed)')
    p.add_argument('--n-iter-no-change', type=int, default=EARLY_STOPPING['n_iter_no_change'],
                   help='stop after this many epochs without the held-out error falling by more than --tol '
                        '(default %(default)s)')
    p.add_argument('--tol', type=float, default=EARLY_STOPPING['tol'],
                   help='the fall of the held-out error (standardised MSE/2) that counts as progress '
                        '(default %(default)s)')
    p.add_argument('--blas-threads', type=int, default=1,
                   help='BLAS threads while training (default 1: the 6-30-3 products gain nothing from a '
                        'second, and two processes on the same cores then do not fight over them)')
    p.add_argument('--no-progress', action='store_true')
    a = p.parse_args(argv)
    for name in ('movements', 'epochs', 'hidden'):
        if getattr(a, name) < 1:
            p.error(f'--{name} must be >= 1, got {getattr(a, name)}')
    if a.seed < 0 or a.refine_rounds < 0 or a.refine_noise < 0:
        p.error('--seed, --refine-rounds and --refine-noise must be >= 0')
    if not 0.0 < a.validation_fraction < 1.0 or a.n_iter_no_change < 1 or a.tol < 0 or a.blas_threads < 1:
        p.error('--validation-fraction must be in (0, 1), --n-iter-no-change and --blas-threads >= 1, --tol >= 0')
    if a.early_stopping and a.no_early_stopping:
        p.error('--early-stopping and --no-early-stopping exclude each other')
    stopping = None if not a.early_stopping else dict(EARLY_STOPPING, validation_fraction=a.validation_fraction,
                                                      n_iter_no_change=a.n_iter_no_change, tol=a.tol)
    robot_seed = None if a.geometric else a.robot_seed
    out = a.output or default_model_path('ideal' if robot_seed is None else robot_seed)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    if a.refine_from is not None:
        try:   # before the collection: a bad file is one line at once, not a traceback minutes later
            FoveationController.load(a.refine_from)
        except ModelFileError as exc:
            print(f'train_foveation: --refine-from {exc}', file=sys.stderr)
            return 2
    given = None
    if a.from_samples is not None:
        try:
            given = load_samples(a.from_samples)
        except ModelFileError as exc:
            print(f'train_foveation: --from-samples {exc}', file=sys.stderr)
            return 2
    model, report, samples = train(a.movements, a.epochs, a.hidden, a.seed, a.refine_rounds, a.refine_movements,
                                   a.refine_noise, a.refine_epochs, a.variant, progress=not a.no_progress,
                                   init_model=a.refine_from, robot_seed=robot_seed, samples=given,
                                   early_stopping=stopping, blas_threads=a.blas_threads)
    if a.samples:
        save_samples(a.samples, samples, seed=a.seed)
    try:
        model.save(out)
    except (OSError, ModelFileError) as exc:
        print(f'train_foveation: cannot write {out}: {exc}', file=sys.stderr)
        return 1
    held_out = (f', held-out error {report["validation_error"]:.5f}' if np.isfinite(report['validation_error'])
                else '')
    print(f'final training error {report["training_error"]:.5f}{held_out} (standardised MSE/2); {report["samples"]} '
          f'samples, {report["epochs"]} epochs, wall time {report["wall_time_s"]:.1f} s; wrote {os.path.abspath(out)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
