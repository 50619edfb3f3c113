"""The interface contract of the eyehand graph: every topic, its message type and its QoS.

Nodes, the bag recorder, the experiment driver and the tests take topic
names, types and QoS from here and nowhere else (as ros2_controllers'
controllers declare their command and state interfaces in one place), so a
publisher and its subscribers cannot disagree. Each topic's name is a
constant of this module (``JOINT_STATES``), and ``TOPICS`` maps it to the
topic's entry:

    from eyehand_common.interfaces import JOINT_STATES, TOPICS
    t = TOPICS[JOINT_STATES]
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
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

QOS_BY_NAME = {'sensor_data': SENSOR_DATA, 'default': DEFAULT, 'latched': LATCHED, 'clock': CLOCK_QOS}

CLOCK = '/clock'
LEFT_IMAGE = '/stereo/left/image_raw'
RIGHT_IMAGE = '/stereo/right/image_raw'
LEFT_CAMERA_INFO = '/stereo/left/camera_info'
RIGHT_CAMERA_INFO = '/stereo/right/camera_info'
JOINT_STATES = '/joint_states'
ARM_TRAJECTORY = '/arm_controller/joint_trajectory'
ARM_STATUS = '/arm_controller/status'
PAN_TILT_COMMANDS = '/pan_tilt_controller/commands'
GRIPPER_COMMANDS = '/gripper_controller/commands'
FOVEATION_GOAL = '/foveation/goal'
FOVEATION_GAZE = '/foveation/gaze'
FOVEATION_RESULT = '/foveation/result'
GRASP_PLAN = '/grasp/plan'
GRASP_RESULT = '/grasp/result'
SCENE_REQUEST = '/sim/scene_request'
SCENE_STATE = '/sim/scene_state'
TRIAL_TABLE = '/eval/trials'
IMAGE = {'left': LEFT_IMAGE, 'right': RIGHT_IMAGE}
CAMERA_INFO = {'left': LEFT_CAMERA_INFO, 'right': RIGHT_CAMERA_INFO}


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
    Topic(CLOCK, Clock, CLOCK_QOS, 'sim_node', 'sim time, every physics step'),
    Topic(LEFT_IMAGE, Image, SENSOR_DATA, 'sim_node', 'left camera, rgb8'),
    Topic(RIGHT_IMAGE, Image, SENSOR_DATA, 'sim_node', 'right camera, rgb8'),
    Topic(LEFT_CAMERA_INFO, CameraInfo, SENSOR_DATA, 'sim_node', 'left camera, nominal calibration'),
    Topic(RIGHT_CAMERA_INFO, CameraInfo, SENSOR_DATA, 'sim_node', 'right camera, nominal calibration'),
    Topic(JOINT_STATES, JointState, DEFAULT, 'sim_node', 'arm, fingers, pan and tilt'),
    Topic(ARM_TRAJECTORY, JointTrajectory, DEFAULT, 'grasp_node',
          'arm trajectory (JointTrajectoryController convention)'),
    Topic(ARM_STATUS, ArmControllerStatus, DEFAULT, 'sim_node', 'accepted, done, rejected or aborted, per trajectory'),
    Topic(PAN_TILT_COMMANDS, Float64MultiArray, DEFAULT, 'foveation_node',
          '[pan, tilt] rad (forward_command_controller convention)'),
    Topic(GRIPPER_COMMANDS, Float64MultiArray, DEFAULT, 'grasp_node', '[opening] m or [finger_left, finger_right] m'),
    Topic(FOVEATION_GOAL, String, DEFAULT, 'eval_combined', 'colour to foveate'),
    Topic(FOVEATION_GAZE, GazeState, DEFAULT, 'foveation_node', 'pan, tilt and software vergence'),
    Topic(FOVEATION_RESULT, FoveationResult, DEFAULT, 'foveation_node', 'one per goal'),
    Topic(GRASP_PLAN, GraspPlan, DEFAULT, 'grasp_node', 'recalled pre-grasp and grasp postures'),
    Topic(GRASP_RESULT, GraspResult, DEFAULT, 'grasp_node', 'one per grasp attempt'),
    Topic(SCENE_REQUEST, SceneRequest, DEFAULT, 'eval_combined', 'new scene (evaluation only)'),
    Topic(SCENE_STATE, SceneState, LATCHED, 'sim_node', 'ground truth of every object (evaluation only)'),
    Topic(TRIAL_TABLE, String, LATCHED, 'eval_combined',
          'the trial table so far, JSON: the summary eval_combined writes, after every trial (for viewers)'),
)

# Named here too, though outside the graph: the nodes' wall-clock bounds, inputs of a node's core step that exist
# only in the node's own bag (never published), and the transport benchmark's own streams (eyehand_bench).
FOVEATION_EXPIRE = '/foveation_node/expire'
GRASP_EXPIRE = '/grasp_node/expire'
BENCH_IMAGE = '/bench/image'
BENCH_ACK = '/bench/ack'
BENCH_DONE = '/bench/done'   # the bench sender's last word: how many images it sent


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
