"""What several test modules share (tests/ is on sys.path: pytest puts a test file's folder there)."""
import os
import signal
import subprocess
import time


def wait_for(condition, timeout_s=10.0, spin=None, interval_s=0.01):
    """True once ``condition()`` holds (calling ``spin()`` between looks), else its value at ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        if spin is not None:
            spin()
        time.sleep(interval_s)
    return condition()


def drive_graph(graph, command, env, timeout_s, nodes, log_dir, when_started=None):
    """Start ``graph`` (eyehand_experiments.combined.GraphProcesses), run the driver ``command`` against it, stop it.

    ``when_started()`` runs between the two. The graph is stopped and each node's log tail printed whatever
    happens. Returns (driver return code, driver output, {node: exit code}).
    """
    driver = None
    try:
        graph.start()
        if when_started is not None:
            when_started()
        driver = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  start_new_session=True)
        out, _ = driver.communicate(timeout=timeout_s)
        graph.check()
    finally:
        if driver is not None and driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait(10)
        codes = graph.stop()
        for name in nodes:
            print(f'--- {name}.log ---\n' + (log_dir / f'{name}.log').read_text()[-2000:])
    return driver.returncode, out, codes


def spin_until(node, condition, timeout_s=10.0):
    """Spin ``node`` (an rclpy node) until ``condition()`` holds; its value at ``timeout_s`` otherwise."""
    import rclpy

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        rclpy.spin_once(node, timeout_sec=0.01)
    return condition()
