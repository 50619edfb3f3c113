"""Point the ROS 2 wheels' exported CMake targets at this environment's Python and numpy headers.

The ros-jazzy-* wheels are built in a manylinux container, and their
``export_<pkg>__rosidl_generator_pyExport.cmake`` files name that
container's include directories (``/opt/python/cp311-cp311/include/python3.11``
and its numpy). CMake refuses imported targets with missing include paths,
so a package that depends on their messages (eyehand_msgs) cannot build
until the paths are this interpreter's. Idempotent.

    python scripts/fix_ros_cmake.py <venv prefix>
"""
import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PYTHON = re.compile(r'/opt/python/cp\d+-cp\d+/include/python3\.\d+')
BUILD_NUMPY = re.compile(r'/opt/python/cp\d+-cp\d+/lib/python3\.\d+/site-packages/numpy/_?core/include')


def fix(prefix):
    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    changed = 0
    for path in Path(prefix, 'share').glob('*/cmake/*.cmake'):
        text = path.read_text()
        if '/opt/python/' not in text:
            continue
        new = BUILD_NUMPY.sub(numpy_include, BUILD_PYTHON.sub(python_include, text))
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


if __name__ == '__main__':
    if len(sys.argv) != 2:
        sys.exit('usage: fix_ros_cmake.py <venv prefix>')
    print(f'{fix(sys.argv[1])} CMake export files pointed at {sysconfig.get_paths()["include"]}')
