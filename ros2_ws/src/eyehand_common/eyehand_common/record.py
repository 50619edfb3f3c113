"""eyehand_record: record topics of a running graph to a rosbag2 bag (like ``ros2 bag record``).

Samples are stored as the CDR bytes that arrived (raw subscriptions), so
recording costs no deserialisation and the bag holds exactly what was sent.
"""
import argparse
import datetime
import functools
import signal
import sys
import threading
import time

from eyehand_common import messages
from eyehand_common.bag import BagError, BagRecorder
from eyehand_common.transport import CLOCK, COMMAND, LATCHED, SENSOR_DATA, TransportError, create_node

QOS_BY_NAME = {'sensor_data': SENSOR_DATA, 'command': COMMAND, 'latched': LATCHED, 'clock': CLOCK}

# The graph's topics, their types and the QoS to subscribe with: best effort
# where publishers may be best effort (a reliable reader would not match them).
KNOWN_TOPICS = {
    '/clock': ('rosgraph_msgs/msg/Clock', CLOCK),
    '/stereo/left/image_raw': ('sensor_msgs/msg/Image', SENSOR_DATA),
    '/stereo/right/image_raw': ('sensor_msgs/msg/Image', SENSOR_DATA),
    '/stereo/left/camera_info': ('sensor_msgs/msg/CameraInfo', SENSOR_DATA),
    '/stereo/right/camera_info': ('sensor_msgs/msg/CameraInfo', SENSOR_DATA),
    '/joint_states': ('sensor_msgs/msg/JointState', SENSOR_DATA),
    '/arm_controller/joint_trajectory': ('trajectory_msgs/msg/JointTrajectory', COMMAND),
    '/pan_tilt_controller/commands': ('std_msgs/msg/Float64MultiArray', COMMAND),
    '/gripper_controller/commands': ('std_msgs/msg/Float64MultiArray', COMMAND),
    '/arm_controller/status': ('std_msgs/msg/String', COMMAND),
    '/foveation/goal': ('std_msgs/msg/String', COMMAND),
    '/foveation/gaze': ('eyehand_msgs/msg/GazeState', COMMAND),
    '/foveation/result': ('eyehand_msgs/msg/FoveationResult', COMMAND),
    '/grasp/plan': ('eyehand_msgs/msg/GraspPlan', COMMAND),
    '/grasp/result': ('eyehand_msgs/msg/GraspResult', COMMAND),
    '/sim/scene_request': ('eyehand_msgs/msg/SceneRequest', COMMAND),
    '/sim/scene_state': ('eyehand_msgs/msg/SceneState', LATCHED),
}


def parse_topic(spec):
    """``'/name'`` (a known topic), ``'/name:pkg/msg/Type'`` or ``'/name:pkg/msg/Type:qos'``
    -> (topic, typename, QoS profile)."""
    topic, _, rest = spec.partition(':')
    if not topic.startswith('/'):
        raise BagError(f'topic {spec!r}: a topic name starts with /')
    if not rest:
        if topic not in KNOWN_TOPICS:
            raise BagError(f'{topic}: not a known topic, give its type as {topic}:pkg/msg/Type '
                           f'(known: {", ".join(KNOWN_TOPICS)})')
        return (topic,) + KNOWN_TOPICS[topic]
    typename, _, qos_name = rest.partition(':')
    try:
        typename = messages.check_type(typename)
    except messages.MessageTypeError as exc:
        raise BagError(f'{topic}: {exc}') from None
    if qos_name and qos_name not in QOS_BY_NAME:
        raise BagError(f'{topic}: QoS {qos_name!r} is not one of {", ".join(QOS_BY_NAME)}')
    default = KNOWN_TOPICS.get(topic, (None, COMMAND))[1]
    return topic, typename, QOS_BY_NAME[qos_name] if qos_name else default


def default_output():
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


class Recording:
    """A node whose raw subscriptions write every sample of ``topics`` to ``recorder``."""

    def __init__(self, node, recorder, topics):
        self.node = node
        self.recorder = recorder
        for topic, typename, qos in topics:
            recorder.add_topic(topic, typename, qos)
            node.create_subscription(typename, topic, functools.partial(self.on_message, topic), qos, raw=True)

    def on_message(self, topic, data):
        self.recorder.write(topic, data, round(self.node.now() * 1e9))

    def spin(self, duration_s=None, progress=None, stop=None):
        """Record until ``duration_s`` (wall clock) has passed or ``stop`` (an Event) is set."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while (end is None or time.monotonic() < end) and not (stop is not None and stop.is_set()):
            self.node.spin_once(0.1 if end is None else max(0.0, min(0.1, end - time.monotonic())))
            if progress is not None:
                progress(sum(self.recorder.message_counts.values()))


def main(argv=None):
    """Record topics to a rosbag2 bag until Ctrl-C or --duration."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    own = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(prog='eyehand_record', description=main.__doc__, epilog=(
        'Topics: ' + ', '.join(KNOWN_TOPICS) + '. Any other topic as /name:pkg/msg/Type[:qos], '
        'qos one of ' + ', '.join(QOS_BY_NAME) + '. ROS arguments go after --ros-args.'))
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument('--topics', nargs='+', metavar='TOPIC', help='topics to record')
    which.add_argument('--all-known', action='store_true', help='record every topic of the eyehand graph')
    parser.add_argument('--output', '-o', help='bag directory to create (default rosbag2_<date>-<time>)')
    parser.add_argument('--storage', '-s', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--duration', type=float, help='stop after this many seconds (default: until Ctrl-C)')
    parser.add_argument('--use-sim-time', action='store_true', help='stamp messages with /clock time')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(own)
    if args.duration is not None and not args.duration > 0:
        parser.error(f'--duration must be > 0 s, got {args.duration}')
    if args.use_sim_time:
        ros_args = (ros_args or ['--ros-args']) + ['-p', 'use_sim_time:=true']

    try:
        topics = ([(t,) + KNOWN_TOPICS[t] for t in KNOWN_TOPICS] if args.all_known
                  else [parse_topic(spec) for spec in args.topics])
        recorder = BagRecorder(args.output or default_output(), storage=args.storage)
    except BagError as exc:
        print(f'eyehand_record: {exc}', file=sys.stderr)
        return 2
    node = None
    stop = threading.Event()
    try:
        from tqdm import tqdm

        node = create_node('eyehand_record', ['eyehand_record'] + ros_args)
        if threading.current_thread() is threading.main_thread():
            # a flag, not an exception: an interrupt inside a bag write would leave a torn record
            for signum in (signal.SIGINT, signal.SIGTERM):
                signal.signal(signum, lambda *_: stop.set())
        recording = Recording(node, recorder, topics)
        print(f'eyehand_record: recording {len(topics)} topics to {recorder.path}', file=sys.stderr, flush=True)
        with tqdm(total=None, unit='msg', desc='recorded', disable=args.no_progress) as bar:
            def progress(count):
                bar.update(count - bar.n)
            recording.spin(args.duration, progress, stop)
    except KeyboardInterrupt:
        pass
    except (TransportError, BagError, messages.MessageTypeError) as exc:
        print(f'eyehand_record: {exc}', file=sys.stderr)
        return 1
    finally:
        path = recorder.close()
        counts = recorder.message_counts
        if node is not None:
            transport = node.transport
            node.destroy()
            if transport == 'rclpy':
                from eyehand_common.transport.rclpy_adapter import shutdown
                shutdown()
        print(f'eyehand_record: {sum(counts.values())} messages ('
              + ', '.join(f'{t} {n}' for t, n in counts.items()) + ')', file=sys.stderr)
        print(path, flush=True)
    return 0
