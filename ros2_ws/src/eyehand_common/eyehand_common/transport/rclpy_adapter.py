"""The rclpy adapter: a thin wrapper of rclpy.node.Node for a sourced ROS 2 Jazzy."""
import array

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException  # noqa: F401  (run_node catches it)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node as _RclpyNode
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosidl_runtime_py.utilities import get_message

from .. import messages
from ._common import (
    NodeBase, ParameterError, ParameterTable, TransportError, check_qos, parse_ros_args, ros_args_of,
)


def rclpy_qos(profile):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=profile.depth,
        reliability=ReliabilityPolicy.RELIABLE if profile.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if profile.transient_local else DurabilityPolicy.VOLATILE,
    )


def message_class(typename):
    name = messages.normalize_typename(typename)
    try:
        return get_message(name)
    except (AttributeError, ModuleNotFoundError, ValueError) as exc:
        raise messages.MessageTypeError(f'unknown message type {typename!r} ({exc})') from None


def typename_of(msg):
    cls = type(msg)
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def _convert(current, value):
    """``value`` in the container type rosidl uses for this field."""
    if isinstance(current, array.array) and isinstance(value, (np.ndarray, bytes, bytearray, memoryview)):
        out = array.array(current.typecode)
        if isinstance(value, np.ndarray):
            value = np.ascontiguousarray(value, dtype=np.dtype(current.typecode)).tobytes()
        out.frombytes(value)
        return out
    if isinstance(current, np.ndarray):
        return np.asarray(value, dtype=current.dtype).reshape(-1)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    return value


def new_message(typename, **fields):
    cls = message_class(typename)
    msg = cls()
    known = cls.get_fields_and_field_types()
    unknown = sorted(set(fields) - set(known))
    if unknown:
        raise messages.MessageTypeError(
            f'{messages.normalize_typename(typename)} has no field {", ".join(map(repr, unknown))}; '
            f'fields: {", ".join(known)}')
    for field, value in fields.items():
        try:
            setattr(msg, field, _convert(getattr(msg, field), value))
        except (AssertionError, TypeError, ValueError) as exc:
            raise messages.MessageTypeError(f'{typename}.{field}: {exc or "value rejected"}') from None
    return msg


class Publisher:
    def __init__(self, node, typename, topic, qos):
        self.node = node
        self.typename = typename
        self.topic = topic
        self.qos = qos
        self._cls = message_class(typename)
        self._pub = node._node.create_publisher(self._cls, topic, rclpy_qos(qos))

    def publish(self, msg):
        if type(msg) is not self._cls:
            raise messages.MessageTypeError(
                f'{self.node.get_name()}: publisher on {self.topic} takes {self.typename}, got {typename_of(msg)}')
        self._pub.publish(msg)

    def publish_raw(self, data):
        """Publish a message already serialised to CDR (rclpy publishes bytes as they are)."""
        self._pub.publish(bytes(data))

    def get_subscription_count(self):
        return self._pub.get_subscription_count()

    def destroy(self):
        self.node._node.destroy_publisher(self._pub)


class Subscription:
    def __init__(self, node, typename, topic, callback, qos, raw=False):
        self.node = node
        self.typename = typename
        self.topic = topic
        self.callback = callback
        self.qos = qos
        self.raw = raw
        self._sub = node._node.create_subscription(message_class(typename), topic, callback, rclpy_qos(qos),
                                                   raw=raw)

    def get_publisher_count(self):
        return self.node._node.count_publishers(self.topic)

    def destroy(self):
        self.node._node.destroy_subscription(self._sub)


class RclpyNode(NodeBase):
    transport = 'rclpy'

    def __init__(self, name, argv=None):
        if not rclpy.ok():
            rclpy.init(args=None if argv is None else ['eyehand', *argv])  # rcl skips a program name
        overrides, _ = parse_ros_args(argv)
        try:
            # this node's own --ros-args, for a second node created with other arguments in one process
            self._node = _RclpyNode(name, cli_args=None if argv is None else ros_args_of(argv))
        except Exception as exc:
            raise TransportError(f'cannot create rclpy node {name!r}: {exc}') from None
        self._params = ParameterTable(name, overrides)
        self._node.add_on_set_parameters_callback(self._on_set_parameters)

    def get_name(self):
        return self._node.get_name()

    def get_logger(self):
        return self._node.get_logger()

    def declare_parameter(self, name, default, description='', validate=None):
        if name == 'use_sim_time':  # rclpy declares and handles it
            return self._node.get_parameter(name).value
        # dynamic typing so that '-p rate:=10' reaches our check (int accepted for a float) instead of rclpy's
        descriptor = ParameterDescriptor(description=description, dynamic_typing=True)
        try:
            value = self._node.declare_parameter(name, default, descriptor).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ParameterError(f'{self.get_name()}: parameter {name} rejected: {exc}') from None
        self._params.overrides[name] = value
        return self._params.declare(name, default, description, validate)

    def _on_set_parameters(self, parameters):
        accepted = {}
        for p in parameters:
            if p.name in self._params.parameters:
                entry = self._params.parameters[p.name]
                try:
                    accepted[p.name] = self._params.check(p.name, entry.kind, p.value, entry.validate)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        for n, v in accepted.items():
            self._params.parameters[n].value = v
        return SetParametersResult(successful=True)

    def get_parameter(self, name):
        if name == 'use_sim_time':
            return self._node.get_parameter(name).value
        return self._params.get(name)

    def set_parameter(self, name, value):
        from rclpy.parameter import Parameter

        result = self._node.set_parameters([Parameter(name, value=value)])[0]
        if not result.successful:
            raise ParameterError(result.reason)
        return self._params.get(name)

    def new_message(self, typename, **fields):
        return new_message(typename, **fields)

    def create_publisher(self, typename, topic, qos):
        return Publisher(self, messages.normalize_typename(typename), topic, check_qos(qos))

    def create_subscription(self, typename, topic, callback, qos, raw=False):
        return Subscription(self, messages.normalize_typename(typename), topic, callback, check_qos(qos), raw)

    def create_timer(self, period_s, callback):
        return self._node.create_timer(period_s, callback)

    def destroy_timer(self, timer):
        self._node.destroy_timer(timer)

    def destroy_publisher(self, pub):
        pub.destroy()

    def destroy_subscription(self, sub):
        sub.destroy()

    def now(self):
        return self._node.get_clock().now().nanoseconds * 1e-9

    def spin_once(self, timeout_s=0.1):
        rclpy.spin_once(self._node, timeout_sec=timeout_s)

    def spin(self):
        rclpy.spin(self._node)

    def destroy(self):
        if self._node is not None:
            self._node.destroy_node()
            self._node = None


def shutdown():
    rclpy.try_shutdown()
