"""The nominal stereo-head geometry, batched: the harness's geometric collection and evaluation use it; no
learner module does.

The same pinhole model as the simulator's nominal ``StereoHead`` (checked
against it in the tests), from eyehand_description's constants, written for arrays of gazes and points at once:
pan about world z, tilt about the pan-rotated y (positive tilt looks
down), both axes through ``HEAD_PIVOT_XYZ``; two parallel cameras
``STEREO_BASELINE`` apart along the head's y axis (left eye at +y) and
``CAMERA_FORWARD_OFFSET`` in front of the pivot.
"""
import math

import numpy as np

from eyehand_description import config

EYES = ('left', 'right')


class HeadGeometry:
    def __init__(self, image_size=config.IMAGE_SIZE, hfov=config.HFOV, pivot=config.HEAD_PIVOT_XYZ,
                 baseline=config.STEREO_BASELINE, forward_offset=config.CAMERA_FORWARD_OFFSET):
        self.width, self.height = (int(v) for v in image_size)
        self.fx = self.width / 2.0 / math.tan(hfov / 2.0)
        self.fy = self.fx
        self.cx = self.width / 2.0
        self.cy = self.height / 2.0
        self.pivot = np.asarray(pivot, dtype=float)
        self.baseline = float(baseline)
        self.forward_offset = float(forward_offset)

    @classmethod
    def from_stereo_head(cls, head):
        """Take the intrinsics from a ``StereoHead`` (the simulator's camera model)."""
        geom = cls(image_size=(head.width, head.height))
        K = np.asarray(head.K, dtype=float)
        geom.fx, geom.fy, geom.cx, geom.cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        return geom

    @staticmethod
    def head_axes(pan, tilt):
        """Head forward, left, up unit vectors, each (..., 3)."""
        pan = np.asarray(pan, dtype=float)
        tilt = np.asarray(tilt, dtype=float)
        cp, sp, ct, st = np.cos(pan), np.sin(pan), np.cos(tilt), np.sin(tilt)
        forward = np.stack([cp * ct, sp * ct, -st], axis=-1)
        left = np.stack([-sp, cp, np.zeros_like(cp)], axis=-1)
        up = np.stack([cp * st, sp * st, ct], axis=-1)
        return forward, left, up

    def eye_centre(self, pan, tilt, eye):
        forward, left, _ = self.head_axes(pan, tilt)
        side = 0.5 * self.baseline if eye == 'left' else -0.5 * self.baseline
        if eye not in EYES:
            raise ValueError(f'eye must be left or right, got {eye!r}')
        return self.pivot + self.forward_offset * forward + side * left

    def project(self, points, pan, tilt, eye):
        """Pixel coordinates (..., 2) and depth (...) of world points (..., 3) for gazes (...)."""
        points = np.asarray(points, dtype=float)
        forward, left, up = self.head_axes(pan, tilt)
        d = points - self.eye_centre(pan, tilt, eye)
        z = np.sum(d * forward, axis=-1)
        x = -np.sum(d * left, axis=-1)
        y = -np.sum(d * up, axis=-1)
        with np.errstate(divide='ignore', invalid='ignore'):
            u = self.fx * x / z + self.cx
            v = self.fy * y / z + self.cy
        return np.stack([u, v], axis=-1), z

    def gaze_at(self, points):
        """(pan, tilt, vergence) that fixate world points (..., 3): the cyclopean line of sight passes
        through the pivot; vergence makes the point's depth Z satisfy tan(vergence / 2) = (b / 2) / Z."""
        d = np.asarray(points, dtype=float) - self.pivot
        pan = np.arctan2(d[..., 1], d[..., 0])
        tilt = np.arctan2(-d[..., 2], np.hypot(d[..., 0], d[..., 1]))
        depth = np.linalg.norm(d, axis=-1) - self.forward_offset
        vergence = 2.0 * np.arctan(0.5 * self.baseline / depth)
        return pan, tilt, vergence

    def triangulate(self, left_xy, right_xy, pan, tilt):
        """World point seen at ``left_xy`` and ``right_xy`` (parallel cameras: depth from the disparity)."""
        left_xy = np.asarray(left_xy, dtype=float)
        right_xy = np.asarray(right_xy, dtype=float)
        disparity = np.maximum(left_xy[..., 0] - right_xy[..., 0], 1e-3)
        z = self.fx * self.baseline / disparity
        x = (0.5 * (left_xy[..., 0] + right_xy[..., 0]) - self.cx) / self.fx * z
        y = (0.5 * (left_xy[..., 1] + right_xy[..., 1]) - self.cy) / self.fy * z
        forward, left, up = self.head_axes(pan, tilt)
        centre = self.pivot + self.forward_offset * forward
        return centre + z[..., None] * forward - x[..., None] * left - y[..., None] * up
