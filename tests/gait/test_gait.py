"""gait.plan: the whole-body CoM follows the planned CoM, joints stay in their limits, and
impossible or out-of-box parameters are reported the right way."""

import numpy as np
import pytest

from comanwalk.gait import planner as gait
from comanwalk.robot import ik, kinematics, model


@pytest.mark.parametrize("step,sway", [(0.02, 0.04), (0.10, 0.06), (0.005, 0.0)])
def test_whole_body_com_follows_the_planned_com(step, sway):
    gp = gait.plan(step, sway, 0.05)
    tr = gp.trajectory
    n = tr.q_ref.shape[0]
    fr = kinematics.forward_kinematics(tr.base_pos, np.broadcast_to(np.eye(3), (n, 3, 3)), tr.q_ref)
    com = kinematics.center_of_mass(fr)
    assert np.abs(com - gp.pattern.com).max() < 1e-4  # 0.1 mm
    assert not ik.limit_violations(tr.q_ref)
    # The feet are where the pattern puts them (ankle = sole point + ankle height).
    for side, sole in (("L", gp.pattern.left_foot), ("R", gp.pattern.right_foot)):
        fi = model.LINK_NAMES.index(model.FOOT_LINKS[side])
        np.testing.assert_allclose(fr.pos[:, fi], sole + [0, 0, model.ANKLE_HEIGHT_M], atol=1e-9)


def test_unreachable_steps_are_infeasible_not_errors():
    with pytest.raises(gait.GaitInfeasible, match="cannot reach"):
        gait.plan(0.15, 0.06, 0.05)


@pytest.mark.parametrize(
    "args,match",
    [
        ((0.3, 0.05, 0.05), "step_size_m"),
        ((0.05, -0.01, 0.05), "sway_m"),
        ((0.05, 0.05, 0.0), "speed_mps"),
        ((float("nan"), 0.05, 0.05), "step_size_m"),
    ],
)
def test_parameters_outside_the_box_are_usage_errors(args, match):
    with pytest.raises(ValueError, match=match) as exc:
        gait.plan(*args)
    assert not isinstance(exc.value, gait.GaitInfeasible)


def test_short_periods_build():
    """1 cm at 0.15 m/s (T = 0.067 s) is in the paper's box: it must build (and may fall)."""
    gp = gait.plan(0.01, 0.05, 0.15)
    assert gp.pattern.step_period_s == pytest.approx(0.01 / 0.15)
