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


@pytest.mark.parametrize(
    "step, sway, speed, staff",
    [(0.06, 0.05, 0.05, False), (0.17, 0.09, 0.15, True), (0.02, 0.0, 0.05, False)],
)
def test_the_compiled_posture_equals_its_array_reference_bit_for_bit(step, sway, speed, staff):
    """The fused posture kernel (a sample at a time, each sine computed once) returns what the
    array-at-a-time iterations of the public IK and kinematics return, to the last bit."""
    from comanwalk.gait.pattern import make_pattern

    pat = make_pattern(step, sway, speed)
    lift = np.array([0.0, 0.0, model.ANKLE_HEIGHT_M])
    ankle = {"L": pat.left_foot + lift, "R": pat.right_foot + lift}
    for it, tol in ((12, 1e-5), (3, 0.0)):
        a = gait.whole_body_posture(pat.com, ankle, it, tol, camera_staff=staff)
        b = gait.posture_reference(pat.com, ankle, it, tol, camera_staff=staff)
        for x, y in ((a[0], b[0]), (a[1], b[1]), (a[4], b[4])):
            assert x.tobytes() == y.tobytes()
        for name in ("rot", "pos", "com"):
            assert getattr(a[2], name).tobytes() == getattr(b[2], name).tobytes()
        assert a[3] == b[3] and 0.0 < a[3] < 0.05
    # a posture out of reach is flagged the same way by both
    far = {s: ankle[s] - [0.0, 0.0, 0.2] for s in ankle}
    a = gait.whole_body_posture(pat.com, far, camera_staff=staff)
    b = gait.posture_reference(pat.com, far, camera_staff=staff)
    assert not a[4].any() and a[4].tobytes() == b[4].tobytes() and a[1].tobytes() == b[1].tobytes()
