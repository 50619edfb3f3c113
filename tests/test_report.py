"""eyehand_report: the paper's figures as valid PNGs and one self-contained report.html, from the real
outputs of eval_foveation and eval_grasp (run as processes on tiny inputs) and from a run folder (an
eval_combined results file of the real format and a small bag); bad inputs give one line and exit 2."""
import base64
import json
import math
import os
import re
import struct
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

VENV_BIN = ROOT / '.venv' / 'bin'
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'

pytestmark = [pytest.mark.processes, pytest.mark.timeout(480)]   # the first test builds the session's models


def run(cmd, cwd, timeout_s=120, **env):
    return subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout_s,
                          env=dict(os.environ, **env))


def report(*args, cwd):
    return run([VENV_BIN / 'eyehand_report', *args], cwd)


def check_png(path):
    """A valid PNG: signature, an IHDR chunk first with a nonzero size, and matplotlib reads it whole."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    length, kind = struct.unpack('>I4s', data[8:16])
    assert kind == b'IHDR' and length == 13, path
    width, height = struct.unpack('>II', data[16:24])
    assert width > 0 and height > 0, path
    from matplotlib.image import imread
    pixels = imread(path)
    assert pixels.shape[:2] == (height, width), path
    assert np.ptp(pixels) > 0, f'{path} is blank'
    return width, height


def check_embedded(page, folder, names):
    for name in names:
        uri = 'data:image/png;base64,' + base64.b64encode((folder / name).read_bytes()).decode('ascii')
        assert uri in page, f'{name} is not embedded in report.html'


@pytest.fixture(scope='module')
def eval_outputs(models, tmp_path_factory):
    """eval_foveation (rendered, 3 trials, two regions) and eval_grasp (300 patterns, 20 units; the fast shortcuts:
    teleported labels, the geometric rule, for the report's inputs, not its numbers) as run by a user."""
    folder = tmp_path_factory.mktemp('evals')
    fov_model, _ = models
    for name, region in (('fov_1', '0.01'), ('fov_025', '0.0025')):
        done = run([VENV_BIN / 'eval_foveation', '--trials', '3', '--region', region, '--seed', '3', '--model',
                    fov_model, '--robot-seed', 'ideal', '--json', folder / f'{name}.json', '--no-progress'], folder)
        assert done.returncode == 0, done.stderr[-2000:]
    done = run([VENV_BIN / 'eval_grasp', '--patterns', '300', '--test-patterns', '40', '--units', '20',
                '--gmr-components', '4', '--mlp-hidden', '20', '--robot-seed', 'ideal', '--gaze', 'analytic',
                '--second-solution', 'stored', '--mode', 'fast', '--graspability', 'geometric', '--jobs', '1',
                '--json', folder / 'grasp.json'], folder,
               EYEHAND_DATA_DIR=str(folder / 'data'))
    assert done.returncode == 0, done.stderr[-2000:]
    return folder


def test_eval_outputs_name_what_the_report_needs(eval_outputs):
    fov = json.loads((eval_outputs / 'fov_1.json').read_text())
    assert len(fov['records']) == 3 and fov['first_image_file'] == 'fov_1_trial0_first_left.png'
    assert all(len(h) == 7 for h in fov['records'][0]['history'])
    assert len(fov['records'][0]['history']) == fov['records'][0]['saccades'] + 1 or not fov['records'][0]['success']
    check_png(eval_outputs / fov['first_image_file'])
    grasp = json.loads((eval_outputs / 'grasp.json').read_text())
    for name, row in grasp['models'].items():
        per = row['per_pattern']
        assert len(per['error_x_mm']) == grasp['test_patterns'] == 40
        # the summaries are the means of the per-pattern errors
        assert math.isclose(np.mean(per['error_x_mm']), row['error_x_mm'], rel_tol=1e-9), name
        assert math.isclose(np.mean(per['graspable']), row['graspable_fraction']), name
    assert os.path.isfile(grasp['model_file']) and os.path.isfile(grasp['coded_patterns_file'])
    with np.load(grasp['coded_patterns_file']) as c:
        assert c['train'].shape == (300, 60) and len(c['queries']) == len(c['outputs']) == 40


def test_report_of_the_evaluations_has_every_figure(eval_outputs, tmp_path):
    out = tmp_path / 'report'
    done = report(eval_outputs / 'fov_1.json', eval_outputs / 'fov_025.json', eval_outputs / 'grasp.json',
                  '--out', out, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    figures = ['foveation_saccades.png', 'foveation_success_vs_region.png', 'saccade_path.png',
               'eye_arm_errors.png', 'recall_units.png']
    for name in figures:
        width, height = check_png(out / name)
        assert width >= 300 and height >= 200, name
    assert not (out / 'combined_outcomes.png').exists()
    page = (out / 'report.html').read_text()
    check_embedded(page, out, figures)
    assert 'Outcomes: left out; an eval_combined --json results file or a run_graph.sh run folder gives it' in page
    assert f'eyehand_report: 5 figure(s) and {out / "report.html"}' in done.stdout
    # the page works alone: every image is a data URI
    sources = re.findall(r'src="([^"]*)"', page)
    assert len(sources) == 5 and all(s.startswith('data:image/png;base64,') for s in sources)


def test_report_of_one_json_goes_beside_it_by_default(eval_outputs, tmp_path):
    (tmp_path / 'g.json').write_text((eval_outputs / 'grasp.json').read_text())
    done = report('g.json', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    out = tmp_path / 'g_report'
    for name in ('eye_arm_errors.png', 'recall_units.png'):
        check_png(out / name)
    page = (out / 'report.html').read_text()
    check_embedded(page, out, ['eye_arm_errors.png', 'recall_units.png'])
    assert 'Saccades per trial: left out' in page and 'Saccades per trial: left out' in done.stderr


def combined_results(path):
    """An eval_combined results file, made by its own summarise() from two trial records of its format."""
    from eyehand_experiments.combined import summarise, write_json

    def record(i, saccades, outcome):
        grasped = outcome == 'grasped'
        return {'trial': i, 'scene_seed': 7 + i, 'brick_pose': {'x': 0.04, 'y': -0.12 - 0.05 * i, 'yaw': 0.3, 'z': 0.012},
                'objects': 31, 'fixated': True, 'saccades': saccades, 'centre_region': 0.0025,
                'gaze': {'pan': -0.2, 'tilt': 0.82, 'vergence': 0.11}, 'outcome': outcome, 'reason': '',
                'grasp_node_success': grasped, 'pre_grasp_posture': [0.0] * 6, 'grasp_posture': [0.0] * 6,
                'recall_distance': -300.0, 'winning_unit': 4, 'lift_m': 0.06 if grasped else 0.0,
                'hold_lift_m': 0.06 if grasped else 0.0, 'hold_min_lift_m': 0.06 if grasped else 0.0,
                'hold_samples': 10, 'lifted': grasped, 'grasped': grasped, 'seconds': 4.7}
    write_json(path, summarise([record(0, 2, 'grasped'), record(1, 1, 'missed')], seed=0))


def small_bag(path):
    """Trial 0 as the graph records it: a left image and camera info, the goal, the gaze before each of two
    pan/tilt commands, and the foveation result."""
    from eyehand_msgs.msg import FoveationResult, GazeState
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Float64MultiArray, Header, String

    from eyehand_common.bag import BagRecorder
    from eyehand_common.images import to_image_msg
    from eyehand_common.interfaces import TOPICS, time_msg
    from eyehand_common.messages import typename_of

    W, H, fx = 320, 240, 277.1
    yy, xx = np.mgrid[0:H, 0:W]
    image = np.stack([xx * 255 // W, yy * 255 // H, np.full_like(xx, 90)], axis=-1).astype(np.uint8)
    gazes = [(-0.10, 0.80, 0.10), (-0.18, 0.84, 0.11), (-0.20, 0.83, 0.11)]
    msgs = [('/stereo/left/camera_info', CameraInfo(width=W, height=H, k=[fx, 0.0, W / 2, 0.0, fx, H / 2, 0.0, 0.0, 1.0])),
            ('/stereo/left/image_raw', to_image_msg(image, time_msg(0.5), 'left_camera')),
            ('/foveation/goal', String(data='red')),
            ('/stereo/left/image_raw', to_image_msg(image, time_msg(1.1), 'left_camera')),
            ('/foveation/gaze', GazeState(header=Header(stamp=time_msg(1.2)), pan=gazes[0][0], tilt=gazes[0][1],
                                          vergence=gazes[0][2])),
            ('/pan_tilt_controller/commands', Float64MultiArray(data=list(gazes[1][:2]))),
            ('/stereo/left/image_raw', to_image_msg(image[::-1].copy(), time_msg(1.5), 'left_camera')),
            ('/foveation/gaze', GazeState(header=Header(stamp=time_msg(1.8)), pan=gazes[1][0], tilt=gazes[1][1],
                                          vergence=gazes[1][2])),
            ('/pan_tilt_controller/commands', Float64MultiArray(data=list(gazes[2][:2]))),
            ('/foveation/result', FoveationResult(header=Header(stamp=time_msg(2.4)), success=True, saccade_count=2,
                                                  goal_colour='red', centre_region=0.0025, pan=gazes[2][0],
                                                  tilt=gazes[2][1], vergence=gazes[2][2],
                                                  foveated_image=to_image_msg(image[:192, :256].copy(), time_msg(2.4))))]
    with BagRecorder(path) as bag:
        for topic in dict(msgs):
            bag.add_topic(topic, typename_of(TOPICS[topic].type), TOPICS[topic].qos)
        for i, (topic, msg) in enumerate(msgs):
            bag.write(topic, msg, 500_000_000 + i * 100_000_000)
    return image, gazes, fx


def test_report_of_a_run_folder_draws_the_first_image_from_its_bag(tmp_path):
    run_dir = tmp_path / 'runs' / '20261215-000000'
    run_dir.mkdir(parents=True)
    combined_results(run_dir / 'combined.json')
    image, gazes, fx = small_bag(run_dir / 'bag')
    done = report(run_dir, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    figures = ['combined_outcomes.png', 'foveation_saccades.png', 'foveation_success_vs_region.png',
               'saccade_path.png']
    for name in figures:
        check_png(run_dir / name)
    page = (run_dir / 'report.html').read_text()
    check_embedded(page, run_dir, figures)
    assert '<td>missed</td>' in page and 'grasped 1/2' in page
    assert 'Error histograms: left out; an eval_grasp --json results file gives it' in page

    # the path starts at the first gaze's left input-region centre and follows the gazes
    from eyehand_experiments.report import fixations_in_first_image, path_from_bag
    info = path_from_bag(run_dir / 'bag')
    np.testing.assert_array_equal(info['image'], image)   # the image before the first command, not after it
    np.testing.assert_allclose(info['gazes'], gazes)
    pts = fixations_in_first_image(info['gazes'], info['fx'], info['cx'], info['cy'])
    np.testing.assert_allclose(pts[0], (160 + fx * math.tan(0.05), 120), atol=1e-9)
    assert pts[1][0] > pts[0][0] and pts[1][1] > pts[0][1]   # panned right (pan more negative), tilted further down
    assert info['half'] == pytest.approx(math.sqrt(0.0025 * 256 * 192) / 2)


@pytest.mark.parametrize('case', ['missing', 'unknown kind', 'not json', 'empty folder'])
def test_bad_input_is_one_line_and_exit_2(tmp_path, case):
    if case == 'missing':
        arg, expect = tmp_path / 'nope.json', 'no such file or folder'
    elif case == 'unknown kind':
        arg, expect = tmp_path / 'other.json', 'not a results file of eval_foveation, eval_grasp or eval_combined'
        arg.write_text(json.dumps({'throughput': 3, 'runs': []}))
    elif case == 'not json':
        arg, expect = tmp_path / 'broken.json', 'not JSON'
        arg.write_text('{"trials": 3,')
    else:
        arg, expect = tmp_path / 'empty', 'no results JSON'
        arg.mkdir()
    done = report(arg, cwd=tmp_path)
    assert done.returncode == 2, (case, done.stdout, done.stderr)
    err = done.stderr.strip()
    assert err.count('\n') == 0 and err.startswith(f'eyehand_report: {arg}: ') and expect in err, (case, err)
    assert 'Traceback' not in done.stderr and not list(tmp_path.glob('**/report.html'))


def test_the_report_module_imports_no_ros_at_load():
    code = ('import sys, eyehand_experiments.report; '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "rosbags") or m.endswith("_msgs")]; '
            'print(bad); sys.exit(1 if bad else 0)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
