"""Geometric model of the pan-tilt stereo head: intrinsics, extrinsics as a
function of pan and tilt, projection and back-projection.

Plain numpy, no ROS and no PyBullet. The renderer builds its view and
projection matrices from this model (``view_matrix``, ``projection_matrix``),
so rendered images and projected points agree by construction; data
collection uses the geometric path for speed.

Pixel convention: (u, v) with u to the right, v down, origin at the top-left
corner of the top-left pixel, so the centre of pixel (column i, row j) is
(i + 0.5, j + 0.5) and the image spans [0, width] x [0, height]. ROS
CameraInfo and OpenCV put the origin at the centre of that pixel instead:
``K_pixel_centre`` (= K with cx, cy reduced by 0.5) is the matrix for them.

Frames: ``camera_pose`` is world_from_camera for the optical frame (z
forward, x right, y down). The head frame is world_from_head = Trans(pivot)
Rz(pan) Ry(tilt) (x forward along the cyclopean line of sight, y left, z up);
the left eye sits at +baseline/2 on the head's y axis.

Calibration: a head built with ``calibration`` ({eye: EyeCalibration}) is
a real head that differs from the design: per eye a rotation offset of the
optical frame, a focal scale and a principal-point offset (given in pixels
at REFERENCE_SIZE, scaled with the image size), and its own ``baseline``.
Without it the head is exactly the nominal design. ``focal_px``, ``cx``,
``cy`` and ``K`` are always the design's (nominal) values; ``intrinsics``,
``project``, ``back_project``, ``camera_rotation``, ``camera_pose``,
``view_matrix`` and ``projection_matrix(..., eye=...)`` use each eye's own.
"""
import dataclasses
import math

import numpy as np

from eyehand_description import config

EYES = ('left', 'right')
# head (x forward, y left, z up) from optical (x right, y down, z forward)
_HEAD_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


REFERENCE_SIZE = tuple(config.IMAGE_SIZE)   # the image size principal-point offsets are given at


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


@dataclasses.dataclass(frozen=True)
class EyeCalibration:
    """How one real camera differs from the design.

    ``rotation`` (yaw, pitch, roll) rad: the true optical frame is the
    nominal one turned by Ry(yaw) Rx(pitch) Rz(roll) about its own axes
    (optical frame: x right, y down, z forward; positive yaw turns the line
    of sight to the right, positive pitch turns it up, roll turns the image
    about the line of sight). ``focal_scale``: true focal length / nominal.
    ``principal_offset`` (du, dv) px at REFERENCE_SIZE: where the principal
    point sits relative to the image centre (scaled with the image size).
    ``k1``: radial lens distortion about the principal point, in normalised
    image coordinates (x, y = X / Z, Y / Z): a point at radius r is imaged
    at r (1 + k1 r^2) (negative: barrel).
    """

    rotation: tuple = (0.0, 0.0, 0.0)
    focal_scale: float = 1.0
    principal_offset: tuple = (0.0, 0.0)
    k1: float = 0.0

    def rotation_matrix(self):
        """nominal_optical_from_true_optical (3, 3)."""
        yaw, pitch, roll = (float(v) for v in self.rotation)
        return _rot(1, yaw) @ _rot(0, pitch) @ _rot(2, roll)


def head_rotation(pan, tilt):
    """world_from_head rotation Rz(pan) Ry(tilt); broadcasts over arrays."""
    pan, tilt = np.broadcast_arrays(np.asarray(pan, dtype=float), np.asarray(tilt, dtype=float))
    cp, sp, ct, st = np.cos(pan), np.sin(pan), np.cos(tilt), np.sin(tilt)
    R = np.empty(pan.shape + (3, 3))
    R[..., 0, 0] = cp * ct
    R[..., 0, 1] = -sp
    R[..., 0, 2] = cp * st
    R[..., 1, 0] = sp * ct
    R[..., 1, 1] = cp
    R[..., 1, 2] = sp * st
    R[..., 2, 0] = -st
    R[..., 2, 1] = 0.0
    R[..., 2, 2] = ct
    return R


class StereoHead:
    """The two parallel cameras on the pan-tilt unit.

    Parameters
    ----------
    width, height : int
        Image size in pixels (default ``config.IMAGE_SIZE``).
    hfov : float
        Horizontal field of view in rad (default ``config.HFOV``); the
        vertical one follows from square pixels.
    """

    def __init__(self, width=None, height=None, hfov=None, baseline=None, pivot=None, forward_offset=None,
                 calibration=None):
        self.width = int(config.IMAGE_SIZE[0] if width is None else width)
        self.height = int(config.IMAGE_SIZE[1] if height is None else height)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f'image size must be positive, got {self.width} x {self.height}')
        self.hfov = float(config.HFOV if hfov is None else hfov)
        if not 0.0 < self.hfov < math.pi:
            raise ValueError(f'hfov must be in (0, pi) rad, got {self.hfov}')
        self.baseline = float(config.STEREO_BASELINE if baseline is None else baseline)
        self.pivot = np.array(config.HEAD_PIVOT_XYZ if pivot is None else pivot, dtype=float)
        self.forward_offset = float(config.CAMERA_FORWARD_OFFSET if forward_offset is None else forward_offset)
        self.focal_px = (self.width / 2.0) / math.tan(self.hfov / 2.0)
        self.vfov = 2.0 * math.atan((self.height / 2.0) / self.focal_px)
        self.cx = self.width / 2.0
        self.cy = self.height / 2.0
        self.K = np.array([[self.focal_px, 0.0, self.cx], [0.0, self.focal_px, self.cy], [0.0, 0.0, 1.0]])
        self.K_pixel_centre = self.K - np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0]])
        self.calibration = None
        if calibration is not None:
            unknown = set(calibration) - set(EYES)
            if unknown:
                raise ValueError(f"calibration eyes must be 'left' and 'right', got {sorted(unknown)}")
            self.calibration = {e: calibration.get(e, EyeCalibration()) for e in EYES}
        self._intrinsics, self._offsets, self._k1 = {}, {}, {}
        for e in EYES:
            c = None if self.calibration is None else self.calibration[e]
            self._k1[e] = 0.0 if c is None else float(c.k1)
            if c is None:
                self._intrinsics[e] = (self.focal_px, self.cx, self.cy)
                self._offsets[e] = None
            else:
                du, dv = (float(v) for v in c.principal_offset)
                self._intrinsics[e] = (self.focal_px * float(c.focal_scale),
                                       self.cx + du * self.width / REFERENCE_SIZE[0],
                                       self.cy + dv * self.height / REFERENCE_SIZE[1])
                self._offsets[e] = c.rotation_matrix()

    @property
    def is_nominal(self):
        """True for the design head (no calibration)."""
        return self.calibration is None

    def with_size(self, width, height):
        """The same head rendering at another resolution (same field of view and calibration)."""
        return StereoHead(width, height, self.hfov, self.baseline, self.pivot, self.forward_offset, self.calibration)

    def intrinsics(self, eye='left'):
        """(focal length px, cx, cy) of one eye (this module's pixel convention)."""
        self._eye_offset(eye)
        return self._intrinsics[eye]

    def _eye_offset(self, eye):
        if eye not in EYES:
            raise ValueError(f"eye must be 'left' or 'right', got {eye!r}")
        side = 0.5 * self.baseline if eye == 'left' else -0.5 * self.baseline
        return np.array([self.forward_offset, side, 0.0])

    def camera_centre(self, pan, tilt, eye='left'):
        """Optical centre(s) in the world, shape broadcast(pan, tilt) + (3,)."""
        return self.pivot + head_rotation(pan, tilt) @ self._eye_offset(eye)

    def camera_rotation(self, pan, tilt, eye='left'):
        """world_from_optical rotation of ``eye`` (the nominal eyes are parallel)."""
        self._eye_offset(eye)
        R = head_rotation(pan, tilt) @ _HEAD_FROM_OPTICAL
        offset = self._offsets[eye]
        return R if offset is None else R @ offset

    def camera_pose(self, pan, tilt, eye='left'):
        """world_from_camera (optical frame), (4, 4) or broadcast(pan, tilt) + (4, 4)."""
        R = self.camera_rotation(pan, tilt, eye)
        T = np.zeros(R.shape[:-2] + (4, 4))
        T[..., :3, :3] = R
        T[..., :3, 3] = self.camera_centre(pan, tilt, eye)
        T[..., 3, 3] = 1.0
        return T

    def project(self, points, pan, tilt, eye='left'):
        """Pixels (..., n, 2) of world points (n, 3) and a mask (..., n) of points
        in front of the camera. Points behind it get NaN pixels.

        pan and tilt may be arrays (shape S); points broadcast against
        S + (n, 3), so one call projects many points for many gaze angles.
        """
        points = np.asarray(points, dtype=float)
        if points.ndim < 1 or points.shape[-1] != 3:
            raise ValueError(f'points must have shape (n, 3), got {points.shape}')
        R = self.camera_rotation(pan, tilt, eye)
        c = self.camera_centre(pan, tilt, eye)
        f, cx, cy = self._intrinsics[eye]
        rel = points - c[..., None, :]
        cam = np.einsum('...ji,...nj->...ni', R, rel)
        z = cam[..., 2]
        front = z > 1e-9
        with np.errstate(divide='ignore', invalid='ignore'):
            zs = np.where(front, z, np.nan)
            x, y = cam[..., 0] / zs, cam[..., 1] / zs
            k1 = self._k1[eye]
            if k1:
                radial = 1.0 + k1 * (x * x + y * y)
                x, y = x * radial, y * radial
            uv = np.stack([f * x + cx, f * y + cy], axis=-1)
        return uv, front

    def undistorted(self, pixels, eye='left'):
        """Where pixels (..., 2) of ``eye``'s image would be without its lens distortion (the pinhole image the
        renderer makes; fixed-point iteration, exact to well under 1e-6 px for |k1| <= 0.1 in the image)."""
        pixels = np.asarray(pixels, dtype=float)
        k1 = self._k1[eye]
        if not k1:
            return pixels
        f, cx, cy = self._intrinsics[eye]
        xd, yd = (pixels[..., 0] - cx) / f, (pixels[..., 1] - cy) / f
        x, y = xd, yd
        for _ in range(20):
            radial = 1.0 + k1 * (x * x + y * y)
            x, y = xd / radial, yd / radial
        return np.stack([f * x + cx, f * y + cy], axis=-1)

    def in_image(self, pixels):
        """True where pixel coordinates fall inside the image."""
        p = np.asarray(pixels, dtype=float)
        with np.errstate(invalid='ignore'):
            return (p[..., 0] >= 0) & (p[..., 0] < self.width) & (p[..., 1] >= 0) & (p[..., 1] < self.height)

    def back_project(self, pixels, pan, tilt, eye='left'):
        """Rays through pixels (n, 2): (origins (n, 3), unit directions (n, 3)) in the world."""
        pixels = np.asarray(pixels, dtype=float)
        if pixels.ndim < 1 or pixels.shape[-1] != 2:
            raise ValueError(f'pixels must have shape (n, 2), got {pixels.shape}')
        self._eye_offset(eye)
        pixels = self.undistorted(pixels, eye)
        f, cx, cy = self._intrinsics[eye]
        rays = np.stack([(pixels[..., 0] - cx) / f,
                         (pixels[..., 1] - cy) / f,
                         np.ones(pixels.shape[:-1])], axis=-1)
        R = self.camera_rotation(pan, tilt, eye)
        d = np.einsum('...ij,...nj->...ni', R, rays)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        origins = np.broadcast_to(self.camera_centre(pan, tilt, eye)[..., None, :], d.shape).copy()
        return origins, d

    def gaze_at(self, point):
        """(pan, tilt, vergence) putting ``point`` on the cyclopean line of sight
        (midway between the cameras; it passes through the pivot).

        vergence is the angle between the two eyes' lines of sight to the
        point, in rad. pan and tilt are not clamped to the unit's limits.
        """
        p = np.asarray(point, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValueError(f'point must have 3 coordinates, got shape {p.shape}')
        d = p - self.pivot
        pan = np.arctan2(d[..., 1], d[..., 0])
        tilt = np.arctan2(-d[..., 2], np.hypot(d[..., 0], d[..., 1]))
        to_left = p - self.camera_centre(pan, tilt, 'left')
        to_right = p - self.camera_centre(pan, tilt, 'right')
        cos = np.sum(to_left * to_right, axis=-1) / (np.linalg.norm(to_left, axis=-1) * np.linalg.norm(to_right, axis=-1))
        vergence = np.arccos(np.clip(cos, -1.0, 1.0))
        if np.ndim(pan) == 0:
            return float(pan), float(tilt), float(vergence)
        return pan, tilt, vergence

    def view_matrix(self, pan, tilt, eye='left'):
        """PyBullet/OpenGL view matrix (16 floats, column-major)."""
        T = self.camera_pose(float(pan), float(tilt), eye)
        world_from_gl = T.copy()
        world_from_gl[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # OpenGL camera looks along -z, y up
        return tuple(np.linalg.inv(world_from_gl).T.reshape(-1))

    def projection_matrix(self, near=None, far=None, sample_offset=(0.0, 0.0), eye=None):
        """PyBullet/OpenGL projection matrix (16 floats, column-major) for K
        (``eye`` None: the design's K; 'left' or 'right': that eye's own).

        ``sample_offset`` (px) is where a renderer samples pixel (i, j)
        relative to its centre (i + 0.5, j + 0.5) for a frustum built from
        K; the principal point is moved by it so that each pixel shows the
        ray through its centre (``config.TINY_RENDERER_SAMPLE_OFFSET``).
        """
        n = config.NEAR_CLIP if near is None else float(near)
        f = config.FAR_CLIP if far is None else float(far)
        focal, cx, cy = (self.focal_px, self.cx, self.cy) if eye is None else self.intrinsics(eye)
        cx = cx + float(sample_offset[0])
        cy = cy + float(sample_offset[1])
        P = np.array([
            [2.0 * focal / self.width, 0.0, 1.0 - 2.0 * cx / self.width, 0.0],
            [0.0, 2.0 * focal / self.height, 2.0 * cy / self.height - 1.0, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0]])
        return tuple(P.T.reshape(-1))

    def camera_info(self, eye='left'):
        """sensor_msgs/CameraInfo fields (ROS pixel-centre convention): a dict with
        width, height, distortion_model, d, k (9), r (9), p (12); the right
        camera's p carries Tx = -fx * baseline as for a rectified stereo pair.
        Always the design's K and baseline: for a calibrated head this is the
        calibration its owner would publish, not the truth."""
        self._eye_offset(eye)
        K = self.K_pixel_centre
        P = np.zeros((3, 4))
        P[:, :3] = K
        if eye == 'right':
            P[0, 3] = -self.focal_px * (config.STEREO_BASELINE if self.calibration is not None else self.baseline)
        return {'width': self.width, 'height': self.height, 'distortion_model': 'plumb_bob',
                'd': [0.0] * 5, 'k': K.reshape(-1).tolist(), 'r': np.eye(3).reshape(-1).tolist(),
                'p': P.reshape(-1).tolist()}
