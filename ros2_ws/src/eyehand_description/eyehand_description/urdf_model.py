"""URDF of the arm and of the pan-tilt head, written from :mod:`eyehand_description.config`.

The package ships the result in ``eyehand_description/urdf/`` (what PyBullet and ROS
tools load); ``python -m eyehand_description.urdf_model`` rewrites those files after a
change to the config, and a test checks that they are up to date.
"""
import math
import os
import sys

from . import config

URDF_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'urdf')
ARM_URDF = os.path.join(URDF_DIR, 'eyehand_arm.urdf')
HEAD_URDF = os.path.join(URDF_DIR, 'eyehand_head.urdf')

GRASP_FRAME = 'grasp_frame'
ARM_LINKS = ('base_link', 'link_1', 'link_2', 'link_3', 'link_4', 'link_5', 'link_6')
FINGER_LINKS = ('finger_left', 'finger_right')
OPTICAL_FRAMES = ('left_camera_optical_frame', 'right_camera_optical_frame')


def _f(x):
    return f'{x:.10g}'


def _v(*xs):
    return ' '.join(_f(x) for x in xs)


def _rgba(rgba):
    return _v(*rgba)


def _geometry(kind, dims):
    if kind == 'box':
        return f'<box size="{_v(*dims)}"/>'
    if kind == 'cylinder':
        return f'<cylinder radius="{_f(dims[0])}" length="{_f(dims[1])}"/>'
    if kind == 'sphere':
        return f'<sphere radius="{_f(dims[0])}"/>'
    raise ValueError(kind)


def _box_inertia(m, sx, sy, sz):
    return m * (sy * sy + sz * sz) / 12, m * (sx * sx + sz * sz) / 12, m * (sx * sx + sy * sy) / 12


def _link(name, mass, shapes, material, com=(0.0, 0.0, 0.0), inertia=None):
    """shapes: list of (kind, dims, xyz, rpy); collision = visual."""
    if inertia is None:
        inertia = (max(mass, 1e-4) * 1e-3,) * 3
    ixx, iyy, izz = inertia
    parts = [f'  <link name="{name}">',
             f'    <inertial><origin xyz="{_v(*com)}" rpy="0 0 0"/><mass value="{_f(mass)}"/>'
             f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/></inertial>']
    for kind, dims, xyz, rpy in shapes:
        origin = f'<origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>'
        geom = _geometry(kind, dims)
        parts.append(f'    <visual>{origin}<geometry>{geom}</geometry><material name="{material}"/></visual>')
        parts.append(f'    <collision>{origin}<geometry>{geom}</geometry></collision>')
    parts.append('  </link>')
    return '\n'.join(parts)


def _joint(name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None, limits=None, effort=0.0, velocity=0.0):
    parts = [f'  <joint name="{name}" type="{kind}">', f'    <parent link="{parent}"/><child link="{child}"/>',
             f'    <origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>']
    if axis is not None:
        parts.append(f'    <axis xyz="{_v(*axis)}"/>')
    if limits is not None:
        parts.append(f'    <limit lower="{_f(limits[0])}" upper="{_f(limits[1])}" effort="{_f(effort)}" velocity="{_f(velocity)}"/>')
    parts.append('  </joint>')
    return '\n'.join(parts)


def _materials(*pairs):
    return '\n'.join(f'  <material name="{n}"><color rgba="{_rgba(c)}"/></material>' for n, c in pairs)


def arm_urdf(link_errors=(0.0, 0.0, 0.0, 0.0)):
    """The arm: pedestal, 6 revolute joints, two prismatic fingers, grasp frame. ``link_errors`` (m: shoulder
    height, upper arm, forearm, wrist to grasp) make a true arm whose lengths differ from the nominal ones."""
    r = config.ARM_LINK_RADIUS
    e1, e2, e3, e4 = (float(v) for v in link_errors)
    d1, l2, l3 = config.SHOULDER_HEIGHT + e1, config.UPPER_ARM_LENGTH + e2, config.FOREARM_LENGTH + e3
    roll4, flange = config.WRIST_ROLL_OFFSET, config.WRIST_FLANGE_OFFSET
    grasp_z = config.WRIST_TO_GRASP + e4 - flange       # grasp point in link_6
    tip_z = grasp_z + config.FINGER_PAD_LENGTH / 2      # fingertips
    finger_z = tip_z - config.FINGER_LENGTH / 2
    palm_top = tip_z - config.FINGER_LENGTH
    palm = config.PALM_SIZE
    half_pi = math.pi / 2
    ped_len = config.TABLE_HEIGHT
    lim = config.ARM_JOINT_LIMITS
    effort, vel = config.ARM_MAX_TORQUE, 2 * config.ARM_MAX_VELOCITY
    t, w, fl = config.FINGER_THICKNESS, config.FINGER_WIDTH, config.FINGER_LENGTH
    out = ['<?xml version="1.0"?>',
           '<!-- Generated from eyehand_description/config.py by "python -m eyehand_description.urdf_model"; do not edit. -->',
           '<robot name="eyehand_arm">',
           _materials(('arm', config.ARM_RGBA), ('gripper', config.GRIPPER_RGBA)),
           _link('base_link', 20.0, [('cylinder', (config.PEDESTAL_RADIUS, ped_len), (0, 0, -ped_len / 2), (0, 0, 0))], 'arm'),
           _joint('arm_joint_1', 'revolute', 'base_link', 'link_1', axis=(0, 0, 1), limits=lim[0], effort=effort, velocity=vel),
           _link('link_1', 4.0, [('cylinder', (r + 0.015, d1 - 0.05), (0, 0, (d1 - 0.05) / 2), (0, 0, 0)),
                                 ('cylinder', (r + 0.015, 2 * r + 0.03), (0, 0, d1), (half_pi, 0, 0))], 'arm',
                 com=(0, 0, d1 / 2), inertia=(0.06, 0.06, 0.01)),
           _joint('arm_joint_2', 'revolute', 'link_1', 'link_2', xyz=(0, 0, d1), axis=(0, 1, 0), limits=lim[1], effort=effort, velocity=vel),
           _link('link_2', 2.0, [('cylinder', (r, l2), (0, 0, l2 / 2), (0, 0, 0))], 'arm',
                 com=(0, 0, l2 / 2), inertia=(0.016, 0.016, 0.002)),
           _joint('arm_joint_3', 'revolute', 'link_2', 'link_3', xyz=(0, 0, l2), axis=(0, 1, 0), limits=lim[2], effort=effort, velocity=vel),
           _link('link_3', 1.0, [('sphere', (r,), (0, 0, 0), (0, 0, 0)),
                                 ('cylinder', (r - 0.005, roll4), (0, 0, roll4 / 2), (0, 0, 0))], 'arm',
                 com=(0, 0, roll4 / 2), inertia=(0.002, 0.002, 0.001)),
           _joint('arm_joint_4', 'revolute', 'link_3', 'link_4', xyz=(0, 0, roll4), axis=(0, 0, 1), limits=lim[3], effort=effort, velocity=vel),
           _link('link_4', 1.0, [('cylinder', (r - 0.005, l3 - roll4), (0, 0, (l3 - roll4) / 2), (0, 0, 0))], 'arm',
                 com=(0, 0, (l3 - roll4) / 2), inertia=(0.003, 0.003, 0.001)),
           _joint('arm_joint_5', 'revolute', 'link_4', 'link_5', xyz=(0, 0, l3 - roll4), axis=(0, 1, 0), limits=lim[4], effort=effort, velocity=vel),
           _link('link_5', 0.5, [('sphere', (r - 0.005,), (0, 0, 0), (0, 0, 0)),
                                 ('cylinder', (r - 0.01, flange), (0, 0, flange / 2), (0, 0, 0))], 'arm'),
           _joint('arm_joint_6', 'revolute', 'link_5', 'link_6', xyz=(0, 0, flange), axis=(0, 0, 1), limits=lim[5], effort=effort, velocity=vel),
           _link('link_6', 0.4, [('cylinder', (r - 0.01, palm_top - palm[2]), (0, 0, (palm_top - palm[2]) / 2), (0, 0, 0)),
                                 ('box', palm, (0, 0, palm_top - palm[2] / 2), (0, 0, 0))], 'gripper',
                 com=(0, 0, palm_top - palm[2] / 2), inertia=_box_inertia(0.4, *palm)),
           _joint('finger_left_joint', 'prismatic', 'link_6', 'finger_left', axis=(1, 0, 0),
                  limits=config.FINGER_TRAVEL, effort=config.GRIPPER_FORCE, velocity=0.2),
           _link('finger_left', 0.05, [('box', (t, w, fl), (t / 2, 0, finger_z), (0, 0, 0))], 'gripper',
                 com=(t / 2, 0, finger_z), inertia=_box_inertia(0.05, t, w, fl)),
           _joint('finger_right_joint', 'prismatic', 'link_6', 'finger_right', axis=(-1, 0, 0),
                  limits=config.FINGER_TRAVEL, effort=config.GRIPPER_FORCE, velocity=0.2),
           _link('finger_right', 0.05, [('box', (t, w, fl), (-t / 2, 0, finger_z), (0, 0, 0))], 'gripper',
                 com=(-t / 2, 0, finger_z), inertia=_box_inertia(0.05, t, w, fl)),
           _joint('grasp_frame_joint', 'fixed', 'link_6', GRASP_FRAME, xyz=(0, 0, grasp_z)),
           _link(GRASP_FRAME, 0.001, [], 'gripper'),
           '</robot>', '']
    return '\n'.join(out)


def head_urdf():
    """The pan-tilt unit on its post, with the two cameras' optical frames.

    The base frame is the pivot (where the pan and tilt axes meet)."""
    pz = config.HEAD_PIVOT_XYZ[2] + config.TABLE_HEIGHT
    post_top = -0.07
    post_len = pz + post_top
    b, fwd = config.STEREO_BASELINE, config.CAMERA_FORWARD_OFFSET
    half_pi = math.pi / 2
    housing = (0.04, 0.035, 0.035)
    out = ['<?xml version="1.0"?>',
           '<!-- Generated from eyehand_description/config.py by "python -m eyehand_description.urdf_model"; do not edit. -->',
           '<robot name="eyehand_head">',
           _materials(('head', config.HEAD_RGBA)),
           _link('head_base_link', 10.0, [('cylinder', (config.HEAD_POST_RADIUS, post_len), (0, 0, post_top - post_len / 2), (0, 0, 0))], 'head'),
           _joint(config.PAN_JOINT, 'revolute', 'head_base_link', 'pan_link', axis=(0, 0, 1), limits=config.PAN_LIMITS,
                  effort=20.0, velocity=6.0),
           _link('pan_link', 0.3, [('box', (0.06, 0.06, 0.03), (0, 0, -0.055), (0, 0, 0))], 'head'),
           _joint(config.TILT_JOINT, 'revolute', 'pan_link', 'tilt_link', axis=(0, 1, 0), limits=config.TILT_LIMITS,
                  effort=20.0, velocity=6.0),
           _link('tilt_link', 0.3, [('box', (0.03, b + 0.02, 0.02), (-0.01, 0, 0), (0, 0, 0)),
                                    ('box', housing, (fwd - housing[0] / 2, b / 2, 0), (0, 0, 0)),
                                    ('box', housing, (fwd - housing[0] / 2, -b / 2, 0), (0, 0, 0))], 'head'),
           _joint('left_camera_optical_joint', 'fixed', 'tilt_link', OPTICAL_FRAMES[0], xyz=(fwd, b / 2, 0), rpy=(-half_pi, 0, -half_pi)),
           _link(OPTICAL_FRAMES[0], 0.001, [], 'head'),
           _joint('right_camera_optical_joint', 'fixed', 'tilt_link', OPTICAL_FRAMES[1], xyz=(fwd, -b / 2, 0), rpy=(-half_pi, 0, -half_pi)),
           _link(OPTICAL_FRAMES[1], 0.001, [], 'head'),
           '</robot>', '']
    return '\n'.join(out)


def write_urdfs():
    os.makedirs(URDF_DIR, exist_ok=True)
    for path, text in ((ARM_URDF, arm_urdf()), (HEAD_URDF, head_urdf())):
        tmp = path + '.tmp'
        with open(tmp, 'w') as f:
            f.write(text)
        os.replace(tmp, path)
        print(f'wrote {path}', file=sys.stderr)


if __name__ == '__main__':
    write_urdfs()
