"""Teacher-free collection of foveation training samples.

A movement starts from a random gaze over the table with a target in both
input images, executes a random change of pan, tilt and (software)
vergence, and enters the training set iff the target's distance to the
input-image centre decreased in both the left and the right input image
(the paper's minimum quality criterion: "a shift of the target position
towards the center in both the left and right input image"). The sample
is (controller inputs before the movement) -> (change of pan, change of
tilt, optimum vergence after the movement - vergence before), the optimum
vergence being the one that puts the target at the same x in both input
images after the movement (computed from the target's image positions). Each sample also keeps the
target's camera-image rows before the movement (``stereo_rows``: left x,
left y, right y), from which the controller learns its cameras' vertical
disparity.

Refinement (the paper's future work) draws the movement as the current
controller's command plus uniform noise instead of a uniform random
movement.
"""
import time

import numpy as np
from tqdm import tqdm

from eyehand_common.io import load_npz, save_npz
from eyehand_common.seeds import generator
from eyehand_description import config

from eyehand_foveation.controller import INPUT_SIZE, controller_inputs
from eyehand_foveation.geometry import HeadGeometry
from eyehand_foveation.saccade import clip_gaze
from eyehand_foveation.vergence import SoftwareVergence

KIND = 'foveation_samples'
VERSION = 1
# Half-widths of the uniform random movements (rad): more than twice the largest
# target offset in the input images (about 25 deg horizontally, 19 deg
# vertically), so that for every target the accepted movements fill the
# whole disc of improving movements and their mean is the saccade.
MOVEMENT_RANGE = (0.85, 0.65, 0.10)
START_VERGENCE_NOISE = 0.03    # rad around the start fixation's vergence
TARGET_HEIGHT_RANGE = (0.010, 0.025)   # object centres: half of the 20-50 mm object heights


def make_geometry(image_size=config.IMAGE_SIZE, input_size=INPUT_SIZE, head=None):
    """The head geometry and the software vergence for the simulator's cameras."""
    geom = HeadGeometry(image_size=image_size) if head is None else HeadGeometry.from_stereo_head(head)
    sv = SoftwareVergence((geom.width, geom.height), geom.fx, geom.cx, geom.cy, input_size)
    return geom, sv


def random_table_points(rng, n, margin=config.TABLE_MARGIN, z_range=TARGET_HEIGHT_RANGE):
    x = rng.uniform(config.TABLE_X[0] + margin, config.TABLE_X[1] - margin, n)
    y = rng.uniform(config.TABLE_Y[0] + margin, config.TABLE_Y[1] - margin, n)
    z = rng.uniform(*z_range, n) if z_range is not None else np.zeros(n)
    return np.stack([x, y, z], axis=1)


def random_start_gazes(rng, n, geom, sv, vergence_noise=START_VERGENCE_NOISE):
    """Gazes fixating random points of the table top, vergence perturbed."""
    pan, tilt, verg = geom.gaze_at(random_table_points(rng, n, margin=0.0, z_range=None))
    verg = sv.clamp(verg + rng.uniform(-vergence_noise, vergence_noise, n))
    return pan, tilt, verg


def target_view(geom, sv, points, pan, tilt, vergence):
    """Camera and input-image coordinates of targets, and whether they are in both input images."""
    left, zl = geom.project(points, pan, tilt, 'left')
    right, zr = geom.project(points, pan, tilt, 'right')
    xl, xr, yl, yr = sv.to_input(left, right, vergence)
    w, h = sv.input_size
    visible = ((zl > 0) & (zr > 0) & (xl >= 0) & (xl < w) & (xr >= 0) & (xr < w)
               & (yl >= 0) & (yl < h) & (yr >= 0) & (yr < h))
    return left, right, (xl, xr, yl, yr), visible


def centre_distances(sv, coords):
    xl, xr, yl, yr = coords
    c = sv.centre
    return np.hypot(xl - c[0], yl - c[1]), np.hypot(xr - c[0], yr - c[1])


def _draw_starts(rng, n, geom, sv):
    """n start situations (gaze + target in both input images)."""
    out = []
    need = n
    while need > 0:
        m = 2 * need + 16
        pan, tilt, verg = random_start_gazes(rng, m, geom, sv)
        points = random_table_points(rng, m)
        _, _, coords, visible = target_view(geom, sv, points, pan, tilt, verg)
        idx = np.flatnonzero(visible)[:need]
        out.append((pan[idx], tilt[idx], verg[idx], points[idx]))
        need -= len(idx)
    return tuple(np.concatenate([o[i] for o in out]) for i in range(4))


def evaluate_movements(geom, sv, points, pan, tilt, verg, dpan, dtilt, dverg):
    """Execute movements geometrically; returns (accepted mask, X, Y) for all of them."""
    _, _, before, visible_before = target_view(geom, sv, points, pan, tilt, verg)
    pan1, tilt1 = clip_gaze(pan + dpan, tilt + dtilt)
    verg1 = sv.clamp(verg + dverg)
    left1, right1, after, visible_after = target_view(geom, sv, points, pan1, tilt1, verg1)
    dl0, dr0 = centre_distances(sv, before)
    dl1, dr1 = centre_distances(sv, after)
    accepted = visible_before & visible_after & (dl1 < dl0) & (dr1 < dr0)
    X = controller_inputs(pan, tilt, verg, *before)
    Y = np.stack([pan1 - pan, tilt1 - tilt, sv.optimum_vergence(left1, right1) - verg], axis=1)
    return accepted, X, Y


def collect_geometric(movements, seed=0, controller=None, noise=1.5, noise_floor=(0.01, 0.01, 0.004),
                      movement_range=MOVEMENT_RANGE, batch=50000, stream='train', progress=True,
                      image_size=config.IMAGE_SIZE, input_size=INPUT_SIZE):
    """Collect accepted samples from ``movements`` random movements (geometric path).

    Without ``controller`` the movements are uniform in +-``movement_range``;
    with one (refinement) they are its command plus uniform noise of
    half-width ``noise`` x |command| + ``noise_floor`` (pan and tilt share
    the norm of their command).
    """
    geom, sv = make_geometry(image_size, input_size)
    rng = generator(seed, stream)

    def one_batch(n):
        pan, tilt, verg, points = _draw_starts(rng, n, geom, sv)
        command = None
        if controller is not None:
            _, _, before, _ = target_view(geom, sv, points, pan, tilt, verg)
            command = controller.saccade(pan, tilt, verg, *before)
        d = _draw_movements(rng, n, command, movement_range, noise, noise_floor)
        accepted, X, Y = evaluate_movements(geom, sv, points, pan, tilt, verg, d[:, 0], d[:, 1], d[:, 2])
        left, right, _, _ = target_view(geom, sv, points[accepted], pan[accepted], tilt[accepted], verg[accepted])
        return X[accepted], Y[accepted], stereo_rows(left, right)
    return _collect(movements, batch, 'movements', progress, one_batch)


def stereo_rows(left, right):
    """(n, 3): left x, left y and right y of the target in the camera images."""
    return np.stack([left[:, 0], left[:, 1], right[:, 1]], axis=1)


def _draw_movements(rng, n, command, movement_range, noise, noise_floor):
    """n movements (n, 3): uniform in +-``movement_range``, or (refinement) ``command`` (cp, ct, cv) plus uniform
    noise of half-width ``noise`` x |command| + ``noise_floor`` (pan and tilt share the norm of theirs)."""
    if command is None:
        return rng.uniform(-1.0, 1.0, (n, 3)) * np.asarray(movement_range)
    cp, ct, cv = command
    a_pt = noise * np.hypot(cp, ct)
    half = np.stack([a_pt + noise_floor[0], a_pt + noise_floor[1], noise * np.abs(cv) + noise_floor[2]], 1)
    return np.stack([cp, ct, cv], 1) + rng.uniform(-1.0, 1.0, (n, 3)) * half


def _collect(movements, batch, desc, progress, one_batch):
    """The accepted samples of ``movements`` movements made ``batch`` at a time by ``one_batch(n)`` -> (X, Y,
    stereo rows)."""
    Xs, Ys, Rs = [], [], []
    start = time.perf_counter()
    done = 0
    bar = tqdm(total=int(movements), desc=desc, unit='mv', disable=not progress, mininterval=0.5)
    while done < movements:
        n = min(batch, int(movements) - done)
        X, Y, rows = one_batch(n)
        Xs.append(X)
        Ys.append(Y)
        Rs.append(rows)
        done += n
        bar.update(n)
        bar.set_postfix(accepted=sum(len(x) for x in Xs))
    bar.close()
    X = np.concatenate(Xs) if Xs else np.zeros((0, 6))
    Y = np.concatenate(Ys) if Ys else np.zeros((0, 3))
    rows = np.concatenate(Rs) if Rs else np.zeros((0, 3))
    return {'X': X, 'Y': Y, 'stereo_rows': rows, 'movements': int(movements), 'seconds': time.perf_counter() - start}


def collect_sensor(movements, robot_seed, seed=0, controller=None, noise=1.5, noise_floor=(0.01, 0.01, 0.004),
                   movement_range=MOVEMENT_RANGE, batch=50000, stream='train', progress=True,
                   image_size=config.IMAGE_SIZE, input_size=INPUT_SIZE, sensor=None):
    """:func:`collect_geometric`'s movements on the true robot ``robot_seed``, sensed through the simulator's
    fast sensor mode (eyehand_sim.fast_sensor): the head is commanded through its backlash and motor error,
    the learner is given the encoders' pan/tilt and the target centres the vision pipeline would report
    (true cameras, the pipeline's centroid error and losses). A sample is (inputs from the reported pan/tilt
    and the measured centres before) -> (the commanded change of pan and tilt, optimum vergence after the
    movement from the measured centres - vergence before), kept iff the measured target moved towards the
    centre of both input images. The start gaze is the experimenter's (the nominal gaze at a table point)."""
    from eyehand_sim.fast_sensor import FastSensor
    geom, sv = make_geometry(image_size, input_size)
    sensor = FastSensor(robot_seed, image_size, seed=seed) if sensor is None else sensor
    rng = generator(seed, stream)
    w, h = sv.input_size

    def view(points, physical, verg):
        left, right, seen = sensor.observe(points, physical)
        coords = sv.to_input(left, right, verg)
        inside = seen & np.all([(c >= 0) & (c < lim) for c, lim in zip(coords, (w, w, h, h))], axis=0)
        return left, right, coords, inside

    def starts(n):
        """n start situations with the target seen in both input images (as _draw_starts)."""
        parts, need = [], n
        while need > 0:
            m = 2 * need + 16
            pan, tilt, verg = random_start_gazes(rng, m, geom, sv)
            points = random_table_points(rng, m)
            c0 = np.stack([pan, tilt], axis=1)
            play, physical = sensor.settle(c0)
            left, right, before, seen = view(points, physical, verg)
            idx = np.flatnonzero(seen)[:need]
            parts.append((c0[idx], verg[idx], points[idx], play[idx], np.stack(before, axis=1)[idx],
                          stereo_rows(left, right)[idx]))
            need -= len(idx)
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(6))

    def one_batch(n):
        c0, verg, points, play, before, rows = starts(n)
        before = tuple(before.T)
        r0 = sensor.read(c0)
        command = None if controller is None else controller.saccade(r0[:, 0], r0[:, 1], verg, *before)
        d = _draw_movements(rng, n, command, movement_range, noise, noise_floor)
        c1 = np.stack(clip_gaze(c0[:, 0] + d[:, 0], c0[:, 1] + d[:, 1]), axis=1)
        verg1 = sv.clamp(verg + d[:, 2])
        _, physical1 = sensor.move(play, c1)
        left1, right1, after, seen_after = view(points, physical1, verg1)
        dl0, dr0 = centre_distances(sv, before)
        dl1, dr1 = centre_distances(sv, after)
        with np.errstate(invalid='ignore'):
            accepted = seen_after & (dl1 < dl0) & (dr1 < dr0)   # seen before: every start is
        X = controller_inputs(r0[:, 0], r0[:, 1], verg, *before)
        Y = np.stack([c1[:, 0] - c0[:, 0], c1[:, 1] - c0[:, 1], sv.optimum_vergence(left1, right1) - verg], axis=1)
        return X[accepted], Y[accepted], rows[accepted]
    return _collect(movements, batch, f'movements (robot {sensor.robot.name})', progress, one_batch)


def save_samples(path, samples, **meta):
    if 'stereo_rows' in samples:
        meta['stereo_rows'] = samples['stereo_rows']
    return save_npz(path, KIND, VERSION, X=samples['X'], Y=samples['Y'], movements=np.asarray(samples['movements']),
                    **{k: np.asarray(v) for k, v in meta.items()})


def load_samples(path):
    return load_npz(path, KIND, VERSION, required=('X', 'Y', 'movements'))

