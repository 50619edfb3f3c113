"""Contacts and collision queries of the World: whether the fingers hold the brick, the arm's touches on the brick
and the table (ground truth for evaluation), the held brick's touch sensor of the touch oracle, and the
kinematic collision check of joint paths (the fast collection mode's)."""
import math
import time

import numpy as np
import pybullet as pb

from eyehand_description import config
from .poses import GRASP_FROM_HELD_BRICK, checked_posture, pose_matrix, quaternion_of

_HELD_MIN_FORCE = 0.5   # N of normal force on each finger for the brick to count as held
_START_CONTACT_SLACK = 1e-4   # m: a path's start contacts may come this much closer (the check's resolution)


class Contacts:
    """The World's contacts and collision queries (a part of :class:`eyehand_sim.world.World`)."""

    def held_brick_touches_table(self, q):
        """The gripper's touch sensor: True when the brick, held in the gripper the way a grasp holds it (between
        the fingertips, its centre ``config.BRICK_GRASP_Z - BRICK_SIZE[2] / 2`` along the approach axis beyond the
        grasp frame, long axis across the closing axis), touches or sinks into the table with the arm at the
        commanded posture ``q`` (the physical arm: ``q`` plus the robot's joint offsets). A collision query, no
        physics step; the world is left as it was."""
        brick = self._objects[config.BRICK_NAME]['id']
        saved_brick = (self._pb(pb.getBasePositionAndOrientation, brick), self._pb(pb.getBaseVelocity, brick))
        saved_arm = [s[:2] for s in self._pb(pb.getJointStates, self.arm_id, self._arm_idx)]
        try:
            for j, v in zip(self._arm_idx, self._physical(checked_posture(q))):
                self._pb(pb.resetJointState, self.arm_id, j, float(v), 0.0)
            T = self.grasp_pose() @ GRASP_FROM_HELD_BRICK
            self._pb(pb.resetBasePositionAndOrientation, brick, T[:3, 3].tolist(), quaternion_of(T[:3, :3]))
            return bool(self._pb(pb.getClosestPoints, brick, self.table_id, 0.0))
        finally:
            for j, (v, w) in zip(self._arm_idx, saved_arm):
                self._pb(pb.resetJointState, self.arm_id, j, v, w)
            self._pb(pb.resetBasePositionAndOrientation, brick, *saved_brick[0])
            self._pb(pb.resetBaseVelocity, brick, *saved_brick[1])

    def _ids_of(self, names):
        out = set()
        for n in names:
            if n not in self._objects:
                raise KeyError(f'no object {n!r} to ignore; objects are {", ".join(self._objects)}')
            out.add(self._objects[n]['id'])
        return out

    def brick_held(self):
        """True when both fingers pressed on the brick in the last physics step."""
        return self._held

    def _count_contacts(self):
        """Ground truth for evaluation: count each new touch of the arm on the brick or the table while the
        gripper is open (coming down for a grasp, before it closes): ``arm_contacts``."""
        if min(self._finger_command) < 0.5 * config.GRIPPER_OPEN:
            self._touching = set()
            return
        brick = self._objects.get(config.BRICK_NAME)
        now = set()
        for body in (self.table_id, None if brick is None else brick['id']):
            if body is not None:
                now.update((body, c[3]) for c in self._pb(pb.getContactPoints, self.arm_id, body)
                           if c[3] != -1)   # the pedestal stands beside the table
        self.arm_contacts += len(now - self._touching)
        self._touching = now

    def _fingers_press_on_brick(self):
        # Read right after a step: the contact forces are the solver's only then, as a
        # collision query (path_collides) may drop them from the contact points
        brick = self._objects[config.BRICK_NAME]['id']
        for j in self._finger_idx:
            contacts = self._pb(pb.getContactPoints, self.arm_id, brick, j, -1)
            if sum(c[9] for c in contacts) < _HELD_MIN_FORCE:
                return False
        return True

    def _colliding(self, ignore_ids, start=None):
        """True when the arm is within the margin of something; ``start`` ({(arm link, body, link):
        distance}) are the contacts a path began with, which may stay as close as they were."""
        for c in self._pb(pb.getContactPoints, bodyA=self.arm_id):
            if c[2] in ignore_ids:
                continue
            if c[2] == self.arm_id:
                # links touching themselves: only interpenetration counts, and
                # the two fingers meeting is what closing on nothing does
                if c[8] < 0.0 and {c[3], c[4]} != self._finger_pair:
                    return True
            elif c[8] < config.COLLISION_MARGIN:
                if start is not None and c[8] >= start.get((c[3], c[2], c[4]), math.inf) - _START_CONTACT_SLACK:
                    continue
                return True
        return False

    def _near_contacts(self, ignore_ids):
        """{(arm link, body, link): distance} of the arm's contacts within the margin of other bodies."""
        near = {}
        for c in self._pb(pb.getContactPoints, bodyA=self.arm_id):
            if c[2] != self.arm_id and c[2] not in ignore_ids and c[8] < config.COLLISION_MARGIN:
                key = (c[3], c[2], c[4])
                near[key] = min(c[8], near.get(key, math.inf))
        return near

    def _brick_colliding(self, ignore_ids):
        for c in self._pb(pb.getContactPoints, bodyA=self._objects[config.BRICK_NAME]['id']):
            if c[2] == self.arm_id or c[2] in ignore_ids:
                continue
            if c[8] < -config.HELD_BRICK_PENETRATION:
                return True
        return False

    def path_collides(self, q_from, q_to, ignore=()):
        """True if the linear joint path q_from -> q_to brings the arm within
        config.COLLISION_MARGIN of the table, head, floor or an object closer
        than it already is at q_from (fingertips that grasped a brick low
        within the margin of the table may lift away from it).

        Checked kinematically at steps of config.PATH_CHECK_STEP of the
        largest joint change; the objects named in ``ignore`` are ignored.
        A held brick is ignored as an obstacle of the arm but carried along
        (fixed in the grasp frame) and checked itself: it collides when it
        sinks more than config.HELD_BRICK_PENETRATION into anything, so
        setting it down on the table is allowed. The world is left as it was.
        """
        check = self.path_check([q_from, q_to], ignore)
        check.run()
        return check.collides

    def path_check(self, postures, ignore=()):
        """A :class:`PathCheck` of the linear joint path through ``postures`` (n, 6), to run in slices."""
        return PathCheck(self, postures, ignore)


class PathCheck:
    """The collision check of a linear joint path through waypoints, run in bounded slices.

    ``run(deadline_s)`` checks configurations (as :meth:`World.path_collides`
    does, segment by segment) until ``time.perf_counter()`` passes
    ``deadline_s`` (None: to the end) and puts the world back as it was
    after every slice, so physics can step between slices. A contact within
    the margin at postures[0] (where the arm is when the path starts) is no
    collision while it comes no closer. ``done`` once a collision is found (``collides``, ``segment`` its index: 0 is postures[0]
    -> postures[1]) or every segment is clear. ``configurations`` counts
    those checked. Whether the brick is held is read at each slice.
    """

    def __init__(self, world, postures, ignore=()):
        self.world = world
        self.postures = np.asarray(postures, dtype=float).reshape(-1, 6)
        if len(self.postures) < 2:
            raise ValueError(f'a path needs at least 2 postures, got {len(self.postures)}')
        self.ignore_ids = world._ids_of(ignore)
        largest = np.max(np.abs(np.diff(self.postures, axis=0)), axis=1)
        self.steps = np.maximum(1, np.ceil(largest / config.PATH_CHECK_STEP).astype(int))
        self.segment, self.k = 0, 0        # the next configuration: segment, step within it
        self.configurations = 0
        self.collides = None
        self.done = False
        self.start_contacts = None

    @property
    def total(self):
        """Configurations of the whole path (each segment's steps + 1)."""
        return int(np.sum(self.steps + 1))

    def run(self, deadline_s=None):
        """Check until ``deadline_s`` (perf_counter seconds; at least one configuration); returns ``done``."""
        if self.done:
            return True
        w = self.world
        brick = w._objects[config.BRICK_NAME]['id']
        held = w.brick_held()
        ignore_ids = set(self.ignore_ids)
        if held:
            ignore_ids.add(brick)
            saved_brick = (w._pb(pb.getBasePositionAndOrientation, brick), w._pb(pb.getBaseVelocity, brick))
            grasp_from_brick = np.linalg.inv(w.grasp_pose()) @ pose_matrix(*saved_brick[0])
        saved = w._pb(pb.getJointStates, w.arm_id, w._arm_idx)
        try:
            while True:
                n = int(self.steps[self.segment])
                q_from, q_to = self.postures[self.segment], self.postures[self.segment + 1]
                q = q_from + (self.k / n) * (q_to - q_from)
                for j, v in zip(w._arm_idx, w._physical(q)):
                    w._pb(pb.resetJointState, w.arm_id, j, float(v), 0.0)
                if held:
                    T = w.grasp_pose() @ grasp_from_brick
                    w._pb(pb.resetBasePositionAndOrientation, brick, T[:3, 3].tolist(), quaternion_of(T[:3, :3]))
                w._pb(pb.performCollisionDetection)
                if self.start_contacts is None:
                    self.start_contacts = w._near_contacts(ignore_ids)
                self.configurations += 1
                if w._colliding(ignore_ids, self.start_contacts) or (held and w._brick_colliding(ignore_ids - {brick})):
                    self.collides, self.done = True, True
                    return True
                self.k += 1
                if self.k > n:
                    self.segment, self.k = self.segment + 1, 0
                    if self.segment == len(self.steps):
                        self.collides, self.done = False, True
                        return True
                if deadline_s is not None and time.perf_counter() >= deadline_s:
                    return False
        finally:
            for j, s in zip(w._arm_idx, saved):
                w._pb(pb.resetJointState, w.arm_id, j, s[0], s[1])
            if held:
                w._pb(pb.resetBasePositionAndOrientation, brick, *saved_brick[0])
                w._pb(pb.resetBaseVelocity, brick, *saved_brick[1])
            w._pb(pb.performCollisionDetection)
