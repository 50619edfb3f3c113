"""The fault catalogue's client: a separate process that sends bad input to the graph over the middleware.

Run by tests/test_fault_catalogue.py (``python tests/fault_client.py``). It reads one command a line on
stdin, ``CASE <name> <subscribers>``, waits until the case's publisher has matched ``subscribers``
readers, publishes the case's messages (a flood paced over about a second), waits until every reliable
reader acknowledged them and answers ``DONE <name> <messages sent> <seconds>`` (or ``FAIL <name> <why>``)
on stdout. ``QUIT`` ends it. Topic names, types and QoS come from the interface contract.

CASES is the catalogue: {name: Case}; the test imports it for the expectations.
"""
import collections
import math
import sys
import time

import numpy as np

MB = 1 << 20
FLOOD = 1000
BEST_EFFORT_COPIES = 10  # of a single bad message on a best-effort topic (the stereo images), 0.2 s apart
FAULT_FRAME = 'fault_client'   # frame_id of every header sent here: the test's /joint_states monitor skips them

# expect: 'error' = at least one ERROR line in each of ``nodes``' logs; 'warn' = an ERROR or WARN line
# (a clamped command is executed, with a warning); None = no log line required (a legitimate but
# unusual message), only the other checks
Case = collections.namedtuple('Case', 'topic nodes build count expect during_goal', defaults=(1, 'error', False))

SIM = ('sim_node',)
FOV = ('foveation_node',)
GRASP = ('grasp_node',)
BOTH = ('foveation_node', 'grasp_node')


def _arm_names():
    from eyehand_description import config
    return list(config.ARM_JOINTS)


def _home():
    from eyehand_description import config
    return [float(v) for v in config.ARM_HOME]


def _trajectory(names, points):
    from builtin_interfaces.msg import Duration
    from std_msgs.msg import Header
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    out = []
    for positions, t in points:
        sec = int(math.floor(t))
        out.append(JointTrajectoryPoint(positions=[float(v) for v in positions],
                                        time_from_start=Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)))))
    return JointTrajectory(header=Header(frame_id=FAULT_FRAME), joint_names=list(names), points=out)


def _traj(kind):
    names, home = _arm_names(), _home()
    if kind == 'empty':
        return _trajectory([], [])
    if kind == 'no_points':
        return _trajectory(names, [])
    if kind == 'unknown_names':
        return _trajectory([f'no_such_joint_{i}' for i in range(6)], [(home, 1.0)])
    if kind == 'repeated_names':
        return _trajectory(names[:5] + names[:1], [(home, 1.0)])
    if kind == 'length_mismatch':
        return _trajectory(names, [(home[:3], 1.0)])
    if kind == 'nan':
        return _trajectory(names, [([math.nan] * 6, 1.0)])
    if kind == 'inf':
        return _trajectory(names, [([math.inf, -math.inf] + home[2:], 1.0)])
    if kind == 'huge':
        return _trajectory(names, [([1e308] * 6, 1.0)])
    if kind == 'time_backwards':
        return _trajectory(names, [(home, 2.0), (home, 1.0)])
    if kind == 'long_name':
        return _trajectory(names[:5] + ['j' * MB], [(home, 1.0)])
    if kind == 'points_100k':
        # valid: every point the home posture the arm rests in after a scene reset, 1 ms apart
        from builtin_interfaces.msg import Duration
        from std_msgs.msg import Header
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        pts = [JointTrajectoryPoint(positions=home, time_from_start=Duration(sec=(i + 1) // 1000,
                                                                              nanosec=((i + 1) % 1000) * 1_000_000))
               for i in range(100_000)]
        return JointTrajectory(header=Header(frame_id=FAULT_FRAME), joint_names=names, points=pts)
    raise KeyError(kind)


def _f64(values):
    from std_msgs.msg import Float64MultiArray
    return Float64MultiArray(data=[float(v) for v in values])


def _scene(**fields):
    from eyehand_msgs.msg import SceneRequest
    return SceneRequest(**fields)


def _image(encoding='rgb8', width=None, height=None, step=None, data_len=None, frame_id=FAULT_FRAME):
    from eyehand_description import config
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header
    w = config.IMAGE_SIZE[0] if width is None else width
    h = config.IMAGE_SIZE[1] if height is None else height
    channels = {'rgb8': 3, 'bgr8': 3, '16UC1': 2, 'mono8': 1}.get(encoding, 3)
    step = w * channels if step is None else step
    n = step * h if data_len is None else data_len
    data = np.full(n, 200, dtype=np.uint8)
    return Image(header=Header(frame_id=frame_id), height=h, width=w, encoding=encoding, is_bigendian=0,
                 step=step, data=data.tobytes())


def _images(kind):
    from eyehand_description import config
    w, h = config.IMAGE_SIZE
    return {'16UC1': lambda: _image('16UC1'),
            'bgr8': lambda: _image('bgr8'),
            'short_data': lambda: _image(data_len=w * 3 * h // 2),
            'bad_step': lambda: _image(step=w * 3 - 7),
            'zero_size': lambda: _image(width=0, height=0, data_len=0),
            'huge_dims': lambda: _image(width=2**32 - 1, height=2**32 - 1, step=2**32 - 1, data_len=64),
            'long_encoding': lambda: _image(encoding='x' * MB, data_len=16),
            'flood': lambda: _image('16UC1', width=8, height=8)}[kind]()


def _joint_state(names, positions, velocity=None):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    return JointState(header=Header(frame_id=FAULT_FRAME), name=list(names), position=[float(v) for v in positions],
                      velocity=[] if velocity is None else [float(v) for v in velocity])


def _js(kind):
    from eyehand_description import config
    names = list(config.JOINT_NAMES)
    good = [0.0] * len(names)
    pan = names.index(config.PAN_JOINT)
    if kind == 'length_mismatch':
        return _joint_state(names, [0.0, 0.0])
    if kind == 'nan':
        return _joint_state(names, [math.nan] * len(names))
    if kind == 'inf':
        return _joint_state(names, good[:pan] + [math.inf, -math.inf])
    if kind == 'huge':
        return _joint_state(names, [1e308] * len(names))
    if kind == 'repeated_names':
        return _joint_state(names + [config.PAN_JOINT], good + [0.5])
    if kind == 'long_name':
        return _joint_state(names[:-1] + ['t' * MB], good)
    if kind == 'velocity_mismatch':
        return _joint_state(names, good, velocity=[0.0] * 3)
    if kind == 'empty':
        return _joint_state([], [])
    raise KeyError(kind)


def _goal(text):
    from std_msgs.msg import String
    return String(data=text)


def _fov_result(pan=0.0, tilt=0.0, image=None, colour='red', target=(160.0, 120.0)):
    from eyehand_msgs.msg import FoveationResult
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header
    return FoveationResult(header=Header(frame_id=FAULT_FRAME), success=True, saccade_count=1, goal_colour=colour,
                           centre_region=0.0025, target_left=list(target), target_right=list(target), pan=pan,
                           tilt=tilt, vergence=0.0, foveated_image=image if image is not None else Image(encoding='rgb8'))


def _status(status, reason=''):
    from builtin_interfaces.msg import Time
    from eyehand_msgs.msg import ArmControllerStatus
    from std_msgs.msg import Header
    return ArmControllerStatus(header=Header(frame_id=FAULT_FRAME), trajectory_stamp=Time(sec=12345, nanosec=678),
                               status=status, reason=reason)


TRAJ, PT, GRIP, SCENE = ('/arm_controller/joint_trajectory', '/pan_tilt_controller/commands',
                         '/gripper_controller/commands', '/sim/scene_request')
LEFT, RIGHT, JS, GOAL = '/stereo/left/image_raw', '/stereo/right/image_raw', '/joint_states', '/foveation/goal'
FOVRES, STATUS = '/foveation/result', '/arm_controller/status'

# the control: nothing sent; shows what the graph and the monitor do on this machine without a fault
CASES = {'baseline_nothing_sent': Case(PT, (), None, 0, None)}
for _k in ('empty', 'no_points', 'unknown_names', 'repeated_names', 'length_mismatch', 'nan', 'inf', 'huge',
           'time_backwards', 'long_name'):
    CASES[f'trajectory_{_k}'] = Case(TRAJ, SIM, (lambda k: lambda: _traj(k))(_k))
CASES['trajectory_100k_points'] = Case(TRAJ, SIM, lambda: _traj('points_100k'), expect=None)
CASES['trajectory_flood'] = Case(TRAJ, SIM, lambda: _traj('unknown_names'), FLOOD)
CASES.update({
    'pan_tilt_one_value': Case(PT, SIM, lambda: _f64([0.1])),
    'pan_tilt_empty': Case(PT, SIM, lambda: _f64([])),
    'pan_tilt_three_values': Case(PT, SIM, lambda: _f64([0.1, 0.1, 0.1])),
    'pan_tilt_nan': Case(PT, SIM, lambda: _f64([math.nan, 0.0])),
    'pan_tilt_inf': Case(PT, SIM, lambda: _f64([0.0, -math.inf])),
    'pan_tilt_huge': Case(PT, SIM, lambda: _f64([1e308, -1e308]), expect='warn'),
    'pan_tilt_100k_values': Case(PT, SIM, lambda: _f64(np.zeros(100_000))),
    'pan_tilt_flood': Case(PT, SIM, lambda: _f64([math.nan, math.nan]), FLOOD),
    'gripper_three_values': Case(GRIP, SIM, lambda: _f64([0.01, 0.01, 0.01])),
    'gripper_empty': Case(GRIP, SIM, lambda: _f64([])),
    'gripper_nan': Case(GRIP, SIM, lambda: _f64([math.nan])),
    'gripper_huge': Case(GRIP, SIM, lambda: _f64([1e308]), expect='warn'),
    'gripper_flood': Case(GRIP, SIM, lambda: _f64([math.nan, 0.0]), FLOOD),
    'scene_brick_nan': Case(SCENE, SIM, lambda: _scene(seed=1, place_brick=True, brick_x=math.nan, brick_y=0.0)),
    'scene_brick_huge': Case(SCENE, SIM, lambda: _scene(seed=1, place_brick=True, brick_x=1e308, brick_y=-1e308)),
    'scene_brick_off_table': Case(SCENE, SIM, lambda: _scene(seed=1, place_brick=True, brick_x=5.0, brick_y=5.0)),
    'scene_num_objects_huge': Case(SCENE, SIM, lambda: _scene(seed=1, num_objects=2**32 - 1)),
    'scene_flood': Case(SCENE, SIM, lambda: _scene(seed=1, place_brick=True, brick_x=math.inf), FLOOD),
})
for _topic, _eye in ((LEFT, 'left'), (RIGHT, 'right')):
    _nodes = BOTH if _topic == LEFT else FOV
    for _k in ('16UC1', 'bgr8', 'short_data', 'bad_step', 'zero_size', 'huge_dims', 'long_encoding'):
        CASES[f'{_eye}_image_{_k}'] = Case(_topic, _nodes, (lambda k: lambda: _images(k))(_k),
                                           expect='warn' if _k == 'bgr8' else 'error')
    CASES[f'{_eye}_image_flood'] = Case(_topic, _nodes, lambda: _images('flood'), FLOOD)
# bad left frames at 30 Hz while a goal runs: the goal must still succeed on the good frames
CASES['left_image_short_data_during_goal'] = Case(LEFT, FOV, lambda: _images('short_data'), 90, during_goal=True)
for _k in ('length_mismatch', 'nan', 'inf', 'huge', 'repeated_names', 'long_name', 'velocity_mismatch'):
    CASES[f'joint_states_{_k}'] = Case(JS, BOTH, (lambda k: lambda: _js(k))(_k),
                                       expect='warn' if _k in ('huge', 'velocity_mismatch') else 'error')
CASES['joint_states_empty'] = Case(JS, BOTH, lambda: _js('empty'), expect=None)
CASES['joint_states_flood'] = Case(JS, BOTH, lambda: _js('length_mismatch'), FLOOD)
CASES.update({
    'goal_empty': Case(GOAL, FOV, lambda: _goal('')),
    'goal_unknown_colour': Case(GOAL, FOV, lambda: _goal('no-such-colour')),
    'goal_1mb': Case(GOAL, FOV, lambda: _goal('r' * MB)),
    'goal_flood': Case(GOAL, FOV, lambda: _goal('no-such-colour'), FLOOD),
    'foveation_result_nan_gaze': Case(FOVRES, GRASP, lambda: _fov_result(pan=math.nan, tilt=math.nan)),
    'foveation_result_huge_gaze': Case(FOVRES, GRASP, lambda: _fov_result(pan=1e308, tilt=-1e308)),
    'foveation_result_nan_target': Case(FOVRES, GRASP, lambda: _fov_result(target=(math.nan, math.inf))),
    'foveation_result_bad_image': Case(FOVRES, GRASP, lambda: _fov_result(image=_images('short_data'))),
    'foveation_result_16UC1_image': Case(FOVRES, GRASP, lambda: _fov_result(image=_images('16UC1'))),
    'foveation_result_1mb_colour': Case(FOVRES, GRASP, lambda: _fov_result(colour='r' * MB), expect=None),
    'foveation_result_flood': Case(FOVRES, GRASP, lambda: _fov_result(pan=math.nan), FLOOD),
    'arm_status_99': Case(STATUS, GRASP, lambda: _status(99)),
    'arm_status_1mb_reason': Case(STATUS, GRASP, lambda: _status(3, 'x' * MB), expect=None),
    'arm_status_flood': Case(STATUS, GRASP, lambda: _status(99), FLOOD),
})


def main():
    import rclpy
    import rclpy.duration
    from rclpy.node import Node
    from rclpy.qos import ReliabilityPolicy

    from eyehand_common.interfaces import TOPICS

    rclpy.init()
    node = Node('fault_client')
    pubs = {}
    print('READY', flush=True)
    try:
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            if words[0] == 'QUIT':
                break
            name, want = words[1], int(words[2])
            case = CASES[name]
            t = TOPICS[case.topic]
            if case.topic not in pubs:
                pubs[case.topic] = node.create_publisher(t.type, t.name, t.qos)
            pub = pubs[case.topic]
            end = time.monotonic() + 15.0
            while pub.get_subscription_count() < want and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            if pub.get_subscription_count() < want:
                print(f'FAIL {name} only {pub.get_subscription_count()} of {want} readers matched', flush=True)
                continue
            msg = case.build() if case.count else None
            start = time.monotonic()
            # a flood: FLOOD messages in about a second; during a goal: 30 Hz. A best-effort sample may be
            # lost (a 1 MB one in fragments often is), so a single one is sent BEST_EFFORT_COPIES times
            count, interval = case.count, 1.0 / 30 if case.during_goal else (1.0 / case.count if case.count > 1 else 0.0)
            if count == 1 and t.qos.reliability == ReliabilityPolicy.BEST_EFFORT:
                # 5 copies 0.1 s apart all failed to reach foveation_node once (1 MB encoding, a full run)
                count, interval = BEST_EFFORT_COPIES, 0.2
            for i in range(count):
                pub.publish(msg)
                pause = start + (i + 1) * interval - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
            sent_s = time.monotonic() - start
            acked = pub.wait_for_all_acked(rclpy.duration.Duration(seconds=20.0))
            print(f'DONE {name} {count} {sent_s:.3f} {"acked" if acked else "not-acked"}', flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
