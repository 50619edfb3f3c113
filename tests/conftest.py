import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
AMENT_PYTHON_PACKAGES = ('eyehand_common', 'eyehand_sim', 'eyehand_foveation', 'eyehand_grasp')
VENV_BIN = pathlib.Path(sys.executable).parent

# Tests run on the embedded DDS transport unless the caller chose otherwise.
os.environ.setdefault('EYEHAND_TRANSPORT', 'dds')
# One DDS domain per test session, away from the default domain 0 where a
# user's own graph (or a second test run) may be talking.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 200))
