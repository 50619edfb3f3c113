"""Offline replay: feed a recorded bag into node cores and compare their outputs with the recording.

A node's work is written once as a *core step*: an object with ``inputs``
(topics it consumes), ``outputs`` (topics it produces) and
``__call__(topic, msg, t_ns)`` returning the output messages as
``(topic, msg)`` pairs (or nothing). The live node calls it from its
subscription callbacks and publishes what it returns (:func:`attach_step`);
:func:`replay` calls the very same object with the recorded inputs, in
recorded order, without the simulator, and :func:`compare_streams` checks
the outputs field by field against the recorded outputs.

For the replay to match, a step must be deterministic given its inputs:
no wall clock, no unseeded randomness, output stamps taken from input
messages (``t_ns`` is the receive time, which differs between the node and
the recorder). A recorder in another process keeps each topic's order but
may interleave simultaneous messages of different topics differently from
the node: a step that combines topics pairs them by stamp, or the node
records its own inputs (``attach_step(..., recorder=...)``).
"""
import array
import dataclasses
import math
import os
import re
from typing import NamedTuple

import numpy as np

from eyehand_common.bag import read_bag
from eyehand_common.io import save_json
from eyehand_common.log import DropLog


ARRAY_ELEMENTS_SHOWN = 3  # an image that differs everywhere must not flood the report


class ParameterError(ValueError):
    """A parameter value of the wrong type or failing its check (a node's, or a core step's in a replay)."""


class ReplayError(RuntimeError):
    """A step that cannot be replayed as declared."""


def step_name(step):
    return getattr(step, 'name', '') or type(step).__name__


def run_step(step, topic, msg, t_ns):
    """The ``(topic, msg)`` outputs of one call, checked against ``step.outputs``."""
    result = step(topic, msg, t_ns)
    if result is None:
        return []
    if isinstance(result, tuple) and len(result) == 2 and isinstance(result[0], str):
        result = [result]
    outputs = []
    for item in result:
        try:
            out_topic, out_msg = item
        except (TypeError, ValueError):
            raise ReplayError(f'{step_name(step)} returned {item!r} for {topic}; expected (topic, message) pairs') from None
        if out_topic not in step.outputs:
            raise ReplayError(f'{step_name(step)} produced {out_topic}, not one of its declared outputs '
                              f'{", ".join(step.outputs) or "(none)"}')
        outputs.append((out_topic, out_msg))
    return outputs


def _check_steps(steps):
    steps = list(steps)
    for step in steps:
        for attr in ('inputs', 'outputs'):
            if not isinstance(getattr(step, attr, None), (tuple, list)):
                raise ReplayError(f'{step_name(step)} has no {attr} tuple of topics')
        if not callable(step):
            raise ReplayError(f'{step_name(step)} is not callable as step(topic, msg, t_ns)')
    produced = {}
    for step in steps:
        for topic in step.outputs:
            if topic in produced:
                raise ReplayError(f'{topic} is an output of both {produced[topic]} and {step_name(step)}')
            produced[topic] = step_name(step)
    return steps


class ClockRestart:
    """Stamps on a lower clock than a step's that keep coming: the simulator restarted.

    One old stamp is a stale or bad message; joint states whose lower clock
    advances by ``confirm_s`` are a new simulator. ``confirmed(stamp)`` is
    called with each such stamp, ``reset()`` when a stamp is on time again.
    """

    def __init__(self, confirm_s):
        self.confirm_s = float(confirm_s)
        self.first = self.latest = None

    def confirmed(self, stamp):
        if self.first is None or stamp < self.latest:
            self.first = stamp
        self.latest = stamp
        return self.latest - self.first >= self.confirm_s

    def reset(self):
        self.first = self.latest = None


def step_recorder(bag_path):
    """The recorder for a node's ``bag_path`` parameter: None when empty, else a new
    :class:`eyehand_common.bag.BagRecorder` (ParameterError when the path cannot be a new bag)."""
    if not bag_path:
        return None
    from eyehand_common.bag import BagError, BagRecorder

    try:
        return BagRecorder(bag_path)
    except BagError as exc:
        raise ParameterError(f'bag_path: {exc}') from None


class AttachedStep(dict):
    """What :func:`attach_step` returns: the publishers by topic, and :meth:`feed`."""

    def __init__(self, publishers, feed):
        super().__init__(publishers)
        self._feed = feed

    def feed(self, topic, msg):
        """Hand ``msg`` to the step on one of its ``internal_inputs`` (e.g. a wall-clock expiry from a node
        timer): recorded like an arrived input and its outputs published, so a replay of the node's bag
        sees the same event."""
        self._feed(topic, msg)


def attach_step(node, step, recorder=None):
    """Run ``step`` live on an rclpy node: subscribe its inputs, publish its outputs.

    Topic types and QoS come from :data:`eyehand_common.interfaces.TOPICS`,
    or from ``step.types`` ({topic: generated class}) and ``step.qos`` for
    topics outside the contract (a renamed goal topic). The step sees the
    generated message classes, the same ones :func:`replay` gives it. With a
    ``recorder`` (:class:`eyehand_common.bag.BagRecorder`) the node records
    its own inputs (as the CDR bytes that arrived) and outputs in the order
    the step saw them, the surest bag for a replay. Inputs listed in
    ``step.internal_inputs`` are not subscribed: the node itself hands them
    over with the returned :meth:`AttachedStep.feed`. A message that cannot
    be deserialised, or that makes the step raise, is dropped with a
    rate-limited error (:class:`DropLog`): nothing a peer sends ends the node.
    Returns the publishers ({topic: publisher}, an :class:`AttachedStep`).
    """
    from eyehand_common import messages
    from eyehand_common.interfaces import DEFAULT, TOPICS

    _check_steps([step])
    types = dict(getattr(step, 'types', {}))
    qos = dict(getattr(step, 'qos', {}))
    internal = tuple(getattr(step, 'internal_inputs', ()))
    drop = DropLog(node.get_logger(), step_name(step))

    def contract(topic):
        if topic in TOPICS:
            return types.get(topic, TOPICS[topic].type), qos.get(topic, TOPICS[topic].qos)
        if topic not in types:
            raise ReplayError(f'{step_name(step)}: {topic} is not in the interface contract; give its type in '
                              f'step.types')
        return types[topic], qos.get(topic, DEFAULT)

    publishers = {}
    for topic in step.outputs:
        cls, profile = contract(topic)
        publishers[topic] = node.create_publisher(cls, topic, profile)
        if recorder is not None:
            recorder.add_topic(topic, messages.typename_of(cls), profile)

    def handle(topic, msg, data):
        t_ns = node.get_clock().now().nanoseconds
        if recorder is not None:
            recorder.write(topic, data, t_ns)
        try:
            outputs = run_step(step, topic, msg, t_ns)
        except ReplayError:
            raise
        except Exception as exc:   # a step bug that a message triggers must not end the node
            drop(topic, f'the step raised {type(exc).__name__}: {exc}')
            return
        for out_topic, out_msg in outputs:
            publishers[out_topic].publish(out_msg)
            if recorder is not None:
                recorder.write(out_topic, out_msg, t_ns)

    def on_raw(topic, cls, data):
        try:
            msg = messages.deserialize(data, messages.typename_of(cls))
        except messages.MalformedMessageError as exc:
            drop(topic, f'malformed sample: {exc}')
            return
        handle(topic, msg, data)

    for topic in step.inputs:
        cls, profile = contract(topic)
        if recorder is not None:
            recorder.add_topic(topic, messages.typename_of(cls), profile)
        if topic in internal:
            continue
        if recorder is None:
            node.create_subscription(cls, topic, lambda msg, topic=topic: handle(topic, msg, None), profile)
        else:
            node.create_subscription(cls, topic, lambda data, topic=topic, cls=cls: on_raw(topic, cls, data),
                                     profile, raw=True)

    def feed(topic, msg):
        if topic not in internal:
            raise ReplayError(f'{step_name(step)}: {topic} is not one of its internal_inputs')
        handle(topic, msg, msg)

    return AttachedStep(publishers, feed)


class Mismatch(NamedTuple):
    topic: str
    index: object      # position among the topic's messages; None for a count mismatch
    field: str         # dotted path, e.g. 'foveated_image.data[1234]'; '<count>' for counts
    recorded: object
    replayed: object

    def __str__(self):
        where = self.topic if self.index is None else f'{self.topic}[{self.index}]'
        return f'{where} {self.field}: recorded {self.recorded!r}, replayed {self.replayed!r}'


def _is_message(value):
    if isinstance(value, type):
        return False
    return hasattr(type(value), 'get_fields_and_field_types') or dataclasses.is_dataclass(value)


def _message_fields(msg):
    if hasattr(type(msg), 'get_fields_and_field_types'):
        return list(type(msg).get_fields_and_field_types())
    return [f.name for f in dataclasses.fields(msg) if not f.name.startswith('__')]


def _message_type(msg):
    return getattr(msg, '__msgtype__', None) or f'{type(msg).__module__.split(".")[0]}/msg/{type(msg).__name__}'


def _ignored(path, ignore):
    bare = re.sub(r'\[\d+\]', '', path)
    return any(bare == p or bare.startswith(p + '.') or bare.startswith(p + '[') for p in ignore)


def _close(a, b, rtol, atol):
    if isinstance(a, float) or isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return True
        return math.isclose(a, b, rel_tol=rtol, abs_tol=atol) or a == b
    return a == b


def compare_messages(recorded, replayed, rtol=0.0, atol=0.0, ignore=(), path=''):
    """``[(field, recorded value, replayed value)]`` where two messages differ.

    Numbers compare within ``rtol``/``atol`` (exactly by default; NaN equals
    NaN), everything else exactly; arrays report their first few differing
    elements and how many more differ. ``ignore`` lists dotted field paths (indices left out, e.g.
    ``'header.stamp'``) that are not compared.
    """
    if path and _ignored(path, ignore):
        return []
    here = path or '<message>'
    if _is_message(recorded) or _is_message(replayed):
        if not (_is_message(recorded) and _is_message(replayed)):
            return [(here, type(recorded).__name__, type(replayed).__name__)]
        rec_type, rep_type = _message_type(recorded), _message_type(replayed)
        if rec_type != rep_type:
            return [(here + '.<type>' if path else '<type>', rec_type, rep_type)]
        out = []
        for name in _message_fields(recorded):
            sub = f'{path}.{name}' if path else name
            out.extend(compare_messages(getattr(recorded, name), getattr(replayed, name), rtol, atol, ignore, sub))
        return out
    if isinstance(recorded, (np.ndarray, array.array)) or isinstance(replayed, (np.ndarray, array.array)):
        a, b = np.asarray(recorded), np.asarray(replayed)
        if a.shape != b.shape:
            return [(f'{here}.shape', a.shape, b.shape)]
        if a.dtype.kind in 'fc' or b.dtype.kind in 'fc':
            same = np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True) | (a == b)
        else:
            same = a == b
        differ = np.flatnonzero(~same)
        out = [(f'{here}[{i}]', a.flat[i].item(), b.flat[i].item()) for i in differ[:ARRAY_ELEMENTS_SHOWN]]
        if len(differ) > ARRAY_ELEMENTS_SHOWN:
            out.append((f'{here}[...]', f'{len(differ) - ARRAY_ELEMENTS_SHOWN} more of {a.size} elements differ', ''))
        return out
    if isinstance(recorded, (list, tuple)) and isinstance(replayed, (list, tuple)):
        if len(recorded) != len(replayed):
            return [(f'{here}.<length>', len(recorded), len(replayed))]
        out = []
        for i, (a, b) in enumerate(zip(recorded, replayed)):
            out.extend(compare_messages(a, b, rtol, atol, ignore, f'{path}[{i}]'))
        return out
    if isinstance(recorded, (bytes, bytearray, memoryview)) or isinstance(replayed, (bytes, bytearray, memoryview)):
        return compare_messages(np.frombuffer(bytes(recorded), np.uint8), np.frombuffer(bytes(replayed), np.uint8),
                                rtol, atol, ignore, path)
    try:
        same = _close(recorded, replayed, rtol, atol)
    except TypeError:
        same = False
    return [] if same else [(here, recorded, replayed)]


def compare_streams(recorded, replayed, rtol=0.0, atol=0.0, ignore=()):
    """Mismatches between ``{topic: [msg, ...]}`` streams, message by message in order.

    Every topic of either side is compared; a different number of messages
    gives a ``'<count>'`` mismatch and the common prefix is still compared.
    """
    mismatches = []
    for topic in sorted(set(recorded) | set(replayed)):
        rec, rep = list(recorded.get(topic, ())), list(replayed.get(topic, ()))
        if len(rec) != len(rep):
            mismatches.append(Mismatch(topic, None, '<count>', len(rec), len(rep)))
        for i, (a, b) in enumerate(zip(rec, rep)):
            for field, x, y in compare_messages(a, b, rtol, atol, ignore):
                mismatches.append(Mismatch(topic, i, field, x, y))
    return mismatches


@dataclasses.dataclass
class ReplayReport:
    """What a replay fed, produced and found."""

    inputs: dict       # {topic: number of recorded messages fed}; a step input absent here was never recorded
    replayed: dict     # {topic: [(t_ns of the input that produced it, msg), ...]}
    recorded: dict     # {topic: [(t_ns, msg), ...]} recorded on the steps' output topics
    mismatches: list
    expected_inputs: tuple = ()

    @property
    def missing_inputs(self):
        return tuple(t for t in self.expected_inputs if t not in self.inputs)

    @property
    def ok(self):
        return not self.mismatches

    def summary(self, limit=20):
        lines = []
        for topic in sorted(set(self.replayed) | set(self.recorded)):
            lines.append(f'{topic}: recorded {len(self.recorded.get(topic, ()))}, '
                         f'replayed {len(self.replayed.get(topic, ()))}')
        fed = ', '.join(f'{t} {n}' for t, n in sorted(self.inputs.items())) or 'nothing'
        lines.insert(0, f'fed {fed}')
        if self.missing_inputs:
            lines.insert(1, f'never fed (not in the bag): {", ".join(self.missing_inputs)}')
        if self.ok:
            lines.append('replay matches the recording')
        else:
            lines.append(f'{len(self.mismatches)} mismatches:')
            lines.extend(f'  {m}' for m in self.mismatches[:limit])
            if len(self.mismatches) > limit:
                lines.append(f'  ... {len(self.mismatches) - limit} more')
        return '\n'.join(lines)


def replay(bag, steps, rtol=0.0, atol=0.0, ignore=(), progress=None):
    """Feed a recording into core ``steps`` and compare their outputs with it.

    ``bag`` is a bag path or an iterable of ``(topic, typename, t_ns, msg)``
    (what :func:`eyehand_common.bag.read_bag` yields). Each step receives
    the recorded messages of its ``inputs`` in recorded order; recorded
    messages are fed even on topics that another step also produces, so
    each step is checked on its own. Outputs are compared with the messages
    recorded on the steps' ``outputs``. ``progress`` is an optional callable
    called once per message read on the steps' topics (e.g. a tqdm ``update``).
    """
    steps = _check_steps(steps)
    listeners = {}
    for step in steps:
        for topic in step.inputs:
            listeners.setdefault(topic, []).append(step)
    output_topics = {topic for step in steps for topic in step.outputs}
    wanted = set(listeners) | output_topics
    messages = read_bag(bag, topics=wanted) if isinstance(bag, (str, os.PathLike)) else bag
    fed, replayed, recorded = {}, {topic: [] for topic in output_topics}, {topic: [] for topic in output_topics}
    for topic, _typename, t_ns, msg in messages:
        if topic not in wanted:
            continue
        if progress is not None:
            progress()
        if topic in output_topics:
            recorded[topic].append((t_ns, msg))
        if topic in listeners:
            fed[topic] = fed.get(topic, 0) + 1
        for step in listeners.get(topic, ()):
            for out_topic, out_msg in run_step(step, topic, msg, t_ns):
                replayed[out_topic].append((t_ns, out_msg))
    mismatches = compare_streams({t: [m for _, m in v] for t, v in recorded.items()},
                                 {t: [m for _, m in v] for t, v in replayed.items()}, rtol, atol, ignore)
    # an internal input (a node's wall-clock expiry) is in a bag only when it happened
    expected = [t for t, ss in listeners.items() if not all(t in getattr(s, 'internal_inputs', ()) for s in ss)]
    return ReplayReport(fed, replayed, recorded, mismatches, tuple(sorted(expected)))


STEP_ENTRY_POINTS = 'eyehand.replay_steps'


def load_steps(spec, params=None):
    """Core steps from ``module:factory`` or from a name registered under the
    ``eyehand.replay_steps`` entry-point group; the factory is called with
    ``params`` and returns one step or a list of them."""
    import importlib
    from importlib import metadata

    if ':' in spec:
        module_name, _, attr = spec.partition(':')
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ReplayError(f'--step {spec}: cannot import {module_name} ({exc})') from None
        if not hasattr(module, attr):
            raise ReplayError(f'--step {spec}: {module_name} has no {attr!r}')
        factory = getattr(module, attr)
    else:
        found = [ep for ep in metadata.entry_points(group=STEP_ENTRY_POINTS) if ep.name == spec]
        if not found:
            known = sorted(ep.name for ep in metadata.entry_points(group=STEP_ENTRY_POINTS))
            raise ReplayError(f'--step {spec}: no such replay step; registered: {", ".join(known) or "none"} '
                              f'(or give module:factory)')
        factory = found[0].load()
    try:
        made = factory(**(params or {}))
    except TypeError as exc:
        raise ReplayError(f'--step {spec}: {exc}') from None
    return list(made) if isinstance(made, (list, tuple)) else [made]


def _param(text):
    import json

    name, sep, value = text.partition('=')
    if not sep or not name:
        raise ReplayError(f'--param {text!r}: expected name=value')
    try:
        return name, json.loads(value)
    except ValueError:
        return name, value


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    return repr(value)


def main(argv=None):
    """eyehand_replay: replay a bag into core steps and compare with what was recorded."""
    import argparse
    import sys

    from tqdm import tqdm

    from eyehand_common.bag import BagError, bag_topics

    parser = argparse.ArgumentParser(prog='eyehand_replay', description=main.__doc__)
    parser.add_argument('bag', help='rosbag2 directory (e.g. made by eyehand_record)')
    parser.add_argument('--step', action='append', required=True, metavar='NAME|MODULE:FACTORY',
                        help='core step(s) to replay; repeat for several')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='keyword argument for the step factories (JSON value, else a string)')
    parser.add_argument('--rtol', type=float, default=0.0, help='relative tolerance on numbers (default exact)')
    parser.add_argument('--atol', type=float, default=0.0, help='absolute tolerance on numbers (default exact)')
    parser.add_argument('--ignore', action='append', default=[], metavar='FIELD',
                        help="dotted field path not compared, e.g. header.stamp")
    parser.add_argument('--report', help='write the outcome as JSON to this file')
    parser.add_argument('--show', type=int, default=20, help='mismatches printed (default 20)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    try:
        params = dict(_param(p) for p in args.param)
        steps = [s for spec in args.step for s in load_steps(spec, params)]
        wanted = {t for s in steps for t in tuple(getattr(s, 'inputs', ())) + tuple(getattr(s, 'outputs', ()))}
        total = sum(n for t, (_, n) in bag_topics(args.bag).items() if t in wanted)
        with tqdm(total=total, unit='msg', desc='replay', disable=args.no_progress) as bar:
            report = replay(args.bag, steps, args.rtol, args.atol, tuple(args.ignore), progress=bar.update)
    except (BagError, ReplayError) as exc:
        print(f'eyehand_replay: {exc}', file=sys.stderr)
        return 2
    print(report.summary(limit=args.show))
    if args.report:
        save_json(args.report, {
            'bag': os.path.abspath(args.bag), 'steps': args.step, 'ok': report.ok, 'inputs': report.inputs,
            'recorded': {t: len(v) for t, v in report.recorded.items()},
            'replayed': {t: len(v) for t, v in report.replayed.items()},
            'mismatches': [{k: _jsonable(v) for k, v in m._asdict().items()} for m in report.mismatches]})
    return 0 if report.ok else 1
