"""sim_node under bad and heavy input (issue 12): bounded, rate-limited logs; /joint_states never stalls; no growth."""
import math
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from eyehand_common.interfaces import TOPICS
from eyehand_common.messages import serialize
from eyehand_msgs.msg import ArmControllerStatus, SceneRequest
from eyehand_description import config
from eyehand_sim.sim_node import ARM_JOINTS, LOG_BURST, MAX_LOG_CHARS, MAX_TRAJECTORY_POINTS
from eyehand_sim.world import World

SIM_NODE = pathlib.Path(sys.executable).parent / 'sim_node'
WAIT_S = 60.0
MAX_GAP_S = 0.050
TIMING_ATTEMPTS = 3
ACCEPTED, DONE, REJECTED = ArmControllerStatus.ACCEPTED, ArmControllerStatus.DONE, ArmControllerStatus.REJECTED


def _rss_mb():
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0


def test_scene_resets_do_not_grow_the_process():
    # Before the fix a reset of 31 objects kept about 135 kB (13.5 MB per 100 resets); after it the
    # growth measured 0.02 MB per 100. 2 MB per 100 resets leaves room for allocator noise.
    with World(seed=0) as world:
        for seed in range(30):             # warm-up: allocator pools, the renderer's buffers
            world.reset(seed)
            world.render('left')
        before = _rss_mb()
        for seed in range(200):
            world.reset(seed)
            if seed % 20 == 0:
                world.render('left')
        growth_per_100 = (_rss_mb() - before) / 2.0
    assert growth_per_100 < 2.0, f'{growth_per_100:.2f} MB per 100 resets'


def test_path_check_in_slices_agrees_with_the_whole_check():
    with World(seed=0, num_objects=0) as world:
        home = np.array(config.ARM_HOME)
        down = home.copy()
        down[1] += 1.2                    # the shoulder far down: into the table
        postures = np.linspace(home, down, 40)
        whole = world.path_check(postures)
        whole.run()
        sliced = world.path_check(postures)
        slices = 0
        while not sliced.run(time.perf_counter()):      # one configuration per slice
            slices += 1
            np.testing.assert_allclose(world.arm_joints(), home)   # the world is back after every slice
        assert whole.collides and sliced.collides and whole.segment == sliced.segment
        assert slices == sliced.configurations - 1 > 10


class Watcher:
    """Client node: /joint_states arrival times (wall), statuses, publishers for every sim_node input."""

    def __init__(self, proc, lines):
        import rclpy

        self.proc, self.stderr = proc, lines
        self.node = n = rclpy.create_node('sim_node_faults_test')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self.arrivals, self.status = [], []
        t = TOPICS['/joint_states']
        # the publisher's send time (wall, ns): a stall of this test process does not count as the node's
        n.create_subscription(t.type, t.name, lambda m, info: self.arrivals.append(info['source_timestamp'] * 1e-9),
                              t.qos)
        t = TOPICS['/arm_controller/status']
        n.create_subscription(t.type, t.name, self.status.append, t.qos)
        self.pubs = {name: n.create_publisher(TOPICS[name].type, name, TOPICS[name].qos)
                     for name in ('/arm_controller/joint_trajectory', '/pan_tilt_controller/commands',
                                  '/gripper_controller/commands', '/sim/scene_request')}

    def spin_until(self, predicate, timeout_s=WAIT_S, what='condition'):
        end = time.monotonic() + timeout_s
        while not predicate():
            if self.proc.poll() is not None:
                raise AssertionError(f'sim_node exited with {self.proc.returncode}:\n' + ''.join(self.stderr[-20:]))
            assert time.monotonic() < end, f'timed out waiting for {what}:\n' + ''.join(self.stderr[-20:])
            self.executor.spin_once(timeout_sec=0.005)

    def status_of(self, sec, kinds):
        return [s for s in self.status if s.trajectory_stamp.sec == sec and s.status in kinds]

    def longest_gap(self, since):
        t = [a for a in self.arrivals if a >= since]
        return max(np.diff(t)) if len(t) > 1 else math.inf


@pytest.fixture(scope='module')
def watcher(ros):
    args = [str(SIM_NODE), '--ros-args', '-p', 'num_objects:=30', '-p', 'seed:=3']
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, '')), daemon=True)
    reader.start()
    w = None
    try:
        w = Watcher(proc, lines)
        w.spin_until(lambda: len(w.arrivals) > 20, what='joint states')
        yield w
    finally:
        if w is not None:
            w.executor.remove_node(w.node)
            w.node.destroy_node()
            w.executor.shutdown()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        reader.join(timeout=5)


def _shared_memory_segments(pid):
    """Sizes of the Fast DDS shared-memory segments process ``pid`` has mapped (not its ports)."""
    sizes = {}
    with open(f'/proc/{pid}/maps') as f:
        for line in f:
            path = line.split()[-1]
            if path.startswith('/dev/shm/fastrtps_') and '_port' not in path and os.path.exists(path):
                sizes[path] = os.path.getsize(path)
    return sorted(sizes.values())


def test_sim_node_takes_a_shared_memory_segment_that_holds_seconds_of_images(watcher):
    """Fast DDS's default segment (512 KiB) holds two 320x240 stereo images. A reader busy with a sample holds
    its buffer, so with a few subscribers kept from running on a loaded machine sim_node's next write, even
    of /clock, waited for one: a fault catalogue run caught physics in ``publish`` 45 ms and more (the
    /joint_states gaps of 57-120 ms). sim_node's own profile (fastdds_profile.xml) makes it 16 MiB."""
    assert any('16 MiB shared-memory segment' in line for line in watcher.stderr), ''.join(watcher.stderr[-20:])
    sizes = _shared_memory_segments(watcher.proc.pid)
    assert sizes and max(sizes) >= 16 * 2**20, sizes


def test_the_middleware_profile_yields_to_the_users_own(tmp_path):
    from eyehand_sim.sim_node import FASTDDS_PROFILE, middleware_profile

    env = {}
    assert middleware_profile(env, cwd='/nonexistent')[0] == FASTDDS_PROFILE
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': FASTDDS_PROFILE} and os.path.exists(FASTDDS_PROFILE)
    for mine in ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}, {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'},
                 {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        env = dict(mine)
        profile, note = middleware_profile(env, cwd='/nonexistent')
        assert profile is None and env == mine and note
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<dds/>')
    env = {}
    assert middleware_profile(env, cwd=str(tmp_path))[0] is None and env == {}


def _trajectory(sec, postures, dt=0.01):
    points = [JointTrajectoryPoint(positions=[float(v) for v in q],
                                   time_from_start=Duration(sec=int((k + 1) * dt),
                                                            nanosec=int(round(((k + 1) * dt % 1) * 1e9)) % 10**9))
              for k, q in enumerate(postures)]
    return JointTrajectory(header=JointTrajectory().header.__class__(stamp=Time(sec=sec)),
                           joint_names=list(ARM_JOINTS), points=points)


def _gap_bound(w):
    """The bound on a /joint_states gap: 50 ms, or the longest gap of 3 quiet seconds + 25 ms.

    On a loaded machine (other jobs on its 2 cores) the node is descheduled now and then with no
    command at all; a stall of the spin thread, as the synchronous check of a 999-point path
    was (0.3 to 0.8 s), is far longer than either.
    """
    t_quiet = time.time()
    w.spin_until(lambda: time.time() > t_quiet + 3.0)
    quiet = w.longest_gap(t_quiet)
    bound = max(MAX_GAP_S, quiet + 0.025)
    print(f'quiet: longest /joint_states gap {quiet * 1000:.1f} ms; bound {bound * 1000:.1f} ms')
    return bound


def _send_and_measure(w, msg, kinds):
    """Publish ``msg``, wait for its status among ``kinds`` plus 0.5 s; (status, longest /joint_states gap)."""
    sec = msg.header.stamp.sec
    data = serialize(msg)       # before the clock starts: serialising 100,000 points takes this process a second
    t0 = time.time()
    w.pubs['/arm_controller/joint_trajectory'].publish(data)
    w.spin_until(lambda: w.status_of(sec, kinds), what=f'status of trajectory {sec}')
    t_status = time.time()
    w.spin_until(lambda: time.time() > t_status + 0.5, what='half a second more')
    return w.status_of(sec, kinds)[0], w.longest_gap(t0), t_status - t0


def _within(bound, what, measure):
    """The longest /joint_states gap of ``measure(attempt)``, tried again while it is not under ``bound``,
    TIMING_ATTEMPTS times in all: a node that stalls on the input stalls every time, a loaded machine that
    descheduled it (51.7 ms against a 50 ms bound in one CI run) does not."""
    gaps = []
    for attempt in range(TIMING_ATTEMPTS):
        gaps.append(measure(attempt))
        print(f'{what}: longest /joint_states gap {gaps[-1] * 1000:.1f} ms')
        if gaps[-1] < bound:
            return
    pytest.fail(f'{what}: /joint_states gaps of {", ".join(f"{g * 1000:.1f}" for g in gaps)} ms in '
                f'{TIMING_ATTEMPTS} attempts, bound {bound * 1000:.1f} ms')


@pytest.mark.processes
def test_joint_states_never_stall_on_big_valid_or_colliding_trajectories(watcher):
    w = watcher
    home = np.array(config.ARM_HOME)
    bound = _gap_bound(w)

    def big(attempt):       # 100,000 points: refused from its length before rclpy parses it
        status, gap, _ = _send_and_measure(w, _trajectory(1 + 100 * attempt, np.tile(home, (100_000, 1))),
                                           (REJECTED, ACCEPTED))
        assert status.status == REJECTED and f'more than the limit of {MAX_TRAJECTORY_POINTS}' in status.reason
        return gap
    _within(bound, '100,000 points', big)
    running = []

    def valid(attempt):     # 999 points, valid: a small circle of the wrist and base over 10 s, checked between steps
        k = np.arange(999)[:, None]
        wave = home + 0.2 * np.sin(2 * np.pi * k / 998) * np.array([[1, 0, 0, 0, 1, 0]])
        running.append(2 + 100 * attempt)
        status, gap, took = _send_and_measure(w, _trajectory(running[-1], wave), (REJECTED, ACCEPTED))
        assert status.status == ACCEPTED, status.reason
        print(f'999 points: accepted after {took:.2f} s')
        return gap
    _within(bound, '999 points', valid)

    def into_table(attempt):  # the shoulder swept down into the table, 999 points: executed, physics stops it
        down = home.copy()
        down[1] = config.ARM_JOINT_LIMITS[1][1] - 0.01
        running.append(3 + 100 * attempt)
        status, gap, took = _send_and_measure(w, _trajectory(running[-1], np.linspace(home, down, 999)),
                                              (REJECTED, ACCEPTED))
        assert status.status == ACCEPTED, status.reason
        print(f'into the table: accepted after {took:.2f} s')
        return gap
    _within(bound, 'into the table', into_table)

    def scene(attempt):     # 30 objects built between physics steps (at once they stalled them 25-33 ms, 85 loaded)
        t0, mark = time.time(), len(w.stderr)
        w.pubs['/sim/scene_request'].publish(SceneRequest(seed=8 + attempt))
        w.spin_until(lambda: any(f'scene reset: seed {8 + attempt},' in line for line in w.stderr[mark:]),
                     what='the scene reset')
        w.spin_until(lambda: time.time() > t0 + 1.0)
        return w.longest_gap(t0)
    _within(bound, 'scene reset', scene)


@pytest.mark.processes
def test_floods_of_bad_commands_log_bounded_rate_limited_lines_and_the_node_runs_on(watcher):
    w = watcher
    bound = _gap_bound(w)
    mark = len(w.stderr)
    t0 = time.monotonic()
    huge = Float64MultiArray(data=[1e308, -1e308])
    long_names = JointTrajectory(joint_names=['x' * 100_000] + list(ARM_JOINTS[1:]),
                                 points=[JointTrajectoryPoint(positions=[0.0] * 6, time_from_start=Duration(sec=1))])
    bad = [('/pan_tilt_controller/commands', huge), ('/pan_tilt_controller/commands', Float64MultiArray(data=[0.1] * 10)),
           ('/gripper_controller/commands', Float64MultiArray(data=[1e308])),
           ('/gripper_controller/commands', Float64MultiArray(data=[math.nan] * 1000)),
           ('/arm_controller/joint_trajectory', long_names),
           ('/sim/scene_request', SceneRequest(seed=1, num_objects=4_000_000_000)),
           ('/sim/scene_request', SceneRequest(seed=1, place_brick=True, brick_x=1e308))]

    def flood(attempt):
        t0_wall = time.time()
        for _ in range(40):              # 40 rounds in about 2 s: a flood of 280 messages
            for topic, msg in bad:
                w.pubs[topic].publish(msg)
            w.spin_until(lambda: True)
            end = time.monotonic() + 0.05
            w.spin_until(lambda: time.monotonic() > end)
        end = time.monotonic() + 1.5
        w.spin_until(lambda: time.monotonic() > end)
        assert w.proc.poll() is None
        if attempt == 0:
            logged = [line for line in w.stderr[mark:] if '[ERROR]' in line or '[WARN]' in line]
            assert logged, 'nothing was logged'
            assert max(len(line) for line in logged) < MAX_LOG_CHARS + 150      # the logger's prefix and the count
            assert not any('0' * 40 in line or 'x' * 100 in line for line in logged)
            for topic in ('/pan_tilt_controller/commands', '/gripper_controller/commands', '/sim/scene_request',
                          '/arm_controller/joint_trajectory'):
                mine = [line for line in logged if f'{topic}:' in line]
                seconds = time.monotonic() - t0
                assert 1 <= len(mine) <= LOG_BURST + 2 * (seconds + 1), (topic, len(mine))
            assert any('not logged' in line for line in logged)
        return w.longest_gap(t0_wall)
    _within(bound, 'flood of 280 bad messages', flood)
    # the node still obeys good commands
    n = len(w.arrivals)
    w.spin_until(lambda: len(w.arrivals) > n + 10, what='joint states after the flood')


@pytest.mark.processes
def test_a_newer_trajectory_or_a_scene_reset_aborts_a_long_running_one_and_a_goal_then_succeeds(watcher):
    """A 999-point trajectory is read and accepted at once (the controller checks the message, not the scene) and
    runs for minutes; a newer trajectory or a scene reset aborts it, and a goal after that succeeds."""
    w = watcher
    home = np.array(config.ARM_HOME)
    swing = np.tile(home, (999, 1))     # the base swung +-0.5 rad 999 times, 0.5 s a point
    swing[:, 0] += 0.5 * (-1.0) ** np.arange(999)
    for sec, cancel, reason in ((11, 'trajectory', 'replaced by trajectory 12.000000000'), (13, 'scene', 'scene reset')):
        w.pubs['/arm_controller/joint_trajectory'].publish(_trajectory(sec, swing, dt=0.5))
        w.spin_until(lambda: w.status_of(sec, (ACCEPTED, REJECTED)), what=f'trajectory {sec} accepted')
        assert w.status_of(sec, (ACCEPTED, REJECTED))[0].status == ACCEPTED
        if cancel == 'trajectory':
            w.pubs['/arm_controller/joint_trajectory'].publish(_trajectory(12, [home + 0.05], dt=1.0))
            w.spin_until(lambda: w.status_of(12, (DONE,)), what='the newer trajectory done')
        else:
            w.pubs['/sim/scene_request'].publish(SceneRequest(seed=5))
        w.spin_until(lambda: w.status_of(sec, (ArmControllerStatus.ABORTED,)), what=f'trajectory {sec} aborted')
        assert w.status_of(sec, (ArmControllerStatus.ABORTED,))[0].reason == reason
    w.pubs['/arm_controller/joint_trajectory'].publish(_trajectory(14, [home + 0.1], dt=1.0))
    w.spin_until(lambda: w.status_of(14, (DONE,)), what='a goal after the cancellations')
    assert w.proc.poll() is None
