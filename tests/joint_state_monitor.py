"""The fault catalogue's /joint_states monitor: a process of its own that prints, one per line, when sim_node
published each /joint_states message: the sample's DDS source timestamp (the publisher's system clock),
moved onto time.monotonic() (the same clock in every process of the machine), then the message's stamp
(sim time) and its publication sequence number. Receive times showed when
a subscriber was scheduled, not when the sim published: in the test's own process they were those of a
thread waiting for the GIL while the test's driver spun (gaps of 350 ms with nothing sent at all), and a
flood of /joint_states aimed at the other subscribers delayed this one's callbacks too.

    python tests/joint_state_monitor.py      (prints READY once subscribed; ends at EOF on stdin)
"""
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.signals import SignalHandlerOptions

from eyehand_common.interfaces import TOPICS
from fault_client import FAULT_FRAME


def main():
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('fault_catalogue_monitor')
    t = TOPICS['/joint_states']
    out = sys.stdout

    def on_joint_states(msg, info):
        if msg.header.frame_id != FAULT_FRAME:
            t = info['source_timestamp'] * 1e-9 - (time.time() - time.monotonic())
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            out.write(f'{t:.6f} {stamp:.6f} {info.get("publication_sequence_number", -1)}\n')
            out.flush()

    # a deep history: a flood of /joint_states from the fault client pushed sim_node's samples out of a
    # depth-10 one (the topic has one instance) before this process took them, which looked like gaps
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=t.qos.reliability,
                     durability=t.qos.durability)
    node.create_subscription(t.type, t.name, on_joint_states, qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=lambda: (sys.stdin.read(), rclpy.try_shutdown()), daemon=True).start()
    out.write('READY\n')
    out.flush()
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
