"""The pan-tilt unit's joints: the physical angles, commands through the robot's backlash and motor error, and
what the encoders report."""

import numpy as np
import pybullet as pb

from eyehand_description import config


class HeadJoints:
    """The World's pan-tilt unit (a part of :class:`eyehand_sim.world.World`)."""

    def pan_tilt(self):
        """The physical pan and tilt (where the cameras point; exact, not what the encoders say)."""
        return (float(self._pb(pb.getJointState, self.head_id, self._pan_idx)[0]),
                float(self._pb(pb.getJointState, self.head_id, self._tilt_idx)[0]))

    @staticmethod
    def _clamp_head(pan, tilt):
        return float(np.clip(pan, *config.PAN_LIMITS)), float(np.clip(tilt, *config.TILT_LIMITS))

    def move_head(self, pan, tilt):
        """Put the physical joints at (pan, tilt), clamped to the limits, keeping the command (a controller's
        step towards :meth:`command_pan_tilt`'s target); returns the clamped values."""
        pan, tilt = self._clamp_head(pan, tilt)
        for j, v in ((self._pan_idx, pan), (self._tilt_idx, tilt)):
            self._pb(pb.resetJointState, self.head_id, j, v, 0.0)
            self._pb(pb.setJointMotorControl2, self.head_id, j, pb.POSITION_CONTROL, targetPosition=v, force=50.0)
        return pan, tilt

    def set_pan_tilt(self, pan, tilt):
        """Teleport the head to exactly (pan, tilt), clamped to the unit's limits, no backlash or motor error
        (physical = commanded = reported but for noise); returns the clamped values."""
        pan, tilt = self.move_head(pan, tilt)
        here = np.array([pan, tilt])
        self._head_command = (pan, tilt)     # commanded, = the motor side at rest
        self._head_play = here.copy()        # the output after the backlash alone, at rest
        self._head_target = here.copy()      # where the physical joint goes
        self._head_start = (here.copy(), here.copy())   # (physical, motor side) when the command came
        return pan, tilt

    def command_pan_tilt(self, pan, tilt):
        """Command the head to (pan, tilt) (clamped to the limits); returns the physical target (pan, tilt):
        the output of the backlash on the side the joint came from plus a motor error drawn for each axis whose
        command changed. A controller moves the physical joint there (:meth:`move_head`); the encoders then
        report the commanded angles (:meth:`reported_pan_tilt`). The ideal robot's target is the command.
        A command that comes while the head still moves takes the backlash as the last command left it (as if
        that move had ended): a simplification of the play model."""
        command = np.array(self._clamp_head(pan, tilt))
        if self.robot.is_ideal:
            target = command
        else:
            play, moved = self.robot.head_move(self._head_play, command, self._motor_rng)
            changed = command != np.array(self._head_command)
            target = np.where(changed, moved, self._head_target)
            self._head_play = np.where(changed, play, self._head_play)
            target = np.array(self._clamp_head(*target))
        self._head_start = (np.array(self.pan_tilt()), self._reported_clean())
        self._head_command = (float(command[0]), float(command[1]))
        self._head_target = target
        return float(target[0]), float(target[1])

    def saccade_to(self, pan, tilt):
        """Command the head to (pan, tilt) and let it come to rest where the command puts it (the offline
        tools' move: sim_node drives the joint there step by step instead)."""
        self.move_head(*self.command_pan_tilt(pan, tilt))

    def head_target(self):
        """The physical (pan, tilt) the last command sends the head to."""
        return float(self._head_target[0]), float(self._head_target[1])

    def _reported_clean(self):
        """The motor side of pan and tilt without reading noise: from where it was at the command to the command,
        in proportion to the physical joint's way to its target."""
        physical = np.array(self.pan_tilt())
        if self.robot.is_ideal:
            return physical
        p0, r0 = self._head_start
        command = np.array(self._head_command)
        way = self._head_target - p0
        with np.errstate(divide='ignore', invalid='ignore'):
            fraction = np.where(way != 0.0, np.clip((physical - p0) / way, 0.0, 1.0), 1.0)
        return r0 + fraction * (command - r0)

    def reported_pan_tilt(self):
        """(pan, tilt) as the encoders report them: the commanded angles once the head is at rest, plus reading
        noise (a new draw per call); the ideal robot reports the physical angles exactly."""
        reported = self._reported_clean()
        if self.robot.joint_noise_sd > 0.0:
            reported = reported + self._reading_rng.normal(0.0, self.robot.joint_noise_sd, 2)
        return float(reported[0]), float(reported[1])
