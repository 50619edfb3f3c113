"""Poses of the World's bodies: quaternions and yaw, 4 x 4 pose matrices, and where a held brick sits in the grasp
frame."""
import math

import numpy as np
import pybullet as pb

from eyehand_description import config, joints
from . import robot_model


def yaw_quaternion(yaw):
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_of(R):
    """xyzw quaternion of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        w = math.sqrt(1.0 + t) / 2.0
        return ((R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w)
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    r = math.sqrt(max(0.0, 1.0 + R[i, i] - R[j, j] - R[k, k]))
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = r / 2.0
    q[j] = (R[j, i] + R[i, j]) / (2 * r)
    q[k] = (R[k, i] + R[i, k]) / (2 * r)
    q[3] = (R[k, j] - R[j, k]) / (2 * r)
    return tuple(q)


def pose_matrix(position, quaternion):
    T = np.eye(4)
    T[:3, :3] = np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    T[:3, 3] = position
    return T


def yaw_of(quaternion):
    x, y, z, w = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def checked_posture(q):
    q = np.asarray(q, dtype=float).reshape(6)
    if not joints.within_limits(q):
        raise ValueError(f'target posture {np.round(q, 4).tolist()} is outside the joint limits')
    return q


def held_brick_in_grasp_frame():
    # grasp frame -> a brick held as grasped: the brick lying on the table under the nominal grasp of it
    held = np.eye(4)
    held[:3, :3] = pose_matrix([0, 0, 0], yaw_quaternion(math.pi / 2))[:3, :3]
    held[2, 3] = config.BRICK_SIZE[2] / 2
    return np.linalg.inv(robot_model.grasp_pose((0.0, 0.0, config.BRICK_GRASP_Z), 0.0)) @ held


GRASP_FROM_HELD_BRICK = held_brick_in_grasp_frame()
