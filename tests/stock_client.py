"""A stock rclpy client of the eyehand simulator: only rclpy and standard ROS message packages, no project code.

Run it in a venv holding only ros-jazzy-rclpy, ros-jazzy-common-interfaces and ros-jazzy-rmw-fastrtps-cpp,
on the ROS_DOMAIN_ID of a running sim_node. It checks, in order, that it

1. sees ``sim_node`` in ``get_node_names()``;
2. gets an answer from ``/sim_node/list_parameters``;
3. receives ``/joint_states`` and ``/stereo/left/image_raw``;
4. moves ``arm_joint_1`` by ``--delta-rad`` (0.2) with a ``JointTrajectory`` on
   ``/arm_controller/joint_trajectory`` (all arm joints named, the others held where they are).

It prints one JSON line of its findings and exits 0 when every item was met, 1 otherwise.
"""
import argparse
import json
import sys
import time

import rclpy
from builtin_interfaces.msg import Duration
from rcl_interfaces.srv import ListParameters
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

SIM = 'sim_node'
JOINT = 'arm_joint_1'


def spin_until(node, condition, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        rclpy.spin_once(node, timeout_sec=0.02)
    return bool(condition())


class StockClient:
    def __init__(self, node, timeout_s, delta_rad, tolerance_rad):
        self.node, self.timeout_s = node, timeout_s
        self.delta_rad, self.tolerance_rad = delta_rad, tolerance_rad
        self.joint_states, self.images = [], []
        self.findings = {'rmw': rclpy.get_rmw_implementation_identifier(), 'rclpy_file': rclpy.__file__}

    def see_sim_node(self):
        ok = spin_until(self.node, lambda: SIM in self.node.get_node_names(), self.timeout_s)
        self.findings['node_names'] = sorted(self.node.get_node_names())
        self.findings['sees_sim_node'] = ok
        return ok

    def list_parameters(self):
        client = self.node.create_client(ListParameters, f'/{SIM}/list_parameters')
        names = None
        if client.wait_for_service(timeout_sec=self.timeout_s):
            future = client.call_async(ListParameters.Request())
            rclpy.spin_until_future_complete(self.node, future, timeout_sec=self.timeout_s)
            if future.done() and future.result() is not None:
                names = sorted(future.result().result.names)
        self.findings['parameters'] = names
        self.findings['list_parameters_answered'] = names is not None
        return names is not None

    def receive(self):
        # best effort subscriptions match both reliable and best-effort publishers
        self.node.create_subscription(JointState, '/joint_states', self.joint_states.append, qos_profile_sensor_data)
        self.node.create_subscription(Image, '/stereo/left/image_raw', self.images.append, qos_profile_sensor_data)
        got_js = spin_until(self.node, lambda: self.joint_states and JOINT in self.joint_states[-1].name,
                            self.timeout_s)
        got_img = spin_until(self.node, lambda: len(self.images) > 0, self.timeout_s)
        self.findings['joint_states_received'] = len(self.joint_states)
        self.findings['joint_names'] = list(self.joint_states[-1].name) if self.joint_states else None
        self.findings['images_received'] = len(self.images)
        if self.images:
            im = self.images[-1]
            self.findings['image'] = {'width': im.width, 'height': im.height, 'encoding': im.encoding,
                                      'step': im.step, 'bytes': len(im.data)}
            got_img = got_img and im.width > 0 and im.height > 0 and len(im.data) == im.step * im.height
        self.findings['receives_joint_states'] = bool(got_js)
        self.findings['receives_left_image'] = bool(got_img)
        return got_js and got_img

    def position(self, name):
        msg = self.joint_states[-1]
        return float(msg.position[list(msg.name).index(name)])

    def move_arm(self):
        self.findings['arm_moved'] = False
        if not self.joint_states or JOINT not in self.joint_states[-1].name:
            return False
        arm = [n for n in self.joint_states[-1].name if n.startswith('arm_joint_')]
        start = {n: self.position(n) for n in arm}
        target = start[JOINT] + self.delta_rad
        pub = self.node.create_publisher(JointTrajectory, '/arm_controller/joint_trajectory', QoSProfile(depth=10))
        matched = spin_until(self.node, lambda: pub.get_subscription_count() > 0, self.timeout_s)
        self.findings['trajectory_subscribers'] = pub.get_subscription_count()
        if not matched:
            return False
        point = JointTrajectoryPoint(positions=[target if n == JOINT else start[n] for n in arm],
                                     time_from_start=Duration(sec=1))
        pub.publish(JointTrajectory(joint_names=arm, points=[point]))
        n0 = len(self.joint_states)

        def settled_at_target():
            # near the target, and still over the last 10 joint states received after the command
            recent = self.joint_states[max(n0, len(self.joint_states) - 10):]
            if len(recent) < 10:
                return False
            q = [float(m.position[list(m.name).index(JOINT)]) for m in recent]
            return max(q) - min(q) < 1e-3 and abs(q[-1] - target) <= self.tolerance_rad
        reached = spin_until(self.node, settled_at_target, self.timeout_s)
        final = self.position(JOINT)
        self.findings.update(arm_joint_1_start=start[JOINT], arm_joint_1_final=final,
                             arm_joint_1_moved_rad=final - start[JOINT], arm_moved=bool(reached))
        return reached


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--timeout-s', type=float, default=30.0, help='per item')
    parser.add_argument('--delta-rad', type=float, default=0.2)
    parser.add_argument('--tolerance-rad', type=float, default=0.01)
    args = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node('stock_client')
    client = StockClient(node, args.timeout_s, args.delta_rad, args.tolerance_rad)
    ok = False
    try:
        # every item is tried even when an earlier one failed, so the findings say all that works
        results = [client.see_sim_node(), client.list_parameters(), client.receive(), client.move_arm()]
        ok = all(results)
    finally:
        client.findings['node_names_at_end'] = sorted(node.get_node_names())
        client.findings['project_modules'] = sorted(m for m in sys.modules if m.startswith('eyehand'))
        print(json.dumps(client.findings), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
