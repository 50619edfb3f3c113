"""Data generation invariants, on the PyBullet world (a few placements only)."""
import math

import numpy as np
import pytest

from eyehand_common.io import ModelFileError
from eyehand_experiments.grasp_collection import collect_patterns, postures_for
from eyehand_experiments.pattern_files import load_patterns, save_patterns
from eyehand_experiments.graspability import orientation_error
from eyehand_description import config, joints
from eyehand_sim import robot_model as rm
from eyehand_sim.camera_model import StereoHead

world_module = pytest.importorskip('eyehand_sim.world')


@pytest.fixture(scope='module')
def world():
    w = world_module.World(gui=False, seed=0, num_objects=0)
    yield w
    w.close()


@pytest.fixture(scope='module')
def data(world):
    return collect_patterns(8, seed=3, split='train', world=world, progress=False, mode='fast')


def test_postures_reach_grasp_and_pre_grasp_poses():
    position = np.array([0.05, -0.2, config.BRICK_GRASP_Z])
    options = postures_for(position, 2.0)
    assert len(options) >= 2
    for pre, grasp in options.values():
        assert joints.within_limits(pre) and joints.within_limits(grasp)
        dp, da = rm.pose_error(rm.forward_kinematics(grasp), rm.grasp_pose(position, 2.0))
        assert dp < 1e-6 and da < 1e-6
        dp, da = rm.pose_error(rm.forward_kinematics(pre), rm.grasp_pose(position + [0, 0, 0.06], 2.0))
        assert dp < 1e-6 and da < 1e-6
        assert np.abs(pre - grasp).max() < math.radians(60)  # a short vertical move, no wrist turn


def test_fk_of_stored_grasp_posture_is_the_brick_pose(data):
    T = rm.forward_kinematics(data['grasp_postures'])
    brick = data['brick_pose']
    assert np.allclose(T[:, :2, 3], brick[:, :2], atol=1e-6)
    assert np.allclose(T[:, 2, 3], brick[:, 2] + config.BRICK_GRASP_Z - config.BRICK_SIZE[2] / 2, atol=1e-6)
    assert np.allclose(T[:, 2, 2], -1.0, atol=1e-9)  # facing down
    yaw = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    assert np.all(orientation_error(yaw + math.pi / 2, brick[:, 3]) < 1e-6)  # closing axis across the brick
    lo, hi = np.array([config.REACHABLE_RECT_X, config.REACHABLE_RECT_Y]).T
    assert np.all((brick[:, :2] >= lo) & (brick[:, :2] <= hi))


def test_two_different_ik_solutions_per_placement_with_one_view(data):
    assert len(data['grasp_postures']) == 8
    for p in np.unique(data['placement']):
        rows = np.flatnonzero(data['placement'] == p)
        assert len(rows) == 2
        a, b = data['grasp_postures'][rows]
        assert np.abs(joints.wrap_angle(a - b)).max() > 0.1
        assert data['branch'][rows[0]] != data['branch'][rows[1]]
        assert data['executed'][rows].tolist() == [True, False]
        assert np.array_equal(data['shape'][rows[0]], data['shape'][rows[1]])
        assert np.array_equal(data['brick_pose'][rows[0]], data['brick_pose'][rows[1]])


def test_pan_tilt_foveate_the_brick_and_shape_sees_it(data):
    head = StereoHead()
    for (pan, tilt), brick in zip(data['pan_tilt'], data['brick_pose']):
        uv, _ = head.project(brick[None, :3], pan, tilt, 'left')
        # the cyclopean line of sight hits the brick: the left image has it half a baseline off centre
        assert abs(uv[0, 1] - head.cy) < 1.0 and abs(uv[0, 0] - head.cx) < 40
    assert np.all(data['shape'].sum(1) > 100)


def test_same_seed_same_data_and_splits_differ(world, data):
    again = collect_patterns(8, seed=3, split='train', world=world, progress=False, mode='fast')
    assert np.array_equal(again['grasp_postures'], data['grasp_postures'])
    assert np.allclose(again['shape'], data['shape'])
    test = collect_patterns(2, seed=3, split='test', world=world, progress=False, mode='fast')
    assert not np.allclose(test['brick_pose'][0], data['brick_pose'][0])


def test_file_round_trip_and_wrong_kind(tmp_path, data):
    path = save_patterns(tmp_path / 'p.npz', data)
    back = load_patterns(path)
    assert np.array_equal(back['grasp_postures'], data['grasp_postures'])
    assert str(back['camera_mode']) == 'fixed'
    from eyehand_common.io import save_npz
    other = save_npz(tmp_path / 'o.npz', 'abstract_rnn', 1, x=np.zeros(1))
    with pytest.raises(ModelFileError, match='o.npz'):
        load_patterns(other)


def test_shape_redness_is_stored_and_a_cache_of_the_other_kind_is_refused(tmp_path, world, data):
    from eyehand_experiments.pattern_files import patterns
    assert str(data['shape_redness']) == 'absolute'                              # the paper's by default
    target = collect_patterns(8, seed=3, split='train', world=world, progress=False, shape_redness='target', mode='fast')
    assert np.array_equal(target['grasp_postures'], data['grasp_postures'])     # the same placements ...
    assert not np.allclose(target['shape'], data['shape'])                       # ... other features
    data = target
    path = save_patterns(tmp_path / 'p.npz', data)
    with pytest.raises(ValueError, match='target redness, asked for absolute'):
        patterns(path, 8, seed=3, shape_redness='absolute')
    old = dict(data)
    del old['shape_redness']     # a file from before the option holds the paper's features
    old_path = save_patterns(tmp_path / 'old.npz', old)
    with pytest.raises(ValueError, match='absolute redness, asked for target'):
        patterns(old_path, 8, seed=3, shape_redness='target')


def test_faithful_mode_executes_the_sequence(world):
    d = collect_patterns(2, seed=4, split='train', mode='faithful', world=world, progress=False)
    fast = collect_patterns(2, seed=4, split='train', mode='fast', world=world, progress=False)
    # same placements and labels; the image is taken of the brick re-placed at the labelled pose
    assert np.array_equal(d['grasp_postures'], fast['grasp_postures'])
    assert np.allclose(d['shape'], fast['shape'])


def test_rendered_brick_orientations_give_distinct_shape_features(world):
    from eyehand_experiments.grasp_collection import FIXED_GAZE_POINT
    from eyehand_grasp.shape_features import shape_features
    world.set_joints(dict(zip(config.ARM_JOINTS, config.ARM_HOME)))
    world.set_pan_tilt(*StereoHead().gaze_at(FIXED_GAZE_POINT)[:2])
    feats = []
    for yaw_deg in (0, 45, 90, 135, 180):
        world.place_brick(0.0, -0.22, math.radians(yaw_deg))
        feats.append(shape_features(world.render('left', config.IMAGE_SIZE)))
    feats = np.array(feats)
    assert np.all(feats.sum(1) > 100)
    # 0 and 180 deg look the same (the brick's symmetry), every 45 deg step differs clearly
    assert np.allclose(feats[0], feats[4], rtol=0.05, atol=5)
    for i in range(4):
        for j in range(i + 1, 4):
            assert np.linalg.norm(feats[i] - feats[j]) > 0.1 * np.linalg.norm(feats[i]), (i, j)


# ------------------------------------------------------------------ the learned gaze (issue 11 item 4)
LEARNED_ROBOT = 1        # a true robot the small test controller foveates to 0.25 % in most placements
LEARNED_REGION = 0.0025


@pytest.fixture(scope='module')
def true_world():
    from eyehand_sim.true_robot import TrueRobot
    w = world_module.World(gui=False, seed=0, num_objects=0, robot=TrueRobot.draw(LEARNED_ROBOT))
    yield w
    w.close()


@pytest.fixture(scope='module')
def foveation_controller(models):
    from eyehand_foveation.controller import FoveationController
    return FoveationController.load(models[0])


@pytest.fixture(scope='module')
def learned(true_world, foveation_controller):
    """Learned-gaze patterns on a true robot, with every encoder reading (and the physical angles then)."""
    readings = []
    read = true_world.reported_pan_tilt

    def recording():
        value = read()
        readings.append((value, true_world.pan_tilt()))
        return value
    true_world.reported_pan_tilt = recording
    try:
        data = collect_patterns(8, seed=3, split='train', camera=None, gaze='learned', world=true_world,
                                foveation_controller=foveation_controller, region=LEARNED_REGION, progress=False, mode='fast')
    finally:
        del true_world.reported_pan_tilt
    return data, readings


def test_learned_gaze_ends_foveated_within_the_criterion(learned, foveation_controller):
    data, _ = learned
    assert len(data['pan_tilt']) == 8
    assert str(data['gaze']) == 'learned' and str(data['robot_seed']) == str(LEARNED_ROBOT)
    assert str(data['camera_mode']) == 'foveated' and float(data['foveation_region']) == LEARNED_REGION
    half = foveation_controller.vergence_geometry_.centre_region_half_side(LEARNED_REGION)
    assert np.all(np.abs(data['target_offset']) <= half + 1e-9)      # both images, x and y
    assert np.all(data['saccades'] >= 1)           # the fixed start gaze is off the brick
    assert np.all(data['shape'].sum(1) > 100)       # the left image at that gaze sees the brick
    # the foveated gaze differs from the analytic one (another camera, another criterion): it was not computed
    head = StereoHead()
    analytic = np.array([head.gaze_at(b[:3])[:2] for b in data['brick_pose']])
    assert np.abs(data['pan_tilt'] - analytic).max() > math.radians(0.1)
    assert np.abs(data['pan_tilt'] - analytic).max() < math.radians(5.0)


def test_learned_gaze_stores_the_reported_pan_tilt(learned):
    data, readings = learned
    reported = [r for r, _ in readings]
    for row in np.flatnonzero(data['executed']):
        pan_tilt = tuple(float(v) for v in data['pan_tilt'][row])
        assert pan_tilt in reported                      # exactly an encoder reading ...
        physical = readings[reported.index(pan_tilt)][1]
        assert np.abs(np.subtract(pan_tilt, physical)).max() > 1e-5   # ... not the physical angle


def test_true_robot_brick_lies_where_the_physical_gripper_releases_it(learned):
    from eyehand_experiments.grasp_evaluation import grasp_errors
    from eyehand_sim.true_robot import TrueRobot
    data, _ = learned
    robot = TrueRobot.draw(LEARNED_ROBOT)
    executed = np.flatnonzero(data['executed'])
    q = data['grasp_postures'][executed]
    physical = robot.grasp_pose(q)
    assert np.allclose(physical[:, :2, 3], data['brick_pose'][executed, :2], atol=1e-6)
    assert np.allclose(physical[:, :3, 3], data['grasp_position'][executed], atol=1e-6)
    nominal = rm.forward_kinematics(q)
    assert np.linalg.norm(nominal[:, :2, 3] - data['brick_pose'][executed, :2], axis=1).max() > 5e-4
    rows = {k: (v[executed] if getattr(v, 'ndim', 0) and len(v) == len(data['pan_tilt']) else v)
            for k, v in data.items()}
    abs_err, yaw_err, ok = grasp_errors(q, rows)
    assert abs_err.max() < 1e-6 and yaw_err.max() < 1e-6 and ok.all()


def test_executed_second_solution_reaches_its_own_brick_on_a_true_robot(true_world):
    """The paper's unexecuted second IK solution misses the brick on a robot whose arm is not its nominal
    model; executed too, each solution's label is where the brick was released and viewed."""
    from eyehand_experiments.grasp_evaluation import grasp_errors
    from eyehand_sim.true_robot import TrueRobot
    robot = TrueRobot.draw(LEARNED_ROBOT)
    stored = collect_patterns(6, seed=4, world=true_world, progress=False, robot_seed=str(LEARNED_ROBOT), mode='fast')
    both = collect_patterns(6, seed=4, world=true_world, progress=False, robot_seed=str(LEARNED_ROBOT),
                            second_solution='executed', mode='fast')
    assert str(both['second_solution']) == 'executed' and str(stored['second_solution']) == 'stored'
    assert both['executed'].all() and not stored['executed'].all()
    # the same placements and IK solutions; the second ones' bricks and views differ
    assert np.array_equal(both['grasp_postures'], stored['grasp_postures'])
    second = ~stored['executed']
    assert np.allclose(both['brick_pose'][~second], stored['brick_pose'][~second])
    assert np.linalg.norm(both['brick_pose'][second, :2] - stored['brick_pose'][second, :2], axis=1).min() > 2e-4
    for data, worst in ((both, 1e-6), (stored, None)):
        physical = robot.grasp_pose(data['grasp_postures'])
        miss = np.linalg.norm(physical[:, :3, 3] - data['grasp_position'], axis=1)
        if worst is None:
            assert miss[~data['executed']].min() > 5e-4   # the unexecuted labels miss by more than 0.5 mm
        else:
            assert miss.max() < worst                      # every executed label is where its brick is
    abs_err, yaw_err, ok = grasp_errors(both['grasp_postures'], both)
    assert abs_err.max() < 1e-6 and ok.all()


def test_the_guarded_descent_grasps_at_the_table_where_the_nominal_height_does_not(true_world):
    """On a true robot the IK posture at the nominal grasp height puts the physical gripper mm above or below
    it, by IK branch; the guarded descent lowers the held brick until the gripper feels the table."""
    from eyehand_experiments.grasp_collection import TOUCH_RANGE
    from eyehand_experiments.pattern_files import shape_suffix
    from eyehand_sim.true_robot import TrueRobot
    robot = TrueRobot.draw(LEARNED_ROBOT)
    runs = {h: collect_patterns(10, seed=4, world=true_world, progress=False, robot_seed=str(LEARNED_ROBOT),
                                second_solution='executed', grasp_height=h, mode='fast') for h in ('ik', 'touch')}
    heights = {h: robot.grasp_pose(d['grasp_postures'])[:, 2, 3] - config.BRICK_GRASP_Z
               for h, d in runs.items()}
    assert np.abs(heights['ik']).mean() > 1e-3                 # robot 1: about 3 mm
    assert np.abs(heights['touch']).max() < 1e-3
    assert heights['touch'].min() > -1e-4                       # never pressed into the table
    touch = runs['touch']
    assert str(touch['grasp_height_mode']) == 'touch' and np.all(runs['ik']['grasp_height'] == config.BRICK_GRASP_Z)
    assert np.abs(touch['grasp_height'] - config.BRICK_GRASP_Z).max() < TOUCH_RANGE
    assert np.allclose(touch['grasp_position'][:, 2] - config.BRICK_GRASP_Z, heights['touch'])
    # the pre-grasp stays 60 mm above the grasp it descends to
    pre = rm.forward_kinematics(touch['pre_grasp_postures'])[:, 2, 3]
    assert np.allclose(pre - touch['grasp_height'], config.PRE_GRASP_HEIGHT)
    assert shape_suffix('target', 'executed', 'touch') == '_redtarget_second-executed_touch'
    assert shape_suffix('absolute', 'stored', 'ik') == ''
    # on the ideal robot the nominal height is where the held brick touches
    ideal = collect_patterns(4, seed=4, progress=False, grasp_height='touch', second_solution='executed', mode='fast')
    assert np.all(ideal['grasp_height'] == config.BRICK_GRASP_Z) and str(ideal['grasp_height_mode']) == 'ik'


def test_offset_inputs_model_learns_from_the_offsets(tmp_path, learned):
    from eyehand_grasp.model import EyeArmModel
    data, _ = learned
    model = EyeArmModel(n_units=3, n_principal=2, offset_inputs=True, random_state=0).fit(data)
    assert model.coder_.n_features == 60 + 16 and len(model.coder_.input_columns) == 12 + 16
    pre, grasp, _, _ = model.recall(data['pan_tilt'], data['shape'], data['target_offset'])
    assert grasp.shape == (8, 6)
    with pytest.raises(ValueError, match='extra inputs'):
        model.recall(data['pan_tilt'], data['shape'])
    back = EyeArmModel.load(model.save(tmp_path / 'm.npz'))
    assert back.offset_inputs and back.image_settings_['gaze'] == 'learned'
    assert np.allclose(back.recall(data['pan_tilt'], data['shape'], data['target_offset'])[1], grasp)
    plain = EyeArmModel(n_units=3, n_principal=2, random_state=0).fit(data)
    with pytest.raises(ValueError, match='no extra inputs'):
        plain.recall(data['pan_tilt'], data['shape'], data['target_offset'])


def test_failed_foveation_skips_the_placement_with_its_reason(true_world, foveation_controller):
    from eyehand_common.seeds import generator
    from eyehand_experiments.grasp_collection import PatternCollector
    collector = PatternCollector(true_world, camera='foveated', gaze='learned',
                                 foveation_controller=foveation_controller, region=1e-6)
    collector.learned.max_saccades = 1
    rng = generator(3, 'train')
    reasons = [collector.placement(rng) for _ in range(4)]
    assert all(p == [] for p, _ in reasons)
    assert 'foveation: not foveated after # saccades' in [why for _, why in reasons]
    with pytest.raises(ValueError, match="camera must be 'foveated'"):
        PatternCollector(true_world, camera='fixed', gaze='learned', foveation_controller=foveation_controller)


def test_cache_file_names_carry_gaze_and_robot(tmp_path, monkeypatch, models):
    from eyehand_experiments.pattern_files import file_tag, patterns_path
    from eyehand_grasp.paths import default_patterns_path
    monkeypatch.setenv('EYEHAND_DATA_DIR', str(tmp_path))
    assert default_patterns_path('train', 0, 10).name == 'grasp_patterns_train_s0_n10_physical_fixed.npz'
    # the paper's shape features (absolute redness) keep today's names, the target-normalised ones end in
    # '_redtarget' (a cache of the other kind is never taken for them)
    absolute = dict(shape_redness='absolute')
    assert patterns_path('train', 0, 10, robot_seed='ideal', **absolute).name == \
        'grasp_patterns_train_s0_n10_physical_fixed.npz'
    assert patterns_path('train', 0, 10, robot_seed=2, **absolute).name == \
        'grasp_patterns_train_s0_n10_physical_fixed_analytic_r2.npz'
    name = patterns_path('train', 0, 10, camera=None, gaze='learned', robot_seed='2', foveation_model=models[0],
                         **absolute).name
    assert name == f'grasp_patterns_train_s0_n10_physical_foveated_learned_r2_f{file_tag(models[0])}.npz'
    assert patterns_path('train', 0, 10, robot_seed='ideal', shape_redness='target').name == \
        'grasp_patterns_train_s0_n10_physical_fixed_redtarget.npz'
    assert patterns_path('train', 0, 10, robot_seed='ideal').name == 'grasp_patterns_train_s0_n10_physical_fixed.npz'
    name = patterns_path('train', 0, 10, camera=None, gaze='learned', robot_seed='2', foveation_model=models[0],
                         shape_redness='target').name
    assert name == f'grasp_patterns_train_s0_n10_physical_foveated_learned_r2_f{file_tag(models[0])}_redtarget.npz'
    # the commands' defaults: touched grasps (the same files as the IK ones on the ideal robot), a precise region
    name = patterns_path('train', 0, 10, camera=None, gaze='learned', robot_seed='2', foveation_model=models[0],
                         shape_redness='target', second_solution='executed', grasp_height='touch',
                         precise_region=0.001).name
    assert name == (f'grasp_patterns_train_s0_n10_physical_foveated_learned_r2_f{file_tag(models[0])}_p0.001'
                    f'_redtarget_second-executed_touch.npz')
    assert patterns_path('train', 0, 10, robot_seed='ideal', grasp_height='touch').name == \
        'grasp_patterns_train_s0_n10_physical_fixed.npz'


@pytest.mark.parametrize('command', ['collect_grasp', 'train_grasp', 'eval_grasp'])
def test_bad_foveation_model_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, command):
    import importlib
    module = {'collect_grasp': 'collect_grasp', 'train_grasp': 'grasp_training', 'eval_grasp': 'grasp_evaluation'}[command]
    main = importlib.import_module(f'eyehand_experiments.{module}').main
    monkeypatch.setenv('EYEHAND_DATA_DIR', str(tmp_path))
    bad = tmp_path / 'damaged.npz'
    bad.write_bytes(b'not a zip file')
    for path in (tmp_path / 'missing.npz', bad):
        code = main(['--gaze', 'learned', '--robot-seed', '1', '--patterns', '4', '--foveation-model', str(path)])
        err = capsys.readouterr().err.strip()
        assert code == 2
        assert len(err.splitlines()) == 1 and err.startswith(command + ': ') and str(path) in err
        assert 'train_foveation --output' in err
    assert not list(tmp_path.glob('grasp_patterns*'))   # nothing collected


@pytest.mark.parametrize('command', ['collect_grasp', 'train_grasp', 'eval_grasp'])
def test_a_precise_region_not_inside_the_centre_region_is_refused(capsys, command):
    import importlib
    module = {'collect_grasp': 'collect_grasp', 'train_grasp': 'grasp_training', 'eval_grasp': 'grasp_evaluation'}[command]
    with pytest.raises(SystemExit) as exc:
        importlib.import_module(f'eyehand_experiments.{module}').main(['--precise-region', '0.0025'])
    assert exc.value.code == 2 and 'must be smaller than --foveation-region' in capsys.readouterr().err


def test_bad_robot_seed_is_refused(capsys):
    from eyehand_experiments.collect_grasp import main
    with pytest.raises(SystemExit) as exc:
        main(['--robot-seed', 'bogus'])
    assert exc.value.code == 2
    assert "neither 'ideal' nor a non-negative integer" in capsys.readouterr().err


def test_the_physical_cycle_labels_commanded_postures_and_keeps_where_the_brick_really_lies(true_world):
    """Mode 'physical': carried down, let go, looked at; the label is the commanded IK posture, the brick lies
    where physics left it (near where the physical gripper let it go, not exactly there), nothing put back."""
    from eyehand_sim.true_robot import TrueRobot
    robot = TrueRobot.draw(LEARNED_ROBOT)
    data = collect_patterns(6, seed=4, world=true_world, progress=False, robot_seed=str(LEARNED_ROBOT),
                            second_solution='executed', gaze='analytic', mode='physical')
    assert str(data['mode']) == 'physical' and data['executed'].all()
    # the labels are IK postures at the nominal grasp height, of the nominal model
    nominal = rm.forward_kinematics(data['grasp_postures'])
    assert np.allclose(nominal[:, 2, 3], config.BRICK_GRASP_Z, atol=1e-6)
    # the physical gripper let go where the true arm is at the commanded posture (its repeatability aside)
    release = np.asarray(data['release_position'])
    assert np.linalg.norm(release - robot.grasp_pose(data['grasp_postures'])[:, :3, 3], axis=1).max() < 1.5e-3
    # the brick fell from there and settled, on the table
    brick = np.asarray(data['brick_pose'])
    shift = np.linalg.norm(brick[:, :2] - release[:, :2], axis=1)
    assert shift.max() < 0.015 and shift.max() > 1e-5
    assert np.allclose(brick[:, 2], config.BRICK_SIZE[2] / 2, atol=1e-3)
    assert np.allclose(data['grasp_position'][:, :2], brick[:, :2])


def test_the_patterns_do_not_depend_on_the_number_of_worker_processes():
    kwargs = dict(seed=6, split='test', robot_seed='3', gaze='analytic', progress=False, mode='physical')
    one = collect_patterns(6, jobs=1, **kwargs)
    two = collect_patterns(6, jobs=2, **kwargs)
    for key in ('grasp_postures', 'pre_grasp_postures', 'pan_tilt', 'shape', 'brick_pose', 'placement'):
        assert np.array_equal(one[key], two[key]), key
    other_robot = collect_patterns(2, jobs=1, **{**kwargs, 'robot_seed': '4'})
    assert not np.allclose(other_robot['grasp_postures'][:2], one['grasp_postures'][:2])   # placements per robot


def test_graspable_in_physics_lifts_a_labelled_grasp_and_not_a_displaced_one(true_world):
    from eyehand_experiments.physical_grasp import physics_graspable
    data = collect_patterns(4, seed=4, world=true_world, progress=False, robot_seed=str(LEARNED_ROBOT),
                            second_solution='executed', gaze='analytic', mode='physical')
    pre, grasp = data['pre_grasp_postures'], data['grasp_postures']
    ok, lift = physics_graspable(pre, grasp, data, world=true_world)
    assert ok.sum() >= 3 and np.all(lift[ok] >= 0.05)
    # the same postures 20 mm across the closing axis: a finger comes down on the brick, nothing is lifted
    shifted = [postures_for(rm.forward_kinematics(q)[:3, 3] + rm.forward_kinematics(q)[:3, 0] * 0.02,
                            rm.grasp_yaw(rm.forward_kinematics(q))) for q in grasp]
    moved = [next(iter(o.values())) for o in shifted]
    bad, _ = physics_graspable([m[0] for m in moved], [m[1] for m in moved], data, world=true_world)
    assert not bad.any()
    # ... which a gripper opened to 70 mm (23 mm to spare a side) closes on all the same: a wider gripper
    wide, _ = physics_graspable([m[0] for m in moved], [m[1] for m in moved], data, world=true_world,
                                opening_m=0.07)
    assert wide.sum() > bad.sum()


def test_the_physical_guarded_descent_labels_where_the_brick_lies_from_the_arms_efforts(true_world):
    """The guarded descent in physics ('descent'): the arm lowers the held brick until its joints' noisy effort
    estimates feel the table, and that posture is the label. On a true robot whose nominal-height postures put
    the physical gripper about 3 mm above or below the grasp, the labels' grasp lies within a mm of where the
    brick was released and settled."""
    from eyehand_sim.true_robot import TrueRobot
    robot = TrueRobot.draw(LEARNED_ROBOT)
    runs = {h: collect_patterns(8, seed=5, world=true_world, progress=False, robot_seed=str(LEARNED_ROBOT),
                                second_solution='executed', grasp_height=h, mode='physical')
            for h in ('ik', 'descent')}
    miss = {h: robot.grasp_pose(d['grasp_postures'])[:, 2, 3] - d['grasp_position'][:, 2] for h, d in runs.items()}
    assert np.median(np.abs(miss['descent'])) < 1e-3
    assert np.mean(np.abs(miss['descent'])) < 0.5 * np.mean(np.abs(miss['ik']))
    descent = runs['descent']
    assert str(descent['grasp_height_mode']) == 'descent'
    assert np.all(np.abs(descent['grasp_height'] - config.BRICK_GRASP_Z) < 0.010)
    assert not np.all(descent['grasp_height'] == config.BRICK_GRASP_Z)
    pre = rm.forward_kinematics(descent['pre_grasp_postures'])[:, 2, 3]
    assert np.allclose(pre - descent['grasp_height'], config.PRE_GRASP_HEIGHT, atol=2e-4)


def test_the_guarded_descent_feels_nothing_in_free_air_and_stops_at_the_table(true_world):
    """Effort noise alone never reads as a touch (a descent that ends 20 mm above the table finds none); the
    same descent continued to the table stops there, the arm held where it felt it."""
    from eyehand_experiments.descent import GuardedDescent
    w = true_world
    w.reset(3, num_objects=0)
    x, y, yaw = 0.0, -0.25, 0.3
    branch = sorted(postures_for((x, y, config.BRICK_GRASP_Z), yaw))[0]
    at = {h: postures_for((x, y, h), yaw)[branch] for h in (0.046, 0.036, config.BRICK_GRASP_Z - 0.01)}
    descent = GuardedDescent()
    assert w.hold_brick()
    w.move_arm(at[0.046][1], check_collision=False)
    height, why = descent.run(w, at[0.046][1], at[0.036][1], 0.046, 0.036)
    assert height is None and why.startswith('descent: no touch felt')
    height, q = descent.run(w, at[0.036][1], at[config.BRICK_GRASP_Z - 0.01][1], 0.036, config.BRICK_GRASP_Z - 0.01)
    assert height is not None and abs(height - config.BRICK_GRASP_Z) < 0.008
    brick_bottom = w.brick_pose()[0][2] - config.BRICK_SIZE[2] / 2
    assert abs(brick_bottom) < 1e-3                             # on the table, not pressed into it
    with pytest.raises(ValueError, match='mode must be'):
        collect_patterns(1, world=w, progress=False, robot_seed=str(LEARNED_ROBOT), grasp_height='descent',
                         mode='fast')
    with pytest.raises(ValueError):
        GuardedDescent(threshold=0.0)


def test_arm_efforts_are_the_motor_torques_with_the_robots_noise(true_world, world):
    w = true_world
    w.reset(2, num_objects=0)
    readings = np.array([w.arm_efforts() for _ in range(200)])
    sd = readings.std(axis=0)
    assert np.all(np.abs(sd - w.robot.arm_effort_noise_sd) < 0.25 * w.robot.arm_effort_noise_sd)
    assert np.all(world.arm_efforts() == world.arm_efforts())   # the ideal robot's are exact
    names, _, _, efforts = w.joint_states()
    assert len(efforts) == len(names)
