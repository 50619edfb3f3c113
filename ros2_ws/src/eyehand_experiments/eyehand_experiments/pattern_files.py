"""The eye-arm patterns' files: their cache names under data/ (which settings and which foveation model made
them), saving and loading, and :func:`patterns`, which loads a cached file or collects it first
(:func:`eyehand_experiments.grasp_collection.collect_patterns`)."""
import os
import zlib

from eyehand_common.io import load_npz, save_npz
from eyehand_grasp.paths import default_patterns_path
from eyehand_grasp.shape_features import REDNESS_MODES

from eyehand_description import config

from .grasp_collection import (ARRAYS, FOVEATION_REGION, GRASP_HEIGHT, GRASP_HEIGHTS, KIND, MODE, PAPER_PATTERNS,
                               SECOND_SOLUTION, SECOND_SOLUTIONS, SHAPE_REDNESS, VERSION, collect_patterns,
                               foveation_model_path, load_foveation_model, parse_robot, resolve_camera,
                               resolve_grasp_height)


def file_tag(path):
    """8 hex digits of a file's CRC-32 (which foveation model made a learned-gaze patterns file)."""
    with open(path, 'rb') as f:
        return f'{zlib.crc32(f.read()):08x}'


def save_patterns(path, data):
    return save_npz(path, KIND, VERSION, **data)


def load_patterns(path):
    return load_npz(path, KIND, VERSION, required=ARRAYS + ('camera_mode', 'image_size', 'shape_threshold'))


def shape_suffix(shape_redness, second_solution=SECOND_SOLUTION, grasp_height=GRASP_HEIGHT):
    """The cache name's end: '' for the paper's absolute redness, stored second solution and IK grasp height
    (today's names), '_redtarget' for features normalised by the target's own redness, then '_second-executed'
    when the second IK solution was executed too, then '_touch' for grasps found by the guarded descent."""
    for name, value, choices in (('shape_redness', shape_redness, REDNESS_MODES),
                                 ('second_solution', second_solution, SECOND_SOLUTIONS),
                                 ('grasp_height', grasp_height, GRASP_HEIGHTS)):
        if value not in choices:
            raise ValueError(f'{name} must be one of {choices}, got {value!r}')
    return ('' if shape_redness == 'absolute' else '_red' + shape_redness) + \
        ('' if second_solution == 'stored' else '_second-' + second_solution) + \
        ('' if grasp_height == 'ik' else '_' + grasp_height)


def patterns_path(split, seed, n_patterns, mode=MODE, camera='fixed', gaze='analytic', robot_seed=None,
                  foveation_model=None, region=FOVEATION_REGION, shape_redness=SHAPE_REDNESS,
                  second_solution=SECOND_SOLUTION, grasp_height=GRASP_HEIGHT, precise_region=None):
    """The cache file of these settings (the learned gaze's names the foveation model file's CRC-32, shape
    features normalised by the target's redness end in '_redtarget')."""
    tag = None
    if gaze == 'learned':
        tag = file_tag(foveation_model_path(foveation_model, robot_seed))
        if float(region) != FOVEATION_REGION:
            tag += f'_c{float(region):g}'   # another centre region
        if precise_region is not None:
            tag += f'_p{float(precise_region):g}'
    return default_patterns_path(split, seed, n_patterns, mode, resolve_camera(camera, gaze), gaze,
                                 parse_robot(robot_seed).name, tag,
                                 shape_suffix(shape_redness, second_solution,
                                              resolve_grasp_height(grasp_height, robot_seed)))


def patterns(path=None, n_patterns=PAPER_PATTERNS, seed=0, split='train', mode=MODE, camera='fixed',
             image_size=config.IMAGE_SIZE, progress=True, gaze='analytic', robot_seed=None, foveation_model=None,
             region=FOVEATION_REGION, shape_redness=SHAPE_REDNESS, second_solution=SECOND_SOLUTION,
             grasp_height=GRASP_HEIGHT, precise_region=None, jobs=None):
    """Load the patterns file, collecting (and saving) it first when missing (``jobs`` processes).

    The learned gaze loads the foveation model first (ModelFileError, one line, when it is missing or bad)."""
    controller = None
    grasp_height = resolve_grasp_height(grasp_height, robot_seed)
    if gaze == 'learned':
        foveation_model = foveation_model_path(foveation_model, robot_seed)
        controller = load_foveation_model(foveation_model)
    path = path or patterns_path(split, seed, n_patterns, mode, camera, gaze, robot_seed, foveation_model, region,
                                 shape_redness, second_solution, grasp_height, precise_region)
    if os.path.exists(path):
        data = load_patterns(path)
        if tuple(data['image_size']) != tuple(image_size):
            raise ValueError(f'{path}: patterns of {tuple(int(v) for v in data["image_size"])} px images, asked for '
                             f'{tuple(image_size)}; delete the file or name another one')
        # files from before a setting was stored were made with the paper's choice of it
        for key, asked, before, what in (('shape_redness', shape_redness, 'absolute', 'shape features with {} redness'),
                                         ('second_solution', second_solution, 'stored', 'second IK solution {}'),
                                         ('grasp_height_mode', grasp_height, 'ik', 'grasp height {}')):
            found = str(data[key]) if key in data else before
            if found != asked:
                raise ValueError(f'{path}: {what.format(found)}, asked for {asked}; delete the file or name '
                                 f'another one')
        return data, path
    data = collect_patterns(n_patterns, seed, split, mode, camera, image_size, progress=progress, gaze=gaze,
                            robot_seed=robot_seed, foveation_controller=controller, foveation_model=foveation_model,
                            region=region, shape_redness=shape_redness, second_solution=second_solution,
                            grasp_height=grasp_height, precise_region=precise_region, jobs=jobs)
    save_patterns(path, data)
    return data, path
