"""render: one camera image (320 x 240 by default) with PyBullet's EGL renderer plugin against TinyRenderer, on
a typical scene (30 objects) and on the empty grasp scene (the brick only), the two renderers' worlds side by side
in this process and their renders interleaved, so that a busy machine slows both alike. Per image: wall time
(p50, p99) and CPU time of this process (EGL renders with Mesa's llvmpipe threads, counted here); per scene
(``World.reset``) the wall time; and what the first EGL client added to this process's resident memory.

The measured call is ``World.render`` of the ideal robot: ``getCameraImage`` with the head out of sight and the
image as an array, no lens, gain or noise (those are the same for both renderers).

Part of the ``sim`` part of ``eyehand_bench`` (``--render-images``), and a command of its own::

    python -m eyehand_bench.render [--images 40] [--size 320x240] [--seed 3] [--json render.json]
"""
import argparse
import json
import sys
import time

import numpy as np

from eyehand_description import config
from eyehand_sim.renderer import egl_packages_hint, probe_egl
from eyehand_sim.world import World

SCENES = (('typical', config.NUM_OBJECTS), ('grasp', 0))   # the grasp collection's scene: the brick only
RENDERERS = ('tiny', 'egl')
RESETS = 5


def _rss_mb():
    with open('/proc/self/status') as f:
        return int(f.read().split('VmRSS:')[1].split()[0]) / 1024.0


def _stats(values):
    v = 1000.0 * np.asarray(values, float)
    return {'p50_ms': float(np.percentile(v, 50)), 'p99_ms': float(np.percentile(v, 99)), 'mean_ms': float(v.mean()),
            'min_ms': float(v.min())}


def measure_render(images=40, size=(320, 240), seed=3, log=None):
    """The figures (a dict, see the module docstring); EGL's side missing, with the reason, where it does not load."""
    say = log or (lambda text: None)
    ok, what = probe_egl()
    out = {'size': list(size), 'seed': seed, 'images': images, 'measured': 'World.render, ideal robot',
           'egl_available': ok, 'egl': what, 'scenes': {}}
    if not ok:
        out['egl_missing_packages'] = egl_packages_hint()
    renderers = RENDERERS if ok else RENDERERS[:1]
    for scene, num_objects in SCENES:
        worlds, row = {}, {'num_objects': num_objects}
        try:
            for r in renderers:
                before = _rss_mb()
                worlds[r] = World(seed=seed, num_objects=num_objects, image_size=size, renderer=r)
                row[r] = {'world_rss_mb': _rss_mb() - before}
            for w in worlds.values():       # the first images of a GL context compile its shaders
                w.render('left')
                w.render('right')
            wall = {r: [] for r in worlds}
            cpu = {r: 0.0 for r in worlds}
            for i in range(images):
                eye = ('left', 'right')[i % 2]
                for r, w in worlds.items():
                    t0, c0 = time.perf_counter(), time.process_time()
                    w.render(eye)
                    wall[r].append(time.perf_counter() - t0)
                    cpu[r] += time.process_time() - c0
            for r, w in worlds.items():
                resets = []
                for k in range(RESETS):
                    t0 = time.perf_counter()
                    w.reset(seed + 1 + k)
                    resets.append(time.perf_counter() - t0)
                row[r].update(_stats(wall[r]), cpu_ms_per_image=1000.0 * cpu[r] / images,
                              reset=_stats(resets))
        finally:
            for w in worlds.values():
                w.close()
        if 'egl' in row:
            row['egl_over_tiny_wall_p50'] = row['egl']['p50_ms'] / row['tiny']['p50_ms']
            row['egl_over_tiny_cpu'] = row['egl']['cpu_ms_per_image'] / row['tiny']['cpu_ms_per_image']
        out['scenes'][scene] = row
        say(f'  render, {scene} scene ({num_objects} objects): '
            + ', '.join(f'{r} {row[r]["p50_ms"]:.1f} ms' for r in renderers))
    return out


def table(out):
    """The printed table: a row per scene and renderer."""
    w, h = out['size']
    lines = [f'\nrendering, one {w}x{h} image (World.render of the ideal robot, {out["images"]} each, interleaved); '
             f'EGL: {out["egl"]}',
             f'{"scene":28s} {"renderer":8s} {"p50 ms":>7s} {"p99 ms":>7s} {"CPU ms":>7s} {"reset ms":>8s} '
             f'{"+RSS MB":>7s}']
    for scene, row in out['scenes'].items():
        for r in RENDERERS:
            if r in row:
                x = row[r]
                lines.append(f'{scene + " (" + str(row["num_objects"]) + " objects)":28s} {r:8s} {x["p50_ms"]:7.1f} '
                             f'{x["p99_ms"]:7.1f} {x["cpu_ms_per_image"]:7.1f} {x["reset"]["p50_ms"]:8.1f} '
                             f'{x["world_rss_mb"]:7.0f}')
    lines.append('(+RSS: what making the world added to this process; a process makes its one EGL client once)')
    if not out['egl_available']:
        lines.append(f'EGL not measured: {out["egl"]}' + (f' ({out["egl_missing_packages"]})'
                                                          if out.get('egl_missing_packages') else ''))
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m eyehand_bench.render', description=__doc__.split('\n\n')[0])
    parser.add_argument('--images', type=int, default=40, help='images per renderer and scene')
    parser.add_argument('--size', default='320x240', help='WIDTHxHEIGHT')
    parser.add_argument('--seed', type=int, default=3, help='scene seed')
    parser.add_argument('--json', help='also write the figures to this file')
    args = parser.parse_args(argv)
    try:
        size = tuple(int(v) for v in args.size.lower().split('x'))
        if len(size) != 2 or min(size) < 1:
            raise ValueError
    except ValueError:
        parser.error(f'--size {args.size!r}: expected WIDTHxHEIGHT, e.g. 320x240')
    if args.images < 1:
        parser.error('--images must be >= 1')
    out = measure_render(args.images, size, args.seed, log=lambda text: print(text, file=sys.stderr, flush=True))
    print(table(out))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
