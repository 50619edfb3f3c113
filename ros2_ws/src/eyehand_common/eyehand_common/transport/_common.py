"""What both adapters share: QoS profiles, errors, ROS argument and parameter handling."""
import dataclasses
import math
import re
import sys
import time


class TransportError(RuntimeError):
    """A transport that cannot start or a topic that cannot be used."""


class ParameterError(ValueError):
    """A parameter value of the wrong type or failing its validation."""


@dataclasses.dataclass(frozen=True)
class QosProfile:
    """The few QoS settings eyehand uses; the rest are ROS 2's defaults."""

    name: str
    reliable: bool
    depth: int
    transient_local: bool = False


# rclpy.qos.qos_profile_sensor_data
SENSOR_DATA = QosProfile('sensor_data', reliable=False, depth=5)
# rclpy's default QoSProfile(depth=10)
COMMAND = QosProfile('command', reliable=True, depth=10)
# late joiners get the last value, like a latched topic
LATCHED = QosProfile('latched', reliable=True, depth=1, transient_local=True)
# rclpy's TimeSource subscribes /clock best-effort with depth 1
CLOCK = QosProfile('clock', reliable=False, depth=1)


def check_qos(qos):
    if isinstance(qos, QosProfile):
        return qos
    if isinstance(qos, int) and not isinstance(qos, bool) and qos > 0:
        return QosProfile(f'depth_{qos}', reliable=True, depth=qos)
    raise TransportError(f'QoS must be SENSOR_DATA, COMMAND, LATCHED or a history depth > 0, got {qos!r}')


_FLOAT = re.compile(r'^[+-]?((\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?|\.?inf|\.?nan)$', re.IGNORECASE)
_INT = re.compile(r'^[+-]?\d+$')


def parse_value(text):
    """A ``-p name:=value`` value, read the way rcl reads it (a YAML scalar or flow list)."""
    text = text.strip()
    if text.startswith('[') and text.endswith(']'):
        inner = text[1:-1].strip()
        return [parse_value(part) for part in inner.split(',')] if inner else []
    if len(text) >= 2 and text[0] == text[-1] and text[0] in '\'"':
        return text[1:-1]
    if text.lower() in ('true', 'false'):
        return text.lower() == 'true'
    if _INT.match(text):
        return int(text)
    if _FLOAT.match(text):
        return float(text.replace('.inf', 'inf').replace('.nan', 'nan').replace('.INF', 'inf'))
    return text


# ROS arguments that take one value and that the dds adapter does not use
_IGNORED_WITH_VALUE = {'-r', '--remap', '-e', '--enclave', '--params-file', '--log-config-file'}


def parse_ros_args(argv):
    """(parameter overrides {name: value}, log level or None) from a command line.

    Only what follows ``--ros-args`` (up to ``--``) is read; unknown arguments
    are ignored, as rclpy ignores non-ROS arguments.
    """
    overrides, log_level = {}, None
    if argv is None:
        argv = sys.argv
    args = list(argv)
    inside = False
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif inside and arg in ('-p', '--param') and i + 1 < len(args):
            i += 1
            name, sep, value = args[i].partition(':=')
            if sep and name:
                overrides[name] = parse_value(value)
        elif inside and arg == '--log-level' and i + 1 < len(args):
            i += 1
            log_level = args[i].rpartition(':=')[2].lower()
        elif inside and arg in _IGNORED_WITH_VALUE:
            i += 1
        i += 1
    return overrides, log_level


def ros_args_of(argv):
    """The ``--ros-args ... [--]`` parts of a command line, as rclpy's ``cli_args`` takes them."""
    out, inside = [], False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            out.append(arg)
        elif arg == '--' and inside:
            inside = False
        elif inside:
            out.append(arg)
    return out


def parameter_kind(default):
    """The parameter type implied by a default value."""
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'int'
    if isinstance(default, float):
        return 'float'
    if isinstance(default, str):
        return 'str'
    if isinstance(default, (list, tuple)):
        if default and all(isinstance(v, str) for v in default):
            return 'list[str]'
        if default and all(isinstance(v, int) and not isinstance(v, bool) for v in default):
            return 'list[int]'
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in default):
            return 'list[float]'
        if default and all(isinstance(v, bool) for v in default):
            return 'list[bool]'
    raise ParameterError(f'unsupported parameter default {default!r}: use bool, int, float, str or a list of them')


def _type_name(value):
    return type(value).__name__


def coerce_parameter(kind, value):
    """``value`` as a ``kind`` parameter, or (None, reason)."""
    number = (int, float)
    if kind == 'bool':
        return (value, None) if isinstance(value, bool) else (None, f'expected bool, got {_type_name(value)}')
    if kind == 'int':
        ok = isinstance(value, int) and not isinstance(value, bool)
        return (value, None) if ok else (None, f'expected int, got {_type_name(value)}')
    if kind == 'float':
        ok = isinstance(value, number) and not isinstance(value, bool)
        return (float(value), None) if ok else (None, f'expected float, got {_type_name(value)}')
    if kind == 'str':
        return (value, None) if isinstance(value, str) else (None, f'expected str, got {_type_name(value)}')
    if not isinstance(value, (list, tuple)):
        return None, f'expected {kind}, got {_type_name(value)}'
    element = kind[5:-1]
    out = []
    for v in value:
        c, why = coerce_parameter(element, v)
        if why:
            return None, f'expected {kind}, got an element {v!r} ({_type_name(v)})'
        out.append(c)
    return out, None


@dataclasses.dataclass
class Parameter:
    name: str
    kind: str
    value: object
    description: str
    validate: object = None


class ParameterTable:
    """Declared parameters of one node: typed, described, validated."""

    def __init__(self, node_name, overrides):
        self.node_name = node_name
        self.overrides = dict(overrides)
        self.parameters = {}

    def check(self, name, kind, value, validate):
        """The accepted value, or ParameterError naming node, parameter, value and reason."""
        coerced, why = coerce_parameter(kind, value)
        if why is None and validate is not None:
            why = validate(coerced)
        if why:
            raise ParameterError(f'{self.node_name}: parameter {name}={value!r} rejected: {why}')
        return coerced

    def declare(self, name, default, description, validate=None):
        if name in self.parameters:
            raise ParameterError(f'{self.node_name}: parameter {name} declared twice')
        kind = parameter_kind(default)
        default, why = coerce_parameter(kind, default)
        value = self.overrides.get(f'{self.node_name}:{name}', self.overrides.get(name, default))
        value = self.check(name, kind, value, validate)
        self.parameters[name] = Parameter(name, kind, value, description, validate)
        return value

    def get(self, name):
        try:
            return self.parameters[name].value
        except KeyError:
            raise ParameterError(f'{self.node_name}: parameter {name} is not declared') from None

    def set(self, name, value):
        try:
            p = self.parameters[name]
        except KeyError:
            raise ParameterError(f'{self.node_name}: parameter {name} is not declared') from None
        p.value = self.check(name, p.kind, value, p.validate)
        return p.value


def finite_positive(value):
    """A ready-made validator: a finite number > 0."""
    return None if math.isfinite(value) and value > 0 else 'must be a finite number > 0'


_LEVELS = {'debug': 10, 'info': 20, 'warn': 30, 'warning': 30, 'error': 40, 'fatal': 50}


class Logger:
    """rcutils' console format: ``[INFO] [<seconds>] [<node>]: message`` on stderr."""

    def __init__(self, name, level=None):
        self.name = name
        self.level = _LEVELS.get((level or 'info').lower(), 20)

    def _log(self, severity, level, message):
        if level >= self.level:
            sys.stderr.write(f'[{severity}] [{time.time():.9f}] [{self.name}]: {message}\n')
            sys.stderr.flush()

    def debug(self, message):
        self._log('DEBUG', 10, message)

    def info(self, message):
        self._log('INFO', 20, message)

    def warning(self, message):
        self._log('WARN', 30, message)

    warn = warning

    def error(self, message):
        self._log('ERROR', 40, message)

    def fatal(self, message):
        self._log('FATAL', 50, message)


def stamp_to_seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_sec_nanosec(t):
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


class NodeBase:
    """What a node offers whatever the adapter (see eyehand_common.transport)."""

    transport = None

    def time_msg(self, t=None):
        """builtin_interfaces/msg/Time for ``t`` seconds, or for now."""
        sec, nanosec = seconds_to_sec_nanosec(self.now() if t is None else t)
        return self.new_message('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.destroy()
