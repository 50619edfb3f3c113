"""The scene's objects: where a new scene puts the brick and the others (drawn from its seed), their bodies, and
their poses."""
import math

import numpy as np
import pybullet as pb

from eyehand_description import config
from eyehand_common.seeds import generator
from .poses import yaw_of, yaw_quaternion


class SceneObjects:
    """The World's objects (a part of :class:`eyehand_sim.world.World`): plans a scene, makes its bodies, places
    and reads them."""

    def plan_scene(self, seed, num_objects=None, brick_pose=None):
        """Where :meth:`reset` puts what, drawn from ``seed`` without touching the world: a scene that cannot
        be placed raises here (RuntimeError, ValueError) and the current one stays."""
        num_objects = self.num_objects if num_objects is None else self._check_num_objects(num_objects)
        rng = generator(seed, 'scene')
        placed = []   # (x, y, bounding radius)
        bx = rng.uniform(*config.REACHABLE_RECT_X)
        by = rng.uniform(*config.REACHABLE_RECT_Y)
        byaw = rng.uniform(-math.pi, math.pi)
        if brick_pose is not None:   # the other objects keep clear of the brick where it really is
            bx, by, byaw = (float(v) for v in brick_pose)
        sx, sy, sz = config.BRICK_SIZE
        bodies = [('box', config.BRICK_NAME, 'red', config.BRICK_RGBA, (sx, sy, sz), config.BRICK_MASS,
                   config.BRICK_FRICTION, bx, by, byaw)]
        placed.append((bx, by, math.hypot(sx, sy) / 2))
        colours = list(config.OBJECT_COLOURS)
        order = rng.permutation(len(colours))
        lo, hi = config.OBJECT_SIZE_RANGE
        for i in range(num_objects):
            colour = colours[order[i % len(colours)]]
            shape = config.OBJECT_SHAPES[rng.integers(len(config.OBJECT_SHAPES))]
            height = rng.uniform(lo, hi)
            if shape == 'box':
                size = (rng.uniform(lo, hi), rng.uniform(lo, hi), height)
            else:
                d = rng.uniform(lo, hi)
                size = (d, d, height)
            radius = math.hypot(size[0], size[1]) / 2
            x, y = self._free_spot(rng, radius, placed, num_objects)
            placed.append((x, y, radius))
            yaw = rng.uniform(-math.pi, math.pi)
            bodies.append((shape, f'object_{i:02d}', colour, config.OBJECT_COLOURS[colour], size, config.OBJECT_MASS,
                           config.OBJECT_FRICTION, x, y, yaw))
        scene = (int(seed), num_objects, None if brick_pose is None else tuple(float(v) for v in brick_pose))
        return scene, bodies

    def _free_spot(self, rng, radius, placed, num_objects, tries=2000):
        m = config.TABLE_MARGIN + radius
        for _ in range(tries):
            x = rng.uniform(config.TABLE_X[0] + m, config.TABLE_X[1] - m)
            y = rng.uniform(config.TABLE_Y[0] + m, config.TABLE_Y[1] - m)
            if all(math.hypot(x - px, y - py) >= radius + pr + config.OBJECT_CLEARANCE for px, py, pr in placed):
                return x, y
        raise RuntimeError(f'could not place object {len(placed)} without overlap after {tries} tries; '
                           f'use fewer than {num_objects} objects')

    def _add_box(self, name, colour, rgba, size, mass, friction, x, y, yaw):
        half = [s / 2 for s in size]
        col = self._pb(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=half)
        vis = self._pb(pb.createVisualShape, pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        self._add_body(name, colour, 'box', size, mass, friction, col, vis, x, y, yaw)

    def _add_cylinder(self, name, colour, rgba, size, x, y, yaw):
        r, h = size[0] / 2, size[2]
        col = self._pb(pb.createCollisionShape, pb.GEOM_CYLINDER, radius=r, height=h)
        vis = self._pb(pb.createVisualShape, pb.GEOM_CYLINDER, radius=r, length=h, rgbaColor=rgba)
        self._add_body(name, colour, 'cylinder', size, config.OBJECT_MASS, config.OBJECT_FRICTION, col, vis, x, y, yaw)

    def _add_body(self, name, colour, shape, size, mass, friction, col, vis, x, y, yaw):
        body = self._pb(pb.createMultiBody, mass, col, vis, basePosition=[x, y, size[2] / 2],
                        baseOrientation=yaw_quaternion(yaw))
        self._pb(pb.changeDynamics, body, -1, lateralFriction=friction, spinningFriction=0.001, rollingFriction=0.0)
        self._objects[name] = {'id': body, 'colour': colour, 'shape': shape, 'size': tuple(float(s) for s in size)}

    def object_ids(self):
        """name -> PyBullet body id (the values in a segmentation image)."""
        return {name: obj['id'] for name, obj in self._objects.items()}

    def place_object(self, name, x, y, yaw):
        """Put an object (or the brick) upright on the table at (x, y) with ``yaw``, at rest."""
        if name not in self._objects:
            raise KeyError(f'no object {name!r}; objects are {", ".join(self._objects)}')
        obj = self._objects[name]
        self._pb(pb.resetBasePositionAndOrientation, obj['id'], [x, y, obj['size'][2] / 2], yaw_quaternion(yaw))
        self._pb(pb.resetBaseVelocity, obj['id'], [0, 0, 0], [0, 0, 0])

    def place_brick(self, x, y, yaw):
        self.place_object(config.BRICK_NAME, x, y, yaw)

    def object_pose(self, name):
        """(position (3,), quaternion xyzw (4,)) of an object."""
        pos, quat = self._pb(pb.getBasePositionAndOrientation, self._objects[name]['id'])
        return np.array(pos), np.array(quat)

    def brick_pose(self):
        """(position (3,), yaw of the brick's long axis about z)."""
        pos, quat = self.object_pose(config.BRICK_NAME)
        return pos, yaw_of(quat)

    def ground_truth(self):
        """Every object: dicts {name, colour, shape, position, orientation (quat xyzw), size}."""
        out = []
        for name, obj in self._objects.items():
            pos, quat = self.object_pose(name)
            out.append({'name': name, 'colour': obj['colour'], 'shape': obj['shape'], 'position': pos,
                        'orientation': quat, 'size': np.array(obj['size'])})
        return out
