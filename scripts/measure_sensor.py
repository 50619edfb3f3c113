"""The vision pipeline's statistics on rendered images of a true robot: what the fast sensor mode
(eyehand_sim.fast_sensor) adds to the true projections.

    .venv/bin/python scripts/measure_sensor.py --robot-seed 0 --movements 400

Random movements through the robot's backlash and motor error (eyehand_experiments.foveation_rendered.sensor_check);
per re-identified target, the vision core's centre minus the true projection of the object centre (camera
px), and the share of targets in view the re-identification lost.
"""
import argparse
import json
import sys

import numpy as np

OUTLIER_PX = 2.0


def main(argv=None):
    from eyehand_experiments.foveation_rendered import sensor_check
    from eyehand_sim.true_robot import robot_seed_arg

    p = argparse.ArgumentParser(prog='measure_sensor.py', description=__doc__.split('\n\n')[0])
    p.add_argument('--robot-seed', type=robot_seed_arg, default='0')
    p.add_argument('--movements', type=int, default=400)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--json', default=None)
    a = p.parse_args(argv)
    s = sensor_check(a.movements, a.robot_seed, seed=a.seed)
    ok = s['found'] & s['in_view']
    err = (s['measured'][ok] - s['true'][ok]).reshape(-1, 2)
    out = {'robot_seed': a.robot_seed, 'movements': a.movements, 'selected': int(len(s['found'])),
           'in_view_after': int(s['in_view'].sum()), 'found_after': int(s['found'].sum()),
           'lost_rate_in_view': float(1.0 - ok.sum() / max(1, s['in_view'].sum())),
           'found_out_of_view': int((s['found'] & ~s['in_view']).sum()),
           'centroid_mean_px': err.mean(axis=0).tolist(), 'centroid_sd_px': err.std(axis=0, ddof=1).tolist(),
           'centroid_sd_pooled_px': float(np.sqrt(np.mean(err.var(axis=0, ddof=1)))),
           'centroid_abs_max_px': float(np.abs(err).max())}
    # the core of the distribution and its tail (another blob's part, a partly hidden object)
    far = np.abs(err).max(axis=1) > OUTLIER_PX
    core = err[~far]
    out.update({'core_sd_px': core.std(axis=0, ddof=1).tolist(), 'core_mean_px': core.mean(axis=0).tolist(),
                'outlier_px': OUTLIER_PX, 'outlier_share': float(far.mean()),
                'outlier_rms_px': float(np.sqrt(np.mean(err[far] ** 2))) if far.any() else 0.0})
    print(json.dumps(out, indent=2))
    if a.json:
        with open(a.json, 'w') as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
