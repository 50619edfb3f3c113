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


def default_patterns_path(split, seed, n_patterns, mode='fast', camera='fixed'):
    return data_dir() / f'grasp_patterns_{split}_s{seed}_n{n_patterns}_{mode}_{camera}.npz'
