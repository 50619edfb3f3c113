"""The ament_python packages look like `ros2 pkg create` made them and build with colcon."""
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
