"""The node graph as processes: sim_node, foveation_node and grasp_node started, watched, killed, restarted
and stopped (:class:`GraphProcesses`), for eval_combined, the soak run and the tests."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

NODES = ('sim_node', 'foveation_node', 'grasp_node')


class GraphError(RuntimeError):
    """The graph did not answer in time, or a node of it died."""


def exit_status(returncode):
    """'exit code 2' or 'killed by SIGKILL' for a Popen returncode."""
    if returncode is not None and returncode < 0:
        try:
            return f'killed by {signal.Signals(-returncode).name}'
        except ValueError:
            return f'killed by signal {-returncode}'
    return f'exit code {returncode}'


class GraphProcesses:
    """sim_node, foveation_node and grasp_node as separate processes, each in its own
    process group with its log in ``log_dir``; :meth:`stop` ends every one it started.

    ``command_prefix`` ({node name: [argv prefix]}) runs a node under another command, e.g.
    ``{'sim_node': ['ip', 'netns', 'exec', 'eh_sim']}`` to start it in a network namespace.
    """

    def __init__(self, log_dir, foveation_model=None, grasp_model=None, centre_region=0.0025, extra_args=None,
                 bin_dir=None, env=None, command_prefix=None, robot_seed=None):
        self.log_dir = Path(log_dir)
        self.bin_dir = Path(bin_dir) if bin_dir else Path(sys.executable).parent
        # sim_node is the clock (it publishes /clock); the other nodes run on it
        self.args = {'sim_node': ['--ros-args', '-p', 'scene_state_rate_hz:=10.0'],
                     'foveation_node': ['--ros-args', '-p', 'use_sim_time:=true'],
                     'grasp_node': ['--ros-args', '-p', 'use_sim_time:=true']}
        if robot_seed is not None:   # else sim_node's default robot
            self.args['sim_node'] += ['-p', f'robot_seed:={robot_seed}']
        if foveation_model:
            self.args['foveation_node'] += ['-p', f'model_path:={foveation_model}']
        self.args['foveation_node'] += ['-p', f'centre_region:={centre_region}']
        if grasp_model:
            self.args['grasp_node'] += ['-p', f'model_path:={grasp_model}']
        unknown = sorted(set(extra_args or {}).union(command_prefix or {}) - set(NODES))
        if unknown:
            raise GraphError(f'not a node of the graph: {", ".join(unknown)} (nodes: {", ".join(NODES)})')
        for name, more in (extra_args or {}).items():
            self.args[name] += list(more)
        self.prefix = {name: list((command_prefix or {}).get(name, ())) for name in NODES}
        self.env = dict(os.environ if env is None else env)
        self.env['PYTHONUNBUFFERED'] = '1'
        self.procs = {}

    def command(self, name):
        """The argv that starts node ``name``."""
        return self.prefix[name] + [str(self.bin_dir / name)] + self.args[name]

    def start(self):
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for name in NODES:
            self._launch(name, 'wb')
        return self

    def _launch(self, name, mode):
        exe = self.bin_dir / name
        if not exe.exists():
            self.stop()
            raise GraphError(f'{exe} not found: run bash scripts/setup.sh')
        log = open(self.log_dir / f'{name}.log', mode)
        try:
            self.procs[name] = subprocess.Popen(self.command(name), stdout=log, stderr=subprocess.STDOUT,
                                                env=self.env, start_new_session=True)
        except OSError as exc:
            self.stop()
            raise GraphError(f'cannot start {name} ({" ".join(self.command(name))}): {exc}') from None
        finally:
            log.close()

    def kill(self, name, signum=signal.SIGKILL, timeout_s=10.0):
        """Send ``signum`` to node ``name``'s process group and wait for it to end; returns its exit code."""
        p = self.procs[name]
        try:
            os.killpg(p.pid, signum)
        except ProcessLookupError:
            pass
        return p.wait(timeout_s)

    def restart(self, name, signum=signal.SIGKILL):
        """Kill node ``name`` (SIGKILL by default: a crash) and start it again, its log appended to."""
        if name not in NODES:
            raise GraphError(f'not a node of the graph: {name} (nodes: {", ".join(NODES)})')
        self.kill(name, signum)
        with open(self.log_dir / f'{name}.log', 'ab') as log:
            log.write(f'--- restarted after signal {signal.Signals(signum).name} ---\n'.encode())
        self._launch(name, 'ab')
        return self.procs[name]

    def check(self):
        """Raise GraphError naming the node(s) that exited."""
        dead = [f'{n} ({exit_status(p.returncode)}, log {self.log_dir / (n + ".log")})'
                for n, p in self.procs.items() if p.poll() is not None]
        if dead:
            raise GraphError('node died: ' + ', '.join(dead))

    def stop(self, timeout_s=10.0):
        """SIGTERM each process group, then SIGKILL what is left; returns {name: exit code}."""
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        end = time.monotonic() + timeout_s
        for p in self.procs.values():
            try:
                p.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self.procs.values():
            try:
                os.killpg(p.pid, signal.SIGKILL)   # also any child left in the group
            except (ProcessLookupError, PermissionError):
                pass
            if p.poll() is None:
                p.wait(5)
        return {n: p.returncode for n, p in self.procs.items()}

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
