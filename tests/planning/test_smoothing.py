"""Kalman smoothing of sensed demand: fuses drones, carries predictions, follows known completions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.planning.smoothing import DemandSmoother, Reading, raw_levels


def noisy_run(
    smoother: DemandSmoother, truth: list[float], *, drones: int = 4, sigma: float = 1.5, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Feed one reading per drone per second of a single class; return (smoothed, raw) per second."""
    rng = np.random.default_rng(seed)
    smoothed, raw = [], []
    for t, level in enumerate(truth):
        readings = [Reading(d, 0, level + rng.normal(0, sigma), float(t)) for d in range(drones)]
        smoothed.append(smoother.step(float(t), readings)[0])
        raw.append(raw_levels(readings, 1)[0])
    return np.array(smoothed), np.array(raw)


def test_fusing_several_drones_beats_their_mean_on_steady_demand() -> None:
    truth = [7.0] * 200
    smoothed, raw = noisy_run(DemandSmoother(1, measurement_sigma=1.5, process_sigma=0.05), truth)
    smoothed_rmse = math.sqrt(np.mean((smoothed[50:] - 7.0) ** 2))
    raw_rmse = math.sqrt(np.mean((raw[50:] - 7.0) ** 2))
    assert smoothed_rmse < 0.5 * raw_rmse


def test_a_class_never_read_is_unknown_and_a_missing_reading_carries_the_prediction() -> None:
    smoother = DemandSmoother(2, measurement_sigma=1.0, process_sigma=0.1)
    levels = smoother.step(0.0, [Reading(1, 0, 5.0, 0.0)])
    assert levels[0] == pytest.approx(5.0) and math.isnan(levels[1])
    sigma_before = smoother.sigmas()[0]
    levels = smoother.step(100.0, [])  # a dropout: nothing this time
    assert levels[0] == pytest.approx(5.0)
    assert smoother.sigmas()[0] > sigma_before
    assert math.isnan(smoother.sigmas()[1])


def test_the_same_reading_seen_again_is_fused_once() -> None:
    smoother = DemandSmoother(1, measurement_sigma=1.0)
    reading = Reading(3, 0, 4.0, 1.0)
    smoother.step(1.0, [reading])
    smoother.step(2.0, [reading, reading])
    assert smoother.fused == 1 and smoother.skipped == 2


def test_known_completions_move_the_level_without_waiting_for_readings() -> None:
    smoother = DemandSmoother(1, measurement_sigma=1.0, process_sigma=0.01)
    noisy_run(smoother, [10.0] * 100, sigma=1.0)
    level = smoother.step(100.5, [], done=[3.0])[0]
    assert level == pytest.approx(7.0, abs=0.4)


def test_an_outlier_is_rejected_but_a_jump_is_followed() -> None:
    smoother = DemandSmoother(1, measurement_sigma=1.0, process_sigma=0.01, gate_sigma=4.0, gate_reset=3)
    noisy_run(smoother, [5.0] * 60, sigma=1.0)
    smoother.step(60.0, [Reading(9, 0, 60.0, 60.0)])
    assert smoother.rejected == 1 and smoother.levels()[0] == pytest.approx(5.0, abs=0.6)
    # a burst of new work: every drone now reads about 12
    jump = [Reading(d, 0, 12.0 + 0.1 * d, 61.0 + d) for d in range(3)]
    level = smoother.step(64.0, jump)[0]
    assert level == pytest.approx(12.1, abs=0.3)


def test_the_level_is_never_negative() -> None:
    smoother = DemandSmoother(1, measurement_sigma=2.0, process_sigma=0.5)
    smoothed, _raw = noisy_run(smoother, [0.0] * 50, sigma=2.0)
    assert np.all(smoothed >= 0.0)


def test_the_trend_model_lags_less_behind_growing_demand() -> None:
    ramp = [0.05 * t for t in range(400)]
    level = DemandSmoother(1, model="level", measurement_sigma=1.5, process_sigma=0.02)
    trend = DemandSmoother(1, model="trend", measurement_sigma=1.5, process_sigma=0.02, rate_sigma=0.001)
    level_out, _ = noisy_run(level, ramp, seed=1)
    trend_out, _ = noisy_run(trend, ramp, seed=1)
    late = np.array(ramp[200:])
    assert np.mean(np.abs(trend_out[200:] - late)) < np.mean(np.abs(level_out[200:] - late))
    assert trend.rates()[0] == pytest.approx(0.05, abs=0.02)


@pytest.mark.parametrize("model", ["level", "trend", "count"])
def test_state_round_trips_exactly_through_json(model: str) -> None:
    smoother = DemandSmoother(2, model=model, measurement_sigma=1.2, process_sigma=0.2)
    noisy_run(smoother, [3.0, 4.0, 5.0, 4.0] * 10)
    restored = DemandSmoother.from_state(json.loads(json.dumps(smoother.state())))
    for s in (smoother, restored):
        s.step(41.0, [Reading(0, 0, 6.0, 41.0), Reading(0, 1, 2.0, 41.0), Reading(0, 0, 5.0, 40.0)])
    assert np.array_equal(smoother.levels(), restored.levels(), equal_nan=True)
    assert np.array_equal(smoother.sigmas(), restored.sigmas(), equal_nan=True)
    assert smoother.state() == restored.state()


def test_bad_arguments_raise_with_the_argument_named() -> None:
    with pytest.raises(InvalidProblemError, match="model: expected one of level, trend, count"):
        DemandSmoother(1, model="spline")
    with pytest.raises(InvalidProblemError, match="measurement_sigma: expected a number > 0"):
        DemandSmoother(1, measurement_sigma=0.0)
    smoother = DemandSmoother(2)
    with pytest.raises(InvalidProblemError, match=r"class_index 5 outside 0\.\.1"):
        smoother.step(0.0, [Reading(1, 5, 1.0, 0.0)])
    with pytest.raises(InvalidProblemError, match="done: expected 2 values"):
        smoother.step(0.0, [], done=[1.0])


def test_the_count_model_settles_on_the_whole_number_and_follows_a_jump() -> None:
    smoother = DemandSmoother(1, model="count", measurement_sigma=1.5, process_sigma=0.1)
    smoothed, raw = noisy_run(smoother, [6.0] * 120 + [10.0] * 120, sigma=1.5, seed=3)
    assert smoothed[110] == pytest.approx(6.0, abs=0.2) and smoother.sigmas()[0] < 0.4
    assert smoothed[239] == pytest.approx(10.0, abs=0.2)
    count_rmse = math.sqrt(np.mean((smoothed[20:] - np.array(([6.0] * 120 + [10.0] * 120)[20:])) ** 2))
    raw_rmse = math.sqrt(np.mean((raw[20:] - np.array(([6.0] * 120 + [10.0] * 120)[20:])) ** 2))
    assert count_rmse < 0.5 * raw_rmse


def test_the_count_model_shifts_by_known_completions_and_shrugs_off_an_outlier() -> None:
    smoother = DemandSmoother(1, model="count", measurement_sigma=1.0, process_sigma=0.05)
    noisy_run(smoother, [8.0] * 60, sigma=1.0)
    assert smoother.step(60.5, [], done=[3.0])[0] == pytest.approx(5.0, abs=0.3)
    before = smoother.levels()[0]
    smoother.step(61.0, [Reading(7, 0, 40.0, 61.0)])
    assert smoother.rejected == 1 and smoother.levels()[0] == pytest.approx(before, abs=0.1)
    assert 0.0 <= smoother.step(62.0, [], done=[10.0])[0] < 0.05  # never below zero


def test_the_level_model_predicts_a_class_when_needed_with_the_numbers_of_filters_predicted_at_every_instant() -> None:
    from filterpy.kalman import KalmanFilter

    sigma, q = 1.5, 0.2
    smoother = DemandSmoother(2, measurement_sigma=sigma, process_sigma=q, gate_sigma=0.0)
    # the reference: one filterpy filter per class, predicted to every instant of the step, updated when read
    filters = []
    for _ in range(2):
        kf = KalmanFilter(dim_x=1, dim_z=1)
        kf.H, kf.R, kf.B = np.eye(1), np.array([[sigma**2]]), np.eye(1)
        filters.append(kf)
    rng = np.random.default_rng(3)
    smoother.step(0.0, [Reading(1, 0, 10.0, 0.0), Reading(1, 1, 20.0, 0.0)])
    for kf, x in zip(filters, (10.0, 20.0), strict=True):
        kf.x, kf.P = np.array([[x]]), np.array([[sigma**2]])
    now = 0.0
    for step in range(1, 30):
        done = [float(rng.integers(0, 2)), 0.0]
        # class 0 is read at many instants of the step, class 1 only at some steps' last instant
        instants = sorted(now + rng.uniform(0.0, 1.0, 5))
        readings = [Reading(2, 0, 10.0 + rng.normal(0, sigma), t) for t in instants]
        if step % 3 == 0:
            readings.append(Reading(2, 1, 20.0 + rng.normal(0, sigma), instants[-1]))
        now += 1.0
        levels = smoother.step(now, readings, done=done)
        pending = list(done)
        previous = now - 1.0
        for t in [*instants, now]:
            for i, kf in enumerate(filters):
                dt = t - previous
                if dt > 0 or pending[i] != 0:
                    kf.predict(u=np.array([[-pending[i]]]), F=np.array([[1.0]]), Q=np.array([[q**2 * dt]]))
            pending = [0.0, 0.0]
            previous = t
            for r in readings:
                if r.time_s == t and t != now:
                    filters[r.class_index].update(np.array([[r.value]]), R=np.array([[sigma**2]]))
                    filters[r.class_index].x[0, 0] = max(0.0, float(filters[r.class_index].x[0, 0]))
        assert levels.tolist() == [max(0.0, float(kf.x[0, 0])) for kf in filters]
        assert smoother.sigmas().tolist() == [math.sqrt(float(kf.P[0, 0])) for kf in filters]
