"""The simulator's fast sensor mode: what the vision pipeline would report about a target, without rendering.

Rendering the paper's 350,000 training movements takes about 10 hours on
2 cores (about 10 movements a second). This mode gives, for batches of
movements at once, what the learner would get from the true robot:

- the head moved by commands through its backlash and motor error
  (``TrueRobot.head_move``, the model the World uses) and the encoders'
  reading (the command at rest, plus reading noise);
- the target's centre in each camera image, seen by the true cameras where
  the head really is, plus the vision pipeline's centroid error, or lost
  where the pipeline loses it.

Both are drawn per observation from where the target is in the true images
(docs/fast_sensor.md has the measurement and the check):

- **losses near an image border**: the template of the re-identification
  must fit in the image and the blob is cut, so a target whose centre is
  within a few px of the nearest border of either image is mostly lost
  (:data:`EDGE_LOSS`, a logistic curve in that distance);
- **the rows**: the rendered collection's vision accepts a left/right pair
  only if their rows differ by at most :data:`ROW_TOLERANCE_PX` (the
  re-identification's tolerance for a true robot's cameras before their
  vertical disparity is learned, 14 px: the true robots' cameras differ by
  up to 10-13 px). A pair beyond it would be lost (:data:`ROW_LOSS`, a
  logistic curve in the true row difference: none measured, no rendered
  target came near it) or, when found, have the right image's centre on the
  last allowed row (the row difference clipped to within
  :data:`ROW_CLIP_PX` of the tolerance);
- a small rate of losses anywhere (:data:`LOST_RATE`);
- the centroid error: a bias that grows away from the principal point
  (with the camera's lens distortion), a heavy-tailed core (Student's t,
  correlated between the two images) and a share of outliers, their spread
  per bin of that image's border distance (:data:`EDGE_BINS_PX`): the error
  grows where the blob is cut.

Other objects near the target or in front of it (within 15-35 px in
either image: look-alikes of its colour, possible occluders) were measured
and did not change the loss at all (the scene keeps every pair of objects
10 mm apart), so this mode needs no scene. Plain numpy, no PyBullet.
"""
import numpy as np

from eyehand_description import config
from .true_robot import TrueRobot

# ------------------------------------------------------------------------------------------------------------
# The measured model, all in one place: 7,500 rendered random movements of the development robots 0, 1, 4, 5
# and 9 (robots 5 and 9: cameras 6-10 px apart in row; 7,357 with the target selected first, 3,184 of them
# with it in view after the movement), made with EGL by
#   scripts/measure_sensor.py --robot-seed S --movements 1500 --seed 0 --save-rendered rS_s0.npz
# and fitted by
#   scripts/measure_sensor.py --fit r0_s0.npz r1_s0.npz r4_s0.npz r5_s0.npz r9_s0.npz --json fit.json
# (copied to docs/runs/fast_sensor_fit.json)
# which prints these constants (2026-12-22, the collection's row tolerance 14 px; the tables are in
# docs/fast_sensor.md, with the check against rendering on other movements and robots). Error = the rendered
# vision core's centre minus the true projection of the object's centre, per image; its bins are that image's
# distance from the true centre to its nearest border (EDGE_BINS_PX: 0-5, 5-10, 10-20, 20-40, >40 px).
CENTROID_BIAS_PX = (0.0, -0.15)        # x, y: the blob's centre sits a little above the object's (its top face)
# The mean error grows away from the principal point: (gain + gain_k1 k1) (true px - principal point) / (W / 2)
# per coordinate, k1 the camera's lens distortion (in images 10 px or more inside; nearer, the bias alone)
CENTROID_GAIN = (0.27, 0.14)
CENTROID_GAIN_K1 = (-2.86, -3.97)
EDGE_BINS_PX = (5.0, 10.0, 20.0, 40.0)
CENTROID_NOISE_PX = (1.09, 0.60, 0.27, 0.21, 0.16)   # sd per coordinate of the errors within 2 px about their mean, per bin
CENTROID_TAIL_DF = 5.36    # their shape: Student's t, one scale per observation for both images (a hard object)
CENTROID_EYE_CORRELATION = (0.23, 0.52)   # x, y: of the left and right images' errors within 2 px
OUTLIER_SHARE = (0.7879, 0.1351, 0.0117, 0.0022, 0.006)   # errors beyond 2 px (a cut blob, part of another blob)
OUTLIER_PX = (7.3, 6.1, 8.6, 7.9, 7.9)            # their rms per coordinate (beyond 20 px: the pooled look-alikes)
EDGE_LOSS = (4.79, 1.19)   # (px, px): P(lost) = 1 / (1 + exp((d - d50) / s)), d = the smaller border distance
ROW_TOLERANCE_PX = 14.0    # eyehand_foveation.reidentification.UNCALIBRATED_ROW_TOLERANCE_PX (a test keeps them equal)
ROW_LOSS = None            # no rows' loss: no rendered target came within 0.5 px of the tolerance (the fit's
                           # form, where there were: (r50, s, top), P(lost) = top / (1 + exp(-(|r| - r50) / s)))
ROW_CLIP_PX = 0.5          # a pair found beyond the tolerance: its row difference ends up to this within it
LOST_RATE = 0.0            # losses anywhere else: none beyond what the borders explain (0 of 1,750 targets 40 px
                           # or more inside were lost)
# ------------------------------------------------------------------------------------------------------------


def _per_bin(value, name):
    out = np.broadcast_to(np.asarray(value, dtype=float), (len(EDGE_BINS_PX) + 1,)).copy()
    if np.any(out < 0):
        raise ValueError(f'{name} must be >= 0, got {value!r}')
    return out


def border_distance(uv, width, height):
    """Distance (px, ...) of pixels ``uv`` (..., 2) to the nearest border of a ``width`` x ``height`` image:
    negative outside it, NaN where ``uv`` is NaN (behind the camera)."""
    uv = np.asarray(uv, dtype=float)
    u, v = uv[..., 0], uv[..., 1]
    return np.minimum(np.minimum(u, width - u), np.minimum(v, height - v))


def logistic_loss(distance, params, rising):
    """The logistic loss curves: top / (1 + exp(-+(distance - d50) / s)), ``rising`` with distance or falling,
    ``params`` (d50, s) or (d50, s, top) (top 1 when not given); None: no loss."""
    distance = np.asarray(distance, dtype=float)
    if params is None:
        return np.zeros_like(distance)
    d50, scale, top = (tuple(float(v) for v in params) + (1.0,))[:3]
    z = (distance - d50) / scale
    with np.errstate(over='ignore'):
        return top / (1.0 + np.exp(-z if rising else z))


class FastSensor:
    """Batched head moves and target observations of the robot ``robot`` (a TrueRobot or its seed text).

    The model's parts are parameters, the measured ones by default: ``centroid_noise_px``,
    ``outlier_share`` and ``outlier_px`` one value or one per bin of :data:`EDGE_BINS_PX`; ``edge_loss`` and
    ``row_loss`` the logistic curves' (d50, s), None for none; ``lost_rate`` the losses anywhere.
    :meth:`exact` is the sensor without any error or loss beyond the image borders."""

    def __init__(self, robot, image_size=config.IMAGE_SIZE, seed=0, centroid_noise_px=CENTROID_NOISE_PX,
                 lost_rate=LOST_RATE, outlier_share=OUTLIER_SHARE, bias_px=CENTROID_BIAS_PX,
                 outlier_px=OUTLIER_PX, edge_loss=EDGE_LOSS, row_loss=ROW_LOSS,
                 row_tolerance_px=ROW_TOLERANCE_PX, row_clip_px=ROW_CLIP_PX, gain=CENTROID_GAIN,
                 gain_k1=CENTROID_GAIN_K1, tail_df=CENTROID_TAIL_DF, eye_correlation=CENTROID_EYE_CORRELATION):
        self.robot = robot if isinstance(robot, TrueRobot) else TrueRobot.parse(str(robot))
        self.head = self.robot.head(*image_size)
        self.width, self.height = (int(v) for v in image_size)
        self.rng = self.robot.noise_generator('fast_sensor', int(seed))
        self.centroid_noise_px = _per_bin(centroid_noise_px, 'centroid_noise_px')
        self.outlier_share = _per_bin(outlier_share, 'outlier_share')
        self.outlier_px = _per_bin(outlier_px, 'outlier_px')
        self.lost_rate = float(lost_rate)
        self.bias_px = np.asarray(bias_px, dtype=float)
        self.edge_loss = None if edge_loss is None else tuple(float(v) for v in edge_loss)
        self.row_loss = None if row_loss is None else tuple(float(v) for v in row_loss)
        self.row_tolerance_px = None if row_tolerance_px is None else float(row_tolerance_px)
        self.row_clip_px = float(row_clip_px)
        self.gain = np.asarray(gain, dtype=float)
        self.gain_k1 = np.asarray(gain_k1, dtype=float)
        self.tail_df = None if tail_df is None or not np.isfinite(tail_df) else float(tail_df)
        if self.tail_df is not None and self.tail_df <= 2.0:
            raise ValueError(f'tail_df must be > 2 (a finite sd) or None, got {tail_df!r}')
        self.eye_correlation = np.asarray(eye_correlation, dtype=float)
        if np.any(np.abs(self.eye_correlation) > 1.0):
            raise ValueError(f'eye_correlation must be within -1..1, got {eye_correlation!r}')
        self.k1 = tuple(float(c.k1) for c in self.robot.cameras)

    @classmethod
    def exact(cls, robot, image_size=config.IMAGE_SIZE, seed=0):
        """The true projections themselves, lost only outside an image or behind a camera."""
        return cls(robot, image_size, seed, centroid_noise_px=0.0, lost_rate=0.0, outlier_share=0.0,
                   bias_px=(0.0, 0.0), edge_loss=None, row_loss=None, row_tolerance_px=None, gain=(0.0, 0.0),
                   gain_k1=(0.0, 0.0))

    def settle(self, command):
        """The head come to rest at ``command`` (n, 2) from an unknown side: (play, physical)."""
        command = np.asarray(command, dtype=float)
        half = 0.5 * np.asarray(self.robot.backlash)
        play = command + self.rng.uniform(-1.0, 1.0, command.shape) * half
        return self.robot.head_move(play, command, self.rng)

    def move(self, play, command):
        """Commands (n, 2) from rest at ``play``: (new play, physical)."""
        return self.robot.head_move(play, command, self.rng)

    def read(self, command):
        """What the encoders report at rest after ``command`` (n, 2)."""
        command = np.asarray(command, dtype=float)
        return command + self.rng.normal(0.0, 1.0, command.shape) * self.robot.joint_noise_sd

    def true_view(self, points, physical):
        """The truth the model is drawn from: (true left px (n, 2), true right px (n, 2), border distances
        (n, 2) of left and right (px; negative outside, NaN behind))."""
        points = np.asarray(points, dtype=float)[:, None, :]
        pan, tilt = np.asarray(physical, dtype=float).T
        uvs = [self.head.project(points, pan, tilt, eye)[0][:, 0] for eye in ('left', 'right')]
        edges = np.stack([border_distance(uv, self.width, self.height) for uv in uvs], axis=1)
        return uvs[0], uvs[1], edges

    def mean_error(self, uv, k, edge):
        """The centroid error's mean (n, 2) at true pixels ``uv`` (n, 2) of camera ``k`` (0 left, 1 right) with
        border distances ``edge`` (n,): the bias, and the part growing away from the principal point where the
        blob is whole (10 px or more inside; nearer, a cut blob's centre moves inwards, measured as spread)."""
        _, cx, cy = self.head.intrinsics(('left', 'right')[k])
        rel = (np.asarray(uv, dtype=float) - (cx, cy)) / (0.5 * self.width)
        whole = (np.nan_to_num(np.asarray(edge, dtype=float), nan=-1.0) >= EDGE_BINS_PX[1])[:, None]
        return self.bias_px + np.where(whole, (self.gain + self.gain_k1 * self.k1[k]) * rel, 0.0)

    def loss_probability(self, left, right, edges):
        """P(lost) of targets in view at true pixels ``left``, ``right`` (n, 2) with border distances ``edges``
        (n, 2): the edge, the row and the anywhere losses, independent causes."""
        with np.errstate(invalid='ignore'):
            p_edge = logistic_loss(np.min(edges, axis=1), self.edge_loss, rising=False)
            p_row = logistic_loss(np.abs(right[:, 1] - left[:, 1]), self.row_loss, rising=True)
        return 1.0 - (1.0 - p_edge) * (1.0 - p_row) * (1.0 - self.lost_rate)

    def observe(self, points, physical):
        """(left px (n, 2), right px (n, 2), seen (n,)) of target points (n, 3) with the head at ``physical``
        (n, 2): the true projection plus the centroid error (bias, normal core, a share of outliers, per
        bin of the image's border distance); not seen when behind or outside a camera image or lost (near a
        border, beyond the row tolerance, anywhere)."""
        left_true, right_true, edges = self.true_view(points, physical)
        n = len(edges)
        with np.errstate(invalid='ignore'):
            inside = np.all(edges >= 0, axis=1)       # False where NaN (behind)
        seen = inside & (self.rng.uniform(size=n) >= self.loss_probability(left_true, right_true, edges))
        # the core: Student's t, one scale per observation for both images, correlated between the images
        if self.tail_df is None:
            scale = np.ones((n, 1))
        else:
            df = self.tail_df
            scale = np.sqrt((df - 2.0) / self.rng.chisquare(df, (n, 1)))
        z = self.rng.normal(0.0, 1.0, (2, n, 2))
        rho = self.eye_correlation
        z[1] = rho * z[0] + np.sqrt(1.0 - rho * rho) * z[1]
        out = []
        for k, uv in enumerate((left_true, right_true)):
            b = np.digitize(np.nan_to_num(edges[:, k], nan=-1.0), EDGE_BINS_PX)
            far = (self.rng.uniform(size=n) < self.outlier_share[b])[:, None]
            core = self.centroid_noise_px[b][:, None] * scale * z[k]
            wide = self.outlier_px[b][:, None] * self.rng.normal(0.0, 1.0, uv.shape)
            out.append(uv + self.mean_error(uv, k, edges[:, k]) + np.where(far, wide, core))
        left, right = out
        if self.row_tolerance_px is not None:
            # Found beyond the row tolerance: the right centre is the correlation peak on the last allowed row.
            diff = right[:, 1] - left[:, 1]
            limit = self.row_tolerance_px - self.row_clip_px * self.rng.uniform(size=n)
            with np.errstate(invalid='ignore'):
                over = np.abs(diff) > self.row_tolerance_px
            right[over, 1] = left[over, 1] + np.sign(diff[over]) * limit[over]
        with np.errstate(invalid='ignore'):
            for uv in (left, right):
                seen &= (uv[:, 0] >= 0) & (uv[:, 0] < self.width) & (uv[:, 1] >= 0) & (uv[:, 1] < self.height)
        return left, right, seen
