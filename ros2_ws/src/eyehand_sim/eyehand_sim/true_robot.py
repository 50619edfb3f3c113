"""The true robot: how the simulated robot differs from its nominal model (config.py).

A real robot is never what its drawings say. :class:`TrueRobot` is drawn
from a robot seed (``TrueRobot.draw(seed)``, stream 'robot' of
eyehand_common.seeds, deterministic) and is used only by the simulator
(World, sim_node); the learners never see it. ``TrueRobot.ideal()`` is the
nominal robot itself, exactly today's simulator.

The magnitudes, all in MAGNITUDES below (the one place they live):

==========================  ==========================================================
camera rotation offset      per camera yaw, pitch, roll about its optical frame:
                            normal, sd 0.35 deg, cut at +-1.0 deg
focal length                per camera: scale uniform in 1 +- 0.02
principal point             per camera: (du, dv) uniform in +-3 px at 320 x 240
                            (scaled with the image size)
lens distortion             per camera: radial k1 uniform in -0.05 .. +0.05 (about
                            +-4 px at the image corners at 320 x 240)
baseline                    nominal 100 mm + uniform +-2 mm
pan / tilt backlash         dead band per axis, uniform 0.1 .. 0.4 deg (full width):
                            the output lags the motor by up to half of it on the
                            side it came from
pan / tilt motor error      per commanded move, normal, sd 0.1 deg, cut at 0.3 deg:
                            where the joint really ends, the encoder does not see it
head joint-state noise      normal, sd 0.05 deg, per reading of /joint_states
image noise                 normal, sd 2 grey levels per pixel and channel, per image
lighting                    per scene: brightness gain uniform 0.85 .. 1.15 and a
                            light direction (azimuth anywhere, elevation 40 .. 80 deg)
arm joint offsets           per joint: normal, sd 0.3 deg, cut at +-0.6 deg (the
                            physical joint = the commanded/reported angle + offset)
arm repeatability           per move and joint: normal, sd 0.03 deg, cut at 3 sd: where
                            the joint settles; its encoder does not see it
arm link lengths            shoulder height, upper arm, forearm and wrist-to-grasp:
                            each uniform in +-1 mm of the nominal length
arm joint efforts           the motors' torque estimates (as from their currents): the
                            applied torque plus normal noise, sd 0.1 N m per reading
==========================  ==========================================================

Plain numpy, no ROS and no PyBullet.
"""
import dataclasses
import functools
import math
import os
import statistics
import zlib

import numpy as np

from eyehand_common.seeds import generator, seed_sequence

from eyehand_description import config, urdf_model
from .camera_model import EYES, EyeCalibration, StereoHead

_d = math.radians
MAGNITUDES = {
    'camera_rotation_sd': _d(0.35),       # rad, per axis
    'camera_rotation_max': _d(1.0),       # rad, per axis
    'focal_scale_max': 0.02,              # relative
    'principal_offset_max_px': 3.0,       # px at camera_model.REFERENCE_SIZE
    'baseline_max': 0.002,                # m
    'backlash_range': (_d(0.1), _d(0.4)),  # rad, full width of the dead band
    'motor_error_sd': _d(0.1),            # rad per commanded move
    'motor_error_max': _d(0.3),           # rad
    'joint_noise_sd': _d(0.05),           # rad per reading
    'image_noise_sd': 2.0,                # grey levels
    'gain_range': (0.85, 1.15),
    'light_elevation_range': (_d(40.0), _d(80.0)),   # rad above the table
    'arm_offset_sd': _d(0.3),             # rad per joint
    'arm_offset_max': _d(0.6),            # rad
    'arm_repeatability_sd': _d(0.03),     # rad per move and joint
    'link_length_max': 0.001,             # m per link
    'k1_max': 0.05,                       # radial distortion, normalised image coordinates
    'arm_effort_noise_sd': 0.1,           # N m per reading of an arm joint's effort
}


@functools.lru_cache(maxsize=1)
def _normal_table():
    """Standard normal quantiles of the 65,536 mid-points of (0, 1): uint16 draws looked up here are normal
    noise (to 1/65,536 in probability, tails cut at 4.3 sd) at a quarter of the cost of standard_normal."""
    inv = statistics.NormalDist().inv_cdf
    return np.array([inv((k + 0.5) / 65536.0) for k in range(65536)], dtype=np.float32)


def normal_noise(rng, shape, sd):
    """float32 normal noise of standard deviation ``sd`` and ``shape`` from Generator ``rng``."""
    return _normal_table()[rng.integers(0, 65536, size=shape, dtype=np.uint16)] * np.float32(sd)


def _stream(seed, *words):
    """A Generator for ``seed``'s robot stream, split by ``words`` (ints or strings)."""
    entropy = [int(w) if not isinstance(w, str) else zlib.crc32(w.encode()) for w in words]
    base = seed_sequence(seed, 'robot')
    return np.random.default_rng(np.random.SeedSequence(list(base.entropy) + entropy))


@dataclasses.dataclass(frozen=True)
class Lighting:
    """One scene's lighting: brightness ``gain`` and unit ``direction`` towards the light (world)."""

    gain: float
    direction: tuple

    def describe(self):
        x, y, z = self.direction
        return (f'lighting: gain {self.gain:.3f}, light from azimuth {math.degrees(math.atan2(y, x)):+.1f} deg, '
                f'elevation {math.degrees(math.asin(z)):.1f} deg')


@dataclasses.dataclass(frozen=True)
class TrueRobot:
    """What the simulated robot really is (see the module docstring). ``seed`` None: the ideal robot."""

    seed: object = None
    cameras: tuple = (EyeCalibration(), EyeCalibration())   # left, right
    baseline: float = config.STEREO_BASELINE
    backlash: tuple = (0.0, 0.0)        # rad (pan, tilt), full width of the dead band
    motor_error_sd: float = 0.0         # rad per commanded move
    joint_noise_sd: float = 0.0         # rad per reading of a head joint
    image_noise_sd: float = 0.0         # grey levels
    lighting_varies: bool = False
    arm_offsets: tuple = (0.0,) * 6     # rad, physical - reported
    arm_repeatability_sd: float = 0.0   # rad per move and joint
    link_errors: tuple = (0.0,) * 4     # m: shoulder height, upper arm, forearm, wrist to grasp (true - nominal)
    arm_effort_noise_sd: float = 0.0    # N m per reading of an arm joint's effort

    @classmethod
    def ideal(cls):
        return cls()

    @property
    def is_ideal(self):
        return self.seed is None

    @property
    def name(self):
        """'ideal' or the seed as text (file names, reports, what --robot-seed takes)."""
        return 'ideal' if self.is_ideal else str(self.seed)

    @classmethod
    def draw(cls, seed):
        """The true robot of ``seed`` (a non-negative int); the same seed always gives the same robot."""
        seed = int(seed)
        rng = generator(seed, 'robot')
        m = MAGNITUDES
        cameras = []
        for _ in EYES:
            rotation = np.clip(rng.normal(0.0, m['camera_rotation_sd'], 3), -m['camera_rotation_max'],
                               m['camera_rotation_max'])
            scale = 1.0 + rng.uniform(-m['focal_scale_max'], m['focal_scale_max'])
            offset = rng.uniform(-m['principal_offset_max_px'], m['principal_offset_max_px'], 2)
            cameras.append(EyeCalibration(tuple(float(v) for v in rotation), float(scale),
                                          tuple(float(v) for v in offset)))
        baseline = config.STEREO_BASELINE + rng.uniform(-m['baseline_max'], m['baseline_max'])
        backlash = rng.uniform(*m['backlash_range'], 2)
        arm = np.clip(rng.normal(0.0, m['arm_offset_sd'], 6), -m['arm_offset_max'], m['arm_offset_max'])
        # drawn from streams of their own, so that the draws above stay what they were
        links = _stream(seed, 'link_lengths').uniform(-m['link_length_max'], m['link_length_max'], 4)
        lens = _stream(seed, 'lens').uniform(-m['k1_max'], m['k1_max'], len(cameras))
        cameras = [dataclasses.replace(c, k1=float(k)) for c, k in zip(cameras, lens)]
        return cls(seed=seed, cameras=tuple(cameras), baseline=float(baseline),
                   backlash=tuple(float(v) for v in backlash), motor_error_sd=m['motor_error_sd'],
                   joint_noise_sd=m['joint_noise_sd'], image_noise_sd=m['image_noise_sd'], lighting_varies=True,
                   arm_offsets=tuple(float(v) for v in arm), arm_repeatability_sd=m['arm_repeatability_sd'],
                   link_errors=tuple(float(v) for v in links), arm_effort_noise_sd=m['arm_effort_noise_sd'])

    @classmethod
    def parse(cls, text):
        """'ideal' -> the ideal robot; a non-negative integer (as text) -> that seed's robot; else ValueError."""
        value = str(text).strip()
        if value.lower() == 'ideal':
            return cls.ideal()
        try:
            seed = int(value)
        except ValueError:
            seed = None
        if seed is None or seed < 0:
            raise ValueError(f"robot seed {str(text)!r} is neither 'ideal' nor a non-negative integer")
        return cls.draw(seed)

    def arm_urdf(self):
        """Path of the URDF of the arm as it is built: the nominal file, or one with this robot's link lengths
        (written once per process into a temporary folder)."""
        if not any(self.link_errors):
            return urdf_model.ARM_URDF
        return _arm_urdf_file(tuple(self.link_errors))

    def grasp_pose(self, q):
        """world_from_grasp (4, 4) or (n, 4, 4) of the physical arm at commanded posture(s) ``q``: its joint offsets
        and link lengths, without a move's repeatability error (ground truth, for judging results only)."""
        from . import robot_model
        return robot_model.forward_kinematics(np.asarray(q, dtype=float) + np.asarray(self.arm_offsets),
                                              self.link_errors)

    def calibration(self, eye):
        return self.cameras[EYES.index(eye)]

    def head(self, width=None, height=None):
        """The true StereoHead (the nominal one, exactly, for the ideal robot)."""
        if self.is_ideal:
            return StereoHead(width, height)
        return StereoHead(width, height, baseline=self.baseline, calibration=dict(zip(EYES, self.cameras)))

    # ------------------------------------------------------------ per scene, per command, per reading
    def lighting(self, scene_seed):
        """The Lighting of scene ``scene_seed`` (None for the ideal robot: PyBullet's default light)."""
        if not self.lighting_varies:
            return None
        rng = _stream(self.seed, 'lighting', int(scene_seed))
        gain = rng.uniform(*MAGNITUDES['gain_range'])
        azimuth = rng.uniform(-math.pi, math.pi)
        elevation = rng.uniform(*MAGNITUDES['light_elevation_range'])
        direction = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                     math.sin(elevation))
        return Lighting(float(gain), tuple(float(v) for v in direction))

    def head_move(self, play, command, rng):
        """The head's answer to a pan/tilt ``command`` (..., 2): the backlash's output ``play`` (..., 2, where
        the last move left it) follows the command within the dead band, and the joint ends at the new play
        plus a motor error (normal, motor_error_sd, cut at 3 sd) drawn from ``rng``. Returns (new play,
        physical angles); the ideal robot's are the command."""
        command = np.asarray(command, dtype=float)
        if self.is_ideal:
            return command.copy(), command.copy()
        half = 0.5 * np.asarray(self.backlash)
        limit = self.motor_error_sd and 3.0 * self.motor_error_sd
        error = np.clip(rng.normal(0.0, 1.0, command.shape) * self.motor_error_sd, -limit, limit)
        play = np.clip(play, command - half, command + half)
        return play, play + error

    def noise_generator(self, *words):
        """A Generator of this robot's stream split by ``words``: reproducible per scene, step, eye."""
        return _stream(0 if self.seed is None else self.seed, *words)

    def describe(self):
        """What was drawn, one line per item, in degrees, pixels and millimetres."""
        if self.is_ideal:
            return 'robot: ideal (the nominal model exactly: no calibration error, backlash, motor error or noise)'
        deg = math.degrees
        lines = [f'robot seed {self.seed} (what the simulator draws; the learners never see it):']
        for eye, c in zip(EYES, self.cameras):
            yaw, pitch, roll = (deg(v) for v in c.rotation)
            du, dv = c.principal_offset
            lines.append(f'  {eye} camera: rotation yaw {yaw:+.3f} pitch {pitch:+.3f} roll {roll:+.3f} deg, '
                         f'focal x{c.focal_scale:.4f} ({100 * (c.focal_scale - 1):+.2f} %), principal point '
                         f'({du:+.2f}, {dv:+.2f}) px at {config.IMAGE_SIZE[0]}x{config.IMAGE_SIZE[1]}, k1 {c.k1:+.4f}')
        lines.append(f'  baseline {1000 * self.baseline:.2f} mm (nominal {1000 * config.STEREO_BASELINE:.0f} mm, '
                     f'{1000 * (self.baseline - config.STEREO_BASELINE):+.2f})')
        lines.append(f'  head: backlash pan {deg(self.backlash[0]):.3f} tilt {deg(self.backlash[1]):.3f} deg, '
                     f'motor error sd {deg(self.motor_error_sd):.3f} deg per move, joint-state noise sd '
                     f'{deg(self.joint_noise_sd):.3f} deg')
        lo, hi = MAGNITUDES['gain_range']
        lines.append(f'  images: noise sd {self.image_noise_sd:g} grey levels, brightness gain {lo:g} .. {hi:g} '
                     f'and light direction per scene')
        lines.append('  arm joint offsets ' + ', '.join(f'{deg(v):+.3f}' for v in self.arm_offsets) + ' deg')
        lines.append(f'  arm repeatability sd {deg(self.arm_repeatability_sd):.3f} deg per move; link lengths '
                     '(shoulder, upper arm, forearm, wrist to grasp) '
                     + ', '.join(f'{1000 * v:+.2f}' for v in self.link_errors) + ' mm')
        lines.append(f'  arm joint efforts: noise sd {self.arm_effort_noise_sd:g} N m per reading')
        return '\n'.join(lines)


@functools.lru_cache(maxsize=None)
def _arm_urdf_file(link_errors):
    import tempfile
    folder = tempfile.mkdtemp(prefix='eyehand_urdf_')
    path = os.path.join(folder, 'eyehand_arm_true.urdf')
    with open(path, 'w') as f:
        f.write(urdf_model.arm_urdf(link_errors))
    return path


def robot_seed_arg(text):
    """argparse type of every command's --robot-seed: 'ideal' or a non-negative integer, kept as text."""
    import argparse
    try:
        return TrueRobot.parse(text).name
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
