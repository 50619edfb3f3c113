"""``eyehand_results``: the results tables, written from the evaluation JSON files.

    eyehand_results RUNS_OR_JSON ... [--out docs/results.md] [--readme-table] [--splice README.md]

An input is a JSON file written by ``eval_foveation --json``, ``eval_grasp
--json`` or ``eval_combined --json`` (``scripts/run_graph.sh`` writes
``runs/<time>/combined.json``), or a folder, searched recursively for them;
each file's kind is told from its keys, and other JSON files in a folder are
passed over. Every number in the tables is read from a file, never typed: the
command, conditions, code version and date of each row come from the file's
``provenance`` (eyehand_common.provenance); a file from before provenance was
recorded is still shown, its conditions marked unknown. The paper's number is
beside each measure.

``--out`` writes every run as markdown (docs/results.md); ``--readme-table``
prints the one short table of the README (one row per measure, from the
newest run under today's defaults); ``--splice FILE`` puts that table between
the markers ``<!-- results:begin -->`` and ``<!-- results:end -->`` of FILE.
With none of the three, the full markdown goes to standard output. A file that
is not JSON, or a results file without what its kind must hold, is one error
line naming it and exit code 2.
"""
import argparse
import json
import math
import os
import shlex
import sys
from pathlib import Path

from eyehand_common.io import atomic_write
from eyehand_common.provenance import command_line
from .report import ReportError, kind_of
from .report import read_json as report_json

from .grasp_collection import GRASP_HEIGHT

BEGIN = '<!-- results:begin -->'
END = '<!-- results:end -->'
KINDS = {'foveation': 'eval_foveation', 'eye_arm': 'eval_grasp', 'combined': 'eval_combined'}
MODEL_NAMES = {'abstract_rnn': 'abstract RNN', 'lut': 'look-up table', 'gmr': 'GMR', 'mlp': 'MLP'}
UNKNOWN = 'unknown (no provenance in this file: written before it was recorded)'

# The paper's numbers (Hoffmann, Schenck and Moeller; DESIGN.md section 5): the one table in the code.
PAPER = (
    ('foveation, 1% centre region, 100 trials', '99/100 succeed, 2.05 saccades (SD 1.42)'),
    ('foveation, 0.25% centre region', '69/100, 3.61 saccades (SD 2.19)'),
    ('foveation training', '350,000 random movements -> 40,000 samples; MLP 30 hidden; 12,000 RProp epochs'),
    ('eye-arm data', '4069 patterns, 60-d, 2 IK solutions per placement'),
    ('eye-arm test (200 patterns)', 'position error (3.5, 4.2) mm on table, 1.6 mm vertical; orientation 2.9 deg'),
    ('look-up-table baseline', '(6.5, 7.5) mm, 3.7 deg'),
    ('graspable (geometric model)', '92.5%'),
    ('combined, 10 trials', 'foveation 9/10 (2.9 saccades, 0.25% criterion), grasped 6/10'),
    ('combined, journal version (Biol. Cybern. 2005)', '94% of trials fixated and grasped'),
)
PAPER_FOVEATION = {0.01: '99/100, 2.05 saccades (SD 1.42)', 0.0025: '69/100, 3.61 saccades (SD 2.19)'}
# eval_grasp's measures: (JSON key, name, unit, the paper's abstract RNN, the paper's look-up table)
GRASP_MEASURES = (
    ('error_x_mm', 'x error on the table, mm', 'mm', 3.5, 6.5),
    ('error_y_mm', 'y error on the table, mm', 'mm', 4.2, 7.5),
    ('error_z_mm', 'vertical (z) error, mm', 'mm', 1.6, None),
    ('orientation_error_deg', 'orientation error, deg', 'deg', 2.9, 3.7),
    ('graspable_fraction', 'graspable', '%', 0.925, None),
)
PAPER_COMBINED = '6/10 grasped, 9/10 fixated, 2.9 saccades; journal version 94%'
COMBINED_COUNTS = ('refusals', 'recalls', 'contacts')   # per-trial counts, when the file holds them

# The commands that make each README row with today's defaults (shown while a row has no file).
MAKE = {
    'foveation_0.01': 'eval_foveation --trials 100 --region 0.01 --seed 21 --json runs/results/foveation_1pct.json',
    'foveation_0.0025': ('eval_foveation --trials 100 --region 0.0025 --seed 21 '
                         '--json runs/results/foveation_025pct.json'),
    'eye_arm': 'eval_grasp --models abstract_rnn lut --json runs/results/eye_arm.json',
    'combined': 'bash scripts/run_graph.sh --trials 100',
}
# Options that choose what is run, not under which conditions: a file whose command has only these is a
# run under the defaults of its code version (None: any value; a set: only these values).
NEUTRAL_OPTIONS = {
    'eval_foveation': {'--trials': None, '--region': None, '--seed': None, '--robot-seed': None, '--json': None,
                       '--no-progress': None, '--jobs': None, '--scheduler': None},
    'eval_grasp': {'--train-seed': None, '--test-seed': None, '--robot-seed': None, '--json': None,
                   '--models': None, '--jobs': None, '--scheduler': None, '--no-progress': None,
                   '--grasp-height': {GRASP_HEIGHT}},   # set to today's default, it changes nothing
    'eval_combined': {'--trials': None, '--seed': None, '--robot-seed': None, '--num-objects': {'0'},
                      '--recorded': None, '--json': None, '--no-progress': None, '--timeout-s': None,
                      '--graph-timeout-s': None, '--start-graph': None, '--log-dir': None, '--jobs': None,
                      '--scheduler': None},
}
FLAGS = {'--no-progress', '--recorded', '--start-graph'}


class ResultsError(Exception):
    """A bad input or output: one line for the user."""


# --- reading ---------------------------------------------------------------------------------------------

def read_json(path):
    try:
        return report_json(path)
    except ReportError as exc:
        raise ResultsError(str(exc)) from None


def find_inputs(paths):
    """[(path, kind, data)] of every results file given or under a folder given, each file once; and the
    number of other JSON files passed over in folders."""
    found, seen, passed_over = [], set(), 0
    for given in paths:
        p = Path(given)
        if p.is_dir():
            files = sorted(f for f in p.rglob('*.json')
                           if f.is_file() and not any(part.startswith('.') for part in f.relative_to(p).parts))
            explicit = False
        elif p.is_file():
            files, explicit = [p], True
        else:
            raise ResultsError(f'{p}: no such file or folder')
        for f in files:
            key = f.resolve()
            if key in seen:
                continue
            seen.add(key)
            data = read_json(f)
            if isinstance(data, dict) and isinstance(data.get('sweep'), dict) and isinstance(data.get('runs'), list):
                # a sweep over robots (eval_* --robot-seed A-B): each run is the command's own report
                runs = [(run, kind_of(run)) for run in data['runs']]
                bad = [i for i, (_, kind) in enumerate(runs) if kind is None]
                if bad:
                    raise ResultsError(f'{f}: run {bad[0]} of the sweep is not a results report')
                found += [(f, kind, run) for run, kind in runs]
                continue
            kind = kind_of(data)
            if kind is None:
                if explicit:
                    keys = ', '.join(sorted(data)[:6]) if isinstance(data, dict) else type(data).__name__
                    raise ResultsError(f'{f}: not a results file of eval_foveation, eval_grasp or eval_combined '
                                       f'(its keys: {keys or "none"})')
                passed_over += 1
                continue
            found.append((f, kind, data))
    return found, passed_over


def _number(value, what):
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{what} is {value!r}, not a number')
    return float(value)


def _optional(value, what):
    return None if value is None else _number(value, what)


def changed(argv):
    """The options (as 'name value') of the command line ``argv`` (program first) that change the conditions
    from the defaults (NEUTRAL_OPTIONS); None for an unknown program."""
    if not argv:
        return None
    allowed = NEUTRAL_OPTIONS.get(os.path.basename(str(argv[0])))
    if allowed is None:
        return None
    args = [str(a) for a in argv[1:]]
    if '--ros-args' in args:
        args = args[:args.index('--ros-args')]
    out, i = [], 0
    while i < len(args):
        a = args[i]
        if not a.startswith('--'):   # a value of a multi-value option (--models abstract_rnn lut)
            i += 1
            continue
        name, eq, value = a.partition('=')
        if not eq and name not in FLAGS:
            value = args[i + 1] if i + 1 < len(args) else ''
            i += 1
        if name not in allowed or (allowed[name] is not None and value not in allowed[name]):
            out.append(f'{name} {value}'.strip())
        i += 1
    return out


def neutral(argv):
    """True when the command line ``argv`` (program first) sets only options that leave the conditions at
    the defaults (NEUTRAL_OPTIONS); False when it sets another; None for an unknown program."""
    options = changed(argv)
    return None if options is None else not options


class Run:
    """One results file, read: its numbers, conditions and provenance."""

    def __init__(self, path, kind, data):
        self.path, self.kind, self.data = Path(path), kind, data
        try:
            self._read(data)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            what = f'no {exc.args[0]!r}' if isinstance(exc, KeyError) else str(exc)
            raise ResultsError(f'{path}: a malformed {KINDS[kind]} result ({what})') from None

    def _read(self, d):
        prov = d.get('provenance')
        if prov is not None and not isinstance(prov, dict):
            raise ValueError('its provenance is not an object')
        self.provenance = prov
        if self.kind == 'foveation':
            self.trials = int(_number(d['trials'], 'trials'))
            self.successes = int(_number(d['successes'], 'successes'))
            self.region = _number(d['region'], 'region')
            self.mean = _optional(d.get('mean_saccades'), 'mean_saccades')
            self.sd = _optional(d.get('sd_saccades'), 'sd_saccades')
            self.path_kind = str(d['path'])
            self.ground_truth = _optional(d.get('ground_truth_successes'), 'ground_truth_successes')
        elif self.kind == 'eye_arm':
            if not isinstance(d['models'], dict) or not d['models']:
                raise ValueError('models is empty')
            self.models = {}
            for name, row in d['models'].items():
                if not isinstance(row, dict):
                    raise ValueError(f'models.{name} is not an object')
                self.models[name] = {key: _optional(row.get(key), f'models.{name}.{key}')
                                     for key in [m[0] for m in GRASP_MEASURES] + ['graspable_geometric']}
        else:
            self.trials = int(_number(d['trials'], 'trials'))
            self.grasped = int(_number(d['grasped'], 'grasped'))
            self.fixated = int(_number(d['fixated'], 'fixated'))
            self.fixated_and_grasped = _optional(d.get('fixated_and_grasped'), 'fixated_and_grasped')
            self.mean = _optional(d.get('mean_saccades'), 'mean_saccades')
            self.sd = _optional(d.get('sd_saccades'), 'sd_saccades')
            if not isinstance(d['outcomes'], dict) or not isinstance(d['records'], list):
                raise ValueError('outcomes or records is of the wrong type')
            self.counts = {}
            for key in COMBINED_COUNTS:
                if key in d:
                    self.counts[key] = d[key]
                elif d['records'] and all(isinstance(r, dict) and key in r for r in d['records']):
                    self.counts[key] = sum(_number(r[key], f'records.{key}') for r in d['records'])

    # provenance, shown
    @property
    def command(self):
        if not self.provenance:
            return None
        parent = self.provenance.get('parent_command') or ''
        if 'run_graph.sh' in parent:   # eval_combined started by the main job: show the user's command
            words = parent.split() if parent.count("'") % 2 else shlex.split(parent)
            at = [i for i, w in enumerate(words) if w.endswith('run_graph.sh')]
            if at:
                return shlex.join(['bash', 'scripts/run_graph.sh'] + words[at[0] + 1:])
        return self.provenance.get('command') or (shlex.join(map(str, self.provenance['argv']))
                                                  if self.provenance.get('argv') else None)

    @property
    def defaults(self):
        """True: run under its code version's defaults; False: with options that change them; None: unknown."""
        if not self.provenance:
            return None
        return neutral(self.provenance.get('argv'))

    @property
    def end(self):
        return (self.provenance or {}).get('end_utc') or ''

    def version_date(self):
        if not self.provenance:
            return 'unknown'
        end = self.end
        return f'{self.provenance.get("code_version", "unknown")}, {end[:10] or "date unknown"}'

    def conditions(self):
        d = self.data
        robot = f'robot {d.get("robot_seed", "unknown")}'
        if self.kind == 'foveation':
            parts = [f'{self.path_kind} path', robot, f'{d.get("objects", "?")} objects', f'eval seed {d.get("seed")}']
        elif self.kind == 'eye_arm':
            parts = [robot, f'gaze {d.get("gaze", "?")}', f'grasp height {d.get("grasp_height", "?")}',
                     f'{d.get("patterns", "?")} training / {d.get("test_patterns", "?")} test patterns',
                     f'{d.get("units", "?")} units', f'{d.get("components", "?")} directions',
                     f'variance floor {d.get("min_variance", "?")}',
                     f'train seed {d.get("train_seed")}, test seed {d.get("test_seed")}']
        else:
            parts = [robot, f'{self.trials} trials', f'eval seed {d.get("seed")}']
            if d.get('error'):
                parts.append(f'stopped early: {d["error"]}')
        if not self.provenance:
            parts.append('conditions otherwise unknown (no provenance)')
        elif self.defaults is False:
            parts.append('options that change the defaults (see the command)')
        if self.provenance:
            p = self.provenance
            host = p.get('host') or {}
            wall = p.get('wall_seconds')
            parts.append(f'{host.get("cpu_count", "?")} CPUs' + (f', {_duration(wall)} wall' if wall is not None else ''))
        return ', '.join(parts)


def read_runs(paths):
    found, passed_over = find_inputs(paths)
    return [Run(p, k, d) for p, k, d in found], passed_over


# --- writing ---------------------------------------------------------------------------------------------

def _duration(seconds):
    try:
        s = float(seconds)
    except (TypeError, ValueError):
        return '?'
    return f'{s:.0f} s' if s < 120 else f'{s / 60:.0f} min' if s < 7200 else f'{s / 3600:.1f} h'


def _f(v, digits=2):
    return '-' if v is None or (isinstance(v, float) and not math.isfinite(v)) else f'{v:.{digits}f}'


def _pct(v):
    return '-' if v is None else f'{100 * v:.1f}%'


def _cell(text):
    return str(text).replace('|', '\\|').replace('\n', ' ')


def _code(text):
    return '`' + text + '`' if text else UNKNOWN


def table(head, rows):
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(_cell(c) for c in r) + ' |' for r in rows]
    return '\n'.join(lines)


def foveation_value(run):
    sd = '' if run.sd is None else f' (SD {_f(run.sd)})'
    return f'{run.successes}/{run.trials}, {_f(run.mean)} saccades{sd}'


def grasp_value(run, key, unit):
    def one(name):
        v = run.models.get(name, {}).get(key)
        return _pct(v) if unit == '%' else _f(v)
    lut = f' (look-up table {one("lut")})' if 'lut' in run.models else ''
    return one('abstract_rnn') + lut if 'abstract_rnn' in run.models else f'look-up table {one("lut")}'


def grasp_paper(rnn, lut, unit):
    def f(v):
        return '-' if v is None else f'{100 * v:.1f}%' if unit == '%' else f'{v:g}'
    return f(rnn) + (f' (look-up table {f(lut)})' if lut is not None else ' (look-up table: not reported)'
                     if unit != '%' else '')


def combined_value(run):
    return (f'{run.grasped}/{run.trials} grasped (fixated {run.fixated}, {_f(run.mean)} saccades)')


def _newest(runs):
    """The run to show for a measure: the newest under the defaults; if no run of the measure has provenance,
    the first without (marked unknown)."""
    measured = sorted((r for r in runs if r.defaults), key=lambda r: r.end)
    if measured:
        return measured[-1]
    unknown = [r for r in runs if r.provenance is None]
    return unknown[0] if unknown else None


def _robot(run):
    return str(run.data.get('robot_seed', 'unknown'))


def _per_robot(runs):
    """The run to show for each robot (:func:`_newest` of its runs), in the order of the robots' newest runs;
    [None] when there is none."""
    robots = {}
    for r in runs:
        robots.setdefault(_robot(r), []).append(r)
    shown = [run for run in (_newest(rs) for rs in robots.values()) if run is not None]
    return sorted(shown, key=lambda r: r.end) or [None]


def _label(name, run, several):
    return f'{name}, robot {_robot(run)}' if several and run is not None else name


def readme_rows(runs):
    """The README's rows: [measure, result, paper, command, version and date], per measure one row for each
    robot with a run under the defaults (its newest)."""
    fov = {region: [r for r in runs if r.kind == 'foveation' and r.path_kind == 'rendered'
                    and math.isclose(r.region, region, rel_tol=1e-6)] for region in PAPER_FOVEATION}
    rows = []
    for region, paper in PAPER_FOVEATION.items():
        shown = _per_robot(fov[region])
        for run in shown:
            name = _label(f'foveation, {100 * region:g}% centre region (rendered, eval_foveation)', run, True)
            rows.append(_row(name, run, foveation_value(run) if run else None, paper,
                             MAKE[f'foveation_{region:g}']))
    grasps = _per_robot([r for r in runs if r.kind == 'eye_arm' and ('abstract_rnn' in r.models)])
    for key, name, unit, rnn, lut in GRASP_MEASURES:
        for grasp in grasps:
            label = _label(f'eye-arm model, {name} (eval_grasp)', grasp, True)
            rows.append(_row(label, grasp, grasp_value(grasp, key, unit) if grasp else None,
                             grasp_paper(rnn, lut, unit), MAKE['eye_arm']))
    for combined in _per_robot([r for r in runs if r.kind == 'combined']):
        rows.append(_row(_label('combined: grasped, lifted 5 cm and held 1 s (eval_combined)', combined, True),
                         combined, combined_value(combined) if combined else None, PAPER_COMBINED,
                         MAKE['combined']))
    return rows


def changed_options(run):
    """The options of a run's command that change the defaults ('the defaults' when none do)."""
    return ' '.join(changed((run.provenance or {}).get('argv')) or []) or 'the defaults'


def crutch_rows(runs):
    """The eye-arm runs of every robot that has more than one, each with the options it changed: what each
    shortcut or choice is worth on the same robot."""
    robots = {}
    for r in runs:
        if r.kind == 'eye_arm' and 'abstract_rnn' in r.models and r.provenance:
            robots.setdefault(_robot(r), []).append(r)
    rows = []
    for robot, rs in robots.items():
        if len(rs) < 2:
            continue
        for r in sorted(rs, key=lambda r: r.end):
            m = r.models['abstract_rnn']
            rows.append([f'robot {robot}: {changed_options(r)}',
                         ' / '.join(_f(m.get(k)) for k, *_ in GRASP_MEASURES[:4]), _pct(m.get('graspable_fraction')),
                         _code(r.command), r.version_date()])
    return rows


CRUTCH_HEAD = ['eye-arm run (options that change the defaults)', 'abstract RNN x / y / z mm, orientation deg',
               'graspable', 'command', 'code version, date']


def _row(name, run, value, paper, make):
    if run is None:
        return [name, 'not yet measured under today\'s defaults', paper, f'`{make}`', '-']
    if run.provenance is None:
        return [name, f'{value} ({run.path}; conditions unknown)', paper, UNKNOWN, 'unknown']
    return [name, value, paper, _code(run.command), run.version_date()]


README_HEAD = ['measure', 'this project', 'paper', 'command', 'code version, date']


def readme_table(runs):
    text = table(README_HEAD, readme_rows(runs))
    crutches = crutch_rows(runs)
    if crutches:
        text += ('\n\nWhat each option is worth, on the same robot (the abstract RNN of eval_grasp; paper: 3.5 / 4.2 / '
                 '1.6 mm, 2.9 deg, 92.5%):\n\n' + table(CRUTCH_HEAD, crutches))
    return text


def results_markdown(runs, generated_by, passed_over=0):
    out = ['# Results', '',
           f'Generated by `{generated_by}` from {len(runs)} evaluation JSON file(s); do not edit it by hand, '
           'run the command again. Every number here is read from the file named in its row; the command, '
           'conditions, code version and date come from that file\'s provenance. The paper\'s number is beside '
           'each measure. The deviations from the paper are described in [deviations.md](deviations.md).', '',
           '## Summary: the newest run of each measure under the defaults', '',
           'The README\'s table. A row not yet measured gives the command that measures it.', '',
           readme_table(runs), '']
    fov = sorted((r for r in runs if r.kind == 'foveation'), key=lambda r: (r.region, r.end, str(r.path)),
                 reverse=True)
    out += ['## Foveation (eval_foveation)', '']
    if fov:
        out.append(table(
            ['file', 'centre region', 'successes, saccades', 'ground-truth check', 'paper', 'command', 'conditions',
             'code version, date'],
            [[f'`{r.path}`', f'{100 * r.region:g}%', foveation_value(r),
              '-' if r.ground_truth is None else f'{r.ground_truth:.0f}/{r.trials}',
              PAPER_FOVEATION.get(round(r.region, 6), '-'), _code(r.command), r.conditions(), r.version_date()]
             for r in fov]))
    else:
        out.append('No eval_foveation file given.')
    grasp = sorted((r for r in runs if r.kind == 'eye_arm'), key=lambda r: (r.end, str(r.path)), reverse=True)
    out += ['', '## Eye-arm model (eval_grasp)', '']
    if grasp:
        out += ['Each cell: the abstract RNN, then the look-up table. GMR and the MLP, where the file has them, '
                'under "other models" (x / y / z mm, orientation deg, graspable).', '']
        has_geometric = any(m.get('graspable_geometric') is not None for r in grasp for m in r.models.values())
        head = ['file'] + [name for _, name, _, _, _ in GRASP_MEASURES]
        head += ['graspable, geometric rule'] if has_geometric else []
        head += ['other models', 'command', 'conditions', 'code version, date']
        rows = []
        for r in grasp:
            row = [f'`{r.path}`'] + [grasp_value(r, k, u) for k, _, u, _, _ in GRASP_MEASURES]
            if has_geometric:
                row.append(grasp_value(r, 'graspable_geometric', '%'))
            others = [f'{MODEL_NAMES.get(n, n)}: ' + ' / '.join(_f(m[k]) for k, *_ in GRASP_MEASURES[:4])
                      + f', {_pct(m["graspable_fraction"])}' for n, m in r.models.items() if n not in ('abstract_rnn', 'lut')]
            row += ['; '.join(others) or '-', _code(r.command), r.conditions(), r.version_date()]
            rows.append(row)
        paper = ['paper'] + [grasp_paper(rnn, lut, u) for _, _, u, rnn, lut in GRASP_MEASURES]
        paper += ['-'] if has_geometric else []
        rows.append(paper + ['-', '-', '-', '-'])
        out.append(table(head, rows))
    else:
        out.append('No eval_grasp file given.')
    combined = sorted((r for r in runs if r.kind == 'combined'), key=lambda r: (r.end, str(r.path)), reverse=True)
    out += ['', '## Combined experiment (eval_combined)', '']
    if combined:
        counts = [k for k in COMBINED_COUNTS if any(k in r.counts for r in combined)]
        head = ['file', 'grasped', 'fixated', 'fixated and grasped', 'mean saccades (SD)', 'outcomes'] + counts
        head += ['command', 'conditions', 'code version, date']
        rows = []
        for r in combined:
            fg = '-' if r.fixated_and_grasped is None else f'{r.fixated_and_grasped:.0f}/{r.trials}'
            outcomes = ', '.join(f'{k} {v}' for k, v in sorted(r.data['outcomes'].items()))
            rows.append([f'`{r.path}`', f'{r.grasped}/{r.trials}', f'{r.fixated}/{r.trials}', fg,
                         f'{_f(r.mean)} ({_f(r.sd)})', outcomes or '-']
                        + [_count(r.counts.get(k)) for k in counts]
                        + [_code(r.command), r.conditions(), r.version_date()])
        rows.append(['paper', '6/10', '9/10', 'journal version: 94%', '2.9', '-'] + ['-'] * len(counts)
                    + ['-', '-', '-'])
        out.append(table(head, rows))
    else:
        out.append('No eval_combined file given.')
    out += ['', '## The paper\'s numbers', '', table(['measure', 'paper'], [list(p) for p in PAPER]), '']
    if passed_over:
        out += [f'{passed_over} other JSON file(s) in the folders given were not results files and are not shown.',
                '']
    return '\n'.join(out)


def _count(v):
    if v is None:
        return '-'
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return f'{v:g}'
    return json.dumps(v)


def splice(path, text):
    """Replace what is between the results markers of the markdown file ``path`` with ``text``."""
    path = Path(path)
    try:
        page = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultsError(f'{path}: cannot read it ({getattr(exc, "strerror", None) or exc})') from None
    if page.count(BEGIN) != 1 or page.count(END) != 1 or page.index(BEGIN) > page.index(END):
        raise ResultsError(f'{path}: needs one {BEGIN} followed by one {END} line to put the table between')
    head, rest = page.split(BEGIN)
    _, tail = rest.split(END)
    write(path, f'{head}{BEGIN}\n{text.strip()}\n{END}{tail}')


def write(path, text):
    try:
        with atomic_write(path, 'w') as f:
            f.write(text if text.endswith('\n') else text + '\n')
    except OSError as exc:
        raise ResultsError(f'{path}: cannot write it ({exc.strerror or exc})') from None


def main(argv=None):
    parser = argparse.ArgumentParser(prog='eyehand_results', description=__doc__.split('\n\n')[0],
                                     epilog='Inputs: JSON files of eval_foveation, eval_grasp and eval_combined, or '
                                            'folders searched recursively for them (runs/).')
    parser.add_argument('inputs', nargs='*', metavar='RUNS_OR_JSON', help='results JSON file or folder')
    parser.add_argument('--out', default=None, metavar='FILE', help='write the full tables here (docs/results.md)')
    parser.add_argument('--readme-table', action='store_true', help="print the README's one table")
    parser.add_argument('--splice', default=None, metavar='FILE',
                        help=f'put the README table between {BEGIN} and {END} in this markdown file')
    args = parser.parse_args(argv)
    try:
        runs, passed_over = read_runs(args.inputs)
        if args.out:
            generated_by = shlex.join(command_line(argv, 'eyehand_results'))
            write(args.out, results_markdown(runs, generated_by, passed_over))
            print(f'eyehand_results: {len(runs)} file(s) -> {args.out}', file=sys.stderr)
        if args.splice:
            splice(args.splice, readme_table(runs))
            print(f'eyehand_results: the README table -> {args.splice}', file=sys.stderr)
        if args.readme_table:
            print(readme_table(runs))
        if not (args.out or args.splice or args.readme_table):
            print(results_markdown(runs, shlex.join(command_line(argv, 'eyehand_results')), passed_over))
    except ResultsError as exc:
        print(f'eyehand_results: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
