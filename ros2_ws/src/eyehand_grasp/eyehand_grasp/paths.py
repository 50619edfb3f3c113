"""Default file locations: ``data/`` at the repository root, ``$EYEHAND_DATA_DIR`` overrides."""
import os
from pathlib import Path


def data_dir():
    env = os.environ.get('EYEHAND_DATA_DIR')
    if env:
        return Path(env)
    # source checkout: <repo>/ros2_ws/src/eyehand_grasp/eyehand_grasp/paths.py
    here = Path(__file__).resolve()
    if len(here.parents) > 4 and here.parents[3].name == 'ros2_ws':
        return here.parents[4] / 'data'
    return Path.cwd() / 'data'


def default_model_path():
    return data_dir() / 'eye_arm_model.npz'


def default_foveation_model_path():
    """The foveation controller the learned gaze uses by default (the one run_graph.sh trains)."""
    return data_dir() / 'graph' / 'foveation_controller.npz'


def default_patterns_path(split, seed, n_patterns, mode='fast', camera='fixed', gaze='analytic', robot='ideal',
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
