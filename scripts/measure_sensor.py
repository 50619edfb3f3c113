"""The vision pipeline's statistics on rendered images of a true robot, and the simulator's fast sensor mode
(eyehand_sim.fast_sensor) measured from them and checked against them.

    .venv/bin/python scripts/measure_sensor.py --robot-seed 0 --movements 400
    .venv/bin/python scripts/measure_sensor.py --robot-seed 0 --movements 1500 --save-rendered r0_s0.npz
    .venv/bin/python scripts/measure_sensor.py --fit r0_s0.npz r1_s0.npz ... --json docs/runs/fast_sensor_fit.json
    .venv/bin/python scripts/measure_sensor.py --compare-fast --robot-seed 0 --movements 1500 --seed 1 \\
        --json docs/runs/fast_sensor_r0.json
    .venv/bin/python scripts/measure_sensor.py --report docs/runs/fast_sensor_fit.json \\
        docs/runs/fast_sensor_r0.json > docs/fast_sensor.md

Random movements through the robot's backlash and motor error (eyehand_experiments.foveation_rendered.sensor_check);
per re-identified target, the vision core's centre minus the true projection of the object centre (camera
px), and the share of targets in view the re-identification lost, by where the target is in the true images
(its distance to the nearest image border, its row difference between the images, other objects near it).

``--fit`` fits the fast sensor mode's model to saved renders (``--save-rendered``) and prints its constants.
``--compare-fast`` renders the movements (or reads ``--rendered``), gives the fast mode the same movements
(the same robot, physical gazes and target points) and tests the two samples: the centroid errors
(Kolmogorov-Smirnov and Anderson-Darling k-sample, x and y) and the visibility (seen or lost: Fisher's exact
test overall and per border-distance bin, McNemar's test of the paired outcomes, the share of movements on
which they agree). ``--report`` writes docs/fast_sensor.md from those JSON files.
"""
import argparse
import datetime
import json
import sys

import numpy as np

OUTLIER_PX = 2.0
LOSS_BINS_PX = (0.0, 5.0, 10.0, 20.0, 40.0)       # the border distance bins of the tables (below 0: out of view)
ROW_BINS_PX = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0)
MIN_BEYOND = 20          # targets within 0.5 px of the row tolerance or beyond it, to fit the rows' loss
CROWD_PX = (15.0, 20.0, 25.0, 35.0)                # other objects this near the target in either image
ARRAYS = ('true', 'measured', 'in_view', 'found', 'physical', 'command', 'points', 'others', 'others_same_colour')


# ------------------------------------------------------------------------------------------------ rendering
def render(robot_seed, movements, seed):
    from eyehand_experiments.foveation_rendered import sensor_check
    s = sensor_check(movements, robot_seed, seed=seed)
    s.update(robot_seed=str(robot_seed), seed=int(seed), movements=int(movements))
    s.setdefault('renderer', 'tiny')
    return s


def save_rendered(path, s):
    np.savez_compressed(path, **{k: np.asarray(s[k]) for k in ARRAYS},
                        robot_seed=np.asarray(str(s['robot_seed'])), seed=np.asarray(int(s['seed'])),
                        movements=np.asarray(int(s['movements'])), lost_before=np.asarray(int(s['lost_before'])),
                        renderer=np.asarray(str(s['renderer'])))


def load_rendered(path):
    with np.load(path) as f:
        s = {k: f[k] for k in ARRAYS}
        s.update(robot_seed=str(f['robot_seed']), seed=int(f['seed']), movements=int(f['movements']),
                 lost_before=int(f['lost_before']), file=str(path),
                 renderer=str(f['renderer']) if 'renderer' in f else 'unknown')
    return s


def situation(s, sensor):
    """Where each movement's target is in the true images after the movement: border distances (m, 2),
    the smaller one (m,), |row difference| (m,), the nearest other object's distance in either image (any,
    nearer to the camera than the target, of its colour; px, inf for none)."""
    left, right, edges = sensor.true_view(s['points'], s['physical'])
    np.testing.assert_allclose(np.stack([left, right], axis=1), s['true'], atol=1e-6)   # sensor_check's truth
    pan, tilt = np.asarray(s['physical'], dtype=float).T
    near = {k: np.full(len(pan), np.inf) for k in ('any', 'in_front', 'same_colour')}
    for eye, uv in (('left', left), ('right', right)):
        if not len(pan):
            break
        other, _ = sensor.head.project(s['others'], pan, tilt, eye)
        d = np.hypot(*(other - uv[:, None, :]).transpose(2, 0, 1))
        d = np.where(np.isfinite(d), d, np.inf)
        c = sensor.head.camera_centre(pan, tilt, eye)
        nearer = np.linalg.norm(s['others'] - c[:, None, :], axis=2) < np.linalg.norm(s['points'] - c, axis=1)[:, None]
        near['any'] = np.minimum(near['any'], d.min(axis=1))
        near['in_front'] = np.minimum(near['in_front'], np.where(nearer, d, np.inf).min(axis=1))
        near['same_colour'] = np.minimum(near['same_colour'], np.where(s['others_same_colour'], d, np.inf).min(axis=1))
    with np.errstate(invalid='ignore'):
        return {'edges': edges, 'edge': np.min(edges, axis=1), 'row': np.abs(right[:, 1] - left[:, 1]), 'near': near}


def _bins(edges_px):
    lo = (-np.inf,) + tuple(edges_px)
    hi = tuple(edges_px) + (np.inf,)
    return list(zip(lo, hi))


def _label(lo, hi):
    if lo == -np.inf:
        return f'< {hi:g}'
    return f'>= {lo:g}' if hi == np.inf else f'{lo:g}-{hi:g}'


def errors(measured, true, ok):
    """(k, 2) errors of the images (both eyes) of the movements ``ok``."""
    return (np.asarray(measured)[ok] - np.asarray(true)[ok]).reshape(-1, 2)


def error_stats(err):
    if not len(err):
        return {'n': 0}
    far = np.abs(err).max(axis=1) > OUTLIER_PX
    core = err[~far]
    out = {'n': int(len(err)), 'mean_px': err.mean(axis=0).tolist(),
           'sd_px': err.std(axis=0, ddof=1).tolist() if len(err) > 1 else [0.0, 0.0],
           'outlier_share': float(far.mean()),
           'outlier_rms_px': float(np.sqrt(np.mean(err[far] ** 2))) if far.any() else 0.0}
    if len(core) > 1:
        out.update(core_mean_px=core.mean(axis=0).tolist(), core_sd_px=core.std(axis=0, ddof=1).tolist(),
                   core_sd_pooled_px=float(np.sqrt(np.mean(core.var(axis=0, ddof=1)))))
    return out


def statistics(s):
    """The rendered pipeline's statistics (the measurement of before the fast mode knew where losses come from)."""
    ok = s['found'] & s['in_view']
    err = errors(s['measured'], s['true'], ok)
    out = {'robot_seed': s['robot_seed'], 'movements': s['movements'], 'seed': s['seed'], 'renderer': s['renderer'],
           'selected': int(len(s['found'])), 'lost_before': int(s['lost_before']),
           'in_view_after': int(s['in_view'].sum()), 'found_after': int(s['found'].sum()),
           'lost_rate_in_view': float(1.0 - ok.sum() / max(1, s['in_view'].sum())),
           'found_out_of_view': int((s['found'] & ~s['in_view']).sum())}
    e = error_stats(err)
    out.update({'centroid_mean_px': e.get('mean_px'), 'centroid_sd_px': e.get('sd_px'),
                'centroid_abs_max_px': float(np.abs(err).max()) if len(err) else None,
                'core_sd_px': e.get('core_sd_px'), 'core_mean_px': e.get('core_mean_px'), 'outlier_px': OUTLIER_PX,
                'outlier_share': e.get('outlier_share'), 'outlier_rms_px': e.get('outlier_rms_px')})
    return out


def loss_table(found, edge, bins=LOSS_BINS_PX):
    rows = []
    for lo, hi in _bins(bins):
        m = (edge >= lo) & (edge < hi)
        rows.append({'bin_px': _label(lo, hi), 'n': int(m.sum()), 'lost': int((~found[m]).sum()),
                     'lost_rate': float((~found[m]).mean()) if m.any() else None})
    return rows


# ------------------------------------------------------------------------------------------------ the fit
def fit(paths):
    """The fast sensor mode's model from saved renders: the loss curves by maximum likelihood, the centroid
    error per border-distance bin, and the crowding terms' likelihood-ratio tests."""
    from scipy.optimize import minimize
    from scipy.stats import chi2
    from eyehand_sim.fast_sensor import EDGE_BINS_PX, ROW_TOLERANCE_PX, FastSensor
    parts = []
    for path in paths:
        s = load_rendered(path)
        sit = situation(s, FastSensor(s['robot_seed']))
        parts.append((s, sit))
    cat = lambda f: np.concatenate([f(s, t) for s, t in parts])
    found, edge, row = cat(lambda s, t: s['found']), cat(lambda s, t: t['edge']), cat(lambda s, t: t['row'])
    with np.errstate(invalid='ignore'):
        inside = edge >= 0
    y, e, r = found[inside], edge[inside], row[inside]
    near = {k: cat(lambda s, t, k=k: t['near'][k])[inside] for k in ('any', 'in_front', 'same_colour')}

    # the rows' loss is fitted where the renders have targets near or beyond the row tolerance; within it
    # the re-identification finds the partner, and a curve fitted without such targets would be made up
    beyond = int((r >= ROW_TOLERANCE_PX - 0.5).sum())
    fit_rows = beyond >= MIN_BEYOND

    def p_found(theta, extra=()):
        p_edge = 1.0 / (1.0 + np.exp((e - theta[0]) / np.exp(theta[1])))
        p = (1.0 - p_edge) / (1.0 + np.exp(theta[2]))
        if fit_rows:
            p = p * (1.0 - 1.0 / (1.0 + np.exp(-theta[5])) / (1.0 + np.exp(-(r - theta[3]) / np.exp(theta[4]))))
        for x, t in zip(extra, theta[6 if fit_rows else 3:]):
            p = p * (1.0 - x / (1.0 + np.exp(-t)))
        return np.clip(p, 1e-12, 1.0 - 1e-12)

    def nll(theta, extra=()):
        p = p_found(theta, extra)
        return -float(np.sum(np.where(y, np.log(p), np.log1p(-p))))

    theta0 = np.array([6.0, np.log(1.5), -5.0] + ([ROW_TOLERANCE_PX + 0.5, np.log(0.3), 1.0] if fit_rows else []))
    best = minimize(nll, theta0, method='Nelder-Mead', options={'maxiter': 20000, 'xatol': 1e-6, 'fatol': 1e-8})
    th = best.x
    model = {'edge_loss': [float(th[0]), float(np.exp(th[1]))],
             'row_loss': [float(th[3]), float(np.exp(th[4])), float(1.0 / (1.0 + np.exp(-th[5])))] if fit_rows else None,
             'row_tolerance_px': ROW_TOLERANCE_PX, 'targets_near_the_row_tolerance': beyond,
             'lost_rate': float(1.0 / (1.0 + np.exp(-th[2]))), 'neg_log_likelihood': float(best.fun)}
    crowding = []
    for kind in ('any', 'in_front', 'same_colour'):
        for px in CROWD_PX:
            x = (near[kind] < px).astype(float)
            res = minimize(lambda t: nll(t, (x,)), np.r_[th, -4.0], method='Nelder-Mead',
                           options={'maxiter': 20000, 'xatol': 1e-6, 'fatol': 1e-8})
            lr = max(0.0, 2.0 * (best.fun - res.fun))
            crowding.append({'other': kind, 'within_px': px, 'n': int(x.sum()),
                             'lost_rate_within': float((~y[x > 0]).mean()) if x.any() else None,
                             'lost_rate_beyond': float((~y[x == 0]).mean()),
                             'extra_loss': float(1.0 / (1.0 + np.exp(-res.x[-1]))),
                             'lr_statistic': lr, 'p_value': float(chi2.sf(lr, 1))})
    pf = p_found(th)
    by_edge = loss_table(y, e)
    for row_, (lo, hi) in zip(by_edge, _bins(LOSS_BINS_PX)):
        m = (e >= lo) & (e < hi)
        row_['model_lost_rate'] = float(1.0 - pf[m].mean()) if m.any() else None
    by_row = []
    for lo, hi in zip(ROW_BINS_PX, ROW_BINS_PX[1:] + (np.inf,)):
        m = (r >= lo) & (r < hi)
        by_row.append({'bin_px': _label(lo, hi), 'n': int(m.sum()), 'lost': int((~y[m]).sum()),
                       'lost_rate': float((~y[m]).mean()) if m.any() else None,
                       'model_lost_rate': float(1.0 - pf[m].mean()) if m.any() else None})
    # the centroid error per image, of the targets found in view: its mean from where the target is in the
    # image (bias + (gain + gain_k1 k1) (true px - principal point) / (W / 2), fitted on the errors within
    # OUTLIER_PX of images 10 px or more inside, the bias alone nearer the border), then per bin of that image's border distance the spread
    # of the rest, its shape (Student's t) and the correlation of the two images' errors
    err = cat(lambda s, t: (s['measured'] - s['true']))
    edges = cat(lambda s, t: t['edges'])
    true = cat(lambda s, t: s['true'])
    rel = np.concatenate([np.stack([(s['true'][:, k] - FastSensor(s['robot_seed']).head.intrinsics(eye)[1:])
                                    / (0.5 * FastSensor(s['robot_seed']).width) for k, eye in enumerate(('left', 'right'))],
                                   axis=1) for s, _ in parts])
    k1 = np.concatenate([np.tile(FastSensor(s['robot_seed']).k1, (len(s['found']), 1)) for s, _ in parts])
    ok = found & inside
    with np.errstate(invalid='ignore'):
        core = ok[:, None] & (np.abs(err).max(axis=2) <= OUTLIER_PX)
    fit_on = core & (edges >= EDGE_BINS_PX[1])
    bias, gain, gain_k1, mean = [], [], [], np.zeros_like(err)
    for c in range(2):
        X = np.stack([np.ones(fit_on.sum()), rel[..., c][fit_on], (k1 * rel[..., c])[fit_on]], axis=1)
        coef = np.linalg.lstsq(X, err[..., c][fit_on], rcond=None)[0]
        bias.append(float(coef[0]))
        gain.append(float(coef[1]))
        gain_k1.append(float(coef[2]))
        # within 10 px of a border the blob is cut and its centre moves inwards: the bias alone there
        mean[..., c] = coef[0] + np.where(edges >= EDGE_BINS_PX[1], (coef[1] + coef[2] * k1) * rel[..., c], 0.0)
    res = err - mean
    centroid = []
    sd_bin = np.full(edges.shape, np.nan)
    for lo, hi in _bins(EDGE_BINS_PX):
        lo = max(lo, 0.0)
        m = ok[:, None] & (edges >= lo) & (edges < hi)
        stats_ = error_stats(err[m])
        mc = m & core
        stats_['residual_core_sd_px'] = res[mc].std(axis=0, ddof=1).tolist() if mc.sum() > 1 else None
        stats_['residual_core_sd_pooled_px'] = (float(np.sqrt(np.mean(res[mc].var(axis=0, ddof=1))))
                                                if mc.sum() > 1 else None)
        if stats_['residual_core_sd_pooled_px']:
            sd_bin[m] = stats_['residual_core_sd_pooled_px']
        centroid.append({'bin_px': _label(lo, hi), **stats_})
    from scipy.stats import t as student
    z = res / sd_bin[..., None]
    core &= np.isfinite(z).all(axis=2)
    tail_df = float(student.fit(z[core].ravel(), floc=0.0)[0])
    both = core.all(axis=1)
    eye_corr = [float(np.corrcoef(z[both, 0, c], z[both, 1, c])[0, 1]) for c in range(2)]
    mean_model = {'bias_px': bias, 'gain': gain, 'gain_k1': gain_k1, 'images': int(fit_on.sum()),
                  'tail_df': tail_df, 'eye_correlation': eye_corr, 'pairs': int(both.sum()),
                  'residual_sd_px': res[fit_on].std(axis=0, ddof=1).tolist(),
                  'sd_without_the_mean_model_px': err[fit_on].std(axis=0, ddof=1).tolist()}
    all_err = error_stats(err[ok].reshape(-1, 2))
    # the outliers 20 px or more inside, few per bin: look-alikes, one rms for both bins
    interior = error_stats(err[ok[:, None] & (edges >= EDGE_BINS_PX[-2])])['outlier_rms_px']
    per_robot = []
    for s, t in parts:
        with np.errstate(invalid='ignore'):
            iv = t['edge'] >= 0
        per_robot.append({'file': s['file'], 'robot_seed': s['robot_seed'], 'seed': s['seed'], 'renderer': s['renderer'],
                          'movements': s['movements'], 'selected': int(len(s['found'])),
                          'lost_before': s['lost_before'], 'in_view': int(iv.sum()),
                          'lost_in_view': int((~s['found'][iv]).sum())})
    # the renderers apart (EGL's pixels differ from TinyRenderer's)
    renderer = cat(lambda s, t: np.full(len(s['found']), s['renderer']))
    by_renderer = []
    for name in sorted(set(renderer.tolist())):
        m = renderer == name
        with np.errstate(invalid='ignore'):
            iv = m & (edge >= 0)
        e40 = err[(found & iv)[:, None] & (edges >= EDGE_BINS_PX[-1])]
        by_renderer.append({'renderer': name, 'targets_in_view': int(iv.sum()),
                            'lost_rate_in_view': float((~found[iv]).mean()) if iv.any() else None,
                            'loss_by_border_distance': loss_table(found[iv], edge[iv]),
                            'centroid_40px_inside': error_stats(e40)})
    constants = {
        'CENTROID_BIAS_PX': [round(v, 2) + 0.0 for v in bias],
        'CENTROID_GAIN': [round(v, 2) for v in gain], 'CENTROID_GAIN_K1': [round(v, 2) for v in gain_k1],
        'CENTROID_NOISE_PX': [round(c['residual_core_sd_pooled_px'], 2) for c in centroid],
        'CENTROID_TAIL_DF': round(tail_df, 2), 'CENTROID_EYE_CORRELATION': [round(v, 2) for v in eye_corr],
        'OUTLIER_SHARE': [round(c['outlier_share'], 4) if c['n'] else None for c in centroid],
        'OUTLIER_PX': [round(c['outlier_rms_px'], 1) if c['n'] else None for c in centroid[:-2]] + [round(interior, 1)] * 2,
        'EDGE_LOSS': [round(v, 2) for v in model['edge_loss']],
        'ROW_LOSS': None if model['row_loss'] is None else [round(v, 2) for v in model['row_loss']],
        'LOST_RATE': round(model['lost_rate'], 4)}
    return {'kind': 'fast_sensor_fit', 'files': list(map(str, paths)), 'runs': per_robot,
            'targets_in_view': int(inside.sum()), 'lost_in_view': int((~y).sum()),
            'model': model, 'loss_by_border_distance': by_edge, 'loss_by_row_difference': by_row,
            'by_renderer': by_renderer, 'crowding': crowding, 'centroid_mean_model': mean_model, 'centroid_by_border_distance': centroid,
            'centroid_all': all_err,
            'constants': constants}


# ------------------------------------------------------------------------------------------------ the check
def _fisher(a_seen, a_lost, b_seen, b_lost):
    from scipy.stats import fisher_exact
    if min(a_seen + a_lost, b_seen + b_lost) == 0 or (a_seen + b_seen) * (a_lost + b_lost) == 0:
        return None
    return float(fisher_exact([[a_seen, a_lost], [b_seen, b_lost]])[1])


def compare(s, fast_seed=0):
    """The rendered movements ``s`` and the fast sensor mode on the same movements: the two-sample tests."""
    from scipy.stats import anderson_ksamp, binomtest, chi2_contingency, ks_2samp
    from eyehand_sim.fast_sensor import FastSensor
    sensor = FastSensor(s['robot_seed'], seed=fast_seed)
    sit = situation(s, sensor)
    q_seen = np.zeros(len(sit['edge']))
    with np.errstate(invalid='ignore'):
        inside = sit['edge'] >= 0
    left, right, edges = sensor.true_view(s['points'], s['physical'])
    q_seen[inside] = 1.0 - sensor.loss_probability(left, right, edges)[inside]
    fl, fr, fast_seen = sensor.observe(s['points'], s['physical'])
    rend = s['found']
    fast_measured = np.stack([fl, fr], axis=1)
    out = {'kind': 'fast_sensor_check', 'robot_seed': s['robot_seed'], 'movements': s['movements'],
           'seed': s['seed'], 'renderer': s['renderer'], 'fast_seed': int(fast_seed), 'selected': int(len(rend)),
           'lost_before': int(s['lost_before']), 'rendered': statistics(s)}
    # visibility: the same movements seen or lost
    n_r, n_f = int(rend.sum()), int(fast_seen.sum())
    m = len(rend)
    table = [[n_r, m - n_r], [n_f, m - n_f]]
    chi = chi2_contingency(table) if m else None
    b = int((rend & ~fast_seen).sum())
    c = int((~rend & fast_seen).sum())
    vis = {'movements': m, 'rendered_seen': n_r, 'fast_seen': n_f, 'both_seen': int((rend & fast_seen).sum()),
           'both_lost': int((~rend & ~fast_seen).sum()), 'rendered_only': b, 'fast_only': c,
           'agreement': float(np.mean(rend == fast_seen)) if m else None,
           'agreement_expected_by_the_model': float(np.mean(q_seen ** 2 + (1 - q_seen) ** 2)) if m else None,
           'fisher_p': _fisher(n_r, m - n_r, n_f, m - n_f),
           'chi2': None if chi is None else float(chi[0]), 'chi2_p': None if chi is None else float(chi[1]),
           'mcnemar_exact_p': float(binomtest(b, b + c, 0.5).pvalue) if b + c else 1.0}
    rows = []
    for lo, hi in _bins(LOSS_BINS_PX):
        k = (sit['edge'] >= lo) & (sit['edge'] < hi)
        rs, fs = int(rend[k].sum()), int(fast_seen[k].sum())
        n = int(k.sum())
        rows.append({'bin_px': _label(lo, hi), 'n': n, 'rendered_lost': n - rs, 'fast_lost': n - fs,
                     'rendered_lost_rate': (n - rs) / n if n else None, 'fast_lost_rate': (n - fs) / n if n else None,
                     'agreement': float(np.mean(rend[k] == fast_seen[k])) if n else None,
                     'fisher_p': _fisher(rs, n - rs, fs, n - fs)})
    vis['by_border_distance'] = rows
    out['visibility'] = vis
    # centroids: the errors of the targets each path found (seen) in view
    er = errors(s['measured'], s['true'], rend & s['in_view'])
    ef = errors(fast_measured, s['true'], fast_seen & s['in_view'])
    cen = {'rendered': error_stats(er), 'fast': error_stats(ef)}
    for axis, name in enumerate('xy'):
        a, f = er[:, axis], ef[:, axis]
        ks = ks_2samp(a, f)
        with np.errstate(all='ignore'):
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')     # scipy caps the p-value at 0.001..0.25 and says so
                ad = anderson_ksamp([a, f])
        cen[name] = {'ks_statistic': float(ks.statistic), 'ks_p': float(ks.pvalue),
                     'ad_statistic': float(ad.statistic), 'ad_p': float(ad.pvalue),
                     'rendered_mean': float(a.mean()), 'fast_mean': float(f.mean()),
                     'rendered_sd': float(a.std(ddof=1)), 'fast_sd': float(f.std(ddof=1))}
        # the same on the left images alone (one value per movement: independent samples)
        a1 = er.reshape(-1, 2, 2)[:, 0, axis]
        f1 = ef.reshape(-1, 2, 2)[:, 0, axis]
        cen[name]['ks_p_left_only'] = float(ks_2samp(a1, f1).pvalue)
    per_bin = []
    from eyehand_sim.fast_sensor import EDGE_BINS_PX
    for lo, hi in _bins(EDGE_BINS_PX):
        lo = max(lo, 0.0)
        kr = (rend & s['in_view'])[:, None] & (sit['edges'] >= lo) & (sit['edges'] < hi)
        kf = (fast_seen & s['in_view'])[:, None] & (sit['edges'] >= lo) & (sit['edges'] < hi)
        r_ = error_stats((s['measured'] - s['true'])[kr])
        f_ = error_stats((fast_measured - s['true'])[kf])
        per_bin.append({'bin_px': _label(lo, hi), 'rendered': r_, 'fast': f_})
    cen['by_border_distance'] = per_bin
    out['centroid'] = cen
    return out


# ------------------------------------------------------------------------------------------------ the report
def _f(v, fmt='.3f'):
    return '-' if v is None else format(v, fmt)


def _p(v):
    if v is None:
        return '-'
    return f'{v:.3g}' if v >= 1e-4 else f'{v:.1e}'


def report(paths):
    docs = [json.load(open(p)) for p in paths]
    fits = [d for d in docs if d.get('kind') == 'fast_sensor_fit']
    checks = [d for d in docs if d.get('kind') == 'fast_sensor_check']
    lines = ['# The fast sensor mode against rendering', '',
             '<!-- Written by scripts/measure_sensor.py --report ' + ' '.join(paths) + '; do not edit by hand. -->', '',
             "The foveation collection's 350,000 training movements are sensed through the simulator's fast sensor",
             'mode (`eyehand_sim.fast_sensor.FastSensor`: the true cameras\' projection plus the vision pipeline\'s',
             'centroid error and losses) instead of rendering them. Its model is measured on rendered images of the',
             'development robots (the vision core re-identifying the target after a random movement, ',
             '`eyehand_experiments.foveation_rendered.sensor_check`), and checked against rendering on movements',
             'it was not fitted to. Every number below is from the JSON files named (under docs/runs/; the commands '
             'wrote them elsewhere and they were copied there), made by the commands given; the renderer is the '
             "World's (`EYEHAND_RENDERER=egl` or `tiny` where eyehand_sim.renderer offers both).", '']
    for d in fits:
        prov = d.get('provenance', {})
        lines += ['## The measured model', '',
                  f"Command: `{prov.get('command', '?')}` ({prov.get('start_utc', '?')[:10]}), "
                  f"from the renders of:", '']
        lines += ['| robot seed | seed | renderer | movements | selected | lost before | in view after | lost in view |',
                  '|---:|---:|---|---:|---:|---:|---:|---:|']
        for r in d['runs']:
            lines.append(f"| {r['robot_seed']} | {r['seed']} | {r.get('renderer', '?')} | {r['movements']} | "
                         f"{r['selected']} | {r['lost_before']} | {r['in_view']} | {r['lost_in_view']} |")
        lines += ['', 'each made by `scripts/measure_sensor.py --robot-seed S --movements M --seed Q '
                  '--save-rendered rS_sQ.npz` (about 5 min each on 2 shared cores; the files are not kept in '
                  'the repository).', '',
                  'Where the targets were lost (after the movement, true centre in both images; the model is the '
                  'fitted loss of the same targets):', '',
                  '| border distance (px, nearer image) | targets | lost | lost rate | model |', '|---|---:|---:|---:|---:|']
        for r in d['loss_by_border_distance']:
            if r['bin_px'].startswith('<'):
                continue
            lines.append(f"| {r['bin_px']} | {r['n']} | {r['lost']} | {_f(r['lost_rate'])} | {_f(r['model_lost_rate'])} |")
        lines += ['', '| row difference right - left (px, true) | targets | lost | lost rate | model |',
                  '|---|---:|---:|---:|---:|']
        for r in d['loss_by_row_difference']:
            lines.append(f"| {r['bin_px']} | {r['n']} | {r['lost']} | {_f(r['lost_rate'])} | {_f(r['model_lost_rate'])} |")
        if len(d.get('by_renderer', [])) > 1:
            lines += ['', 'The two renderers apart (lost rate by border distance 0-5 / 5-10 / 10-20 / 20-40 / >= 40 '
                      'px; sd of the centres within 2 px, 40 px or more inside):', '']
            for g in d['by_renderer']:
                rates = ' / '.join(_f(r['lost_rate']) for r in g['loss_by_border_distance'] if r['n'])
                sd = g['centroid_40px_inside'].get('core_sd_px', [np.nan] * 2)
                lines.append(f"- {g['renderer']}: {g['targets_in_view']} targets in view, lost {rates}; "
                             f"sd {sd[0]:.3f}, {sd[1]:.3f} px")
        mdl = d['model']
        tol = mdl.get('row_tolerance_px', 6.0)
        if mdl['row_loss'] is not None:
            row_text = (f"(1 - p_row)(1 - {mdl['lost_rate']:.4f}), p_edge = 1 / (1 + exp((d - {mdl['edge_loss'][0]:.2f}) / "
                        f"{mdl['edge_loss'][1]:.2f})) of the smaller border distance d, p_row = {mdl['row_loss'][2]:.2f} / "
                        f"(1 + exp(-(|r| - {mdl['row_loss'][0]:.2f}) / {mdl['row_loss'][1]:.2f})) of the true row "
                        f"difference r. The row losses are the rendered collection's row tolerance ({tol:g} px, before "
                        "the vertical disparity is learned).")
        else:
            row_text = (f"(1 - {mdl['lost_rate']:.4f}), p_edge = 1 / (1 + exp((d - {mdl['edge_loss'][0]:.2f}) / "
                        f"{mdl['edge_loss'][1]:.2f})) of the smaller border distance d. No rows' loss: the rendered "
                        f"collection pairs the images within {tol:g} px of the same row (before the vertical disparity "
                        f"is learned), and {mdl.get('targets_near_the_row_tolerance', 0)} targets came within 0.5 px "
                        f"of it, too few to fit one (at least {MIN_BEYOND}); the true robots' cameras differ by up "
                        "to 10 px on robots 0-9.")
        lines += ['', "Fitted (maximum likelihood, independent causes): P(lost) = 1 - (1 - p_edge)" + row_text, '',
                  'Other objects near the target (the nearest other object\'s centre within N px in either image; '
                  'any, nearer to the camera, or of the target\'s colour), each term added to the fitted model '
                  '(likelihood-ratio test, 1 degree of freedom):', '',
                  '| other object | within (px) | targets | lost within | lost beyond | extra loss | p |',
                  '|---|---:|---:|---:|---:|---:|---:|']
        for c in d['crowding']:
            lines.append(f"| {c['other']} | {c['within_px']:g} | {c['n']} | {_f(c['lost_rate_within'])} | "
                         f"{_f(c['lost_rate_beyond'])} | {c['extra_loss']:.4f} | {_p(c['p_value'])} |")
        if all(c['p_value'] > 0.05 for c in d['crowding']):
            lines += ['', 'None adds a loss: with the border and the rows accounted for, a crowded target is not '
                      'lost more often (the scene keeps every two objects 10 mm apart, so their centres are '
                      'rarely nearer than 10-15 px), and the fast mode needs no scene.']
        cm_ = d['centroid_mean_model']
        lines += ['', 'The centroid error (vision centre minus true projection, per image, targets found in view). '
                  f"Its mean grows away from the principal point and with the camera's lens distortion: bias "
                  f"({cm_['bias_px'][0]:+.3f}, {cm_['bias_px'][1]:+.3f}) px + (gain + gain_k1 k1) (true px - "
                  f"principal point) / 160 px with gain ({cm_['gain'][0]:.3f}, {cm_['gain'][1]:.3f}) and gain_k1 "
                  f"({cm_['gain_k1'][0]:.2f}, {cm_['gain_k1'][1]:.2f}) for x and y (least squares on "
                  f"{cm_['images']} centres within 2 px, 10 px or more inside; their sd "
                  f"{cm_['sd_without_the_mean_model_px'][0]:.3f}, {cm_['sd_without_the_mean_model_px'][1]:.3f} px "
                  f"without it, {cm_['residual_sd_px'][0]:.3f}, {cm_['residual_sd_px'][1]:.3f} px about it). "
                  f"About that mean the errors are heavy-tailed (Student's t, {cm_['tail_df']:.2f} degrees of "
                  f"freedom, fitted to the standardised residuals) and correlated between the two images "
                  f"({cm_['eye_correlation'][0]:.2f} in x, {cm_['eye_correlation'][1]:.2f} in y, {cm_['pairs']} "
                  "pairs). By the image's border distance:", '',
                  '| border distance (px) | centres | within 2 px: mean x, y (px) | sd x, y (px) | sd about the mean model (px) | beyond 2 px | their rms (px) |',
                  '|---|---:|---|---|---:|---:|---:|']
        for c in d['centroid_by_border_distance']:
            if not c['n']:
                continue
            cm, cs = c.get('core_mean_px', [np.nan] * 2), c.get('core_sd_px', [np.nan] * 2)
            lines.append(f"| {c['bin_px']} | {c['n']} | {cm[0]:+.2f}, {cm[1]:+.2f} | {cs[0]:.2f}, {cs[1]:.2f} | "
                         f"{_f(c.get('residual_core_sd_pooled_px'), '.2f')} | {c['outlier_share']:.4f} | "
                         f"{c['outlier_rms_px']:.1f} |")
        lines += ['', 'The constants in `fast_sensor.py` are these, rounded (`tests/test_fast_sensor.py` checks '
                  'that they are): `' + json.dumps(d['constants']) + '`.', '',
                  f"What it means for the learner: a found pair never differs by more than the collection's "
                  f"row tolerance ({tol:g} px) in its rows, in rendering and in the fast mode; a robot whose "
                  "cameras differed by more would learn a vertical disparity saturated near it "
                  "(`tests/test_fast_sensor.py` checks that robot 5's, up to 10 px, is learned in full).", '']
    if checks:
        lines += ['## The check against rendering, in short', '',
                  'The same random movements rendered and in the fast mode (same robot, physical gazes and target '
                  'points; movements and seeds not used by the fit):', '',
                  '| robot seed | renderer | movements (selected) | visibility agrees | Fisher p | McNemar p | '
                  'KS p x | KS p y | AD p x | AD p y |', '|---:|---|---|---:|---:|---:|---:|---:|---:|---:|']
        for d in checks:
            v, c = d['visibility'], d['centroid']
            lines.append(f"| {d['robot_seed']} | {d.get('renderer', '?')} | {d['movements']} ({d['selected']}) | "
                         f"{v['agreement']:.1%} | {_p(v['fisher_p'])} | {_p(v['mcnemar_exact_p'])} | "
                         f"{_p(c['x']['ks_p'])} | {_p(c['y']['ks_p'])} | {_p(c['x']['ad_p'])} | {_p(c['y']['ad_p'])} |")
        below = []
        for d in checks:
            v, c = d['visibility'], d['centroid']
            for name, pv in (('visibility, Fisher', v['fisher_p']), ('visibility, McNemar', v['mcnemar_exact_p']),
                             ('x, KS', c['x']['ks_p']), ('y, KS', c['y']['ks_p']), ('x, AD', c['x']['ad_p']),
                             ('y, AD', c['y']['ad_p'])):
                if pv is not None and pv < 0.01:
                    gap = (f" (mean {c[name[0]]['rendered_mean']:+.3f} rendered, {c[name[0]]['fast_mean']:+.3f} fast; sd "
                           f"{c[name[0]]['rendered_sd']:.2f} rendered, {c[name[0]]['fast_sd']:.2f} fast)"
                           if name[0] in 'xy' else '')
                    below.append(f"robot {d['robot_seed']} {name} p = {_p(pv)}{gap}")
        lines += ['', f"{6 * len(checks)} tests; below p = 0.01: " + ('; '.join(below) if below else 'none') + '.', '']
    for d in checks:
        prov = d.get('provenance', {})
        v, c = d['visibility'], d['centroid']
        lines += [f"## The check on robot {d['robot_seed']}", '',
                  f"Command: `{prov.get('command', '?')}` ({prov.get('start_utc', '?')[:10]}, code "
                  f"{prov.get('code_version', '?')}, {prov.get('wall_seconds', 0) / 60:.0f} min). Robot seed "
                  f"{d['robot_seed']}, rendered with {d.get('renderer', '?')}"
                  f"{' (' + d['renderer_from'] + ')' if d.get('renderer_from') else ''}, {d['movements']} random movements "
                  f"from seed {d['seed']} "
                  f"({d['selected']} with the target selected before the movement), the fast mode's draws from "
                  f"seed {d['fast_seed']}.", '',
                  f"**Visibility** (the same movements, seen or lost): rendered {v['rendered_seen']} seen, fast "
                  f"{v['fast_seen']}; both agree on {v['agreement']:.1%} of the movements (the model's own "
                  f"randomness allows {v['agreement_expected_by_the_model']:.1%}); Fisher's exact test of the "
                  f"seen/lost counts p = {_p(v['fisher_p'])} (chi-square {v['chi2']:.2f}, p = {_p(v['chi2_p'])}); "
                  f"McNemar's exact test of the {v['rendered_only'] + v['fast_only']} movements on which they "
                  f"differ ({v['rendered_only']} seen rendered only, {v['fast_only']} fast only) p = "
                  f"{_p(v['mcnemar_exact_p'])}.", '',
                  '| border distance (px) | movements | lost rendered | lost fast | agree | Fisher p |',
                  '|---|---:|---:|---:|---:|---:|']
        for r in v['by_border_distance']:
            lines.append(f"| {r['bin_px']} | {r['n']} | {r['rendered_lost']} | {r['fast_lost']} | "
                         f"{_f(r['agreement'])} | {_p(r['fisher_p'])} |")
        lines += ['', f"**Centroids** (errors against the true projection, both images, targets found in view: "
                  f"{c['rendered']['n']} rendered, {c['fast']['n']} fast):", '',
                  '| | rendered mean | fast mean | rendered sd | fast sd | KS D | KS p | KS p (left images) | AD k-sample | AD p |',
                  '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
        for name in 'xy':
            a = c[name]
            lines.append(f"| {name} | {a['rendered_mean']:+.3f} | {a['fast_mean']:+.3f} | {a['rendered_sd']:.3f} | "
                         f"{a['fast_sd']:.3f} | {a['ks_statistic']:.3f} | {_p(a['ks_p'])} | {_p(a['ks_p_left_only'])} | "
                         f"{a['ad_statistic']:.2f} | {_p(a['ad_p'])} |")
        lines += ['', "(scipy's Anderson-Darling p is capped to 0.001-0.25.)", '',
                  '| border distance (px) | centres rendered / fast | core sd rendered | core sd fast | beyond 2 px rendered | fast |',
                  '|---|---|---|---|---:|---:|']
        for r in c['by_border_distance']:
            a, f = r['rendered'], r['fast']
            rs = ', '.join(f'{x:.2f}' for x in a['core_sd_px']) if 'core_sd_px' in a else '-'
            fs = ', '.join(f'{x:.2f}' for x in f['core_sd_px']) if 'core_sd_px' in f else '-'
            lines.append(f"| {r['bin_px']} | {a['n']} / {f['n']} | {rs} | {fs} | {_f(a.get('outlier_share'), '.4f')} | "
                         f"{_f(f.get('outlier_share'), '.4f')} |")
        lines.append('')
    lines += ['Generated ' + datetime.date.today().isoformat() + '.', '']
    return '\n'.join(lines)


def main(argv=None):
    from eyehand_common.provenance import provenance
    from eyehand_sim.true_robot import robot_seed_arg

    p = argparse.ArgumentParser(prog='measure_sensor.py', description=__doc__.split('\n\n')[0])
    p.add_argument('--robot-seed', type=robot_seed_arg, default='0')
    p.add_argument('--movements', type=int, default=400)
    p.add_argument('--seed', type=int, default=0, help="the movements' seed (sensor_check's 'test' stream)")
    p.add_argument('--json', default=None, help='write the result here too')
    p.add_argument('--save-rendered', default=None, metavar='NPZ', help='keep the rendered movements (for --fit)')
    p.add_argument('--rendered', default=None, metavar='NPZ',
                   help='use these saved renders instead of rendering (--robot-seed/--movements/--seed are theirs)')
    p.add_argument('--fit', nargs='+', default=None, metavar='NPZ', help="fit the fast mode's model to saved renders")
    p.add_argument('--compare-fast', action='store_true',
                   help='the fast sensor mode on the same movements, and the two-sample tests')
    p.add_argument('--fast-seed', type=int, default=0, help="the fast mode's draws (FastSensor seed)")
    p.add_argument('--report', nargs='+', default=None, metavar='JSON',
                   help='print docs/fast_sensor.md from --fit and --compare-fast JSON files')
    a = p.parse_args(argv)
    if a.report:
        sys.stdout.write(report(a.report))
        return 0
    if a.fit:
        out = fit(a.fit)
        out['provenance'] = provenance(argv)
    else:
        s = load_rendered(a.rendered) if a.rendered else render(a.robot_seed, a.movements, a.seed)
        if a.save_rendered:
            save_rendered(a.save_rendered, s)
        if a.compare_fast:
            out = compare(s, a.fast_seed)
        else:
            out = statistics(s)
            from eyehand_sim.fast_sensor import FastSensor
            sit = situation(s, FastSensor(s['robot_seed']))
            out['loss_by_border_distance'] = loss_table(s['found'], sit['edge'])
        out['provenance'] = provenance(argv, robot_seed=s['robot_seed'], seed=s['seed'], fast_seed=a.fast_seed)
    text = json.dumps(out, indent=2)
    print(text)
    if a.json:
        with open(a.json, 'w') as f:
            f.write(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
