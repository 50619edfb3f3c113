"""``eval_combined``: the paper's combined experiment on the running node graph, in physics.

Each trial puts the brick at a random pose in the reachable region among
the other objects (``/sim/scene_request``), sends the goal "red" to the
foveation node, and waits for its ``/foveation/result`` and the grasp
node's ``/grasp/result``. Success is judged on the simulator's ground truth
(``/sim/scene_state``, evaluation only): the brick lifted by at least
``--lift-min-m`` (5 cm) and still that high ``--hold-s`` (1 s, sim time)
later. Brick poses and scene seeds come from ``generator(seed, 'eval')``.

The driver talks to a running graph (``scripts/run_graph.sh`` starts one),
or starts sim_node, foveation_node and grasp_node itself with
``--start-graph``.

A trial lost to a node that died or restarted (seen in the ROS graph: the
node's name gone, a new instance of it among the endpoints, or ``/clock``
jumping back when sim_node restarts) is recorded as failed, outcome
``node_lost`` with the reason; the driver then waits for the graph to be
whole again (``--graph-timeout-s``) and goes on with the next trial. If it
does not come back, the run stops with that error and the trials done.
"""
import argparse
import collections
import datetime
import json
import math
import os
import signal
import sys
import tempfile
import time

import numpy as np
import rclpy
from eyehand_msgs.msg import SceneRequest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from eyehand_common.interfaces import (
    CLOCK, FOVEATION_GOAL, FOVEATION_RESULT, GRASP_RESULT, SCENE_REQUEST, SCENE_STATE, TOPICS, TRIAL_TABLE,
    stamp_seconds,
)
from eyehand_common.node import EyehandNode, StopRequest
from eyehand_common.provenance import provenance
from eyehand_common.seeds import generator
from eyehand_description import config
from eyehand_foveation.controller import default_model_path as default_foveation_model
from eyehand_grasp.paths import default_model_path as default_grasp_model
from eyehand_sim.true_robot import robot_seed_arg

from .graph_processes import NODES, GraphError, GraphProcesses


PAPER = {'trials': 10, 'fixated': 9, 'grasped': 6, 'mean_saccades': 2.9, 'journal_fixated_and_grasped': 0.94}
# the driver keeps every result and every 10 Hz ground-truth sample between two spins
INBOX_DEPTH = 100
# Our side seeing a subscriber matched does not mean that subscriber has matched our writer yet, and a
# volatile reader drops what a writer sent before it knew the writer. DDS shows no remote match state,
# so the driver gives discovery this long (wall clock) after the graph looks complete...
DISCOVERY_SETTLE_S = 1.0
# ...and repeats a scene request the simulator has not answered in this long (a reset takes well under
# a second; a repeated request of the same seed and pose rebuilds the same scene before the goal is sent).
SCENE_REQUEST_REPEAT_S = 10.0
# How often (wall clock) a waiting driver asks the ROS graph whether a node left or was replaced.
GRAPH_CHECK_S = 0.5
# The driver's topics: the endpoints each node has on them tell one instance of a node from the next (a
# restarted node has new endpoint GIDs, while DDS may list the killed one until its lease runs out).
WATCHED_TOPICS = (SCENE_REQUEST, FOVEATION_GOAL, CLOCK, SCENE_STATE, FOVEATION_RESULT, GRASP_RESULT)
# Once the driver sees a restarted node whole, the other nodes may not have discovered it yet (a grasp
# node that met the restarted sim's clock 1.6 s after the driver did failed the next trial with a clock
# jump, on 2 loaded cores); DDS shows no remote match, so the driver gives them this long (wall clock).
RESTART_SETTLE_S = 3.0


class NodeLost(GraphError):
    """A node of the graph left it or was restarted during a trial; ``nodes`` are the ones concerned."""

    def __init__(self, reason, nodes):
        super().__init__(reason)
        self.nodes = tuple(nodes)


def brick_poses(n, seed):
    """(n, 3) brick (x, y, yaw) uniform in the reachable rectangle, and n scene seeds; trial i is
    the same whatever n."""
    rng = generator(seed, 'eval')
    poses, scene_seeds = np.empty((n, 3)), np.empty(n, dtype=np.int64)
    for i in range(n):
        poses[i] = (rng.uniform(*config.REACHABLE_RECT_X), rng.uniform(*config.REACHABLE_RECT_Y),
                    rng.uniform(-math.pi, math.pi))
        scene_seeds[i] = rng.integers(0, 2**31 - 1)
    return poses, scene_seeds


def _stamp_s(header):
    return stamp_seconds(header.stamp)


# What the driver keeps of a /sim/scene_state (10 Hz of 31 objects each): the whole messages, some hundred
# Python objects apiece, were the bulk of what it allocated per trial
SceneSample = collections.namedtuple('SceneSample', 'stamp_s seed brick_z objects request_id arm_contacts')


def scene_sample(msg):
    return SceneSample(_stamp_s(msg.header), int(msg.seed), float(msg.brick_pose.position.z), len(msg.objects),
                       int(msg.request_id), int(msg.arm_contacts))


def _inbox_qos(qos):
    """The contract's ``qos`` with a deeper history: a driver busy judging a trial must not lose a sample."""
    return QoSProfile(history=qos.history, depth=max(qos.depth, INBOX_DEPTH), reliability=qos.reliability,
                      durability=qos.durability)


class TrialDriver(EyehandNode):
    """eval_combined's node: runs combined-experiment trials on the graph's topics, on sim time.

    Scene requests and goals are published, scene states, foveation and grasp results collected into
    lists that :meth:`trial` reads; :meth:`wait` spins the driver's own executor until a condition
    holds, checking ``liveness`` (a callable raising GraphError when a node died) meanwhile.
    """

    def __init__(self, goal_colour='red', liveness=None, nodes=NODES, stop=None, **kwargs):
        kwargs.setdefault('parameter_overrides', [Parameter('use_sim_time', value=True)])
        super().__init__('eval_combined', **kwargs)
        self.goal_colour = goal_colour
        self.stop = stop
        # scene request ids from a random start: a restarted driver's first id is not the last one's
        self.request_id = int.from_bytes(os.urandom(4), 'little') % 0xFFFFFFFF
        self.liveness = liveness
        self.expected_nodes = tuple(nodes)
        self.scenes, self.foveations, self.grasps = [], [], []
        self.scene_pub = self.create_publisher(TOPICS[SCENE_REQUEST].type, SCENE_REQUEST, TOPICS[SCENE_REQUEST].qos)
        self.goal_pub = self.create_publisher(TOPICS[FOVEATION_GOAL].type, FOVEATION_GOAL, TOPICS[FOVEATION_GOAL].qos)
        self.table_pub = self.create_publisher(TOPICS[TRIAL_TABLE].type, TRIAL_TABLE, TOPICS[TRIAL_TABLE].qos)
        self.inboxes = {}
        for name, keep in ((SCENE_STATE, lambda m: self.scenes.append(scene_sample(m))),
                           (FOVEATION_RESULT, self.foveations.append), (GRASP_RESULT, self.grasps.append)):
            t = TOPICS[name]
            self.inboxes[name] = self.create_subscription(t.type, name, keep, _inbox_qos(t.qos))
        # the sim's clock as received (the node clock follows it too): a step back means sim_node restarted
        self.last_clock_s, self.peak_clock_s, self.clock_jumps = None, 0.0, []
        self.create_subscription(TOPICS[CLOCK].type, CLOCK, self.on_clock, TOPICS[CLOCK].qos)
        self.watching, self.lost = False, None
        self.known_endpoints, self.next_graph_check = None, 0.0
        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)

    def spin_once(self, timeout_s):
        # a stop request (StopRequest, the signal handler) ends the run here, between callbacks: an
        # exception raised inside one (a message being converted) came out as pybind11's RuntimeError
        self.executor_.spin_once(timeout_sec=timeout_s)
        if self.stop is not None and self.stop.requested:
            raise KeyboardInterrupt

    def on_clock(self, msg):
        t = stamp_seconds(msg.clock)
        if self.last_clock_s is not None and t < self.last_clock_s:
            self.clock_jumps.append((self.last_clock_s, t))
        self.last_clock_s = t
        self.peak_clock_s = max(self.peak_clock_s, t)

    def check_stamp(self, header, t_scene, what):
        """A result stamped before the trial's scene comes from a sim clock that started over (its /clock
        may reach the driver after the result does)."""
        t = _stamp_s(header)
        if 0.0 < t < t_scene - 1e-9:
            raise NodeLost(f'sim_node restarted (sim clock jumped back from {max(t_scene, self.peak_clock_s):.1f} s '
                           f'to {t:.1f} s, the stamp of the {what})', ['sim_node'])

    def endpoints(self):
        """{node name: {(topic, 'publisher' | 'subscription'): set of endpoint GIDs}} of the expected nodes."""
        found = {n: {} for n in self.expected_nodes}
        for topic in WATCHED_TOPICS:
            for kind, infos in (('publisher', self.get_publishers_info_by_topic(topic)),
                                ('subscription', self.get_subscriptions_info_by_topic(topic))):
                for info in infos:
                    if info.node_name in found:
                        found[info.node_name].setdefault((topic, kind), set()).add(bytes(info.endpoint_gid))
        return found

    def remember_graph(self):
        """Take the graph as it is now as the healthy one, against which later changes are faults."""
        self.known_endpoints = self.endpoints()
        self.clock_jumps.clear()
        self.peak_clock_s = self.last_clock_s or 0.0
        self.next_graph_check = 0.0

    def graph_fault(self):
        """NodeLost for a node that left or was replaced since :meth:`remember_graph`, else None."""
        if self.clock_jumps:
            before, after = self.clock_jumps[0]
            return NodeLost(f'sim_node restarted (sim clock jumped back from {before:.1f} s to {after:.1f} s)',
                            ['sim_node'])
        if self.known_endpoints is None or time.monotonic() < self.next_graph_check:
            return None
        self.next_graph_check = time.monotonic() + GRAPH_CHECK_S
        names = set(self.get_node_names())
        gone = [n for n in self.expected_nodes if n not in names]
        if gone:
            return NodeLost(' and '.join(gone) + ' left the graph', gone)
        now = self.endpoints()
        for name, known in self.known_endpoints.items():
            old = set().union(*known.values())
            current = set().union(*now[name].values())
            if current - old:
                return NodeLost(f'{name} restarted (a new {name} joined the graph)', [name])
            if old and not current:
                return NodeLost(f'{name} left the graph (its endpoints are gone)', [name])
        return None

    def replaced(self, names):
        """Whether each of ``names`` has a new instance with every endpoint the healthy one had."""
        now = self.endpoints()
        for name in names:
            known = (self.known_endpoints or {}).get(name, {})
            old = set().union(*known.values()) if known else set()
            if any(not (now[name].get(key, set()) - old) for key in known):
                return False
        return True

    def recover(self, lost, timeout_s, subscribers=1):
        """After :class:`NodeLost` ``lost``: wait until the nodes concerned are back (new instances with all
        their endpoints) and the graph is complete, then take it as the healthy one. A GraphError says what
        is still missing after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while True:
            self.clock_jumps.clear()   # the new sim's clock starting over is expected now
            if not lost.nodes or self.replaced(lost.nodes):
                break
            if self.liveness is not None:
                self.liveness()
            if time.monotonic() > end:
                raise GraphError(f'{lost}; not back within {timeout_s:g} s: no new '
                                 + ', '.join(lost.nodes) + ' with all its topics')
            self.spin_once(0.05)
        try:
            self.wait_for_graph(max(0.1, end - time.monotonic()), subscribers)
        except GraphError as exc:
            raise GraphError(f'{lost}; not back: {exc}') from None
        settled = time.monotonic() + RESTART_SETTLE_S
        while time.monotonic() < settled:
            self.spin_once(0.05)
        self.remember_graph()

    def destroy(self):
        # the last trial table reaches its readers (a viewer) before the driver goes
        try:
            self.table_pub.wait_for_all_acked(Duration(seconds=1.0))
        except RCLError:   # the context is gone already
            pass
        self.executor_.shutdown()
        self.destroy_node()

    def sim_time(self):
        """Seconds of sim time, None before the first /clock (the node runs with use_sim_time)."""
        ns = self.get_clock().now().nanoseconds
        return ns * 1e-9 if ns > 0 else None

    def wait(self, predicate, timeout_s, what):
        end = time.monotonic() + timeout_s
        while True:
            if self.watching:
                # before the answer: results that come after a restart (a goal ended by the clock jump) are
                # the fault's, not the trial's
                fault = self.graph_fault()
                if fault is not None:
                    raise fault
            value = predicate()
            if value:
                if self.watching:   # an answer is only the trial's if no node was replaced meanwhile
                    self.next_graph_check = 0.0
                    fault = self.graph_fault()
                    if fault is not None:
                        raise fault
                return value
            if self.liveness is not None:   # a process of --start-graph that ended stops the run
                self.liveness()
            if time.monotonic() > end:
                raise GraphError(f'{what}: nothing within {timeout_s:g} s')
            self.spin_once(0.05)

    def missing(self, subscribers=1):
        """What the graph still lacks for a trial (empty when ready), in words."""
        lacking = []
        names = set(self.get_node_names())
        lacking += [f'node {n}' for n in self.expected_nodes if n not in names]
        for pub in (self.scene_pub, self.goal_pub):
            count = pub.get_subscription_count()
            if count < subscribers:
                lacking.append(f'subscribers of {pub.topic_name} ({count} of {subscribers} matched)')
        for name, sub in self.inboxes.items():
            if sub.get_publisher_count() < 1:
                lacking.append(f'a publisher of {name}')
        if self.count_publishers(CLOCK) < 1:
            lacking.append(f'a publisher of {CLOCK}')
        elif self.sim_time() is None:
            lacking.append(f'a message on {CLOCK}')
        return lacking

    def wait_for_graph(self, timeout_s, subscribers=1):
        """Until the graph is up: its nodes listed, ``subscribers`` readers matched on the scene request and
        goal topics (2 when a bag recorder must see them too), publishers matched on the result topics and
        sim time running. On timeout, a GraphError names what is still missing."""
        end = time.monotonic() + timeout_s
        while True:
            lacking = self.missing(subscribers)
            if not lacking:
                settled = time.monotonic() + DISCOVERY_SETTLE_S
                while time.monotonic() < settled:
                    self.spin_once(0.05)
                return
            if self.liveness is not None:
                self.liveness()
            if time.monotonic() > end:
                raise GraphError(f'the graph did not come up within {timeout_s:g} s: missing ' + '; '.join(lacking))
            self.spin_once(0.05)

    def simulated_robot(self, timeout_s, node='sim_node'):
        """sim_node's ``robot_seed`` parameter as a string ('ideal' or the seed), asked over its
        get_parameters service; GraphError when it does not answer within ``timeout_s``."""
        client = self.create_client(GetParameters, f'/{node}/get_parameters')
        try:
            end = time.monotonic() + timeout_s
            while not client.service_is_ready():
                if time.monotonic() > end:
                    raise GraphError(f"{node}'s parameter service did not come up within {timeout_s:g} s")
                self.spin_once(0.05)
            future = client.call_async(GetParameters.Request(names=['robot_seed']))
            while not future.done():
                if time.monotonic() > end:
                    raise GraphError(f'{node} did not say its robot_seed within {timeout_s:g} s')
                self.spin_once(0.05)
            values = future.result().values
            if not values or values[0].type == ParameterType.PARAMETER_NOT_SET:
                raise GraphError(f'{node} has no robot_seed parameter')
            return str(parameter_value_to_python(values[0]))
        finally:
            self.destroy_client(client)

    def reset_scene(self, scene_seed, pose, num_objects, timeout_s):
        """Request the scene and wait for the state that answers it: its request_id is this request's (a scene
        state of the same seed published before the reset, in flight or periodic, does not answer it)."""
        before = len(self.scenes)
        x, y, yaw = (float(v) for v in pose)
        self.request_id = self.request_id % 0xFFFFFFFF + 1
        request = SceneRequest(seed=int(scene_seed), num_objects=int(num_objects), place_brick=True,
                               brick_x=x, brick_y=y, brick_yaw=yaw, request_id=self.request_id)
        sent = [-math.inf]

        def fresh():
            state = next((s for s in self.scenes[before:] if s.request_id == request.request_id), None)
            if state is None and time.monotonic() - sent[0] >= SCENE_REQUEST_REPEAT_S:
                if sent[0] > -math.inf:
                    self.get_logger().warning(f'no answer to scene request {scene_seed} in '
                                              f'{SCENE_REQUEST_REPEAT_S:g} s: sending it again')
                self.scene_pub.publish(request)
                sent[0] = time.monotonic()
            return state
        return self.wait(fresh, timeout_s, f'scene {scene_seed} on {SCENE_STATE}')

    def arm_contacts(self, t, timeout_s):
        """Ground truth: how often the arm touched the brick or the table with the gripper open, in this scene
        until the first scene state stamped at or after ``t``."""
        state = self.wait(lambda: next((s for s in self.scenes if s.stamp_s >= t - 1e-9
                                        and s.request_id == self.request_id), None), timeout_s,
                          f'arm contacts at sim time {t:.2f} s on {SCENE_STATE}')
        return state.arm_contacts

    def brick_heights(self, t0, t1, timeout_s):
        """[(stamp, brick z)] of the scene states stamped in [t0, t1], once one at or after t1 arrived."""
        self.wait(lambda: any(s.stamp_s >= t1 - 1e-9 for s in self.scenes), timeout_s,
                  f'brick ground truth at sim time {t1:.2f} s on {SCENE_STATE}')
        heights = [(s.stamp_s, s.brick_z) for s in self.scenes if t0 - 1e-9 <= s.stamp_s <= t1 + 1e-9]
        if not heights:
            raise GraphError(f'no {SCENE_STATE} stamped between {t0:.2f} and {t1:.2f} s: run sim_node with '
                             f'scene_state_rate_hz > 1')
        return heights

    def trial(self, index, scene_seed, pose, num_objects=0, lift_min_m=0.05, hold_s=1.0, timeout_s=120.0):
        """One trial's record. A node lost meanwhile (:meth:`graph_fault`) ends it as outcome 'node_lost'
        with the reason, and ``self.lost`` holds the NodeLost for :meth:`recover`."""
        start = time.monotonic()
        record = {'trial': int(index), 'scene_seed': int(scene_seed),
                  'brick_pose': {'x': float(pose[0]), 'y': float(pose[1]), 'yaw': float(pose[2])}}
        self.lost = None
        self.watching = True
        try:
            return self._trial(record, start, scene_seed, pose, num_objects, lift_min_m, hold_s, timeout_s)
        except NodeLost as lost:
            self.lost = lost
            self.get_logger().error(f'trial {index} lost: {lost}')
            record.setdefault('fixated', False)
            record.setdefault('saccades', 0)
            record.update(outcome='node_lost', reason=str(lost), lifted=False, grasped=False,
                          seconds=round(time.monotonic() - start, 2))
            return record
        finally:
            self.watching = False

    def _trial(self, record, start, scene_seed, pose, num_objects, lift_min_m, hold_s, timeout_s):
        state = self.reset_scene(scene_seed, pose, num_objects, timeout_s)
        z0, t_scene = state.brick_z, state.stamp_s
        record['brick_pose']['z'] = z0
        record['objects'] = state.objects
        # results of earlier trials are not kept: a FoveationResult carries its foveated image
        # (the driver grew about 180 kB per trial in scripts/soak.py)
        del self.scenes[:-1]
        del self.foveations[:], self.grasps[:]
        n_fov, n_grasp = 0, 0
        self.goal_pub.publish(String(data=self.goal_colour))
        fov = self.wait(lambda: next((f for f in self.foveations[n_fov:] if f.goal_colour == self.goal_colour),
                                     None), timeout_s, f'{FOVEATION_RESULT} for goal {self.goal_colour!r}')
        self.check_stamp(fov.header, t_scene, 'foveation result')
        record.update(fixated=bool(fov.success), saccades=int(fov.saccade_count),
                      centre_region=float(fov.centre_region),
                      gaze={'pan': float(fov.pan), 'tilt': float(fov.tilt), 'vergence': float(fov.vergence)})
        grasp = self.wait(lambda: self.grasps[n_grasp] if len(self.grasps) > n_grasp else None, timeout_s,
                          f'{GRASP_RESULT} after the foveation result')
        self.check_stamp(grasp.header, t_scene, 'grasp result')
        plan = grasp.plan
        record.update(outcome=str(grasp.outcome), reason=str(grasp.reason), grasp_node_success=bool(grasp.success),
                      pre_grasp_posture=[float(v) for v in plan.pre_grasp_posture],
                      grasp_posture=[float(v) for v in plan.grasp_posture],
                      recall_distance=float(plan.recall_distance), winning_unit=int(plan.winning_unit),
                      recalls=int(grasp.recalls), refusals=int(grasp.refusals),
                      contacts=self.arm_contacts(_stamp_s(grasp.header), timeout_s))
        lifted = held = False
        if grasp.success:
            # ground truth from the lift's end through the hold: the brick must stay up all along
            t_lift = _stamp_s(grasp.header)
            heights = self.brick_heights(t_lift, t_lift + hold_s, timeout_s)
            gains = [z - z0 for _, z in heights]
            record.update(lift_m=float(gains[0]), hold_lift_m=float(gains[-1]), hold_min_lift_m=float(min(gains)),
                          hold_samples=len(gains))
            lifted = gains[0] >= lift_min_m
            held = lifted and min(gains) >= lift_min_m
            if not held:
                record['outcome'] = 'dropped' if lifted else 'not_lifted'
        record.update(lifted=bool(lifted), grasped=bool(held), seconds=round(time.monotonic() - start, 2))
        return record


def summarise(records, seed, robot_seed=None):
    fixated = [r for r in records if r['fixated']]
    saccades = [r['saccades'] for r in fixated]
    return {'trials': len(records), 'seed': int(seed), 'robot_seed': robot_seed, 'fixated': len(fixated),
            'grasped': sum(1 for r in records if r['grasped']),
            'fixated_and_grasped': sum(1 for r in records if r['fixated'] and r['grasped']),
            'mean_saccades': float(np.mean(saccades)) if saccades else None,
            'sd_saccades': float(np.std(saccades, ddof=1)) if len(saccades) > 1 else None,
            'outcomes': {o: sum(1 for r in records if r['outcome'] == o) for o in sorted({r['outcome'] for r in records})},
            **{k: sum(int(r.get(k, 0)) for r in records) for k in ('refusals', 'recalls', 'contacts')},
            'paper': PAPER, 'records': records}


def format_table(records):
    lines = [f'{"trial":>5} {"x m":>7} {"y m":>7} {"yaw deg":>8} {"fixated":>7} {"sacc":>4} {"outcome":>16} '
             f'{"lift mm":>7} {"held":>5} {"s":>6}']
    for r in records:
        b = r['brick_pose']
        lift = r.get('hold_lift_m')
        lines.append(f'{r["trial"]:>5} {b["x"]:>7.3f} {b["y"]:>7.3f} {math.degrees(b["yaw"]):>8.1f} '
                     f'{"yes" if r["fixated"] else "no":>7} {r["saccades"]:>4} {r["outcome"]:>16} '
                     f'{"-" if lift is None else f"{lift * 1e3:.0f}":>7} {"yes" if r["grasped"] else "no":>5} '
                     f'{r["seconds"]:>6.1f}')
    lines += [f'trial {r["trial"]} lost: {r["reason"]}' for r in records if r['outcome'] == 'node_lost']
    return '\n'.join(lines)


def format_summary(s):
    ms = '-' if s['mean_saccades'] is None else f'{s["mean_saccades"]:.2f}'
    sd = '' if s['sd_saccades'] is None else f' (SD {s["sd_saccades"]:.2f})'
    return (f'{s["trials"]} trials, seed {s["seed"]}: fixated {s["fixated"]}/{s["trials"]}, '
            f'grasped (lifted >= 5 cm, held 1 s) {s["grasped"]}/{s["trials"]}, fixated and grasped '
            f'{s["fixated_and_grasped"]}/{s["trials"]}; mean saccades {ms}{sd} over fixated trials; '
            f'outcomes {s["outcomes"]}; refusals {s.get("refusals", 0)}, recalls {s.get("recalls", 0)}, arm contacts '
            f'before the grasp {s.get("contacts", 0)}  [paper: 9/10 fixated, 6/10 grasped, 2.9 saccades]')


def write_json(path, data):
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', suffix='.tmp', dir=directory)
    try:
        with os.fdopen(fd, 'w') as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def run(trials, seed, json_path=None, num_objects=0, timeout_s=120.0, graph_timeout_s=120.0, lift_min_m=0.05,
        hold_s=1.0, liveness=None, progress=True, argv=None, subscribers=1, stop=None, robot_seed=None):
    """Run ``trials`` trials on the graph; returns the summary dict (written to ``json_path`` after
    every trial). A graph that stops answering, or an interrupt (``stop``, a StopRequest installed as
    the signal handler, is checked between callbacks), ends the run early: the summary
    then holds the trials done and ``error`` says why. ``argv`` are ROS arguments for the driver
    node (``['--ros-args', ...]``); rclpy is initialised here unless it is already. ``robot_seed`` ('ideal'
    or a seed, as a string): the robot the running sim_node must simulate, asked over its parameter service
    (a GraphError if it simulates another); the summary's ``robot_seed``."""
    from tqdm import tqdm

    poses, scene_seeds = brick_poses(trials, seed)
    owns_rclpy = not rclpy.ok()
    if owns_rclpy:
        rclpy.init(args=['eval_combined'] + list(argv or []), signal_handler_options=SignalHandlerOptions.NO)
    records, error, driver, simulated = [], None, None, None
    try:
        driver = TrialDriver(liveness=liveness, stop=stop)
        driver.wait_for_graph(graph_timeout_s, subscribers)
        if robot_seed is not None:
            simulated = driver.simulated_robot(graph_timeout_s)
            if str(robot_seed) != simulated:
                raise GraphError(f'the running sim_node simulates robot {simulated}, not --robot-seed {robot_seed} '
                                 f'(start it with -p robot_seed:={robot_seed})')
        driver.remember_graph()
        driver.get_logger().info(f'graph up; running {trials} trial(s), seed {seed}'
                                 + (f', robot {simulated}' if simulated else ''))
        with tqdm(total=trials, desc='eval_combined', unit='trial', disable=not progress, file=sys.stderr) as bar:
            for i in range(trials):
                between = driver.graph_fault()   # a node lost between two trials costs no trial
                if between is not None:
                    driver.get_logger().warning(f'{between}: waiting for the graph')
                    driver.recover(between, graph_timeout_s, subscribers)
                records.append(driver.trial(i, scene_seeds[i], poses[i], num_objects, lift_min_m, hold_s, timeout_s))
                bar.set_postfix(fixated=sum(r['fixated'] for r in records), grasped=sum(r['grasped'] for r in records))
                bar.update(1)
                driver.table_pub.publish(String(data=json.dumps(summarise(records, seed))))
                if json_path:
                    write_json(json_path, {**summarise(records, seed, simulated),
                                           'provenance': provenance(robot_seed=simulated, eval_seed=seed)})
                if driver.lost is not None and i + 1 < trials:
                    driver.get_logger().warning(f'{driver.lost}: waiting up to {graph_timeout_s:g} s for the graph')
                    driver.recover(driver.lost, graph_timeout_s, subscribers)
                    driver.get_logger().info('graph back; going on')
    except GraphError as exc:
        error = str(exc)
    except KeyboardInterrupt:
        error = 'interrupted'
    finally:
        if driver is not None:
            driver.destroy()
        if owns_rclpy:
            rclpy.try_shutdown()
    summary = summarise(records, seed, simulated)
    summary['requested_trials'] = int(trials)
    if error:
        summary['error'] = error
    if json_path:
        write_json(json_path, {**summary, 'provenance': provenance(robot_seed=simulated, eval_seed=seed)})
    return summary


def _first_clause(exc):
    """rcl's message without the C source locations it appends."""
    return str(exc).split(', at /')[0].splitlines()[0] if str(exc) else type(exc).__name__


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    own = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(prog='eval_combined', description=__doc__.split('\n\n')[0],
                                     epilog='Talks to a running graph unless --start-graph is given. '
                                            'ROS arguments for the driver node go after --ros-args.')
    parser.add_argument('--trials', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0, help='brick poses and scene seeds (stream "eval")')
    parser.add_argument('--json', default=None, metavar='PATH', help='write the results here (atomically)')
    parser.add_argument('--num-objects', type=int, default=0,
                        help="objects besides the brick; 0 = the simulator's default")
    parser.add_argument('--timeout-s', type=float, default=120.0, help='per step of a trial (wall clock)')
    parser.add_argument('--graph-timeout-s', type=float, default=120.0, help='for the graph to come up')
    parser.add_argument('--lift-min-m', type=float, default=0.05)
    parser.add_argument('--hold-s', type=float, default=1.0)
    parser.add_argument('--recorded', action='store_true',
                        help='a bag recorder subscribes the scene request and goal topics too: wait for it')
    parser.add_argument('--start-graph', action='store_true', help='start sim_node, foveation_node, grasp_node')
    parser.add_argument('--foveation-model', default=None,
                        help="with --start-graph: foveation controller file (default: the robot's, "
                             "data/robot_S/foveation_controller.npz)")
    parser.add_argument('--grasp-model', default=None,
                        help="with --start-graph: eye-arm model file (default: the robot's, data/robot_S/eye_arm_model.npz)")
    parser.add_argument('--centre-region', type=float, default=0.0025, help='with --start-graph (paper: 0.25%%)')
    parser.add_argument('--log-dir', default=None, help='with --start-graph: node logs (default runs/<time>/)')
    parser.add_argument('--robot-seed', type=robot_seed_arg, default=None,
                        help="the robot: a true robot's seed or 'ideal'; with --start-graph sim_node simulates it "
                             f"(default {config.DEFAULT_ROBOT_SEED}) and the nodes load its models, else the running "
                             "sim_node must (default: whichever it does)")
    parser.add_argument('--no-progress', action='store_true')
    args = parser.parse_args(own)
    if args.trials < 1:
        parser.error(f'--trials must be >= 1, got {args.trials}')
    for name in ('timeout_s', 'graph_timeout_s'):
        if not getattr(args, name) > 0:
            parser.error(f'--{name.replace("_", "-")} must be > 0, got {getattr(args, name)}')
    # rclpy's own handlers are off (run() passes SignalHandlerOptions.NO): both signals end the run
    # between callbacks with the trials done so far written
    stop = StopRequest()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    graph = None
    try:
        liveness = None
        if args.start_graph:
            log_dir = args.log_dir or os.path.join('runs', datetime.datetime.now().strftime('%Y%m%d-%H%M%S'))
            if args.robot_seed is None:
                args.robot_seed = config.DEFAULT_ROBOT_SEED
            graph = GraphProcesses(log_dir, args.foveation_model or default_foveation_model(args.robot_seed),
                                   args.grasp_model or default_grasp_model(args.robot_seed), args.centre_region,
                                   robot_seed=args.robot_seed).start()
            liveness = graph.check
            print(f'eval_combined: started {", ".join(NODES)}; logs in {log_dir}', file=sys.stderr)
        summary = run(args.trials, args.seed, args.json, args.num_objects, args.timeout_s, args.graph_timeout_s,
                      args.lift_min_m, args.hold_s, liveness, not args.no_progress, argv=ros_args,
                      subscribers=2 if args.recorded else 1, stop=stop,
                      robot_seed=None if args.robot_seed is None else str(args.robot_seed))
    except (GraphError, KeyboardInterrupt) as exc:
        print(f'eval_combined: {exc or "interrupted"}', file=sys.stderr)
        return 1
    except RCLError as exc:  # malformed --ros-args and the like
        print(f'eval_combined: {_first_clause(exc)}', file=sys.stderr)
        return 2
    finally:
        if graph is not None:
            graph.stop()
    if summary['records']:
        print(format_table(summary['records']))
        print(format_summary(summary))
    if args.json:
        print(f'eval_combined: results in {os.path.abspath(args.json)}')
    if 'error' in summary:
        print(f'eval_combined: stopped after {summary["trials"]} of {args.trials} trials: {summary["error"]}',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
