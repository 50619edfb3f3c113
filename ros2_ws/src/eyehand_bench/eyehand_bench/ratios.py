"""The ratio table: each figure of the parts that ran against its anchor, measured side by side in the same run."""


def ratios(results):
    rows = []
    if 'transport' in results:
        for size, by_path in results['transport']['images'].items():
            if 'vs_best_anchor' in by_path.get('graph', {}):
                rows.append((f'graph image path / best bare rclpy, {size} (msg/s)', by_path['graph']['vs_best_anchor']))
            lat = by_path.get('graph', {}).get('latency', {}).get('p50_ms')
            typed = by_path.get('typed', {}).get('latency', {}).get('p50_ms')
            if lat and typed:
                rows.append((f'graph / typed rclpy p50 latency, {size}', lat / typed))
    if 'command' in results and 'sim_p50_ms' in results['command']:
        c = results['command']
        rows.append(('rendered pair -> pan/tilt command p50 (ms sim time)', c['sim_p50_ms']))
    if 'sim' in results:
        s = results['sim']
        rows += [('sim_node flat out / raw render loop (pairs/s)', s['node_over_raw_wall']),
                 ('sim_node flat out / raw render loop (CPU per pair)', s['node_over_raw_cpu']),
                 ('sim_node real-time factor at defaults (goal >= 0.99)', s['defaults_real_time_factor']),
                 ('sim_node pairs per sim s / configured 10 Hz', s['defaults_pairs_over_configured']),
                 ('sim_node physics / raw World.step (steps/s)', s['physics_node_over_raw'])]
        for scene, row in s.get('render', {}).get('scenes', {}).items():   # none where EGL does not load
            if 'egl_over_tiny_wall_p50' in row:
                rows += [(f'EGL / TinyRenderer image, {scene} scene (p50 wall)', row['egl_over_tiny_wall_p50']),
                         (f'EGL / TinyRenderer image, {scene} scene (CPU)', row['egl_over_tiny_cpu'])]
    if 'recall' in results:
        r = results['recall']
        for n, label in (('rnn_single', 'AbstractRNN recall, single'), ('rnn_batched', 'AbstractRNN recall, batched'),
                         ('model_single', 'EyeArmModel.recall, single'),
                         ('model_batched', 'EyeArmModel.recall, batched')):
            rows.append((f'{label} / flop bound ({r[n]["per_query_p50_us"]:.2f} us)', r[n]['over_flop_bound']))
    if 'fit' in results:
        f = results['fit']
        rows.append(('NG + MPPCA fit / sklearn GaussianMixture (time)', f['time_ratio']))
        rows.append(('NG + MPPCA - GaussianMixture, held-out loglik per pattern', f['test_loglik_difference']))
    if 'mlp' in results:
        m = results['mlp']
        rows += [('RProp / MLPRegressor L-BFGS (time)', m['time_ratio_lbfgs']),
                 ('RProp / MLPRegressor L-BFGS (held-out error)', m['error_ratio_lbfgs']),
                 ('RProp / MLPRegressor Adam (time)', m['time_ratio_adam']),
                 ('RProp / MLPRegressor Adam (held-out error)', m['error_ratio_adam'])]
    if 'scaling' in results:
        for name, e in results['scaling']['exponents'].items():
            rows.append((f'exponent: {name}', e['exponent']))
    return rows


def ratio_table(rows):
    """The printed table: one line per figure, name and value."""
    width = max((len(r['figure']) for r in rows), default=10)
    return '\n'.join(f'  {r["figure"]:{width}s} {r["value"]:10.3f}' for r in rows)
