"""eyehand_record: record topics of a running graph to a rosbag2 bag (like ``ros2 bag record``).

Samples are stored as the CDR bytes that arrived (rclpy ``raw=True``
subscriptions), so recording costs no deserialisation and the bag holds
exactly what was sent. Topic names, types and QoS come from the interface
contract (:mod:`eyehand_common.interfaces`); other topics are given as
``/name:pkg/msg/Type[:qos]``.
"""
import argparse
import datetime
import functools
import signal
import sys
import threading
import time

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

from eyehand_common import messages
from eyehand_common.bag import BagError, BagRecorder
from eyehand_common.interfaces import CLOCK, DEFAULT, QOS_BY_NAME, TOPICS
from eyehand_common.node import EyehandNode

# a recorder keeps more than a node: a burst (the 240 Hz /clock, two cameras) must not overwrite
# samples before the recorder's callback took them
RECORDER_DEPTH = 100


def parse_topic(spec):
    """``'/name'`` (a topic of the contract), ``'/name:pkg/msg/Type'`` or ``'/name:pkg/msg/Type:qos'``
    -> (topic, typename, QoS profile)."""
    topic, _, rest = spec.partition(':')
    if not topic.startswith('/'):
        raise BagError(f'topic {spec!r}: a topic name starts with /')
    known = TOPICS.get(topic)
    if not rest:
        if known is None:
            raise BagError(f'{topic}: not a topic of the eyehand graph, give its type as {topic}:pkg/msg/Type '
                           f'(known: {", ".join(TOPICS)})')
        return topic, known.typename, known.qos
    typename, _, qos_name = rest.partition(':')
    try:
        typename = messages.check_type(typename)
        messages.message_class(typename)
    except messages.MessageTypeError as exc:
        raise BagError(f'{topic}: {exc}') from None
    if known is not None and typename != known.typename:
        raise BagError(f'{topic}: the graph publishes it as {known.typename}, not {typename}')
    if qos_name and qos_name not in QOS_BY_NAME:
        raise BagError(f'{topic}: QoS {qos_name!r} is not one of {", ".join(QOS_BY_NAME)}')
    if qos_name:
        return topic, typename, QOS_BY_NAME[qos_name]
    return topic, typename, known.qos if known is not None else DEFAULT


def all_topics():
    """(topic, typename, QoS) of every topic in the interface contract."""
    return [(t.name, t.typename, t.qos) for t in TOPICS.values()]


def selected_topics(specs=None, exclude_types=()):
    """(topic, typename, QoS) of each of ``specs`` (as :func:`parse_topic` takes them; None: every topic of the
    contract) but those of a message type in ``exclude_types``; BagError when that leaves none."""
    try:
        excluded = {messages.check_type(typename) for typename in exclude_types}
    except messages.MessageTypeError as exc:
        raise BagError(f'--exclude-topic-types: {exc}') from None
    topics = all_topics() if specs is None else [parse_topic(spec) for spec in specs]
    kept = [t for t in topics if t[1] not in excluded]
    if not kept:
        raise BagError(f'no topic left to record without {", ".join(sorted(excluded))}')
    return kept


def default_output():
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def recorder_qos(qos):
    """``qos`` (what the publishers offer) with the recorder's deeper history."""
    return QoSProfile(history=qos.history, depth=max(qos.depth, RECORDER_DEPTH), reliability=qos.reliability,
                      durability=qos.durability)


class RecorderNode(EyehandNode):
    """Raw subscriptions that write every sample of ``topics`` to ``recorder``, stamped with the node clock."""

    def __init__(self, recorder, topics, node_name='eyehand_record', **kwargs):
        super().__init__(node_name, **kwargs)
        self.recorder = recorder
        for topic, typename, qos in topics:
            recorder.add_topic(topic, typename, qos)
            self.create_subscription(messages.message_class(typename), topic,
                                     functools.partial(self.on_message, topic), recorder_qos(qos), raw=True)

    def on_message(self, topic, data):
        self.recorder.write(topic, data, max(0, self.get_clock().now().nanoseconds))


def spin(executor, recorder, duration_s=None, progress=None, stop=None):
    """Spin ``executor`` until ``duration_s`` (wall clock) has passed or ``stop`` (an Event) is set.

    Callbacks run to their end: a stop request is seen between them, so no bag write is cut. Between
    callbacks the recorder's open MCAP chunk is closed when it is due (``BagRecorder.flush``), so a
    recorder killed with -9 leaves a bag readable up to a few seconds before. Publishers that die or
    restart only change what arrives.
    """
    end = None if duration_s is None else time.monotonic() + duration_s
    while (end is None or time.monotonic() < end) and not (stop is not None and stop.is_set()):
        executor.spin_once(timeout_sec=0.1 if end is None else max(0.0, min(0.1, end - time.monotonic())))
        recorder.flush()
        if progress is not None:
            progress(sum(recorder.message_counts.values()))
    drain(executor, recorder)
    if progress is not None:
        progress(sum(recorder.message_counts.values()))


def drain(executor, recorder, quiet_rounds=3, limit=100_000):
    """Write what has arrived already (as ``ros2 bag record`` does on Ctrl-C): spin without waiting until
    ``quiet_rounds`` rounds in a row add nothing to the bag."""
    quiet = 0
    for _ in range(limit):
        before = sum(recorder.message_counts.values())
        executor.spin_once(timeout_sec=0.0)
        quiet = quiet + 1 if sum(recorder.message_counts.values()) == before else 0
        if quiet >= quiet_rounds:
            return


def main(argv=None):
    """Record topics to a rosbag2 bag until Ctrl-C, SIGTERM or --duration."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    own = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(prog='eyehand_record', description=main.__doc__, epilog=(
        'Topics: ' + ', '.join(TOPICS) + '. Any other topic as /name:pkg/msg/Type[:qos], '
        'qos one of ' + ', '.join(QOS_BY_NAME) + '. ROS arguments go after --ros-args.'))
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument('--topics', nargs='+', metavar='TOPIC', help='topics to record')
    which.add_argument('--all-known', action='store_true', help='record every topic of the eyehand graph')
    parser.add_argument('--exclude-topic-types', nargs='+', default=[], metavar='TYPE',
                        help='leave out the topics of these message types (e.g. sensor_msgs/msg/Image)')
    parser.add_argument('--output', '-o', help='bag directory to create (default rosbag2_<date>-<time>)')
    parser.add_argument('--storage', '-s', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--duration', type=float, help='stop after this many seconds (default: until Ctrl-C)')
    parser.add_argument('--use-sim-time', action='store_true', help=f'stamp messages with {CLOCK} time')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(own)
    if args.duration is not None and not args.duration > 0:
        parser.error(f'--duration must be > 0 s, got {args.duration}')
    if args.use_sim_time:
        ros_args = (ros_args or ['--ros-args']) + ['-p', 'use_sim_time:=true']

    try:
        topics = selected_topics(None if args.all_known else args.topics, args.exclude_topic_types)
    except BagError as exc:
        print(f'eyehand_record: {exc}', file=sys.stderr)
        return 2
    context = rclpy.Context()
    try:
        rclpy.init(args=['eyehand_record'] + ros_args, context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:  # malformed --ros-args: one line, without rcl's source locations
        print(f'eyehand_record: {str(exc).split(", at /")[0]}', file=sys.stderr)
        return 2
    try:
        recorder = BagRecorder(args.output or default_output(), storage=args.storage)
    except BagError as exc:
        rclpy.try_shutdown(context=context)
        print(f'eyehand_record: {exc}', file=sys.stderr)
        return 2
    stop = threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        # a flag, not an exception: an interrupt inside a bag write would leave a torn record
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda *_: stop.set())
    node = executor = None
    code = 0
    try:
        from tqdm import tqdm

        node = RecorderNode(recorder, topics, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        node.get_logger().info(f'recording {len(topics)} topics to {recorder.path}')
        print(f'eyehand_record: recording {len(topics)} topics to {recorder.path}', file=sys.stderr, flush=True)
        with tqdm(total=None, unit='msg', desc='recorded', disable=args.no_progress) as bar:
            def progress(count):
                bar.update(count - bar.n)
            spin(executor, recorder, args.duration, progress, stop)
    except KeyboardInterrupt:
        pass
    except (BagError, messages.MessageTypeError) as exc:
        print(f'eyehand_record: {exc}', file=sys.stderr)
        code = 1
    finally:
        path = recorder.close()
        counts = recorder.message_counts
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        print(f'eyehand_record: {sum(counts.values())} messages ('
              + ', '.join(f'{t} {n}' for t, n in counts.items()) + ')', file=sys.stderr)
        print(path, flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
