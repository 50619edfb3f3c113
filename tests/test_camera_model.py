import math

import numpy as np
import pytest

from eyehand_common.seeds import generator
from eyehand_description import config
from eyehand_sim.camera_model import StereoHead, head_rotation


@pytest.fixture(scope='module')
def head():
    return StereoHead()


def test_intrinsics_follow_size_and_field_of_view(head):
    assert (head.width, head.height) == config.IMAGE_SIZE
    f = head.K[0, 0]
    assert math.isclose(2 * math.atan(head.width / 2 / f), config.HFOV)
    assert head.K[1, 1] == f and head.K[0, 2] == head.width / 2 and head.K[1, 2] == head.height / 2
    np.testing.assert_allclose(head.K_pixel_centre[:2, 2], [head.width / 2 - 0.5, head.height / 2 - 0.5])
    big = head.with_size(640, 480)
    assert math.isclose(big.K[0, 0], 2 * f) and math.isclose(big.vfov, head.vfov)
    with pytest.raises(ValueError, match='0 x 240'):
        StereoHead(0, 240)


def test_camera_pose_is_a_rigid_frame_looking_along_the_gaze(head):
    for pan, tilt in [(0.0, 0.0), (0.4, 0.7), (-1.2, -0.2)]:
        T = head.camera_pose(pan, tilt, 'left')
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert math.isclose(np.linalg.det(R), 1.0)
        gaze = [math.cos(pan) * math.cos(tilt), math.sin(pan) * math.cos(tilt), -math.sin(tilt)]
        np.testing.assert_allclose(R[:, 2], gaze, atol=1e-12)
        # left eye is on the head's +y side, baseline apart from the right one
        d = T[:3, 3] - head.camera_pose(pan, tilt, 'right')[:3, 3]
        np.testing.assert_allclose(d, config.STEREO_BASELINE * head_rotation(pan, tilt)[:, 1], atol=1e-12)
    # positive tilt looks down (REP 103: rotation about y)
    assert head.camera_pose(0.0, 0.5)[2, 2] < 0
    # image x is to the right: at pan 0 that is world -y
    np.testing.assert_allclose(head.camera_pose(0.0, 0.0)[:3, 0], [0, -1, 0], atol=1e-12)


def test_project_back_project_round_trip_vectorised_over_gaze(head):
    rng = generator(0, 'test')
    n, m = 50, 7
    pixels = rng.uniform([0, 0], [head.width, head.height], size=(n, 2))
    pans = rng.uniform(-1, 1, m)
    tilts = rng.uniform(0, 1.2, m)
    for eye in ('left', 'right'):
        origins, dirs = head.back_project(pixels, pans, tilts, eye)
        assert origins.shape == (m, n, 3) and dirs.shape == (m, n, 3)
        np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0)
        points = origins + rng.uniform(0.1, 3.0, (m, n, 1)) * dirs
        uv, front = head.project(points, pans, tilts, eye)
        assert front.all()
        np.testing.assert_allclose(uv, np.broadcast_to(pixels, uv.shape), atol=1e-9)
        # the batched call agrees with one call per gaze
        for k in range(m):
            uv_k, _ = head.project(points[k], pans[k], tilts[k], eye)
            np.testing.assert_allclose(uv[k], uv_k, atol=1e-12)


def test_points_behind_the_camera_are_masked(head):
    pan, tilt = 0.0, 0.0
    c = head.camera_centre(pan, tilt)
    pts = np.array([c + [1.0, 0.0, 0.0], c - [1.0, 0.0, 0.0]])
    uv, front = head.project(pts, pan, tilt)
    assert front.tolist() == [True, False]
    np.testing.assert_allclose(uv[0], [head.cx, head.cy])
    assert np.isnan(uv[1]).all()
    assert head.in_image(uv).tolist() == [True, False]
    with pytest.raises(ValueError, match=r'\(4, 2\)'):
        head.project(np.zeros((4, 2)), 0, 0)
    with pytest.raises(ValueError, match='eye'):
        head.project(pts, 0, 0, eye='centre')


def test_gaze_at_puts_the_point_on_the_cyclopean_axis(head):
    rng = generator(1, 'test')
    for point in rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 0.1], (20, 3)):
        pan, tilt, vergence = head.gaze_at(point)
        (ul, vl), = head.project(point[None], pan, tilt, 'left')[0]
        (ur, vr), = head.project(point[None], pan, tilt, 'right')[0]
        # symmetric about the image centre, on the middle row
        assert math.isclose(ul - head.cx, head.cx - ur, abs_tol=1e-9)
        assert ul > ur  # the left eye sees the point further right
        assert math.isclose(vl, head.cy, abs_tol=1e-9) and math.isclose(vr, head.cy, abs_tol=1e-9)
        distance = np.linalg.norm(point - head.pivot) - config.CAMERA_FORWARD_OFFSET
        assert math.isclose(vergence, 2 * math.atan(config.STEREO_BASELINE / 2 / distance), rel_tol=1e-9)
    pans, tilts, verg = head.gaze_at(rng.uniform(-0.4, 0.4, (5, 3)))
    assert pans.shape == tilts.shape == verg.shape == (5,)


def test_render_matrices_agree_with_pybullets_own(head):
    pb = pytest.importorskip('pybullet')
    pan, tilt = 0.3, 0.6
    T = head.camera_pose(pan, tilt)
    eye = T[:3, 3]
    view = pb.computeViewMatrix(eye.tolist(), (eye + T[:3, 2]).tolist(), (-T[:3, 1]).tolist())
    np.testing.assert_allclose(head.view_matrix(pan, tilt), view, atol=1e-6)
    proj = pb.computeProjectionMatrixFOV(math.degrees(head.vfov), head.width / head.height,
                                         config.NEAR_CLIP, config.FAR_CLIP)
    np.testing.assert_allclose(head.projection_matrix(), proj, atol=1e-6)


@pytest.mark.parametrize('size', [(320, 240), (640, 480)])
def test_rendered_centroids_match_projections_within_one_pixel(size):
    pb = pytest.importorskip('pybullet')
    head = StereoHead(*size)
    client = pb.connect(pb.DIRECT)
    try:
        shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.008, rgbaColor=[1, 0, 0, 1], physicsClientId=client)
        body = pb.createMultiBody(0, -1, shape, physicsClientId=client)
        projection = head.projection_matrix(sample_offset=config.TINY_RENDERER_SAMPLE_OFFSET)
        rng = generator(2, 'test')
        checked = 0
        errors = []
        for k in range(12):
            point = rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 0.08])
            pb.resetBasePositionAndOrientation(body, point.tolist(), [0, 0, 0, 1], physicsClientId=client)
            # several gaze angles: the point anywhere in the image, not only at its centre
            pan, tilt, _ = head.gaze_at(point + rng.uniform(-0.15, 0.15, 3) * [1, 1, 0])
            eye = ('left', 'right')[k % 2]
            _, _, _, _, seg = pb.getCameraImage(head.width, head.height, head.view_matrix(pan, tilt, eye), projection,
                                                renderer=pb.ER_TINY_RENDERER, physicsClientId=client)
            rows, cols = np.nonzero(np.reshape(seg, (head.height, head.width)) == body)
            uv, front = head.project(point[None], pan, tilt, eye)
            if not (front[0] and head.in_image(uv)[0]) or len(cols) < 4 or cols.min() == 0 or rows.min() == 0 \
                    or cols.max() == head.width - 1 or rows.max() == head.height - 1:
                continue
            centroid = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
            errors.append(centroid - uv[0])
            checked += 1
        assert checked >= 8
        errors = np.array(errors)
        assert np.abs(errors).max() < 1.0, errors
        assert (np.abs(errors.mean(axis=0)) < 0.2).all(), errors.mean(axis=0)  # no half-pixel bias either
    finally:
        pb.disconnect(client)


def test_a_calibrated_eye_turns_scales_and_shifts_its_image_as_its_calibration_says():
    from eyehand_sim.camera_model import EyeCalibration
    nominal = StereoHead()
    yaw = math.radians(0.5)
    turned = StereoHead(calibration={'left': EyeCalibration(rotation=(yaw, 0.0, 0.0))})
    pan, tilt = 0.1, 0.7
    T = nominal.camera_pose(pan, tilt, 'left')
    ahead = T[:3, 3] + 0.9 * T[:3, 2]                     # on the nominal left optical axis
    uv, _ = turned.project(ahead[None], pan, tilt, 'left')
    # positive yaw turns the line of sight right: a point straight ahead moves left by f tan(yaw)
    np.testing.assert_allclose(uv[0], [nominal.cx - nominal.focal_px * math.tan(yaw), nominal.cy], atol=1e-9)
    np.testing.assert_allclose(turned.project(ahead[None], pan, tilt, 'right')[0],
                               nominal.project(ahead[None], pan, tilt, 'right')[0])   # the other eye is nominal
    scaled = StereoHead(calibration={'left': EyeCalibration(focal_scale=1.02, principal_offset=(2.0, -1.5))})
    point = np.array([[0.1, 0.05, 0.0]])
    off = nominal.project(point, pan, tilt)[0][0] - [nominal.cx, nominal.cy]
    np.testing.assert_allclose(scaled.project(point, pan, tilt)[0][0], [nominal.cx + 2.0, nominal.cy - 1.5] + 1.02 * off)
    big = scaled.with_size(640, 480)
    assert big.intrinsics('left') == pytest.approx((2 * 1.02 * nominal.focal_px, 320 + 4.0, 240 - 3.0))
    assert big.intrinsics('right') == pytest.approx((2 * nominal.focal_px, 320.0, 240.0))
    # the render matrices follow: PyBullet's view matrix of the turned camera's pose
    T = turned.camera_pose(pan, tilt, 'left')
    view = pytest.importorskip('pybullet').computeViewMatrix(T[:3, 3].tolist(), (T[:3, 3] + T[:3, 2]).tolist(),
                                                             (-T[:3, 1]).tolist())
    np.testing.assert_allclose(turned.view_matrix(pan, tilt, 'left'), view, atol=1e-6)
    assert scaled.projection_matrix(eye='left') != scaled.projection_matrix() == nominal.projection_matrix()
    with pytest.raises(ValueError, match="'left' and 'right'"):
        StereoHead(calibration={'middle': EyeCalibration()})
