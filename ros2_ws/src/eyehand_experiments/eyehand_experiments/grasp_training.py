"""train_grasp: fit the eye-arm model (Neural Gas + mixture of PPCA) and save it.

The training patterns are read from ``--data`` or, by default, from the
cached file for (``--seed``, ``--patterns``, ``--mode``, ``--camera``) under
``data/``, collected first when missing.  Fitting draws from
``generator(seed, 'init')``.  ``--gaze learned`` / ``--robot-seed S`` /
``--foveation-model PATH`` select (and collect when missing) the learned-gaze
patterns of a true robot (:mod:`eyehand_experiments.grasp_collection`);
``--offset-inputs`` fits a model that takes the target's remaining image
offsets as inputs too.  ``--principal-directions`` and ``--min-variance`` left out are
chosen by the likelihood of held-out placements' patterns
(:func:`eyehand_grasp.model.select_complexity`; placements drawn from
``generator(seed, 'validation')``).
"""
import argparse
import os
import sys
import time

from eyehand_common.io import ModelFileError
from eyehand_common.seeds import generator

from .grasp_collection import CAMERAS, PAPER_PATTERNS, foveation_model_path, load_foveation_model, resolve_camera
from .grasp_options import add_gaze_arguments, add_mode_arguments, check_gaze_arguments
from .pattern_files import load_patterns, patterns
from .grasp_evaluation import (UNITS, add_complexity_arguments, add_gaze_input_argument, add_shape_values_argument,
                              fit_model, format_selection, resolve_gaze_input)
from eyehand_grasp.fixation import with_gaze_input
from eyehand_grasp.model import EyeArmModel
from eyehand_grasp.paths import default_model_path


def train(data, units=160, components=None, seed=0, ng_steps_per_sample=20, em_max_iter=100, offset_inputs=False,
          shape_shares=False, gaze_input='reported', fixation_controller=None, min_variance=None):
    """The eye-arm model of ``data``; ``components`` and ``min_variance`` left None are chosen by held-out
    likelihood (:func:`fit_model`)."""
    model = EyeArmModel(units, ng_steps_per_sample=ng_steps_per_sample, em_max_iter=em_max_iter,
                        offset_inputs=offset_inputs, shape_shares=shape_shares, gaze_input=gaze_input,
                        fixation_controller=fixation_controller, random_state=generator(seed, 'init'))
    return fit_model(model, data, seed, components, min_variance)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='train_grasp', description=__doc__.split('\n\n')[0])
    parser.add_argument('--data', default=None, help='grasp_patterns file (default: cached collection, see --seed)')
    parser.add_argument('--seed', type=int, default=0, help='training-data seed and fitting seed')
    parser.add_argument('--patterns', type=int, default=PAPER_PATTERNS,
                        help='patterns to collect when the data file is missing (small = fast)')
    add_mode_arguments(parser)
    parser.add_argument('--camera', choices=CAMERAS, default=None,
                        help="'fixed' (default with the analytic gaze) or 'foveated' (the learned gaze's only one)")
    add_gaze_arguments(parser)
    parser.add_argument('--offset-inputs', action='store_true',
                        help="learned gaze: the target's remaining offset in both input images as model inputs")
    add_shape_values_argument(parser)
    add_gaze_input_argument(parser)
    parser.add_argument('--units', type=int, default=UNITS, help=f'abstract RNN units (default {UNITS}; the paper: 160)')
    add_complexity_arguments(parser)
    parser.add_argument('--ng-steps-per-sample', type=int, default=20, help='Neural Gas steps = this x patterns')
    parser.add_argument('--em-max-iter', type=int, default=100)
    parser.add_argument('--output', '--model', dest='model', default=None,
                        help=f'output model file (default {default_model_path()})')
    args = parser.parse_args(argv)
    check_gaze_arguments(parser, args)
    if not args.data:
        args.gaze_input = resolve_gaze_input(args.gaze_input, args.gaze)
        if args.gaze_input != 'reported' and args.gaze != 'learned':
            parser.error(f'--gaze-input {args.gaze_input} needs --gaze learned (only the foveation leaves an offset)')
    controller = None
    if args.data:
        try:
            data, path = load_patterns(args.data), args.data
        except ModelFileError as exc:
            print(f'train_grasp: {exc}', file=sys.stderr)
            return 2
    else:
        try:
            if args.gaze == 'learned':
                args.foveation_model = foveation_model_path(args.foveation_model, args.robot_seed)
                load_foveation_model(args.foveation_model)
            data, path = patterns(None, args.patterns, args.seed, 'train', args.mode,
                                  resolve_camera(args.camera, args.gaze), gaze=args.gaze, robot_seed=args.robot_seed,
                                  foveation_model=args.foveation_model, region=args.foveation_region,
                                  shape_redness=args.shape_redness, second_solution=args.second_solution,
                                  grasp_height=args.grasp_height, precise_region=args.precise_region,
                                  jobs=args.jobs)
        except ModelFileError as exc:
            print(f'train_grasp: {exc}', file=sys.stderr)
            return 2
    if args.offset_inputs and 'target_offset' not in data:
        print(f'train_grasp: --offset-inputs needs learned-gaze patterns (--gaze learned); {path} has no target '
              f'offsets', file=sys.stderr)
        return 2
    robot = str(data['robot_seed']) if 'robot_seed' in data else 'ideal'
    if args.data:   # the patterns say their gaze, robot and foveation controller
        args.gaze_input = resolve_gaze_input(args.gaze_input, str(data['gaze']) if 'gaze' in data else 'analytic')
        recorded = str(data['foveation_model']) if 'foveation_model' in data else ''
        if not args.foveation_model and os.path.exists(recorded):
            args.foveation_model = recorded
    if args.gaze_input == 'controller':
        try:
            controller = load_foveation_model(args.foveation_model, robot)
            data = with_gaze_input(data, 'controller', controller)
        except (ModelFileError, ValueError) as exc:
            print(f'train_grasp: {exc}', file=sys.stderr)
            return 2
    n = len(data['grasp_postures'])
    units = min(args.units, n)
    if units < args.units:
        print(f'train_grasp: only {n} patterns, using {units} units', file=sys.stderr)
    start = time.perf_counter()
    model = train(data, units, args.principal_directions, args.seed, args.ng_steps_per_sample, args.em_max_iter,
                  args.offset_inputs, args.shape_values == 'shares', args.gaze_input, controller, args.min_variance)
    seconds = time.perf_counter() - start
    out = args.model or default_model_path(robot)
    model.save(out)
    mix = model.rnn_.mixture_
    if model.complexity_selection_:
        print(f'train_grasp: {format_selection(model.complexity_selection_)}')
    print(f'{out}: {units} units x {model.n_principal} principal directions, variance floor {model.min_variance:g}, '
          f'from {n} patterns ({path}), gaze input {args.gaze_input}; '
          f'fit {seconds:.1f} s, EM {mix.n_iter_} iterations, log-likelihood {mix.log_likelihoods_[-1]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
