"""What every eyehand node shares on top of rclpy: checked parameters, a core step attached to its
topics (:class:`StepNode`) and the ros2/demos ``main()``.

    class SimNode(EyehandNode):
        def __init__(self):
            super().__init__('sim_node')
            self.rate = self.declare('image_rate_hz', 10.0, 'Stereo image rate (Hz)', check=positive)

    def main(args=None):
        run(SimNode, args)

``declare`` makes a ``ParameterDescriptor`` (description, range,
``read_only`` unless the node applies changes) and registers the value's
check with the node's one ``add_on_set_parameters_callback``, so a bad
``-p name:=value`` stops the node with one line and a bad ``ros2 param
set`` is refused with the reason, never accepted and then ignored.
"""
import math
import signal
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException, InvalidParameterValueException, ParameterAlreadyDeclaredException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from eyehand_common.io import ModelFileError
from eyehand_common.replay import ParameterError, attach_step, step_recorder


def positive(value):
    return None if math.isfinite(value) and value > 0 else 'must be a finite number > 0'


def non_negative(value):
    return None if math.isfinite(value) and value >= 0 else 'must be a finite number >= 0'


def _number(v):
    return str(v) if type(v) is int else f'{v:g}'


def in_range(lo, hi):
    """A check for lo <= value <= hi (numbers, both ends included)."""
    def check(value):
        return None if lo <= value <= hi else f'must be in [{_number(lo)}, {_number(hi)}]'
    return check


def _kind(default):
    for kind in (bool, int, float, str):
        if type(default) is kind:
            return kind
    raise ParameterError(f'unsupported parameter default {default!r}: use bool, int, float or str')


def _coerce(kind, value):
    """(value as ``kind``, None) or (None, reason); an int is a valid float (``-p rate:=10``)."""
    if kind is float and type(value) in (int, float):
        return float(value), None
    if type(value) is kind:
        return value, None
    return None, f'expected {kind.__name__}, got {type(value).__name__}'


def _short(value, limit=80):
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 5] + '...' + text[-2:]


class EyehandNode(Node):
    """An rclpy node whose parameters are declared with a description, a type, a range and a check."""

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        self._checks = {}
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def declare(self, name, default, description, check=None, read_only=True, range=None):
        """Declare ``name`` and return its value (``float`` parameters accept integers).

        ``check(value)`` returns None or the reason a value is refused;
        ``range`` = (lo, hi) goes into the descriptor (for ``ros2 param
        describe``) and is enforced too. ``read_only=False`` only for
        parameters whose new value the node applies.
        """
        kind = _kind(default)
        descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                         dynamic_typing=kind is float)
        if range is not None:
            lo, hi = range
            if kind is int:
                descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                                      step=0.0)]
            bounded = in_range(lo, hi)
            own = check
            check = bounded if own is None else (lambda v: bounded(v) or own(v))
        self._checks[name] = (kind, check)
        try:
            value = self.declare_parameter(name, default, descriptor).value
        except (InvalidParameterValueException, InvalidParameterTypeException,
                ParameterAlreadyDeclaredException) as exc:
            reason = self._refusal(name, getattr(self._parameter_overrides.get(name), 'value', None)) or str(exc)
            # a refused start value ends the node: leave nothing (rosout publisher, services) behind
            node_name = self.get_name()
            self.destroy_node()
            raise ParameterError(f'{node_name}: parameter {name} rejected: {reason}') from None
        return _coerce(kind, value)[0]

    def declare_table(self, table):
        """Declare every :class:`~eyehand_common.params.Parameter` of ``table`` in order; name -> value."""
        values = {}
        for p in table:
            check = p.check
            if p.relation is not None:
                own, relation, before = check, p.relation, dict(values)
                check = (lambda v, own=own, relation=relation, before=before:
                         (own(v) if own is not None else None) or relation(v, before))
            values[p.name] = self.declare(p.name, p.default, p.description, check=check, read_only=p.read_only,
                                          range=p.range)
        return values

    def _refusal(self, name, value):
        """Why ``value`` is refused for ``name`` ('name=value: reason'), or None."""
        kind, check = self._checks[name]
        coerced, why = _coerce(kind, value)
        if why is None and check is not None:
            why = check(coerced)
        return f'{name}={_short(value)}: {why}' if why else None

    def param(self, name):
        """The current value of a parameter declared with :meth:`declare`."""
        kind, _ = self._checks[name]
        return _coerce(kind, self.get_parameter(name).value)[0]

    def _on_set_parameters(self, parameters):
        for p in parameters:
            why = self._refusal(p.name, p.value) if p.name in self._checks else None
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)


class StepNode(EyehandNode):
    """A node whose work is a core step (:mod:`eyehand_common.replay`) on the contract's topics.

    :meth:`attach` subscribes the step's inputs and publishes its outputs,
    records them to the node's own bag on request, and bounds the step's
    task in flight (a goal, a grasp attempt) in wall-clock time. Its
    parameters are read once, at start (read-only): a change during a run
    would not be in the node's bag, and its replay could not match.
    """

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        self.recorder = None

    def attach(self, step, bag_path, wall_timeout_s, task, expire_topic):
        """Run ``step`` live, recorded to a new bag at ``bag_path`` (empty: not recorded). ``task()`` names the
        step's task in flight (None when idle); one that has no result after ``wall_timeout_s`` of wall-clock
        time is handed a String on ``expire_topic`` (one of the step's ``internal_inputs``)."""
        self.recorder = step_recorder(bag_path)
        self.attached = attach_step(self, step, recorder=self.recorder)
        self.wall_timeout, self.task, self.expire_topic = wall_timeout_s, task, expire_topic
        self.task_clock = (None, 0.0)   # (task, monotonic time the timer first saw it)
        # wall time, not the node clock: the bound holds when /clock stops or restarts
        self.create_timer(0.1, self.on_wall_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_wall_timer(self):
        task = self.task()
        if task is None:
            return
        if self.task_clock[0] != task:
            self.task_clock = (task, time.monotonic())
        elif time.monotonic() - self.task_clock[1] > self.wall_timeout:
            self.attached.feed(self.expire_topic,
                               String(data=f'no result within {self.wall_timeout:g} s of wall-clock time'))

    def destroy_node(self):
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        return super().destroy_node()


class StopRequest:
    """SIGINT/SIGTERM: the spin stops between callbacks, never inside one.

    rclpy's own handlers shut the context down at once, so a callback busy
    publishing (a burst of physics steps) died with "publisher's context is
    invalid" and the node exited 1 on about half of its SIGTERMs. A second
    signal while the first waits for a callback to end stops at once.
    """

    def __init__(self):
        self.requested = False

    def __call__(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


def run(node_class, args=None):
    """The ros2/demos ``main()``: init, make the node, spin, destroy, shut down.

    A refused parameter prints one line on stderr and exits with code 2, a
    model file the node cannot load (ModelFileError) one line and code 1;
    Ctrl-C and SIGTERM (what launch tools and ``kill`` send) end the spin
    between two callbacks, and the node exits with code 0.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    stop = StopRequest()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {}
    try:
        node = node_class()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if main_thread:
            previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
        while not stop.requested and rclpy.ok():
            # bounded: a Python signal handler only runs once rcl_wait returns, so an idle node would not stop
            executor.spin_once(timeout_sec=0.1)
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = 2
    except ModelFileError as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    if code:
        raise SystemExit(code)
