"""The rendered path: simulator images through the vision core.

``RenderedFoveation`` runs the paper's foveation test on rendered images;
``collect_rendered`` collects training samples the way the geometric path
does, but with target coordinates measured in rendered images (selection,
then correlation re-identification after the movement), returning the
camera-model coordinates of the same movements beside them so that the
two paths can be compared.

Ground truth is used only where the experimenter acts: to pick the random
target object (the blob of the goal colour nearest to its projection is
selected in the first image) and to score the ground-truth check at the
end. The target's identity after the first image comes from correlation.
"""
import numpy as np
from tqdm import tqdm

from eyehand_common.seeds import generator

from .collection import (MOVEMENT_RANGE, centre_distances, clip_gaze, make_geometry, random_table_points,
                         target_view)
from .controller import controller_inputs
from .saccade import SaccadeLoop
from .vision import TargetNotFound, TargetVision


def _world(num_objects, image_size, seed=0):
    from eyehand_sim.world import World
    return World(gui=False, seed=seed, num_objects=num_objects, image_size=image_size)


class _Scene:
    """A simulator world plus the helpers both rendered tools need."""

    def __init__(self, num_objects, image_size, world=None, input_size=None):
        self.world = _world(num_objects, image_size) if world is None else world
        if input_size is None:
            self.geom, self.sv = make_geometry(image_size)
        else:
            self.geom, self.sv = make_geometry(image_size, input_size)
        self.gate_colours = None

    def reset(self, seed):
        self.world.reset(seed)
        truth = self.world.ground_truth()
        self.positions = np.array([o['position'] for o in truth], dtype=float)
        self.colours = [o['colour'] for o in truth]
        self.names = [o['name'] for o in truth]

    def look(self, pan, tilt):
        self.world.set_pan_tilt(pan, tilt)
        return self.world.render_stereo()

    def random_start(self, rng, known_colours):
        """Gaze fixating a random table point with at least one object of a known colour in both input images."""
        for _ in range(1000):
            pan, tilt, verg = (float(v) for v in self.geom.gaze_at(random_table_points(rng, 1, 0.0, None)[0]))
            _, _, _, visible = target_view(self.geom, self.sv, self.positions, pan, tilt, verg)
            idx = [i for i in np.flatnonzero(visible) if self.colours[i] in known_colours]
            if idx:
                return pan, tilt, verg, idx
        raise RuntimeError('no start gaze sees an object')

    def project(self, i, pan, tilt):
        left = self.geom.project(self.positions[i], pan, tilt, 'left')[0]
        right = self.geom.project(self.positions[i], pan, tilt, 'right')[0]
        return left, right


class RenderedFoveation:
    def __init__(self, controller, num_objects=30, image_size=None, vision=None, world=None,
                 max_saccades=10):
        size = tuple(controller.vergence_geometry_.camera_size) if image_size is None else tuple(image_size)
        self.scene = _Scene(num_objects, size, world, controller.vergence_geometry_.input_size)
        self.controller = controller
        self.vision = TargetVision() if vision is None else vision
        self.max_saccades = max_saccades

    def close(self):
        close = getattr(self.scene.world, 'close', None)
        if callable(close):
            close()

    def trial(self, scene_seed, rng, region):
        s = self.scene
        s.reset(scene_seed)
        pan, tilt, verg, visible = s.random_start(rng, self.vision.gate.colours)
        target = int(rng.choice(visible))
        colour = s.colours[target]
        loop = SaccadeLoop(self.controller, self.vision, region, self.max_saccades, geometry=s.geom)
        hint, _ = s.project(target, pan, tilt)
        loop.start(colour, vergence=verg, hint_left=hint)
        left, right = s.look(pan, tilt)
        selected = None
        while True:
            step = loop.step(left, right, pan, tilt)
            if selected is None and loop.target is not None:
                selected = bool(np.hypot(*(loop.target.left - hint)) < 4.0)
            if step.done:
                break
            pan, tilt = step.command
            left, right = s.look(pan, tilt)
        gl, gr = s.project(target, pan, tilt)
        truth_ok = bool(s.sv.in_centre_region(gl, gr, loop.vergence, region))
        return {'success': step.success, 'saccades': step.result['saccade_count'], 'reason': step.reason,
                'ground_truth_success': truth_ok and step.success, 'selected_target': bool(selected),
                'lost': 'lost' in step.reason or 'no ' in step.reason, 'colour': colour,
                'history': loop.history, 'target_position': s.positions[target].tolist()}


def collect_rendered(movements, seed=0, num_objects=30, image_size=(320, 240), movements_per_scene=10,
                     movement_range=MOVEMENT_RANGE, world=None, vision=None, progress=True, stream='train'):
    """Rendered-path collection; returns dict of X, Y (rendered) and X_geometric, Y_geometric, accepted flags.

    Movements whose target the vision core cannot find before (``lost_before``)
    or after (``lost_after``) the movement are counted and skipped.
    """
    scene = _Scene(num_objects, image_size, world)
    vision = TargetVision() if vision is None else vision
    rng = generator(seed, stream)
    geom, sv = scene.geom, scene.sv
    rows = {k: [] for k in ('X', 'Y', 'Xg', 'Yg', 'after', 'after_geometric', 'accepted', 'accepted_geometric')}
    lost_before = lost_after = 0
    for m in tqdm(range(int(movements)), desc='rendered movements', disable=not progress, mininterval=0.5):
        if m % movements_per_scene == 0:
            scene.reset(int(rng.integers(2**31)))
        pan, tilt, verg, visible = scene.random_start(rng, vision.gate.colours)
        target = int(rng.choice(visible))
        colour = scene.colours[target]
        d = rng.uniform(-1.0, 1.0, 3) * np.asarray(movement_range)
        pan1, tilt1 = (float(v) for v in clip_gaze(pan + d[0], tilt + d[1]))
        verg1 = float(sv.clamp(verg + d[2]))
        left0, right0 = scene.look(pan, tilt)
        hint, _ = scene.project(target, pan, tilt)
        try:
            t0 = vision.select(left0, right0, colour, hint_left=hint)
            if np.hypot(*(t0.left - hint)) > 4.0:
                raise TargetNotFound('another object was selected')
        except TargetNotFound:
            lost_before += 1
            continue
        try:
            left1, right1 = scene.look(pan1, tilt1)
            point = geom.triangulate(t0.left, t0.right, pan, tilt)
            predicted = (geom.project(point, pan1, tilt1, 'left')[0], geom.project(point, pan1, tilt1, 'right')[0])
            t1 = vision.reidentify(left0, right0, t0, left1, right1, colour, predicted=predicted)
        except TargetNotFound:
            # Mostly movements that took the target out of view: rejected in either path.
            lost_after += 1
            continue
        before = sv.to_input(t0.left, t0.right, verg)
        after = sv.to_input(t1.left, t1.right, verg1)
        w, h = sv.input_size
        inside = all(0 <= c < lim for c, lim in zip(after, (w, w, h, h))) and \
            all(0 <= c < lim for c, lim in zip(before, (w, w, h, h)))
        dl0, dr0 = centre_distances(sv, before)
        dl1, dr1 = centre_distances(sv, after)
        rows['accepted'].append(bool(inside and dl1 < dl0 and dr1 < dr0))
        rows['X'].append(controller_inputs(pan, tilt, verg, *before)[0])
        rows['Y'].append([pan1 - pan, tilt1 - tilt, float(sv.optimum_vergence(t1.left, t1.right)) - verg])
        gl0, gr0 = scene.project(target, pan, tilt)
        gl1, gr1 = scene.project(target, pan1, tilt1)
        gbefore = sv.to_input(gl0, gr0, verg)
        gafter = sv.to_input(gl1, gr1, verg1)
        g0, g1 = centre_distances(sv, gbefore), centre_distances(sv, gafter)
        _, _, _, vis = target_view(geom, sv, scene.positions[target][None], np.array([pan1]), np.array([tilt1]),
                                   np.array([verg1]))
        rows['accepted_geometric'].append(bool(vis[0] and g1[0] < g0[0] and g1[1] < g0[1]))
        rows['after'].append(np.array(after, dtype=float))
        rows['after_geometric'].append(np.array(gafter, dtype=float))
        rows['Xg'].append(controller_inputs(pan, tilt, verg, *gbefore)[0])
        rows['Yg'].append([pan1 - pan, tilt1 - tilt, float(sv.optimum_vergence(gl1, gr1)) - verg])
    out = {k: np.asarray(v, dtype=bool if k.startswith('accepted') else float) for k, v in rows.items()}
    out['lost_before'] = lost_before
    out['lost_after'] = lost_after
    out['movements'] = int(movements)
    return out
