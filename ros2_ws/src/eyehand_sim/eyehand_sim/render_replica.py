"""The render process of :class:`eyehand_sim.renderer.RenderProcess`: ``python -m eyehand_sim.render_replica FD W H
ROBOT RENDERER`` keeps a replica :class:`World`, posed as the caller's world was at each requested frame, and
renders its stereo pairs over the socket FD."""
import os
import signal
import sys
from multiprocessing.connection import Connection

from .true_robot import TrueRobot
from .world import World


def serve(conn, image_size, robot_seed='ideal', renderer=None):
    """The replica's loop: the first message is a pose (the scene), then (token, eyes, pose) requests."""
    pose = conn.recv()
    scene = pose[0]
    world = World(seed=scene[0], num_objects=scene[1], image_size=image_size, robot=TrueRobot.parse(robot_seed),
                  renderer=renderer)
    world.set_pose(pose)
    conn.send(('ready', None))
    while True:
        try:
            token, eyes, pose = conn.recv()
        except EOFError:
            break
        try:
            world.set_pose(pose)
            conn.send(('frame', {eye: world.render(eye) for eye in eyes}))
        except Exception as exc:   # reported to sim_node, which logs it; the replica goes on
            conn.send(('error', f'{type(exc).__name__}: {exc}'))
    world.close()


def main():
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C reaches the whole group: sim_node ends us
    try:    # started again by a physics thread with real-time priority: rendering is not real-time work
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (PermissionError, OSError, AttributeError):
        pass
    fd, width, height = (int(v) for v in sys.argv[1:4])
    robot_seed = sys.argv[4] if len(sys.argv) > 4 else 'ideal'
    renderer = sys.argv[5] if len(sys.argv) > 5 else None
    conn = Connection(fd)
    try:
        serve(conn, (width, height), robot_seed, renderer)
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass
    finally:
        conn.close()
    os._exit(0)


if __name__ == '__main__':
    main()
