"""Default file locations: ``data/`` at the repository root, ``$EYEHAND_DATA_DIR`` overrides."""
from eyehand_description import config
from eyehand_foveation.controller import data_dir, robot_dir
from eyehand_foveation.controller import default_model_path as foveation_model_path


def default_model_path(robot=config.DEFAULT_ROBOT_SEED):
    """The eye-arm model learned on ``robot``: ``robot_dir(robot)/eye_arm_model.npz``."""
    return robot_dir(robot) / 'eye_arm_model.npz'


def default_foveation_model_path(robot=config.DEFAULT_ROBOT_SEED):
    """The foveation controller the learned gaze of ``robot`` uses by default: the one learned on it
    (eyehand_foveation's default); for the ideal robot the one run_graph.sh trains (data/graph/)."""
    return data_dir() / 'graph' / 'foveation_controller.npz' if str(robot) == 'ideal' else foveation_model_path(robot)


def default_patterns_path(split, seed, n_patterns, mode='physical', camera='fixed', gaze='analytic', robot='ideal',
                          foveation_tag=None, suffix=''):
    """The cache file of a collection: today's name for the analytic gaze on the ideal robot; otherwise the
    gaze, the robot ('r' + seed) and, for the learned gaze, the foveation model file's tag in it as well;
    ``suffix`` (e.g. '_redtarget': shape features of another kind) last."""
    name = f'grasp_patterns_{split}_s{seed}_n{n_patterns}_{mode}_{camera}'
    if gaze != 'analytic' or str(robot) != 'ideal':
        name += f'_{gaze}_r{robot}'
    if foveation_tag:
        name += f'_f{foveation_tag}'
    name += suffix
    return data_dir() / f'{name}.npz'
