"""The arm and the gripper of the World: commanded and reported joint angles (the physical ones off by the robot's
joint offsets and each move's repeatability error), the position motors, their effort estimates, the fingers,
and moves along linear joint paths in physics."""
import math

import numpy as np
import pybullet as pb

from eyehand_description import config
from .poses import checked_posture, pose_matrix

_GRIP_SETTLE_STEPS = 30     # physics steps after a finger command before the fingers can count as stopped
_FINGER_STOPPED_SPEED = 1e-3   # m/s


class ArmAndGripper:
    """The World's arm and gripper (a part of :class:`eyehand_sim.world.World`)."""

    def _physical(self, q):
        """Physical arm joint angles of commanded/reported ones (offsets and this move's repeatability error)."""
        return q if self._arm_offset is None else np.asarray(q, dtype=float) + self._arm_offset + self._move_error

    def _encoders(self, q_physical):
        """What the arm's encoders report of physical joint angles: the repeatability error of a move is where
        the joint settles, which its encoder does not see."""
        q_physical = np.asarray(q_physical, dtype=float)
        return q_physical if self._arm_offset is None else q_physical - self._arm_offset - self._move_error

    def start_arm_move(self):
        """A new arm move begins (a trajectory accepted, :meth:`move_arm`): where each joint will really settle
        is drawn anew, the robot's per-move repeatability error (normal, cut at 3 sd; none on the ideal
        robot)."""
        sd = self.robot.arm_repeatability_sd
        if sd > 0.0:
            self._move_error = np.clip(self._repeatability_rng.normal(0.0, sd, 6), -3 * sd, 3 * sd)

    def _set_arm_state(self, q, finger):
        for j, v in zip(self._arm_idx, self._physical(q)):
            self._pb(pb.resetJointState, self.arm_id, j, float(v), 0.0)
        for j in self._finger_idx:
            self._pb(pb.resetJointState, self.arm_id, j, float(finger), 0.0)
        self._arm_target = np.array(q, dtype=float)
        self._finger_command = [float(finger)] * 2
        self._finger_targets = list(self._finger_command)
        self._grip_steps = None
        self._apply_motors(self._arm_target)

    def _apply_motors(self, q, qd=None):
        self._pb(pb.setJointMotorControlArray, self.arm_id, self._arm_idx, pb.POSITION_CONTROL,
                 targetPositions=list(self._physical(q)), targetVelocities=[0.0] * 6 if qd is None else list(qd),
                 forces=[config.ARM_MAX_TORQUE] * 6, positionGains=[0.3] * 6, velocityGains=[1.0] * 6)
        self._pb(pb.setJointMotorControlArray, self.arm_id, self._finger_idx, pb.POSITION_CONTROL,
                 targetPositions=list(self._finger_targets), forces=[config.GRIPPER_FORCE] * 2,
                 positionGains=[config.FINGER_POSITION_GAIN] * 2, velocityGains=[1.0] * 2)

    def arm_joints(self):
        """Current arm joint positions (6,), as the encoders report them (physical - offset)."""
        return self._encoders([s[0] for s in self._pb(pb.getJointStates, self.arm_id, self._arm_idx)])

    def arm_efforts(self):
        """The arm motors' torque estimates (6,) in N m: the torque each motor applies, plus the robot's reading
        noise (a new draw per call; none on the ideal robot)."""
        efforts = np.array([s[3] for s in self._pb(pb.getJointStates, self.arm_id, self._arm_idx)], dtype=float)
        sd = self.robot.arm_effort_noise_sd
        return efforts + self._effort_rng.normal(0.0, sd, 6) if sd > 0.0 else efforts

    def get_joints(self):
        """name -> position for the arm, gripper, pan and tilt joints."""
        names, positions, _, _ = self.joint_states()
        return dict(zip(names, positions))

    def joint_states(self):
        """(names, positions, velocities, efforts) of the arm, gripper, pan and
        tilt joints, in the order of config.JOINT_NAMES (for sensor_msgs/JointState).
        Positions are the reported ones: arm joints without their offsets, pan and
        tilt from :meth:`reported_pan_tilt` (with a new noise draw per call); the arm's
        efforts are :meth:`arm_efforts`' estimates."""
        names = config.JOINT_NAMES
        states = list(self._pb(pb.getJointStates, self.arm_id, self._arm_idx + self._finger_idx))
        states += list(self._pb(pb.getJointStates, self.head_id, [self._pan_idx, self._tilt_idx]))
        positions = [float(s[0]) for s in states]
        efforts = [float(s[3]) for s in states]
        if not self.robot.is_ideal:
            positions[:6] = [float(v) for v in self._encoders(positions[:6])]
            positions[-2:] = self.reported_pan_tilt()
            efforts[:6] = [float(v) for v in self.arm_efforts()]
        return (list(names), positions, [float(s[1]) for s in states], efforts)

    def command_arm(self, q, qd=None):
        """Set the arm motors' targets without stepping (for a node that steps
        physics itself and interpolates a trajectory); no collision check."""
        q = checked_posture(q)
        self._arm_target = q
        self._apply_motors(q, None if qd is None else np.asarray(qd, dtype=float).reshape(6))

    def command_fingers(self, left, right):
        """Set the finger motors' targets (m, each finger's joint position)
        without stepping.

        The grip rule: once both fingers have stopped (checked every physics
        step from _GRIP_SETTLE_STEPS steps after the command on), a finger
        that an object stopped more than config.GRIPPER_SQUEEZE short of its
        target is held config.GRIPPER_SQUEEZE inside where it stopped (see
        config for why)."""
        command = [float(left), float(right)]
        lo, hi = config.FINGER_TRAVEL
        if not all(lo <= v <= hi for v in command):
            raise ValueError(f'finger targets {command} m outside the finger travel [{lo:g}, {hi:g}] m')
        self._finger_command = command
        self._finger_targets = list(command)
        self._grip_steps = 0
        self._apply_motors(self._arm_target)

    def command_gripper(self, open=True):
        """Set both fingers' targets without stepping: open, or closed (see
        :meth:`command_fingers` for how a stopped finger grips)."""
        v = config.GRIPPER_OPEN if open else config.GRIPPER_CLOSED
        self.command_fingers(v, v)

    def _update_grip(self):
        self._grip_steps += 1
        if self._grip_steps < _GRIP_SETTLE_STEPS:
            return
        states = self._pb(pb.getJointStates, self.arm_id, self._finger_idx)
        if any(abs(s[1]) >= _FINGER_STOPPED_SPEED for s in states):
            return
        self._finger_targets = [max(config.GRIPPER_CLOSED, s[0] - config.GRIPPER_SQUEEZE)
                                if command < s[0] - config.GRIPPER_SQUEEZE else command
                                for s, command in zip(states, self._finger_command)]
        self._grip_steps = None
        self._apply_motors(self._arm_target)

    def set_joints(self, positions):
        """Teleport joints (name -> position) and hold them there; for tests and data collection."""
        unknown = [n for n in positions if n not in config.JOINT_NAMES]
        if unknown:
            raise KeyError(f'unknown joint(s) {", ".join(unknown)}; joints are {", ".join(config.JOINT_NAMES)}')
        q = self.arm_joints()
        for i, n in enumerate(config.ARM_JOINTS):
            if n in positions:
                q[i] = positions[n]
        finger = positions.get(config.GRIPPER_JOINTS[0], positions.get(config.GRIPPER_JOINTS[1], None))
        if finger is None:
            finger = self._pb(pb.getJointState, self.arm_id, self._finger_idx[0])[0]
        self._set_arm_state(q, finger)
        for n in config.GRIPPER_JOINTS:
            if n in positions:
                self._pb(pb.resetJointState, self.arm_id, self._finger_idx[config.GRIPPER_JOINTS.index(n)], float(positions[n]), 0.0)
        if config.PAN_JOINT in positions or config.TILT_JOINT in positions:
            pan, tilt = self._head_command
            self.set_pan_tilt(positions.get(config.PAN_JOINT, pan), positions.get(config.TILT_JOINT, tilt))

    def grasp_pose(self):
        """world_from_grasp of the gripper as PyBullet has it (4, 4)."""
        s = self._pb(pb.getLinkState, self.arm_id, self._grasp_idx, computeForwardKinematics=True)
        return pose_matrix(s[4], s[5])

    def move_arm(self, q_target, duration_s=None, check_collision=True, ignore=()):
        """Move the arm in physics along the linear joint path to ``q_target``.

        Returns True if it collided: when ``check_collision`` is set and the
        path would collide (see :meth:`path_collides`) the arm does not move;
        otherwise True if the arm touched something not ignored on the way.
        """
        q_target = checked_posture(q_target)
        q_from = self.arm_joints()
        if check_collision and self.path_collides(q_from, q_target, ignore):
            return True
        self.start_arm_move()
        delta = q_target - q_from
        if duration_s is None:
            duration_s = max(0.1, float(np.max(np.abs(delta))) / config.ARM_MAX_VELOCITY)
        n = max(1, int(math.ceil(duration_s / config.TIME_STEP)))
        qd = delta / (n * config.TIME_STEP)
        ignore_ids = self._ids_of(ignore)
        held = self.brick_held()
        brick_id = self._objects[config.BRICK_NAME]['id']
        touched = False
        for k in range(1, n + 1):
            self._arm_target = q_from + (k / n) * delta
            self._apply_motors(self._arm_target, qd)
            self.step()
            skip = ignore_ids | ({brick_id} if held or self.brick_held() else set())
            touched = touched or self._colliding(skip)
        self._apply_motors(self._arm_target)
        self.step(int(config.SETTLE_S / config.TIME_STEP))
        return touched

    def gripper(self, open=True):
        """Open or close the fingers in physics (config.GRIPPER_TIME_S); returns
        the finger opening (m, both fingers). See :meth:`command_gripper`."""
        self.command_gripper(open)
        self.step(int(config.GRIPPER_TIME_S / config.TIME_STEP))
        return self.gripper_opening()

    def close_gripper(self):
        return self.gripper(open=False)

    def gripper_opening(self):
        return float(sum(s[0] for s in self._pb(pb.getJointStates, self.arm_id, self._finger_idx)))
