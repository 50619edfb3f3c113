"""Rendering in a process of its own, so that physics never waits for an image.

PyBullet holds the GIL while it renders (about 20 ms an image at 320 x 240
with the tiny renderer), so a render on sim_node's spin thread stalls
physics, /clock and /joint_states for that long. :class:`RenderProcess`
starts ``python -m eyehand_sim.renderer``: a replica :class:`World` of the
same scene and the same true robot (its seed is passed on the command
line), posed from :meth:`World.pose` snapshots and rendered there. The
two talk over a socket pair with multiprocessing's Connection; the replica
exits when its end of the socket closes, so it never outlives sim_node.
"""
import os
import signal
import socket
import subprocess
import sys
from multiprocessing.connection import Connection

START_TIMEOUT_S = 60.0


class RenderError(RuntimeError):
    """The render process failed or is gone."""


class RenderProcess:
    """A replica of ``world`` that renders :meth:`request`\\ ed frames while the caller goes on.

    One frame is in flight at a time: ``request(token, eyes, world.pose())``
    sends a snapshot of the world's pose; ``result()`` returns ``(token, {eye: rgb})``
    once it is back (None before), ``wait()`` blocks for it.
    """

    def __init__(self, world):
        ours, theirs = socket.socketpair()
        width, height = world.head.width, world.head.height
        robot = 'ideal' if world.robot.is_ideal else str(world.robot.seed)
        try:
            self.process = subprocess.Popen(
                [sys.executable, '-m', 'eyehand_sim.renderer', str(theirs.fileno()), str(width), str(height), robot],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        self.conn = Connection(ours.detach())
        self.pending = None
        self.frames = 0
        try:
            self.conn.send(world.pose())
            self._receive(START_TIMEOUT_S, 'starting')
        except BaseException:
            self.close()
            raise

    @property
    def busy(self):
        return self.pending is not None

    def request(self, token, eyes, pose):
        """Render ``eyes`` of the world as :meth:`World.pose` found it (``pose``), answered as ``token``."""
        if self.busy:
            raise RenderError(f'frame {self.pending!r} is still being rendered')
        self._send((token, tuple(eyes), pose))
        self.pending = token

    def result(self):
        """The finished frame ``(token, {eye: rgb})``, or None while it renders (or none was requested)."""
        if not self.busy or not self._poll(0.0):
            return None
        return self.wait()

    def wait(self, timeout_s=START_TIMEOUT_S):
        if not self.busy:
            return None
        token, self.pending = self.pending, None
        images = self._receive(timeout_s, f'rendering frame {token!r}')
        self.frames += 1
        return token, images

    def _poll(self, timeout_s):
        try:
            return self.conn.poll(timeout_s)
        except (OSError, EOFError) as exc:
            raise RenderError(f'render process lost: {exc}') from None

    def _send(self, message):
        try:
            self.conn.send(message)
        except (OSError, EOFError) as exc:
            raise RenderError(f'render process lost ({self._exit_text()}): {exc}') from None

    def _receive(self, timeout_s, what):
        if not self._poll(timeout_s):
            raise RenderError(f'render process did not answer within {timeout_s:g} s while {what}')
        try:
            kind, value = self.conn.recv()
        except (OSError, EOFError):
            raise RenderError(f'render process lost while {what} ({self._exit_text()})') from None
        if kind == 'error':
            raise RenderError(f'render process failed while {what}: {value}')
        return value

    def _exit_text(self):
        code = self.process.poll()
        return 'still running' if code is None else f'exit code {code}'

    def close(self):
        if self.conn is not None:
            self.conn.close()      # the replica sees the end of the socket and exits
            self.conn = None
        try:
            self.process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def serve(conn, image_size, robot_seed='ideal'):
    """The replica's loop: the first message is a pose (the scene), then (token, eyes, pose) requests."""
    from .true_robot import TrueRobot
    from .world import World
    pose = conn.recv()
    scene = pose[0]
    world = World(seed=scene[0], num_objects=scene[1], image_size=image_size, robot=TrueRobot.parse(robot_seed))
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
    conn = Connection(fd)
    try:
        serve(conn, (width, height), robot_seed)
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass
    finally:
        conn.close()
    os._exit(0)


if __name__ == '__main__':
    main()
