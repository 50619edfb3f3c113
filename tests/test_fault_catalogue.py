"""The fault catalogue (issue 12): each class of bad input to each subscription of each node, sent by a
separate client process (tests/fault_client.py) over the real middleware to one running graph.

After each case: every node still runs; /joint_states (as the sim publishes it, seen by a monitor in this
process) kept its rate within 20% of the sim's 50 Hz with no gap of 50 ms or more while the case ran; each
node the case is aimed at logged an error for it (a clamped command: an error or a warning), under a flood
far fewer lines than messages; every new log line is bounded (no 1 MB echo, no 309-digit number) and no
traceback; and a foveation goal 'red' sent afterwards succeeds. A node that died is restarted before the
next case, so one crash fails its own case only.

Timing on a shared machine. The host takes this machine's CPUs away now and then (/proc/stat's steal time:
5% here with the machine idle, 20% with both cores busy, 39-49% in stretches of minutes on one afternoon;
CI saw gaps of 54-118 ms in all 3 attempts of 4 cases, physics steps of 13-17 ms, not 1, at SCHED_FIFO).
No software in the machine keeps 50 ms then. So a stall probe runs on each CPU (tests/stall_probe.py, at
SCHED_FIFO above the physics thread, so nothing in the graph holds it up) and shows when the host had that
CPU; the time of a gap during which some CPU was gone is taken off it, and the rest ('own ms' in the table)
is held to the 50 ms bound. A node that stalls physics by itself does not stall the probes. A case whose
only failures are the /joint_states rate or gap runs again, TIMING_ATTEMPTS times in all (a node that stalls
on an input stalls every time); the table notes the failed attempts. When the host took MAX_STEAL (10%) or
more of a CPU's time during the last of them as well, its timing is not judged, and the row says so: in a
run with 22-47% taken from the busier CPU, the probes' stalls left 54-82 ms of five cases' gaps in all 3
attempts, and sim time ran at 0.72-0.79 x wall in two of them. The last test runs a full combined trial.
The summary table is written at the end of the module (and to fault_catalogue.txt in the log folder).
"""
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from fault_client import CASES, FAULT_FRAME, FLOOD
from stall_probe import STALL_S, machine_stall, steal_s

pytestmark = [pytest.mark.catalogue, pytest.mark.slow, pytest.mark.processes, pytest.mark.timeout(900)]

HERE = Path(__file__).resolve().parent
JOINT_STATE_HZ = 50.0        # sim_node's default joint_state_rate_hz
RATE_TOLERANCE = 0.2
MAX_GAP_S = 0.05
MAX_LINE_CHARS = 1000        # one concise line: no echoed megabyte
MAX_DIGITS = 40              # no 309-digit number
FLOOD_MAX_LINES = FLOOD // 20
SETTLE_S = 1.0               # after the client's last message was acknowledged, before the checks
GOAL_TIMEOUT_S = 40.0
TIMING_ATTEMPTS = 3
MAX_STEAL = 0.1              # of a CPU's time taken by the host during a case: beyond it timing is not judged
LEVEL = re.compile(r'^\[(ERROR|WARN|FATAL)\]')


class JointStateMonitor:
    """When the sim published each /joint_states (tests/joint_state_monitor.py, a process of its own)."""

    def __init__(self, env):
        self.times, self.stamps, self.sequence = [], [], []
        self.process = subprocess.Popen([sys.executable, str(HERE / 'joint_state_monitor.py')], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True, env=env, start_new_session=True)
        if self.process.stdout.readline().strip() != 'READY':
            raise RuntimeError(f'joint state monitor did not start (exit code {self.process.poll()})')
        self.thread = threading.Thread(target=self.read, daemon=True)
        self.thread.start()

    def read(self):
        for line in self.process.stdout:
            t, stamp, seq = line.split()
            self.stamps.append(float(stamp))
            self.sequence.append(int(seq))
            self.times.append(float(t))

    def window(self, t0, t1):
        """(rate Hz, the gaps (a, b)) of the publications in [t0, t1], the edges counted as gaps too (once
        one published after t1 has arrived, or 5 s later)."""
        end = time.monotonic() + 5.0
        while not (self.times and self.times[-1] >= t1) and time.monotonic() < end:
            time.sleep(0.01)
        ts = [t for t in list(self.times) if t0 <= t <= t1]
        edges = [t0] + ts + [t1]
        return len(ts) / (t1 - t0), list(zip(edges[:-1], edges[1:]))

    def explain(self, t0, t1):
        """What a wrong rate in [t0, t1] was made of: sim time per wall second, and repeats of a sequence
        number or a stamp."""
        n = len(self.times)
        rows = [(t, s, q) for t, s, q in zip(self.times[:n], self.stamps[:n], self.sequence[:n]) if t0 <= t <= t1]
        if len(rows) < 2:
            return 'too few messages'
        ratio = (rows[-1][1] - rows[0][1]) / (rows[-1][0] - rows[0][0])
        seqs, stamps = [q for _, _, q in rows], [s for _, s, _ in rows]
        missing = seqs[-1] - seqs[0] + 1 - len(set(seqs))
        return (f'sim time at {ratio:.3f} x wall, {len(rows) - len(set(seqs))} repeated and {missing} missing '
                f'sequence numbers, {len(rows) - len(set(stamps))} repeated stamps, sequence {seqs[0]}..{seqs[-1]}')

    def steady(self, timeout_s):
        """Wait until the last 10 publications came at the nominal rate: no gap, and no catch-up burst after a
        stall (a burst's gaps are short too, so their span must be the nominal one as well)."""
        end = time.monotonic() + timeout_s
        nominal = 9 / JOINT_STATE_HZ
        while time.monotonic() < end:
            ts = self.times[-10:]
            if len(ts) == 10 and time.monotonic() - ts[-1] < 0.04 and max(
                    b - a for a, b in zip(ts[:-1], ts[1:])) < 0.03 and abs(ts[-1] - ts[0] - nominal) < 0.1 * nominal:
                return True
            time.sleep(0.02)
        return False

    def close(self):
        self.process.stdin.close()
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.thread.join(5)


class StallProbes:
    """The stall probe of each CPU this process may run on (tests/stall_probe.py, a process each)."""

    def __init__(self):
        self.stalls = []   # (cpu, start, end), time.monotonic()
        self.processes = []
        schedulers = set()
        for cpu in sorted(os.sched_getaffinity(0)):
            p = subprocess.Popen([sys.executable, str(HERE / 'stall_probe.py'), str(cpu)], stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, text=True, start_new_session=True)
            self.processes.append(p)
            words = p.stdout.readline().split()
            if not words or words[0] != 'READY':
                raise RuntimeError(f'stall probe of CPU {cpu} did not start (exit code {p.poll()})')
            schedulers.add(words[1])
            threading.Thread(target=self.read, args=(p,), daemon=True).start()
        # at the normal scheduler the graph's own load stalls a probe too: then its stalls excuse nothing
        self.fifo = schedulers == {'fifo'}

    def read(self, process):
        for line in process.stdout:
            cpu, start, end = line.split()
            self.stalls.append((int(cpu), float(start), float(end)))

    def machine_stalls(self, gaps):
        """Seconds of each gap (a, b) the machine took a CPU away (none at the normal scheduler)."""
        if not self.fifo or not gaps:
            return [0.0] * len(gaps)
        t0, t1 = gaps[0][0], gaps[-1][1]
        stalls = [st for st in list(self.stalls) if st[2] > t0 and st[1] < t1]
        return [machine_stall(stalls, a, b) for a, b in gaps]

    def close(self):
        for p in self.processes:
            p.stdin.close()
        for p in self.processes:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


class Catalogue:
    def __init__(self, graph, driver, monitor, probes, client, log_dir, scene):
        self.graph, self.driver, self.monitor, self.client = graph, driver, monitor, client
        self.probes = probes
        self.log_dir, self.scene = log_dir, scene
        self.results = []
        self.pending_grasp = None   # len(driver.grasps) when a successful goal may have started a grasp
        self._grasps_seen = (0, time.monotonic())

    def last_grasp_s(self):
        """Wall time at which the number of grasp results last changed."""
        n = len(self.driver.grasps)
        if n != self._grasps_seen[0]:
            self._grasps_seen = (n, time.monotonic())
        return self._grasps_seen[1]

    def log_size(self, name):
        return (self.log_dir / f'{name}.log').stat().st_size

    def new_lines(self, name, offset):
        with open(self.log_dir / f'{name}.log', 'rb') as f:
            f.seek(offset)
            return f.read().decode('utf-8', 'replace').splitlines()

    def restart_dead(self):
        from eyehand_experiments.graph_processes import NODES
        restarted = []
        for name in NODES:
            p = self.graph.procs[name]
            if p.poll() is None:
                continue
            with open(self.log_dir / f'{name}.log', 'ab') as log:
                log.write(f'\n--- fault catalogue: restarting {name} (exit code {p.returncode}) ---\n'.encode())
                log.flush()
                self.graph.procs[name] = subprocess.Popen(self.graph.command(name), stdout=log,
                                                          stderr=subprocess.STDOUT, env=self.graph.env,
                                                          start_new_session=True)
            restarted.append(name)
        if restarted:
            self.driver.wait_for_graph(90)
        return restarted

    def prepare(self):
        """The graph idle in the catalogue's scene: dead nodes restarted, the arm home, no grasp running."""
        notes = []
        restarted = self.restart_dead()
        if restarted:
            notes.append('restarted ' + ', '.join(restarted))
            self.pending_grasp = None
        if self.pending_grasp is not None:
            try:
                self.driver.wait(lambda: len(self.driver.grasps) > self.pending_grasp, 40.0,
                                 'the grasp node ending the grasp started by the last goal')
            except Exception as exc:   # noted, not failed: the next checks show whether it matters
                notes.append(str(exc))
            self.pending_grasp = None
        # and quiet: a grasp started by a fake or late foveation result ends before the case
        try:
            self.driver.wait(lambda: time.monotonic() - self.last_grasp_s() > 1.5, 40.0, 'no grasp result for 1.5 s')
        except Exception as exc:
            notes.append(str(exc))
        # then the scene (after the grasps: one that ended in it would leave the brick in the gripper)
        seed, pose = self.scene
        self.driver.reset_scene(seed, pose, 0, 30.0)
        if not self.monitor.steady(3.0):
            notes.append('/joint_states not steady 3 s after the scene reset')
        return notes

    def send(self, name, readers):
        self.client.stdin.write(f'CASE {name} {readers}\n')
        self.client.stdin.flush()

    def answer(self, timeout_s=90.0):
        """The client's next line (it answers every case; a dead client is a harness error)."""
        line = self.client.stdout.readline()
        if not line:
            raise RuntimeError(f'fault client ended (exit code {self.client.poll()})')
        return line.split()

    def goal(self):
        """Publish the goal 'red'; returns a function that waits for its result (None on timeout)."""
        from std_msgs.msg import String
        d = self.driver
        before, grasps = len(d.foveations), len(d.grasps)
        d.goal_pub.publish(String(data='red'))

        def result():
            try:
                # the fault client's own results (a flood of them still arriving) are not this goal's
                r = d.wait(lambda: next((f for f in d.foveations[before:] if f.goal_colour == 'red'
                                         and f.header.frame_id != FAULT_FRAME), None),
                           GOAL_TIMEOUT_S, 'foveation result for goal red')
            except Exception as exc:
                return None, str(exc)
            if r.success:
                self.pending_grasp = grasps
            return r, ''
        return result

    def run(self, name):
        """Run case ``name`` (again while timing is its only failure, TIMING_ATTEMPTS in all); its row."""
        attempts = []
        for _ in range(TIMING_ATTEMPTS):
            row = self.attempt(name)
            attempts.append(row)
            if not row['failures'] or not all(f.startswith('/joint_states') for f in row['failures']):
                break
        row['notes'] += [f'attempt {i + 1}: ' + '; '.join(r['failures']) for i, r in enumerate(attempts[:-1])]
        if row['failures'] and all(f.startswith('/joint_states') for f in row['failures']) \
                and row['steal'] >= MAX_STEAL:
            row['notes'].append(f'timing not judged: the host took {100 * row["steal"]:.0f}% of a CPU\'s time during '
                                'the last attempt (' + '; '.join(row['failures']) + ')')
            row['failures'] = []
        self.results.append(row)
        return row

    def timing(self, t0, t1, steal0):
        """(failures, notes, rate Hz, longest gap s, own gap s, the largest share of a CPU's time the host
        took) of /joint_states in [t0, t1]: its rate within RATE_TOLERANCE, and each gap, less the time the
        machine took a CPU away in it, under MAX_GAP_S."""
        failures, notes = [], []
        steal1 = steal_s()
        stolen = {c: steal1[c] - steal0[c] for c in sorted(steal1) if c in steal0}
        steal = ', '.join(f'CPU {c} {s * 1e3:.0f} ms' for c, s in stolen.items())
        rate, gaps = self.monitor.window(t0, t1)
        rows = [(b - a, m) for (a, b), m in zip(gaps, self.probes.machine_stalls(gaps))]
        gap, gap_stall = max(rows)
        own, stall = max(rows, key=lambda r: r[0] - r[1])
        own -= stall
        if abs(rate - JOINT_STATE_HZ) > RATE_TOLERANCE * JOINT_STATE_HZ:
            failures.append(f'/joint_states at {rate:.1f} Hz ({self.monitor.explain(t0, t1)})')
        if own >= MAX_GAP_S:
            machine = f'{stall * 1e3:.0f} ms of it the machine\'s' if stall else 'no machine stall in it'
            failures.append(f'/joint_states gap {(own + stall) * 1e3:.0f} ms, {machine} '
                            f'({self.monitor.explain(t0, t1)}; steal time in {t1 - t0:.1f} s: {steal or "unknown"})')
        elif gap >= MAX_GAP_S:
            notes.append(f'/joint_states gap {gap * 1e3:.0f} ms, {gap_stall * 1e3:.0f} ms of it the machine\'s')
        return failures, notes, rate, gap, own, max(stolen.values(), default=0.0) / (t1 - t0)

    def attempt(self, name):
        from eyehand_experiments.graph_processes import NODES
        case = CASES[name]
        failures = []
        notes = self.prepare()
        readers = len(_subscribers(case.topic))
        offsets = {n: self.log_size(n) for n in NODES}
        steal0 = steal_s()
        t0 = time.monotonic()
        self.send(name, readers)
        pending = self.goal() if case.during_goal else None
        words = self.answer()
        if words[0] != 'DONE':
            failures.append('client: ' + ' '.join(words[2:]))
        elif words[4] != 'acked':
            failures.append('not every reader acknowledged the messages within 20 s')
        time.sleep(SETTLE_S)
        t1 = time.monotonic()
        timing_failures, timing_notes, rate, gap, own, steal = self.timing(t0, t1, steal0)
        failures += timing_failures
        notes += timing_notes
        dead = [n for n in NODES if self.graph.procs[n].poll() is not None]
        if dead:
            failures.append('died: ' + ', '.join(f'{n} (exit {self.graph.procs[n].returncode})' for n in dead))
        logged = {}
        for n in NODES:
            lines = self.new_lines(n, offsets[n])
            levels = [m.group(1) for m in map(LEVEL.match, lines) if m]
            logged[n] = (levels.count('ERROR') + levels.count('FATAL'), levels.count('WARN'))
            long_lines = [len(s) for s in lines if len(s) > MAX_LINE_CHARS]
            if long_lines:
                failures.append(f'{n} logged a {max(long_lines)}-char line')
            digits = max((len(m) for s in lines for m in re.findall(r'\d+', s)), default=0)
            if digits >= MAX_DIGITS:
                failures.append(f'{n} logged a {digits}-digit number')
            if any('Traceback' in s for s in lines):
                failures.append(f'{n} logged a traceback')
            if case.count >= FLOOD and sum(logged[n]) > FLOOD_MAX_LINES:
                failures.append(f'{n} logged {sum(logged[n])} error/warning lines for {case.count} messages')
        for n in case.nodes:
            errors, warnings = logged[n]
            if case.expect == 'error' and errors == 0:
                failures.append(f'{n} logged no error' + (f' ({warnings} warnings)' if warnings else ''))
            if case.expect == 'warn' and errors + warnings == 0:
                failures.append(f'{n} logged no error or warning')
        if pending is None and not dead:
            if case.expect == 'warn' and case.nodes == ('sim_node',):
                # a clamped command was executed (the head or fingers at a limit): the goal starts from home
                self.driver.reset_scene(*self.scene, 0, 30.0)
            pending = self.goal()
        goal_ok = False
        if pending is not None:
            result, why = pending()
            goal_ok = result is not None and bool(result.success)
            if not goal_ok:
                failures.append('goal red: ' + (why or f'failed after {result.saccade_count} saccades'))
        else:
            failures.append('goal red: not sent (a node died)')
        row = {'case': name, 'topic': case.topic, 'messages': case.count, 'rate_hz': rate, 'gap_ms': gap * 1e3,
               'own_gap_ms': own * 1e3, 'steal': steal,
               'logged': {n: logged[n] for n in case.nodes}, 'alive': not dead, 'goal': goal_ok,
               'failures': failures, 'notes': notes}
        return row


def _subscribers(topic):
    """The nodes of the graph subscribing ``topic`` (how many readers the client waits for)."""
    return {'/arm_controller/joint_trajectory': ['sim_node'], '/pan_tilt_controller/commands': ['sim_node'],
            '/gripper_controller/commands': ['sim_node'], '/sim/scene_request': ['sim_node'],
            '/stereo/left/image_raw': ['foveation_node', 'grasp_node'],
            '/stereo/right/image_raw': ['foveation_node'],
            '/joint_states': ['foveation_node', 'grasp_node', 'fault_catalogue_monitor'],
            '/foveation/goal': ['foveation_node'], '/foveation/result': ['grasp_node', 'eval_combined'],
            '/arm_controller/status': ['grasp_node']}[topic]


def summary_table(results):
    lines = [f'{"case":<36} {"topic":<34} {"msgs":>6} {"Hz":>5} {"gap ms":>6} {"own ms":>6} {"steal":>5} {"errors/warnings":<26} '
             f'{"alive":>5} {"goal":>4}  verdict']
    for r in results:
        logged = ' '.join(f'{n.split("_")[0]}:{e}/{w}' for n, (e, w) in r['logged'].items())
        verdict = 'pass' if not r['failures'] else 'FAIL: ' + '; '.join(r['failures'])
        if r['notes']:
            verdict += ' (' + '; '.join(r['notes']) + ')'
        lines.append(f'{r["case"]:<36} {r["topic"]:<34} {r["messages"]:>6} {r["rate_hz"]:>5.1f} {r["gap_ms"]:>6.0f} '
                     f'{r["own_gap_ms"]:>6.0f} {100 * r["steal"]:>4.0f}% {logged:<26} {"yes" if r["alive"] else "NO":>5} {"ok" if r["goal"] else "NO":>4}  {verdict}')
    failed = sum(1 for r in results if r['failures'])
    lines.append(f'{len(results)} cases, {len(results) - failed} passed, {failed} failed')
    return '\n'.join(lines)


@pytest.fixture(scope='module')
def catalogue(ros, models, tmp_path_factory, request):
    from eyehand_experiments.combined import TrialDriver, brick_poses
    from eyehand_experiments.graph_processes import GraphProcesses

    log_dir = tmp_path_factory.mktemp('fault_catalogue')
    fov_path, grasp_path = models
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # the session's ROS_DOMAIN_ID (conftest)
    graph = GraphProcesses(log_dir, fov_path, grasp_path, env=env, robot_seed='ideal').start()
    monitor = probes = driver = client = None
    poses, seeds = brick_poses(1, 0)   # the scene of test_graph_e2e's trial, which fixates and grasps
    try:
        monitor = JointStateMonitor(env)
        probes = StallProbes()
        driver = TrialDriver(liveness=graph.check)
        driver.wait_for_graph(120)
        # the client sends with sim_node's 16 MiB shared-memory segment: from Fast DDS's default 512 KiB a
        # 1 MB best-effort sample (the 1 MB encoding) does not fit, and its UDP fragments were all lost,
        # 10 copies of it, in a run on a loaded machine; a node cannot log what never came
        from eyehand_sim.sim_node import FASTDDS_PROFILE
        client_env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=FASTDDS_PROFILE)
        client = subprocess.Popen([sys.executable, str(HERE / 'fault_client.py')], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=open(log_dir / 'fault_client.log', 'w'),
                                  text=True, env=client_env, start_new_session=True)
        assert client.stdout.readline().strip() == 'READY'
        cat = Catalogue(graph, driver, monitor, probes, client, log_dir, (int(seeds[0]), poses[0]))
        yield cat
    finally:
        if client is not None and client.poll() is None:
            client.stdin.write('QUIT\n')
            client.stdin.flush()
            try:
                client.wait(10)
            except subprocess.TimeoutExpired:
                client.kill()
        if driver is not None:
            driver.destroy()
        if monitor is not None:
            monitor.close()
        if probes is not None:
            probes.close()
        codes = graph.stop()
        text = summary_table(cat.results) if 'cat' in locals() else 'no case ran'
        if probes is not None:
            scheduler = 'SCHED_FIFO' if probes.fifo else 'the normal scheduler: their stalls excused nothing'
            spans = [e - s for _, s, e in probes.stalls]
            text += (f'\nstall probes at {scheduler}: {len(spans)} stalls of {STALL_S * 1e3:g} ms or more, '
                     f'{sum(spans):.1f} s in all, the longest {max(spans, default=0.0) * 1e3:.0f} ms')
        (log_dir / 'fault_catalogue.txt').write_text(text + f'\nexit codes at the end: {codes}\n')
        capture = request.config.pluginmanager.get_plugin('capturemanager')
        with capture.global_and_fixture_disabled():
            print('\nfault catalogue (' + str(log_dir) + '):\n' + text + f'\nexit codes: {codes}', flush=True)


@pytest.mark.parametrize('name', list(CASES))
def test_bad_input_is_dropped_and_the_graph_carries_on(catalogue, name):
    row = catalogue.run(name)
    assert not row['failures'], f'{name}: ' + '; '.join(row['failures'] + row['notes'])


def test_a_combined_trial_after_the_catalogue_grasps_the_brick(catalogue):
    """After the catalogue the graph still fixates and grasps: every trial fixates, and one of the first three
    grasps (the small test model with the 40 mm gripper misses some: 'not_lifted' seen in a fresh clone's run on
    the catalogue's own scene, which test_graph_e2e grasps)."""
    from eyehand_experiments.combined import brick_poses
    records = []
    for i, (pose, seed) in enumerate(zip(*brick_poses(3, 0))):
        catalogue.prepare()
        catalogue.driver.reset_scene(int(seed), pose, 0, 30.0)
        record = catalogue.driver.trial(i, int(seed), pose, timeout_s=60.0)
        records.append({k: record.get(k) for k in ('fixated', 'grasped', 'outcome', 'reason', 'lift_m')})
        assert record['fixated'], records
        if record['grasped']:
            break
    assert records[-1]['grasped'], records
