import math

import numpy as np
import pytest

from eyehand_experiments.graspability import GraspabilityModel, boxes_intersect, orientation_error
from eyehand_description import config
from eyehand_sim import robot_model as rm

BRICK_Z = config.BRICK_SIZE[2] / 2


def _pose(dx=0.0, dy=0.0, dz=0.0, dyaw=0.0, yaw=0.3, xy=(0.05, -0.2)):
    """Gripper pose relative to the ideal grasp of a brick whose long axis is across the closing axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    offset = dx * np.array([c, s]) + dy * np.array([-s, c])  # dx along the closing axis
    return rm.grasp_pose((xy[0] + offset[0], xy[1] + offset[1], config.BRICK_GRASP_Z + dz), yaw + dyaw)


def _check(T, yaw=0.3, xy=(0.05, -0.2)):
    return GraspabilityModel().criteria(T, (xy[0], xy[1], BRICK_Z), yaw + math.pi / 2)


def test_ideal_grasp_and_small_errors_are_graspable():
    assert all(_check(_pose()))
    # the 40 mm gripper leaves 8 mm a side for the 24 mm brick: 4 mm across and 3 deg (37 mm x sin 3 deg = 2 mm
    # more at the brick's ends) still clear it
    assert all(_check(_pose(dx=0.004, dy=0.01, dz=0.003, dyaw=math.radians(3))))
    assert not all(_check(_pose(dx=0.008, dy=0.01, dz=0.003, dyaw=math.radians(8))))   # cleared by the 60 mm one


def test_fingers_landing_on_the_brick_are_not_clear():
    clear, between, contact = _check(_pose(dx=0.025))
    assert not clear
    clear, _, _ = _check(_pose(dyaw=math.radians(90)))  # closing along the 74 mm length, opening 40 mm
    assert not clear


def test_brick_beside_the_closing_line_is_not_between():
    clear, between, contact = _check(_pose(dy=0.05))
    assert clear and not between


def test_contact_height():
    assert not _check(_pose(dz=0.02))[2]       # pads mostly above the brick
    assert not _check(_pose(dz=-0.006))[2]     # fingertips below the table top


def test_graspable_from_ik_solutions():
    for q in rm.inverse_kinematics_down((0.1, -0.25, config.BRICK_GRASP_Z), 1.0):
        assert GraspabilityModel().graspable(rm.forward_kinematics(q), (0.1, -0.25, BRICK_Z), 1.0 + math.pi / 2)


def test_box_intersection_and_orientation_error():
    eye = np.eye(3)
    a = (np.zeros(3), eye, np.ones(3))
    assert boxes_intersect(a, (np.array([1.9, 0, 0]), eye, np.ones(3)))
    assert not boxes_intersect(a, (np.array([2.1, 0, 0]), eye, np.ones(3)))
    r = math.radians(45)
    rot = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    # a rotated unit cube at 2.3 reaches 1 + sqrt(2) > 2.3 - 1 ... its corner at 2.3 - sqrt(2) = 0.886 < 1
    assert boxes_intersect(a, (np.array([2.3, 0, 0]), rot, np.ones(3)))
    assert not boxes_intersect(a, (np.array([2.5, 0, 0]), rot, np.ones(3)))
    assert orientation_error(math.radians(179), math.radians(1)) == pytest.approx(math.radians(2))
    assert orientation_error(math.radians(90), 0.0) == pytest.approx(math.radians(90))
