"""The interface contract of the eyehand graph: every topic, its message type and its QoS.

Nodes, the bag recorder, the experiment driver and the tests take topic
names, types and QoS from here and nowhere else (as ros2_controllers'
controllers declare their command and state interfaces in one place), so a
publisher and its subscribers cannot disagree.

    from eyehand_common.interfaces import TOPICS
    t = TOPICS['/joint_states']
    node.create_publisher(t.type, t.name, t.qos)
"""
import dataclasses

from builtin_interfaces.msg import Time
from eyehand_msgs.msg import (
    ArmControllerStatus, FoveationResult, GazeState, GraspPlan, GraspResult, SceneRequest, SceneState,
)
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from .messages import typename_of

# best effort, keep last 5: camera streams, where a late frame is worth less than the next one
SENSOR_DATA = qos_profile_sensor_data
# ROS 2's default profile: reliable, volatile, keep last 10
DEFAULT = QoSProfile(depth=10)
# reliable, transient local, keep last 1: a late joiner gets the last value (a "latched" topic)
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# what rclpy's and rclcpp's TimeSource subscribe /clock with
CLOCK = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

QOS_BY_NAME = {'sensor_data': SENSOR_DATA, 'default': DEFAULT, 'latched': LATCHED, 'clock': CLOCK}


@dataclasses.dataclass(frozen=True)
class Topic:
    name: str
    type: type           # the rosidl-generated message class
    qos: QoSProfile
    publisher: str       # the node that publishes it
    description: str

    @property
    def typename(self):
        return typename_of(self.type)


def _topics(*topics):
    return {t.name: t for t in topics}


TOPICS = _topics(
    Topic('/clock', Clock, CLOCK, 'sim_node', 'sim time, every physics step'),
    Topic('/stereo/left/image_raw', Image, SENSOR_DATA, 'sim_node', 'left camera, rgb8'),
    Topic('/stereo/right/image_raw', Image, SENSOR_DATA, 'sim_node', 'right camera, rgb8'),
    Topic('/stereo/left/camera_info', CameraInfo, SENSOR_DATA, 'sim_node', 'left camera, nominal calibration'),
    Topic('/stereo/right/camera_info', CameraInfo, SENSOR_DATA, 'sim_node', 'right camera, nominal calibration'),
    Topic('/joint_states', JointState, DEFAULT, 'sim_node', 'arm, fingers, pan and tilt'),
    Topic('/arm_controller/joint_trajectory', JointTrajectory, DEFAULT, 'grasp_node',
          'arm trajectory (JointTrajectoryController convention)'),
    Topic('/arm_controller/status', ArmControllerStatus, DEFAULT, 'sim_node',
          'accepted, done, rejected or aborted, per trajectory'),
    Topic('/pan_tilt_controller/commands', Float64MultiArray, DEFAULT, 'foveation_node',
          '[pan, tilt] rad (forward_command_controller convention)'),
    Topic('/gripper_controller/commands', Float64MultiArray, DEFAULT, 'grasp_node',
          '[opening] m or [finger_left, finger_right] m'),
    Topic('/foveation/goal', String, DEFAULT, 'eval_combined', 'colour to foveate'),
    Topic('/foveation/gaze', GazeState, DEFAULT, 'foveation_node', 'pan, tilt and software vergence'),
    Topic('/foveation/result', FoveationResult, DEFAULT, 'foveation_node', 'one per goal'),
    Topic('/grasp/plan', GraspPlan, DEFAULT, 'grasp_node', 'recalled pre-grasp and grasp postures'),
    Topic('/grasp/result', GraspResult, DEFAULT, 'grasp_node', 'one per grasp attempt'),
    Topic('/sim/scene_request', SceneRequest, DEFAULT, 'eval_combined', 'new scene (evaluation only)'),
    Topic('/sim/scene_state', SceneState, LATCHED, 'sim_node', 'ground truth of every object (evaluation only)'),
    Topic('/eval/trials', String, LATCHED, 'eval_combined',
          'the trial table so far, JSON: the summary eval_combined writes, after every trial (for viewers)'),
)


def topic(name):
    """The contract entry of ``name``; KeyError naming the known topics otherwise."""
    try:
        return TOPICS[name]
    except KeyError:
        raise KeyError(f'{name} is not a topic of the eyehand graph; known: {", ".join(TOPICS)}') from None


def stamp_seconds(stamp):
    """builtin_interfaces/Time -> float seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def time_msg(t):
    """float seconds (or int nanoseconds) -> builtin_interfaces/Time."""
    ns = t if isinstance(t, int) else int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
