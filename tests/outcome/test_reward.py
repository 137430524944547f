"""Tests of comanwalk.outcome.reward (eq. (4))."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comanwalk.outcome.reward import (
    RewardConfig,
    is_stable,
    max_reward,
    reward,
    speed_term,
    stability_threshold,
)

SPEEDS = np.linspace(-0.3, 0.5, 81)


@pytest.mark.parametrize("vd", [0.05, 0.15])
def test_fallen_at_most_c2_stable_above_c1(vd):
    cfg = RewardConfig()
    fallen = [reward(True, v, vd) for v in SPEEDS]
    stable = [reward(False, v, vd) for v in SPEEDS]
    assert max(fallen) <= cfg.c2 and min(fallen) > 0
    assert min(stable) > cfg.c1 and max(stable) <= max_reward(cfg)
    assert all(is_stable(r) for r in stable) and not any(is_stable(r) for r in fallen)
    assert reward(True, vd, vd) == cfg.c2 and reward(False, vd, vd) == max_reward(cfg) == 2000


@pytest.mark.parametrize("fell", [False, True])
@pytest.mark.parametrize("reading", ["additive", "gated"])
def test_speed_term_peaks_at_the_desired_speed(fell, reading):
    cfg = RewardConfig(reading=reading)
    vd = 0.05
    r = np.array([reward(fell, v, vd, cfg) for v in SPEEDS])
    if reading == "gated" and fell:
        assert np.all(r == 0.0)
        return
    assert SPEEDS[np.argmax(r)] == pytest.approx(vd)
    below, above = r[SPEEDS <= vd], r[SPEEDS >= vd]
    assert np.all(np.diff(below) > 0) and np.all(np.diff(above) < 0)
    assert reward(fell, vd + 0.03, vd, cfg) == pytest.approx(reward(fell, vd - 0.03, vd, cfg))


def test_standing_still_figure():
    assert reward(False, 0.0, 0.05) == pytest.approx(1000 + 1000 * math.exp(-0.25))
    assert reward(False, 0.0, 0.05) == pytest.approx(1778.8, abs=0.05)
    assert reward(False, 0.0, 0.15) == pytest.approx(1105.4, abs=0.05)
    half = math.sqrt(math.log(2) / 100)  # the speed term halves 0.083 m/s away from V_d
    assert speed_term(0.05 + half, 0.05) == pytest.approx(0.5)


def test_gated_reading():
    cfg = RewardConfig(reading="gated")
    assert reward(True, 0.05, 0.05, cfg) == 0.0
    assert reward(False, 0.0, 0.05, cfg) == pytest.approx(1778.8, abs=0.05)
    assert stability_threshold(cfg) == 0.0
    assert is_stable(reward(False, 0.3, 0.05, cfg), cfg) and not is_stable(0.0, cfg)


def test_c3_is_configurable():
    sharp = RewardConfig(c3_s2_per_m2=2000.0)
    assert reward(False, 0.0, 0.05, sharp) == pytest.approx(1000 + 1000 * math.exp(-5.0))


def test_non_finite_speed_counts_as_a_fall_at_zero_speed():
    for v in (math.nan, math.inf, -math.inf):
        assert reward(False, v, 0.05) == reward(True, 0.0, 0.05)
        assert not is_stable(reward(False, v, 0.05))


def test_numpy_inputs_and_arrays():
    assert reward(np.bool_(False), np.float64(0.05), 0.05) == 2000.0
    mask = is_stable(np.array([500.0, 1000.0, 1000.1, 2000.0]))
    assert mask.tolist() == [False, False, True, True]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(c1=0.0), "^reward.c1 must be > 0"),
        (dict(c1=math.nan), "^reward.c1 must be finite"),
        (dict(c2=-1.0), "^reward.c2 must be >= 0"),
        (dict(c2=math.inf), "^reward.c2 must be finite"),
        (dict(c3_s2_per_m2=0.0), "^reward.c3_s2_per_m2 must be > 0"),
        (dict(c3_s2_per_m2="100"), "^reward.c3_s2_per_m2 must be a number"),
        (dict(c1=True), "^reward.c1 must be a number"),
        (dict(reading="literal"), "^reward.reading must be one of"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RewardConfig(**kwargs)


def test_bad_call_arguments():
    with pytest.raises(ValueError, match="^fell must be a bool"):
        reward(0, 0.05, 0.05)
    with pytest.raises(ValueError, match="^desired_speed_mps must be a finite number"):
        reward(False, 0.05, math.nan)
    with pytest.raises(ValueError, match=r"c2 \(1500.0\) > c1"):
        stability_threshold(RewardConfig(c2=1500.0))


def test_config_is_frozen():
    with pytest.raises(AttributeError):
        RewardConfig().c1 = 5.0  # type: ignore[misc]
