import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from eyehand_grasp.coding import PatternCoder, PopulationCode


@pytest.mark.parametrize('low, high', [(-np.pi, np.pi), (0.1, 0.4), (-2.9, 1.3), (-7.0, 7.0)])
def test_round_trip_within_half_a_degree_across_the_range(low, high):
    code = PopulationCode([low], [high])
    values = np.linspace(low, high, 2001)[:, None]
    decoded = code.decode(code.encode(values))
    assert np.degrees(np.abs(decoded - values)).max() < 0.5


def test_four_neurons_equally_spaced_and_activation_peaks_at_centre():
    code = PopulationCode([0.0], [3.0])
    assert np.allclose(code.centres, [[0, 1, 2, 3]])
    act = code.encode([[2.0]])
    assert act.shape == (1, 4)
    assert act.argmax() == 2 and np.isclose(act[0, 2], 1.0)
    assert np.isclose(act[0, 1], np.exp(-0.5))  # width = spacing


def test_decode_tolerates_noisy_activations():
    code = PopulationCode([-1.0], [1.0])
    rng = np.random.default_rng(0)
    v = rng.uniform(-1, 1, (500, 1))
    noisy = code.encode(v) + rng.normal(0, 0.01, (500, 4))
    err = np.abs(code.decode(noisy) - v)
    assert np.median(err) < 0.02 and err.max() < 0.2


def test_decode_of_all_zero_activations_stays_in_clip_range():
    code = PopulationCode([0.0], [3.0])
    out = code.decode(np.zeros((1, 4)))
    assert -1.0 <= out[0, 0] <= 4.0


def test_shape_errors_name_both_numbers():
    code = PopulationCode([0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match='got 7 columns, expected 8'):
        code.decode(np.zeros((2, 7)))
    with pytest.raises(ValueError, match='got 3 columns, expected 2'):
        code.encode(np.zeros((2, 3)))


def test_pattern_coder_60_dims_unit_variance_and_round_trip():
    rng = np.random.default_rng(3)
    variables = rng.uniform(-2, 2, (400, 14))
    shape = rng.uniform(0, 200, (400, 4))
    coder = PatternCoder().fit(variables, shape)
    patterns = coder.encode(variables, shape)
    assert patterns.shape == (400, 60)
    assert np.allclose(patterns.std(0), 1.0)
    inputs = coder.encode_inputs(variables[:, 12:], shape)
    assert np.allclose(inputs, patterns[:, coder.input_columns])
    angles = coder.decode_angles(patterns[:, coder.output_columns])
    assert np.degrees(np.abs(angles - variables[:, :12])).max() < 0.5
    again = PatternCoder.from_state(coder.state())
    assert np.allclose(again.encode(variables, shape), patterns)


def test_pattern_coder_unfitted_is_a_clear_error():
    with pytest.raises(NotFittedError):
        PatternCoder().encode(np.zeros((1, 14)), np.zeros((1, 4)))


def test_pattern_coder_codes_shape_shares_a_brightness_gain_changes_nothing():
    rng = np.random.default_rng(4)
    variables = rng.uniform(-2, 2, (300, 14))
    shape = rng.uniform(10, 200, (300, 4))
    gain = rng.uniform(0.85, 1.15, (300, 1))
    coder = PatternCoder(shape_shares=True).fit(variables, shape)
    assert coder.shape_shares and not PatternCoder().shape_shares   # the paper's sums by default
    patterns = coder.encode(variables, shape)
    assert np.allclose(coder.encode(variables, gain * shape), patterns)
    assert np.allclose(coder.encode_inputs(variables[:, 12:], gain * shape), patterns[:, coder.input_columns])
    assert np.allclose(patterns[:, -4:].std(0), 1.0)
    again = PatternCoder.from_state(coder.state())
    assert again.shape_shares and np.allclose(again.encode(variables, gain * shape), patterns)
    # the paper's sums: the gain goes into the pattern
    sums = PatternCoder(shape_shares=False).fit(variables, shape)
    assert not np.allclose(sums.encode(variables, gain * shape), sums.encode(variables, shape))
    assert not PatternCoder.from_state(sums.state()).shape_shares


def test_pattern_coder_state_from_before_the_shares_codes_the_sums():
    rng = np.random.default_rng(5)
    variables, shape = rng.uniform(-2, 2, (50, 14)), rng.uniform(10, 200, (50, 4))
    state = PatternCoder(shape_shares=False).fit(variables, shape).state()
    state['coder_params'] = state['coder_params'][:4]   # a file written before the option
    old = PatternCoder.from_state(state)
    assert not old.shape_shares
    assert np.allclose(old.encode(variables, 2 * shape)[:, -4:], 2 * old.encode(variables, shape)[:, -4:])
