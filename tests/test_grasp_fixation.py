"""The foveation controller's estimate of the exact fixation (eyehand_grasp.fixation)."""
import types

import numpy as np
import pytest

from eyehand_grasp.fixation import controller_fixation, with_gaze_input


class _LinearController:
    """A stand-in foveation controller: the saccade that centres a target k rad per px off the centre."""

    def __init__(self, k=0.002, centre=(128.0, 96.0)):
        self.k = k
        self.vergence_geometry_ = types.SimpleNamespace(centre=centre)
        self.calls = []

    def saccade(self, pan, tilt, vergence, x_left, x_right, y_left, y_right):
        self.calls.append((pan, tilt, vergence, x_left, x_right, y_left, y_right))
        cx, cy = self.vergence_geometry_.centre
        x = 0.5 * (np.asarray(x_left) + np.asarray(x_right)) - cx
        y = 0.5 * (np.asarray(y_left) + np.asarray(y_right)) - cy
        return -self.k * x, self.k * y, np.zeros_like(x)


def test_the_estimate_is_the_reported_gaze_plus_the_controllers_next_saccade():
    c = _LinearController()
    pan_tilt = np.array([[0.1, -0.5], [0.3, -0.7]])
    offset = np.array([[4.0, -2.0, 6.0, -2.0], [0.0, 0.0, 0.0, 0.0]])   # x left, y left, x right, y right
    est = controller_fixation(c, pan_tilt, np.array([0.05, 0.06]), offset)
    assert np.allclose(est, [[0.1 - 0.002 * 5.0, -0.5 - 0.002 * 2.0], [0.3, -0.7]])
    # the controller got the coordinates of the input images (centre added back) and the vergence
    pan, tilt, vergence, xl, xr, yl, yr = c.calls[0]
    assert np.allclose(xl, [132.0, 128.0]) and np.allclose(xr, [134.0, 128.0])
    assert np.allclose(yl, [94.0, 96.0]) and np.allclose(yr, [94.0, 96.0]) and np.allclose(vergence, [0.05, 0.06])


def test_with_gaze_input_replaces_pan_tilt_only_for_the_controller():
    c = _LinearController()
    data = {'pan_tilt': np.array([[0.1, -0.5]]), 'vergence': np.array([0.05]),
            'target_offset': np.array([[10.0, 0.0, 10.0, 0.0]]), 'shape': np.ones((1, 4))}
    assert with_gaze_input(data, 'reported') is data
    out = with_gaze_input(data, 'controller', c)
    assert np.allclose(out['pan_tilt'], [[0.08, -0.5]]) and np.allclose(out['reported_pan_tilt'], data['pan_tilt'])
    assert np.allclose(data['pan_tilt'], [[0.1, -0.5]])   # the caller's dict is unchanged
    with pytest.raises(ValueError, match='learned-gaze patterns'):
        with_gaze_input({'pan_tilt': data['pan_tilt']}, 'controller', c)
    with pytest.raises(ValueError, match='gaze_input'):
        with_gaze_input(data, 'exact', c)
    with pytest.raises(ValueError, match='foveation controller'):
        with_gaze_input(data, 'controller')
