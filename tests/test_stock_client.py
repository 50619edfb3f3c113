"""A stock rclpy node, from a venv holding only the ros-jazzy packages, drives the simulator started as the README
starts it: ``.venv/bin/sim_node`` alone (no arguments, as ``ros2 run eyehand_sim sim_node``), and the whole graph
as run_graph.sh / ``eval_combined --start-graph`` start it (GraphProcesses). It sees the node, lists its
parameters, receives joint states and images, and moves arm_joint_1 by 0.2 rad with a JointTrajectory.
tests/stock_client.py is that node."""
import fcntl
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile

import pytest

from conftest import ROOT, VENV_BIN
from eyehand_experiments.combined import TrialDriver
from eyehand_experiments.graph_processes import NODES, GraphProcesses

pytestmark = [pytest.mark.slow, pytest.mark.processes, pytest.mark.timeout(420)]

STOCK_VENV = ROOT / '.venv-stock'
STOCK_PACKAGES = ('ros-jazzy-rclpy', 'ros-jazzy-common-interfaces', 'ros-jazzy-rmw-fastrtps-cpp')
CLIENT = ROOT / 'tests' / 'stock_client.py'
# what the stock client's process inherits: nothing that points into the project or its venv
PASSED_ENV = ('HOME', 'LANG', 'LC_ALL', 'TMPDIR', 'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS')


def _base_python():
    """The interpreter the project's venv was made from (the stock venv uses the same one)."""
    return getattr(sys, '_base_executable', None) or sys.executable


def _stamp():
    pins = (ROOT / 'constraints.txt').read_bytes()
    return json.dumps({'python': _base_python(), 'packages': STOCK_PACKAGES,
                       'constraints_sha256': hashlib.sha256(pins).hexdigest()}, sort_keys=True)


def _run(command, what):
    proc = subprocess.run(command, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = '\n'.join((proc.stderr or proc.stdout).strip().splitlines()[-25:])
        pytest.fail(f'{what} failed (exit code {proc.returncode}): {" ".join(map(str, command))}\n{tail}',
                    pytrace=False)


def stock_venv():
    """<repo>/.venv-stock with only the three ros-jazzy packages at constraints.txt's pins; made once, made again
    when the pins or the base Python change (a stamp written after a complete install), under a lock so two test
    sessions do not build it at the same time."""
    python = STOCK_VENV / 'bin' / 'python'
    stamp_file = STOCK_VENV / 'eyehand-stock.json'
    repo = hashlib.sha256(bytes(ROOT)).hexdigest()[:12]
    lock_path = os.path.join(tempfile.gettempdir(), f'eyehand-venv-stock-{repo}.lock')
    with open(lock_path, 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        stamp = _stamp()
        if python.exists() and stamp_file.exists() and stamp_file.read_text() == stamp:
            return python
        shutil.rmtree(STOCK_VENV, ignore_errors=True)
        _run([_base_python(), '-m', 'venv', str(STOCK_VENV)], 'making the stock venv')
        _run([str(python), '-m', 'pip', 'install', '--disable-pip-version-check', '-q', '-c',
              str(ROOT / 'constraints.txt'), *STOCK_PACKAGES], 'installing the ros-jazzy packages into the stock venv')
        stamp_file.write_text(stamp)
    return python


def stock_env():
    env = {k: os.environ[k] for k in PASSED_ENV if k in os.environ}
    main_bin = str(VENV_BIN)
    env['PATH'] = os.pathsep.join(p for p in os.environ.get('PATH', '/usr/bin:/bin').split(os.pathsep)
                                  if p and p != main_bin and not p.startswith(str(ROOT)))
    return env


def test_stock_venv_holds_the_ros_jazzy_packages_and_nothing_of_the_project():
    python = stock_venv()
    out = subprocess.run([str(python), '-m', 'pip', 'list', '--format=json', '--disable-pip-version-check'],
                         capture_output=True, text=True, check=True).stdout
    names = {p['name'].lower().replace('_', '-') for p in json.loads(out)}
    assert set(STOCK_PACKAGES) <= names
    assert not {n for n in names if 'eyehand' in n}, names
    probe = ("import importlib.util, json, rclpy; print(json.dumps({m: importlib.util.find_spec(m) is not None "
             "for m in ('eyehand_common', 'eyehand_msgs', 'eyehand_sim', 'sensor_msgs', 'trajectory_msgs')}))")
    found = json.loads(subprocess.run([str(python), '-c', probe], env=stock_env(), capture_output=True, text=True,
                                      check=True, cwd=STOCK_VENV).stdout)
    assert found == {'eyehand_common': False, 'eyehand_msgs': False, 'eyehand_sim': False, 'sensor_msgs': True,
                     'trajectory_msgs': True}


def _run_client(python, cwd, timeout_s=60, env=None):
    return subprocess.run([str(python), str(CLIENT), '--timeout-s', str(timeout_s)], env=env or stock_env(),
                          capture_output=True, text=True, timeout=6 * timeout_s, cwd=cwd)


def _findings(client):
    lines = [line for line in client.stdout.splitlines() if line.startswith('{')]
    assert lines, f'no findings from the stock client (exit code {client.returncode}):\n{client.stdout}{client.stderr}'
    return json.loads(lines[-1])


def _stop(proc, timeout_s=15):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)
    return proc.returncode


def _assert_every_item_met(client, found):
    # the default middleware, rclpy from the stock venv, no project module loaded
    assert found['rmw'] == 'rmw_fastrtps_cpp'
    assert found['rclpy_file'].startswith(str(STOCK_VENV)), found['rclpy_file']
    assert found['project_modules'] == []
    assert found['sees_sim_node'], found['node_names']
    assert found['list_parameters_answered'], found
    assert {'image_rate_hz', 'joint_state_rate_hz', 'use_sim_time'} <= set(found['parameters']), found['parameters']
    assert found['receives_joint_states'] and found['joint_states_received'] >= 1, found
    assert 'arm_joint_1' in found['joint_names']
    assert found['receives_left_image'] and found['image']['encoding'] == 'rgb8', found
    assert found['image']['bytes'] == found['image']['width'] * found['image']['height'] * 3
    assert found['arm_moved'], found
    assert abs(found['arm_joint_1_moved_rad'] - 0.2) <= 0.01, found
    assert client.returncode == 0, client.stdout + client.stderr


def test_stock_rclpy_node_drives_sim_node_started_as_the_readme_starts_it(tmp_path):
    python = stock_venv()
    log_path = tmp_path / 'sim_node.log'
    with open(log_path, 'wb') as log:
        sim = subprocess.Popen([str(VENV_BIN / 'sim_node')], stdout=log, stderr=subprocess.STDOUT,
                               env=dict(os.environ, PYTHONUNBUFFERED='1'), start_new_session=True)
    client = None
    try:
        client = _run_client(python, tmp_path)
    finally:
        code = _stop(sim)
        print('--- sim_node.log ---\n' + log_path.read_text()[-3000:])
        if client is not None:
            print('--- stock client stderr ---\n' + client.stderr[-3000:])
    _assert_every_item_met(client, _findings(client))
    assert code == 0, f'sim_node exit code {code} after SIGTERM (log above)'
    assert 'robot seed 0' in log_path.read_text(), 'without parameters sim_node is the imperfect robot of seed 0'


def test_stock_rclpy_node_drives_the_arm_of_the_running_graph(ros, models, tmp_path):
    python = stock_venv()
    fov_path, grasp_path = models
    graph = GraphProcesses(tmp_path / 'logs', fov_path, grasp_path, robot_seed='ideal')
    client = None
    try:
        graph.start()
        driver = TrialDriver(liveness=graph.check)     # the graph up (every node listed) before the client runs
        try:
            driver.wait_for_graph(120)
        finally:
            driver.destroy()
        client = _run_client(python, tmp_path)
        graph.check()
    finally:
        codes = graph.stop()
        for name in NODES:
            print(f'--- {name}.log ---\n' + (tmp_path / 'logs' / f'{name}.log').read_text()[-2000:])
        if client is not None:
            print('--- stock client stderr ---\n' + client.stderr[-3000:])
    found = _findings(client)
    _assert_every_item_met(client, found)
    assert set(NODES) <= set(found['node_names_at_end']), found['node_names_at_end']
    assert codes == {name: 0 for name in NODES}, codes


def test_stock_client_names_every_unmet_item_and_exits_non_zero_when_nothing_answers(tmp_path):
    python = stock_venv()
    # discovery off: this client can find no node, whatever else runs on the machine
    client = _run_client(python, tmp_path, timeout_s=1, env=dict(stock_env(), ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    found = _findings(client)
    assert client.returncode == 1
    assert found['rmw'] == 'rmw_fastrtps_cpp' and found['project_modules'] == []
    assert not found['sees_sim_node'] and not found['list_parameters_answered']
    assert not found['receives_joint_states'] and not found['receives_left_image'] and not found['arm_moved']
