"""The learned gaze of the eye-arm collection: the robot's trained foveation controller foveates the brick with
eyehand_foveation's saccade loop, on the true robot of a World (the paper's Discussion: "we could use the
pre-trained foveation controller to produce these values")."""
import numpy as np

BRICK_COLOUR = 'red'
FOVEATION_REGION = 0.0025      # the paper's tighter criterion
MAX_SACCADES = 10


class LearnedGaze:
    """The trained foveation controller foveates the brick on the robot of ``world``.

    eyehand_foveation's saccade loop decides (select the goal-coloured blob, re-identify it after each
    saccade, stop inside the centre region of both input images, at most ``max_saccades``); this class only
    moves the head and takes the pictures: a saccade is a command through the head's backlash and motor
    error (``command_pan_tilt``, the joint then put at its target: the head at rest), a stereo pair is
    rendered by the true cameras and given to the loop with the encoders' pan/tilt.
    """

    def __init__(self, world, controller, start, region=FOVEATION_REGION, max_saccades=MAX_SACCADES,
                 vision=None, colour=BRICK_COLOUR, precise_region=None):
        from eyehand_foveation.saccade import controller_vision
        self.size = tuple(int(v) for v in controller.vergence_geometry_.camera_size)
        self.world = world
        self.controller = controller
        self.start = tuple(float(v) for v in start)
        self.region = region
        self.precise_region = precise_region
        self.max_saccades = max_saccades
        self.vision = controller_vision(controller) if vision is None else vision
        self.colour = colour

    def foveate(self):
        """(the loop's result dict, the left image at the end); result['success'] False with its reason
        when the brick was not foveated."""
        from eyehand_foveation.saccade import ImageObserver, SaccadeLoop
        loop = SaccadeLoop(self.controller, ImageObserver(self.size, self.vision), self.region, self.max_saccades,
                           self.precise_region)
        loop.start(self.colour)
        self.world.saccade_to(*self.start)
        while True:
            pan, tilt = self.world.reported_pan_tilt()
            left, right = self.world.render_stereo(self.size)
            step = loop.step((left, right), pan, tilt)
            if step.done:
                return step.result, left
            self.world.saccade_to(*step.command)

    def target_offset(self, result):
        """(x left, y left, x right, y right) of the target in the input images, px from their centre."""
        cx, cy = self.controller.vergence_geometry_.centre
        (xl, yl), (xr, yr) = result['target_left'], result['target_right']
        return np.array([xl - cx, yl - cy, xr - cx, yr - cy], dtype=float)
