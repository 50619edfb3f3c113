"""Each ament_python package's package.xml declares, as rosdep keys, what its modules import, and nothing else:
what a Jazzy user's `rosdep install --from-paths ros2_ws/src` installs is what the code needs."""
import ast
import sys
import xml.etree.ElementTree as ET

import pytest

from conftest import AMENT_PYTHON_PACKAGES, SRC

# import name -> rosdep key, for every package. ROS packages are their own keys; the others are the keys of
# ros/rosdistro's rosdep/base.yaml and python.yaml (the *-pip keys install from the package index on every
# platform: pybullet and rosbags are not Debian/Ubuntu packages).
ROSDEP_KEYS = {
    'rclpy': 'rclpy',
    'builtin_interfaces': 'builtin_interfaces',
    'rcl_interfaces': 'rcl_interfaces',
    'rosgraph_msgs': 'rosgraph_msgs',
    'std_msgs': 'std_msgs',
    'sensor_msgs': 'sensor_msgs',
    'geometry_msgs': 'geometry_msgs',
    'trajectory_msgs': 'trajectory_msgs',
    'eyehand_msgs': 'eyehand_msgs',
    'eyehand_common': 'eyehand_common',
    'eyehand_description': 'eyehand_description',
    'eyehand_sim': 'eyehand_sim',
    'eyehand_foveation': 'eyehand_foveation',
    'eyehand_grasp': 'eyehand_grasp',
    'eyehand_experiments': 'eyehand_experiments',
    'eyehand_viz': 'eyehand_viz',
    'eyehand_bench': 'eyehand_bench',
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'sklearn': 'python3-sklearn',
    'threadpoolctl': 'python3-sklearn',   # scikit-learn's own dependency (no key of its own)
    'joblib': 'python3-joblib',
    'matplotlib': 'python3-matplotlib',
    'cv2': 'python3-opencv',
    'tqdm': 'python3-tqdm',
    'pybullet': 'python3-pybullet-pip',
    'rosbags': 'python3-rosbags-pip',
}
# imports with no rosdep key anywhere: the pip name, which the manifest must name in a comment
NO_ROSDEP_KEY = {
    'foxglove': 'foxglove-sdk',
    'distributed': 'distributed',
}
# (package, key): declared although no module of the package imports it, and why
DECLARED_WITHOUT_IMPORT = {
    ('eyehand_viz', 'rclpy'): 'a node through eyehand_common.node; tests/test_packaging.py wants rclpy declared',
}
RUNTIME_TAGS = ('depend', 'exec_depend')               # what satisfies an import
CHECKED_TAGS = RUNTIME_TAGS + ('build_depend', 'build_export_depend')   # what must be imported to be declared
# buildtool_depend, test_depend and doc_depend are neither


def ament_python_packages(src=SRC):
    found = []
    for manifest in sorted(src.glob('*/package.xml')):
        export = ET.parse(manifest).getroot().find('export')
        if export is not None and export.findtext('build_type') == 'ament_python':
            found.append(manifest.parent.name)
    return found


def imports(package_dir):
    """{top-level module: [(file, line), ...]} of the absolute imports in the package's modules, without the
    standard library and the package itself."""
    package = package_dir.name
    found = {}
    for path in sorted((package_dir / package).rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != package:
                    found.setdefault(top, []).append((path.relative_to(package_dir.parent), node.lineno))
    return found


def manifest_problems(package_dir):
    """What package.xml and the package's imports disagree on, one sentence each (empty: they agree)."""
    package = package_dir.name
    text = (package_dir / 'package.xml').read_text()
    root = ET.fromstring(text)
    runtime = {e.text.strip() for tag in RUNTIME_TAGS for e in root.findall(tag)}
    declared = {e.text.strip(): e.tag for tag in CHECKED_TAGS for e in root.findall(tag)}
    problems, needed = [], set()
    for module, where in sorted(imports(package_dir).items()):
        file, line = where[0]
        at = f'{file}:{line}' + (f' and {len(where) - 1} more' if len(where) > 1 else '')
        if module in NO_ROSDEP_KEY:
            if NO_ROSDEP_KEY[module] not in text:
                problems.append(f'{package} imports {module} ({at}), which has no rosdep key: its package.xml must '
                                f'name the pip package {NO_ROSDEP_KEY[module]} in a comment')
            continue
        key = ROSDEP_KEYS.get(module)
        if key is None:
            problems.append(f'{package} imports {module} ({at}), which tests/test_manifests.py does not know: add '
                            f'its rosdep key to ROSDEP_KEYS (or the pip name to NO_ROSDEP_KEY)')
            continue
        needed.add(key)
        if key not in runtime:
            problems.append(f'{package}/package.xml lacks <exec_depend>{key}</exec_depend> for import {module} ({at})')
    for key, tag in sorted(declared.items()):
        if key not in needed and (package, key) not in DECLARED_WITHOUT_IMPORT:
            problems.append(f'{package}/package.xml declares <{tag}>{key}</{tag}>, which no module of {package} '
                            f'imports')
    return problems


def test_every_ament_python_package_is_checked():
    assert set(ament_python_packages()) >= set(AMENT_PYTHON_PACKAGES) | {'eyehand_bench'}


@pytest.mark.parametrize('package', ament_python_packages())
def test_manifest_declares_what_the_package_imports(package):
    problems = manifest_problems(SRC / package)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('package', ament_python_packages())
def test_declared_exceptions_are_still_needed(package):
    for (pkg, key), why in DECLARED_WITHOUT_IMPORT.items():
        if pkg == package:
            assert key in ROSDEP_KEYS.values() and key not in {
                ROSDEP_KEYS[m] for m in imports(SRC / package) if m in ROSDEP_KEYS}, (
                f'{package}: {key} is imported now; drop it from DECLARED_WITHOUT_IMPORT ({why})')


# --- the check itself, on made-up packages ------------------------------------------------------------

MANIFEST = """<?xml version="1.0"?>
<package format="3">
  <name>{name}</name>
  <version>0.1.0</version>
  <description>made up</description>
  <maintainer email="x@example.org">x</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_python</buildtool_depend>
  {depends}
  <test_depend>python3-pytest</test_depend>
  <export><build_type>ament_python</build_type></export>
</package>
"""


def make_package(tmp_path, depends, modules, name='fake_pkg'):
    root = tmp_path / name
    (root / name / 'sub').mkdir(parents=True)
    (root / 'package.xml').write_text(MANIFEST.format(name=name, depends='\n  '.join(
        f'<exec_depend>{d}</exec_depend>' for d in depends)))
    for file, source in modules.items():
        (root / name / file).write_text(source)
    return root


def test_an_undeclared_import_is_caught(tmp_path):
    root = make_package(tmp_path, ['rclpy'], {
        '__init__.py': '', 'node.py': 'import rclpy\n', 'sub/core.py': 'import os\n\nimport numpy as np\n'})
    assert ament_python_packages(tmp_path) == ['fake_pkg']
    (problem,) = manifest_problems(root)
    assert 'fake_pkg/package.xml lacks <exec_depend>python3-numpy</exec_depend>' in problem
    assert 'import numpy' in problem and 'fake_pkg/fake_pkg/sub/core.py:3' in problem


def test_an_unknown_import_names_the_package_the_module_and_the_file(tmp_path):
    root = make_package(tmp_path, [], {'__init__.py': 'from left_pad.core import pad\n'})
    (problem,) = manifest_problems(root)
    assert problem.startswith('fake_pkg imports left_pad (fake_pkg/fake_pkg/__init__.py:1)'), problem
    assert 'ROSDEP_KEYS' in problem


def test_a_declaration_nothing_imports_is_caught(tmp_path):
    root = make_package(tmp_path, ['python3-numpy', 'python3-scipy'], {'a.py': 'import numpy\n'})
    assert manifest_problems(root) == [
        'fake_pkg/package.xml declares <exec_depend>python3-scipy</exec_depend>, which no module of fake_pkg imports']


def test_stdlib_own_package_relative_imports_and_test_deps_are_not_dependencies(tmp_path):
    root = make_package(tmp_path, ['python3-sklearn'], {
        '__init__.py': 'from . import a\n', 'a.py': 'import json, xml.etree.ElementTree\nimport fake_pkg.sub\n'
                                                    'from .sub import b\nfrom sklearn.base import BaseEstimator\n'
                                                    'import threadpoolctl\n'})
    assert sorted(imports(root)) == ['sklearn', 'threadpoolctl']
    assert manifest_problems(root) == []   # python3-pytest (test) and ament_python (build tool) are not checked


def test_an_import_without_a_rosdep_key_must_be_named_in_the_manifest(tmp_path):
    root = make_package(tmp_path, [], {'v.py': 'import foxglove\n'})
    (problem,) = manifest_problems(root)
    assert 'foxglove' in problem and 'foxglove-sdk' in problem
    manifest = root / 'package.xml'
    manifest.write_text(manifest.read_text().replace('<test_depend>', '<!-- foxglove-sdk (pip) -->\n  <test_depend>'))
    assert manifest_problems(root) == []
