import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
AMENT_PYTHON_PACKAGES = ('eyehand_common', 'eyehand_sim', 'eyehand_foveation', 'eyehand_grasp')
VENV_BIN = pathlib.Path(sys.executable).parent

# One ROS domain per test session, away from the default domain 0 where a
# user's own graph (or a second test run) may be talking; discovery kept to
# this host unless a test (the network-namespace one) says otherwise.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture(scope='session')
def ros():
    """rclpy initialised once for the session's in-process client nodes."""
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()
