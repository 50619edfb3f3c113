"""recall, fit, mlp, scaling: the learners against their anchors.

- ``recall``: the abstract RNN's recall (160 units, 60-d patterns) and ``EyeArmModel.recall`` (with coding and
  decoding) per query, single and batched, against its flop count at this machine's dense matmul rate measured in
  the same run.
- ``fit``: the Neural Gas + MPPCA fit against scikit-learn's GaussianMixture (full covariances, the same number of
  components) on the same coded patterns: time, and mean log-likelihood on held-out test patterns.
- ``mlp``: the RProp MLP (6-30-3) against scikit-learn's MLPRegressor (L-BFGS with the same budget of full-batch
  gradient evaluations, and its default Adam) on the same samples of the geometric foveation collection.
- ``scaling``: recall against units, fit against patterns, foveation data collection against movements, each with
  the exponent of a log-log least-squares fit.
"""
import os
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from sklearn.neural_network import MLPRegressor

from eyehand_common.seeds import generator
from eyehand_experiments.foveation_collection import collect_geometric
from eyehand_experiments.grasp_collection import PAPER_PATTERNS
from eyehand_experiments.pattern_files import patterns
from eyehand_foveation.rprop import RpropMLP
from eyehand_grasp.abstract_rnn import AbstractRNN
from eyehand_grasp.model import EyeArmModel, pattern_variables
from eyehand_grasp.mppca import MixtureOfPPCA
from eyehand_grasp.neural_gas import NeuralGas
from eyehand_grasp.paths import default_patterns_path

from .timing import log, loglog_exponent, timed, timings


def recall_flops(units, inputs, outputs):
    """Multiply-adds x 2 of one query's recall: energies of every unit (the m x m quadratic form as one
    matrix product, the linear term, the offset), the argmin, and the winner's linear regression."""
    m, k = inputs, units
    return m * m + 2 * m * m * k + 2 * m * k + 2 * k + k + 2 * outputs * m + outputs


def matmul_rate(repeats):
    """This machine's dense float64 matmul rate (FLOP/s), 512 x 512, the anchor for the recall's flops."""
    a = np.random.default_rng(0).random((512, 512))
    t = timings(lambda: a @ a, repeats)
    return 2 * 512 ** 3 / t['p50_s']


class Grasp:
    """The paper's eye-arm data and its 160-unit model, fitted once per run (the fit part times it).

    The patterns are the project's cached collections (``eyehand_experiments.grasp_collection.patterns``: 4,069 training
    patterns, fast mode, foveated camera, seed 0, and the held-out test set), collected and cached under data/
    first when missing (about 30 ms a pattern)."""

    def __init__(self, args):
        self.args = args
        n = PAPER_PATTERNS
        if args.fit_patterns and not os.path.exists(default_patterns_path('train', 0, n, 'fast', 'foveated')):
            n = args.fit_patterns   # --quick on a fresh clone: collect only what it fits on
        self.collected = []
        self.data, self.path = self._patterns(n, 'train', seed=0)
        n = len(self.data['grasp_postures'])
        if args.fit_patterns and args.fit_patterns < n:   # --quick: the first patterns only
            self.data = {k: v[:args.fit_patterns] if np.ndim(v) and len(v) == n else v for k, v in self.data.items()}
        self._model = self._test = None
        self.fit_wall_s = None

    def _patterns(self, n, split, seed):
        path = default_patterns_path(split, seed, n, 'fast', 'foveated')
        if not os.path.exists(path):
            log(f'  collecting {n} {split} patterns into {path}')
            self.collected.append(str(path))
        return patterns(path, n, seed, split, 'fast', 'foveated', progress=False)

    def model(self):
        if self._model is None:
            m = EyeArmModel(160, 3, ng_steps_per_sample=self.args.ng_steps, em_max_iter=self.args.em_iter,
                            random_state=generator(self.args.seed, 'init'))
            (self._model, self.fit_wall_s, self.fit_cpu_s) = timed(lambda: m.fit(self.data))
        return self._model

    def test(self):
        """Held-out test patterns (the 'test' seed stream, same mode and camera)."""
        if self._test is None:
            self._test, self.test_path = self._patterns(self.args.test_patterns, 'test', seed=self.args.seed)
        return self._test

    def coded(self, data):
        return self.model().coder_.encode(pattern_variables(data), data['shape'])


def run_recall(args, grasp):
    model = grasp.model()
    rnn = model.rnn_
    test = grasp.test()
    m, o = len(rnn.input_columns_), len(rnn.output_columns_)
    K = rnn.means_.shape[0]
    queries = model.query_inputs(test['pan_tilt'], test['shape'])
    batch = np.resize(queries, (args.batch, m))
    pt, sh = np.resize(test['pan_tilt'], (args.batch, 2)), np.resize(test['shape'], (args.batch, 4))
    flops = recall_flops(K, m, o)
    peak = matmul_rate(args.matmul_repeats)
    out = {'units': K, 'dims': rnn.n_features_in_, 'inputs': m, 'outputs': o, 'flops_per_query': flops,
           'matmul_flop_per_s': peak, 'flop_bound_us': flops / peak * 1e6, 'batch': args.batch}
    i = iter(range(10 ** 9))
    n = len(queries)
    rows = {'rnn_single': timings(lambda: rnn.recall(queries[next(i) % n]), args.single),
            'rnn_batched': timings(lambda: rnn.recall(batch), args.batched),
            'model_single': timings(lambda: model.recall(test['pan_tilt'][next(i) % n][None],
                                                         test['shape'][next(i) % n][None]), args.single),
            'model_batched': timings(lambda: model.recall(pt, sh), args.batched)}
    for name, t in rows.items():
        per = args.batch if name.endswith('batched') else 1
        t['per_query_p50_us'] = t['p50_s'] / per * 1e6
        t['per_query_p99_us'] = t['p99_s'] / per * 1e6
        t['over_flop_bound'] = t['per_query_p50_us'] / out['flop_bound_us']
        t['gflop_per_s'] = flops / (t['p50_s'] / per) / 1e9
    out.update(rows)
    print(f'\nrecall, {K} units x {rnn.n_features_in_}-d ({m} clamped, {o} recalled), {flops:,} flops per query; '
          f'dense matmul here {peak / 1e9:.1f} GFLOP/s -> flop bound {out["flop_bound_us"]:.2f} us')
    print(f'{"":28s} {"p50 us/query":>12s} {"p99":>8s} {"/flop bound":>11s} {"GFLOP/s":>8s}')
    for name, t in rows.items():
        print(f'{name:28s} {t["per_query_p50_us"]:12.2f} {t["per_query_p99_us"]:8.2f} {t["over_flop_bound"]:11.0f} '
              f'{t["gflop_per_s"]:8.2f}')
    return out


def run_fit(args, grasp):
    model = grasp.model()
    X = grasp.coded(grasp.data)
    Xt = grasp.coded(grasp.test())
    mix = model.rnn_.mixture_
    K = mix.n_components
    gmm = GaussianMixture(K, covariance_type='full', reg_covar=args.min_variance, max_iter=args.em_iter,
                          tol=1e-5, random_state=args.seed)
    (_, gmm_wall, gmm_cpu) = timed(lambda: gmm.fit(X))
    out = {'patterns': len(X), 'dims': X.shape[1], 'components': K, 'principal': mix.n_principal,
           'ours': {'seconds': grasp.fit_wall_s, 'cpu_s': grasp.fit_cpu_s, 'em_iterations': int(mix.n_iter_),
                    'ng_steps': int(model.rnn_.neural_gas_.n_steps_), 'train_loglik': mix.score(X),
                    'test_loglik': mix.score(Xt),
                    'parameters': int(K * (X.shape[1] + mix.n_principal * X.shape[1] + mix.n_principal + 2))},
           'gmm': {'seconds': gmm_wall, 'cpu_s': gmm_cpu, 'em_iterations': int(gmm.n_iter_),
                   'converged': bool(gmm.converged_), 'train_loglik': float(gmm.score(X)),
                   'test_loglik': float(gmm.score(Xt)), 'reg_covar': args.min_variance,
                   'parameters': int(K * (X.shape[1] + X.shape[1] * (X.shape[1] + 1) // 2 + 1))},
           'test_patterns': len(Xt), 'ng_steps_per_sample': args.ng_steps, 'em_max_iter': args.em_iter,
           'patterns_file': str(grasp.path), 'test_patterns_file': str(grasp.test_path),
           'collected_here': grasp.collected}
    out['time_ratio'] = out['ours']['seconds'] / out['gmm']['seconds']
    out['test_loglik_difference'] = out['ours']['test_loglik'] - out['gmm']['test_loglik']
    print(f'\nfit, {len(X)} patterns x {X.shape[1]}-d, {K} components (test: {len(Xt)} held-out patterns)')
    print(f'{"":34s} {"seconds":>8s} {"EM iter":>7s} {"train loglik":>12s} {"test loglik":>11s} {"params":>8s}')
    for name, r in (('Neural Gas + MPPCA (q=3)', out['ours']), ('sklearn GaussianMixture (full)', out['gmm'])):
        print(f'{name:34s} {r["seconds"]:8.2f} {r["em_iterations"]:7d} {r["train_loglik"]:12.1f} '
              f'{r["test_loglik"]:11.1f} {r["parameters"]:8d}')
    return out


def foveation_samples(args):
    s = collect_geometric(args.movements, seed=args.seed, progress=False)
    rng = np.random.default_rng(args.seed)
    order = rng.permutation(len(s['X']))
    need = args.mlp_train + args.mlp_test
    if len(order) < need:
        raise SystemExit(f'bench: {len(order)} samples from {args.movements} movements, need {need}')
    tr, te = order[:args.mlp_train], order[args.mlp_train:need]
    return s['X'][tr], s['Y'][tr], s['X'][te], s['Y'][te], len(s['X'])


def run_mlp(args):
    X, Y, Xt, Yt, available = foveation_samples(args)
    x_mean, x_scale, y_mean, y_scale = X.mean(0), X.std(0), Y.mean(0), Y.std(0)

    def errors(pred):
        """Standardised MSE / 2 (RProp's own error) and RMSE per output (rad), on the held-out split."""
        r = (pred - Yt) / y_scale
        return {'test_error': float(0.5 * np.mean(r * r)),
                'test_rmse_rad': [float(v) for v in np.sqrt(np.mean((pred - Yt) ** 2, axis=0))]}

    rprop = RpropMLP(n_hidden=30, epochs=args.epochs, random_state=generator(args.seed, 'init'))
    (_, wall, cpu) = timed(lambda: rprop.fit(X, Y))
    rows = {'rprop': {'seconds': wall, 'cpu_s': cpu, 'epochs': int(rprop.n_epochs_),
                      'gradient_evaluations': int(rprop.n_epochs_), 'train_error': rprop.training_error_,
                      **errors(rprop.predict(Xt))}}
    Xs, Ys = (X - x_mean) / x_scale, (Y - y_mean) / y_scale
    for name, kw in (('sklearn_lbfgs', dict(solver='lbfgs', max_iter=args.epochs, max_fun=args.epochs, tol=0.0)),
                     ('sklearn_adam', dict(solver='adam'))):
        reg = MLPRegressor(hidden_layer_sizes=(30,), activation='tanh', alpha=0.0, random_state=args.seed, **kw)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', ConvergenceWarning)
            (_, wall, cpu) = timed(lambda: reg.fit(Xs, Ys))
        pred = reg.predict((Xt - x_mean) / x_scale) * y_scale + y_mean
        train = reg.predict(Xs) - Ys
        rows[name] = {'seconds': wall, 'cpu_s': cpu, 'epochs': int(reg.n_iter_),
                      'train_error': float(0.5 * np.mean(train * train)), **errors(pred),
                      'settings': {k: v for k, v in kw.items()}}
        # L-BFGS: at most max_fun full-batch gradient evaluations; Adam: n_iter_ epochs of mini-batches of 200
        rows[name]['gradient_evaluations'] = int(reg.n_iter_) if kw['solver'] == 'adam' else None
    out = {'train_samples': len(X), 'test_samples': len(Xt), 'movements': args.movements,
           'samples_available': available, 'hidden': 30, **rows,
           'rprop_error_history': [float(v) for v in rprop.error_history_[::max(1, len(rprop.error_history_) // 200)]]}
    out['time_ratio_lbfgs'] = rows['rprop']['seconds'] / rows['sklearn_lbfgs']['seconds']
    out['error_ratio_lbfgs'] = rows['rprop']['test_error'] / rows['sklearn_lbfgs']['test_error']
    out['time_ratio_adam'] = rows['rprop']['seconds'] / rows['sklearn_adam']['seconds']
    out['error_ratio_adam'] = rows['rprop']['test_error'] / rows['sklearn_adam']['test_error']
    print(f'\nMLP 6-30-3, {len(X)} training / {len(Xt)} held-out samples (geometric collection, {args.movements} '
          f'movements)')
    print(f'{"":36s} {"seconds":>8s} {"epochs":>7s} {"train err":>9s} {"test err":>9s} '
          f'{"RMSE pan/tilt/verg mrad":>24s}')
    for name, label in (('rprop', f'RProp (iRprop+, {args.epochs} epochs)'),
                        ('sklearn_lbfgs', f'MLPRegressor L-BFGS ({args.epochs} evals)'),
                        ('sklearn_adam', 'MLPRegressor Adam (defaults)')):
        r = rows[name]
        rmse = '/'.join(f'{1000 * v:.2f}' for v in r['test_rmse_rad'])
        print(f'{label:36s} {r["seconds"]:8.2f} {r["epochs"]:7d} {r["train_error"]:9.5f} {r["test_error"]:9.5f} '
              f'{rmse:>24s}')
    return out


def jittered(data, n, seed):
    """``n`` patterns: all of ``data`` as often as it fits, the rest drawn from it; the copies jittered by
    1% of each column's spread (8k and 16k: the file has 4,069 and collecting more takes ~30 ms a pattern)."""
    rng = np.random.default_rng(seed)
    if n <= len(data):
        return data[rng.choice(len(data), n, replace=False)]
    idx = np.concatenate([np.arange(len(data))] * (n // len(data)) + [rng.choice(len(data), n % len(data), False)])
    out = data[idx].copy()
    copies = np.arange(n) >= len(data)
    out[copies] += rng.normal(0.0, 0.01, (copies.sum(), data.shape[1])) * data.std(0)
    return out


def run_scaling(args, grasp):
    model = grasp.model()
    X = grasp.coded(grasp.data)
    inputs = model.coder_.input_columns
    queries = model.query_inputs(grasp.test()['pan_tilt'], grasp.test()['shape'])
    batch = np.resize(queries, (args.batch, len(inputs)))
    out = {'recall_units': [], 'fit_patterns': [], 'collection_movements': [], 'file_patterns': len(X)}
    # recall against units: models of K units fitted quickly (recall's cost does not depend on the fit's quality)
    for K in args.units:
        rnn = AbstractRNN(inputs, K, 3, ng_steps_per_sample=1, em_max_iter=2, random_state=generator(args.seed, 'init')
                          ).fit(X)
        i = iter(range(10 ** 9))
        single = timings(lambda: rnn.recall(queries[next(i) % len(queries)]), args.single)
        batched = timings(lambda: rnn.recall(batch), args.batched)
        flops = recall_flops(K, len(inputs), X.shape[1] - len(inputs))
        out['recall_units'].append({'units': K, 'flops_per_query': flops,
                                    'single_p50_us': single['p50_s'] * 1e6,
                                    'batched_per_query_us': batched['p50_s'] / args.batch * 1e6})
        log(f'  recall, {K} units: {single["p50_s"] * 1e6:.1f} us single, '
            f'{batched["p50_s"] / args.batch * 1e6:.2f} us/query batched')
    # fit against patterns: Neural Gas and EM timed apart, paper settings, 160 units
    for n in args.patterns:
        P = jittered(X, n, args.seed)
        rng = generator(args.seed, 'init')
        (ng, ng_s, _) = timed(lambda: NeuralGas(160, steps_per_sample=args.ng_steps, random_state=rng).fit(P))
        mix = MixtureOfPPCA(160, 3, max_iter=min(args.em_iter, args.scaling_em_iter), tol=1e-5,
                            means_init=ng.cluster_centers_, random_state=rng)
        (_, em_s, _) = timed(lambda: mix.fit(P))
        out['fit_patterns'].append({'patterns': n, 'resampled': n > len(X), 'neural_gas_s': ng_s, 'em_s': em_s,
                                    'em_iterations': int(mix.n_iter_), 'em_s_per_iteration': em_s / max(mix.n_iter_, 1),
                                    'seconds': ng_s + em_s})
        log(f'  fit, {n} patterns: Neural Gas {ng_s:.2f} s, EM {em_s:.2f} s ({mix.n_iter_} iterations)')
    for n in args.movement_counts:
        (s, wall, _) = timed(lambda: collect_geometric(n, seed=args.seed, progress=False))
        out['collection_movements'].append({'movements': n, 'seconds': wall, 'samples': int(len(s['X']))})
    fits = {'recall_single_vs_units': ('recall_units', 'units', 'single_p50_us'),
            'recall_batched_vs_units': ('recall_units', 'units', 'batched_per_query_us'),
            'fit_vs_patterns': ('fit_patterns', 'patterns', 'seconds'),
            'neural_gas_vs_patterns': ('fit_patterns', 'patterns', 'neural_gas_s'),
            'em_iteration_vs_patterns': ('fit_patterns', 'patterns', 'em_s_per_iteration'),
            'collection_vs_movements': ('collection_movements', 'movements', 'seconds')}
    out['exponents'] = {}
    for name, (rows, x, y) in fits.items():
        b, a = loglog_exponent([r[x] for r in out[rows]], [r[y] for r in out[rows]])
        out['exponents'][name] = {'exponent': b, 'factor': a, 'x': x, 'y': y}
    print('\nscaling (log-log least-squares exponent b of y = a x^b)')
    for name, e in out['exponents'].items():
        print(f'  {name:28s} b = {e["exponent"]:.2f}')
    return out
