"""``collect_grasp``: collect and save the eye-arm model's training or test patterns
(:mod:`eyehand_experiments.grasp_collection`: the paper's training cycle and its modes)."""
import argparse
import sys

from eyehand_description import config

from .grasp_collection import (CAMERAS, PAPER_PATTERNS, PAPER_TEST_PATTERNS, SPLITS, collect_patterns,
                               foveation_model_path, load_foveation_model, resolve_camera)
from .grasp_options import add_gaze_arguments, add_mode_arguments, check_gaze_arguments
from .pattern_files import patterns_path, save_patterns


def main(argv=None):
    from eyehand_common.io import ModelFileError
    from . import grasp_collection
    parser = argparse.ArgumentParser(prog='collect_grasp', description=grasp_collection.__doc__.split('\n\n')[0])
    parser.add_argument('--split', choices=tuple(SPLITS), default='train',
                        help="'train' or 'test' (independent seed streams)")
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--patterns', type=int, default=None,
                        help=f'number of patterns (default {PAPER_PATTERNS} for train, {PAPER_TEST_PATTERNS} for test)')
    add_mode_arguments(parser)
    parser.add_argument('--camera', choices=CAMERAS, default=None,
                        help="'fixed' (default with the analytic gaze) or 'foveated' (the learned gaze's only one)")
    parser.add_argument('--image-size', type=int, nargs=2, default=list(config.IMAGE_SIZE), metavar=('W', 'H'))
    add_gaze_arguments(parser)
    parser.add_argument('--output', default=None, help='npz file (default under data/, $EYEHAND_DATA_DIR overrides)')
    args = parser.parse_args(argv)
    check_gaze_arguments(parser, args)
    n = args.patterns or (PAPER_PATTERNS if args.split == 'train' else PAPER_TEST_PATTERNS)
    camera = resolve_camera(args.camera, args.gaze)
    try:
        controller = None
        fov_path = None
        if args.gaze == 'learned':
            fov_path = foveation_model_path(args.foveation_model, args.robot_seed)
            controller = load_foveation_model(fov_path)
        path = args.output or patterns_path(args.split, args.seed, n, args.mode, camera, args.gaze, args.robot_seed,
                                            fov_path, args.foveation_region, args.shape_redness, args.second_solution,
                                            args.grasp_height, args.precise_region)
        data = collect_patterns(n, args.seed, args.split, args.mode, camera, tuple(args.image_size), gaze=args.gaze,
                                robot_seed=args.robot_seed, foveation_controller=controller,
                                foveation_model=fov_path if args.gaze == 'learned' else None,
                                region=args.foveation_region, shape_redness=args.shape_redness,
                                second_solution=args.second_solution, grasp_height=args.grasp_height,
                                precise_region=args.precise_region, jobs=args.jobs)
    except (ModelFileError, ValueError, RuntimeError) as exc:
        print(f'collect_grasp: {exc}', file=sys.stderr)
        return 2
    save_patterns(path, data)
    print(f'{path}: {n} patterns from {int(data["placements"])} placements, skipped {data["skipped"]}, '
          f'{float(data["seconds"]):.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
