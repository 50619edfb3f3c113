"""What several test modules share (tests/ is on sys.path: pytest puts a test file's folder there)."""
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
