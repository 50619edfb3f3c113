"""The transport port: one node API, an rclpy adapter and a Cyclone DDS adapter.

    node = create_node('sim_node', argv)
    rate = node.declare_parameter('image_rate_hz', 10.0, 'Stereo image publish rate (Hz)',
                                  validate=lambda v: None if v > 0 else 'must be > 0')
    pub = node.create_publisher('sensor_msgs/msg/Image', '/stereo/left/image_raw', SENSOR_DATA)
    node.create_subscription('std_msgs/msg/Float64MultiArray', '/pan_tilt_controller/commands', cb, COMMAND)
    node.create_timer(1.0 / rate, tick)
    pub.publish(node.new_message('sensor_msgs/msg/Image', height=240, ...))

``EYEHAND_TRANSPORT=rclpy|dds`` forces an adapter; unset means rclpy when it
imports, else dds. Callbacks run only in the thread that spins.

Node: get_name, get_logger().debug/info/warning/error, declare_parameter(name,
default, description, validate) / get_parameter / set_parameter (ParameterError
when rejected), create_publisher / create_subscription (QoS SENSOR_DATA,
COMMAND, LATCHED, CLOCK or a depth), create_timer(period_s, cb), destroy_*,
new_message(type, **fields), now() (sim time from /clock with use_sim_time),
time_msg(t=None), spin_once(timeout_s), spin(), destroy(); run_node(factory) is the
ros2/demos main() (SIGINT/SIGTERM stop it between callbacks on dds). Publisher: publish,
get_subscription_count. Subscription: get_publisher_count. Timer: cancel,
is_canceled.

dds adapter: Cyclone DDS with ROS 2's wire conventions (topic ``rt/<name>``,
type ``<pkg>::msg::dds_::<Name>_``, rosbags CDR, typehash USER_DATA), domain
from ROS_DOMAIN_ID, loopback configuration cyclonedds_local.xml unless
CYCLONEDDS_URI is set or EYEHAND_DDS_LOCAL=0. Messages are rosbags dataclasses
with numpy arrays (received arrays are read-only views on the sample).
"""
import os
import signal
import sys
import threading

from ..messages import MalformedMessageError, MessageTypeError
from ._common import (
    CLOCK, COMMAND, LATCHED, SENSOR_DATA, NodeBase as Node, ParameterError, QosProfile, TransportError,
    finite_positive,
)

__all__ = [
    'create_node', 'run_node', 'select_transport', 'Node', 'QosProfile', 'SENSOR_DATA', 'COMMAND', 'LATCHED',
    'CLOCK', 'ParameterError', 'TransportError', 'MessageTypeError', 'MalformedMessageError', 'finite_positive',
]

TRANSPORTS = ('rclpy', 'dds')


def _rclpy_import_error():
    try:
        import rclpy  # noqa: F401
        from . import rclpy_adapter  # noqa: F401
    except Exception as exc:  # a half-sourced ROS install fails with more than ImportError
        return exc
    return None


def select_transport(environ=None):
    """'rclpy' or 'dds', from EYEHAND_TRANSPORT and what imports."""
    environ = os.environ if environ is None else environ
    forced = environ.get('EYEHAND_TRANSPORT', '').strip().lower()
    if forced and forced not in TRANSPORTS:
        raise TransportError(f'EYEHAND_TRANSPORT={environ["EYEHAND_TRANSPORT"]!r} is not a transport; '
                             f'use rclpy or dds, or unset it')
    if forced == 'dds':
        return 'dds'
    error = _rclpy_import_error()
    if error is None:
        return 'rclpy'
    if forced == 'rclpy':
        raise TransportError(f'EYEHAND_TRANSPORT=rclpy but rclpy cannot be imported ({type(error).__name__}: '
                             f'{error}); source ROS 2 Jazzy (source /opt/ros/jazzy/setup.bash) '
                             f'or use EYEHAND_TRANSPORT=dds')
    return 'dds'


def create_node(name, argv=None):
    """A node on the selected adapter; ``argv`` (default sys.argv) may carry ``--ros-args -p name:=value``."""
    if select_transport() == 'rclpy':
        from .rclpy_adapter import RclpyNode
        return RclpyNode(name, argv)
    from .dds import DdsNode
    return DdsNode(name, argv)


def _node_of(obj):
    if isinstance(obj, Node):
        return obj
    node = getattr(obj, 'node', None)
    if isinstance(node, Node):
        return node
    raise TypeError(f'run_node: the factory returned {type(obj).__name__}, '
                    f'which is neither a transport Node nor has one as .node')


def _terminate(signum, frame):
    raise KeyboardInterrupt


class _StopRequest:
    """SIGINT/SIGTERM on the dds adapter: the node stops between callbacks, never inside one.

    A callback cut short would leave half its work done (an input recorded
    without its outputs); a second signal while the first waits stops at once.
    """

    def __init__(self):
        self.requested = False

    def __call__(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


def run_node(factory, argv=None):
    """The ros2/demos main(): ``factory(argv)`` -> a Node (or an object with ``.node``), spin, clean up.

    Parameter errors print one line on stderr and exit with code 2; a
    transport that cannot start, or an unknown message type, with code 1.
    SIGINT and SIGTERM (what launch tools send) end it cleanly with code 0:
    rclpy's own handlers do it on rclpy, on dds the spin stops between callbacks.
    """
    obj = node = None
    shutdown = None
    main_thread = threading.current_thread() is threading.main_thread()
    if main_thread:
        previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
        signal.signal(signal.SIGTERM, _terminate)  # until the node spins: abort its construction
    try:
        try:
            transport = select_transport()
            if transport == 'rclpy':
                from .rclpy_adapter import shutdown
            obj = factory(argv)
            node = _node_of(obj)
        except ParameterError as exc:
            print(f'error: {exc}', file=sys.stderr)
            raise SystemExit(2) from None
        except (TransportError, MessageTypeError) as exc:
            print(f'error: {exc}', file=sys.stderr)
            raise SystemExit(1) from None
        if transport == 'dds' and main_thread:
            stop = _StopRequest()
            signal.signal(signal.SIGINT, stop)
            signal.signal(signal.SIGTERM, stop)
            node.spin(until=lambda: stop.requested)
        else:
            node.spin()
    except KeyboardInterrupt:
        pass
    except Exception as exc:
        if type(exc).__name__ != 'ExternalShutdownException':
            raise
    finally:
        try:
            if obj is not None and obj is not node and callable(getattr(obj, 'destroy', None)):
                obj.destroy()
            if node is not None:
                node.destroy()
            if shutdown is not None:
                shutdown()
        finally:
            if main_thread:  # after the clean-up, which a signal must not cut short either
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
