"""The command-line options that collect_grasp, train_grasp and eval_grasp share: the gaze and robot, the
shape features, the second solution and the grasp height (:func:`add_gaze_arguments`), the mode and the
worker processes (:func:`add_mode_arguments`)."""
import argparse

from eyehand_description import config
from eyehand_foveation.saccade import PRECISE_REGION, PRECISE_SACCADES
from eyehand_grasp.paths import default_foveation_model_path
from eyehand_grasp.shape_features import REDNESS_MODES
from eyehand_sim.true_robot import robot_seed_arg

from .grasp_collection import FOVEATION_REGION, GAZES, GRASP_HEIGHT, GRASP_HEIGHTS, MODE, MODES, SECOND_SOLUTIONS


def add_gaze_arguments(parser, robot_seeds=None):
    """--gaze, --robot-seed and --foveation-model (collect_grasp, train_grasp, eval_grasp); ``robot_seeds``: the
    argparse type of a --robot-seed that takes several robots (eval_grasp's sweep), a list then."""
    parser.add_argument('--gaze', choices=GAZES, default='learned',
                        help="where the patterns' pan/tilt come from: 'learned' (default: the robot's trained "
                             "foveation controller foveates the brick to the 0.25%% criterion; the pan/tilt it ends "
                             "at, the paper's Discussion) or 'analytic' (the nominal camera model's gaze at the "
                             "brick, the paper's training)")
    parser.add_argument('--robot-seed', type=robot_seeds if robot_seeds else robot_seed_arg,
                        default=[config.DEFAULT_ROBOT_SEED] if robot_seeds else config.DEFAULT_ROBOT_SEED,
                        help="the simulated robot: the seed of a true robot (default "
                             f"{config.DEFAULT_ROBOT_SEED}) or 'ideal' (the nominal model)"
                             + ("; a range A-B or a list A,B,C runs one evaluation per robot (a sweep)"
                                if robot_seeds else ''))
    parser.add_argument('--foveation-model', default=None,
                        help='foveation controller of the learned gaze (default: the one learned on the robot, '
                             f'{default_foveation_model_path("S")}, trained first when missing)')
    parser.add_argument('--foveation-region', type=region_arg, default=FOVEATION_REGION,
                        help='centre region the learned gaze foveates to, a fraction of the input image area '
                             f'(default {FOVEATION_REGION:g}, the paper\'s tighter criterion)')
    parser.add_argument('--precise-region', type=precise_region_arg, default=PRECISE_REGION,
                        help='the learned gaze foveates on towards this smaller centre region before the pattern is '
                             f'taken (at most {PRECISE_SACCADES} more saccades; default {PRECISE_REGION:g}; the '
                             "grasp node's foveation_node precise_region must match), 'none': stop at the centre "
                             'region (the paper)')
    parser.add_argument('--shape-redness', choices=REDNESS_MODES, default='target',
                        help="shape features: 'target' (default: the colour image normalised by the target's own "
                             "level, so a scene's brightness does not change them) or 'absolute' (the paper's)")
    parser.add_argument('--second-solution', choices=SECOND_SOLUTIONS, default='executed',
                        help="the placement's second IK solution: 'executed' too (default: the brick released where "
                             "its gripper is and viewed again; on a true robot an unexecuted one misses the brick by "
                             "a few mm) or 'stored' with the first one's view, not executed (the paper, which saved "
                             "the time)")
    parser.add_argument('--grasp-height', choices=GRASP_HEIGHTS, default=GRASP_HEIGHT,
                        help="the executed grasp postures: 'ik' (default: the IK posture at the nominal grasp height, "
                             "the paper), 'descent' (a guarded descent in physics: the arm lowers the held brick from "
                             "10 mm above that height until its joints' effort estimates, with their noise, feel the "
                             "table; the posture there is the label) or 'touch' (an oracle, off by default: the same "
                             "descent without motion, force or noise, the simulator's collision query saying where "
                             "the held brick touches the table, at 0.1 mm)")


def add_mode_arguments(parser):
    """--mode and --jobs (collect_grasp, train_grasp, eval_grasp)."""
    parser.add_argument('--mode', choices=MODES, default=MODE,
                        help="how the patterns are made: 'physical' (default: the paper's training cycle in physics, "
                             "the brick carried down, let go and looked at where it lies), 'fast' (the brick "
                             "teleported to where the gripper is, the sequence checked against the true scene: a "
                             "shortcut, off by default) or 'faithful' (the sequence in physics, the brick then put "
                             "back where the labels say)")
    parser.add_argument('--jobs', type=int, default=None,
                        help='worker processes collecting the patterns (default: every core); the patterns are the '
                             'same for any number')


def check_gaze_arguments(parser, args):
    """parser.error when --precise-region is not smaller than --foveation-region."""
    if args.precise_region is not None and args.precise_region >= args.foveation_region:
        parser.error(f'--precise-region ({args.precise_region:g}) must be smaller than --foveation-region '
                     f'({args.foveation_region:g}), or none')


def region_arg(text):
    try:
        value = float(text)
    except ValueError:
        value = float('nan')
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f'the centre region is a fraction in (0, 1], got {text!r}')
    return value


def precise_region_arg(text):
    """--precise-region: a fraction in (0, 1) or 'none'."""
    if text.strip().lower() in ('none', 'off', '0'):
        return None
    return region_arg(text)
