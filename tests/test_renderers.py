"""PyBullet's EGL renderer plugin and TinyRenderer (eyehand_sim.renderer): the choice (World(renderer=...),
$EYEHAND_RENDERER), EGL in one process with several worlds and scene resets, and the colour vision on both: the
colour-gated blob centroids of the same scenes agree within BLOB_TOLERANCE_PX and the red brick is found in both.

The EGL half skips only where this PyBullet was built without the eglRenderer plugin; a plugin that is there but
does not load or renders nonsense fails (on these machines it loads: Mesa's llvmpipe, no GPU)."""
import os
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pybullet as pb
import pytest

from eyehand_common.seeds import generator
from eyehand_foveation.reidentification import TargetVision
from eyehand_foveation.salience import ColourGate, blobs
from eyehand_sim import renderer as rendering
from eyehand_sim.camera_model import EYES
from eyehand_sim.renderer import RenderProcess, egl_plugin_path, renderer_choice
from eyehand_sim.true_robot import Lighting, TrueRobot
from eyehand_sim.world import World

needs_egl = pytest.mark.skipif(egl_plugin_path() is None,
                               reason='this PyBullet was built without the eglRenderer plugin (no eglRenderer module)')

# Measured on the scenes of test_colour_vision_agrees_on_both_renderers (robots ideal and 3, scenes 3, 7, 11, 19,
# three gazes, both eyes): 1,195 blobs of 20 px or more away from the border, every one found in both; centroids
# 0.43 px apart at most (p99 0.27, median 0); EGL's area over TinyRenderer's 0.979-1.107 (p5-p95 0.992-1.027; the
# extremes on the true robot's noisy images); the brick's stereo target 0.29 px apart at most. The bounds a little
# above:
BLOB_TOLERANCE_PX = 0.5
AREA_TOLERANCE = 0.12
MIN_AREA = 20
SCENES = (3, 7, 11, 19)


def test_the_choice_comes_from_the_argument_or_the_environment(monkeypatch):
    monkeypatch.delenv(rendering.RENDERER_ENV, raising=False)
    assert renderer_choice() == 'tiny'               # the default: faster at 320 x 240 on software Mesa
    monkeypatch.setenv(rendering.RENDERER_ENV, ' EGL ')
    assert renderer_choice() == 'egl'
    assert renderer_choice('tiny') == 'tiny'        # the argument first
    monkeypatch.setenv(rendering.RENDERER_ENV, 'opengl')
    with pytest.raises(ValueError, match="EYEHAND_RENDERER 'opengl' rejected: expected one of auto, egl, tiny"):
        renderer_choice()
    with pytest.raises(ValueError, match="renderer 'gl' rejected"):
        World(seed=0, num_objects=0, renderer='gl')
    monkeypatch.setenv(rendering.RENDERER_ENV, 'tiny')
    with World(seed=0, num_objects=0) as world:
        assert world.renderer == 'tiny'
    with pytest.raises(ValueError, match='headless'):
        rendering.connect('egl', gui=True)


def test_missing_debian_packages_are_named(monkeypatch):
    real = rendering.ctypes.CDLL

    def no_egl(name, *args, **kwargs):
        if name == 'libEGL.so.1':
            raise OSError(f'{name}: cannot open shared object file')
        return real(name, *args, **kwargs)
    monkeypatch.setattr(rendering.ctypes, 'CDLL', no_egl)
    missing = dict(rendering.egl_missing_packages())
    assert missing.get('libEGL.so.1') == 'libegl1'
    assert 'apt-get install libegl1' in rendering.egl_packages_hint()


def test_a_failed_probe_falls_back_to_tinyrenderer_or_refuses_egl(monkeypatch):
    monkeypatch.setattr(rendering, '_probe', (False, 'no EGL here (test)'))
    assert rendering.connect('auto')[0] == 'tiny'
    with pytest.raises(RuntimeError, match=r'EGL rendering is not available: no EGL here \(test\)'):
        World(seed=0, num_objects=0, renderer='egl')


@needs_egl
def test_auto_takes_egl_where_it_loads(monkeypatch):
    monkeypatch.setenv(rendering.RENDERER_ENV, 'auto')
    ok, what = rendering.probe_egl()
    assert ok, f'the eglRenderer plugin is there but EGL does not work: {what} ({rendering.egl_packages_hint()})'
    with World(seed=0, num_objects=0) as world:
        assert world.renderer == 'egl'
    assert os.environ[rendering.EGL_PROBE_ENV].startswith('ok: ')    # the verdict, for child processes


@needs_egl
def test_one_egl_world_at_a_time_survives_resets_and_keeps_stdout_clean():
    """In a child process (a plugin that crashes must not take pytest with it): two clients with the plugin in one
    process draw into each other's images, so a second World while the first has EGL gets TinyRenderer ('auto') or
    is refused ('egl'); a closed World's client, reset, serves the next World."""
    code = textwrap.dedent('''
        import numpy as np
        from eyehand_sim.renderer import EGLBusy
        from eyehand_sim.world import World
        from eyehand_foveation.salience import ColourGate, blobs
        gate = ColourGate()
        a = World(seed=3, num_objects=30, renderer='egl')
        first = a.render('left')
        b = World(seed=4, num_objects=0, renderer='auto')
        assert b.renderer == 'tiny', b.renderer
        try:
            World(seed=4, num_objects=0, renderer='egl')
            raise AssertionError('a second EGL world')
        except EGLBusy:
            pass
        b.render('left'); b.close()
        assert np.array_equal(a.render('left'), first)
        a.reset(5)                                  # the plugin survives resetSimulation
        assert blobs(gate.salience(a.render('left'), 'red'))[0], 'no brick after a reset'
        client, fifth = a.client, a.render('left')
        a.close()
        c = World(seed=5, num_objects=30)          # a's client, reset
        assert c.renderer == 'egl' and c.client == client
        assert np.array_equal(c.render('left'), fifth)
        c.close()
        print('done', flush=True)
    ''')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, EYEHAND_RENDERER='auto'))
    assert proc.returncode == 0, f'exit code {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}'
    assert proc.stdout == 'done\n', proc.stdout       # the plugin's chatter went to stderr
    assert 'eyehand_sim: rendering with EGL' in proc.stderr
    assert 'one World of a process at a time' in proc.stderr and 'TinyRenderer for this World' in proc.stderr


@needs_egl
def test_an_egl_world_draws_only_in_its_gl_contexts_thread():
    """Shapes made from another thread never reach EGL's GL context (the images show the old scene), so that is
    refused; a World made in another thread gets TinyRenderer."""
    with World(seed=3, num_objects=0, renderer='egl') as world:
        world.render('left')
        out = {}

        def elsewhere():
            world.reset(4)
            try:
                world.render('left')
            except RuntimeError as exc:
                out['error'] = str(exc)
            with World(seed=3, num_objects=0) as other:
                out['renderer'] = other.renderer
                other.render('left')
        thread = threading.Thread(target=elsewhere)
        thread.start()
        thread.join()
        assert 'thread that made the EGL client' in out['error']
        assert out['renderer'] == 'tiny'
        with pytest.raises(RuntimeError, match='thread that made the EGL client'):
            world.render('left')         # its scene was built in the other thread
        world.reset(4)
        world.render('left')


def _worlds(robot):
    worlds = {r: World(seed=SCENES[0], num_objects=30, renderer=r, robot=TrueRobot.parse(robot))
              for r in ('tiny', 'egl')}
    assert [w.renderer for w in worlds.values()] == ['tiny', 'egl']
    return worlds


def _views(worlds):
    """(scene, view, {renderer: (left, right)}) of every scene and gaze: the start, at the brick, at a corner."""
    for scene in SCENES:
        for w in worlds.values():
            w.reset(scene)
        brick = worlds['tiny'].brick_pose()[0]
        for view, point in (('start', None), ('brick', (brick[0], brick[1], 0.012)), ('corner', (0.15, 0.2, 0.0))):
            for w in worlds.values():
                if point is not None:
                    w.set_pan_tilt(*w.head.gaze_at(point)[:2])
            yield scene, view, {r: w.render_stereo() for r, w in worlds.items()}


@needs_egl
@pytest.mark.parametrize('robot', ['ideal', '3'])
def test_colour_vision_agrees_on_both_renderers(robot):
    gate = ColourGate()
    vision = TargetVision(gate)
    worlds = _worlds(robot)
    distances, areas, bricks = [], [], 0
    try:
        for scene, view, images in _views(worlds):
            for e, eye in enumerate(EYES):
                tiny, egl = images['tiny'][e], images['egl'][e]
                for colour in gate.colours:
                    found_egl = blobs(gate.salience(egl, colour))[0]
                    for b in blobs(gate.salience(tiny, colour))[0]:
                        x0, y0, w, h = b.bbox
                        if b.area < MIN_AREA or x0 == 0 or y0 == 0 or x0 + w >= tiny.shape[1] or y0 + h >= tiny.shape[0]:
                            continue     # small or cut by the border: its centroid moves with a pixel's coverage
                        where = f'robot {robot}, scene {scene}, {view}, {eye}, {colour} blob of {b.area} px'
                        assert found_egl, f'{where}: none in the EGL image'
                        n = min(found_egl, key=lambda c: np.hypot(c.x - b.x, c.y - b.y))
                        distances.append(np.hypot(n.x - b.x, n.y - b.y))
                        areas.append(n.area / b.area)
                        assert distances[-1] < BLOB_TOLERANCE_PX, f'{where}: {distances[-1]:.2f} px apart'
                        assert abs(areas[-1] - 1.0) < AREA_TOLERANCE, f'{where}: EGL area {n.area}'
            # the red brick, as the foveation controller selects it
            targets = {}
            for r, (left, right) in images.items():
                try:
                    targets[r] = vision.select(left, right, 'red')
                except Exception as exc:      # TargetNotFound: the brick is out of view (the corner gaze)
                    targets[r] = exc
            found = [not isinstance(t, Exception) for t in targets.values()]
            assert found[0] == found[1], (robot, scene, view, targets)
            if view != 'corner':
                assert all(found), (robot, scene, view, targets)
            if all(found):
                bricks += 1
                for side in ('left', 'right'):
                    d = np.abs(getattr(targets['tiny'], side) - getattr(targets['egl'], side)).max()
                    assert d < BLOB_TOLERANCE_PX, (robot, scene, view, side, d)
    finally:
        for w in worlds.values():
            w.close()
    assert len(distances) >= 200 and bricks >= 2 * len(SCENES)
    print(f'robot {robot}: {len(distances)} blobs, centroids {np.max(distances):.2f} px apart at most, areas '
          f'{np.min(areas):.3f}-{np.max(areas):.3f}; brick in {bricks} views')


@needs_egl
@pytest.mark.parametrize('robot', ['ideal', '0'])
def test_egl_centroids_lie_on_the_true_cameras_projections(robot):
    """config.EGL_RENDERER_SAMPLE_OFFSET: OpenGL samples pixel centres (TinyRenderer's offset would put every
    centroid half a pixel off)."""
    with World(seed=1, num_objects=0, robot=TrueRobot.parse(robot), renderer='egl') as world:
        shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.008, rgbaColor=[1, 1, 0, 1], physicsClientId=world.client)
        marker = pb.createMultiBody(0, -1, shape, physicsClientId=world.client)
        rng = generator(7, 'test')
        errors = []
        for k in range(16):
            point = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.08])
            pb.resetBasePositionAndOrientation(marker, point.tolist(), [0, 0, 0, 1], physicsClientId=world.client)
            pan, tilt = world.set_pan_tilt(*world.head.gaze_at(point + rng.uniform(-0.15, 0.15, 3) * [1, 1, 0])[:2])
            eye = EYES[k % 2]
            _, seg = world.render(eye, segmentation=True)
            rows, cols = np.nonzero(seg == marker)
            assert len(rows) >= 4
            assert not (seg == world.head_id).any()      # the head is out of sight, in the mask too
            uv = world.true_head.project(point[None], pan, tilt, eye)[0][0]
            errors.append(np.array([cols.mean() + 0.5, rows.mean() + 0.5]) - uv)
    errors = np.array(errors)
    assert np.abs(errors).max() < 0.5, errors
    assert (np.abs(errors.mean(axis=0)) < 0.15).all(), errors.mean(axis=0)


@needs_egl
def test_a_true_robots_lighting_takes_effect_on_egl():
    """The scene's light direction goes to the plugin (which honours lightDirection), the gain and the noise are
    applied to its image as to TinyRenderer's."""
    with World(seed=3, num_objects=30, robot=TrueRobot.draw(3), renderer='egl') as world:
        lighting = world.lighting
        assert lighting is not None
        base = world.render('left').astype(float)
        world.lighting = Lighting(lighting.gain, (-lighting.direction[0], -lighting.direction[1],
                                                  lighting.direction[2]))
        turned = world.render('left').astype(float)
        world.lighting = Lighting(lighting.gain * 0.8, lighting.direction)
        darker = world.render('left').astype(float)
        world.lighting = lighting
    assert np.abs(turned - base).mean() > 2.0        # another light direction shades the objects otherwise
    ratio = darker.mean() / base.mean()
    assert 0.77 < ratio < 0.83, ratio


@needs_egl
@pytest.mark.processes
@pytest.mark.parametrize('renderer', ['tiny', 'egl'])
def test_the_render_process_renders_with_its_worlds_renderer(renderer):
    with World(seed=3, num_objects=30, renderer=renderer) as world:
        process = RenderProcess(world)
        try:
            world.set_pan_tilt(0.1, 0.9)
            process.request('frame', EYES, world.pose())
            _, images = process.wait()
            for eye in EYES:
                np.testing.assert_array_equal(images[eye], world.render(eye))
        finally:
            process.close()


@needs_egl
@pytest.mark.processes
def test_the_render_process_takes_a_renderer_of_its_own():
    """sim_node's own world never renders: it can be TinyRenderer's while its render process draws with EGL."""
    with World(seed=3, num_objects=30, renderer='tiny') as world, \
            World(seed=3, num_objects=30, renderer='egl') as egl:
        process = RenderProcess(world, renderer='egl')
        try:
            world.set_pan_tilt(-0.2, 0.8)
            process.request('frame', EYES, world.pose())
            _, images = process.wait()
            egl.set_pose(world.pose())
            for eye in EYES:
                np.testing.assert_array_equal(images[eye], egl.render(eye))
        finally:
            process.close()
