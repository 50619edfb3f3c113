"""Graspable, judged in physics: do the recalled postures pick the brick up on the true arm?

For each test pattern the brick lies where the pattern's ground truth says (``brick_pose``: upright at its x,
y and yaw; the evaluation's set-up), the arm starts at home with the gripper open, and the recalled pre-grasp
and grasp postures are executed in PyBullet on the robot the patterns were collected on (its joint offsets,
link lengths and per-move repeatability error): home -> pre-grasp -> grasp, close the fingers, lift back to
the pre-grasp posture (60 mm up), hold. The pattern is graspable when the brick is at least ``LIFT_MIN_M``
above where it lay after the lift and still is ``HOLD_S`` later: the eval_combined criterion, without the
graph. Nothing checks the paths: a finger that comes down on the brick pushes it.

Each pattern runs in a scene of its own, reset first, so the verdicts do not depend on how many processes
(``jobs``, joblib) share the work.
"""
import numpy as np

from eyehand_common.seeds import seed_sequence
from eyehand_description import config

LIFT_MIN_M = 0.05
HOLD_S = 1.0
CHUNK = 8        # patterns a worker judges per task
HOME = np.array(config.ARM_HOME, dtype=float)


def _pattern_scene(seed, k):
    return int(np.random.SeedSequence(list(seed_sequence(seed, 'eval').entropy) + [int(k)]).generate_state(1)[0]
               % 2**31)


def lift_once(world, brick_pose, pre, grasp, opening_m=None):
    """(graspable, lift in m at the end of the hold) of one pattern in ``world`` (reset first by the caller),
    the gripper opened to ``opening_m`` for the approach (None: the robot's, 2 x config.GRIPPER_OPEN)."""
    x, y, _, yaw = (float(v) for v in brick_pose)
    world.place_brick(x, y, yaw)
    if opening_m is not None:
        world.command_fingers(0.5 * opening_m, 0.5 * opening_m)
    world.step(int(round(config.GRIPPER_TIME_S / config.TIME_STEP)) if opening_m is not None else 30)
    z0 = float(world.brick_pose()[0][2])
    world.move_arm(pre, check_collision=False)
    world.move_arm(grasp, check_collision=False)
    world.gripper(open=False)
    world.move_arm(pre, check_collision=False)
    lifted = float(world.brick_pose()[0][2]) - z0
    world.step(int(round(HOLD_S / config.TIME_STEP)))
    held = float(world.brick_pose()[0][2]) - z0
    return bool(lifted >= LIFT_MIN_M and held >= LIFT_MIN_M), held


def judge_chunk(indices, robot_seed, seed, brick_poses, pre, grasp, world=None, opening_m=None):
    """[(index, graspable, lift m)] for the patterns ``indices``."""
    from threadpoolctl import threadpool_limits
    from .grasp_collection import parse_robot
    from .parallel import worker_world
    with threadpool_limits(1):
        world = world if world is not None else worker_world(parse_robot(robot_seed), config.IMAGE_SIZE)
        out = []
        for i in indices:
            world.reset(_pattern_scene(seed, i), num_objects=0)
            ok, lift = lift_once(world, brick_poses[i], pre[i], grasp[i], opening_m)
            out.append((int(i), ok, lift))
    return out


def physics_graspable(pre_postures, grasp_postures, data, seed=0, jobs=None, world=None, opening_m=None):
    """(graspable (n,) bool, lift (n,) m) of recalled postures for the patterns ``data`` (its robot and
    ``brick_pose``), judged in physics by ``jobs`` processes (None: every core), the gripper opened to
    ``opening_m`` (None: the robot's 40 mm; an ablation may ask for another)."""
    from .parallel import resolve_jobs
    robot_seed = str(data['robot_seed']) if 'robot_seed' in data else 'ideal'
    pre = np.asarray(pre_postures, dtype=float)
    grasp = np.asarray(grasp_postures, dtype=float)
    poses = np.asarray(data['brick_pose'], dtype=float)
    n = len(grasp)
    chunks = [range(k, min(n, k + CHUNK)) for k in range(0, n, CHUNK)]
    jobs = 1 if world is not None else resolve_jobs(jobs)
    if jobs == 1:
        results = [judge_chunk(c, robot_seed, seed, poses, pre, grasp, world, opening_m) for c in chunks]
    else:
        import joblib
        results = joblib.Parallel(n_jobs=jobs)(
            joblib.delayed(judge_chunk)(c, robot_seed, seed, poses, pre, grasp, None, opening_m) for c in chunks)
    ok, lift = np.zeros(n, dtype=bool), np.zeros(n)
    for chunk in results:
        for i, good, height in chunk:
            ok[i], lift[i] = good, height
    return ok, lift
