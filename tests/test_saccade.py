"""The saccade loop with a scripted observer and controller: its answers are known."""
import numpy as np
import pytest

from eyehand_foveation.reidentification import TargetNotFound
from eyehand_foveation.saccade import SaccadeLoop
from eyehand_foveation.vergence import SoftwareVergence

SV = SoftwareVergence((320, 240), 277.0, 160.0, 120.0, (256, 192))
STEP = (0.01, -0.02, 0.003)    # the scripted controller's saccade (pan, tilt, vergence), rad


class Controller:
    vergence_geometry_ = SV

    def __init__(self):
        self.inputs = []

    def saccade(self, pan, tilt, vergence, xl, xr, yl, yr):
        self.inputs.append((pan, tilt, vergence, xl, xr, yl, yr))
        return tuple(np.array([v]) for v in STEP)


def centred(vergence):
    """Camera-image positions (left, right) of a target at the centre of both input images."""
    x0l, x0r, y0 = SV.origins(vergence)
    w, h = SV.input_size
    return np.array([x0l + w / 2, y0 + h / 2]), np.array([x0r + w / 2, y0 + h / 2])


class Observer:
    """Answers from a script: per observation an offset (px) of the target from the input images' centre,
    or an exception to raise."""

    def __init__(self, script):
        self.script = list(script)
        self.calls = []

    def start(self, colour, hint_left=None):
        self.started = (colour, hint_left)

    def check(self, observation):
        if observation == 'malformed':
            raise ValueError('a malformed observation')
        return observation

    def left_image(self, observation):
        return None

    def locate(self, observation, gaze, predicted):
        self.calls.append((observation, gaze, predicted))
        answer = self.script.pop(0)
        if isinstance(answer, Exception):
            raise answer
        left, right = centred(gaze[2])
        return left + answer, right + answer


def run(loop, observations=None, pan=0.1, tilt=0.7):
    steps, commands = [], []
    for i in range(100):
        step = loop.step(i if observations is None else observations[i], pan, tilt)
        steps.append(step)
        if step.done:
            return step, commands
        commands.append(step.command)
        pan, tilt = step.command
    raise AssertionError('the loop did not end')


OFF = (30.0, -12.0)
ON = (1.0, -1.0)


@pytest.mark.parametrize('k', [0, 1, 4])
def test_success_after_k_saccades(k):
    controller, observer = Controller(), Observer([OFF] * k + [ON])
    loop = SaccadeLoop(controller, observer, region=0.0025, max_saccades=10)
    loop.start('yellow', vergence=0.1, hint_left=(5.0, 6.0))
    step, commands = run(loop)
    assert observer.started == ('yellow', (5.0, 6.0))
    assert step.success and step.result['saccade_count'] == k
    assert step.reason == 'target in the centre region of both input images'
    assert len(loop.history) == k + 1 and len(controller.inputs) == k
    np.testing.assert_allclose(commands, [(0.1 + STEP[0] * (i + 1), 0.7 + STEP[1] * (i + 1)) for i in range(k)])
    assert loop.vergence == pytest.approx(0.1 + STEP[2] * k)
    # the controller is given the target in the input images at the vergence of its observation
    for (_, _, verg, xl, xr, yl, yr), (_, gaze, _) in zip(controller.inputs, observer.calls):
        assert verg == gaze[2]
        np.testing.assert_allclose([xl - 128, xr - 128, yl - 96, yr - 96], [OFF[0], OFF[0], OFF[1], OFF[1]])
    np.testing.assert_allclose(step.result['target_left'], [128 + ON[0], 96 + ON[1]])
    # the efference copy: after a saccade the target is expected at the centre of both input images
    assert observer.calls[0][2] is None
    for _, gaze, predicted in observer.calls[1:]:
        np.testing.assert_allclose(predicted, centred(gaze[2]))


def test_failure_after_max_saccades():
    observer = Observer([OFF] * 4)
    loop = SaccadeLoop(Controller(), observer, region=0.01, max_saccades=3)
    loop.start('red')
    step, commands = run(loop)
    assert not step.success and step.result['saccade_count'] == 3 and len(commands) == 3
    assert step.reason == 'not foveated after 3 saccades'
    assert len(observer.calls) == 4 and not observer.script


def test_target_not_found_ends_the_loop_with_its_reason():
    loop = SaccadeLoop(Controller(), Observer([OFF, OFF, TargetNotFound('the red target was lost')]))
    loop.start('red')
    step, _ = run(loop)
    assert not step.success and step.result['saccade_count'] == 2
    assert step.reason == step.result['reason'] == 'the red target was lost'


def test_a_malformed_observation_or_gaze_ends_the_loop_saying_so():
    loop = SaccadeLoop(Controller(), Observer([OFF]))
    loop.start('red')
    step = loop.step('malformed', 0.1, 0.7)
    assert step.done and not step.success and step.reason == 'a malformed observation'
    loop.start('red')
    step = loop.step(0, float('nan'), 0.7)
    assert step.done and 'gaze is not finite' in step.reason


def test_step_before_start_is_refused():
    with pytest.raises(RuntimeError, match='start'):
        SaccadeLoop(Controller(), Observer([ON])).step(0, 0.1, 0.7)


def test_the_default_observer_reads_images_of_the_camera_size():
    loop = SaccadeLoop(Controller())
    loop.start('red')
    step = loop.step((np.zeros((240, 320, 3), np.uint8), np.zeros((100, 320, 3), np.uint8)), 0.1, 0.7)
    assert step.done and step.reason == 'right image: got 320 x 100 pixels, expected 320 x 240'
    loop.start('red')
    step = loop.step((np.zeros((240, 320, 3), np.uint8),) * 2, 0.1, 0.7)
    assert step.done and step.reason == 'no red object in view' and step.result['foveated_image'].shape == (192, 256, 3)
    with pytest.raises(ValueError, match='unknown colour'):
        loop.start('no such colour')


class RowsApart(Observer):
    """The right camera sees every row ``dy`` px lower than the left; the script's offsets are the pair's mean."""

    def __init__(self, script, dy):
        super().__init__(script)
        self.dy = dy

    def locate(self, observation, gaze, predicted):
        left, right = super().locate(observation, gaze, predicted)
        return left - (0, self.dy / 2), right + (0, self.dy / 2)


def test_the_centre_test_takes_the_rows_rectified_by_the_learned_vertical_disparity():
    from eyehand_foveation.reidentification import VerticalDisparity
    vd = VerticalDisparity()
    vd.coef_, vd.scale_ = np.array([-8.0, 0, 0, 0, 0, 0]), 0.3   # rows 8 px apart: 4 px off each image's centre
    # the pair's mean row 2 px off the centre: inside the 0.25% square (5.5 px) rectified, outside as measured
    for disparity, success in ((None, False), (vd, True)):
        controller = Controller()
        controller.vertical_disparity_ = disparity
        loop = SaccadeLoop(controller, RowsApart([(1.0, 2.0)] * 3, -8.0), region=0.0025, max_saccades=2)
        loop.start('red')
        step, _ = run(loop)
        assert step.success == success, disparity
    left, right = vd.rectify(np.array([100.0, 50.0]), np.array([80.0, 42.0]))
    np.testing.assert_allclose([left, right], [[100.0, 46.0], [80.0, 46.0]])


NEAR = (4.5, -2.0)   # inside the 0.25 % square (5.5 px half side), outside the 0.1 % one (3.5 px)


def test_the_precise_region_foveates_on_and_succeeds_in_the_centre_region_all_the_same():
    loop = SaccadeLoop(Controller(), Observer([OFF, NEAR, NEAR, ON]), region=0.0025, precise_region=0.001)
    loop.start('red')
    step, _ = run(loop)
    assert step.success and step.result['precise'] and step.result['saccade_count'] == 3
    assert step.result['region_saccades'] == 1
    # not there after precise_saccades more: a success in the centre region
    loop = SaccadeLoop(Controller(), Observer([OFF] + [NEAR] * 9), region=0.0025, precise_region=0.001,
                       precise_saccades=2)
    loop.start('red')
    step, _ = run(loop)
    assert step.success and not step.result['precise'] and step.result['saccade_count'] == 3
    assert 'not in the precise region after 2 more saccades' in step.reason
    # out of the centre region when they are spent: on until back in it, within max_saccades
    loop = SaccadeLoop(Controller(), Observer([NEAR, OFF, OFF, NEAR]), region=0.0025, precise_region=0.001,
                       precise_saccades=1)
    loop.start('red')
    step, _ = run(loop)
    assert step.success and not step.result['precise'] and step.result['saccade_count'] == 3
    loop = SaccadeLoop(Controller(), Observer([NEAR] + [OFF] * 4), region=0.0025, max_saccades=4,
                       precise_region=0.001)
    loop.start('red')
    step, _ = run(loop)
    assert not step.success and step.reason == 'not foveated after 4 saccades'
    # without it the loop stops in the centre region, as the paper's
    loop = SaccadeLoop(Controller(), Observer([OFF, NEAR]), region=0.0025)
    loop.start('red')
    step, _ = run(loop)
    assert step.success and step.result['saccade_count'] == 1 and step.result['precise']
    with pytest.raises(ValueError, match='smaller than the centre region'):
        SaccadeLoop(Controller(), Observer([]), region=0.0025, precise_region=0.0025)
