r"""Reward of one walking trial: eq. (4) of the paper, with its printed sign typos corrected.

The paper prints

.. math:: R(\theta) = c_1 (1 - B) + c_2\, e^{c_3 (V_d - V)^2}

with :math:`B = 0` when the robot falls, :math:`c_1 = c_2 = 1000`, :math:`c_3 = 100`. Read
literally, a robot that falls gets :math:`c_1` and one that stands does not, and the speed term
*grows* with the speed error. Both contradict §5: "after the 30th trial the robot has not fallen
since the reward is above 1000 points" (so the 1000 is paid for *not* falling) and the reward's
goal is "to feed back the achieved walking speed" (so it must peak at :math:`V = V_d`). The
reading implemented as ``reading="additive"`` (default) is therefore

.. math:: R = c_1\,[\text{not fallen}] + c_2\, e^{-c_3 (V_d - V)^2}

so a fallen trial scores in :math:`(0, c_2]` and a stable one in :math:`(c_1, c_1 + c_2]`: with
:math:`c_2 \le c_1` a reward above :math:`c_1` means "did not fall", as the text says.

The other plausible reading, ``reading="gated"``, pays the speed term only to a robot that did
not fall:

.. math:: R = [\text{not fallen}]\,\bigl(c_1 + c_2\, e^{-c_3 (V_d - V)^2}\bigr)

(every fall scores 0; the learner then gets no speed information from falls).

Landscape. With :math:`c_3 = 100\ \mathrm{s^2/m^2}` the speed term is wide: it halves at a speed
error of :math:`\sqrt{\ln 2 / c_3} \approx 0.083` m/s. At :math:`V_d = 0.05` m/s a robot that
stands still without falling earns :math:`1000 + 1000\,e^{-100 \cdot 0.05^2} \approx 1778.8` of
2000, so the reward mostly separates stable from fallen and only weakly ranks speeds; at
:math:`V_d = 0.15` m/s standing still earns ≈ 1105.4. This is the paper's choice; ``c3_s2_per_m2``
stays configurable for a sharper speed preference.

Non-finite speed. A trial whose achieved speed is NaN or infinite (a blown-up simulation) is
scored as *fallen with* :math:`V = 0`, the same rule the run store applies to a trial that is not
``ok``: it can never look better than a real fall at the same desired speed, and a run is not
stopped by one bad trial. A non-finite *desired* speed is a configuration error and raises.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from comanwalk.errors import ConfigError

__all__ = [
    "READINGS",
    "RewardConfig",
    "is_stable",
    "max_reward",
    "reward",
    "speed_term",
    "stability_threshold",
]

#: Supported readings of eq. (4) (see the module docstring).
READINGS = ("additive", "gated")


#: The largest reward constant accepted: the paper's are 1000 and 100 s²/m², and with
#: constants up to 1e150 the sum c1 + c2 and the exponent c3 (V_d − V)² stay finite (at
#: 1e308 a stable trial's reward overflowed to inf and the trial was stored as failed).
MAX_CONSTANT = 1e150


@dataclass(frozen=True)
class RewardConfig:
    """Coefficients of eq. (4) (paper values as defaults).

    Attributes:
        c1: Reward for not falling [points].
        c2: Weight of the speed term [points].
        c3_s2_per_m2: Sharpness of the speed term, ``exp(−c3 (V_d − V)²)`` [s²/m²].
        reading: ``"additive"`` (default) or ``"gated"``; see the module docstring.

    Raises:
        ValueError: If a coefficient is not finite, ``c1`` or ``c3_s2_per_m2`` is not > 0,
            ``c2`` is negative, or ``reading`` is unknown; the message names the field.
    """

    c1: float = 1000.0  # [points]
    c2: float = 1000.0  # [points]
    c3_s2_per_m2: float = 100.0  # [s^2/m^2]
    reading: str = "additive"

    def __post_init__(self) -> None:
        for name in ("c1", "c2", "c3_s2_per_m2"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or isinstance(value, bool):
                raise ConfigError(f"reward.{name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ConfigError(f"reward.{name} must be finite, got {value!r}")
        if self.c1 <= 0:
            raise ConfigError(f"reward.c1 must be > 0, got {self.c1!r}")
        if self.c2 < 0:
            raise ConfigError(f"reward.c2 must be >= 0, got {self.c2!r}")
        if self.c3_s2_per_m2 <= 0:
            raise ConfigError(f"reward.c3_s2_per_m2 must be > 0, got {self.c3_s2_per_m2!r}")
        for name in ("c1", "c2", "c3_s2_per_m2"):  # so that c1 + c2 and c3 ΔV² stay finite
            if getattr(self, name) > MAX_CONSTANT:
                raise ConfigError(
                    f"reward.{name} must be at most {MAX_CONSTANT:g}, got {getattr(self, name)!r}"
                )
        if self.reading not in READINGS:
            raise ConfigError(f"reward.reading must be one of {READINGS}, got {self.reading!r}")


DEFAULT = RewardConfig()


def speed_term(speed_mps: float, desired_speed_mps: float, cfg: RewardConfig = DEFAULT) -> float:
    """The speed factor ``exp(−c3 (V_d − V)²)`` in ``(0, 1]``, 1 at ``V = V_d`` (eq. (4))."""
    d = desired_speed_mps - speed_mps
    if abs(d) > 1e100:  # d ** 2 would overflow; the factor is 0 (or 1 for c3 = 0) long before
        return 0.0 if cfg.c3_s2_per_m2 > 0 else 1.0
    return math.exp(-cfg.c3_s2_per_m2 * d**2)


def reward(
    fell: bool,
    speed_mps: float,
    desired_speed_mps: float,
    cfg: RewardConfig = DEFAULT,
) -> float:
    """Reward of one trial, eq. (4) in the chosen reading.

    Args:
        fell: Whether the robot fell during the trial (``B = 0`` in the paper's notation).
        speed_mps: Achieved average walking speed ``V`` [m/s]; non-finite → fallen with ``V = 0``.
        desired_speed_mps: Desired speed ``V_d`` [m/s], finite.
        cfg: Coefficients and reading.

    Returns:
        ``c1·[not fallen] + c2·exp(−c3 (V_d − V)²)`` (``"additive"``), or
        ``[not fallen]·(c1 + c2·exp(…))`` (``"gated"``).

    Raises:
        ValueError: If ``fell`` is not a bool or ``desired_speed_mps`` is not a finite number.
    """
    if not isinstance(fell, bool | np.bool_):
        raise ValueError(f"fell must be a bool, got {fell!r}")
    if not isinstance(desired_speed_mps, numbers.Real) or not math.isfinite(desired_speed_mps):
        raise ValueError(f"desired_speed_mps must be a finite number, got {desired_speed_mps!r}")
    if not isinstance(speed_mps, numbers.Real) or not math.isfinite(speed_mps):
        fell, speed_mps = True, 0.0  # a blown-up trial counts as a fall at V = 0
    stood = not bool(fell)
    term = cfg.c2 * speed_term(float(speed_mps), float(desired_speed_mps), cfg)
    if cfg.reading == "gated":
        return (cfg.c1 + term) if stood else 0.0
    return (cfg.c1 if stood else 0.0) + term


def max_reward(cfg: RewardConfig = DEFAULT) -> float:
    """Best possible reward, ``c1 + c2`` (stable at exactly the desired speed)."""
    return cfg.c1 + cfg.c2


def stability_threshold(cfg: RewardConfig = DEFAULT) -> float:
    """The reward above which a trial did not fall: ``c1`` (additive) or 0 (gated).

    Raises:
        ValueError: For the additive reading with ``c2 > c1``, where a fall can outscore a
            stable trial and the reward alone does not tell them apart.
    """
    if cfg.reading == "gated":
        return 0.0
    if cfg.c2 > cfg.c1:
        raise ValueError(
            f"c2 ({cfg.c2}) > c1 ({cfg.c1}): with the additive reading the reward alone does not "
            "tell a fall from a stable trial"
        )
    return cfg.c1


def is_stable(reward_value: float | np.ndarray, cfg: RewardConfig = DEFAULT) -> bool | np.ndarray:
    """Whether a reward (or an array of them) belongs to a trial that did not fall.

    A stable trial scores strictly more than :func:`stability_threshold` (the paper's "a reward
    above 1000 points"); a fall scores at most ``c2 ≤ c1``. (A stable trial whose speed term
    underflows to 0, a speed error above ≈ 2.7 m/s, would score exactly ``c1`` and be missed.)

    Returns:
        A bool for a scalar, a boolean array for an array.
    """
    threshold = stability_threshold(cfg)
    out = np.asarray(reward_value, dtype=float) > threshold
    return bool(out) if out.ndim == 0 else out
