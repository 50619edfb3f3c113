"""plots: one PNG per figure from the results of the parts that ran.

Matplotlib's object-oriented API (``matplotlib.figure.Figure``, which renders PNG with Agg): no pyplot, so no
backend is chosen for the process and no display is needed."""
import os

import numpy as np
from matplotlib.figure import Figure

from .transport import ANCHORS, LATENCY_PATHS, THROUGHPUT_PATHS


def bars(ax, labels, values, ref=1.0, fmt='{:.2f}'):
    b = ax.bar(range(len(values)), values, color=['tab:gray' if v is None else 'tab:blue' for v in values])
    ax.set_xticks(range(len(values)), labels, rotation=20, ha='right', fontsize=8)
    if ref is not None:
        ax.axhline(ref, color='k', lw=0.8, ls='--')
    for rect, v in zip(b, values):
        ax.annotate(fmt.format(v), (rect.get_x() + rect.get_width() / 2, rect.get_height()), ha='center',
                    va='bottom', fontsize=8)


def transport_figure(results):
    t = results['transport']['images']
    fig = Figure(figsize=(10, 4))
    a1, a2 = fig.subplots(1, 2)
    paths = list(THROUGHPUT_PATHS)
    for k, size in enumerate(t):
        best = max(t[size][p]['throughput'].get('msg_per_s', 0.0) for p in ANCHORS)
        vals = [t[size][p]['throughput'].get('msg_per_s', 0.0) / best for p in paths]
        a1.bar(np.arange(len(paths)) + 0.4 * k, vals, 0.4, label=size)
        lat = [t[size][p]['latency'].get('p50_ms', np.nan) for p in LATENCY_PATHS]
        a2.bar(np.arange(len(LATENCY_PATHS)) + 0.4 * k, lat, 0.4, label=size)
    a1.set_xticks(np.arange(len(paths)) + 0.2, paths)
    a1.axhline(1.0, color='k', lw=0.8, ls='--')
    a1.set_ylabel('lossless msg/s / best bare rclpy')
    a1.set_title('image throughput against bare rclpy')
    a1.legend()
    a2.set_xticks(np.arange(len(LATENCY_PATHS)) + 0.2, LATENCY_PATHS, fontsize=8)
    a2.set_ylabel('p50 latency (ms)')
    a2.set_yscale('log')
    a2.set_title(f'latency at {results["transport"]["rate_hz"]:g} Hz')
    a2.legend()
    return [('transport.png', fig)]


def sim_figure(results):
    s = results['sim']
    fig = Figure(figsize=(10, 4))
    a1, a2 = fig.subplots(1, 2)
    bars(a1, ['node flat out\n/ raw (wall)', 'node flat out\n/ raw (CPU)', 'physics node\n/ raw World.step'],
         [s['node_over_raw_wall'], s['node_over_raw_cpu'], s['physics_node_over_raw']])
    a1.set_title('sim_node against the raw loops')
    bars(a2, ['real-time factor\nat defaults', 'pairs per sim s\n/ configured 10 Hz'],
         [s['defaults_real_time_factor'], s['defaults_pairs_over_configured']])
    a2.axhline(0.99, color='tab:red', lw=0.8, ls=':', label='goal 0.99')
    a2.set_ylim(0, 1.15)
    a2.legend(loc='lower right')
    a2.set_title('sim_node at default settings')
    return [('sim_node.png', fig)]


def recall_figure(results):
    r = results['recall']
    names = ['rnn_single', 'rnn_batched', 'model_single', 'model_batched']
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    bars(ax, ['AbstractRNN\nsingle', f'AbstractRNN\nbatched {r["batch"]}', 'EyeArmModel\nsingle',
              f'EyeArmModel\nbatched {r["batch"]}'], [r[n]['over_flop_bound'] for n in names], ref=None,
         fmt='{:.1f}x')
    ax.set_yscale('log')
    ax.set_ylabel('p50 time per query / flop-bound time')
    ax.set_title(f'recall, {r["units"]} units x {r["dims"]}-d: {r["flops_per_query"]:,} flops per query, '
                 f'{r["flop_bound_us"]:.2f} us at {r["matmul_flop_per_s"] / 1e9:.1f} GFLOP/s', fontsize=9)
    return [('recall.png', fig)]


def fit_figure(results):
    f = results['fit']
    fig = Figure(figsize=(9, 4))
    a1, a2 = fig.subplots(1, 2)
    labels = ['Neural Gas\n+ MPPCA', 'sklearn\nGaussianMixture']
    bars(a1, ['fit time\nNG + MPPCA / GaussianMixture'], [f['time_ratio']])
    a1.set_title(f'{f["patterns"]} patterns, {f["components"]} components: {f["ours"]["seconds"]:.1f} s / '
                 f'{f["gmm"]["seconds"]:.1f} s', fontsize=9)
    x = np.arange(2)
    a2.bar(x - 0.2, [f['ours']['train_loglik'], f['gmm']['train_loglik']], 0.4, label='training patterns')
    a2.bar(x + 0.2, [f['ours']['test_loglik'], f['gmm']['test_loglik']], 0.4, label=f'{f["test_patterns"]} held out')
    a2.set_xticks(x, labels)
    a2.set_ylabel('mean log-likelihood per pattern')
    a2.legend(fontsize=8)
    return [('fit.png', fig)]


def mlp_figure(results):
    m = results['mlp']
    fig = Figure(figsize=(10, 4))
    a1, a2 = fig.subplots(1, 2)
    bars(a1, ['time\n/ L-BFGS', 'held-out error\n/ L-BFGS', 'time\n/ Adam', 'held-out error\n/ Adam'],
         [m['time_ratio_lbfgs'], m['error_ratio_lbfgs'], m['time_ratio_adam'], m['error_ratio_adam']])
    a1.set_yscale('log')
    a1.set_ylabel('RProp / sklearn MLPRegressor')
    a1.set_title(f'RProp {m["rprop"]["epochs"]} epochs ({m["rprop"]["seconds"]:.1f} s), {m["train_samples"]} '
                 f'training / {m["test_samples"]} held-out samples', fontsize=9)
    h = m['rprop_error_history']
    a2.semilogy(np.linspace(0, m['rprop']['epochs'], len(h)), h)
    a2.set_xlabel('epoch')
    a2.set_ylabel('RProp training error')
    return [('mlp.png', fig)]


def scaling_figures(results):
    sc = results['scaling']
    ex = sc['exponents']
    specs = (('scaling_recall.png', 'recall_units', 'units', 'units',
              (('single_p50_us', 'recall_single_vs_units', 'single query (us)'),
               ('batched_per_query_us', 'recall_batched_vs_units', 'batched, per query (us)'))),
             ('scaling_fit.png', 'fit_patterns', 'patterns', f'patterns (above {sc["file_patterns"]:,}: resampled)',
              (('seconds', 'fit_vs_patterns', 'NG + MPPCA fit (s)'),
               ('neural_gas_s', 'neural_gas_vs_patterns', 'Neural Gas (s)'),
               ('em_s_per_iteration', 'em_iteration_vs_patterns', 'one EM iteration (s)'))),
             ('scaling_collection.png', 'collection_movements', 'movements', 'movements',
              (('seconds', 'collection_vs_movements', 'geometric collection (s)'),)))
    figures = []
    for name, rows, xkey, xlabel, series in specs:
        fig = Figure(figsize=(6, 4))
        ax = fig.subplots()
        xs = np.array([r[xkey] for r in sc[rows]], float)
        for ykey, fit, label in series:
            ys = np.array([r[ykey] for r in sc[rows]], float)
            e = ex[fit]
            line, = ax.loglog(xs, ys, 'o', label=f'{label}: exponent {e["exponent"]:.2f}')
            ax.loglog(xs, e['factor'] * xs ** e['exponent'], '-', color=line.get_color(), lw=0.8)
        ax.set_xlabel(xlabel)
        ax.set_ylabel('wall time (unit in the legend)')
        ax.legend(fontsize=8)
        ax.grid(True, which='both', lw=0.3)
        figures.append((name, fig))
    return figures


FIGURES = {'transport': transport_figure, 'sim': sim_figure, 'recall': recall_figure, 'fit': fit_figure,
           'mlp': mlp_figure, 'scaling': scaling_figures}   # the command part has no plot


def plots(results, folder):
    """Write the figures of every part in ``results`` into ``folder``; the names of the files written."""
    written = []
    for part, figures in FIGURES.items():
        if part not in results:
            continue
        for name, fig in figures(results):
            fig.tight_layout()
            fig.savefig(os.path.join(folder, name), dpi=100)
            written.append(name)
    return written
