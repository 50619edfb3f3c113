"""Joint space of the nominal arm: its limits, angle wrapping and the limit check (no kinematics)."""
import math

import numpy as np

from . import config

JOINT_LIMITS = np.array(config.ARM_JOINT_LIMITS, dtype=float)  # (6, 2)
NUM_JOINTS = len(config.ARM_JOINTS)


def check_joints(q):
    q = np.asarray(q, dtype=float)
    if q.ndim not in (1, 2) or q.shape[-1] != NUM_JOINTS:
        raise ValueError(f'joint vector must have shape (6,) or (n, 6), got {q.shape}: '
                         f'{q.shape[-1] if q.ndim else 0} joints, expected {NUM_JOINTS}')
    return q


def wrap_angle(a):
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def within_limits(q, tol=1e-9):
    """True where every joint of q ((6,) or (n, 6)) lies within JOINT_LIMITS."""
    q = check_joints(q)
    ok = (q >= JOINT_LIMITS[:, 0] - tol) & (q <= JOINT_LIMITS[:, 1] + tol)
    return bool(ok.all()) if q.ndim == 1 else ok.all(axis=1)
