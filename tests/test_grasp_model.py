"""EyeArmModel and the evaluation measures on a small set.

The patterns come from the real collection code (IK, gaze, coding); only the
image is drawn by a small projective renderer of the brick (``DrawnBrick``),
so that a few hundred patterns take a second instead of a minute of PyBullet.
"""
import math

import cv2
import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from eyehand_common.io import ModelFileError
from eyehand_experiments.grasp_collection import collect_patterns
from eyehand_experiments.grasp_evaluation import add_complexity_arguments, evaluate_data, format_table, PAPER
from eyehand_grasp.model import EyeArmModel, pattern_rows, select_complexity, validation_split
from eyehand_description import config
from eyehand_sim.camera_model import StereoHead


class DrawnBrick:
    """The parts of eyehand_sim.world.World the fast collection uses, with the brick drawn by cv2."""

    def __init__(self, image_size=config.IMAGE_SIZE):
        self.head = StereoHead(*image_size)
        self.pan = self.tilt = 0.0

    def place_brick(self, x, y, yaw):
        self.brick = (x, y, yaw)

    def set_joints(self, positions):
        pass

    def set_pan_tilt(self, pan, tilt):
        self.pan, self.tilt = pan, tilt

    def path_collides(self, q_from, q_to):
        return False

    def render(self, eye, size, scale=2):
        x, y, yaw = self.brick
        length, width, height = config.BRICK_SIZE
        c, s = math.cos(yaw), math.sin(yaw)
        corners = [[x + c * a * length / 2 - s * b * width / 2, y + s * a * length / 2 + c * b * width / 2, z]
                   for z in (0.0, height) for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
        uv, _ = self.head.with_size(*size).project(np.array(corners), self.pan, self.tilt, eye)
        image = np.full((size[1] * scale, size[0] * scale, 3), 140, np.uint8)
        px = (uv * scale).astype(np.int32)
        for i in range(4):
            j = (i + 1) % 4
            cv2.fillConvexPoly(image, np.array([px[i], px[j], px[4 + j], px[4 + i]]), (150, 10, 10))
        cv2.fillConvexPoly(image, px[4:], (215, 15, 15))
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


@pytest.fixture(scope='module')
def small_sets():
    train = collect_patterns(600, seed=0, split='train', mode='fast', world=DrawnBrick(), progress=False)
    test = collect_patterns(60, seed=0, split='test', mode='fast', world=DrawnBrick(), progress=False)
    return train, test


def test_small_fit_and_recall_beats_the_look_up_table(small_sets):
    train, test = small_sets
    results = evaluate_data(train, test, units=60, models=('abstract_rnn', 'lut'), progress=False,
                            ng_steps_per_sample=10)
    print(format_table({'models': results, 'paper': PAPER}))
    rnn, lut = results['abstract_rnn'], results['lut']
    # with 600 patterns the table is sparse: the RNN's interpolation wins on position and graspability
    # (orientation needs more units, see the paper-scale evaluation)
    for key in ('error_x_mm', 'error_y_mm'):
        assert rnn[key] < 0.6 * lut[key], key
    assert rnn['graspable_fraction'] > lut['graspable_fraction'] + 0.1
    assert rnn['graspable_fraction'] > 0.75
    # on the ideal robot the paper's kinematic measure (nominal model, recall against label) is the physical one
    for key in ('error_x_mm', 'error_y_mm', 'error_z_mm', 'orientation_error_deg'):
        assert rnn['kinematic_' + key] == pytest.approx(rnn[key], abs=1e-6), key


def test_predict_postures_save_load_and_image_checks(small_sets, tmp_path):
    train, test = small_sets
    model = EyeArmModel(n_units=20, ng_steps_per_sample=5, random_state=0).fit(train)
    world = DrawnBrick()
    x, y, z, yaw = test['brick_pose'][0]
    world.place_brick(x, y, yaw)
    world.set_pan_tilt(*world.head.gaze_at((0.0, -0.225, 0.0))[:2])  # the fixed collection direction
    image = world.render('left', config.IMAGE_SIZE)
    pan, tilt = test['pan_tilt'][0]
    pre, grasp, distance, unit = model.predict_postures(pan, tilt, image)
    assert pre.shape == (6,) and grasp.shape == (6,) and 0 <= unit < 20 and np.isfinite(distance)
    batch = model.recall(test['pan_tilt'][:1], test['shape'][:1])
    assert np.allclose(batch[1][0], grasp)
    path = model.save(tmp_path / 'm.npz')
    again = EyeArmModel.load(path)
    assert again.camera_mode == 'fixed'
    assert np.allclose(again.predict_postures(pan, tilt, image)[1], grasp)
    with pytest.raises(ValueError, match='160 x 120 px, the model was trained on 320 x 240'):
        model.predict_postures(pan, tilt, image[::2, ::2])
    with pytest.raises(ModelFileError, match='m.npz'):
        from eyehand_experiments.pattern_files import load_patterns
        load_patterns(path)
    with pytest.raises(NotFittedError):
        EyeArmModel().predict_postures(0.0, 0.0, image)


def _tiny_controller():
    from eyehand_foveation.controller import FoveationController
    from eyehand_experiments.foveation_collection import make_geometry
    _, sv = make_geometry()
    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 6)) * [0.3, 0.3, 0.02, 40, 40, 30] + [0, -0.6, 0.1, 128, 128, 96]
    y = np.stack([-0.002 * (X[:, 3] - 128), 0.002 * (X[:, 5] - 96), np.zeros(len(X))], axis=1)
    return FoveationController(vergence_geometry=sv, n_hidden=5, epochs=20, random_state=0).fit(X, y)


def test_a_model_on_the_controllers_fixation_estimate_carries_the_controller(small_sets, tmp_path):
    """gaze_input='controller': the model learns and is queried with the controller's fixation estimate, the
    same weights at training and at run time (saved in the model file)."""
    from eyehand_grasp.fixation import controller_fixation
    train, test = small_sets
    rng = np.random.default_rng(0)
    data = dict(train, target_offset=rng.normal(0, 3, (len(train['pan_tilt']), 4)),
                vergence=np.full(len(train['pan_tilt']), 0.1))
    controller = _tiny_controller()
    model = EyeArmModel(n_units=20, ng_steps_per_sample=5, gaze_input='controller', fixation_controller=controller,
                        random_state=0).fit(data)
    assert model.input_centre == tuple(controller.vergence_geometry_.centre)
    offsets, vergence = np.array([3.0, -2.0, 5.0, -2.0]), 0.12
    (pan, tilt), shape = test['pan_tilt'][0], test['shape'][0]
    estimate = controller_fixation(controller, [[pan, tilt]], [vergence], offsets[None])
    assert not np.allclose(estimate, [[pan, tilt]])
    expected = model.recall(estimate, shape[None])[1][0]
    world = DrawnBrick()
    x, y, z, yaw = test['brick_pose'][0]
    world.place_brick(x, y, yaw)
    world.set_pan_tilt(*world.head.gaze_at((0.0, -0.225, 0.0))[:2])
    image = world.render('left', config.IMAGE_SIZE)
    model.shape_of = lambda image, colour='red': shape   # the pattern's own shape values
    assert np.allclose(model.predict_postures(pan, tilt, image, offsets, vergence=vergence)[1], expected)
    with pytest.raises(ValueError, match='remaining offsets and the vergence'):
        model.predict_postures(pan, tilt, image)
    again = EyeArmModel.load(model.save(tmp_path / 'c.npz'))
    assert again.gaze_input == 'controller'
    assert np.allclose(again.gaze(pan, tilt, offsets, vergence), estimate)
    assert np.allclose(again.recall(again.gaze(pan, tilt, offsets, vergence), shape[None])[1][0], expected)
    # the model given the patterns' estimates already (eval_grasp, train_grasp) is the same model
    from eyehand_grasp.fixation import with_gaze_input
    same = EyeArmModel(n_units=20, ng_steps_per_sample=5, gaze_input='controller', fixation_controller=controller,
                       random_state=0).fit(with_gaze_input(data, 'controller', controller))
    assert np.allclose(same.recall(estimate, shape[None])[1][0], expected)
    # a reported-gaze model ignores offsets it does not use
    plain = EyeArmModel(n_units=20, ng_steps_per_sample=5, random_state=0).fit(train)
    assert plain.input_centre is None and np.allclose(plain.gaze(pan, tilt, offsets, vergence), [[pan, tilt]])


def test_the_validation_split_holds_out_whole_placements(small_sets):
    train, _ = small_sets
    fit, held = validation_split(train, 0.2, random_state=np.random.default_rng(1))
    place = np.asarray(train['placement'])
    assert set(place[fit]).isdisjoint(place[held])
    assert len(fit) + len(held) == len(place) and len(set(place[held])) == round(0.2 * len(set(place)))
    again = validation_split(train, 0.2, random_state=np.random.default_rng(1))
    assert np.array_equal(fit, again[0]) and np.array_equal(held, again[1])
    assert len(pattern_rows(train, held)['grasp_postures']) == len(held)


def test_select_complexity_takes_the_likeliest_candidate_on_held_out_placements(small_sets):
    train, _ = small_sets
    model = EyeArmModel(n_units=20, ng_steps_per_sample=5, em_max_iter=30, random_state=np.random.default_rng(2))
    # a variance floor of 1 (each dimension of the scaled patterns has variance 1 over all of them) spreads
    # every unit over the whole space: the held-out patterns are far less likely than under a floor of 1e-3
    chosen, table = select_complexity(model, train, {'n_principal': (2, 4), 'min_variance': (1e-3, 1.0)},
                                      random_state=np.random.default_rng(3))
    assert chosen['min_variance'] == 1e-3
    assert len(table) == 4 and not hasattr(model, 'rnn_')
    floors = {row['min_variance']: [] for row in table}
    for row in table:
        floors[row['min_variance']].append(row['validation_log_likelihood'])
    assert max(floors[1.0]) < min(floors[1e-3]) - 10
    best = max(table, key=lambda row: row['validation_log_likelihood'])
    assert chosen == {'n_principal': best['n_principal'], 'min_variance': best['min_variance']}
    # each entry is the held-out score of the candidate fitted on the other placements
    fit, held = validation_split(train, random_state=np.random.default_rng(3))
    again = EyeArmModel(n_units=20, ng_steps_per_sample=5, em_max_iter=30, random_state=np.random.default_rng(2),
                        **chosen).fit(pattern_rows(train, fit))
    assert again.score(pattern_rows(train, held)) == pytest.approx(best['validation_log_likelihood'], rel=1e-9)


def test_principal_directions_is_the_option_and_components_its_old_name():
    import argparse

    parser = argparse.ArgumentParser()
    add_complexity_arguments(parser)
    assert parser.parse_args(['--principal-directions', '3']).principal_directions == 3
    assert parser.parse_args(['--components', '2']).principal_directions == 2
    assert parser.parse_args([]).principal_directions is None


def test_evaluate_data_reports_the_chosen_complexity_and_keeps_a_given_one(small_sets):
    train, test = small_sets
    given = evaluate_data(train, test, units=20, components=3, min_variance=1e-4, models=('abstract_rnn',),
                          progress=False, ng_steps_per_sample=5)['abstract_rnn']
    assert (given['n_principal'], given['min_variance'], given['complexity_selection']) == (3, 1e-4, [])
    chosen = evaluate_data(train, test, units=20, components=3, models=('abstract_rnn',), progress=False,
                           ng_steps_per_sample=5)['abstract_rnn']
    table = chosen['complexity_selection']
    assert [row['min_variance'] for row in table] == [1e-4, 1e-3, 3e-3] and {r['n_principal'] for r in table} == {3}
    assert chosen['min_variance'] == max(table, key=lambda r: r['validation_log_likelihood'])['min_variance']
