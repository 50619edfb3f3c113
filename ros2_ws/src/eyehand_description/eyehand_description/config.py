"""Geometry of the eye-hand setup: the one place its numbers live.

Units and axes follow REP 103 (metres, radians, x forward, z up). The world
origin is the centre of the table top; the top surface is z = 0 and spans
x, y in [-0.4, 0.4] (the paper's 800 x 800 mm table). The head stands behind
the table (negative x) looking over it; the arm stands on a pedestal beside
the table's -y edge and reaches over it.

Arm: a PUMA-like elbow manipulator without offsets, base yaw (1), shoulder
pitch (2), elbow pitch (3), spherical wrist roll-pitch-roll (4, 5, 6), then a
two-finger parallel gripper. With all joints at zero the arm points straight
up. Kinematics (also written into the URDF by ``eyehand_description.urdf_model``)::

    world_from_grasp = Trans(ARM_BASE_XYZ) Tz(SHOULDER_HEIGHT) Rz(q1) Ry(q2)
                       Tz(UPPER_ARM_LENGTH) Ry(q3) Tz(FOREARM_LENGTH)
                       Rz(q4) Ry(q5) Rz(q6) Tz(WRIST_TO_GRASP)

The grasp frame sits between the fingertip pads: its z axis is the approach
direction (out of the gripper), its x axis the finger-closing axis. "Facing
down" means approach = world -z; the grasp yaw is the angle of the
finger-closing axis about world z. A pose has up to 8 inverse-kinematics
branches: shoulder front/back x elbow up/down x wrist flip, like the paper's
arm ("up to 8" postures per gripper pose). Joint limits are wide (the base,
wrist rolls nearly a full turn; shoulder, elbow and wrist pitch well past
90 deg both ways) so that several branches reach the table. With no
shoulder offset, front and back shoulder branches put the upper arm and
forearm in the same place in space (the back branch turns the base by pi and
mirrors shoulder and elbow); they differ in the wrist.

The arm base is at (0, -0.50), 0.10 m outside the table edge: the brick's
grasp rectangle REACHABLE_RECT_X x REACHABLE_RECT_Y (400 x 250 mm) lies
0.15-0.40 m in front of it and below the shoulder. There, for the gripper
facing down at grasp and pre-grasp height, the four elbow-up branches
(shoulder front/back x wrist flip) are within the limits everywhere; the
elbow-down ones need the shoulder past 150 deg. ``scripts/bench.py --only sim``
counts the branches whose home -> pre-grasp -> grasp paths are
collision-free (seed 0, 100 placements: 3.78 on average, never fewer than 2).

Head: a pan-tilt unit on a post behind the table, pan about z, tilt about
the pan-rotated y (positive tilt looks down). The pan and tilt axes
intersect at HEAD_PIVOT_XYZ. The two cameras are parallel (no hardware
vergence: the foveation code simulates vergence by choosing input regions),
STEREO_BASELINE apart along the head's y axis, CAMERA_FORWARD_OFFSET in
front of the pivot along the line of sight, so the cyclopean line of sight
always passes through the pivot and gaze angles are computed exactly.

Cameras: 320 x 240 by default and a horizontal field of view of 60 deg. The
pivot is 0.70 m above the table and 0.60 m behind its centre, so the table
centre is 0.92 m away; a pixel covers about 3.3 mm there and the 74 mm brick is
about 22 px long, enough for shape features; one gaze direction sees most of
the table, so a vergence-chosen input sub-region still contains objects and
random saccades start with targets in view (the paper's random-movement
data collection needs targets in both input images).
"""
import math

# Table (the world origin is the centre of the top surface).
TABLE_SIZE_XY = (0.80, 0.80)
TABLE_THICKNESS = 0.04
TABLE_HEIGHT = 0.75           # floor at z = -TABLE_HEIGHT
TABLE_X = (-0.40, 0.40)
TABLE_Y = (-0.40, 0.40)
TABLE_RGBA = (0.55, 0.55, 0.55, 1.0)   # neutral grey: no hue to confuse the colour gate

# Arm (see module docstring for the kinematic chain).
ARM_BASE_XYZ = (0.0, -0.50, 0.0)
SHOULDER_HEIGHT = 0.40        # shoulder axis above the base (pedestal top at table height)
UPPER_ARM_LENGTH = 0.30       # shoulder to elbow
FOREARM_LENGTH = 0.30         # elbow to wrist centre
WRIST_TO_GRASP = 0.16         # wrist centre to grasp point (between the fingertip pads)
WRIST_ROLL_OFFSET = 0.12      # where joint 4 sits along the forearm (no kinematic effect)
WRIST_FLANGE_OFFSET = 0.05    # joint 6 along the tool axis from the wrist centre (no kinematic effect)
ARM_LINK_RADIUS = 0.035
PEDESTAL_RADIUS = 0.07
ARM_RGBA = (0.85, 0.85, 0.80, 1.0)
GRIPPER_RGBA = (0.15, 0.15, 0.15, 1.0)

ARM_JOINTS = ('arm_joint_1', 'arm_joint_2', 'arm_joint_3', 'arm_joint_4', 'arm_joint_5', 'arm_joint_6')
_d = math.radians
ARM_JOINT_LIMITS = (          # (lower, upper) rad
    (_d(-170.0), _d(170.0)),  # base yaw
    (_d(-150.0), _d(150.0)),  # shoulder pitch
    (_d(-160.0), _d(160.0)),  # elbow pitch
    (-math.pi, math.pi),      # wrist roll
    (_d(-135.0), _d(135.0)),  # wrist pitch
    (-math.pi, math.pi),      # tool roll
)
ARM_MAX_VELOCITY = 1.5        # rad/s per joint: default duration of a linear joint move
ARM_MAX_TORQUE = 400.0        # N m, position-controller limit in physics
# Home posture: the arm turned away from the table (base yaw -90 deg points
# the arm plane to -y), upper arm leaning outwards, forearm at 50 deg to it
# (150 deg folded the forearm into the upper arm), gripper pointing down
# beside the pedestal. Every link stays at y < -0.44, so no line of sight
# from the head (y = 0) to the table top (y >= -0.4) meets it.
ARM_HOME = (_d(-90.0), _d(20.0), _d(130.0), 0.0, _d(30.0), 0.0)

# Gripper: two prismatic fingers, joint value = distance of the finger's
# inner pad face from the grasp frame's y-z plane (half the opening).
GRIPPER_JOINTS = ('finger_left_joint', 'finger_right_joint')
FINGER_TRAVEL = (0.0, 0.035)
GRIPPER_OPEN = 0.020          # 40 mm opening: the brick's 24 mm short side with 8 mm to spare each side (the paper's gripper)
GRIPPER_CLOSED = 0.0          # commanded when closing; the brick stops the fingers
GRIPPER_FORCE = 40.0          # N per finger
# Closed fingers are held this far inside where the brick stopped them. The
# PyBullet position motor's force grows with the error, so this sets the
# grip: 0.5 mm dropped the brick on a fast move, 3 mm held it within 1.6 mm
# over pick, move home and back (measured). Commanding 0 instead saturates
# both motors and lets the finger pair drift sideways (4-7 mm measured).
GRIPPER_SQUEEZE = 0.003
# The finger motors' position gain. At 0.05 the finger pair drifted sideways under the arm's accelerations and
# the brick slid out of the grip on 12 of 40 carries from home to a pre-grasp (up to 0.5 m); at 0.5, none
# moved more than 2.7 mm (measured, robot 3).
FINGER_POSITION_GAIN = 0.5
FINGER_THICKNESS = 0.010      # along the closing axis
FINGER_WIDTH = 0.022          # along the grasp frame's y
FINGER_PAD_LENGTH = 0.024     # pads reach 12 mm beyond the grasp point along the approach
FINGER_LENGTH = 0.060         # palm to fingertip
FINGER_FRICTION = 1.5
PALM_SIZE = (0.090, 0.040, 0.020)

# Pan-tilt head.
HEAD_PIVOT_XYZ = (-0.60, 0.0, 0.70)
PAN_JOINT = 'pan_joint'
TILT_JOINT = 'tilt_joint'
JOINT_NAMES = ARM_JOINTS + GRIPPER_JOINTS + (PAN_JOINT, TILT_JOINT)   # the order of /joint_states
PAN_LIMITS = (_d(-90.0), _d(90.0))
TILT_LIMITS = (_d(-20.0), _d(85.0))
HEAD_POST_RADIUS = 0.03
HEAD_RGBA = (0.2, 0.2, 0.25, 1.0)

# Stereo cameras.
STEREO_BASELINE = 0.10
CAMERA_FORWARD_OFFSET = 0.04
IMAGE_SIZE = (320, 240)       # (width, height) default
HFOV = _d(60.0)
NEAR_CLIP = 0.02
FAR_CLIP = 5.0
# PyBullet's ER_TINY_RENDERER shows in pixel (i, j) the ray through
# (i, j + 1) rather than the pixel centre (i + 0.5, j + 0.5): measured with
# rendered sphere centroids, which sat 0.5 px right of and 0.5 px above
# their projections without this correction.
TINY_RENDERER_SAMPLE_OFFSET = (-0.5, 0.5)
# PyBullet's EGL renderer (OpenGL) samples pixel centres: no correction.
# Measured the same way (40 spheres, both eyes): centroids within
# (-0.005, -0.018) px of their projections on average at 320 x 240, and
# (-0.49, +0.51) px off with the tiny renderer's correction.
EGL_RENDERER_SAMPLE_OFFSET = (0.0, 0.0)
# TinyRenderer's light when none is given (z up; measured: the same image);
# the ideal robot's light with the EGL renderer too.
TINY_RENDERER_LIGHT_DIRECTION = (-50.0, 30.0, 100.0)

# The brick (exactly one red object, so goal "red" selects it).
BRICK_SIZE = (0.074, 0.024, 0.024)   # length (brick x), width, height
BRICK_MASS = 0.06
BRICK_FRICTION = 1.5
BRICK_RGBA = (0.85, 0.05, 0.05, 1.0)
BRICK_NAME = 'brick'
# Grasp point height for the brick lying on the table: 4 mm above the
# brick's centre so the fingertips stay 4 mm clear of the table top.
BRICK_GRASP_Z = BRICK_SIZE[2] / 2.0 + 0.004
PRE_GRASP_HEIGHT = 0.06       # the paper's pre-grasp posture 6 cm above the grasp

# Grasp positions for the brick: in front of the arm base, on the table.
REACHABLE_RECT_X = (-0.20, 0.20)
REACHABLE_RECT_Y = (-0.35, -0.10)

# Other objects: boxes and cylinders in six hue-distinct saturated colours,
# none red (nor orange, too close to red for a colour gate), none white: the
# tiny renderer's background is white.
OBJECT_COLOURS = {            # name -> rgba; hue in degrees in the comment
    'yellow': (0.90, 0.85, 0.10, 1.0),    # 57
    'green': (0.10, 0.75, 0.15, 1.0),     # 124
    'cyan': (0.10, 0.80, 0.85, 1.0),      # 184
    'blue': (0.10, 0.20, 0.90, 1.0),      # 233
    'purple': (0.50, 0.15, 0.80, 1.0),    # 272
    'magenta': (0.85, 0.10, 0.75, 1.0),   # 307
}
OBJECT_SHAPES = ('box', 'cylinder')
OBJECT_SIZE_RANGE = (0.020, 0.050)  # edge or diameter, and height
OBJECT_MASS = 0.05
OBJECT_FRICTION = 0.8
NUM_OBJECTS = 30
OBJECT_CLEARANCE = 0.010      # minimum gap between footprints' bounding circles
TABLE_MARGIN = 0.02           # keep objects this far inside the table edge

# Physics.
TIME_STEP = 1.0 / 240.0
GRAVITY = -9.81
PATH_CHECK_STEP = math.radians(1.0)  # collision-check resolution of linear joint paths (largest joint change)
HELD_BRICK_PENETRATION = 0.002  # m: a held brick sinking deeper than this into something is a collision
COLLISION_MARGIN = 0.002     # m: closer than this to the table, head, floor or an object counts as a collision
SETTLE_S = 0.2               # s of physics after a move, holding the target
GRIPPER_TIME_S = 0.5         # s of physics to open or close the fingers

# The robot the simulator and every command are by default (sim_node's robot_seed, --robot-seed): the
# imperfect robot drawn from seed 0. 'ideal' is the nominal model itself.
DEFAULT_ROBOT_SEED = '0'
