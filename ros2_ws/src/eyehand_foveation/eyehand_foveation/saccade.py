"""The saccade loop (ROS-free): per observation locate the target, test the centre region and command
the next saccade.

The loop is the same whatever sees the target: an observer, fed what the caller has (a stereo pair for
:class:`ImageObserver`), returns the target's left and right camera-image positions or raises
:class:`~.reidentification.TargetNotFound`. ``foveation_node`` (images from topics), the harness's rendered
evaluation and learned gaze (images from the simulator in-process) feed it stereo pairs taken after the
head has settled; the harness's geometric evaluation feeds a world point to an observer that projects it.
"""
from dataclasses import dataclass, field

import numpy as np

from eyehand_description import config

from .reidentification import ROW_TOLERANCE_PX, UNCALIBRATED_ROW_TOLERANCE_PX, TargetNotFound, TargetVision
from .salience import check_image

# Foveating on before the recall (the "learned ways to be precise"): at the 0.25 % criterion the gaze
# stops up to about 1 deg off the target; the eye-arm model's x on robot 4 went from 3.69 to 3.28 mm at 0.1 %
PRECISE_REGION = 0.001
PRECISE_SACCADES = 3


def clip_gaze(pan, tilt):
    """(pan, tilt) clipped to the head's joint limits."""
    return np.clip(pan, *config.PAN_LIMITS), np.clip(tilt, *config.TILT_LIMITS)


def controller_vision(controller, max_row_difference_px=ROW_TOLERANCE_PX, **search):
    """The TargetVision of the cameras ``controller`` learned on: its partners on the rows of its learned
    vertical disparity, within ``max_row_difference_px``; a controller file without one (trained before it
    was learned) gets row-aligned cameras within UNCALIBRATED_ROW_TOLERANCE_PX at least."""
    vd = getattr(controller, 'vertical_disparity_', None)
    tolerance = max_row_difference_px if vd is not None else max(max_row_difference_px, UNCALIBRATED_ROW_TOLERANCE_PX)
    return TargetVision(vertical_disparity=vd, max_row_difference_px=tolerance, **search)


class ImageObserver:
    """The target in stereo pairs ``(left, right)`` of ``camera_size`` (width, height): selected in the first
    pair (the goal colour's most salient blob, or the one nearest a hint), re-identified by correlation in
    every later one, the search centred where the loop predicts the target."""

    def __init__(self, camera_size, vision=None):
        self.camera_size = tuple(int(v) for v in camera_size)
        self.vision = TargetVision() if vision is None else vision
        self.target = None

    def start(self, colour, hint_left=None):
        self.vision.gate.check_colour(colour)
        self.colour = colour
        self.hint_left = hint_left
        self.target = None
        self.previous = None

    def check(self, pair):
        """The pair as images of the camera's size; ValueError saying what is wrong with it."""
        W, H = self.camera_size
        left, right = pair
        return check_image(left, 'left image', (H, W)), check_image(right, 'right image', (H, W))

    def left_image(self, pair):
        return pair[0]

    def locate(self, pair, gaze, predicted):
        left, right = pair
        if self.target is None:
            self.target = self.vision.select(left, right, self.colour, self.hint_left)
        else:
            self.target = self.vision.reidentify(*self.previous, self.target, left, right, self.colour,
                                                 predicted=predicted)
        self.previous = pair
        return self.target.left, self.target.right


@dataclass
class SaccadeStep:
    done: bool
    success: bool = False
    command: tuple = None          # (pan, tilt) to execute next, absolute rad
    reason: str = ''
    result: dict = field(default_factory=dict)


class SaccadeLoop:
    """Foveation by ``controller`` of what ``observer`` sees (default: an :class:`ImageObserver` of the
    controller's camera images).

    An observer has ``start(colour, hint_left)``; ``check(observation)``, the observation fit for
    ``locate`` or ValueError; ``locate(observation, (pan, tilt, vergence), predicted)``, the target's
    (left_xy, right_xy) camera-image positions or TargetNotFound, ``predicted`` being where the loop
    expects them after its last saccade (None before the first); and ``left_image(observation)``, the left
    camera image or None, for the foveated image of the result.

    The centre test takes the target's rows rectified by the controller's learned vertical disparity
    (``in_centre_region``): cameras 6.6 px apart in row leave the target at least 3.3 px off each centre
    row, 2.2 px inside the 0.25% square's 5.5 (robot 4 failed 27 of 100 combined trials so, after 10
    saccades); rectified, the pair's mean row, which is the controller's input, must be there.

    ``precise_region`` (a smaller fraction; None: off) foveates on before the recall: once the target is in
    the centre region the loop goes on saccading, at most ``precise_saccades`` more and within
    ``max_saccades`` in all, until it is in the precise region too; it ends as a success whenever the target
    is in the centre region when those saccades are spent. The result's ``precise`` says whether it got
    there, ``region_saccades`` how many saccades reached the centre region first.
    """

    def __init__(self, controller, observer=None, region=0.0025, max_saccades=10, precise_region=None,
                 precise_saccades=PRECISE_SACCADES):
        self.controller = controller
        sv = controller.vergence_geometry_
        self.sv = sv
        self.observer = ImageObserver(sv.camera_size) if observer is None else observer
        self.region = region
        self.max_saccades = max_saccades
        sv.centre_region_half_side(region)
        if precise_region is not None:
            if not 0.0 < precise_region < region:
                raise ValueError(f'the precise region must be a fraction smaller than the centre region '
                                 f'({region:g}), got {precise_region!r}')
            sv.centre_region_half_side(precise_region)
        self.precise_region = precise_region
        self.precise_saccades = int(precise_saccades)
        self.vergence = float(np.mean(sv.vergence_range))
        self.vertical_disparity = getattr(controller, 'vertical_disparity_', None)
        self.colour = None
        self.saccades = None    # counted from start()

    def start(self, colour, vergence=None, hint_left=None):
        """Begin foveating the ``colour`` object (nearest ``hint_left`` in the left image, else the most salient)."""
        self.observer.start(colour, hint_left)
        self.colour = colour
        if vergence is not None:
            self.vergence = float(self.sv.clamp(vergence))
        self.saccades = 0
        self.region_saccades = None   # saccades when the target was first in the centre region
        self.precise = False
        self.target = None      # (left_xy, right_xy) camera-image positions at the last observation
        self.predicted = None
        self.history = []   # per observation: (pan, tilt, vergence, x_left, x_right, y_left, y_right)

    def in_centre_region(self, left_xy, right_xy, region=None):
        """True when the camera-image positions, rows rectified, lie in the centre region (or ``region``) of
        both input images at the current vergence."""
        if self.vertical_disparity is not None:
            left_xy, right_xy = self.vertical_disparity.rectify(left_xy, right_xy)
        return bool(self.sv.in_centre_region(left_xy, right_xy, self.vergence,
                                             self.region if region is None else region))

    def result(self, success, reason, left=None, pan=np.nan, tilt=np.nan):
        """The outcome as a dict (the fields of eyehand_msgs/FoveationResult plus the reason)."""
        coords = (np.full(2, np.nan), np.full(2, np.nan))
        if self.target is not None:
            xl, xr, yl, yr = self.sv.to_input(*self.target, self.vergence)
            coords = (np.array([xl, yl]), np.array([xr, yr]))
        foveated = None
        if left is not None:
            foveated = self.sv.crop(left, left, self.vergence)[0]
        return {'success': bool(success), 'saccade_count': int(self.saccades), 'goal_colour': self.colour,
                'centre_region': float(self.region), 'target_left': coords[0], 'target_right': coords[1],
                'pan': float(pan), 'tilt': float(tilt), 'vergence': float(self.vergence),
                'foveated_image': foveated, 'reason': reason, 'precise': bool(success and self.precise),
                'region_saccades': int(self.saccades if self.region_saccades is None else self.region_saccades)}

    def _done(self, success, reason, left=None, pan=np.nan, tilt=np.nan):
        return SaccadeStep(True, success, None, reason, self.result(success, reason, left, pan, tilt))

    def step(self, observation, pan, tilt):
        """One observation (for the image observer a stereo pair) taken at gaze (pan, tilt) after the head settled."""
        if self.saccades is None:
            raise RuntimeError('call start(colour) before step()')
        try:
            observation = self.observer.check(observation)
        except ValueError as exc:
            return self._done(False, str(exc))
        if not (np.isfinite(pan) and np.isfinite(tilt)):
            return self._done(False, f'gaze is not finite (pan {pan}, tilt {tilt})')
        left = self.observer.left_image(observation)
        try:
            self.target = self.observer.locate(observation, (pan, tilt, self.vergence), self.predicted)
        except TargetNotFound as exc:
            return self._done(False, str(exc), left, pan, tilt)
        xl, xr, yl, yr = self.sv.to_input(*self.target, self.vergence)
        self.history.append((float(pan), float(tilt), self.vergence, float(xl), float(xr), float(yl), float(yr)))
        inside = self.in_centre_region(*self.target)
        self.precise = self.precise_region is None or self.in_centre_region(*self.target, self.precise_region)
        if inside and self.region_saccades is None:
            self.region_saccades = self.saccades
        if inside and self.precise:
            return self._done(True, 'target in the centre region of both input images', left, pan, tilt)
        if inside and (self.saccades >= min(self.max_saccades, self.region_saccades + self.precise_saccades)):
            return self._done(True, f'target in the centre region of both input images, not in the precise region '
                                    f'after {self.saccades - self.region_saccades} more saccades', left, pan, tilt)
        if self.saccades >= self.max_saccades:
            return self._done(False, f'not foveated after {self.max_saccades} saccades', left, pan, tilt)
        dp, dt, dv = (float(v[0]) for v in self.controller.saccade(pan, tilt, self.vergence, xl, xr, yl, yr))
        new_pan, new_tilt = (float(v) for v in clip_gaze(pan + dp, tilt + dt))
        self.vergence = float(self.sv.clamp(self.vergence + dv))
        # Efference copy, the centre of the next correlation search: the controller learned this saccade as
        # the one that brings the target to the centre of both input images, so that is where it is expected.
        self.predicted = self.sv.input_centres(self.vergence)
        self.saccades += 1
        return SaccadeStep(False, command=(new_pan, new_tilt))
