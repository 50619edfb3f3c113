"""PyBullet world of the eye-hand setup: arm, gripper, pan-tilt stereo head, objects; robot and camera models; sim node."""
