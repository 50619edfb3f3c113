import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
AMENT_PYTHON_PACKAGES = ('eyehand_common', 'eyehand_sim', 'eyehand_foveation', 'eyehand_grasp')
VENV_BIN = pathlib.Path(sys.executable).parent

# Tests run on the embedded DDS transport unless the caller chose otherwise.
os.environ.setdefault('EYEHAND_TRANSPORT', 'dds')
