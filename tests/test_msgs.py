"""eyehand_msgs: every .msg passes ROS 2's own parser, the colcon-built classes, rosbags' type store (bags)
and the .msg files agree, and the package declares what it uses."""
import re
from pathlib import Path

import pytest
from rosidl_adapter.parser import parse_message_file

from eyehand_common import messages

MSGS = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'eyehand_msgs'


def parse_with_rosidl(paths):
    """{path: {'ok', 'fields': [[type, name]], 'constants': [[name, value]]} or {'ok': False, 'error'}}."""
    out = {}
    for path in map(str, paths):
        try:
            spec = parse_message_file('eyehand_msgs', path)
            out[path] = {'ok': True, 'fields': [[str(f.type), f.name] for f in spec.fields],
                         'constants': [[c.name, c.value] for c in spec.constants]}
        except Exception as exc:
            out[path] = {'ok': False, 'error': f'{type(exc).__name__}: {exc}'}
    return out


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


def test_rosidl_the_generated_classes_and_rosbags_read_the_same_fields():
    results = parse_with_rosidl(msg_files())
    store = messages.typestore()
    for path in msg_files():
        name = f'eyehand_msgs/msg/{path.stem}'
        spec = results[str(path)]
        rosidl_names = [n for _, n in spec['fields']]
        consts, fields = store.fielddefs[name]
        assert rosidl_names == [n for n, _ in fields], path.name
        assert spec['constants'] == [[c, v] for c, _, v in consts], path.name
        cls = messages.message_class(name)
        assert list(cls.get_fields_and_field_types()) == rosidl_names, path.name
        for constant, value in spec['constants']:
            assert getattr(cls, constant) == value, f'{path.name}: {constant}'


def test_arm_controller_status_is_typed():
    from eyehand_msgs.msg import ArmControllerStatus

    assert [ArmControllerStatus.ACCEPTED, ArmControllerStatus.DONE, ArmControllerStatus.REJECTED,
            ArmControllerStatus.ABORTED] == [0, 1, 2, 3]
    msg = ArmControllerStatus(status=ArmControllerStatus.ABORTED, reason='stalled')
    back = messages.deserialize(messages.serialize(msg), 'eyehand_msgs/msg/ArmControllerStatus')
    assert (back.status, back.reason) == (3, 'stalled')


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
        data = messages.serialize(messages.message_class(name)())
        assert messages.serialize(messages.deserialize(data, name)) == data
        assert messages.type_hash(name).startswith('RIHS01_')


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
    # the environment's own prefix (the venv, where setup.sh's colcon build installed eyehand_msgs) comes last
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'other'))
    monkeypatch.setattr(messages.sys, 'prefix', str(tmp_path / 'venv'))
    with pytest.raises(messages.MessageTypeError, match='AMENT_PREFIX_PATH.*sys.prefix'):
        messages.msg_dir()
    venv_share = tmp_path / 'venv' / 'share' / 'eyehand_msgs' / 'msg'
    venv_share.mkdir(parents=True)
    (venv_share / 'GazeState.msg').write_text('float64 pan\n')
    assert messages.msg_dir() == venv_share
