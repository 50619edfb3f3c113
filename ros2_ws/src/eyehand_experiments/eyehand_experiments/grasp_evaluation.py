"""The paper's eye-arm test: the abstract RNN against the look-up table, GMR and an MLP.

Training patterns come from the train seed's placements, test patterns from
the test seed's, each drawn per robot (:func:`grasp_collection.placement_rng`;
collected and cached under ``data/`` when missing, by default in physics,
``--mode physical``).  Every model gets the same scaled 60-d training
patterns, the test patterns' input dimensions (pan, tilt, shape) as queries,
and its output dimensions are decoded the same way.  Forward kinematics of
the decoded grasp posture on the physical arm is compared with a grasp of the
brick where it lies in the test pattern: mean absolute error in x and y on
the table and z vertical (mm), gripper yaw error modulo the brick's 180 deg
symmetry (deg), and ``graspable_fraction``, the share of test patterns whose
recalled postures, executed on the true arm in PyBullet, lift the brick 5 cm
and hold it 1 s (:mod:`eyehand_experiments.physical_grasp`;
``--graspability geometric``: the closing-line rule instead). The closing-line
rule (:mod:`eyehand_experiments.graspability`) is reported beside it as
``graspable_geometric``.  Model fitting draws from ``generator(train_seed, 'init')``.  The
abstract RNN's principal directions and variance floor are chosen by the
likelihood of held-out training placements (``generator(train_seed,
'validation')``; :func:`fit_model`) unless ``--principal-directions`` and
``--min-variance`` are given; its ``fit_seconds`` include that choice.

``--gaze learned`` collects train and test patterns with the learned gaze
(the trained foveation controller foveates the brick; see
:mod:`eyehand_experiments.grasp_collection`), ``--robot-seed S`` on a true robot, and
``--offset-inputs`` adds the target's remaining image offsets as model
inputs.  On a true robot the errors are those of the PHYSICAL arm: forward
kinematics of the recalled (commanded) posture plus the robot's joint
offsets against the physical pose where the brick was released (the
evaluation's ground truth; the models never see it). The ``kinematic_*``
keys give the errors as the paper could measure them on its real robot: the
nominal kinematic model's pose of the recalled posture against its label's.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
from tqdm import tqdm

from eyehand_common.io import ModelFileError, save_json, save_npz
from eyehand_common.provenance import provenance
from eyehand_common.seeds import generator
from eyehand_description import config
from eyehand_sim import robot_model as rm

from eyehand_grasp.baselines import GaussianMixtureRegression, LookUpTable, MLPBaseline
from eyehand_grasp.fixation import GAZE_INPUTS, with_gaze_input
from .grasp_collection import (CAMERAS, FOVEATION_REGION, GRASP_HEIGHT, MODE, PAPER_PATTERNS, PAPER_TEST_PATTERNS,
                               SECOND_SOLUTION, SHAPE_REDNESS, foveation_model_path, load_foveation_model, parse_robot,
                               resolve_camera, resolve_grasp_height)
from .grasp_options import add_gaze_arguments, add_mode_arguments, check_gaze_arguments
from .pattern_files import patterns
from .graspability import GraspabilityModel, orientation_error
from .physical_grasp import physics_graspable
from . import sweep
from eyehand_grasp.model import COMPLEXITY_GRID, EyeArmModel, angles_to_postures, pattern_variables, select_complexity

PAPER = {  # the paper's rows (Results): None = not reported
    'abstract_rnn': {'error_x_mm': 3.5, 'error_y_mm': 4.2, 'error_z_mm': 1.6, 'orientation_error_deg': 2.9,
                     'graspable_fraction': 0.925},
    'lut': {'error_x_mm': 6.5, 'error_y_mm': 7.5, 'error_z_mm': None, 'orientation_error_deg': 3.7,
            'graspable_fraction': None},
}
MODEL_NAMES = ('abstract_rnn', 'lut', 'gmr', 'mlp')
GRASPABILITY = ('physics', 'geometric')
# abstract RNN units of eval_grasp and train_grasp: twice the paper's 160 (on a true robot the learned gaze's
# patterns need them; README, "Precision on a true robot")
UNITS = 320


def add_shape_values_argument(parser):
    """--shape-values (eval_grasp, train_grasp)."""
    parser.add_argument('--shape-values', choices=('shares', 'sums'), default='shares',
                        help="the shape part of the pattern: 'shares' (default: the four orientation sums as shares "
                             "of their total, which a scene's brightness does not change) or 'sums' (the paper's "
                             "four sums)")


def add_gaze_input_argument(parser):
    """--gaze-input (eval_grasp, train_grasp)."""
    parser.add_argument('--gaze-input', choices=GAZE_INPUTS, default=None,
                        help="learned gaze: the pattern's pan/tilt are the 'controller' estimate of the exact "
                             "fixation (default with --gaze learned: the reported ones plus the foveation "
                             "controller's saccade for the remaining offset, not executed) or the 'reported' ones "
                             "where the foveation ended (the paper's Discussion as written; the analytic gaze's only)")


def complexity_grid(components=None, min_variance=None):
    """select_complexity's candidates: the given values fixed, those left None chosen from COMPLEXITY_GRID."""
    given = {'n_principal': components, 'min_variance': min_variance}
    return {k: (v,) if v is not None else COMPLEXITY_GRID[k] for k, v in given.items()}


def fit_model(model, data, seed=0, components=None, min_variance=None):
    """``model`` (an unfitted EyeArmModel) fitted on ``data`` with ``components`` principal directions per unit
    and the variance floor ``min_variance``; a value left None is chosen by :func:`select_complexity` (held-out
    placements from ``generator(seed, 'validation')``). The fitted model's ``complexity_selection_`` is the
    selection's table (empty when both were given)."""
    grid = complexity_grid(components, min_variance)
    table = []
    if any(len(v) > 1 for v in grid.values()):
        chosen, table = select_complexity(model, data, grid, random_state=generator(seed, 'validation'))
    else:
        chosen = {k: v[0] for k, v in grid.items()}
    model = model.set_params(**chosen).fit(data)
    model.complexity_selection_ = table
    return model


def format_selection(table):
    """One line: each candidate's held-out log-likelihood, the chosen one marked."""
    best = max(table, key=lambda row: row['validation_log_likelihood'])
    return 'held-out log-likelihood ' + ', '.join(
        f'{row["n_principal"]}/{row["min_variance"]:g} {row["validation_log_likelihood"]:.1f}'
        + (' (chosen)' if row is best else '') for row in table) + ' (principal directions/variance floor)'


def add_complexity_arguments(parser):
    """--principal-directions (and --components, its old name), --min-variance (eval_grasp, train_grasp)."""
    grid = COMPLEXITY_GRID
    # not --components alone: MixtureOfPPCA.n_components counts units
    parser.add_argument('--principal-directions', '--components', dest='principal_directions', type=int,
                        default=None, metavar='Q',
                        help='principal directions per unit (default: chosen by held-out likelihood from '
                             f'{"/".join(str(v) for v in grid["n_principal"])}; the paper: 3); --components is '
                             'its old name')
    parser.add_argument('--min-variance', type=float, default=None,
                        help='variance floor of the mixture of PPCA (default: chosen by held-out likelihood from '
                             f'{"/".join(f"{v:g}" for v in grid["min_variance"])}; before the choice: 1e-4)')


def resolve_gaze_input(gaze_input, gaze):
    """--gaze-input's value: as given, else 'controller' for the learned gaze and 'reported' for the analytic."""
    return gaze_input or ('controller' if gaze == 'learned' else 'reported')


def physical_pose(postures, data):
    """world_from_grasp of the physical arm of the robot the patterns were collected on (its joint offsets and
    link lengths; the nominal model for the ideal robot) at commanded ``postures``: ground truth, for judging
    the recalled postures only."""
    return parse_robot(str(data['robot_seed']) if 'robot_seed' in data else None).grasp_pose(postures)


def grasp_errors(grasp_postures, data, graspability=None):
    """Per-trial |dx|, |dy|, |dz| (m), yaw error (rad) and graspable flags for decoded grasp postures, the
    physical arm's (:func:`physical_pose`) against the physical release pose."""
    graspability = graspability or GraspabilityModel()
    T = physical_pose(grasp_postures, data)
    target = np.asarray(data['grasp_position'], dtype=float)
    abs_err = np.abs(T[:, :3, 3] - target)
    yaw = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    yaw_err = orientation_error(yaw, data['grasp_yaw'])
    brick = np.asarray(data['brick_pose'], dtype=float)
    ok = np.array([graspability.graspable(T[i], brick[i, :3], brick[i, 3]) for i in range(len(T))])
    return abs_err, yaw_err, ok


def kinematic_errors(grasp_postures, data):
    """Per-trial |dx|, |dy|, |dz| (m) and yaw error (rad) as the paper could measure them on its real robot:
    the nominal kinematic model's gripper pose of the recalled posture against that of the pattern's own
    label (no joint offsets on either side). On the ideal robot these are the physical errors; on a true one
    they leave out where its arm offsets put the gripper for each IK branch (``scripts/measure_ik_heights.py``)."""
    T = rm.forward_kinematics(np.asarray(grasp_postures, dtype=float))
    L = rm.forward_kinematics(np.asarray(data['grasp_postures'], dtype=float))
    abs_err = np.abs(T[:, :3, 3] - L[:, :3, 3])
    yaw_err = orientation_error(np.arctan2(T[:, 1, 0], T[:, 0, 0]), np.arctan2(L[:, 1, 0], L[:, 0, 0]))
    return abs_err, yaw_err


def summarise(abs_err, yaw_err, ok):
    return {'error_x_mm': float(abs_err[:, 0].mean() * 1e3), 'error_y_mm': float(abs_err[:, 1].mean() * 1e3),
            'error_z_mm': float(abs_err[:, 2].mean() * 1e3),
            'orientation_error_deg': float(np.degrees(yaw_err).mean()),
            'graspable_fraction': float(ok.mean())}


def _timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t


def evaluate(train_seed=0, test_seed=0, n_patterns=PAPER_PATTERNS, n_test=PAPER_TEST_PATTERNS, units=160,
             components=None, mode=MODE, camera='fixed', gmr_components=32, mlp_hidden=(100,), models=MODEL_NAMES,
             latency_queries=50, progress=True, outputs_prefix=None, gaze='analytic', robot_seed='ideal',
             foveation_model=None, offset_inputs=False, region=FOVEATION_REGION, shape_shares=False,
             shape_redness=SHAPE_REDNESS, gaze_input='reported', second_solution=SECOND_SOLUTION,
             grasp_height=GRASP_HEIGHT, precise_region=None, min_variance=None, graspability='physics', jobs=None,
             gripper_opening_m=None):
    """eval_grasp's report; ``components`` and ``min_variance`` left None are chosen by held-out likelihood
    (:func:`fit_model`)."""
    camera = resolve_camera(camera, gaze)
    grasp_height = resolve_grasp_height(grasp_height, robot_seed)
    if gaze == 'learned':
        foveation_model = foveation_model_path(foveation_model, robot_seed)
    where = dict(gaze=gaze, robot_seed=robot_seed, foveation_model=foveation_model, region=region, progress=progress,
                 shape_redness=shape_redness, second_solution=second_solution, grasp_height=grasp_height,
                 precise_region=precise_region, jobs=jobs)
    train, train_path = patterns(None, n_patterns, train_seed, 'train', mode, camera, **where)
    test, test_path = patterns(None, n_test, test_seed, 'test', mode, camera, **where)
    if gaze_input != 'reported':
        if gaze != 'learned':
            raise ValueError(f'--gaze-input {gaze_input} needs --gaze learned (only the foveation leaves an offset)')
        controller = load_foveation_model(foveation_model)
        train, test = (with_gaze_input(d, gaze_input, controller) for d in (train, test))
    if units > len(train['grasp_postures']):   # as train_grasp: no more units than patterns
        print(f'eval_grasp: only {len(train["grasp_postures"])} training patterns, using as many units',
              file=sys.stderr)
        units = len(train['grasp_postures'])
    results = evaluate_data(train, test, train_seed, units, components, gmr_components, mlp_hidden, models,
                            latency_queries, progress, outputs_prefix=outputs_prefix, offset_inputs=offset_inputs,
                            shape_shares=shape_shares, gaze_input=gaze_input,
                            fixation_controller=controller if gaze_input == 'controller' else None,
                            min_variance=min_variance, graspability=graspability, jobs=jobs, test_seed=test_seed,
                            gripper_opening_m=gripper_opening_m)
    if 'abstract_rnn' in results:
        components = results['abstract_rnn']['n_principal']
        min_variance = results['abstract_rnn']['min_variance']
    files = {}
    if outputs_prefix is not None and 'abstract_rnn' in results:
        files = {'model_file': outputs_prefix + '_eye_arm_model.npz',
                 'coded_patterns_file': outputs_prefix + '_coded_patterns.npz'}
    return {'train_seed': train_seed, 'test_seed': test_seed, 'patterns': int(len(train['grasp_postures'])),
            'test_patterns': int(len(test['grasp_postures'])), 'units': units, 'components': components,
            'principal_directions': components,
            'min_variance': min_variance,
            'mode': mode, 'camera': camera, 'gmr_components': gmr_components, 'mlp_hidden': list(mlp_hidden),
            'train_file': str(train_path), 'test_file': str(test_path), 'models': results, 'paper': PAPER,
            'gaze': gaze, 'robot_seed': parse_robot(robot_seed).name,
            'offset_inputs': bool(offset_inputs), 'shape_values': 'shares' if shape_shares else 'sums',
            'shape_redness': shape_redness, 'gaze_input': gaze_input, 'second_solution': second_solution,
            'grasp_height': grasp_height, 'graspability': graspability,
            'gripper_opening_mm': 2e3 * config.GRIPPER_OPEN if gripper_opening_m is None else 1e3 * gripper_opening_m,
            **learned_info(train, test, foveation_model), **files}


def learned_info(train, test, foveation_model):
    """The learned gaze's part of the report: the foveation model, region and failures per split."""
    if str(train.get('gaze', 'analytic')) != 'learned':
        return {}
    failures = {name: int(d['foveation_failures']) for name, d in (('train', train), ('test', test))}
    saccades = np.concatenate([train['saccades'][train['executed']], test['saccades'][test['executed']]])
    precise = float(train['precise_region']) if 'precise_region' in train else float('nan')
    return {'foveation_model': str(foveation_model), 'foveation_region': float(train['foveation_region']),
            'precise_region': None if np.isnan(precise) else precise,
            'foveation_failures': failures,
            'foveation_placements': {'train': int(train['placements']), 'test': int(test['placements'])},
            'mean_saccades': float(np.mean(saccades)),
            'skipped': {'train': json.loads(str(train['skipped'])), 'test': json.loads(str(test['skipped']))}}


def evaluate_data(train, test, train_seed=0, units=160, components=None, gmr_components=32, mlp_hidden=(100,),
                  models=MODEL_NAMES, latency_queries=50, progress=True, outputs_prefix=None, min_variance=None,
                  graspability='physics', jobs=None, test_seed=0, gripper_opening_m=None, **model_params):
    """Fit every model on the ``train`` data dict and score it on ``test``; {name: measures}. The abstract
    RNN's ``components`` and ``min_variance`` left None are chosen by held-out likelihood on ``train``.

    With ``outputs_prefix``, the fitted eye-arm model goes to ``<prefix>_eye_arm_model.npz`` and the coded
    training patterns, test queries and their recalls to ``<prefix>_coded_patterns.npz`` (for eyehand_report's
    picture of the units over the patterns)."""
    rng = generator(train_seed, 'init')
    results = {}
    steps = tqdm(total=len(models), desc='eval_grasp: fit + recall', unit='model', disable=not progress,
                 file=sys.stderr)
    model, fit_s = _timed(fit_model, EyeArmModel(units, random_state=rng, **model_params), train, train_seed,
                          components, min_variance)
    coder = model.coder_
    offsets = model.offset_inputs
    X = coder.encode(pattern_variables(train, offsets), train['shape'])
    Q = coder.encode_inputs(test['pan_tilt'], test['shape'], test['target_offset'] if offsets else None)
    fitted = {'abstract_rnn': (model.rnn_, fit_s)}
    makers = {'lut': lambda: LookUpTable(coder.input_columns),
              'gmr': lambda: GaussianMixtureRegression(coder.input_columns, n_components=gmr_components,
                                                       random_state=rng),
              'mlp': lambda: MLPBaseline(coder.input_columns, hidden_layer_sizes=tuple(mlp_hidden),
                                         random_state=rng)}
    if graspability not in GRASPABILITY:
        raise ValueError(f'graspability must be one of {GRASPABILITY}, got {graspability!r}')
    geometry = GraspabilityModel() if gripper_opening_m is None else GraspabilityModel(0.5 * gripper_opening_m)
    extra = {}
    for name in models:
        if name not in fitted:
            fitted[name] = _timed(makers[name]().fit, X)
        estimator, fit_s = fitted[name]
        outputs, recall_s = _timed(estimator.predict, Q)
        pre, grasp = angles_to_postures(coder.decode_angles(outputs))
        abs_err, yaw_err, geometric = grasp_errors(grasp, test, geometry)
        if graspability == 'physics':
            ok, lift = physics_graspable(pre, grasp, test, seed=test_seed, jobs=jobs, opening_m=gripper_opening_m)
        else:
            ok, lift = geometric, None
        pre_err = np.linalg.norm(physical_pose(pre, test)[:, :3, 3] - test['grasp_position']
                                 - [0.0, 0.0, 0.06], axis=1)
        results[name] = summarise(abs_err, yaw_err, ok)
        results[name]['graspable_geometric'] = float(geometric.mean())
        k_err, k_yaw = kinematic_errors(grasp, test)
        results[name].update({'kinematic_' + k: v for k, v in summarise(k_err, k_yaw, ok).items()
                              if k != 'graspable_fraction'})
        # batch latency: the whole test set in one call, decoding included
        results[name].update(recall_ms_per_query=recall_s * 1e3 / len(Q), fit_seconds=fit_s,
                             pre_grasp_position_error_mm=float(pre_err.mean() * 1e3),
                             max_position_error_mm=float(np.linalg.norm(abs_err, axis=1).max() * 1e3))
        # per test pattern, for eyehand_report's error histograms
        results[name]['per_pattern'] = {'error_x_mm': (abs_err[:, 0] * 1e3).tolist(),
                                        'error_y_mm': (abs_err[:, 1] * 1e3).tolist(),
                                        'error_z_mm': (abs_err[:, 2] * 1e3).tolist(),
                                        'orientation_error_deg': np.degrees(yaw_err).tolist(),
                                        'graspable': [bool(v) for v in ok],
                                        'graspable_geometric': [bool(v) for v in geometric]}
        if lift is not None:
            results[name]['per_pattern']['lift_mm'] = (lift * 1e3).tolist()
        steps.update(1)
    steps.close()
    if 'abstract_rnn' in results:
        n = min(latency_queries, len(Q))
        t = time.perf_counter()
        for i in range(n):
            model.recall(test['pan_tilt'][i:i + 1], test['shape'][i:i + 1],
                         test['target_offset'][i:i + 1] if offsets else None)
        results['abstract_rnn']['recall_ms_single_query'] = (time.perf_counter() - t) * 1e3 / n
        outputs, distance, unit = model.rnn_.recall(Q)
        if outputs_prefix is not None:
            model.save(outputs_prefix + '_eye_arm_model.npz')
            save_npz(outputs_prefix + '_coded_patterns.npz', 'coded_patterns', 1, train=X.astype(np.float32),
                     queries=np.asarray(Q, dtype=np.float32), outputs=np.asarray(outputs, dtype=np.float32),
                     units=np.asarray(unit, dtype=np.int32), input_columns=np.asarray(coder.input_columns))
        extra['abstract_rnn'] = {'n_principal': int(model.n_principal), 'min_variance': float(model.min_variance),
                                 'complexity_selection': model.complexity_selection_,
                                 'units_used_in_test': int(len(np.unique(unit))),
                                 'em_iterations': int(model.rnn_.mixture_.n_iter_),
                                 'em_converged': bool(model.rnn_.mixture_.converged_),
                                 'final_log_likelihood': float(model.rnn_.mixture_.log_likelihoods_[-1])}
    for name, more in extra.items():
        results[name].update(more)
    return results


def format_table(report):
    cols = ('error_x_mm', 'error_y_mm', 'error_z_mm', 'orientation_error_deg', 'graspable_fraction',
            'recall_ms_per_query', 'fit_seconds')
    head = f'{"model":<22}{"x mm":>8}{"y mm":>8}{"z mm":>8}{"yaw deg":>9}{"grasp %":>9}{"ms/query":>10}{"fit s":>8}'
    lines = [head, '-' * len(head)]

    def fmt(row, c):
        v = row.get(c)
        if v is None:
            return '-'
        return f'{100 * v:.1f}' if c == 'graspable_fraction' else f'{v:.2f}' if c != 'fit_seconds' else f'{v:.1f}'
    widths = (8, 8, 8, 9, 9, 10, 8)
    for name, row in report['models'].items():
        lines.append(f'{name:<22}' + ''.join(f'{fmt(row, c):>{w}}' for c, w in zip(cols, widths)))
    for name, row in report['paper'].items():
        lines.append(f'{"paper " + name:<22}' + ''.join(f'{fmt(row, c):>{w}}' for c, w in zip(cols, widths)))
    if str(report.get('robot_seed', 'ideal')) != 'ideal':
        lines.append('as the paper could measure them (the nominal kinematic model, recall against label):')
        for name, row in report['models'].items():
            lines.append(f'{name:<22}' + ''.join(f'{fmt(row, "kinematic_" + c):>{w}}' for c, w in zip(cols[:4], widths)))
    return '\n'.join(lines)


def sweep_task(options, robot):
    """One robot's eval_grasp report of a sweep (its own foveation controller, trained first when missing)."""
    report = evaluate(robot_seed=robot, progress=False, **options)
    for row in report['models'].values():
        row.pop('per_pattern', None)
    return report


def sweep_main(args, robots, options, argv, prog):
    import functools
    return sweep.main(prog, functools.partial(sweep_task, options), robots, args.scheduler, args.json, argv,
                      lambda robot, report: f'robot {robot}:\n{format_table(report)}', train_seed=args.train_seed,
                      test_seed=args.test_seed)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='eval_grasp', description=__doc__.split('\n\n')[0])
    parser.add_argument('--train-seed', type=int, default=0)
    parser.add_argument('--test-seed', type=int, default=0)
    parser.add_argument('--patterns', type=int, default=PAPER_PATTERNS, help='training patterns')
    parser.add_argument('--test-patterns', type=int, default=PAPER_TEST_PATTERNS)
    parser.add_argument('--units', type=int, default=UNITS, help=f'abstract RNN units (default {UNITS}; the paper: 160)')
    add_complexity_arguments(parser)
    add_mode_arguments(parser)
    parser.add_argument('--graspability', choices=GRASPABILITY, default='physics',
                        help="how 'graspable' is judged: 'physics' (default: the recalled postures executed on the "
                             "true arm in PyBullet close on the brick, lift it 5 cm and hold it 1 s) or 'geometric' "
                             "(the closing-line rule, also reported as graspable_geometric)")
    parser.add_argument('--gripper-opening-mm', type=float, default=None,
                        help=f'the gripper opening graspability is judged with (default {2e3 * config.GRIPPER_OPEN:g}, '
                             "the robot's; the patterns are made with the robot's: an ablation, e.g. 60 for the "
                             'wider gripper of earlier versions)')
    parser.add_argument('--camera', choices=CAMERAS, default=None,
                        help="'fixed' (default with the analytic gaze) or 'foveated' (the learned gaze's only one)")
    add_gaze_arguments(parser, robot_seeds=sweep.robot_seeds_arg)
    parser.add_argument('--offset-inputs', action='store_true',
                        help="learned gaze: the target's remaining offset in both input images as model inputs")
    add_shape_values_argument(parser)
    add_gaze_input_argument(parser)
    sweep.add_sweep_arguments(parser)
    parser.add_argument('--gmr-components', type=int, default=32)
    parser.add_argument('--mlp-hidden', type=int, nargs='+', default=[100])
    parser.add_argument('--models', nargs='+', choices=MODEL_NAMES, default=list(MODEL_NAMES))
    parser.add_argument('--json', default=None, help='write the report here (atomically)')
    args = parser.parse_args(argv)
    check_gaze_arguments(parser, args)
    args.gaze_input = resolve_gaze_input(args.gaze_input, args.gaze)
    if args.gaze_input != 'reported' and args.gaze != 'learned':
        parser.error(f'--gaze-input {args.gaze_input} needs --gaze learned (only the foveation leaves an offset)')
    if args.offset_inputs and args.gaze != 'learned':
        parser.error('--offset-inputs needs --gaze learned (only the foveation leaves an offset)')
    robots = args.robot_seed
    options = dict(train_seed=args.train_seed, test_seed=args.test_seed, n_patterns=args.patterns,
                   n_test=args.test_patterns, units=args.units, components=args.principal_directions, mode=args.mode,
                   camera=args.camera, gmr_components=args.gmr_components, mlp_hidden=args.mlp_hidden,
                   models=args.models, gaze=args.gaze, foveation_model=args.foveation_model,
                   offset_inputs=args.offset_inputs, region=args.foveation_region,
                   shape_shares=args.shape_values == 'shares', shape_redness=args.shape_redness,
                   gaze_input=args.gaze_input, second_solution=args.second_solution, grasp_height=args.grasp_height,
                   precise_region=args.precise_region, min_variance=args.min_variance, graspability=args.graspability,
                   jobs=1 if args.scheduler else args.jobs,
                   gripper_opening_m=None if args.gripper_opening_mm is None else 1e-3 * args.gripper_opening_mm)
    if len(robots) > 1 or args.scheduler:
        if args.foveation_model:
            parser.error("a sweep over robots uses each robot's own foveation controller: leave out "
                         '--foveation-model')
        return sweep_main(args, robots, options, argv, parser.prog)
    args.robot_seed = robots[0]
    if args.gaze == 'learned':
        try:
            args.foveation_model = options['foveation_model'] = foveation_model_path(args.foveation_model,
                                                                                     args.robot_seed)
            load_foveation_model(args.foveation_model)
        except ModelFileError as exc:
            print(f'eval_grasp: {exc}', file=sys.stderr)
            return 2
    try:
        report = evaluate(robot_seed=args.robot_seed, outputs_prefix=os.path.splitext(args.json)[0] if args.json
                          else None, **options)
    except ModelFileError as exc:   # a damaged cached patterns file: one line, not a traceback
        print(f'eval_grasp: {exc} (delete it and it is collected again)', file=sys.stderr)
        return 2
    print(f'gaze {report["gaze"]}, robot {report["robot_seed"]}, camera {report["camera"]}'
          + (f', offset inputs' if report['offset_inputs'] else '') + f', shape values {report["shape_values"]}, {report["shape_redness"]} redness, gaze input {report["gaze_input"]}, '
             f'second solution {report["second_solution"]}, grasp height {report["grasp_height"]}'
          + (f', foveation to {100 * report["foveation_region"]:g}%'
             + (f' and on to {100 * report["precise_region"]:g}%' if report.get('precise_region') else '')
             + f' with {report["foveation_model"]}: '
             f'{report["mean_saccades"]:.2f} saccades, failed placements {report["foveation_failures"]}'
             if 'foveation_failures' in report else ''))
    print(format_table(report))
    if report['models'].get('abstract_rnn', {}).get('complexity_selection'):
        print('abstract RNN: ' + format_selection(report['models']['abstract_rnn']['complexity_selection']))
    if args.json:
        report['provenance'] = provenance(argv, prog=parser.prog, robot_seed=report['robot_seed'],
                                          train_seed=args.train_seed, test_seed=args.test_seed)
        save_json(args.json, report)
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
