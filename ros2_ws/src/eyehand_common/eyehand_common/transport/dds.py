"""The dds adapter: a node on Cyclone DDS that a ROS 2 graph sees as one of its own."""
import math
import re
import threading
import time

from .. import messages
from . import _cyclone
from ._common import (
    CLOCK, Logger, NodeBase, ParameterTable, TransportError, check_qos, parse_ros_args, stamp_to_seconds,
)

_NODE_NAME = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*$')


class Publisher:
    def __init__(self, node, typename, topic, qos):
        self.node = node
        self.typename = typename
        self.topic = topic
        self.qos = qos
        self._writer = _cyclone.RawWriter(topic, typename, qos)
        self._buffer = None
        self._lock = threading.Lock()

    def publish(self, msg):
        got = messages.typename_of(msg)
        if got != self.typename:
            raise messages.MessageTypeError(
                f'{self.node.get_name()}: publisher on {self.topic} takes {self.typename}, '
                f'got {got or type(msg).__name__}')
        with self._lock:  # Cyclone copies the sample, so one buffer serves every publish
            view = messages.serialize_into(msg, self.typename, self._buffer, align=4)
            self._buffer = view.obj
            self._writer.write(view)

    def publish_raw(self, data):
        """Publish a message already serialised to CDR (as the replay and recording tools hold them)."""
        self._writer.write(data)

    def get_subscription_count(self):
        return self._writer.matched_count()

    def destroy(self):
        self._writer.close()


class Subscription:
    def __init__(self, node, typename, topic, callback, qos, raw=False):
        self.node = node
        self.typename = typename
        self.topic = topic
        self.callback = callback
        self.qos = qos
        self.raw = raw
        self._reader = _cyclone.RawReader(topic, typename, qos)

    def take_messages(self):
        """The messages waiting, oldest first; malformed samples are logged and dropped."""
        out = []
        for data, info in self._reader.take():
            if self.raw:  # CDR bytes as received, for the bag recorder
                out.append(bytes(data))
                continue
            try:
                out.append(messages.deserialize(data, self.typename))
            except messages.MalformedMessageError as exc:
                self.node.get_logger().error(f'dropped a sample on {self.topic}: {exc}')
        return out

    def get_publisher_count(self):
        return self._reader.matched_count()

    def destroy(self):
        self._reader.close()


class Timer:
    def __init__(self, node, period_s, callback):
        if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and period_s > 0):
            raise TransportError(f'{node.get_name()}: timer period must be a number > 0 s, got {period_s!r}')
        self.node = node
        self.period_s = float(period_s)
        self.callback = callback
        self.next_due = None
        self.cancelled = False

    def cancel(self):
        self.cancelled = True

    def is_canceled(self):  # rclpy's spelling
        return self.cancelled

    def reset(self):
        self.cancelled = False
        self.next_due = None

    def due_in(self, now):
        """Seconds until the timer fires (0 when due); starts counting at the first look."""
        if self.next_due is None or now < self.next_due - self.period_s:
            self.next_due = now + self.period_s  # first look, or time jumped back (sim reset)
        return max(0.0, self.next_due - now)

    def fire(self, now):
        behind = now - self.next_due
        self.next_due += self.period_s * (math.floor(behind / self.period_s) + 1)
        self.callback()


class DdsNode(NodeBase):
    transport = 'dds'

    def __init__(self, name, argv=None):
        if not isinstance(name, str) or not _NODE_NAME.match(name):
            raise TransportError(f'invalid node name {name!r}: letters, digits and _, not starting with a digit')
        overrides, log_level = parse_ros_args(argv)
        self._name = name
        self._logger = Logger(name, log_level)
        self._params = ParameterTable(name, overrides)
        _cyclone.check_available()
        _cyclone.participant()
        self._waitset = _cyclone.new_waitset()
        self._publishers, self._subscriptions, self._timers = [], [], []
        self._sim_clock = None
        self._sim_now = 0.0
        self._destroyed = False
        if self.declare_parameter('use_sim_time', False, 'Take time from /clock (rosgraph_msgs/Clock)'):
            self._sim_clock = self._attach(Subscription(self, 'rosgraph_msgs/msg/Clock', '/clock', None, CLOCK))
        self._announce()

    def _announce(self):
        readers = [s._reader.gid for s in self._subscriptions + ([self._sim_clock] if self._sim_clock else [])]
        _cyclone.graph().update(id(self), self._name, readers, [p._writer.gid for p in self._publishers])

    def get_name(self):
        return self._name

    def get_logger(self):
        return self._logger

    def declare_parameter(self, name, default, description='', validate=None):
        return self._params.declare(name, default, description, validate)

    def get_parameter(self, name):
        return self._params.get(name)

    def set_parameter(self, name, value):
        return self._params.set(name, value)

    new_message = staticmethod(messages.new_message)  # images.to_image_msg knows it by identity

    def create_publisher(self, typename, topic, qos):
        self._check_alive()
        pub = Publisher(self, messages.prepare(typename), topic, check_qos(qos))
        self._publishers.append(pub)
        self._announce()
        return pub

    def create_subscription(self, typename, topic, callback, qos, raw=False):
        self._check_alive()
        if not callable(callback):
            raise TransportError(f'{self._name}: subscription callback for {topic} is not callable')
        sub = self._attach(Subscription(self, messages.prepare(typename), topic, callback, check_qos(qos), raw))
        self._subscriptions.append(sub)
        self._announce()
        return sub

    def create_timer(self, period_s, callback):
        self._check_alive()
        timer = Timer(self, period_s, callback)
        self._timers.append(timer)
        return timer

    def destroy_timer(self, timer):
        timer.cancel()
        if timer in self._timers:
            self._timers.remove(timer)

    def destroy_publisher(self, pub):
        if pub in self._publishers:
            self._publishers.remove(pub)
            pub.destroy()
            self._announce()

    def destroy_subscription(self, sub):
        if sub in self._subscriptions:
            self._subscriptions.remove(sub)
            self._waitset.detach(sub._reader.condition)
            sub.destroy()
            self._announce()

    def now(self):
        return self._sim_now if self._sim_clock is not None else time.time()

    def _attach(self, sub):
        self._waitset.attach(sub._reader.condition)
        return sub

    def _check_alive(self):
        if self._destroyed:
            raise TransportError(f'{self._name}: node already destroyed')

    def _update_clock(self):
        if self._sim_clock is not None:
            for msg in self._sim_clock.take_messages():
                self._sim_now = stamp_to_seconds(msg.clock)

    def _due_timers(self):
        now = self.now()
        if self._sim_clock is not None and self._sim_now == 0.0:
            return [], math.inf  # ROS time is zero until the first /clock: timers wait
        due, wait = [], math.inf
        for timer in list(self._timers):
            if timer.cancelled:
                continue
            left = timer.due_in(now)
            if left <= 0:
                due.append(timer)
            wait = min(wait, left)
        # a sim-time timer waits on /clock; never sleep on a sim-time interval
        return due, (math.inf if self._sim_clock is not None else wait)

    def spin_once(self, timeout_s=0.1):
        """Wait up to ``timeout_s`` for messages or a due timer; run their callbacks here."""
        self._check_alive()
        end = time.monotonic() + max(0.0, timeout_s)
        while True:
            self._update_clock()
            due, timer_wait = self._due_timers() if self._timers else ((), math.inf)
            # samples already waiting are taken without a wait-set round trip (the usual case under load)
            ran = self._take_all()
            if not due and not ran:
                wait = min(timer_wait, max(0.0, end - time.monotonic()))
                if wait > 0:
                    self._waitset.wait(int(wait * 1e9))
                    self._update_clock()
                    if self._timers:
                        due, _ = self._due_timers()
                    ran = self._take_all()
            if due:
                now = self.now()
                for timer in due:
                    if not timer.cancelled:
                        ran = True
                        timer.fire(now)
            if ran or time.monotonic() >= end:
                return ran

    def _take_all(self):
        ran = False
        for sub in list(self._subscriptions):
            for msg in sub.take_messages():
                ran = True
                sub.callback(msg)
        return ran

    def spin(self, until=None):
        """Spin until the node is destroyed, or until ``until()`` is true (checked between callbacks)."""
        while not self._destroyed and not (until is not None and until()):
            self.spin_once(0.1)

    def destroy(self):
        if self._destroyed:
            return
        self._destroyed = True
        for sub in self._subscriptions + ([self._sim_clock] if self._sim_clock else []):
            try:
                self._waitset.detach(sub._reader.condition)
            except Exception:
                pass
            sub.destroy()
        for pub in self._publishers:
            pub.destroy()
        self._timers.clear()
        _cyclone._delete(self._waitset)
        _cyclone.graph().update(id(self))
