"""PyBullet's renderer for a World (EGL or TinyRenderer), and rendering in a process of its own.

**Which renderer.** ``World(renderer=...)`` takes 'egl', 'tiny' or 'auto'
(None: the environment variable ``EYEHAND_RENDERER``, default 'tiny': at the
graph's 320 x 240 TinyRenderer was 10-25% faster than EGL on software Mesa and
costs no 350 MB client per process; so every command and node can be switched
without options of its own). 'egl'
is PyBullet's eglRenderer plugin (OpenGL through EGL, headless: a GPU where
there is one, else Mesa's llvmpipe, where it is no faster than TinyRenderer
on these scenes: docs/benchmarks.md, Rendering). 'auto' takes EGL where it
loads and renders a sane image, else TinyRenderer, and says once per process
on stderr which one it uses. The plugin calls exit() when EGL fails inside
it (no libEGL, no display), so the first look is in a child process
(``python -m eyehand_sim.renderer --probe-egl``); its verdict is kept in
``EYEHAND_EGL_PROBE`` for this process's children. EGL needs Debian's
libegl1, libgl1, libegl-mesa0 and libgl1-mesa-dri (:func:`egl_missing_packages`;
``python -m eyehand_sim.renderer --check`` says what works here and what is missing).

Facts about the plugin (PyBullet 3.2.7) that shape :func:`egl_client`:

- it must be loaded before any visual shape exists (shapes made before are
  never drawn); it survives ``resetSimulation``, which clears its shapes;
- loaded, it renders every ``getCameraImage`` of its client, whatever the
  ``renderer`` flag;
- its GL state is process-wide: two clients with the plugin draw into each
  other's images, and unloading it from one (``pb.disconnect``) crashes the
  other at its next render. So a process has one EGL client, for one World
  at a time: a World made while another has it gets TinyRenderer ('auto')
  or :class:`EGLBusy` ('egl'); :func:`release_egl_client` resets it for the
  next World, and it is disconnected at exit;
- a plane without a visual shape crashes it (World gives the floor a speck),
  and it draws invisible shapes (alpha 0) into the segmentation mask (World
  moves the head out of sight instead of hiding it);
- it honours ``lightDirection`` but not lightColor or the ambient, diffuse
  and specular coefficients; it prints to stdout while it loads (sent to
  stderr here).

**Rendering in a process of its own.** PyBullet holds the GIL while it renders (about 20 ms an image at 320 x 240
with the tiny renderer), so a render on sim_node's spin thread stalls
physics, /clock and /joint_states for that long. :class:`RenderProcess`
starts ``python -m eyehand_sim.render_replica``: a replica :class:`World` of the
same scene, the same true robot (its seed is passed on the command line)
and the same renderer, posed from :meth:`World.pose` snapshots and rendered
there. The two talk over a socket pair with multiprocessing's Connection; the replica
exits when its end of the socket closes, so it never outlives sim_node.
"""
import atexit
import contextlib
import ctypes
import glob
import importlib.util
import os
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection

RENDERERS = ('auto', 'egl', 'tiny')
DEFAULT_RENDERER = 'tiny'   # docs/benchmarks.md, Rendering: EGL pays off from 640 x 480 up, on this machine's Mesa
RENDERER_ENV = 'EYEHAND_RENDERER'
EGL_PROBE_ENV = 'EYEHAND_EGL_PROBE'     # the probe's verdict ('ok: <GL renderer>' or 'failed: <why>'), inherited
EGL_PROBE_TIMEOUT_S = 120.0
# what EGL rendering needs from the system, and the Debian package that has it
EGL_NEEDS = (('libEGL.so.1', 'libegl1'), ('libGL.so.1', 'libgl1'), ('an EGL vendor (Mesa)', 'libegl-mesa0'),
             ('a Mesa DRI driver (swrast)', 'libgl1-mesa-dri'))
START_TIMEOUT_S = 60.0

_lock = threading.Lock()
_probe = None       # (ok, GL renderer or why not), once known in this process
_egl_client = None  # this process's one EGL client (never disconnected before exit)
_egl_busy = False   # a World has it
_egl_thread = None  # the thread whose EGL context it is (GL calls from another thread go nowhere)
_egl_pid = None     # the process that made it (a forked child has a copy it cannot use)
_told = set()       # what was said on stderr already


def renderer_choice(renderer=None):
    """'auto', 'egl' or 'tiny': ``renderer``, or (None) $EYEHAND_RENDERER, default DEFAULT_RENDERER; ValueError
    otherwise."""
    source = 'renderer'
    if renderer is None:
        renderer, source = os.environ.get(RENDERER_ENV, '').strip() or DEFAULT_RENDERER, RENDERER_ENV
    value = str(renderer).strip().lower()
    if value not in RENDERERS:
        raise ValueError(f'{source} {renderer!r} rejected: expected one of {", ".join(RENDERERS)}')
    return value


def egl_plugin_path():
    """The file of PyBullet's eglRenderer plugin, or None when this PyBullet was built without it."""
    spec = importlib.util.find_spec('eglRenderer')   # pkgutil.get_loader('eglRenderer') of PyBullet's examples
    return spec.origin if spec is not None and spec.origin else None


def egl_missing_packages():
    """What EGL rendering needs and this machine lacks: [(what, Debian package)], empty when all is there."""
    missing = []
    for lib, package in EGL_NEEDS[:2]:
        try:
            ctypes.CDLL(lib)
        except OSError:
            missing.append((lib, package))
    vendor_files = os.environ.get('__EGL_VENDOR_LIBRARY_FILENAMES')    # glvnd's own variables, as it reads them
    if vendor_files:
        vendors = [f for f in vendor_files.split(':') if os.path.exists(f)]
    else:
        vendor_dirs = os.environ.get('__EGL_VENDOR_LIBRARY_DIRS', '/etc/glvnd/egl_vendor.d:/usr/share/glvnd/egl_vendor.d')
        vendors = [f for d in vendor_dirs.split(':') if d for f in glob.glob(os.path.join(d, '*.json'))]
    if not vendors:
        missing.append(EGL_NEEDS[2])
    dri_dirs = os.environ.get('LIBGL_DRIVERS_PATH', '').split(':') + glob.glob('/usr/lib*/*/dri') + ['/usr/lib/dri']
    if not any(os.path.exists(os.path.join(d, 'swrast_dri.so')) for d in dri_dirs if d):
        missing.append(EGL_NEEDS[3])
    return missing


def egl_packages_hint():
    """One line on the Debian packages EGL lacks here ('' when none is missing)."""
    missing = egl_missing_packages()
    if not missing:
        return ''
    return (f'missing {", ".join(what for what, _ in missing)}: sudo apt-get install '
            + ' '.join(package for _, package in missing))


@contextlib.contextmanager
def _stdout_to_stderr():
    """File descriptor 1 on stderr meanwhile (the plugin's C printf), C's buffers flushed before it is back."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
        os.dup2(2, 1)
    except (OSError, ValueError, AttributeError):
        yield
        return
    try:
        yield
    finally:
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
        os.dup2(saved, 1)
        os.close(saved)


def _check_egl_image(pb, client):
    """Render a red sphere in ``client`` (the plugin just loaded); RuntimeError unless it is seen where it is."""
    import numpy as np
    shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.1, rgbaColor=(1, 0, 0, 1), physicsClientId=client)
    body = pb.createMultiBody(0, -1, shape, physicsClientId=client)
    view = pb.computeViewMatrix((0, -1, 0), (0, 0, 0), (0, 0, 1))
    projection = pb.computeProjectionMatrixFOV(30.0, 4.0 / 3.0, 0.1, 5.0)
    for _ in range(2):    # the first renders of a GL context also compile its shaders
        w, h, rgba, _, seg = pb.getCameraImage(80, 60, view, projection, renderer=pb.ER_BULLET_HARDWARE_OPENGL,
                                               physicsClientId=client)
    rgba = np.reshape(np.asarray(rgba, np.uint8), (h, w, 4)).astype(int)
    seg = np.reshape(np.asarray(seg), (h, w))
    centre, corner = rgba[h // 2, w // 2], rgba[1, 1]
    if not (centre[0] > 100 and centre[1] < 60 and centre[2] < 60 and seg[h // 2, w // 2] == body
            and seg[1, 1] == -1 and not (corner[0] > 100 and corner[1] < 60)):
        raise RuntimeError(f'the eglRenderer plugin renders nonsense: a red sphere came out {centre[:3].tolist()} '
                           f'(segment {seg[h // 2, w // 2]}), the background {corner[:3].tolist()}')


def _run_probe():
    package_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (package_root, os.environ.get('PYTHONPATH')) if p))
    env.pop(EGL_PROBE_ENV, None)
    try:
        proc = subprocess.run([sys.executable, '-m', 'eyehand_sim.renderer', '--probe-egl'], env=env, text=True,
                              capture_output=True, stdin=subprocess.DEVNULL, timeout=EGL_PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return False, f'the EGL probe did not finish within {EGL_PROBE_TIMEOUT_S:g} s'
    lines = proc.stdout.splitlines()
    verdict = [line.split(':', 1)[1].strip() for line in lines if line.startswith('eyehand-egl-probe:')]
    if proc.returncode == 0 and verdict and verdict[-1] == 'ok':
        gl = [line.split('=', 1)[1] for line in lines if line.startswith('GL_RENDERER=')]
        return True, 'eglRenderer plugin, GL renderer ' + (gl[-1] if gl else 'unknown')
    why = verdict[-1] if verdict else ''
    if not why:    # the plugin's exit(): its own last words
        last = [line for line in (proc.stderr + proc.stdout).splitlines() if line.strip()]
        why = f'the plugin ended the process (exit code {proc.returncode})' + (f': {last[-1]}' if last else '')
    return False, why


def probe_egl():
    """(True, what renders) when the eglRenderer plugin loads and renders a sane image in a child process, else
    (False, why not): once a process, and once for its children through $EYEHAND_EGL_PROBE."""
    global _probe
    with _lock:
        if _probe is None:
            known = os.environ.get(EGL_PROBE_ENV, '')
            if known.startswith(('ok:', 'failed:')):
                _probe = (known.startswith('ok:'), known.split(':', 1)[1].strip())
            else:
                _probe = _run_probe() if egl_plugin_path() else (False, 'this PyBullet has no eglRenderer plugin')
                os.environ[EGL_PROBE_ENV] = ('ok: ' if _probe[0] else 'failed: ') + _probe[1]
        return _probe


class EGLBusy(RuntimeError):
    """The process's EGL client belongs to another World."""


def egl_client():
    """The process's one DIRECT PyBullet client with the eglRenderer plugin, loaded and checked on a test image
    (made on the first call, reset and handed on after a World gives it back); EGLBusy while another World has it,
    RuntimeError when EGL is not available here."""
    import pybullet as pb
    global _egl_client, _egl_busy, _egl_thread, _egl_pid
    ok, why = probe_egl()
    if not ok:
        hint = egl_packages_hint()
        raise RuntimeError(f'EGL rendering is not available: {why}' + (f' ({hint})' if hint else ''))
    with _lock:
        if _egl_pid != os.getpid():      # forked: the parent's client is not ours
            _egl_client, _egl_busy, _egl_thread = None, False, None
        if _egl_busy:
            raise EGLBusy('the EGL renderer serves one World of a process at a time (the plugin\'s GL state is '
                          'process-wide: a second client draws into the first one\'s images)')
        if _egl_client is not None and threading.get_ident() != _egl_thread:
            raise EGLBusy('the EGL renderer draws in the thread that made it, not this one')
        _egl_busy = True
        if _egl_client is not None:
            return _egl_client
    try:
        client = pb.connect(pb.DIRECT)
        if client < 0:
            raise RuntimeError('could not start a PyBullet client')
        try:
            with _stdout_to_stderr():
                if pb.loadPlugin(egl_plugin_path(), '_eglRendererPlugin', physicsClientId=client) < 0:
                    raise RuntimeError('pb.loadPlugin of the eglRenderer plugin failed')
                _check_egl_image(pb, client)
            pb.resetSimulation(physicsClientId=client)
        except BaseException:
            pb.disconnect(physicsClientId=client)    # the only client with the plugin: safe to unload
            raise
    except BaseException:
        with _lock:
            _egl_busy = False
        raise
    with _lock:
        _egl_client, _egl_thread, _egl_pid = client, threading.get_ident(), os.getpid()
    return client


def egl_thread_error(scene_thread):
    """Why an EGL World cannot draw in this thread, its scene built in thread ``scene_thread`` (None: it can)."""
    if threading.get_ident() == _egl_thread == scene_thread:
        return None
    return ('an EGL World is built and rendered in the thread that made the EGL client (its GL context): '
            'use renderer=\'tiny\' for a World of other threads')


def release_egl_client(client):
    """A World is done with the EGL client: reset and kept for the next World (see the module docstring)."""
    import pybullet as pb
    global _egl_client, _egl_busy
    try:
        pb.resetSimulation(physicsClientId=client)
    except pb.error:     # already disconnected (at exit)
        pass
    with _lock:
        if client == _egl_client:
            _egl_busy = False


@atexit.register
def _disconnect_egl_client():
    """At exit, with the plugin's goodbye on stderr."""
    global _egl_client
    pb = sys.modules.get('pybullet')
    with _lock:
        client, _egl_client = _egl_client, None
    if pb is None or client is None or _egl_pid != os.getpid():
        return
    with _stdout_to_stderr():
        try:
            pb.disconnect(physicsClientId=client)
        except pb.error:
            pass


def _tell(text):
    with _lock:
        if text in _told:
            return
        _told.add(text)
    print(f'eyehand_sim: {text}', file=sys.stderr, flush=True)


def connect(renderer=None, gui=False):
    """(renderer, client) of a new World: 'egl' with a client from :func:`egl_client`, or 'tiny' with a fresh
    PyBullet client (GUI with ``gui``); ``renderer`` as :func:`renderer_choice` takes it. 'auto' falls back to
    TinyRenderer where EGL is not available, 'egl' raises RuntimeError there. Which one is said once on stderr."""
    import pybullet as pb
    choice = renderer_choice(renderer)
    if gui and choice == 'egl':
        raise ValueError("renderer 'egl' is for headless worlds: a GUI world renders with TinyRenderer")
    if choice != 'tiny' and not gui:
        try:
            client = egl_client()
        except RuntimeError as exc:
            if choice == 'egl':
                raise
            why = str(exc).rstrip('.')
            _tell(f'{why}; TinyRenderer for this World' if isinstance(exc, EGLBusy)
                  else f'{why}; rendering with TinyRenderer')
        else:
            _tell(f'rendering with EGL ({probe_egl()[1]})')
            return 'egl', client
    else:
        _tell('rendering with TinyRenderer' + (' (the GUI world)' if gui else " (renderer 'tiny')"))
    client = pb.connect(pb.GUI if gui else pb.DIRECT)
    if client < 0:
        raise RuntimeError('could not start a PyBullet client' + (' with a GUI (is there a display?)' if gui else ''))
    return 'tiny', client


def disconnect(renderer, client):
    """The end of a World's client from :func:`connect`."""
    import pybullet as pb
    if renderer == 'egl':
        release_egl_client(client)
        return
    try:
        pb.disconnect(physicsClientId=client)
    except pb.error:
        pass


class RenderError(RuntimeError):
    """The render process failed or is gone."""


class RenderProcess:
    """A replica of ``world`` that renders :meth:`request`\\ ed frames while the caller goes on.

    ``renderer`` is the replica's (as :func:`connect` takes it; None: the world's own). One frame is in flight at
    a time: ``request(token, eyes, world.pose())``
    sends a snapshot of the world's pose; ``result()`` returns ``(token, {eye: rgb})``
    once it is back (None before), ``wait()`` blocks for it.
    """

    def __init__(self, world, renderer=None):
        ours, theirs = socket.socketpair()
        width, height = world.head.width, world.head.height
        robot = 'ideal' if world.robot.is_ideal else str(world.robot.seed)
        if renderer is None:    # the world's own; a GUI world's replica is headless: EGL where it loads
            renderer = 'auto' if world.gui else world.renderer
        renderer = renderer_choice(renderer)
        try:
            self.process = subprocess.Popen(
                [sys.executable, '-m', 'eyehand_sim.render_replica', str(theirs.fileno()), str(width), str(height), robot,
                 renderer],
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


def probe_main():
    """``python -m eyehand_sim.renderer --probe-egl``: load the eglRenderer plugin and check a test image; the
    verdict as the last line 'eyehand-egl-probe: ok' (exit code 0) or 'eyehand-egl-probe: <why not>'."""
    import pybullet as pb
    try:
        client = pb.connect(pb.DIRECT)
        if pb.loadPlugin(egl_plugin_path(), '_eglRendererPlugin', physicsClientId=client) < 0:
            raise RuntimeError('pb.loadPlugin of the eglRenderer plugin failed')
        _check_egl_image(pb, client)
        verdict, code = 'ok', 0
    except Exception as exc:
        verdict, code = str(exc), 1
    ctypes.CDLL(None).fflush(None)     # the plugin's own lines (GL_RENDERER=...) first
    print(f'eyehand-egl-probe: {verdict}', flush=True)
    os._exit(code)     # no teardown: the verdict is out


def check_main():
    """``python -m eyehand_sim.renderer --check``: which renderer 'auto' takes here, and why; exit code 0 when EGL
    works, 1 when not."""
    ok, what = probe_egl()
    hint = egl_packages_hint()
    print(f'eglRenderer plugin: {egl_plugin_path() or "none in this PyBullet"}')
    print(f'EGL: {"works" if ok else "does not work"}: {what}')
    print(f'Debian packages: {hint or "libegl1, libgl1, libegl-mesa0, libgl1-mesa-dri all there"}')
    print(f'renderer \'auto\' takes: {"egl" if ok else "tiny"} ({RENDERER_ENV}={os.environ.get(RENDERER_ENV, "")!r})')
    return 0 if ok else 1


def main():
    if sys.argv[1:2] == ['--probe-egl']:
        probe_main()
    if sys.argv[1:2] == ['--check']:
        sys.exit(check_main())
    sys.exit('usage: python -m eyehand_sim.renderer --check | --probe-egl '
             '(the render process itself is python -m eyehand_sim.render_replica)')


if __name__ == '__main__':
    main()
