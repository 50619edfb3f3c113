"""eyehand_viz: the running graph, or a recorded bag, over the Foxglove WebSocket protocol.

    .venv/bin/eyehand_viz                                   # live, ws://127.0.0.1:8765
    .venv/bin/eyehand_viz --ros-args -p port:=8766 -p host:=0.0.0.0
    .venv/bin/eyehand_viz --ros-args -p bag:=runs/<time>/bag    # the same channels from a bag

Open ws://localhost:8765 in Foxglove (or Lichtblick) and import
viz/eyehand_layout.json. What each channel shows is in eyehand_viz.view.
The server is foxglove-sdk's; the messages are made by :class:`View`
from the graph's topics (types and QoS from the interface contract), or
from the bag's messages in their recorded order, paced to their recorded
times (``bag_rate``). A client that subscribes late gets the last scene,
postures, trial table and robot description at once (the WebSocket
protocol has no latching of its own).
"""
import json
import os
import threading

import foxglove
from foxglove import channels as fc
from foxglove.websocket import ServerListener

from eyehand_common.bag import BagError, read_bag
from eyehand_common.interfaces import JOINT_STATES, TOPICS
from eyehand_common.node import EyehandNode, ParameterError, positive, run

from . import view as v

TYPED_CHANNELS = {
    **{v.IMAGE[eye]: fc.RawImageChannel for eye in v.EYES},
    **{v.ANNOTATIONS[eye]: fc.ImageAnnotationsChannel for eye in v.EYES},
    v.SCENE: fc.SceneUpdateChannel, v.GAZE_RAYS: fc.SceneUpdateChannel, v.POSTURES: fc.SceneUpdateChannel,
    v.TF: fc.FrameTransformsChannel,
}
# what a late subscriber gets at once: the state, not a stream
LATCHED = (v.SCENE, v.POSTURES, v.TRIALS, v.ROBOT_DESCRIPTION, v.TF, v.GAZE_RAYS)


class _Subscriptions(ServerListener):
    """foxglove-sdk's server listener: which channels clients subscribed to since the last look
    (called on the server's thread)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.topics = set()

    def on_subscribe(self, client, channel):
        with self.lock:
            self.topics.add(channel.topic)

    def take(self):
        with self.lock:
            topics, self.topics = self.topics, set()
        return topics


def _bag_check(path):
    if path and not os.path.exists(path):
        return f'no bag at {path}'
    return None


class VizNode(EyehandNode):
    def __init__(self):
        super().__init__('eyehand_viz')
        host = self.declare('host', '127.0.0.1', 'Address the Foxglove WebSocket server listens on '
                            '(0.0.0.0: every interface)')
        port = self.declare('port', 8765, 'Port of the Foxglove WebSocket server (0: any free port, logged)',
                            range=(0, 65535))
        self.bag = self.declare('bag', '', 'A recorded bag (rosbag2 folder) to serve instead of the live graph; '
                                'empty: subscribe to the graph', check=_bag_check)
        self.declare('bag_rate', 1.0, 'Replay speed of a bag (1: as recorded)', check=positive, read_only=False)
        self.bag_loop = self.declare('bag_loop', False, 'Start a bag again from the beginning at its end')
        centre_region = self.declare('centre_region', 0.0025, 'Centre region drawn (fraction of the input image '
                                     'area) until a foveation result names the one in use', range=(1e-6, 1.0))
        gaze_ray_m = self.declare('gaze_ray_m', 1.5, 'Length of a gaze ray that does not reach the table (m)',
                                  check=positive)
        history = self.declare('saccade_history', 20, 'Saccades of the current goal drawn on the images',
                               range=(1, 1000))
        transform_rate_hz = self.declare('transform_rate_hz', 30.0, 'Largest rate of link transforms and gaze rays '
                                         f'(sim time, Hz; 0: one per {JOINT_STATES})', range=(0.0, 1000.0))
        self.view = v.View(centre_region=centre_region, gaze_ray_m=gaze_ray_m, history=history,
                           transform_rate_hz=transform_rate_hz)
        self.fox_context = foxglove.Context()
        self.channels = {name: kind(name, context=self.fox_context) for name, kind in TYPED_CHANNELS.items()}
        for name, schema in v.JSON_CHANNELS.items():
            self.channels[name] = foxglove.Channel(
                name, message_encoding='json', context=self.fox_context,
                schema=foxglove.Schema(name=v.JSON_SCHEMA_NAMES[name], encoding='jsonschema',
                                       data=json.dumps(schema).encode()))
        self.latest = {}
        self.subscribed = _Subscriptions()
        try:
            self.server = foxglove.start_server(name='eyehand', host=host, port=port, context=self.fox_context,
                                                server_listener=self.subscribed)
        except Exception as exc:   # the SDK raises its own error types; a taken port is the usual cause
            self.destroy_node()
            raise ParameterError(f'eyehand_viz: cannot serve on {host}:{port}: {exc}') from None
        self.serve(self.view.initial())
        self.create_timer(0.1, self.on_resend)
        if self.bag:
            self.bag_messages, self.bag_next, self.bag_start, self.bag_done = None, None, None, False
            self.create_timer(0.01, self.on_bag_timer)
            source = f'bag {self.bag}'
        else:
            for name in self.view.HANDLERS:
                t = TOPICS[name]
                self.create_subscription(t.type, name, lambda msg, name=name: self.serve(self.view.handle(name, msg)),
                                         t.qos)
            source = 'the live graph'
        self.get_logger().info(f'serving {source} on ws://{host}:{self.server.port} '
                               '(open it in Foxglove with viz/eyehand_layout.json)')

    def serve(self, items):
        for name, msg in items:
            self.channels[name].log(msg)
            if name in LATCHED:
                self.latest[name] = msg

    def on_resend(self):
        """Clients that just subscribed get the current state of the latched channels."""
        for name in self.subscribed.take():
            if name in self.latest:
                self.channels[name].log(self.latest[name])

    def on_bag_timer(self):
        """Serve the bag's messages that are due: recorded time since the first one / bag_rate."""
        if self.bag_done:
            return
        now = self.get_clock().now().nanoseconds
        while True:
            if self.bag_next is None:
                if self.bag_messages is None:
                    self.bag_messages, self.bag_start = read_bag(self.bag, topics=list(self.view.HANDLERS)), None
                try:
                    self.bag_next = next(self.bag_messages)
                except StopIteration:
                    self.get_logger().info(f'{self.bag}: end of the bag' + (', from the start again'
                                                                            if self.bag_loop else ''))
                    self.bag_messages = None
                    self.bag_done = not self.bag_loop
                    return
                except BagError as exc:
                    self.get_logger().error(f'{self.bag}: {exc}')
                    self.bag_done = True
                    return
            topic, _, t_ns, msg = self.bag_next
            if self.bag_start is None:
                self.bag_start = (t_ns, now)
            t0, wall0 = self.bag_start
            if (t_ns - t0) / self.param('bag_rate') > now - wall0:
                return
            self.serve(self.view.handle(topic, msg))
            self.bag_next = None

    def destroy_node(self):
        server = getattr(self, 'server', None)
        if server is not None:
            server.stop()
            self.server = None
        return super().destroy_node()


def main(args=None):
    run(VizNode, args)
