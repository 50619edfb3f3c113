"""Geometric model of brick and gripper fingers: would this grasp posture hold the brick?

The gripper pose comes from forward kinematics of the grasp posture
(``world_from_grasp``: x = finger-closing axis, y = finger width, z =
approach).  Fingers and brick are boxes with the sizes of
:mod:`eyehand_description.config`: each open finger pad is FINGER_THICKNESS along x
with its inner face GRIPPER_OPEN from the grasp point, FINGER_WIDTH along y,
and spans FINGER_PAD_LENGTH along z centred on the grasp point (the pad
region; the finger continues FINGER_LENGTH - pad back towards the palm).  The
brick lies flat on the table.  A trial is **graspable** when all of:

1. *fingers clear the brick when closing*: neither open finger (its whole
   length) intersects the brick, so the gripper can come down around it;
2. *the brick lies between the fingers*: the closing line through the two
   pad centres passes through the brick, so closing both fingers squeezes
   it from opposite sides;
3. *contact height within the fingers*: the vertical overlap of the pads
   and the brick is at least ``min_contact_m`` (default 8 mm, a third of
   the pad), and no fingertip is below the table top (z < -``table_tolerance_m``).

Box intersection is decided exactly by the separating-axis theorem.
"""
import math

import numpy as np

from eyehand_description import config

BRICK_SIZE = np.array(config.BRICK_SIZE, dtype=float)


def brick_yaw_for_grasp_yaw(grasp_yaw):
    """The brick's long axis is across the finger-closing axis."""
    return grasp_yaw + math.pi / 2


def orientation_error(yaw_a, yaw_b):
    """Absolute yaw difference modulo the brick's 180 deg symmetry, in [0, pi/2]."""
    d = (np.asarray(yaw_a, dtype=float) - np.asarray(yaw_b, dtype=float)) % math.pi
    return np.minimum(d, math.pi - d)


def _box(centre, rotation, half_size):
    return np.asarray(centre, dtype=float), np.asarray(rotation, dtype=float), np.asarray(half_size, dtype=float)


def boxes_intersect(a, b, eps=1e-12):
    """Separating-axis test for two oriented boxes (centre, rotation 3x3 with box axes as columns, half sizes)."""
    ca, Ra, ha = a
    cb, Rb, hb = b
    axes = [Ra[:, i] for i in range(3)] + [Rb[:, i] for i in range(3)]
    for i in range(3):
        for j in range(3):
            cross = np.cross(Ra[:, i], Rb[:, j])
            n = np.linalg.norm(cross)
            if n > 1e-9:
                axes.append(cross / n)
    t = cb - ca
    for axis in axes:
        ra = np.sum(ha * np.abs(Ra.T @ axis))
        rb = np.sum(hb * np.abs(Rb.T @ axis))
        if abs(t @ axis) > ra + rb + eps:
            return False
    return True


def _segment_hits_box(p0, p1, box):
    """Does the segment p0-p1 pass through the box (slab test)?"""
    c, R, h = box
    a, b = R.T @ (p0 - c), R.T @ (p1 - c)
    d = b - a
    t0, t1 = 0.0, 1.0
    for k in range(3):
        if abs(d[k]) < 1e-15:
            if abs(a[k]) > h[k]:
                return False
            continue
        lo, hi = sorted(((-h[k] - a[k]) / d[k], (h[k] - a[k]) / d[k]))
        t0, t1 = max(t0, lo), min(t1, hi)
        if t0 > t1:
            return False
    return True


class GraspabilityModel:
    def __init__(self, opening_m=config.GRIPPER_OPEN, finger_thickness_m=config.FINGER_THICKNESS,
                 finger_width_m=config.FINGER_WIDTH, pad_length_m=config.FINGER_PAD_LENGTH,
                 finger_length_m=config.FINGER_LENGTH, brick_size_m=config.BRICK_SIZE,
                 min_contact_m=0.008, table_tolerance_m=0.001):
        self.opening_m = opening_m
        self.finger_thickness_m = finger_thickness_m
        self.finger_width_m = finger_width_m
        self.pad_length_m = pad_length_m
        self.finger_length_m = finger_length_m
        self.brick_size_m = brick_size_m
        self.min_contact_m = min_contact_m
        self.table_tolerance_m = table_tolerance_m

    def _fingers(self, world_from_grasp):
        R, p = world_from_grasp[:3, :3], world_from_grasp[:3, 3]
        tip = self.pad_length_m / 2  # fingertip beyond the grasp point along the approach
        half = np.array([self.finger_thickness_m / 2, self.finger_width_m / 2, self.finger_length_m / 2])
        pads = []
        fingers = []
        for side in (-1.0, 1.0):
            x = side * (self.opening_m + self.finger_thickness_m / 2)
            centre = p + R @ np.array([x, 0.0, tip - self.finger_length_m / 2])
            fingers.append(_box(centre, R, half))
            pads.append(p + R @ np.array([side * self.opening_m, 0.0, 0.0]))
        return fingers, pads

    def criteria(self, world_from_grasp, brick_xyz, brick_yaw):
        """The three criteria (clear, between, contact) for one gripper pose and brick pose."""
        T = np.asarray(world_from_grasp, dtype=float)
        c, s = math.cos(brick_yaw), math.sin(brick_yaw)
        brick = _box(brick_xyz, np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
                     np.asarray(self.brick_size_m, dtype=float) / 2)
        fingers, pads = self._fingers(T)
        clear = not any(boxes_intersect(f, brick) for f in fingers)
        between = _segment_hits_box(pads[0], pads[1], brick)
        R, p = T[:3, :3], T[:3, 3]
        # vertical extent of the pad region (the pads' corners along the approach axis)
        ends = [p + R @ np.array([0.0, 0.0, z]) for z in (-self.pad_length_m / 2, self.pad_length_m / 2)]
        pad_lo, pad_hi = min(e[2] for e in ends), max(e[2] for e in ends)
        brick_lo, brick_hi = brick[0][2] - brick[2][2], brick[0][2] + brick[2][2]
        overlap = min(pad_hi, brick_hi) - max(pad_lo, brick_lo)
        tip_z = min(f[0][2] - np.sum(f[2] * np.abs(f[1][2, :])) for f in fingers)
        contact = overlap >= self.min_contact_m and tip_z >= -self.table_tolerance_m
        return clear, between, contact

    def graspable(self, world_from_grasp, brick_xyz, brick_yaw):
        return all(self.criteria(world_from_grasp, brick_xyz, brick_yaw))
