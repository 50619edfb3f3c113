"""The foveation controller's estimate of the exact fixation angles (learned, not geometric).

The learned gaze stops anywhere inside the centre region: at the 0.25 % criterion up to about 1 deg off
the target, and the target's remaining offset in the input images says how far. The trained foveation
controller is itself a learned model of "which head command would centre the target": its saccade for
the end of the foveation (pan, tilt, vergence and the target's coordinates in both input images, as the
saccade loop measured them) is the correction it would command next. Added to the reported pan/tilt it
is the controller's estimate of the angles that fixate the target exactly. It is never executed (no
backlash, no motor error) and no camera or kinematic model is used: only the controller's own weights.

``--gaze-input controller`` (eval_grasp, train_grasp) gives the eye-arm model these angles as pan and
tilt in place of the reported ones; 'reported' (the default) is the paper's Discussion as written.
"""
import numpy as np

GAZE_INPUTS = ('reported', 'controller')


def controller_fixation(controller, pan_tilt, vergence, target_offset):
    """(n, 2) pan/tilt the fitted FoveationController ``controller`` would fixate: the reported (n, 2)
    ``pan_tilt`` plus its saccade for the target at ``target_offset`` ((n, 4): x left, y left, x right,
    y right, input-image px from the centre) at ``vergence`` ((n,) rad)."""
    pan_tilt = np.atleast_2d(np.asarray(pan_tilt, dtype=float))
    offset = np.atleast_2d(np.asarray(target_offset, dtype=float))
    vergence = np.broadcast_to(np.asarray(vergence, dtype=float).ravel(), (len(pan_tilt),))
    if pan_tilt.shape[1] != 2 or offset.shape != (len(pan_tilt), 4):
        raise ValueError(f'expected (n, 2) pan/tilt and (n, 4) target offsets, got {pan_tilt.shape} and '
                         f'{offset.shape}')
    cx, cy = controller.vergence_geometry_.centre
    dp, dt, _ = controller.saccade(pan_tilt[:, 0], pan_tilt[:, 1], vergence, offset[:, 0] + cx, offset[:, 2] + cx,
                                   offset[:, 1] + cy, offset[:, 3] + cy)
    return pan_tilt + np.stack([dp, dt], axis=1)


def with_gaze_input(data, gaze_input, controller=None):
    """The patterns ``data`` with pan/tilt from ``gaze_input``: the same dict for 'reported', a copy whose
    'pan_tilt' is :func:`controller_fixation` (the reported ones kept as 'reported_pan_tilt') for
    'controller' (learned-gaze patterns only: they hold the end of the foveation)."""
    if gaze_input not in GAZE_INPUTS:
        raise ValueError(f'gaze_input must be one of {GAZE_INPUTS}, got {gaze_input!r}')
    if gaze_input == 'reported':
        return data
    if 'target_offset' not in data or 'vergence' not in data:
        raise ValueError("--gaze-input controller needs learned-gaze patterns (gaze 'learned' stores the end of "
                         "the foveation); these patterns have none")
    if controller is None:
        raise ValueError('--gaze-input controller needs the foveation controller that made the patterns')
    out = dict(data)
    out['reported_pan_tilt'] = np.asarray(data['pan_tilt'], dtype=float)
    out['pan_tilt'] = controller_fixation(controller, data['pan_tilt'], data['vergence'], data['target_offset'])
    return out
