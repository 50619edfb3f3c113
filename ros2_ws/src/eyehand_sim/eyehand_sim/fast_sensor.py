"""The simulator's fast sensor mode: what the vision pipeline would report about a target, without rendering.

Rendering the paper's 350,000 training movements takes about 10 hours on
2 cores (about 10 movements a second). This mode gives, for batches of
movements at once, what the learner would get from the true robot:

- the head moved by commands through its backlash and motor error
  (``TrueRobot.head_move``, the model the World uses) and the encoders'
  reading (the command at rest, plus reading noise);
- the target's centre in each camera image, seen by the true cameras where
  the head really is, plus the vision pipeline's centroid error, or lost
  with the pipeline's failure rate.

The two pipeline statistics are measured on rendered images of the true
robot (``eyehand_experiments.foveation_rendered.sensor_check``: the vision core's
selected blob centre against the true projection of the object's centre);
``tests/test_fast_sensor.py`` checks this mode against the rendered
pipeline on the same movements. Plain numpy, no PyBullet.
"""
import numpy as np

from eyehand_description import config
from .true_robot import TrueRobot

# Measured with scripts/measure_sensor.py --robot-seed S --movements 1000 for S = 0, 1, 2 (2026-12-15): the
# rendered vision centre after a random movement minus the true projection of the object centre, per image.
CENTROID_BIAS_PX = (0.0, -0.12)   # x, y: the blob's centre sits a little above the object's (its top face)
CENTROID_NOISE_PX = 0.2           # sd per coordinate of the errors within OUTLIER_PX (0.17-0.23 measured)
OUTLIER_SHARE = 0.01              # errors beyond 2 px (0.7-1.4 %: part of another blob, a half-hidden object)
OUTLIER_PX = 6.0                  # their rms (2.6-9.4 px)
LOST_RATE = 0.09                  # targets in view the re-identification lost (6.5-12.9 %)


class FastSensor:
    """Batched head moves and target observations of the robot ``robot`` (a TrueRobot or its seed text)."""

    def __init__(self, robot, image_size=config.IMAGE_SIZE, seed=0, centroid_noise_px=CENTROID_NOISE_PX,
                 lost_rate=LOST_RATE, outlier_share=OUTLIER_SHARE, bias_px=CENTROID_BIAS_PX):
        self.robot = robot if isinstance(robot, TrueRobot) else TrueRobot.parse(str(robot))
        self.head = self.robot.head(*image_size)
        self.width, self.height = (int(v) for v in image_size)
        self.rng = self.robot.noise_generator('fast_sensor', int(seed))
        self.centroid_noise_px = float(centroid_noise_px)
        self.lost_rate = float(lost_rate)
        self.outlier_share = float(outlier_share)
        self.bias_px = np.asarray(bias_px, dtype=float)

    def settle(self, command):
        """The head come to rest at ``command`` (n, 2) from an unknown side: (play, physical)."""
        command = np.asarray(command, dtype=float)
        half = 0.5 * np.asarray(self.robot.backlash)
        play = command + self.rng.uniform(-1.0, 1.0, command.shape) * half
        return self.robot.head_move(play, command, self.rng)

    def move(self, play, command):
        """Commands (n, 2) from rest at ``play``: (new play, physical)."""
        return self.robot.head_move(play, command, self.rng)

    def read(self, command):
        """What the encoders report at rest after ``command`` (n, 2)."""
        command = np.asarray(command, dtype=float)
        return command + self.rng.normal(0.0, 1.0, command.shape) * self.robot.joint_noise_sd

    def observe(self, points, physical):
        """(left px (n, 2), right px (n, 2), seen (n,)) of target points (n, 3) with the head at ``physical``
        (n, 2): the true projection plus the centroid error (bias, normal core, a share of outliers); not seen
        when behind or outside a camera image or lost (the pipeline's failure rate)."""
        points = np.asarray(points, dtype=float)[:, None, :]
        pan, tilt = np.asarray(physical, dtype=float).T
        seen = self.rng.uniform(size=len(pan)) >= self.lost_rate
        out = []
        for eye in ('left', 'right'):
            uv, front = self.head.project(points, pan, tilt, eye)
            uv, front = uv[:, 0], front[:, 0]
            far = self.rng.uniform(size=(len(uv), 1)) < self.outlier_share
            sd = np.where(far, OUTLIER_PX, self.centroid_noise_px)
            uv = uv + self.bias_px + self.rng.normal(0.0, 1.0, uv.shape) * sd
            with np.errstate(invalid='ignore'):
                seen &= front & (uv[:, 0] >= 0) & (uv[:, 0] < self.width) & (uv[:, 1] >= 0) & (uv[:, 1] < self.height)
            out.append(uv)
        return out[0], out[1], seen
