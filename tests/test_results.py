"""eyehand_results and the provenance block: the tables hold the JSON files' own numbers and commands, a file
without provenance is marked, the splice touches only what is between the markers, and a bad input is one
line naming the file with exit code 2."""
import json
import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT
from eyehand_common.provenance import code_version, provenance
from eyehand_experiments import results

VENV_BIN = ROOT / '.venv' / 'bin'


def fov_json(successes=97, mean=1.43, sd=0.54, region=0.01, path='rendered', prov=True, argv=None, end=None):
    d = {'trials': 100, 'successes': successes, 'mean_saccades': mean, 'sd_saccades': sd, 'region': region,
         'seed': 21, 'objects': 30, 'path': path, 'robot_seed': '3', 'seconds': 12.0, 'records': [], 'camera': {},
         'ground_truth_successes': successes - 1, 'lost': 0}
    if prov:
        d['provenance'] = provenance(argv or ['--trials', '100', '--region', str(region), '--seed', '21',
                                              '--json', 'x.json'], prog='eval_foveation', robot_seed=3, eval_seed=21)
        if end:
            d['provenance']['end_utc'] = end
    return d


def grasp_json(prov=True, argv=None, end=None, x=2.56, lut_x=8.85):
    row = {'error_x_mm': x, 'error_y_mm': 1.9, 'error_z_mm': 0.46, 'orientation_error_deg': 1.71,
           'graspable_fraction': 0.995}
    lut = {'error_x_mm': lut_x, 'error_y_mm': 7.28, 'error_z_mm': 0.2, 'orientation_error_deg': 3.52,
           'graspable_fraction': 0.935}
    d = {'train_seed': 0, 'test_seed': 0, 'patterns': 4069, 'test_patterns': 200, 'units': 320, 'components': 10,
         'min_variance': 1e-3, 'models': {'abstract_rnn': row, 'lut': lut}, 'paper': {}, 'gaze': 'learned',
         'robot_seed': '3', 'grasp_height': 'touch'}
    if prov:
        d['provenance'] = provenance(argv or ['--models', 'abstract_rnn', 'lut', '--robot-seed', '3'],
                                     prog='eval_grasp', robot_seed=3, train_seed=0, test_seed=0)
        if end:
            d['provenance']['end_utc'] = end
    return d


def combined_json(prov=True):
    records = [{'trial': i, 'fixated': True, 'grasped': i != 2, 'saccades': 2, 'outcome': 'grasped' if i != 2 else
                'dropped', 'refusals': 0, 'recalls': 1, 'contacts': int(i == 2)} for i in range(4)]
    d = {'trials': 4, 'seed': 0, 'robot_seed': '3', 'fixated': 4, 'grasped': 3, 'fixated_and_grasped': 3,
         'mean_saccades': 2.0, 'sd_saccades': 0.0, 'outcomes': {'dropped': 1, 'grasped': 3}, 'paper': {},
         'records': records}
    if prov:
        d['provenance'] = provenance(['--trials', '4', '--json', 'c.json'], prog='eval_combined', robot_seed=3,
                                     eval_seed=0)
    return d


def write(folder, name, data):
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def rows_of(markdown):
    """The cells of every markdown table row (header and separator rows left out)."""
    out = []
    for line in markdown.splitlines():
        if line.startswith('| ') and not line.startswith('|---'):
            out.append([c.strip() for c in re.split(r'(?<!\\)\|', line)[1:-1]])
    return out


def readme_row(markdown, measure_start):
    match = [r for r in rows_of(markdown) if r[0].startswith(measure_start)]
    assert len(match) == 1, (measure_start, markdown)
    return match[0]


def test_provenance_block():
    p = provenance(['--trials', '5', '--json', 'a b.json'], prog='eval_foveation', robot_seed='ideal', eval_seed=21)
    assert p['argv'] == ['eval_foveation', '--trials', '5', '--json', 'a b.json']
    assert p['command'] == "eval_foveation --trials 5 --json 'a b.json'"
    assert p['seeds'] == {'robot_seed': 'ideal', 'eval_seed': 21}
    assert p['host']['cpu_count'] == os.cpu_count()
    assert p['wall_seconds'] >= 0 and p['start_utc'] <= p['end_utc']
    assert p['code_version'] != 'unknown'   # this test runs in the checkout
    json.dumps(p)


def test_code_version_outside_a_checkout_is_unknown(tmp_path, monkeypatch):
    assert code_version(tmp_path) == 'unknown'
    monkeypatch.setenv('PATH', str(tmp_path))   # no git at all: still no failure
    assert code_version() == 'unknown'


def test_the_code_version_is_the_one_the_process_started_with(monkeypatch):
    from eyehand_common import provenance as module
    started = module.CODE_VERSION_AT_START
    assert started != 'unknown'                    # this test runs in the checkout
    monkeypatch.setattr(module, 'code_version', lambda path=None: 'a-later-commit')
    assert provenance()['code_version'] == started


def test_tables_hold_the_files_numbers_and_commands(tmp_path):
    runs = tmp_path / 'runs'
    write(runs, 'a/fov_1.json', fov_json(97, 1.43, 0.54, 0.01))
    write(runs, 'b/deep/fov_025.json', fov_json(91, 2.37, 1.12, 0.0025))
    write(runs, 'grasp.json', grasp_json())
    write(runs, 'run1/combined.json', combined_json())
    write(runs, 'bench.json', {'parts': {}})   # another kind of JSON in the folder: passed over
    out = tmp_path / 'results.md'
    assert results.main([str(runs), '--out', str(out)]) == 0
    md = out.read_text()
    row = readme_row(md, 'foveation, 1% centre region (')
    assert row[1] == '97/100, 1.43 saccades (SD 0.54)' and row[2].startswith('99/100, 2.05')
    assert row[3] == '`eval_foveation --trials 100 --region 0.01 --seed 21 --json x.json`'
    assert readme_row(md, 'foveation, 0.25% centre region (')[1] == '91/100, 2.37 saccades (SD 1.12)'
    x = readme_row(md, 'eye-arm model, x error')
    assert x[1] == '2.56 (look-up table 8.85)' and x[2] == '3.5 (look-up table 6.5)'
    assert x[3] == '`eval_grasp --models abstract_rnn lut --robot-seed 3`'
    assert readme_row(md, 'eye-arm model, graspable')[1] == '99.5% (look-up table 93.5%)'
    combined = readme_row(md, 'combined:')
    assert combined[1].startswith('3/4 grasped (fixated 4, 2.00 saccades')
    assert combined[3] == '`eval_combined --trials 4 --json c.json`'
    # the full tables: each file's row with its command, conditions and code version
    full = [r for r in rows_of(md) if r[0].startswith('`')]
    assert {r[0] for r in full} == {f'`{runs / n}`' for n in ('a/fov_1.json', 'b/deep/fov_025.json', 'grasp.json',
                                                              'run1/combined.json')}
    grasp_row = next(r for r in full if r[0].endswith('grasp.json`'))
    assert '`eval_grasp --models abstract_rnn lut --robot-seed 3`' in grasp_row
    assert any('robot 3' in c and 'grasp height touch' in c for c in grasp_row)
    assert code_version() in grasp_row[-1]
    combined_row = next(r for r in full if r[0].endswith('combined.json`'))
    assert combined_row[6:9] == ['0', '4', '1']   # refusals, recalls, contacts summed over the trials
    assert '1 other JSON file(s)' in md


def test_a_file_without_provenance_is_shown_and_marked(tmp_path):
    write(tmp_path, 'old_fov.json', fov_json(88, 1.9, 0.7, 0.01, prov=False))
    write(tmp_path, 'old_grasp.json', grasp_json(prov=False))
    runs, _ = results.read_runs([tmp_path])
    md = results.results_markdown(runs, 'eyehand_results')
    row = readme_row(md, 'foveation, 1% centre region (')
    assert row[1] == f'88/100, 1.90 saccades (SD 0.70) ({tmp_path / "old_fov.json"}; conditions unknown)'
    assert row[3] == results.UNKNOWN and row[4] == 'unknown'
    full = next(r for r in rows_of(md) if r[0] == f'`{tmp_path / "old_grasp.json"}`')
    assert full[1] == '2.56 (look-up table 8.85)'
    assert results.UNKNOWN in full and any('conditions otherwise unknown' in c for c in full)


def test_nothing_measured_says_so_with_the_command(tmp_path):
    table = results.readme_table([])
    rows = rows_of(table)[1:]
    assert len(rows) == 8   # foveation 1% and 0.25%, x, y, z, orientation, graspable, combined
    for r in rows:
        assert r[1] == "not yet measured under today's defaults" and r[3].startswith('`')
    assert readme_row(table, 'combined:')[3] == '`bash scripts/run_graph.sh --trials 100`'


def test_the_readme_takes_the_newest_run_under_the_defaults(tmp_path):
    write(tmp_path, 'g_old.json', grasp_json(end='2026-12-01T00:00:00+00:00', x=3.11))
    write(tmp_path, 'g_new.json', grasp_json(end='2026-12-02T00:00:00+00:00', x=3.22))
    write(tmp_path, 'g_ablation.json', grasp_json(argv=['--gaze', 'analytic'], end='2026-12-03T00:00:00+00:00',
                                                  x=1.03))
    runs, _ = results.read_runs([tmp_path])
    assert readme_row(results.readme_table(runs), 'eye-arm model, x error')[1].startswith('3.22 ')
    assert results.neutral(['eval_grasp', '--models', 'abstract_rnn', 'lut', '--robot-seed=4'])
    assert results.neutral(['/x/.venv/bin/eval_combined', '--trials', '3', '--num-objects', '0', '--recorded'])
    assert results.neutral(['eval_combined', '--num-objects', '5']) is False
    assert results.neutral(['eval_foveation', '--geometric']) is False


def test_splice_replaces_only_between_the_markers(tmp_path):
    readme = tmp_path / 'README.md'
    before = '# eyehand\n\nintro | with a pipe\n\n'
    after = '\n\nthe rest, untouched\n'
    readme.write_text(before + results.BEGIN + '\nold table\n' + results.END + after)
    write(tmp_path, 'runs/fov.json', fov_json())
    assert results.main([str(tmp_path / 'runs'), '--splice', str(readme)]) == 0
    text = readme.read_text()
    head, rest = text.split(results.BEGIN)
    middle, tail = rest.split(results.END)
    assert head == before and tail == after
    assert 'old table' not in middle and '97/100, 1.43 saccades' in middle
    assert results.main([str(tmp_path / 'runs'), '--splice', str(readme)]) == 0
    assert readme.read_text() == text   # splicing again changes nothing


def run_cli(*args, cwd):
    exe = VENV_BIN / 'eyehand_results'
    cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'eyehand_experiments.results']
    return subprocess.run(cmd + [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize('content, says', [
    ('{"trials": 100, "successes": ', 'not JSON'),
    (json.dumps({'trials': 100, 'successes': 'many', 'region': 0.01, 'path': 'rendered'}),
     'a malformed eval_foveation result'),
    (json.dumps({'models': {'abstract_rnn': {'error_x_mm': [1]}}, 'train_seed': 0, 'test_seed': 0}),
     'a malformed eval_grasp result'),
    (json.dumps({'records': [], 'fixated': 0, 'outcomes': {}}), 'not a results file'),
])
def test_a_bad_file_is_one_line_naming_it(tmp_path, content, says):
    bad = write(tmp_path, 'runs/sub/bad.json', content)
    write(tmp_path, 'runs/good.json', fov_json())
    given = bad if says == 'not a results file' else tmp_path / 'runs'   # in a folder, other JSON is passed over
    done = run_cli(given, '--out', tmp_path / 'results.md', cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in done.stderr
    assert lines[0].startswith(f'eyehand_results: {bad}: ') and says in lines[0]
    assert not (tmp_path / 'results.md').exists()


def test_missing_markers_and_missing_inputs_are_one_line(tmp_path):
    (tmp_path / 'README.md').write_text('# no markers\n')
    done = run_cli('--splice', 'README.md', cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count('\n') == 1 and 'README.md: needs one' in done.stderr
    assert (tmp_path / 'README.md').read_text() == '# no markers\n'
    done = run_cli('nowhere', '--readme-table', cwd=tmp_path)
    assert done.returncode == 2 and done.stderr == 'eyehand_results: nowhere: no such file or folder\n'


@pytest.mark.processes
def test_eval_foveation_writes_its_provenance_and_the_table_reads_it(tmp_path):
    """The real writer: a tiny controller, eval_foveation on the geometric path, then eyehand_results."""
    from eyehand_experiments.foveation_collection import collect_geometric, make_geometry
    from eyehand_foveation.controller import FoveationController

    _, sv = make_geometry()
    s = collect_geometric(20000, seed=1, progress=False)
    model = FoveationController(n_hidden=30, epochs=200, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'])
    model_path = model.save(tmp_path / 'fov.npz')
    out = tmp_path / 'runs' / 'fov.json'
    out.parent.mkdir()
    cmd = [VENV_BIN / 'eval_foveation', '--geometric', '--trials', '3', '--seed', '4', '--region', '0.01',
           '--model', model_path, '--json', out, '--no-progress']
    done = subprocess.run([str(c) for c in cmd], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    p = data['provenance']
    assert p['argv'][0] == 'eval_foveation' and p['argv'][1:] == [str(c) for c in cmd[1:]]
    assert p['seeds'] == {'robot_seed': 'ideal', 'eval_seed': 4}
    assert p['wall_seconds'] > 0 and p['code_version'] != 'unknown'
    assert {'trials', 'successes', 'mean_saccades', 'region', 'path', 'records'} <= set(data)
    runs, _ = results.read_runs([tmp_path / 'runs'])
    md = results.results_markdown(runs, 'eyehand_results runs')
    row = next(r for r in rows_of(md) if r[0] == f'`{out}`')
    def shown(v):   # NaN (no success, or only one) is shown as '-'
        return f'{v:.2f}' if v == v else '-'
    assert row[2] == f'{data["successes"]}/3, {shown(data["mean_saccades"])} saccades (SD {shown(data["sd_saccades"])})'
    assert row[5] == '`' + p['command'] + '`'


def test_a_sweep_file_is_read_run_by_run(tmp_path):
    from eyehand_experiments.results import find_inputs
    run = {'successes': 97, 'region': 0.0025, 'trials': 100, 'path': 'rendered', 'robot_seed': '101',
           'mean_saccades': 1.3, 'sd_saccades': 0.5}
    sweep = {'sweep': {'robot_seeds': ['101', '102'], 'scheduler': None},
             'runs': [run, dict(run, robot_seed='102', successes=95)]}
    (tmp_path / 'sweep.json').write_text(json.dumps(sweep))
    found, _ = find_inputs([tmp_path])
    assert [(k, d['robot_seed'], d['successes']) for _, k, d in found] == [('foveation', '101', 97),
                                                                          ('foveation', '102', 95)]
    (tmp_path / 'sweep.json').write_text(json.dumps(dict(sweep, runs=[run, {'what': 1}])))
    with pytest.raises(Exception, match='run 1 of the sweep'):
        find_inputs([tmp_path])


def test_the_readme_table_has_a_row_per_robot_and_what_each_option_is_worth(tmp_path):
    """Each measure gets one row per robot (its newest run under the defaults); a robot with more than one
    eye-arm run gets the comparison table, each run named by the options it changed."""
    other = grasp_json(x=4.1, end='2026-12-23T00:00:00Z')
    other['robot_seed'] = '9'
    other['provenance']['argv'] = ['eval_grasp', '--models', 'abstract_rnn', 'lut', '--robot-seed', '9']
    changed = grasp_json(x=7.7, end='2026-12-24T00:00:00Z',
                         argv=['--models', 'abstract_rnn', 'lut', '--robot-seed', '3', '--gripper-opening-mm', '60'])
    write(tmp_path, 'a.json', grasp_json(end='2026-12-22T00:00:00Z'))
    write(tmp_path, 'b.json', other)
    write(tmp_path, 'c.json', changed)
    runs, _ = results.read_runs([tmp_path])
    text = results.readme_table(runs)
    assert readme_row(text, 'eye-arm model, x error on the table, mm (eval_grasp), robot 3')[1].startswith('2.56')
    assert readme_row(text, 'eye-arm model, x error on the table, mm (eval_grasp), robot 9')[1].startswith('4.10')
    rows = [r for r in rows_of(text) if r[0].startswith('robot 3: ')]
    assert [r[0] for r in rows] == ['robot 3: the defaults', 'robot 3: --gripper-opening-mm 60']
    assert rows[1][1].startswith('7.70 / ')
    assert not any(r[0].startswith('robot 9: ') for r in rows_of(text))   # one run: nothing to compare
