"""The ament_python packages look like `ros2 pkg create` made them, declare what they import and build with colcon."""
import ast
import configparser
import shutil
import subprocess
import xml.etree.ElementTree as ET
from importlib import metadata

import pytest

from conftest import AMENT_PYTHON_PACKAGES, SRC, VENV_BIN


def console_scripts(package):
    return sorted(ep.name for ep in metadata.distribution(package).entry_points if ep.group == 'console_scripts')


@pytest.mark.parametrize('package', AMENT_PYTHON_PACKAGES)
def test_ament_python_layout(package):
    root = SRC / package
    manifest = ET.parse(root / 'package.xml').getroot()
    assert manifest.get('format') == '3'
    assert manifest.findtext('name') == package
    assert manifest.find('export').findtext('build_type') == 'ament_python'
    assert (root / 'resource' / package).is_file()
    assert (root / package / '__init__.py').is_file()
    cfg = configparser.ConfigParser()
    cfg.read(root / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{package}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{package}'


CONSOLE_SCRIPTS = {
    'eyehand_common': ['eyehand_record', 'eyehand_replay'],
    'eyehand_sim': ['sim_node'],
    'eyehand_description': [],
    'eyehand_foveation': ['foveation_node'],
    'eyehand_grasp': ['grasp_node'],
    'eyehand_experiments': ['collect_foveation', 'collect_grasp', 'eval_combined', 'eval_foveation', 'eval_grasp',
                            'eyehand_report', 'eyehand_results', 'train_foveation', 'train_grasp'],
    'eyehand_viz': ['eyehand_viz'],
    'eyehand_bench': ['eyehand_bench'],
}
REPLAY_STEPS = {'foveation': 'eyehand_foveation.node:replay_step', 'grasp': 'eyehand_grasp.grasp_node:replay_step'}


def ros_imports(package):
    """The ROS packages (rclpy, message and interface packages, our own) that ``package``'s modules import."""
    found = set()
    for path in (SRC / package / package).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top in ('rclpy', 'builtin_interfaces', 'rcl_interfaces') or top.endswith('_msgs') or (
                        top.startswith('eyehand_') and top != package):
                    found.add(top)
    return found


@pytest.mark.parametrize('package', AMENT_PYTHON_PACKAGES)
def test_manifest_declares_every_ros_package_the_code_imports(package):
    manifest = ET.parse(SRC / package / 'package.xml').getroot()
    declared = {e.text for e in manifest.findall('exec_depend')}
    missing = ros_imports(package) - declared
    assert not missing, f'{package}/package.xml lacks <exec_depend> on {", ".join(sorted(missing))}'
    if package != 'eyehand_description':   # the nominal robot is data and plain Python: no ROS client
        # a node built on eyehand_common.node (StepNode) reaches rclpy through it
        assert 'rclpy' in declared or 'eyehand_common' in declared
    description = manifest.findtext('description')
    assert description and description.strip() == description, description
    assert description == metadata.metadata(package)['Summary'] or metadata.metadata(package)['Summary'] in (
        None, 'UNKNOWN'), 'setup.py and package.xml describe the package differently'


@pytest.mark.parametrize('package', AMENT_PYTHON_PACKAGES)
def test_console_scripts_and_replay_steps_keep_their_names(package):
    assert console_scripts(package) == CONSOLE_SCRIPTS[package]
    steps = {ep.name: ep.value for ep in metadata.distribution(package).entry_points
             if ep.group == 'eyehand.replay_steps'}
    assert steps == {k: v for k, v in REPLAY_STEPS.items() if v.startswith(package + '.')}


def test_msgs_package_is_an_interface_package():
    root = SRC / 'eyehand_msgs'
    manifest = ET.parse(root / 'package.xml').getroot()
    assert manifest.get('format') == '3'
    assert manifest.findtext('member_of_group') == 'rosidl_interface_packages'
    assert manifest.find('export').findtext('build_type') == 'ament_cmake'
    cmake = (root / 'CMakeLists.txt').read_text()
    assert 'rosidl_generate_interfaces' in cmake
    for msg in sorted((root / 'msg').glob('*.msg')):
        assert f'"msg/{msg.name}"' in cmake, f'{msg.name} is not listed in CMakeLists.txt'


@pytest.mark.parametrize('package', AMENT_PYTHON_PACKAGES)
def test_console_scripts_in_venv(package):
    for name in console_scripts(package):
        assert (VENV_BIN / name).is_file(), f'{name} of {package} missing from {VENV_BIN}'


def test_colcon_build_puts_executables_where_ros2_run_looks(tmp_path):
    colcon = shutil.which('colcon', path=str(VENV_BIN)) or shutil.which('colcon')
    assert colcon, 'colcon (colcon-common-extensions) is not installed'
    proc = subprocess.run(
        [colcon, '--log-base', str(tmp_path / 'log'), 'build', '--base-paths', str(SRC),
         '--packages-ignore', 'eyehand_msgs',
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install')],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    for package in AMENT_PYTHON_PACKAGES:
        install = tmp_path / 'install' / package
        assert (install / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).is_file()
        assert (install / 'share' / package / 'package.xml').is_file()
        for name in console_scripts(package):
            assert (install / 'lib' / package / name).is_file(), f'ros2 run {package} {name} would not find it'


@pytest.mark.parametrize('package', AMENT_PYTHON_PACKAGES)
def test_the_package_readme_has_a_row_for_every_module(package):
    root = SRC / package
    text = (root / 'README.md').read_text()
    rows = {line.split('|')[1].strip().strip('`') for line in text.splitlines() if line.startswith('| `')}
    modules = {p.stem for p in (root / package).glob('*.py') if p.stem != '__init__'}
    assert modules <= rows, f'{package}/README.md has no table row for: {sorted(modules - rows)}'
