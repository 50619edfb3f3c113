"""Geometric path of the foveation controller: camera model, acceptance criterion, training, closed loop."""
import numpy as np
import pytest

from eyehand_common.io import ModelFileError, save_npz
from eyehand_experiments.foveation_collection import collect_geometric, evaluate_movements, make_geometry, target_view
from eyehand_foveation.controller import FoveationController
from eyehand_experiments.foveation_evaluation import evaluate, foveate_geometric
from eyehand_sim.camera_model import StereoHead


@pytest.fixture(scope='module')
def geometry():
    return make_geometry()


@pytest.fixture(scope='module')
def small_model():
    """A small controller trained quickly (40,000 movements, 800 epochs)."""
    _, sv = make_geometry()
    s = collect_geometric(40000, seed=11, progress=False)
    return FoveationController(n_hidden=30, epochs=800, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'])


def test_batched_geometry_matches_the_simulator_camera_model(geometry):
    geom, _ = geometry
    head = StereoHead()
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-0.4, 0.4, 20), rng.uniform(-0.4, 0.4, 20), rng.uniform(0, 0.05, 20)])
    for pan, tilt in ((0.0, 0.6), (0.3, 0.9), (-0.4, 0.75)):
        for eye in ('left', 'right'):
            ours, z = geom.project(points, pan, tilt, eye)
            theirs, front = head.project(points, pan, tilt, eye)
            assert front.all() and (z > 0).all()
            np.testing.assert_allclose(ours, theirs, atol=1e-9)
    p = np.array([0.1, -0.2, 0.02])
    np.testing.assert_allclose(geom.gaze_at(p), head.gaze_at(p), atol=1e-9)


def test_fixating_a_point_puts_it_at_the_centre_of_both_input_images(geometry):
    geom, sv = geometry
    p = np.array([0.2, 0.1, 0.015])
    pan, tilt, verg = geom.gaze_at(p)
    _, _, (xl, xr, yl, yr), visible = target_view(geom, sv, p[None], pan, tilt, verg)
    assert visible[0]
    np.testing.assert_allclose([xl[0], xr[0], yl[0], yr[0]], [128, 128, 96, 96], atol=1e-6)


def test_acceptance_criterion_needs_improvement_in_both_input_images(geometry):
    geom, sv = geometry
    fix = np.array([0.0, 0.0, 0.0])
    target = np.array([0.12, 0.08, 0.015])[None]
    pan, tilt, verg = (np.array([v]) for v in geom.gaze_at(fix))
    pt, tt, vt = geom.gaze_at(target[0])
    towards = evaluate_movements(geom, sv, target, pan, tilt, verg, pt - pan, tt - tilt, vt - verg)
    away = evaluate_movements(geom, sv, target, pan, tilt, verg, pan - pt, tilt - tt, verg - vt)
    assert towards[0][0] and not away[0][0]
    # The vergence target is the optimum after the movement, whatever vergence change was executed.
    wrong_verg = evaluate_movements(geom, sv, target, pan, tilt, verg, pt - pan, tt - tilt, np.array([0.0]))
    assert wrong_verg[2][0, 2] == pytest.approx(vt - verg[0], abs=1e-9)
    np.testing.assert_allclose(towards[2][0, :2], [pt - pan[0], tt - tilt[0]])
    # Target fixated by pan/tilt but at equal x right of centre in both input images (vergence too
    # strong): a further vergence increase improves the right image and worsens the left one -> rejected,
    # the right decrease improves both -> accepted.
    pan2, tilt2 = np.array([pt]), np.array([tt])
    _, _, (xl, xr, _, _), _ = target_view(geom, sv, target, pan2, tilt2, np.array([vt]))
    assert abs(xl[0] - xr[0]) < 1e-6
    over = np.array([vt + 0.02])
    up = evaluate_movements(geom, sv, target, pan2, tilt2, over, np.zeros(1), np.zeros(1), np.array([0.01]))
    down = evaluate_movements(geom, sv, target, pan2, tilt2, over, np.zeros(1), np.zeros(1), np.array([-0.02]))
    assert not up[0][0] and down[0][0]


def test_collection_is_seeded_and_accepts_a_minority(geometry):
    a = collect_geometric(20000, seed=3, progress=False)
    b = collect_geometric(20000, seed=3, progress=False)
    c = collect_geometric(20000, seed=4, progress=False)
    np.testing.assert_array_equal(a['X'], b['X'])
    assert a['X'].shape[1] == 6 and a['Y'].shape[1] == 3 and len(a['X']) == len(a['Y'])
    assert 0.05 < len(a['X']) / 20000 < 0.35
    assert not np.array_equal(a['X'][:10], c['X'][:10])


def test_small_trained_controller_foveates_in_closed_loop(geometry, small_model):
    geom, sv = geometry
    rng = np.random.default_rng(5)
    successes, saccades = 0, []
    for _ in range(40):
        p = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.015])
        start = geom.gaze_at(p + np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), -0.015]))
        ok, n, _ = foveate_geometric(small_model, geom, sv, p, *(float(v) for v in start), 0.01)
        successes += ok
        saccades.append(n)
    assert successes >= 36
    assert np.mean(saccades) < 3.0


def test_evaluation_summary_and_untrained_guess_fails(small_model):
    summary, results = evaluate(small_model, trials=20, region=0.01, seed=2, objects=30, geometric=True,
                                progress=False)
    assert set(summary) >= {'trials', 'successes', 'mean_saccades', 'sd_saccades', 'region', 'seed', 'objects', 'path'}
    assert summary['successes'] >= 17 and summary['path'] == 'geometric'
    assert len(results) == 20
    # A controller fitted to zero saccades never moves: only lucky starts succeed.
    _, sv = make_geometry()
    X = np.random.default_rng(0).normal(size=(50, 6))
    lazy = FoveationController(n_hidden=3, epochs=5, random_state=0, vergence_geometry=sv).fit(X, np.zeros((50, 3)))
    lazy_summary, _ = evaluate(lazy, trials=20, region=0.01, seed=2, objects=30, geometric=True, progress=False)
    assert lazy_summary['successes'] <= 2


def test_model_file_round_trip_and_clear_errors(tmp_path, small_model):
    path = small_model.save(tmp_path / 'fov.npz', seed=11)
    again = FoveationController.load(path)
    X = np.array([[0.0, 0.8, 0.1, 100.0, 110.0, 90.0]])
    np.testing.assert_array_equal(again.predict(X), small_model.predict(X))
    assert again.vergence_geometry_.input_size == (256, 192)
    assert again.info_['seed'] == 11
    with pytest.raises(ModelFileError, match='missing.npz: no such file'):
        FoveationController.load(tmp_path / 'missing.npz')
    foreign = save_npz(tmp_path / 'grasp.npz', 'eye_arm_model', 1, x=np.zeros(2))
    with pytest.raises(ModelFileError, match="grasp.npz: is a 'eye_arm_model' file"):
        FoveationController.load(foreign)
    (tmp_path / 'broken.npz').write_bytes(b'PK\x03\x04 truncated')
    with pytest.raises(ModelFileError, match='broken.npz'):
        FoveationController.load(tmp_path / 'broken.npz')


def _gain(model, geom, sv, seed=0, n=400):
    """Least-squares slope of the commanded pan/tilt change against the exact one (1 = no bias)."""
    from eyehand_experiments.foveation_collection import _draw_starts
    rng = np.random.default_rng(seed)
    pan, tilt, verg, points = _draw_starts(rng, n, geom, sv)
    _, _, coords, _ = target_view(geom, sv, points, pan, tilt, verg)
    dp, dt, _ = model.saccade(pan, tilt, verg, *coords)
    ip, it, _ = geom.gaze_at(points)
    pred = np.concatenate([dp, dt])
    ideal = np.concatenate([ip - pan, it - tilt])
    return float(pred @ ideal / (ideal @ ideal))


def test_refinement_removes_a_controller_bias(geometry):
    """Refinement samples are noisy commands of the current controller filtered by the same criterion.
    From a controller that undershoots by half, each round moves the gain towards 1: noise of 1.5 x the
    command reaches 0..1.25 of the way to the target, whose mean 0.625 then becomes the new gain, ..."""
    geom, sv = geometry
    s = collect_geometric(40000, seed=11, progress=False)
    model = FoveationController(n_hidden=30, epochs=600, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'] * [0.5, 0.5, 1.0])
    gains = [_gain(model, geom, sv)]
    assert abs(gains[0] - 0.5) < 0.08
    biased = model
    for r in range(3):
        extra = collect_geometric(40000, seed=12 + r, controller=model, noise=1.5, stream='refine', progress=False)
        model = FoveationController(n_hidden=30, epochs=600, random_state=0, vergence_geometry=sv).fit(extra['X'], extra['Y'])
        gains.append(_gain(model, geom, sv))
    assert gains[1] > gains[0] + 0.07 and gains[2] > gains[1] + 0.07, gains
    assert abs(gains[-1] - 1.0) < 0.1, gains
    # with noise too small to reach past the target the bias stays
    timid = collect_geometric(40000, seed=12, controller=biased, noise=0.2, stream='refine', progress=False)
    kept = FoveationController(n_hidden=30, epochs=600, random_state=0, vergence_geometry=sv).fit(timid['X'], timid['Y'])
    assert _gain(kept, geom, sv) < 0.65


def test_collect_and_train_commands_write_loadable_files(tmp_path, capsys):
    from eyehand_experiments.collect_foveation import main as collect_main
    from eyehand_experiments.foveation_collection import load_samples
    from eyehand_experiments.foveation_training import main as train_main
    assert collect_main(['--movements', '5000', '--seed', '2', '--output', str(tmp_path / 's.npz'),
                         '--geometric', '--no-progress']) == 0
    d = load_samples(tmp_path / 's.npz')
    np.testing.assert_array_equal(d['X'], collect_geometric(5000, seed=2, progress=False)['X'])
    # without --geometric: the default robot (seed 0) through the fast sensor mode
    assert collect_main(['--movements', '2000', '--seed', '2', '--output', str(tmp_path / 'r0.npz'),
                         '--no-progress']) == 0
    r0 = np.load(tmp_path / 'r0.npz')
    assert str(r0['robot_seed']) == '0' and str(r0['collection_path']) == 'fast sensor'
    assert train_main(['--movements', '5000', '--seed', '2', '--epochs', '30', '--output', str(tmp_path / 'm.npz'),
                       '--geometric', '--no-progress']) == 0
    out = capsys.readouterr().out
    assert 'final training error' in out and 'wall time' in out
    m = FoveationController.load(tmp_path / 'm.npz')
    assert m.info_['epochs'] == 30 and m.info_['samples'] == len(d['X'])


def test_eval_command_names_a_damaged_model_and_writes_json(tmp_path, capsys, small_model):
    import json
    from eyehand_experiments.foveation_evaluation import main as eval_main
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'\x00' * 64)
    assert eval_main(['--model', str(bad), '--geometric', '--trials', '3', '--no-progress']) == 2
    assert 'bad.npz' in capsys.readouterr().err
    path = small_model.save(tmp_path / 'ok.npz')
    out = tmp_path / 'r.json'
    assert eval_main(['--model', str(path), '--geometric', '--trials', '10', '--region', '0.0025', '--seed', '4',
                      '--json', str(out), '--no-progress']) == 0
    printed = capsys.readouterr().out
    assert 'paper' in printed and '69/100' in printed
    d = json.loads(out.read_text())
    assert d['trials'] == 10 and d['region'] == 0.0025 and d['seed'] == 4 and d['path'] == 'geometric'
    assert d['objects'] == 30 and 0 <= d['successes'] <= 10


def test_a_missing_default_controller_of_a_true_robot_is_trained_first(tmp_path, monkeypatch, capsys):
    """eval_foveation / eval_grasp / train_grasp on robot S without a model file: train_foveation --robot-seed S
    writes data/robot_S/foveation_controller.npz first; a path that is given is never trained."""
    from eyehand_experiments import foveation_training
    monkeypatch.setenv('EYEHAND_DATA_DIR', str(tmp_path))
    calls = []
    monkeypatch.setattr(foveation_training, 'main', lambda argv: calls.append(argv) or 0)
    path = foveation_training.trained_model_path(None, '7')
    assert path == str(tmp_path / 'robot_7' / 'foveation_controller.npz')
    assert calls == [['--robot-seed', '7', '--output', path, '--no-progress']]
    assert 'training one first (train_foveation --robot-seed 7' in capsys.readouterr().err
    assert foveation_training.trained_model_path('given.npz', '7') == 'given.npz' and len(calls) == 1
    assert foveation_training.trained_model_path(None, 'ideal') == str(tmp_path / 'foveation_controller.npz')
    assert len(calls) == 1   # the ideal robot's default is not trained behind the user's back
    from eyehand_description import config
    assert config.DEFAULT_ROBOT_SEED == '0'


def test_rendered_trials_start_at_the_mean_vergence_and_do_not_depend_on_the_number_of_processes(small_model):
    """As the graph's foveation node starts a goal: at the mean of the vergence range; each trial from its own
    seed, so 1 and 2 worker processes give the same trials."""
    one, _ = evaluate(small_model, trials=4, region=0.01, seed=3, objects=8, progress=False, robot_seed='ideal',
                      jobs=1)
    two, _ = evaluate(small_model, trials=4, region=0.01, seed=3, objects=8, progress=False, robot_seed='ideal',
                      jobs=2)
    assert one['start_vergence'] == 'mean'
    assert [r['history'] for r in one['records']] == [r['history'] for r in two['records']]
    mean = float(np.mean(small_model.vergence_geometry_.vergence_range))
    assert all(r['history'][0][2] == pytest.approx(mean) for r in one['records'] if r['history'])
    nominal, _ = evaluate(small_model, trials=2, region=0.01, seed=3, objects=8, progress=False,
                          robot_seed='ideal', jobs=1, start_vergence='nominal')
    assert any(r['history'][0][2] != pytest.approx(mean) for r in nominal['records'] if r['history'])
