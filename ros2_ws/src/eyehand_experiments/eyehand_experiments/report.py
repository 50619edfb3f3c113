"""``eyehand_report``: the paper's figures from a run folder or a results JSON.

    eyehand_report INPUT [INPUT ...] [--out DIR]

An INPUT is a results JSON of ``eval_foveation``, ``eval_grasp`` or
``eval_combined`` (the kind is told from its keys), or a folder: every
results JSON in it (``scripts/run_graph.sh``'s run folder holds
``combined.json``) and its rosbag2 bag (``bag/``). The report is PNG
figures plus one self-contained ``report.html`` (the figures embedded as
data URIs, so the page works when copied alone), written to ``--out``
(default: the folder given, or ``<json stem>_report/`` beside a JSON).

Figures, each where its input holds what it needs (a line in the page names
the input that would give a figure left out):

- ``foveation_saccades.png``: saccades per successful trial, for each centre
  region (eval_foveation; eval_combined's fixated trials);
- ``foveation_success_vs_region.png``: success rate against region size,
  with the paper's two points;
- ``saccade_path.png``: trial 0's fixations drawn on its first left image
  (a rendered eval_foveation run, or a run folder whose bag holds images);
- ``eye_arm_errors.png``: x, y, z and orientation error histograms of the
  abstract RNN, the look-up table, GMR and the MLP (eval_grasp);
- ``recall_units.png``: the units' centres and covariance ellipses over the
  training patterns, as in the paper's Figure 5, with one test recall
  (eval_grasp's model and coded-patterns files);
- ``combined_outcomes.png``: the combined experiment's outcomes, beside a
  table of its trials (eval_combined).

ROS-free except for reading a bag (eyehand_common.bag, imported only then).
"""
import argparse
import base64
import html
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

PAPER_FOVEATION = {0.01: (0.99, 2.05, 1.42), 0.0025: (0.69, 3.61, 2.19)}   # success rate, mean, SD
PAPER_COMBINED = {'fixated': 0.9, 'grasped': 0.6}
METHOD_NAMES = {'abstract_rnn': 'abstract RNN', 'lut': 'look-up table', 'gmr': 'GMR', 'mlp': 'MLP'}
ERROR_AXES = (('error_x_mm', 'x error (mm)'), ('error_y_mm', 'y error (mm)'), ('error_z_mm', 'z error (mm)'),
              ('orientation_error_deg', 'orientation error (deg)'))


class ReportError(Exception):
    """A bad input: one line for the user."""


class LeftOut(Exception):
    """A figure its inputs cannot give; the message says which input would."""


def kind_of(data):
    """'foveation', 'eye_arm', 'combined' or None, from a results JSON's keys."""
    if not isinstance(data, dict):
        return None
    keys = set(data)
    if {'successes', 'region', 'trials', 'path'} <= keys:
        return 'foveation'
    if {'models', 'train_seed', 'test_seed'} <= keys:
        return 'eye_arm'
    if {'records', 'fixated', 'grasped', 'outcomes'} <= keys:
        return 'combined'
    return None


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f'{path}: cannot read it ({exc.strerror or exc})') from None
    except json.JSONDecodeError as exc:
        raise ReportError(f'{path}: not JSON ({exc.msg}, line {exc.lineno})') from None


def _is_bag(path):
    return path.is_dir() and ((path / 'metadata.yaml').is_file() or any(path.glob('*.mcap'))
                              or any(path.glob('*.db3')))


def load_inputs(paths):
    """{'foveation': [(path, data)], 'eye_arm': [...], 'combined': [...], 'bags': [path], 'skipped': [...]}."""
    found = {'foveation': [], 'eye_arm': [], 'combined': [], 'bags': [], 'skipped': []}
    for given in paths:
        p = Path(given)
        if p.is_dir():
            before = sum(len(found[k]) for k in ('foveation', 'eye_arm', 'combined', 'bags'))
            for j in sorted(p.glob('*.json')):
                try:
                    data = read_json(j)
                except ReportError as exc:
                    found['skipped'].append(str(exc))
                    continue
                kind = kind_of(data)
                if kind is None:
                    found['skipped'].append(f'{j}: not a results file of eval_foveation, eval_grasp or eval_combined')
                else:
                    found[kind].append((j, data))
            for b in [p] + sorted(d for d in p.iterdir() if d.is_dir()):
                if _is_bag(b):
                    found['bags'].append(b)
            if sum(len(found[k]) for k in ('foveation', 'eye_arm', 'combined', 'bags')) == before:
                raise ReportError(f'{p}: no results JSON of eval_foveation, eval_grasp or eval_combined '
                                  f'and no bag in this folder')
        elif p.is_file():
            data = read_json(p)
            kind = kind_of(data)
            if kind is None:
                keys = ', '.join(sorted(data)[:6]) if isinstance(data, dict) else type(data).__name__
                raise ReportError(f'{p}: not a results file of eval_foveation, eval_grasp or eval_combined '
                                  f'(its keys: {keys or "none"})')
            found[kind].append((p, data))
        else:
            raise ReportError(f'{p}: no such file or folder')
    return found


def _resolve(name, beside):
    """A file named in a results JSON: as given, else beside that JSON."""
    if not name:
        return None
    p = Path(name)
    if p.is_file():
        return p
    q = Path(beside).parent / p.name
    return q if q.is_file() else None


# -- geometry of the pan-tilt head (the convention of /joint_states' pan_joint and tilt_joint) --------------
def head_axes(pan, tilt):
    """Head forward, left, up unit vectors: pan about world z, tilt about the panned y (positive looks down)."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    return (np.array([cp * ct, sp * ct, -st]), np.array([-sp, cp, 0.0]), np.array([cp * st, sp * st, ct]))


def fixations_in_first_image(gazes, fx, cx, cy, fy=None):
    """Pixel (u, v) in the first left image of each gaze's fixation direction: the centre of the left input
    region (camera x = cx + fx tan(vergence / 2), the software vergence), carried into the first gaze's camera
    as a pure rotation (the camera's 4-5 cm offset from the pan-tilt pivot is neglected: a few pixels)."""
    fy = fx if fy is None else fy
    f0, l0, u0 = head_axes(*gazes[0][:2])
    points = []
    for pan, tilt, vergence in gazes:
        f, l, u = head_axes(pan, tilt)
        x = math.tan(vergence / 2.0)
        d = f - x * l
        z = float(d @ f0)
        points.append((fx * float(-d @ l0) / z + cx, fy * float(-d @ u0) / z + cy))
    return np.array(points)


# -- data gathered from the inputs -------------------------------------------------------------------------
def foveation_groups(found):
    """One entry per (source, centre region): trials, successes and the saccades of the successful trials."""
    groups = []
    for path, d in found['foveation']:
        records = d.get('records')
        sacc = [r['saccades'] for r in records if r['success']] if records is not None else None
        groups.append({'label': f'eval_foveation, {d["path"]} ({path.name})', 'region': float(d['region']),
                       'trials': int(d['trials']), 'successes': int(d['successes']), 'saccades': sacc})
    for path, d in found['combined']:
        records = d['records']
        if not records:
            continue
        regions = sorted({float(r.get('centre_region', 0.0025)) for r in records})
        for region in regions:
            rs = [r for r in records if float(r.get('centre_region', 0.0025)) == region]
            groups.append({'label': f'eval_combined, graph ({path.name})', 'region': region, 'trials': len(rs),
                           'successes': sum(1 for r in rs if r['fixated']),
                           'saccades': [r['saccades'] for r in rs if r['fixated']]})
    return groups


def path_from_foveation(found):
    """Trial 0 of a rendered eval_foveation run: image, gazes, target pixel, region half side, intrinsics."""
    for path, d in found['foveation']:
        image_file = _resolve(d.get('first_image_file'), path)
        records = d.get('records') or []
        if image_file is None or not records or not records[0].get('history') or 'camera' not in d:
            continue
        from matplotlib.image import imread
        cam = d['camera']
        history = np.asarray(records[0]['history'], dtype=float)
        w, h = cam['input_size']
        shift = cam['fx'] * math.tan(history[0, 2] / 2.0)
        target = (history[0, 3] + cam['cx'] + shift - w / 2.0, history[0, 5] + cam['cy'] - h / 2.0)
        return {'image': imread(image_file), 'gazes': history[:, :3], 'target': target,
                'half': math.sqrt(d['region'] * w * h) / 2.0, 'fx': cam['fx'], 'cx': cam['cx'], 'cy': cam['cy'],
                'success': records[0]['success'], 'source': f'eval_foveation ({path.name}), trial 0',
                'region': d['region']}
    return None


def path_from_bag(bag):
    """Trial 0 of a recorded graph run: the first left image after the first goal, the gaze at each stage
    (the /foveation/gaze before each pan/tilt command, then the result's) and the camera intrinsics."""
    from eyehand_common.bag import read_bag
    from eyehand_common.interfaces import (
        FOVEATION_GAZE, FOVEATION_GOAL, FOVEATION_RESULT, LEFT_CAMERA_INFO, LEFT_IMAGE, PAN_TILT_COMMANDS,
    )
    from eyehand_common.messages import deserialize

    topics = (FOVEATION_GOAL, PAN_TILT_COMMANDS, FOVEATION_GAZE, FOVEATION_RESULT, LEFT_IMAGE, LEFT_CAMERA_INFO)
    goal = False
    k = None
    last_left = first_left = None
    gaze = None
    gazes, result = [], None
    try:
        for topic, typename, _t, data in read_bag(bag, topics=topics, raw=True):
            if topic == LEFT_CAMERA_INFO and k is None:
                k = np.asarray(deserialize(data, typename).k, dtype=float).reshape(3, 3)
            elif topic == FOVEATION_GOAL:
                goal = True
            elif not goal:
                continue
            elif topic == LEFT_IMAGE and first_left is None:
                last_left = (data, typename)
            elif topic == FOVEATION_GAZE:
                g = deserialize(data, typename)
                gaze = (g.pan, g.tilt, g.vergence)
            elif topic == PAN_TILT_COMMANDS and gaze is not None:
                if first_left is None:
                    first_left = last_left
                gazes.append(gaze)
            elif topic == FOVEATION_RESULT:
                result = deserialize(data, typename)
                if first_left is None:
                    first_left = last_left
                break
    except Exception as exc:   # a damaged or foreign bag: one line
        raise LeftOut(f'the bag {bag} could not be read ({type(exc).__name__}: {" ".join(str(exc).split())[:120]})')
    if result is None:
        raise LeftOut(f'the bag {bag} holds no {FOVEATION_RESULT} after a goal')
    if first_left is None:
        raise LeftOut(f'the bag {bag} holds no {LEFT_IMAGE} (record it without --bag-without-images)')
    if k is None:
        raise LeftOut(f'the bag {bag} holds no {LEFT_CAMERA_INFO}')
    from eyehand_common.images import from_image_msg
    image = np.array(from_image_msg(deserialize(*first_left)))
    gazes.append((result.pan, result.tilt, result.vergence))
    fov = result.foveated_image
    half = math.sqrt(result.centre_region * fov.width * fov.height) / 2.0 if fov.width else None
    return {'image': image, 'gazes': np.asarray(gazes, dtype=float), 'target': None, 'half': half,
            'fx': k[0, 0], 'cx': k[0, 2], 'cy': k[1, 2], 'fy': k[1, 1], 'success': bool(result.success),
            'source': f'graph run, bag {bag}, trial 0', 'region': float(result.centre_region)}


# -- figures -------------------------------------------------------------------------------------------------
def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(fig, out, name):
    path = Path(out) / name
    fig.savefig(path, dpi=110, bbox_inches='tight')
    _plt().close(fig)
    return path


def fig_saccades(groups, out):
    groups = [g for g in groups if g['saccades'] is not None]
    if not groups:
        raise LeftOut('an eval_foveation --json results file (written by this version: per-trial records) or an '
                      'eval_combined results file gives the saccades per trial')
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    top = max([max(g['saccades'], default=0) for g in groups] + [3])
    bins = np.arange(0, top + 1)
    width = 0.8 / len(groups)
    for i, g in enumerate(sorted(groups, key=lambda g: -g['region'])):
        counts = np.bincount(np.asarray(g['saccades'], dtype=int), minlength=top + 1)[:top + 1]
        s = np.asarray(g['saccades'], dtype=float)
        stats = f'{s.mean():.2f} (SD {s.std(ddof=1):.2f})' if len(s) > 1 else (f'{s.mean():.2f}' if len(s) else '-')
        ax.bar(bins - 0.4 + width * (i + 0.5), counts, width,
               label=f'{100 * g["region"]:g}% region: {g["label"]}; {g["successes"]}/{g["trials"]} succeeded, '
                     f'mean {stats}')
    ax.set_ylim(0, ax.get_ylim()[1] * 1.3)   # room for the legend
    right = top
    for region, (_, mean, _) in PAPER_FOVEATION.items():
        if any(abs(g['region'] - region) < 1e-9 for g in groups):
            ax.axvline(mean, ls='--', lw=1, color='grey')
            ax.text(mean + 0.05, ax.get_ylim()[1] * 0.5, f'paper, {100 * region:g}% region: mean {mean}', fontsize=8,
                    color='grey', rotation=90, va='center')
            right = max(right, math.ceil(mean))
    ax.set_xlim(-0.6, right + 0.6)
    ax.set_xticks(np.arange(0, right + 1))
    ax.set_xlabel('saccades to foveate the target (successful trials)')
    ax.set_ylabel('trials')
    ax.set_title('Saccades per trial for each centre region')
    ax.legend(fontsize=7, loc='upper right')
    return _save(fig, out, 'foveation_saccades.png'), \
        'Saccades per successful trial, for each centre region (a square of that fraction of the input image area ' \
        'around its centre, in both input images); dashed: the paper\'s means.'


def fig_success_vs_region(groups, out):
    if not groups:
        raise LeftOut('an eval_foveation or eval_combined results file gives the success rate against region size')
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    by_label = {}
    for g in groups:
        by_label.setdefault(g['label'], []).append(g)
    for label, gs in by_label.items():
        gs = sorted(gs, key=lambda g: g['region'])
        ax.plot([100 * g['region'] for g in gs], [100 * g['successes'] / g['trials'] for g in gs], 'o-',
                label=f'{label} ({", ".join(str(g["trials"]) for g in gs)} trials)')
    regions = sorted(PAPER_FOVEATION)
    ax.plot([100 * r for r in regions], [100 * PAPER_FOVEATION[r][0] for r in regions], 'kx--', label='paper (100 trials)')
    ax.set_xscale('log')
    ax.set_xticks([100 * r for r in sorted({g['region'] for g in groups} | set(regions))])
    ax.get_xaxis().set_major_formatter(plt.FuncFormatter(lambda v, _: f'{v:g}%'))
    ax.set_xlabel('centre region (fraction of the input image area)')
    ax.set_ylabel('trials foveated within 10 saccades (%)')
    ax.set_ylim(0, 105)
    ax.set_title('Foveation success against region size')
    ax.legend(fontsize=7, loc='lower right')
    return _save(fig, out, 'foveation_success_vs_region.png'), \
        'Share of trials whose target was brought into the centre region of both input images within 10 saccades.'


def fig_saccade_path(found, out):
    info = path_from_foveation(found)
    notes = []
    if info is None:
        for bag in found['bags']:
            try:
                info = path_from_bag(bag)
                break
            except LeftOut as exc:
                notes.append(str(exc))
    if info is None:
        raise LeftOut('; '.join(notes) if notes else
                      'a rendered eval_foveation --json run (without --geometric; it writes <stem>_trial0_first_left.png) '
                      'or a run_graph.sh folder whose bag holds the left images gives the saccade path')
    plt = _plt()
    image = info['image']
    pts = fixations_in_first_image(info['gazes'], info['fx'], info['cx'], info['cy'], info.get('fy'))
    fig, ax = plt.subplots(figsize=(6.4, 5))
    ax.imshow(image)
    ax.plot(pts[:, 0], pts[:, 1], '-', color='white', lw=2.5)
    ax.plot(pts[:, 0], pts[:, 1], 'o-', color='tab:orange', lw=1.2, ms=5, label='fixation after each saccade')
    for i, (u, v) in enumerate(pts):
        ax.annotate(str(i), (u, v), xytext=(4, -4), textcoords='offset points', color='white', fontsize=9,
                    fontweight='bold')
    if info['half']:
        h = info['half']
        u, v = pts[-1]
        ax.add_patch(plt.Rectangle((u - h, v - h), 2 * h, 2 * h, fill=False, color='cyan', lw=1.2,
                                   label=f'centre region ({100 * info["region"]:g}%) at the last fixation'))
    if info['target'] is not None:
        ax.plot(*info['target'], '+', color='lime', ms=14, mew=2, label='target as first selected')
    ax.set_xlim(0, image.shape[1])
    ax.set_ylim(image.shape[0], 0)
    ax.set_title(f'{info["source"]}: {len(pts) - 1} saccade(s), {"foveated" if info["success"] else "failed"}',
                 fontsize=9)
    ax.legend(fontsize=7, loc='lower left')
    return _save(fig, out, 'saccade_path.png'), \
        'The first left camera image of the trial, with the fixation (the centre of the left input region) at the ' \
        'start (0) and after each saccade, carried into this image as a rotation of the camera.'


def _eye_arm_input(found):
    if not found['eye_arm']:
        raise LeftOut('an eval_grasp --json results file gives it')
    return found['eye_arm'][0]


def fig_eye_arm_errors(found, out):
    path, d = _eye_arm_input(found)
    methods = [(m, v['per_pattern']) for m, v in d['models'].items() if 'per_pattern' in v]
    if not methods:
        raise LeftOut(f'{path.name} holds summaries only; an eval_grasp --json run of this version adds the '
                      f'per-pattern errors')
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    floor = 1e-2
    for ax, (key, label) in zip(axes.flat, ERROR_AXES):
        values = [np.maximum(np.asarray(p[key], dtype=float), floor) for _, p in methods]
        top = max(float(v.max()) for v in values)
        bins = np.geomspace(floor, max(top, 10 * floor) * 1.05, 40)
        for (m, p), v in zip(methods, values):
            raw = np.asarray(p[key], dtype=float)
            ax.hist(v, bins=bins, histtype='step', lw=1.5, label=f'{METHOD_NAMES.get(m, m)} (mean {raw.mean():.2f})')
        for m, row in d.get('paper', {}).items():
            if row.get(key) is not None:
                ax.axvline(row[key], ls=':', lw=1, color='grey')
        ax.set_xscale('log')
        ax.set_xlabel(f'{label}; values below {floor:g} drawn at {floor:g}')
        ax.set_ylabel('test patterns')
        ax.legend(fontsize=7)
    fig.suptitle(f'Eye-arm model errors per test pattern ({d["test_patterns"]} test, {d["patterns"]} training '
                 f'patterns, {d["units"]} units; {path.name}); dotted: the paper\'s means (abstract RNN, look-up table)',
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, out, 'eye_arm_errors.png'), \
        'Error of the grasp posture each method recalls for each test pattern, from its forward kinematics ' \
        '(absolute x, y on the table and z, and the gripper yaw modulo the brick\'s 180 deg symmetry); log axes, ' \
        'since GMR and the MLP, which average the inverse-kinematics branches, err by two orders of magnitude more.'


def _pc1(Z):
    Z = Z - Z.mean(0)
    _, _, vt = np.linalg.svd(Z, full_matrices=False)
    return vt[0]


def fig_recall_units(found, out):
    path, d = _eye_arm_input(found)
    model_file = _resolve(d.get('model_file'), path)
    coded_file = _resolve(d.get('coded_patterns_file'), path)
    if model_file is None or coded_file is None:
        raise LeftOut(f'the eye-arm model and coded-patterns files named in {path.name} (model_file, '
                      f'coded_patterns_file; eval_grasp --json of this version writes them beside its JSON) '
                      f'give it{"" if "model_file" in d else ": the file names none"}')
    try:
        with np.load(model_file, allow_pickle=False) as m:
            means, comps = np.asarray(m['rnn_means'], float), np.asarray(m['rnn_components'], float)
            eig, noise = np.asarray(m['rnn_eigenvalues'], float), np.asarray(m['rnn_noise_variance'], float)
            inputs = np.asarray(m['rnn_input_columns'], int)
        with np.load(coded_file, allow_pickle=False) as c:
            X = np.asarray(c['train'], float)
            queries, outputs, units = (np.asarray(c[k]) for k in ('queries', 'outputs', 'units'))
    except (OSError, KeyError, ValueError) as exc:
        raise LeftOut(f'{model_file} or {coded_file} could not be read ({type(exc).__name__}: {exc})')
    dim = means.shape[1]
    outs = np.setdiff1d(np.arange(dim), inputs)
    if X.shape[1] != dim:
        raise LeftOut(f'{coded_file}: patterns of {X.shape[1]} dimensions, the model has {dim}')
    # two axes as in the paper's Figure 5: one through the clamped inputs, one through the recalled outputs
    P = np.zeros((2, dim))
    P[0, inputs] = _pc1(X[:, inputs])
    P[1, outs] = _pc1(X[:, outs])
    centre = X.mean(0)
    xy = (X - centre) @ P.T
    cxy = (means - centre) @ P.T
    PW = np.einsum('pd,kqd->kpq', P, comps)                           # (K, 2, q)
    cov = noise[:, None, None] * np.eye(2) + np.einsum('kpq,kq,krq->kpr', PW, eig - noise[:, None], PW)
    plt = _plt()
    from matplotlib.patches import Ellipse
    fig, ax = plt.subplots(figsize=(7, 5.5))
    ax.plot(xy[:, 0], xy[:, 1], '.', ms=2, color='0.6', label=f'training patterns ({len(X)})')
    win = int(units[0]) if len(units) else -1
    for k in range(len(means)):
        w, v = np.linalg.eigh(cov[k])
        angle = math.degrees(math.atan2(v[1, 1], v[0, 1]))
        hl = k == win
        ax.add_patch(Ellipse(cxy[k], 2 * math.sqrt(max(w[1], 0)), 2 * math.sqrt(max(w[0], 0)), angle=angle, fill=False,
                             lw=1.8 if hl else 0.6, color='tab:red' if hl else 'tab:blue', alpha=1 if hl else 0.5))
    ax.plot(cxy[:, 0], cxy[:, 1], '+', color='tab:blue', ms=5, label=f'unit centres ({len(means)})')
    if len(queries):
        q = np.zeros(dim)
        q[inputs] = queries[0]
        qx = (q - centre) @ P[0]
        ax.axvline(qx, color='tab:green', lw=1.2, label='constraint: test query 0\'s clamped inputs')
        o = np.asarray(outputs[0], float)
        full = np.zeros(dim)
        full[outs if len(o) == len(outs) else np.arange(dim)] = o
        ax.plot(qx, (full - centre) @ P[1], 'o', color='tab:red', ms=7,
                label=f'recalled point (winning unit {win}, red ellipse)')
    ax.set_xlabel('RNN input: 1st principal component of the clamped dimensions (pan, tilt, shape)')
    ax.set_ylabel('RNN output: 1st principal component of the arm postures')
    ax.set_title(f'Recall in the abstract RNN (cf. the paper\'s Figure 5); {model_file.name}', fontsize=9)
    ax.legend(fontsize=7, loc='best')
    return _save(fig, out, 'recall_units.png'), \
        'The coded training patterns and the units of the mixture of PPCA projected on two axes: the first principal ' \
        'component of the input dimensions and that of the output dimensions. Ellipses: each unit\'s covariance ' \
        'projected on this plane, at one standard deviation (normalised Mahalanobis distance 1). A query clamps the ' \
        'inputs (the green line); recall picks the point of that line nearest a unit in Mahalanobis distance.'


def fig_combined(found, out):
    if not found['combined']:
        raise LeftOut('an eval_combined --json results file or a run_graph.sh run folder gives it')
    path, d = found['combined'][0]
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), gridspec_kw={'width_ratios': [1, 1.4]})
    n = max(int(d['trials']), 1)
    names = ['fixated', 'grasped', 'fixated and grasped']
    ours = [d['fixated'] / n, d['grasped'] / n, d['fixated_and_grasped'] / n]
    paper = [PAPER_COMBINED['fixated'], PAPER_COMBINED['grasped'], 0.94]
    x = np.arange(3)
    a1.bar(x - 0.2, [100 * v for v in ours], 0.4, label=f'this run ({d["trials"]} trials)')
    a1.bar(x + 0.2, [100 * v for v in paper], 0.4, color='0.6', label='paper (10 trials; last: journal version)')
    a1.set_xticks(x, names, fontsize=8)
    a1.set_ylabel('trials (%)')
    a1.set_ylim(0, 110)
    a1.legend(fontsize=7, loc='lower right')
    outcomes = d['outcomes'] or {}
    labels = sorted(outcomes, key=lambda o: -outcomes[o])
    a2.bar(labels, [outcomes[o] for o in labels], color=['tab:green' if o == 'grasped' else 'tab:red' for o in labels])
    for i, o in enumerate(labels):
        a2.text(i, outcomes[o], str(outcomes[o]), ha='center', va='bottom', fontsize=8)
    a2.set_ylabel('trials')
    a2.set_xlim(-0.5, max(len(labels), 3) - 0.5)
    a2.yaxis.set_major_locator(plt.MaxNLocator(integer=True))
    a2.set_title('outcome of each trial', fontsize=9)
    a2.tick_params(axis='x', labelsize=8, rotation=20)
    fig.suptitle(f'Combined experiment: goal "red" -> foveate -> grasp -> lift ({path.name}, seed {d.get("seed")})',
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, out, 'combined_outcomes.png'), \
        'Grasped = the brick lifted by at least 5 cm and still held 1 s later, judged on the simulator\'s ground truth.'


# -- the page -------------------------------------------------------------------------------------------------
def _table(head, rows):
    esc = html.escape
    return ('<table><tr>' + ''.join(f'<th>{esc(str(h))}</th>' for h in head) + '</tr>'
            + ''.join('<tr>' + ''.join(f'<td>{esc(str(c))}</td>' for c in r) + '</tr>' for r in rows) + '</table>')


def _fmt(v, digits=2):
    return '-' if v is None or (isinstance(v, float) and not math.isfinite(v)) else f'{v:.{digits}f}'


def foveation_table(found):
    rows = []
    for path, d in found['foveation']:
        paper = PAPER_FOVEATION.get(round(d['region'], 6))
        rows.append([path.name, d['path'], f'{100 * d["region"]:g}%', f'{d["successes"]}/{d["trials"]}',
                     _fmt(d['mean_saccades']), _fmt(d['sd_saccades']),
                     f'{round(100 * paper[0])}/100, {paper[1]} (SD {paper[2]})' if paper else '-'])
    return _table(['file', 'path', 'centre region', 'successes', 'mean saccades', 'SD', 'paper'], rows) if rows else ''


def eye_arm_table(found):
    if not found['eye_arm']:
        return ''
    path, d = found['eye_arm'][0]
    rows = []
    for name, r in list(d['models'].items()) + [('paper ' + k, v) for k, v in d.get('paper', {}).items()]:
        g = r.get('graspable_fraction')
        rows.append([METHOD_NAMES.get(name, name)] + [_fmt(r.get(k)) for k, _ in ERROR_AXES]
                    + ['-' if g is None else f'{100 * g:.1f}%'])
    return _table(['model', 'x mm', 'y mm', 'z mm', 'orientation deg', 'graspable'], rows)


def combined_table(found):
    if not found['combined']:
        return ''
    path, d = found['combined'][0]
    rows = []
    for r in d['records']:
        b = r.get('brick_pose', {})
        lift = r.get('hold_lift_m')
        rows.append([r['trial'], _fmt(b.get('x'), 3), _fmt(b.get('y'), 3),
                     _fmt(math.degrees(b['yaw']) if 'yaw' in b else None, 1), 'yes' if r['fixated'] else 'no',
                     r['saccades'], r['outcome'], '-' if lift is None else f'{1e3 * lift:.0f}',
                     'yes' if r['grasped'] else 'no', _fmt(r.get('seconds'), 1)])
    ms = d.get('mean_saccades')
    summary = (f'<p>{d["trials"]} trials, seed {d.get("seed")}: fixated {d["fixated"]}/{d["trials"]}, grasped '
               f'{d["grasped"]}/{d["trials"]}, fixated and grasped {d["fixated_and_grasped"]}/{d["trials"]}; mean '
               f'saccades {_fmt(ms)} over fixated trials. Paper: 9/10 fixated, 6/10 grasped, 2.9 saccades; '
               f'journal version 94%.' + (f' The run stopped early: {html.escape(d["error"])}' if d.get('error') else '')
               + '</p>')
    return summary + _table(['trial', 'x m', 'y m', 'yaw deg', 'fixated', 'saccades', 'outcome', 'lift mm', 'held',
                             's'], rows)


SECTIONS = (
    ('Foveation', ((fig_saccades, 'Saccades per trial'), (fig_success_vs_region, 'Success rate against region size'),
                   (fig_saccade_path, 'A trial\'s saccade path')), foveation_table),
    ('Eye-arm model', ((fig_eye_arm_errors, 'Error histograms'),
                       (fig_recall_units, 'Units over the training patterns (Figure 5)')), eye_arm_table),
    ('Combined experiment', ((fig_combined, 'Outcomes'),), combined_table),
)


def build(found, out):
    """Write the figures and report.html into ``out``; returns (html path, figure paths, left-out lines)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups = foveation_groups(found)
    parts, figures, left_out = [], [], []
    for title, figs, table in SECTIONS:
        parts.append(f'<h2>{html.escape(title)}</h2>')
        t = table(found)
        if t:
            parts.append(t)
        for fn, name in figs:
            try:
                arg = groups if fn in (fig_saccades, fig_success_vs_region) else found
                path, caption = fn(arg, out)
            except LeftOut as exc:
                line = f'{name}: left out; {exc}'
                left_out.append(line)
                parts.append(f'<p class="left-out">{html.escape(line)}</p>')
                continue
            figures.append(path)
            data = base64.b64encode(path.read_bytes()).decode('ascii')
            parts.append(f'<figure><img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'
                         f'<figcaption><b>{html.escape(name)}</b> ({html.escape(path.name)}). '
                         f'{html.escape(caption)}</figcaption></figure>')
    inputs = [str(p) for k in ('foveation', 'eye_arm', 'combined') for p, _ in found[k]] + \
        [f'{b} (bag)' for b in found['bags']]
    extra = ''
    for k, what in (('eye_arm', 'eval_grasp'), ('combined', 'eval_combined')):
        if len(found[k]) > 1:
            extra += (f'<p>Only the first {what} file, {html.escape(str(found[k][0][0]))}, is drawn; '
                      f'{len(found[k]) - 1} more given.</p>')
    skipped = ''.join(f'<li>{html.escape(s)}</li>' for s in found['skipped'])
    page = ('<!DOCTYPE html><html><head><meta charset="utf-8"><title>eyehand report</title><style>'
            'body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}'
            'img{max-width:100%}figure{margin:1em 0}figcaption{font-size:90%;color:#333}'
            'table{border-collapse:collapse;font-size:85%;margin:.5em 0}td,th{border:1px solid #bbb;padding:2px 6px}'
            '.left-out{color:#a40}</style></head><body><h1>eyehand report</h1><p>Inputs:</p><ul>'
            + ''.join(f'<li>{html.escape(i)}</li>' for i in inputs) + '</ul>'
            + (f'<p>Skipped:</p><ul>{skipped}</ul>' if skipped else '') + extra + ''.join(parts)
            + '<p>Made by eyehand_report.</p></body></html>\n')
    html_path = out / 'report.html'
    tmp = out / '.report.html.tmp'
    tmp.write_text(page)
    os.replace(tmp, html_path)
    return html_path, figures, left_out


def main(argv=None):
    parser = argparse.ArgumentParser(prog='eyehand_report', description=__doc__.split('\n\n')[0],
                                     epilog='Inputs: results JSONs of eval_foveation, eval_grasp, eval_combined, '
                                            'or folders holding them (a run_graph.sh run folder, with its bag).')
    parser.add_argument('inputs', nargs='+', metavar='INPUT', help='results JSON or folder')
    parser.add_argument('--out', default=None, metavar='DIR',
                        help='where the figures and report.html go (default: the first folder given, '
                             'else <json stem>_report/ beside the first JSON)')
    args = parser.parse_args(argv)
    try:
        found = load_inputs(args.inputs)
        first = Path(args.inputs[0])
        out = Path(args.out) if args.out else (first if first.is_dir() else first.parent / f'{first.stem}_report')
        html_path, figures, left_out = build(found, out)
    except ReportError as exc:
        print(f'eyehand_report: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'eyehand_report: cannot write the report: {exc.filename or ""} {exc.strerror or exc}', file=sys.stderr)
        return 2
    for line in left_out:
        print(f'eyehand_report: {line}', file=sys.stderr)
    print(f'eyehand_report: {len(figures)} figure(s) and {html_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
