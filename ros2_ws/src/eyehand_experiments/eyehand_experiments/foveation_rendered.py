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

from .foveation_collection import (MOVEMENT_RANGE, centre_distances, clip_gaze, make_geometry, random_table_points,
                         target_view)
from eyehand_foveation.controller import controller_inputs
from eyehand_foveation.reidentification import UNCALIBRATED_ROW_TOLERANCE_PX, TargetNotFound, TargetVision
from eyehand_foveation.saccade import ImageObserver, SaccadeLoop, controller_vision


def _world(num_objects, image_size, seed=0, robot_seed=None):
    from eyehand_sim.true_robot import TrueRobot
    from eyehand_sim.world import World
    robot = TrueRobot.ideal() if robot_seed is None else TrueRobot.parse(str(robot_seed))
    return World(gui=False, seed=seed, num_objects=num_objects, image_size=image_size, robot=robot)


# The rendered collections predict the target after their movement with the nominal camera model (an error
# of a few px), so they search a small window with a small template, which keeps look-alikes out. They come
# before the controller and its vertical disparity are learned: a true robot's rows within the uncalibrated
# tolerance.
NOMINAL_PREDICTION_SEARCH = {'template_half_size': 10, 'search_radius_px': (15, 15)}
START_VERGENCES = ('mean', 'nominal')


def _vision(world, **search):
    if not getattr(getattr(world, 'robot', None), 'is_ideal', True):
        search['max_row_difference_px'] = UNCALIBRATED_ROW_TOLERANCE_PX
    return TargetVision(**search)


class _Scene:
    """A simulator world plus the helpers both rendered tools need.

    The experimenter's ground truth (which object is where, what the true cameras see) comes from the
    world; what a controller is given is what the robot senses: rendered images and the encoders'
    pan/tilt after a command through the head's backlash and motor error (:meth:`move`).
    """

    def __init__(self, num_objects, image_size, world=None, input_size=None, robot_seed=None):
        self.world = _world(num_objects, image_size, robot_seed=robot_seed) if world is None else world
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

    def move(self, pan, tilt):
        """Command the head to (pan, tilt) and let it come to rest; returns the encoders' (pan, tilt)."""
        self.world.saccade_to(pan, tilt)
        return self.world.reported_pan_tilt()

    def random_start(self, rng, known_colours, command=False, vergence=None):
        """Gaze fixating a random table point with at least one object of a known colour in both input images
        (of the true cameras where the head really is, when ``command`` moves it there by :meth:`move`), at
        ``vergence`` (None: the nominal vergence of that point)."""
        for _ in range(1000):
            pan, tilt, verg = (float(v) for v in self.geom.gaze_at(random_table_points(rng, 1, 0.0, None)[0]))
            verg = verg if vergence is None else float(vergence)
            if command:
                self.move(pan, tilt)
                _, _, _, visible = target_view(self.true_head, self.sv, self.positions, *self.world.pan_tilt(),
                                               verg)
            else:
                _, _, _, visible = target_view(self.geom, self.sv, self.positions, pan, tilt, verg)
            idx = [i for i in np.flatnonzero(visible) if self.colours[i] in known_colours]
            if idx:
                return pan, tilt, verg, idx
        raise RuntimeError('no start gaze sees an object')

    def project(self, i, pan, tilt):
        left = self.geom.project(self.positions[i], pan, tilt, 'left')[0]
        right = self.geom.project(self.positions[i], pan, tilt, 'right')[0]
        return left, right

    def seen(self, i):
        """Camera pixels (left, right) of object ``i`` in the true cameras where the head really is."""
        pan, tilt = self.world.pan_tilt()
        return (self.true_head.project(self.positions[i], pan, tilt, 'left')[0][0],
                self.true_head.project(self.positions[i], pan, tilt, 'right')[0][0])

    @property
    def true_head(self):
        """The cameras the images come from (the world's nominal head where it has no true one)."""
        return getattr(self.world, 'true_head', self.world.head)


class RenderedFoveation:
    """The foveation test on rendered images of the robot of ``robot_seed`` (None: the ideal one). The head
    moves by commands (backlash and motor error included) and the saccade loop is given the encoders'
    pan/tilt; the start gaze and the ground-truth check use the true cameras where the head really is. A trial
    starts as the graph's foveation node does, at the mean of the vergence range (``start_vergence`` 'mean'),
    or at the start point's exact nominal vergence ('nominal': kinder, known only to the experimenter)."""

    def __init__(self, controller, num_objects=30, image_size=None, vision=None, world=None,
                 max_saccades=10, robot_seed=None, start_vergence='mean'):
        if start_vergence not in START_VERGENCES:
            raise ValueError(f'start_vergence must be one of {START_VERGENCES}, got {start_vergence!r}')
        self.start_vergence = start_vergence
        size = tuple(controller.vergence_geometry_.camera_size) if image_size is None else tuple(image_size)
        self.scene = _Scene(num_objects, size, world, controller.vergence_geometry_.input_size, robot_seed)
        self.controller = controller
        self.vision = controller_vision(controller) if vision is None else vision
        self.max_saccades = max_saccades

    def close(self):
        close = getattr(self.scene.world, 'close', None)
        if callable(close):
            close()

    def trial(self, scene_seed, rng, region):
        s = self.scene
        s.reset(scene_seed)
        mean = float(np.mean(self.controller.vergence_geometry_.vergence_range))
        pan, tilt, verg, visible = s.random_start(rng, self.vision.gate.colours, command=True,
                                                  vergence=mean if self.start_vergence == 'mean' else None)
        target = int(rng.choice(visible))
        colour = s.colours[target]
        observer = ImageObserver(self.controller.vergence_geometry_.camera_size, self.vision)
        loop = SaccadeLoop(self.controller, observer, region, self.max_saccades)
        hint, _ = s.seen(target)
        loop.start(colour, vergence=verg, hint_left=hint)
        pan, tilt = s.world.reported_pan_tilt()
        left, right = s.world.render_stereo()
        selected = None
        while True:
            step = loop.step((left, right), pan, tilt)
            if selected is None and loop.target is not None:
                selected = bool(np.hypot(*(loop.target[0] - hint)) < 4.0)
            if step.done:
                break
            pan, tilt = s.move(*step.command)
            left, right = s.world.render_stereo()
        gl, gr = s.seen(target)
        truth_ok = loop.in_centre_region(gl, gr)      # the true projections, by the loop's own test
        return {'success': step.success, 'saccades': step.result['saccade_count'], 'reason': step.reason,
                'ground_truth_success': truth_ok and step.success, 'selected_target': bool(selected),
                'lost': 'lost' in step.reason or 'no ' in step.reason, 'colour': colour,
                'history': loop.history, 'target_position': s.positions[target].tolist()}


def _start(scene, vision, rng, movement_range):
    """A random start with the target selected in the rendered pair, and a random movement from it:
    (target index, colour, commanded start gaze, vergence, movement (3,), commanded gaze after, encoders'
    pan/tilt, pair, the selected target or None when another object or nothing was selected)."""
    pan, tilt, verg, visible = scene.random_start(rng, vision.gate.colours, command=True)
    target = int(rng.choice(visible))
    colour = scene.colours[target]
    d = rng.uniform(-1.0, 1.0, 3) * np.asarray(movement_range)
    command = tuple(float(v) for v in clip_gaze(pan + d[0], tilt + d[1]))
    r0 = scene.world.reported_pan_tilt()
    pair = scene.world.render_stereo()
    hint, _ = scene.seen(target)
    try:
        t0 = vision.select(*pair, colour, hint_left=hint)
        if np.hypot(*(t0.left - hint)) > 4.0:
            raise TargetNotFound('another object was selected')
    except TargetNotFound:
        t0 = None
    return target, colour, (pan, tilt), verg, d, command, r0, pair, t0


def _after(scene, vision, colour, t0, pair, r0, command):
    """The commanded movement, then the target re-identified in the new pair: (encoders' pan/tilt, the
    re-identified target or None when lost)."""
    geom = scene.geom
    r1 = scene.move(*command)
    pair1 = scene.world.render_stereo()
    point = geom.triangulate(t0.left, t0.right, *r0)
    predicted = (geom.project(point, *r1, 'left')[0], geom.project(point, *r1, 'right')[0])
    try:
        return r1, vision.reidentify(*pair, t0, *pair1, colour, predicted=predicted)
    except TargetNotFound:
        return r1, None


def collect_rendered(movements, seed=0, num_objects=30, image_size=(320, 240), movements_per_scene=10,
                     movement_range=MOVEMENT_RANGE, world=None, vision=None, progress=True, stream='train',
                     robot_seed=None):
    """Rendered-path collection; returns dict of X, Y (rendered) and X_geometric, Y_geometric, accepted flags.

    The head moves by commands (through the backlash and motor error of the robot ``robot_seed``, None:
    the ideal one) and X holds the encoders' pan/tilt; Y the commanded change. Movements whose target the
    vision core cannot find before (``lost_before``) or after (``lost_after``) the movement are counted
    and skipped. X_geometric, Y_geometric: the nominal camera model's coordinates of the same movements.
    """
    scene = _Scene(num_objects, image_size, world, robot_seed=robot_seed)
    vision = _vision(scene.world, **NOMINAL_PREDICTION_SEARCH) if vision is None else vision
    rng = generator(seed, stream)
    geom, sv = scene.geom, scene.sv
    rows = {k: [] for k in ('X', 'Y', 'Xg', 'Yg', 'after', 'after_geometric', 'accepted', 'accepted_geometric',
                            'stereo_rows')}
    lost_before = lost_after = 0
    for m in tqdm(range(int(movements)), desc='rendered movements', disable=not progress, mininterval=0.5):
        if m % movements_per_scene == 0:
            scene.reset(int(rng.integers(2**31)))
        target, colour, (pan, tilt), verg, d, (pan1, tilt1), r0, pair, t0 = _start(scene, vision, rng,
                                                                                 movement_range)
        verg1 = float(sv.clamp(verg + d[2]))
        if t0 is None:
            lost_before += 1
            continue
        _, t1 = _after(scene, vision, colour, t0, pair, r0, (pan1, tilt1))
        if t1 is None:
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
        rows['X'].append(controller_inputs(r0[0], r0[1], verg, *before)[0])
        rows['stereo_rows'].append([t0.left[0], t0.left[1], t0.right[1]])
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


def sensor_check(movements, robot_seed, seed=0, num_objects=30, image_size=(320, 240), movements_per_scene=10,
                 movement_range=MOVEMENT_RANGE, world=None, vision=None, progress=True, stream='test'):
    """The rendered pipeline against the truth, for the fast sensor mode (eyehand_sim.fast_sensor).

    Random movements of the robot ``robot_seed`` (commands through its backlash and motor error) from a
    random start with a target of a known colour in both input images; the target is selected in the
    rendered pair before and re-identified in the pair after, as in :func:`collect_rendered`. Returns a
    dict of arrays over the movements whose target was selected before: 'true' (m, 2, 2) the true
    projections of the object centre after the movement (left, right; x, y camera px), 'measured' the same
    from the vision core (NaN when lost), 'in_view' the true centre inside both camera images after,
    'found' re-identified after, and the physical and commanded gazes ('physical', 'command', (m, 2)) and
    target points ('points', (m, 3)) the fast sensor mode can be given the same movements with; 'others'
    (m, k, 3) the centres of the scene's other objects (the brick included, NaN rows where a scene has fewer)
    and 'others_same_colour' (m, k) which of them have the target's colour, the ground truth from which the
    fast mode tells a crowded or hidden target; 'lost_before' the movements skipped because the target
    was not selected in the first pair; 'renderer' the world's ('egl' or 'tiny').
    """
    scene = _Scene(num_objects, image_size, world, robot_seed=robot_seed)
    vision = _vision(scene.world, **NOMINAL_PREDICTION_SEARCH) if vision is None else vision
    rng = generator(seed, stream)
    rows = {k: [] for k in ('true', 'measured', 'in_view', 'found', 'physical', 'command', 'points', 'others',
                            'others_same_colour')}
    w, h = image_size
    lost_before = 0
    k = int(scene.world.num_objects)
    for m in tqdm(range(int(movements)), desc='sensor check', disable=not progress, mininterval=0.5):
        if m % movements_per_scene == 0:
            scene.reset(int(rng.integers(2**31)))
        target, colour, _, _, _, command, r0, pair, t0 = _start(scene, vision, rng, movement_range)
        if t0 is None:
            lost_before += 1
            continue
        rest = [i for i in range(len(scene.positions)) if i != target][:k]
        others = np.full((k, 3), np.nan)
        others[:len(rest)] = scene.positions[rest]
        same = np.zeros(k, dtype=bool)
        same[:len(rest)] = [scene.colours[i] == colour for i in rest]
        _, t1 = _after(scene, vision, colour, t0, pair, r0, command)
        true = np.array(scene.seen(target))
        found = t1 is not None
        measured = np.array([t1.left, t1.right], dtype=float) if found else np.full((2, 2), np.nan)
        rows['true'].append(true)
        rows['measured'].append(measured)
        rows['in_view'].append(bool(np.all((true[:, 0] >= 0) & (true[:, 0] < w) & (true[:, 1] >= 0)
                                           & (true[:, 1] < h))))
        rows['found'].append(found)
        rows['physical'].append(scene.world.pan_tilt())
        rows['command'].append(command)
        rows['points'].append(scene.positions[target])
        rows['others'].append(others)
        rows['others_same_colour'].append(same)
    out = {key: np.asarray(v, dtype=bool if key in ('in_view', 'found', 'others_same_colour') else float)
           for key, v in rows.items()}
    if not len(out['others']):
        out['others'], out['others_same_colour'] = np.zeros((0, k, 3)), np.zeros((0, k), dtype=bool)
    out['lost_before'] = lost_before
    out['renderer'] = str(getattr(scene.world, 'renderer', 'tiny'))
    return out
