"""Predicted streams: residuals and their inverse, and the predictor choice."""

import numpy as np
import pytest

from splatfield.compress import predict
from splatfield.compress.entropy import EntropyError, decode_ints, encode_ints


def _steps(n: int, rng: np.random.Generator) -> np.ndarray:
    # per-splat steps as the codec makes them: a base step times 2^(level - q), capped
    return (1 / 256) * np.minimum(np.exp2(rng.integers(0, 6, n) + 2.5), 64.0)


@pytest.mark.parametrize("mode", predict.MODES)
def test_restore_inverts_residuals(mode):
    rng = np.random.default_rng(mode)
    rows = rng.integers(-300, 300, (500, 3))
    steps = _steps(500, rng)
    res = predict.residuals(rows, steps, mode)
    np.testing.assert_array_equal(predict.restore(res, steps, mode), rows)


def test_previous_predicts_a_constant_row_exactly():
    rows = np.full((40, 3), 17)
    res = predict.residuals(rows, np.full(40, 0.01), predict.PREVIOUS)
    np.testing.assert_array_equal(res[0], [17, 17, 17])
    assert not res[1:].any()


def test_median_ignores_one_outlier():
    steps = np.ones(6)
    rows = np.array([[5], [5], [5], [90], [5], [5]])
    res = predict.residuals(rows, steps, predict.MEDIAN3)[:, 0]
    # row 3 is the outlier (predicted 5); rows 4 and 5 still see a median of 5
    np.testing.assert_array_equal(res, [5, 0, 0, 85, 0, 0])


def test_prediction_requantises_to_each_rows_step():
    # the same value at a step twice as fine is twice the integer: predicted exactly
    rows = np.array([[10], [20], [10]])
    steps = np.array([0.2, 0.1, 0.2])
    np.testing.assert_array_equal(predict.residuals(rows, steps, predict.PREVIOUS)[:, 0], [10, 0, 0])


def _coders():
    return (lambda res: encode_ints(res)), (lambda block: decode_ints(block, 3 * 300))


def test_smooth_rows_choose_a_predictor_and_noise_stays_direct():
    rng = np.random.default_rng(1)
    steps = np.full(300, 0.01)
    encode, decode = _coders()
    smooth = np.cumsum(rng.integers(-1, 2, (300, 3)), axis=0) + 500
    noise = rng.integers(-200, 200, (300, 3))
    for rows, expect_direct in ((smooth, False), (noise, True)):
        data = predict.encode_rows(rows, steps, encode)
        assert (data[0] == predict.DIRECT) == expect_direct
        np.testing.assert_array_equal(predict.decode_rows(data, steps, 3, decode), rows)


def test_decode_rejects_unknown_predictors_and_empty_streams():
    steps = np.full(300, 0.01)
    encode, decode = _coders()
    data = bytearray(predict.encode_rows(np.zeros((300, 3), dtype=np.int64), steps, encode))
    data[0] = 7
    with pytest.raises(EntropyError, match="unknown predictor 7"):
        predict.decode_rows(bytes(data), steps, 3, decode)
    with pytest.raises(EntropyError, match="empty stream"):
        predict.decode_rows(b"", steps, 3, decode)
    assert predict.decode_rows(b"", np.zeros(0), 3, decode).shape == (0, 3)
