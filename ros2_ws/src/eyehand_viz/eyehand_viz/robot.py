"""The robot as the viewer draws it: the URDFs of eyehand_description, forward kinematics from joint positions.

No ROS and no simulator here: the URDF files (what PyBullet and ROS tools
load) are parsed with the standard library, and a link's pose is the product
of its joints' origin and motion transforms, as robot_state_publisher
computes it. The arm and the head are joined under one ``world`` frame at
the places where the simulator puts them (``eyehand_description.config``).
"""
import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np

from eyehand_description import config, urdf_model

WORLD = 'world'


def rpy_matrix(roll, pitch, yaw):
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def transform(xyz=(0.0, 0.0, 0.0), rotation=None):
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    t[:3, 3] = xyz
    return t


def axis_angle(axis, angle):
    x, y, z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def quaternion(rotation):
    """3x3 rotation -> (x, y, z, w), w >= 0."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


@dataclasses.dataclass(frozen=True)
class Joint:
    name: str
    kind: str            # revolute, continuous, prismatic or fixed
    parent: str
    child: str
    origin: np.ndarray   # 4x4, child's zero pose in the parent frame
    axis: np.ndarray

    def motion(self, q):
        if self.kind in ('revolute', 'continuous'):
            return transform(rotation=axis_angle(self.axis, q))
        if self.kind == 'prismatic':
            return transform(self.axis * q)
        return np.eye(4)


@dataclasses.dataclass(frozen=True)
class Visual:
    kind: str            # box, cylinder or sphere
    size: tuple          # box (x, y, z); cylinder (diameter, diameter, length along z); sphere (d, d, d)
    origin: np.ndarray   # 4x4 in the link frame
    rgba: tuple


def _origin(element):
    o = element.find('origin')
    if o is None:
        return np.eye(4)
    xyz = [float(v) for v in o.get('xyz', '0 0 0').split()]
    rpy = [float(v) for v in o.get('rpy', '0 0 0').split()]
    return transform(xyz, rpy_matrix(*rpy))


def _visual(element, materials):
    geometry = element.find('geometry')
    shape = geometry[0]
    if shape.tag == 'box':
        size = tuple(float(v) for v in shape.get('size').split())
    elif shape.tag == 'cylinder':
        d = 2.0 * float(shape.get('radius'))
        size = (d, d, float(shape.get('length')))
    elif shape.tag == 'sphere':
        size = (2.0 * float(shape.get('radius')),) * 3
    else:
        raise ValueError(f'URDF geometry {shape.tag!r} is not drawn (box, cylinder and sphere are)')
    material = element.find('material')
    rgba = (0.7, 0.7, 0.7, 1.0)
    if material is not None:
        colour = material.find('color')
        rgba = tuple(float(v) for v in colour.get('rgba').split()) if colour is not None \
            else materials.get(material.get('name'), rgba)
    return Visual(shape.tag, size, _origin(element), rgba)


class Robot:
    """Links, joints and visuals of one or more URDFs, each fixed in ``world`` at a given position."""

    def __init__(self, urdfs):
        """urdfs: [(URDF text, (x, y, z) of its root link in the world)]."""
        self.joints = []
        self.visuals = {}
        self.roots = []
        self.texts = []
        for text, xyz in urdfs:
            root = ET.fromstring(text)
            self.texts.append(text)
            materials = {m.get('name'): tuple(float(v) for v in m.find('color').get('rgba').split())
                         for m in root.findall('material') if m.find('color') is not None}
            children = set()
            for j in root.findall('joint'):
                axis = j.find('axis')
                self.joints.append(Joint(
                    j.get('name'), j.get('type'), j.find('parent').get('link'), j.find('child').get('link'),
                    _origin(j), np.array([float(v) for v in (axis.get('xyz') if axis is not None else '1 0 0').split()])))
                children.add(j.find('child').get('link'))
            for link in root.findall('link'):
                self.visuals[link.get('name')] = [_visual(v, materials) for v in link.findall('visual')]
            (top,) = [name for name in (l.get('name') for l in root.findall('link')) if name not in children]
            self.roots.append(Joint(f'{WORLD}_to_{top}', 'fixed', WORLD, top, transform(xyz), np.array([1.0, 0, 0])))
        self.links = list(self.visuals)
        self.joint_names = [j.name for j in self.joints if j.kind != 'fixed']

    def local_transforms(self, positions):
        """[(parent, child, 4x4)] of every joint (the world roots first) at ``positions`` {joint: value};
        a joint without a value stays at zero."""
        return [(j.parent, j.child, j.origin @ j.motion(float(positions.get(j.name, 0.0))))
                for j in self.roots + self.joints]

    def link_poses(self, positions):
        """{link: 4x4 pose in the world} at ``positions``."""
        poses = {WORLD: np.eye(4)}
        pending = self.local_transforms(positions)
        while pending:   # URDF joints come in any order: resolve parents first
            rest = []
            for parent, child, t in pending:
                if parent in poses:
                    poses[child] = poses[parent] @ t
                else:
                    rest.append((parent, child, t))
            if len(rest) == len(pending):
                raise ValueError(f'links without a path to {WORLD}: {", ".join(c for _, c, _ in rest)}')
            pending = rest
        del poses[WORLD]
        return poses

    def urdf(self):
        """One URDF of the whole robot (arm and head fixed under ``world``), for a 3D panel's URDF layer."""
        parts = ['<?xml version="1.0"?>', '<robot name="eyehand">', f'  <link name="{WORLD}"/>']
        for text, joint in zip(self.texts, self.roots):
            x, y, z = joint.origin[:3, 3]
            parts.append(f'  <joint name="{joint.name}" type="fixed"><parent link="{WORLD}"/>'
                         f'<child link="{joint.child}"/><origin xyz="{x:.10g} {y:.10g} {z:.10g}" rpy="0 0 0"/></joint>')
            root = ET.fromstring(text)
            for element in root:
                parts.append('  ' + ET.tostring(element, encoding='unicode').strip())
        parts.append('</robot>')
        return '\n'.join(parts) + '\n'


def eyehand_robot():
    """The simulated robot: the arm at config.ARM_BASE_XYZ, the pan-tilt head at config.HEAD_PIVOT_XYZ."""
    with open(urdf_model.ARM_URDF) as f:
        arm = f.read()
    with open(urdf_model.HEAD_URDF) as f:
        head = f.read()
    return Robot([(arm, config.ARM_BASE_XYZ), (head, config.HEAD_PIVOT_XYZ)])
