"""``collect_foveation``: foveation training samples into an npz (geometric path, fast sensor mode, or rendered).

Its own module: the rendered collection builds on the geometric one (:mod:`.foveation_collection`), and the
command offers both.
"""
import argparse
import os
import sys

import numpy as np

from eyehand_description import config
from eyehand_sim.true_robot import robot_seed_arg

from . import foveation_collection
from .foveation_collection import collect_geometric, collect_sensor, save_samples
from .foveation_rendered import collect_rendered


def main(argv=None):
    """``collect_foveation``: collect training samples (geometric path, or --rendered) into an npz."""
    p = argparse.ArgumentParser(prog='collect_foveation', description=foveation_collection.__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--movements', type=int, default=350000, help='random movements (default 350000)')
    p.add_argument('--seed', type=int, default=0, help="seed of the 'train' stream (default 0)")
    p.add_argument('--rendered', action='store_true',
                   help='rendered images through the vision core (slow: about 10 movements/s)')
    p.add_argument('--objects', type=int, default=config.NUM_OBJECTS, help='objects per scene (rendered path)')
    p.add_argument('--robot-seed', type=robot_seed_arg, default=config.DEFAULT_ROBOT_SEED,
                   help="on this robot (a true robot's seed, default "
                        f"{config.DEFAULT_ROBOT_SEED}, or 'ideal'): with --rendered its rendered images, else the "
                        "simulator's fast sensor mode")
    p.add_argument('--geometric', action='store_true',
                   help="the nominal camera model's ground-truth projections instead (no robot; not with --rendered)")
    p.add_argument('--output', required=True, help='npz file to write')
    p.add_argument('--no-progress', action='store_true')
    a = p.parse_args(argv)
    if a.movements < 1 or a.seed < 0:
        p.error('--movements must be >= 1 and --seed >= 0')
    if a.geometric and a.rendered:
        p.error('--geometric and --rendered exclude each other')
    if a.geometric:
        a.robot_seed = None
    if a.rendered:
        s = collect_rendered(a.movements, seed=a.seed, num_objects=a.objects, progress=not a.no_progress,
                             robot_seed=a.robot_seed)
        keep = s['accepted']
        samples = {'X': s['X'][keep], 'Y': s['Y'][keep], 'stereo_rows': s['stereo_rows'][keep].reshape(-1, 3),
                   'movements': a.movements}
        extra = {'X_geometric': s['Xg'][keep], 'Y_geometric': s['Yg'][keep], 'lost_before': s['lost_before'],
                 'lost_after': s['lost_after'], 'collection_path': 'rendered'}
        agree = float(np.mean(s['accepted'] == s['accepted_geometric'])) if len(s['accepted']) else float('nan')
        print(f'rendered path: {len(s["X"])} movements with the target re-identified, {int(keep.sum())} accepted; '
              f'geometric criterion agrees on {agree:.1%}; lost before/after {s["lost_before"]}/{s["lost_after"]}')
    elif a.robot_seed is not None:
        samples = collect_sensor(a.movements, a.robot_seed, seed=a.seed, progress=not a.no_progress)
        extra = {'collection_path': 'fast sensor'}
    else:
        samples = collect_geometric(a.movements, seed=a.seed, progress=not a.no_progress)
        extra = {'collection_path': 'geometric'}
    extra['robot_seed'] = 'nominal model' if a.robot_seed is None else a.robot_seed
    save_samples(a.output, samples, seed=a.seed, **extra)
    print(f'{len(samples["X"])} samples from {a.movements} movements -> {os.path.abspath(a.output)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
