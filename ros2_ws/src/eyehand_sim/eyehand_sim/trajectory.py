"""The arm controller's side of sim_node, without ROS: a trajectory message read and checked as a
JointTrajectoryController checks it (joint names, limits, point count, timing; nothing about the scene) into a
:class:`JointPath`, read from its serialised bytes in slices (:class:`TrajectoryReader`), and the pan/tilt and
gripper commands parsed. Every refusal is a :class:`CommandRejected` whose message is the one logged reason."""
import dataclasses
import math
import struct
import time

import numpy as np
from builtin_interfaces.msg import Time
from eyehand_common.log import short_text

from eyehand_description import config, joints

ARM_JOINTS = config.ARM_JOINTS
FINGER_LIMITS = config.FINGER_TRAVEL
MIN_SEGMENT_S = 0.1          # shortest auto-timed segment, as World.move_arm
START_TOLERANCE = 1e-3       # rad: a t = 0 first point this close to the posture is the start itself
# Longest trajectory: rclpy takes about 9 ms to turn a 1,000-point message into Python objects on the
# spin thread (0.87 s for 100,000), so a longer one is rejected from its serialised length alone.
MAX_TRAJECTORY_POINTS = 1000
MAX_JOINT_NAMES = 64         # a trajectory with more names is rejected before they are read


class CommandRejected(ValueError):
    """A command the node does not execute; the message is the one logged reason."""


def num(value, spec='.4f'):
    """A number in ``spec`` (None: repr), or in 4 significant digits when that is long (1e308 in .4f has 309 digits)."""
    text = repr(float(value)) if spec is None else format(float(value), spec)
    return text if len(text) <= 12 else format(float(value), '.4g')


def values_text(values, first=6):
    """At most ``first`` values of a sequence, short, and how many there are: '[0.1, nan, ... (1000 values)]'."""
    n = len(values)
    items = [num(v, 'g') for v in list(values[:first])]
    return '[' + ', '.join(items) + (f', ... ({n} values)]' if n > first else ']')


def names_text(names, first=6):
    names = [short_text(n, 40) for n in list(names)[:first + 1]]
    return ', '.join(names[:first]) + (', ...' if len(names) > first else '')


@dataclasses.dataclass(frozen=True)
class JointPath:
    """Waypoints of the arm, joined by linear, simultaneous joint changes.

    ``times`` (n,) seconds from the start, ``times[0] == 0``; ``postures``
    (n, 6) rad, ``postures[0]`` the posture the path starts from.
    """

    times: np.ndarray
    postures: np.ndarray

    @property
    def duration(self):
        return float(self.times[-1])

    @property
    def goal(self):
        return self.postures[-1]

    def sample(self, t):
        """(posture (6,), joint velocity (6,)) at ``t`` s; held at the ends."""
        if t <= 0.0:
            return self.postures[0].copy(), np.zeros(6)
        if t >= self.duration:
            return self.goal.copy(), np.zeros(6)
        k = int(np.searchsorted(self.times, t, side='right')) - 1
        t0, t1 = self.times[k], self.times[k + 1]
        q0, q1 = self.postures[k], self.postures[k + 1]
        velocity = (q1 - q0) / (t1 - t0)
        return q0 + (t - t0) * velocity, velocity

    def segments(self):
        return list(zip(self.postures[:-1], self.postures[1:]))


def _fmt_deg(rad):
    return f'{math.degrees(rad):.2f} deg'


def parse_trajectory(joint_names, points, start, max_velocity=config.ARM_MAX_VELOCITY,
                     limits=joints.JOINT_LIMITS):
    """The :class:`JointPath` of a trajectory from ``start``, or CommandRejected.

    ``joint_names``: the trajectory's names (the six arm joints in any
    order); ``points``: [(positions, time_from_start_s)]; ``start`` (6,):
    the current arm posture. All times zero: each segment lasts its largest
    joint change over ``max_velocity`` (at least 0.1 s). Otherwise times
    must increase strictly; a first point at t = 0 is allowed only when it
    is the start posture.
    """
    names = [str(n) for n in joint_names]
    unknown = [n for n in names if n not in ARM_JOINTS]
    if unknown:
        raise CommandRejected(f'unknown joint name(s) {names_text(unknown)}; the arm joints are {", ".join(ARM_JOINTS)}')
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise CommandRejected(f'joint name(s) given twice: {names_text(repeated)}')
    missing = [n for n in ARM_JOINTS if n not in names]
    if missing:
        raise CommandRejected(f'missing joint name(s) {", ".join(missing)}: a trajectory moves all six arm joints')
    if len(points) == 0:
        raise CommandRejected('the trajectory has no points')
    order = [names.index(n) for n in ARM_JOINTS]
    # physics may leave a joint a hair past its limit; the path starts at the limit
    start = np.clip(np.asarray(start, dtype=float).reshape(6), limits[:, 0], limits[:, 1])
    # whole arrays, not a loop per point; the first defect of the lowest point is the reason
    sizes = np.fromiter((len(p) for p, _ in points), dtype=np.int64, count=len(points))
    wrong_size = np.flatnonzero(sizes != len(names))
    n = int(wrong_size[0]) if wrong_size.size else len(points)
    postures = np.array([np.asarray(p, dtype=float) for p, _ in points[:n]], dtype=float).reshape(n, len(names))
    times = np.array([float(t) for _, t in points[:n]], dtype=float)
    defects = []   # (point, check order, reason)
    bad = np.flatnonzero(~np.all(np.isfinite(postures), axis=1))
    if bad.size:
        i = int(bad[0])
        defects.append((i, 1, f'point {i} has a non-finite position ({values_text(postures[i])})'))
    bad = np.flatnonzero(~np.isfinite(times) | (times < 0.0))
    if bad.size:
        i = int(bad[0])
        defects.append((i, 2, f'point {i} has time_from_start {num(times[i], None)} s; it must be finite and >= 0'))
    postures = postures[:, order]
    with np.errstate(invalid='ignore'):
        outside = (postures < limits[:, 0]) | (postures > limits[:, 1])
    rows = np.flatnonzero(np.any(outside, axis=1))
    if rows.size:
        i = int(rows[0])
        j = int(np.flatnonzero(outside[i])[0])
        defects.append((i, 3, f'point {i}: {ARM_JOINTS[j]} = {num(postures[i, j])} rad outside its limits '
                              f'[{limits[j, 0]:.4f}, {limits[j, 1]:.4f}]'))
    if n < len(points):
        defects.append((n, 0, f'point {n} has {int(sizes[n])} positions for {len(names)} joint names'))
    if defects:
        raise CommandRejected(min(defects)[2])
    if np.all(times == 0.0):
        previous, t, timed = start, 0.0, []
        for q in postures:
            t += max(MIN_SEGMENT_S, float(np.max(np.abs(q - previous))) / max_velocity)
            timed.append(t)
            previous = q
        times = np.array(timed)
    elif times[0] == 0.0:
        gap = float(np.max(np.abs(postures[0] - start)))
        if gap > START_TOLERANCE:
            raise CommandRejected(f'point 0 has time_from_start 0 s but is {_fmt_deg(gap)} away from the current '
                                  f'posture; give it a time_from_start > 0')
        times, postures = times[1:], postures[1:]
        if times.size == 0:
            return JointPath(np.zeros(1), start[None, :].copy())
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise CommandRejected(f'time_from_start must increase: point {i} at {num(times[i], "g")} s '
                              f'after point {i - 1} at {num(times[i - 1], "g")} s')
    return JointPath(np.concatenate([[0.0], times]), np.vstack([start[None, :], postures]))


def trajectory_points(msg):
    """[(positions, time_from_start_s)] of a trajectory_msgs/JointTrajectory."""
    return [(p.positions, p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec) for p in msg.points]


class TrajectoryReader:
    """A serialised trajectory_msgs/JointTrajectory (CDR bytes) read in slices.

    rclpy takes about 13 ms to turn a 1,000-point trajectory into Python
    objects in one call on the spin thread (0.87 s for 100,000 points); this
    reads the header at once (``stamp``, ``joint_names``, ``count`` of
    points), so an oversized trajectory is refused from its length alone,
    and then ``read(deadline_s)`` takes the points' positions and
    time_from_start until the deadline (velocities, accelerations and
    efforts are skipped, as the node ignores them). ``points`` are
    [(positions, time_from_start_s)] as :func:`parse_trajectory` takes
    them. CommandRejected when the bytes are not such a message.
    """

    def __init__(self, data):
        self.data = memoryview(data)
        if len(self.data) < 12 or self.data[0] != 0 or self.data[1] not in (0, 1):
            raise CommandRejected(f'malformed message ({len(self.data)} bytes, not a CDR JointTrajectory)')
        self.e = '<' if self.data[1] == 1 else '>'
        self.body = self.data[4:]
        self.pos = 8
        sec, nanosec = struct.unpack_from(self.e + 'iI', self.body, 0)
        self.stamp = Time(sec=sec, nanosec=nanosec)
        self._string()                     # header.frame_id
        names = self._uint32()
        if names > MAX_JOINT_NAMES:
            raise CommandRejected(f'{names} joint names, more than {MAX_JOINT_NAMES}; the arm joints are '
                                  f'{", ".join(ARM_JOINTS)}')
        self.joint_names = [self._string() for _ in range(names)]
        self.count = self._uint32()
        self.points = []

    def _need(self, size, what):
        if size < 0 or self.pos + size > len(self.body):
            raise CommandRejected(f'malformed message: {what} of {size} bytes at byte {self.pos + 4} '
                                  f'of {len(self.data)}')

    def _uint32(self):
        self.pos = (self.pos + 3) & ~3
        self._need(4, 'a length')
        value = struct.unpack_from(self.e + 'I', self.body, self.pos)[0]
        self.pos += 4
        return value

    def _string(self):
        length = self._uint32()
        self._need(length, 'a string')
        text = bytes(self.body[self.pos:self.pos + length]).rstrip(b'\0').decode('utf-8', 'replace')
        self.pos += length
        return text

    def _doubles(self, keep):
        n = self._uint32()
        if n == 0:
            return np.zeros(0)
        self.pos = (self.pos + 7) & ~7
        self._need(8 * n, f'{n} doubles')
        values = np.frombuffer(self.body, dtype=self.e + 'f8', count=n, offset=self.pos) if keep else None
        self.pos += 8 * n
        return values

    @property
    def done(self):
        return len(self.points) == self.count

    def read(self, deadline_s=None):
        """Read points until ``deadline_s`` (perf_counter s; None: all); returns ``done``."""
        while len(self.points) < self.count:
            positions = self._doubles(True)
            for _ in range(3):             # velocities, accelerations, effort
                self._doubles(False)
            self.pos = (self.pos + 3) & ~3
            self._need(8, 'a time_from_start')
            sec, nanosec = struct.unpack_from(self.e + 'iI', self.body, self.pos)
            self.pos += 8
            self.points.append((positions, sec + 1e-9 * nanosec))
            if deadline_s is not None and len(self.points) % 50 == 0 and time.perf_counter() >= deadline_s:
                break
        return self.done


def stamp_text(stamp):
    """A builtin_interfaces/Time as ``<sec>.<nanosec, 9 digits>`` (how logs name a trajectory)."""
    return f'{stamp.sec}.{stamp.nanosec:09d}'


def parse_pan_tilt(data):
    """(pan, tilt, warning or None), clamped to the unit's limits; CommandRejected on a wrong length or NaN."""
    data = np.asarray(data, dtype=float).reshape(-1)
    if data.size != 2:
        raise CommandRejected(f'pan/tilt command has {data.size} values, expected 2 ([pan, tilt] in rad); ignored')
    if not np.all(np.isfinite(data)):
        raise CommandRejected(f'pan/tilt command {values_text(data)} is not finite; ignored')
    pan = float(np.clip(data[0], *config.PAN_LIMITS))
    tilt = float(np.clip(data[1], *config.TILT_LIMITS))
    warning = None
    if (pan, tilt) != (float(data[0]), float(data[1])):
        warning = (f'pan/tilt command ({num(data[0])}, {num(data[1])}) rad clamped to ({pan:.4f}, {tilt:.4f}): '
                   f'pan limits [{config.PAN_LIMITS[0]:.4f}, {config.PAN_LIMITS[1]:.4f}], '
                   f'tilt limits [{config.TILT_LIMITS[0]:.4f}, {config.TILT_LIMITS[1]:.4f}]')
    return pan, tilt, warning


def parse_gripper(data):
    """(finger_left, finger_right targets in m, warning or None) of a gripper command.

    One value: the opening between the pads (0 closes); two: the finger
    joint positions. CommandRejected on another length or NaN.
    """
    data = np.asarray(data, dtype=float).reshape(-1)
    if data.size not in (1, 2):
        raise CommandRejected(f'gripper command has {data.size} values, expected 1 ([opening] in m) '
                              f'or 2 ([finger_left, finger_right] in m); ignored')
    if not np.all(np.isfinite(data)):
        raise CommandRejected(f'gripper command {values_text(data)} is not finite; ignored')
    targets = np.repeat(data / 2.0, 2) if data.size == 1 else data
    clamped = np.clip(targets, *FINGER_LIMITS)
    warning = None
    if not np.array_equal(clamped, targets):
        lo, hi = FINGER_LIMITS
        warning = (f'gripper command {values_text(data)} clamped to finger positions {values_text(clamped)} m '
                   f'(each finger {lo:g} .. {hi:g} m, opening {2 * lo:g} .. {2 * hi:g} m)')
    return float(clamped[0]), float(clamped[1]), warning


@dataclasses.dataclass
class PendingTrajectory:
    """A trajectory being read (TrajectoryReader) and parsed in slices."""

    reader: TrajectoryReader
    path: JointPath = None
    start: np.ndarray = None   # the arm posture the path was parsed from

    @property
    def stamp(self):
        return self.reader.stamp
