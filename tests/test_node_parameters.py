"""eyehand_common.node: parameters with descriptors, refused values, the ros2/demos main()."""
import subprocess
import sys
import textwrap

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from eyehand_common.node import EyehandNode, ParameterError, positive


class Demo(EyehandNode):
    def __init__(self, overrides=()):
        super().__init__('param_demo', parameter_overrides=list(overrides))
        self.rate = self.declare('rate_hz', 10.0, 'A rate (Hz)', check=positive, read_only=False)
        self.size = self.declare('size', 320, 'Image width (px)', range=(16, 4096))
        self.name_ = self.declare('colour', 'red', 'Goal colour')


def test_values_defaults_and_an_int_for_a_float(ros):
    node = Demo([Parameter('rate_hz', value=20)])
    try:
        assert node.rate == 20.0 and type(node.rate) is float
        assert node.size == 320 and node.name_ == 'red'
        assert node.param('rate_hz') == 20.0
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value, reason', [
    ('rate_hz', -1.0, 'must be a finite number > 0'),
    ('rate_hz', 'fast', 'expected float, got str'),
    ('size', 8, 'must be in [16, 4096]'),
])
def test_a_bad_start_value_is_one_clear_error(ros, name, value, reason):
    with pytest.raises(ParameterError) as info:
        Demo([Parameter(name, value=value)])
    text = str(info.value)
    assert text.startswith(f'param_demo: parameter {name} rejected') and reason in text and '\n' not in text


def test_set_parameters_takes_effect_or_is_refused_with_the_reason(ros):
    node = Demo()
    try:
        bad, = node.set_parameters([Parameter('rate_hz', value=0.0)])
        assert not bad.successful and 'must be a finite number > 0' in bad.reason
        assert node.param('rate_hz') == 10.0
        frozen, = node.set_parameters([Parameter('size', value=640)])
        assert not frozen.successful and 'read-only' in frozen.reason
        assert node.param('size') == 320
        good, = node.set_parameters([Parameter('rate_hz', value=5)])
        assert good.successful and node.param('rate_hz') == 5.0
    finally:
        node.destroy_node()


def test_descriptors_carry_description_range_and_read_only(ros):
    node = Demo()
    try:
        rate, size = node.describe_parameters(['rate_hz', 'size'])
        assert rate.description == 'A rate (Hz)' and not rate.read_only and rate.dynamic_typing
        assert size.read_only and size.integer_range[0].from_value == 16 and size.integer_range[0].to_value == 4096
        assert node.get_parameter_types(['size']) == [ParameterType.PARAMETER_INTEGER]
    finally:
        node.destroy_node()


PROGRAM = textwrap.dedent('''
    import sys
    from eyehand_common.node import EyehandNode, positive, run

    class Demo(EyehandNode):
        def __init__(self):
            super().__init__('param_demo')
            self.declare('rate_hz', 10.0, 'A rate (Hz)', check=positive)
            raise SystemExit(7)  # constructed: the parameter was accepted

    run(Demo, sys.argv)
''')


@pytest.mark.parametrize('args, code', [(['--ros-args', '-p', 'rate_hz:=-2.0'], 2),
                                        (['--ros-args', '-p', 'rate_hz:=3'], 7)])
def test_run_exits_2_with_one_line_on_a_refused_parameter(args, code):
    proc = subprocess.run([sys.executable, '-c', PROGRAM, *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == code, proc.stderr
    if code == 2:
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert lines == ['error: param_demo: parameter rate_hz rejected: rate_hz=-2.0: must be a finite number > 0'], \
            proc.stderr
