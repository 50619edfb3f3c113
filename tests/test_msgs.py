"""eyehand_msgs: every .msg passes ROS 2's own parser, and the package declares what it uses."""
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from eyehand_common import messages

MSGS = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'eyehand_msgs'
SYSTEM_PYTHON = '/usr/bin/python3'

# run by Debian's python (the venv cannot import python3-rosidl)
PARSE = r'''
import json, sys
from rosidl_adapter.parser import parse_message_file
out = {}
for path in sys.argv[1:]:
    try:
        spec = parse_message_file('eyehand_msgs', path)
        out[path] = {'ok': True, 'fields': [[str(f.type), f.name] for f in spec.fields]}
    except Exception as exc:
        out[path] = {'ok': False, 'error': f'{type(exc).__name__}: {exc}'}
print(json.dumps(out))
'''


def _rosidl_python():
    for python in (SYSTEM_PYTHON, shutil.which('python3')):
        if python and Path(python).exists():
            ok = subprocess.run([python, '-c', 'import rosidl_adapter.parser'], capture_output=True).returncode == 0
            if ok:
                return python
    apt = shutil.which('apt-cache')
    if apt and subprocess.run([apt, 'show', 'python3-rosidl'], capture_output=True).returncode == 0:
        pytest.fail('ROS 2 .msg parser missing: apt can provide it, run `apt-get install python3-rosidl` '
                    '(scripts/test.sh does this when run as root)')
    pytest.skip('ROS 2 .msg parser (rosidl_adapter) not importable and apt has no python3-rosidl on this system')


def parse_with_rosidl(paths):
    python = _rosidl_python()
    proc = subprocess.run([python, '-c', PARSE, *map(str, paths)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def msg_files():
    files = sorted((MSGS / 'msg').glob('*.msg'))
    assert files, f'no .msg files in {MSGS / "msg"}'
    return files


def test_every_msg_passes_the_rosidl_parser():
    results = parse_with_rosidl(msg_files())
    failed = {Path(p).name: r['error'] for p, r in results.items() if not r['ok']}
    assert not failed, f'rosidl_adapter rejects: {failed}'
    assert len(results) == len(msg_files())


def test_the_parser_check_catches_a_broken_definition(tmp_path):
    broken = tmp_path / 'Broken.msg'
    broken.write_text('float64 pan\nnot a valid line at all\n')
    good = tmp_path / 'Good.msg'
    good.write_text('float64 pan\n')
    results = parse_with_rosidl([broken, good])
    assert results[str(good)]['ok']
    assert not results[str(broken)]['ok'] and results[str(broken)]['error']


def test_rosidl_and_rosbags_read_the_same_fields():
    results = parse_with_rosidl(msg_files())
    for path in msg_files():
        rosidl_names = [name for _, name in results[str(path)]['fields']]
        rosbags_names = [name for name, _ in messages.fields_of(f'eyehand_msgs/msg/{path.stem}')]
        assert rosidl_names == rosbags_names, path.name


def test_cmake_lists_every_msg_and_declares_dependencies():
    cmake = (MSGS / 'CMakeLists.txt').read_text()
    listed = set(re.findall(r'"msg/(\w+)\.msg"', cmake))
    assert listed == {p.stem for p in msg_files()}
    package_xml = (MSGS / 'package.xml').read_text()
    used = set()
    for path in msg_files():
        used |= set(re.findall(r'^\s*(\w+)/\w+', path.read_text(), flags=re.M))
    used.discard('eyehand_msgs')
    for package in used:
        assert f'<depend>{package}</depend>' in package_xml, package
        assert f'find_package({package} REQUIRED)' in cmake, package
        assert re.search(rf'DEPENDENCIES[^)]*\b{package}\b', cmake), package
    assert '<member_of_group>rosidl_interface_packages</member_of_group>' in package_xml


def test_every_own_type_resolves_in_the_type_store():
    names = messages.own_message_types()
    assert names == sorted(f'eyehand_msgs/msg/{p.stem}' for p in msg_files())
    for name in names:
        data = messages.serialize(messages.new_message(name))
        assert messages.serialize(messages.deserialize(data, name)) == data


def test_msgs_dir_override_is_honoured(tmp_path, monkeypatch):
    monkeypatch.setenv('EYEHAND_MSGS_DIR', str(tmp_path))
    with pytest.raises(messages.MessageTypeError, match='EYEHAND_MSGS_DIR'):
        messages.msg_dir()
    (tmp_path / 'GazeState.msg').write_text('float64 pan\n')
    assert messages.msg_dir() == tmp_path


def test_msgs_found_in_an_installed_share_directory(tmp_path, monkeypatch):
    share = tmp_path / 'install' / 'share' / 'eyehand_msgs' / 'msg'
    share.mkdir(parents=True)
    (share / 'GazeState.msg').write_text('float64 pan\n')
    monkeypatch.delenv('EYEHAND_MSGS_DIR', raising=False)
    monkeypatch.setattr(messages, '__file__', str(tmp_path / 'site' / 'eyehand_common' / 'messages.py'))
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path / "other"}:{tmp_path / "install"}')
    assert messages.msg_dir() == share
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'other'))
    with pytest.raises(messages.MessageTypeError, match='AMENT_PREFIX_PATH'):
        messages.msg_dir()
