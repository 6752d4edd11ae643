"""The command-response model's scale is the error it makes on driving it has not seen.

The scale network learns from out-of-fold residuals (:func:`vids.pipeline.response._out_of_fold`):
each half of every drive's training rows is predicted by a mean network fitted on the other halves.
"""

from __future__ import annotations

import numpy as np
import pytest

import vids.pipeline.response as R
from _plant import trained_model
from vids.model.net import net_predict
from vids.pipeline.response import ResponseConfig, ResponseRunner, fit_response, response_samples


def _regression(n: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3))
    y = np.sin(x[:, 0]) + 0.5 * x[:, 1] * x[:, 2] + rng.normal(0.0, 0.3, n)
    return x, y


def _oof(x, y, xv, yv, lengths):
    config = ResponseConfig(enabled=True, hidden=8, max_epochs=20)

    def predict(theta, z):
        return net_predict(theta, 3, config.hidden, z)

    return R._out_of_fold(np.zeros(len(y)), x, y, xv, yv, lengths, 0.0, 1.0, predict, config,
                          np.random.default_rng(3))


def test_an_out_of_fold_residual_comes_from_a_network_that_never_saw_its_row():
    x, y = _regression(1200, 1)
    xv, yv = _regression(200, 2)
    lengths = [700, 500]  # two drives; fold 0 = the first half of each
    base = _oof(x, y, xv, yv, lengths)
    row = 100  # in the first half of the first drive: predicted by the network of the second halves
    shifted = y.copy()
    shifted[row] += 5.0
    moved = _oof(x, shifted, xv, yv, lengths)
    # the residual moves by the whole change (its network did not see it), and no other row of its fold
    # moves (their network is the same); the other fold's network saw the change
    assert moved[row] - base[row] == pytest.approx(5.0, abs=1e-9)
    fold0 = np.r_[np.arange(350), 700 + np.arange(250)]
    others = np.setdiff1d(fold0, [row])
    np.testing.assert_array_equal(moved[others], base[others])
    assert not np.array_equal(moved[np.setdiff1d(np.arange(1200), fold0)], base[np.setdiff1d(np.arange(1200), fold0)])


def test_too_few_rows_to_refit_keep_the_fitted_residuals():
    x, y = _regression(150, 4)
    e = np.arange(150.0)
    config = ResponseConfig(enabled=True, hidden=4, max_epochs=5)
    out = R._out_of_fold(e, x, y, x, y, [150], 0.0, 1.0, lambda th, z: np.zeros(len(z)), config,
                         np.random.default_rng(0))
    np.testing.assert_array_equal(out, e)  # 75 rows per half: below the 100 a refit needs


def _median_z(model, trace) -> float:
    runner = ResponseRunner(model, ResponseConfig(enabled=True), np.inf, 0.05)
    out = runner.run(response_samples(trace, "accel", model.command),
                     np.r_[True, np.zeros(len(trace) - 1, dtype=bool)])
    e, s = out[:, 0], out[:, 1]
    ok = np.isfinite(e) & np.isfinite(s)
    return float(np.median(np.abs(e[ok] / s[ok])) / 0.6745)


def test_the_scale_covers_the_error_on_a_new_drive(monkeypatch):
    """On a drive it was not fitted on, the errors are no larger than the scale says (robust z <= 1.1);
    fitted on its own residuals (no folds), the same model reads them 1.2 times too large."""
    from vids.simulate import simulate

    train = [simulate("mixed", 240.0, 11, vehicle="sedan"), simulate("urban", 240.0, 12, vehicle="sedan")]
    new = simulate("suburban", 300.0, 13, vehicle="sedan")
    model = fit_response(train, 0.05, 1.0, ResponseConfig(enabled=True), np.random.default_rng(0), True)
    assert _median_z(model, new) <= 1.1
    monkeypatch.setattr(R, "SCALE_FOLDS", 0)
    in_sample = fit_response(train, 0.05, 1.0, ResponseConfig(enabled=True), np.random.default_rng(0), True)
    assert _median_z(in_sample, new) > 1.15


@pytest.fixture(scope="module")
def robust():
    return trained_model(profile="robust")


def test_the_response_threshold_is_never_below_lordens_bound_in_its_units(robust):
    """ln(N / F) / (2 nu): a sum of z - nu is the log-likelihood ratio of a 2 nu shift over 2 nu."""
    from vids.pipeline.response import lorden_threshold, response_floor

    drift = robust.response_config.drift
    floor = response_floor(robust.sample_interval, robust.detector.false_alarms_per_hour, drift)
    assert floor == pytest.approx(lorden_threshold(robust.sample_interval, 1.0) / (2.0 * drift))
    assert robust.response_threshold >= floor
    assert robust.training["calibration"]["ukf-mlp/response"]["floor"] == floor
