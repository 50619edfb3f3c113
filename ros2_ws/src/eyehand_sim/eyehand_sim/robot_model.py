"""Kinematics of the arm: forward kinematics and analytic inverse kinematics.

Plain numpy, no ROS and no PyBullet. The chain is the one written in
:mod:`eyehand_description.config`; poses are 4 x 4 homogeneous ``world_from_grasp``
matrices (grasp frame: z = approach, x = finger-closing axis).

Inverse kinematics returns every solution within the joint limits, up to 8:
shoulder front/back x elbow up/down x wrist flip. Branch codes are 3-bit
integers ``4 * shoulder_back + 2 * elbow_down + wrist_flip``.
"""
import math

import numpy as np

from eyehand_description import config
from eyehand_description.joints import within_limits, wrap_angle
from eyehand_description.joints import check_joints as _check_joints
BRANCH_NAMES = tuple(f'shoulder_{"back" if b & 4 else "front"}-elbow_{"down" if b & 2 else "up"}-wrist_{"flip" if b & 1 else "noflip"}'
                     for b in range(8))

_BASE = np.array(config.ARM_BASE_XYZ, dtype=float)
_D1 = config.SHOULDER_HEIGHT
_L2 = config.UPPER_ARM_LENGTH
_L3 = config.FOREARM_LENGTH
_D6 = config.WRIST_TO_GRASP
_SHOULDER = _BASE + np.array([0.0, 0.0, _D1])
_SINGULAR = 1e-9


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(np.shape(a) + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(np.shape(a) + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 2] = s
    out[..., 2, 0] = -s
    out[..., 2, 2] = c
    out[..., 1, 1] = 1.0
    return out



def _check_pose(T):
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f'pose must be a 4 x 4 homogeneous matrix, got shape {T.shape}')
    return T



def wrist_centre(q):
    """Wrist centre position(s) for joint vector(s) q."""
    q = _check_joints(q)
    R1 = _rot_z(q[..., 0])
    up = R1 @ _rot_y(q[..., 1])
    elbow = _SHOULDER + _L2 * up[..., :, 2]
    fore = up @ _rot_y(q[..., 2])
    return elbow + _L3 * fore[..., :, 2]


def forward_kinematics(q, link_errors=None):
    """world_from_grasp for q of shape (6,) or (n, 6) -> (4, 4) or (n, 4, 4). ``link_errors`` (m: shoulder
    height, upper arm, forearm, wrist to grasp) give an arm whose lengths differ from the nominal ones (a true
    robot's, for judging results only)."""
    q = _check_joints(q)
    e1, e2, e3, e4 = (0.0,) * 4 if link_errors is None else (float(v) for v in link_errors)
    R3 = _rot_z(q[..., 0]) @ _rot_y(q[..., 1] + q[..., 2])
    R2 = _rot_z(q[..., 0]) @ _rot_y(q[..., 1])
    wrist = _SHOULDER + [0.0, 0.0, e1] + (_L2 + e2) * R2[..., :, 2] + (_L3 + e3) * R3[..., :, 2]
    R6 = R3 @ _rot_z(q[..., 3]) @ _rot_y(q[..., 4]) @ _rot_z(q[..., 5])
    T = np.zeros(q.shape[:-1] + (4, 4))
    T[..., :3, :3] = R6
    T[..., :3, 3] = wrist + (_D6 + e4) * R6[..., :, 2]
    T[..., 3, 3] = 1.0
    return T


def grasp_pose(position_xyz, yaw):
    """world_from_grasp with the gripper facing down (approach -z) and the
    finger-closing axis at angle ``yaw`` about world z."""
    p = np.asarray(position_xyz, dtype=float)
    if p.shape != (3,):
        raise ValueError(f'position must have 3 coordinates, got shape {p.shape}')
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]]
    T[:3, 3] = p
    return T


def grasp_yaw(T):
    """Yaw of the finger-closing axis about world z for a pose (any approach)."""
    T = _check_pose(T)
    return math.atan2(T[1, 0], T[0, 0])


def pose_error(T_a, T_b):
    """(position error in m, rotation angle error in rad) between poses; broadcasts."""
    T_a = np.asarray(T_a, dtype=float)
    T_b = np.asarray(T_b, dtype=float)
    dp = np.linalg.norm(T_a[..., :3, 3] - T_b[..., :3, 3], axis=-1)
    R = np.swapaxes(T_a[..., :3, :3], -1, -2) @ T_b[..., :3, :3]
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    # acos is ill-conditioned near 0; the skew part keeps small angles accurate.
    skew = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    sin = np.linalg.norm(skew, axis=-1) / 2.0
    return dp, np.arctan2(sin, np.clip(cos, -1.0, 1.0))


def _candidates(T):
    """All 8 branch solutions (before limits) as (joints (8, 6), valid (8,))."""
    R = T[:3, :3]
    wrist = T[:3, 3] - _D6 * R[:, 2]
    v = wrist - _SHOULDER
    r = math.hypot(v[0], v[1])
    h = v[2]
    dist2 = r * r + h * h
    cos3 = (dist2 - _L2 * _L2 - _L3 * _L3) / (2.0 * _L2 * _L3)
    sols = np.full((8, 6), np.nan)
    valid = np.zeros(8, dtype=bool)
    if cos3 > 1.0 + 1e-12 or cos3 < -1.0 - 1e-12:
        return sols, valid
    cos3 = min(1.0, max(-1.0, cos3))
    # On the base axis the base yaw is free; keep it at 0 (and pi).
    phi = math.atan2(v[1], v[0]) if r > _SINGULAR else 0.0
    for shoulder_back in (0, 1):
        q1 = phi + math.pi if shoulder_back else phi
        rho = -r if shoulder_back else r
        for elbow_down in (0, 1):
            # Elbow up bends the forearm "down" (q3 > 0) for a reach in front (rho > 0).
            q3 = math.acos(cos3) * (1.0 if (elbow_down == shoulder_back) else -1.0)
            q2 = math.atan2(rho, h) - math.atan2(_L3 * math.sin(q3), _L2 + _L3 * math.cos(q3))
            R03 = _rot_z(q1) @ _rot_y(q2 + q3)
            W = R03.T @ R
            s5 = math.hypot(W[0, 2], W[1, 2])
            for flip in (0, 1):
                b = 4 * shoulder_back + 2 * elbow_down + flip
                if s5 > _SINGULAR:
                    q5 = math.atan2(s5, W[2, 2])
                    q4 = math.atan2(W[1, 2], W[0, 2])
                    q6 = math.atan2(W[2, 1], -W[2, 0])
                    if flip:
                        q4, q5, q6 = q4 + math.pi, -q5, q6 + math.pi
                else:
                    if flip:
                        continue  # a wrist singularity: one representative, q4 = 0
                    q4 = 0.0
                    q5 = 0.0 if W[2, 2] > 0 else math.pi
                    q6 = math.atan2(W[1, 0], W[0, 0]) if W[2, 2] > 0 else math.atan2(W[1, 0], -W[0, 0])
                sols[b] = (q1, q2, q3, q4, q5, q6)
                valid[b] = True
    sols[valid] = wrap_angle(sols[valid])
    return sols, valid


def inverse_kinematics(T, return_branches=False, tol=1e-7):
    """Every joint solution within JOINT_LIMITS for pose ``T`` (world_from_grasp).

    Returns (k, 6), k = 0..8, in branch order; with ``return_branches`` also
    the (k,) branch codes (see BRANCH_NAMES). Coinciding solutions (at
    singular poses) are returned once.
    """
    T = _check_pose(T)
    sols, valid = _candidates(T)
    keep = []
    for b in np.flatnonzero(valid):
        q = sols[b]
        if not within_limits(q):
            continue
        if any(np.max(np.abs(wrap_angle(q - sols[k]))) < tol for k in keep):
            continue
        keep.append(b)
    out = sols[keep].reshape(-1, 6)
    if return_branches:
        return out, np.array(keep, dtype=int)
    return out


def inverse_kinematics_down(position_xyz, yaw, return_branches=False):
    """Every solution within limits for the gripper facing down at ``position_xyz``
    with finger-closing axis at ``yaw`` (the paper's grasp)."""
    return inverse_kinematics(grasp_pose(position_xyz, yaw), return_branches=return_branches)
