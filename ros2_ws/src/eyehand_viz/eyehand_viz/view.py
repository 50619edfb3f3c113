"""What the viewer shows, made from the graph's messages: ROS messages in, Foxglove messages out.

``View.handle(topic, msg)`` takes one message of the graph (a generated
message class, live or from a bag) and returns ``[(channel, foxglove
message or JSON dict)]`` to serve. No rclpy here: the node and the bag
replay feed the same object.

Channels (the layout file viz/eyehand_layout.json names them):

- ``/stereo/left/image_raw``, ``/stereo/right/image_raw``: foxglove.RawImage, the camera
  images as they are (the same names as the ROS topics, so the layout's
  image panels also show a bag opened directly);
- ``/viz/left/annotations``, ``/viz/right/annotations``: foxglove.ImageAnnotations with the
  input region that software vergence chose (grey), the centre region (yellow), the
  selected target of the last foveation result (green: foveated, red: failed) and
  the saccade history of the current goal (the input-region centre of the gaze before
  the first saccade and of each commanded gaze, numbered, as a cyan path; a goal's
  first /pan_tilt_controller/commands after a foveation result starts a new one);
- ``/viz/scene``: foxglove.SceneUpdate: table, brick and objects from /sim/scene_state, the
  arm, gripper and head drawn per link from the URDF (frame-locked to the link frames);
- ``/viz/tf``: foxglove.FrameTransforms: world -> every link, from /joint_states and the URDF;
- ``/viz/gaze``: foxglove.SceneUpdate: each camera's gaze ray (through its input-region
  centre, to the table plane at brick height);
- ``/viz/postures``: foxglove.SceneUpdate: the recalled pre-grasp (blue) and grasp (green)
  postures of /grasp/plan as translucent ghost arms;
- ``/viz/trials``: JSON ``{"summary": str, "trials": [row, ...]}`` from /eval/trials;
- ``/robot_description``: JSON ``{"data": URDF}`` (std_msgs/msg/String's shape), the whole
  robot under ``world``, for a 3D panel's URDF layer.

Gaze rays and the saccade path use the nominal geometry (the URDF and the
camera_info calibration), not the simulator's hidden true cameras: they
show where the graph believes it looks.
"""
import json
import math

import numpy as np
from foxglove.messages import (
    CircleAnnotation, Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, ImageAnnotations,
    LinePrimitive, LinePrimitiveLineType, Point2, Point3, PointsAnnotation, PointsAnnotationType, Pose, Quaternion,
    RawImage, SceneEntity, SceneEntityDeletion, SceneEntityDeletionType, SceneUpdate, SpherePrimitive,
    TextAnnotation, TextPrimitive, Timestamp, Vector3,
)

from eyehand_common.interfaces import (
    CAMERA_INFO, FOVEATION_GAZE, FOVEATION_RESULT, GRASP_PLAN, GRASP_RESULT, IMAGE, JOINT_STATES, PAN_TILT_COMMANDS,
    SCENE_STATE, TRIAL_TABLE,
)
from eyehand_foveation.controller import INPUT_SIZE
from eyehand_foveation.vergence import SoftwareVergence
from eyehand_description import config, urdf_model

from .robot import WORLD, eyehand_robot, quaternion

EYES = ('left', 'right')
ANNOTATIONS = {eye: f'/viz/{eye}/annotations' for eye in EYES}
SCENE, TF, GAZE_RAYS, POSTURES, TRIALS, ROBOT_DESCRIPTION = (
    '/viz/scene', '/viz/tf', '/viz/gaze', '/viz/postures', '/viz/trials', '/robot_description')
OPTICAL_FRAME = dict(zip(EYES, urdf_model.OPTICAL_FRAMES))
JSON_CHANNELS = {
    TRIALS: {'type': 'object', 'properties': {'summary': {'type': 'string'},
                                              'trials': {'type': 'array', 'items': {'type': 'object'}}}},
    ROBOT_DESCRIPTION: {'type': 'object', 'properties': {'data': {'type': 'string'}}},
}
JSON_SCHEMA_NAMES = {TRIALS: 'eyehand.TrialTable', ROBOT_DESCRIPTION: 'std_msgs/msg/String'}

GREY, YELLOW, GREEN, RED, CYAN = ((0.6, 0.6, 0.6, 0.9), (1.0, 0.85, 0.0, 1.0), (0.1, 0.9, 0.2, 1.0),
                                  (1.0, 0.15, 0.15, 1.0), (0.0, 0.85, 1.0, 1.0))
GHOSTS = {'pre_grasp': (0.2, 0.45, 1.0, 0.35), 'grasp': (0.1, 0.9, 0.3, 0.35)}
IDENTITY = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
ARM_LINKS = urdf_model.ARM_LINKS[1:] + urdf_model.FINGER_LINKS   # the pedestal does not move


def timestamp(stamp):
    return Timestamp(int(stamp.sec), int(stamp.nanosec))


def colour(rgba):
    r, g, b, a = rgba
    return Color(r=float(r), g=float(g), b=float(b), a=float(a))


def vector(xyz):
    x, y, z = (float(v) for v in xyz)
    return Vector3(x=x, y=y, z=z)


def pose_of(t):
    x, y, z, w = quaternion(t[:3, :3])
    return Pose(position=vector(t[:3, 3]), orientation=Quaternion(x=x, y=y, z=z, w=w))


def ros_pose(p):
    return Pose(position=Vector3(x=p.position.x, y=p.position.y, z=p.position.z),
                orientation=Quaternion(x=p.orientation.x, y=p.orientation.y, z=p.orientation.z, w=p.orientation.w))


def primitives(visuals, frame=np.eye(4), rgba=None):
    """{'cubes': [...], 'cylinders': [...], 'spheres': [...]} of URDF visuals placed by ``frame``."""
    out = {'cubes': [], 'cylinders': [], 'spheres': []}
    kinds = {'box': ('cubes', CubePrimitive), 'cylinder': ('cylinders', CylinderPrimitive),
             'sphere': ('spheres', SpherePrimitive)}
    for v in visuals:
        key, kind = kinds[v.kind]
        extra = {'bottom_scale': 1.0, 'top_scale': 1.0} if v.kind == 'cylinder' else {}
        out[key].append(kind(pose=pose_of(frame @ v.origin), size=vector(v.size), color=colour(rgba or v.rgba),
                             **extra))
    return out


def polygon(points, rgba, thickness=1.5, stamp=None, kind=PointsAnnotationType.LineLoop):
    return PointsAnnotation(timestamp=stamp, type=kind, points=[Point2(x=float(x), y=float(y)) for x, y in points],
                            outline_color=colour(rgba), thickness=thickness)


def _finite(v):
    """JSON has no NaN: a non-finite number is shown as empty."""
    return None if isinstance(v, float) and not math.isfinite(v) else v


def square(cx, cy, half_w, half_h=None):
    half_h = half_w if half_h is None else half_h
    return [(cx - half_w, cy - half_h), (cx + half_w, cy - half_h), (cx + half_w, cy + half_h), (cx - half_w, cy + half_h)]


class View:
    """The viewer's state: the last gaze, camera calibration, scene, saccades of the current goal."""

    def __init__(self, centre_region=0.0025, input_size=INPUT_SIZE, gaze_ray_m=1.5, history=20, transform_rate_hz=30.0):
        self.robot = eyehand_robot()
        self.centre_region = float(centre_region)   # until a foveation result names the one in use
        self.input_size = tuple(int(v) for v in input_size)
        self.gaze_ray_m = float(gaze_ray_m)
        self.history = int(history)
        self.positions = {}
        self.vergence = None
        self.k = {}                 # eye -> 3x3 camera matrix from camera_info
        self.geometry = None        # SoftwareVergence of the camera images
        self.saccades = []          # (pan, tilt, vergence) of each commanded gaze of the current goal
        self.goal_done = True       # the next saccade starts a new path
        self.target = None          # the last FoveationResult
        self.trials = None
        self.scene_seed = None
        # /joint_states come at 50 Hz: transforms and gaze rays at most this often (sim time; 0: every message)
        self.transform_period_ns = int(1e9 / transform_rate_hz) if transform_rate_hz > 0 else 0
        self.last_tf_ns = None

    # -- static content ----------------------------------------------------------------------------
    def robot_entities(self, stamp=None):
        """The arm, gripper and head, one entity per link, locked to the link frames of /viz/tf."""
        return [SceneEntity(timestamp=stamp, frame_id=link, id=f'robot/{link}', frame_locked=True,
                            **primitives(visuals))
                for link, visuals in self.robot.visuals.items() if visuals]

    def table_entity(self, stamp=None):
        sx, sy = config.TABLE_SIZE_XY
        t = config.TABLE_THICKNESS
        return SceneEntity(timestamp=stamp, frame_id=WORLD, id='table', cubes=[CubePrimitive(
            pose=Pose(position=Vector3(x=0.0, y=0.0, z=-t / 2), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
            size=Vector3(x=sx, y=sy, z=t), color=colour(config.TABLE_RGBA))])

    def description(self):
        return [(ROBOT_DESCRIPTION, {'data': self.robot.urdf()})]

    def initial(self):
        """What is served before any message arrives: the robot at zero, the table, the description."""
        return self.description() + [(SCENE, SceneUpdate(entities=[self.table_entity()] + self.robot_entities())),
                                     (TF, self.transforms(None))]

    # -- per message --------------------------------------------------------------------------------
    def handle(self, topic, msg):
        handler = self.HANDLERS.get(topic)
        return [] if handler is None else handler(self, topic, msg)

    def on_image(self, topic, msg):
        eye = 'left' if topic == IMAGE['left'] else 'right'
        out = [(topic, RawImage(timestamp=timestamp(msg.header.stamp), frame_id=msg.header.frame_id or
                                OPTICAL_FRAME[eye], width=int(msg.width), height=int(msg.height),
                                encoding=msg.encoding, step=int(msg.step), data=bytes(msg.data)))]
        if self.geometry is None or self.geometry.camera_size != (int(msg.width), int(msg.height)):
            self.geometry = self._geometry(int(msg.width), int(msg.height), eye)
        if self.geometry is not None:
            out.append((ANNOTATIONS[eye], self.annotations(eye, timestamp(msg.header.stamp))))
        return out

    def on_camera_info(self, topic, msg):
        eye = 'left' if topic == CAMERA_INFO['left'] else 'right'
        k = np.asarray(msg.k, dtype=float).reshape(3, 3)
        if k[0, 0] > 0 and k[1, 1] > 0:
            changed = eye not in self.k or not np.array_equal(self.k[eye], k)
            self.k[eye] = k
            if changed:
                self.geometry = None
        return []

    def on_joint_states(self, topic, msg):
        if len(msg.position) != len(msg.name):
            return []
        self.positions.update(zip(msg.name, (float(v) for v in msg.position)))
        t_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if self.last_tf_ns is not None and 0 <= t_ns - self.last_tf_ns < self.transform_period_ns:
            return []
        self.last_tf_ns = t_ns
        stamp = timestamp(msg.header.stamp)
        return [(TF, self.transforms(stamp)), (GAZE_RAYS, self.gaze_rays(stamp))]

    def on_gaze(self, topic, msg):
        self.vergence = float(msg.vergence)
        return []

    def on_pan_tilt(self, topic, msg):
        """A saccade: the first of a goal (after a foveation result) starts the path at the gaze it left."""
        if len(msg.data) != 2 or self.vergence is None:
            return []
        if self.goal_done:
            self.saccades, self.target, self.goal_done = [], None, False
            pan, tilt = self.positions.get(config.PAN_JOINT), self.positions.get(config.TILT_JOINT)
            if pan is not None and tilt is not None:
                self.saccades.append((pan, tilt, self.vergence))
        self.saccades = (self.saccades + [(float(msg.data[0]), float(msg.data[1]), self.vergence)])[-self.history:]
        return []

    def on_foveation_result(self, topic, msg):
        self.target = msg
        self.goal_done = True
        if math.isfinite(msg.centre_region) and msg.centre_region > 0:
            self.centre_region = float(msg.centre_region)
        return []

    def on_plan(self, topic, plan):
        stamp = timestamp(plan.header.stamp)
        entities = []
        for name, posture in (('pre_grasp', plan.pre_grasp_posture), ('grasp', plan.grasp_posture)):
            q = dict(zip(config.ARM_JOINTS, (float(v) for v in posture)))
            q.update(dict.fromkeys(config.GRIPPER_JOINTS, config.GRIPPER_OPEN))
            poses = self.robot.link_poses(q)
            parts = {'cubes': [], 'cylinders': [], 'spheres': []}
            for link in ARM_LINKS:
                for key, prims in primitives(self.robot.visuals[link], poses[link], GHOSTS[name]).items():
                    parts[key] += prims
            grasp = poses[urdf_model.GRASP_FRAME]
            label = TextPrimitive(pose=pose_of(grasp), billboard=True, font_size=14.0, scale_invariant=True,
                                  color=colour(GHOSTS[name][:3] + (1.0,)), text=name.replace('_', '-'))
            entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id=f'ghost/{name}', texts=[label], **parts))
        return [(POSTURES, SceneUpdate(entities=entities))]

    def on_grasp_result(self, topic, msg):
        return self.on_plan(topic, msg.plan) if any(msg.plan.grasp_posture) else []

    def on_scene_state(self, topic, msg):
        stamp = timestamp(msg.header.stamp)
        entities = [self.table_entity(stamp)] + self.robot_entities(stamp)
        for obj in msg.objects:
            rgba = config.BRICK_RGBA if obj.name == config.BRICK_NAME else config.OBJECT_COLOURS.get(obj.colour, GREY)
            size = vector(obj.size)
            pose = ros_pose(obj.pose)
            if obj.shape == 'cylinder':
                prim = {'cylinders': [CylinderPrimitive(pose=pose, size=size, bottom_scale=1.0, top_scale=1.0,
                                                        color=colour(rgba))]}
            else:
                prim = {'cubes': [CubePrimitive(pose=pose, size=size, color=colour(rgba))]}
            entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id=f'object/{obj.name}', **prim))
        # the objects of the last scene go; a new scene (another seed) also ends the last trial's ghost arms
        clear = [SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.All)]
        out = [(SCENE, SceneUpdate(deletions=clear, entities=entities))]
        if self.scene_seed is not None and self.scene_seed != int(msg.seed):
            out.append((POSTURES, SceneUpdate(deletions=clear)))
            self.saccades, self.target, self.goal_done = [], None, True
        self.scene_seed = int(msg.seed)
        return out

    def on_trials(self, topic, msg):
        try:
            table = json.loads(msg.data)
        except ValueError:
            return []
        rows = []
        for r in table.get('records', []):
            lift = r.get('hold_lift_m')
            rows.append({'trial': r.get('trial'), 'fixated': r.get('fixated'), 'saccades': r.get('saccades'),
                         'outcome': r.get('outcome'), 'grasped': r.get('grasped'),
                         'lift_mm': _finite(None if lift is None else round(1e3 * lift, 1)),
                         'seconds': _finite(r.get('seconds'))})
        n = len(rows)
        summary = (f'{n} trial(s): fixated {sum(bool(r["fixated"]) for r in rows)}/{n}, '
                   f'grasped {sum(bool(r["grasped"]) for r in rows)}/{n}')
        self.trials = {'summary': summary, 'trials': rows}
        return [(TRIALS, self.trials)]

    HANDLERS = {
        IMAGE['left']: on_image, IMAGE['right']: on_image,
        CAMERA_INFO['left']: on_camera_info, CAMERA_INFO['right']: on_camera_info,
        JOINT_STATES: on_joint_states, FOVEATION_GAZE: on_gaze, PAN_TILT_COMMANDS: on_pan_tilt,
        FOVEATION_RESULT: on_foveation_result, GRASP_PLAN: on_plan, GRASP_RESULT: on_grasp_result,
        SCENE_STATE: on_scene_state, TRIAL_TABLE: on_trials,
    }

    # -- geometry -------------------------------------------------------------------------------------
    def _geometry(self, width, height, eye):
        k = self.k.get(eye)
        if k is None:
            return None
        try:
            return SoftwareVergence((width, height), k[0, 0], k[0, 2], k[1, 2], self.input_size)
        except ValueError:
            return None

    def transforms(self, stamp):
        return FrameTransforms(transforms=[
            FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child, translation=vector(t[:3, 3]),
                           rotation=Quaternion(**dict(zip('xyzw', (float(v) for v in quaternion(t[:3, :3]))))))
            for parent, child, t in self.robot.local_transforms(self.positions)])

    def _input_centre(self, eye, vergence):
        """Camera pixel of the input-region centre of ``eye`` at ``vergence``."""
        x0l, x0r, y0 = self.geometry.origins(vergence)
        w, h = self.input_size
        return (x0l if eye == 'left' else x0r) + w / 2.0, y0 + h / 2.0

    def _ray(self, eye, pan, tilt, vergence):
        """World origin and unit direction of the ray through the input-region centre."""
        pose = self.robot.link_poses({config.PAN_JOINT: pan, config.TILT_JOINT: tilt})[OPTICAL_FRAME[eye]]
        u, v = self._input_centre(eye, vergence)
        d = pose[:3, :3] @ (np.linalg.inv(self.k[eye]) @ np.array([u, v, 1.0]))
        return pose[:3, 3], d / np.linalg.norm(d)

    def _hit(self, origin, direction):
        """Where a ray meets the plane at brick height (or gaze_ray_m along it if it does not)."""
        z = config.BRICK_SIZE[2] / 2
        if direction[2] < -1e-6:
            s = (z - origin[2]) / direction[2]
            if 0 < s < 5 * self.gaze_ray_m:
                return origin + s * direction
        return origin + self.gaze_ray_m * direction

    def gaze_rays(self, stamp):
        pan, tilt = self.positions.get(config.PAN_JOINT), self.positions.get(config.TILT_JOINT)
        if pan is None or tilt is None or self.geometry is None or len(self.k) < 2:
            return SceneUpdate()
        vergence = self.vergence if self.vergence is not None else float(np.mean(self.geometry.vergence_range))
        entities = []
        for eye, rgba in zip(EYES, ((1.0, 0.5, 0.0, 1.0), (0.0, 0.6, 1.0, 1.0))):
            origin, d = self._ray(eye, pan, tilt, vergence)
            end = self._hit(origin, d)
            entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id=f'gaze/{eye}', lines=[LinePrimitive(
                type=LinePrimitiveLineType.LineStrip, pose=IDENTITY, thickness=2.0, scale_invariant=True,
                points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in (origin, end)],
                color=colour(rgba))]))
        return SceneUpdate(entities=entities)

    def _project(self, eye, points):
        """World points -> pixels of ``eye`` at the current head pose (None behind the camera)."""
        pose = self.robot.link_poses(self.positions)[OPTICAL_FRAME[eye]]
        inv = np.linalg.inv(pose)
        out = []
        for p in points:
            c = inv[:3, :3] @ p + inv[:3, 3]
            if c[2] <= 1e-6:
                out.append(None)
                continue
            uvw = self.k[eye] @ c
            out.append((uvw[0] / uvw[2], uvw[1] / uvw[2]))
        return out

    def annotations(self, eye, stamp):
        g = self.geometry
        vergence = self.vergence if self.vergence is not None else float(np.mean(g.vergence_range))
        w, h = self.input_size
        cx, cy = self._input_centre(eye, vergence)
        half = g.centre_region_half_side(self.centre_region)
        points = [polygon(square(cx, cy, w / 2.0, h / 2.0), GREY, 1.0, stamp),
                  polygon(square(cx, cy, half), YELLOW, 2.0, stamp)]
        circles, texts = [], []
        if self.saccades and config.PAN_JOINT in self.positions and eye in self.k:
            hits = [self._hit(*self._ray(eye, p, t, v)) for p, t, v in self.saccades]
            path = [xy for xy in self._project(eye, hits) if xy is not None]
            if len(path) > 1:
                points.append(polygon(path, CYAN, 1.5, stamp, PointsAnnotationType.LineStrip))
            for i, (x, y) in enumerate(path):
                circles.append(CircleAnnotation(timestamp=stamp, position=Point2(x=x, y=y), diameter=5.0,
                                                thickness=1.0, outline_color=colour(CYAN), fill_color=colour(CYAN)))
                texts.append(TextAnnotation(timestamp=stamp, position=Point2(x=x + 4, y=y - 4), text=str(i),
                                            font_size=10.0, text_color=colour(CYAN),
                                            background_color=Color(r=0, g=0, b=0, a=0.4)))
        r = self.target
        if r is not None:
            xy = np.asarray(r.target_left if eye == 'left' else r.target_right, dtype=float)
            if np.all(np.isfinite(xy)) and math.isfinite(r.vergence):
                x0l, x0r, y0 = g.origins(r.vergence)   # the result is in input-image pixels
                x, y = xy[0] + (x0l if eye == 'left' else x0r), xy[1] + y0
                rgba = GREEN if r.success else RED
                circles.append(CircleAnnotation(timestamp=stamp, position=Point2(x=x, y=y), diameter=14.0,
                                                thickness=2.0, outline_color=colour(rgba)))
                texts.append(TextAnnotation(
                    timestamp=stamp, position=Point2(x=x + 9, y=y + 12), font_size=11.0, text_color=colour(rgba),
                    background_color=Color(r=0, g=0, b=0, a=0.5),
                    text=f'{r.goal_colour}: {"foveated" if r.success else "failed"}, {r.saccade_count} saccades'))
        return ImageAnnotations(circles=circles, points=points, texts=texts)
