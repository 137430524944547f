"""Tests for comanwalk.gait.pattern: preview gains, cart-table tracking, footstep plan (paper
§3)."""

import pickle

import numpy as np
import pytest
import scipy.linalg
from scipy.interpolate import PchipInterpolator

from comanwalk.gait import pattern as pat
from comanwalk.gait.pattern import (
    PHASE_DOUBLE_SUPPORT,
    PHASE_LEFT_STANCE,
    PHASE_RIGHT_STANCE,
    PatternConfig,
    PatternError,
    make_pattern,
    swing_profile,
)
from comanwalk.gait.preview import preview_gains, preview_riccati, simulate_cart_table

KAJITA = dict(zc=0.814, dt=0.005, n_preview=320, q=1.0, r=1e-6, g=9.81)
COMAN_ZC = PatternConfig().com_height_m
HALF_WIDTH = PatternConfig().foot_separation_m / 2.0  # 0.0726 m


# ------------------------------------------------------------------------------- gains


def test_kajita_example_gains():
    Gi, Gx, Gd = preview_gains(**KAJITA)
    assert isinstance(Gi, float)
    assert Gx.shape == (3,) and Gd.shape == (320,)
    assert Gi == pytest.approx(618.7, rel=1e-3)
    np.testing.assert_allclose(Gx, [7.272e4, 2.155e4, 177.0], rtol=1e-3)
    np.testing.assert_allclose(Gd[:3], [-618.7, -777.5, -952.3], rtol=1e-3)
    assert Gd[0] == pytest.approx(-Gi, rel=1e-12)
    assert np.all(Gd < 0.0)
    # the preview kernel has decayed over the 1.6 s horizon
    assert abs(Gd[-1]) < 1e-2 * abs(Gd).max()


def test_gains_are_cached_and_read_only():
    a = preview_gains(**KAJITA)
    b = preview_gains(**KAJITA)
    assert a[1] is b[1] and a[2] is b[2]
    with pytest.raises(ValueError):
        a[2][0] = 0.0


def test_riccati_solution_satisfies_its_equation():
    sol = preview_riccati(KAJITA["zc"], KAJITA["dt"], KAJITA["q"], KAJITA["r"], KAJITA["g"])
    P = sol.P
    assert sol.method == "iterate"  # the exact (CPU-independent) solver is the default
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(P).min() > -1e-9 * np.abs(P).max()
    # ‖P‖ ≈ 4.1e5; the residual is ≈ 1e-13 of it
    assert np.abs(sol.residual()).max() < 1e-9 * np.abs(P).max()
    # explicit equation, independent of the module's helper
    A, B, Q, R = sol.A_aug, sol.B_aug, sol.Q_aug, sol.R
    rhs = A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) + Q
    assert np.abs(rhs - P).max() < 1e-9 * np.abs(P).max()


def test_the_exact_iteration_matches_scipy():
    args = dict(zc=COMAN_ZC, dt=0.005, n_preview=320)
    Gi_s, Gx_s, Gd_s = preview_gains(**args, method="scipy")
    Gi_i, Gx_i, Gd_i = preview_gains(**args, method="iterate")
    sol = preview_riccati(COMAN_ZC, 0.005, method="iterate")
    assert sol.method == "iterate" and sol.iterations > 10
    assert Gi_i == pytest.approx(Gi_s, rel=1e-8)
    np.testing.assert_allclose(Gx_i, Gx_s, rtol=1e-8)
    np.testing.assert_allclose(Gd_i, Gd_s, rtol=1e-7, atol=1e-9 * abs(Gd_s[0]))


def _dare_raises(*args, **kwargs):
    raise np.linalg.LinAlgError("failed to find a finite solution")


def _dare_nan(A, B, Q, R, *args, **kwargs):
    return np.full_like(A, np.nan)


def _dare_asymmetric(A, B, Q, R, *args, **kwargs):
    return np.triu(np.ones_like(A))


@pytest.mark.parametrize(
    "broken, zc",
    [(_dare_raises, 0.4321), (_dare_nan, 0.4322), (_dare_asymmetric, 0.4323)],
    ids=["raises", "nan", "non-symmetric"],
)
def test_the_default_never_uses_scipy_and_the_scipy_cross_check_is_validated(
    monkeypatch, broken, zc
):
    # zc values used nowhere else, so the cache cannot answer
    expected = preview_gains(zc, 0.005, 200, method="iterate")
    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", broken)
    Gi, Gx, Gd = preview_gains(zc, 0.005, 200)
    assert preview_riccati(zc, 0.005).method == "iterate"
    assert Gi == expected[0]  # the same computation, to the last bit
    assert np.array_equal(Gx, expected[1]) and np.array_equal(Gd, expected[2])
    with pytest.raises(PatternError, match="solve_discrete_are"):
        preview_riccati(zc + 1e-5, 0.005, method="scipy")


def test_the_exact_stability_check_tells_stable_from_unstable():
    from comanwalk.gait.preview_kernels import spectral_radius_below_one

    jordan = np.array([[0.95, 50.0], [0.0, 0.95]])  # ρ = 0.95, a large transient
    assert spectral_radius_below_one(jordan, 40)
    assert spectral_radius_below_one(np.diag([0.5, -0.999]), 40)
    assert not spectral_radius_below_one(np.diag([0.5, 1.0]), 40)
    assert not spectral_radius_below_one(np.array([[0.0, 1.0], [-1.0, 0.0]]), 40)  # |λ| = 1
    assert not spectral_radius_below_one(np.diag([1.001, 0.1]), 40)


def test_scaling_q_and_r_together_leaves_gains_unchanged():
    Gi, Gx, Gd = preview_gains(COMAN_ZC, 0.005, 320, q=1.0, r=1e-6)
    for factor in (1e-3, 37.0):
        Gi2, Gx2, Gd2 = preview_gains(COMAN_ZC, 0.005, 320, q=factor, r=factor * 1e-6)
        assert Gi2 == pytest.approx(Gi, rel=1e-6)
        np.testing.assert_allclose(Gx2, Gx, rtol=1e-6)
        np.testing.assert_allclose(Gd2, Gd, rtol=1e-6, atol=1e-8 * abs(Gd[0]))


@pytest.mark.parametrize("zc", [0.814, COMAN_ZC])
def test_closed_loop_is_stable(zc):
    sol = preview_riccati(zc, 0.005)
    Gi, Gx, _ = preview_gains(zc, 0.005, 320)
    K = np.concatenate(([Gi], Gx))[None, :]
    closed = sol.A_aug - sol.B_aug @ K
    rho = np.abs(np.linalg.eigvals(closed)).max()
    assert rho < 1.0
    assert rho > 0.9  # sanity: a 5 ms loop with ~0.1 s time constants (0.983 for Kajita's)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(zc=0.0), "zc"),
        (dict(dt=-0.005), "dt"),
        (dict(r=0.0), "r"),
        (dict(q=float("nan")), "q"),
        (dict(n_preview=0), "n_preview"),
        (dict(n_preview=3.5), "n_preview"),
    ],
)
def test_preview_gains_rejects_bad_arguments(kwargs, name):
    args = {**KAJITA, **kwargs}
    with pytest.raises(PatternError, match=name):
        preview_gains(**args)


# ------------------------------------------------------------------------ cart table


def test_kajita_step_is_tracked():
    """0.1 m ZMP step at t = 3 s (beyond the horizon from t = 0, so the start is quiet).

    Measured: |e| = 0 before t = 1.4 s, peak 38 mm (anticipation), < 1 mm from 35 ms after the
    step, 1.0e-7 m one second after, ~1e-13 m at 8 s; the CoM ends at 0.1 m at rest.
    """
    dt = KAJITA["dt"]
    t = np.arange(1600) * dt
    ref = np.where(t >= 3.0, 0.1, 0.0)
    x, p = simulate_cart_table(ref, KAJITA["zc"], dt, KAJITA["n_preview"])
    e = p - ref
    assert x.shape == (1600, 3) and p.shape == (1600,)
    assert np.abs(e[t < 1.39]).max() == 0.0
    assert np.abs(e[t >= 3.1]).max() < 1e-3
    assert np.abs(e[t >= 4.0]).max() < 1e-6
    assert abs(e[-1]) < 1e-10
    np.testing.assert_allclose(x[-1], [0.1, 0.0, 0.0], atol=1e-6)
    # p is the cart-table ZMP of x
    np.testing.assert_allclose(p, x[:, 0] - KAJITA["zc"] / 9.81 * x[:, 2], atol=1e-15)


def test_cart_table_starts_at_rest_and_axes_are_independent():
    t = np.arange(800) * 0.005
    ref = np.stack([0.3 + 0.05 * (t > 2.0), -0.02 + 0.0 * t], axis=1)
    x, p = simulate_cart_table(ref, COMAN_ZC, 0.005, 320)
    assert x.shape == (800, 2, 3) and p.shape == (800, 2)
    np.testing.assert_array_equal(x[0], [[0.3, 0.0, 0.0], [-0.02, 0.0, 0.0]])
    # constant reference (axis y): the CoM never moves
    np.testing.assert_allclose(x[:, 1, 0], -0.02, atol=1e-15)
    # same result as running the x axis alone
    x1, p1 = simulate_cart_table(ref[:, 0], COMAN_ZC, 0.005, 320)
    np.testing.assert_allclose(x1, x[:, 0], atol=1e-14)


# -------------------------------------------------------------------------- patterns


@pytest.fixture(scope="module")
def walks():
    out = {}
    for interp in ("linear", "spline"):
        cfg = PatternConfig(interpolation=interp)
        for L in (0.02, 0.10):
            out[interp, L] = make_pattern(L, 0.05, 0.05, cfg=cfg)
    return out


# Measured (z_c = 0.51 m, sway 0.05 m, V = 0.05 m/s), max |ZMP − ZMP_ref| from the first
# weight shift on, x / y:  2 cm linear 0.48 / 2.42 mm, spline 0.12 / 0.59 mm;
# 10 cm linear 0.52 / 0.48 mm, spline 0.07 / 0.07 mm. Over the whole plan (start transient
# included, start_hold_s = 1 s) the lateral figure is 5.6 mm (2 cm) and 3.4 mm (10 cm).
WALK_BOUND_M = {
    ("linear", 0.02): 3e-3,
    ("spline", 0.02): 1e-3,
    ("linear", 0.10): 1e-3,
    ("spline", 0.10): 2e-4,
}


@pytest.mark.parametrize("key", list(WALK_BOUND_M))
def test_walking_zmp_is_tracked(walks, key):
    p = walks[key]
    walking = p.t >= p.t_walk_start_s
    err = np.abs(p.zmp - p.zmp_ref)
    assert err[walking].max() < WALK_BOUND_M[key]
    assert err.max() < 7e-3
    np.testing.assert_allclose(p.zmp, p.com[:, :2] - COMAN_ZC / 9.81 * p.com_acc[:, :2], atol=1e-14)


@pytest.mark.parametrize("key", list(WALK_BOUND_M))
def test_com_starts_at_the_zmp_at_rest_and_ends_on_the_final_midpoint(walks, key):
    p = walks[key]
    L, n = p.step_size_m, p.n_steps
    off = p.config.zmp_offset_x_m
    np.testing.assert_array_equal(p.com[0], [off, 0.0, COMAN_ZC])
    np.testing.assert_array_equal(p.com[0, :2], p.zmp_ref[0])
    np.testing.assert_array_equal(p.com_vel[0], 0.0)
    np.testing.assert_array_equal(p.com_acc[0], 0.0)
    np.testing.assert_array_equal(p.com[:, 2], COMAN_ZC)
    final_mid = 0.5 * (p.left_foot[-1, :2] + p.right_foot[-1, :2])
    np.testing.assert_allclose(final_mid, [(n - 0.5) * L, 0.0], atol=1e-12)
    np.testing.assert_allclose(p.zmp_ref[-1], final_mid + [off, 0.0], atol=1e-12)
    # the CoM settles on it (measured residual ≤ 0.1 mm, ≤ 0.5 mm/s after end_hold_s = 1 s)
    np.testing.assert_allclose(p.com[-1, :2], final_mid + [off, 0.0], atol=3e-4)
    assert np.abs(p.com_vel[-1]).max() < 1e-3
    # achieved-speed definition: a perfect tracker gets exactly V_d
    assert p.planned_com_travel_m == p.com[-1, 0] - p.com[0, 0]
    assert p.planned_com_travel_m == pytest.approx((n - 0.5) * L, abs=3e-4)
    assert p.planned_com_travel_m / p.travel_time_s == pytest.approx(p.speed_mps, rel=1e-12)


@pytest.mark.parametrize("first", ["left", "right"])
def test_footholds_alternate_at_hip_width_and_advance_by_L(first):
    L, n = 0.05, 5
    p = make_pattern(L, 0.05, 0.05, n_steps=n, cfg=PatternConfig(first_swing=first))
    other = {"left": "right", "right": "left"}
    sides = [first if k % 2 == 0 else other[first] for k in range(n)]
    assert p.swing_sides == tuple(sides)
    assert [s[0] for s in p.swings] == sides
    np.testing.assert_array_equal([s[1:] for s in p.swings], p.swing_intervals)
    assert len(p.footholds) == n
    for k, fs in enumerate(p.footholds, start=1):
        assert fs.index == k
        assert fs.x_m == pytest.approx(k * L, abs=1e-15)
        assert fs.y_m == pytest.approx(0.0726 if fs.side == "left" else -0.0726, abs=1e-15)
        assert fs.from_x_m == pytest.approx(0.0 if k <= 2 else (k - 2) * L, abs=1e-15)
        assert fs.t_touchdown_s - fs.t_liftoff_s == pytest.approx(0.65 * p.step_period_s)
        foot = p.left_foot if fs.side == "left" else p.right_foot
        after = p.t >= fs.t_touchdown_s
        np.testing.assert_allclose(foot[after][0], [k * L, fs.y_m, 0.0], atol=1e-15)
    np.testing.assert_allclose(p.left_foot[:, 1], HALF_WIDTH)
    np.testing.assert_allclose(p.right_foot[:, 1], -HALF_WIDTH)
    # staggered final stance, no closing step
    finals = sorted([p.left_foot[-1, 0], p.right_foot[-1, 0]])
    np.testing.assert_allclose(finals, [(n - 1) * L, n * L], atol=1e-15)
    # successive touchdowns one step period apart
    np.testing.assert_allclose(np.diff(p.swing_intervals[:, 1]), p.step_period_s, rtol=1e-9)


def test_timeline():
    cfg = PatternConfig()
    p = make_pattern(0.1, 0.05, 0.05, n_steps=4, cfg=cfg)
    T = p.step_period_s
    assert T == pytest.approx(2.0)
    transfer = max(cfg.double_support_fraction * T, cfg.min_transfer_s)
    assert p.t_walk_start_s == pytest.approx(cfg.start_hold_s)
    assert p.swing_intervals[0, 0] == pytest.approx(cfg.start_hold_s + transfer)
    assert p.t_walk_end_s == pytest.approx(p.swing_intervals[-1, 1] + transfer)
    assert p.duration_s == pytest.approx(p.t_walk_end_s + cfg.end_hold_s)
    np.testing.assert_allclose(np.diff(p.t), cfg.dt_s)
    # short steps: the first and last shifts last min_transfer_s
    q = make_pattern(0.02, 0.05, 0.05)
    assert q.swing_intervals[0, 0] - q.t_walk_start_s == pytest.approx(cfg.min_transfer_s)
    assert q.t_walk_end_s - q.swing_intervals[-1, 1] == pytest.approx(cfg.min_transfer_s)


def test_swing_profile_is_smooth_at_both_ends():
    s, ds, h, dh = swing_profile(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(s, [0.0, 0.5, 1.0], atol=1e-15)
    np.testing.assert_allclose(h, [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(ds[[0, 2]], 0.0, atol=1e-15)
    np.testing.assert_allclose(dh, 0.0, atol=1e-15)
    # derivatives are consistent and the second derivatives vanish at the ends
    tau = np.linspace(0.0, 1.0, 20001)
    s, ds, h, dh = swing_profile(tau)
    step = tau[1] - tau[0]
    np.testing.assert_allclose(np.gradient(s, step)[1:-1], ds[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(h, step)[1:-1], dh[1:-1], atol=1e-6)
    # second derivatives vanish at the ends: the first derivatives are O(τ²)
    assert ds[1] / step < 1e-2 and ds[-2] / step < 1e-2
    assert abs(dh[1]) / step < 1e-2 and abs(dh[-2]) / step < 1e-2
    assert np.all(np.diff(s) >= 0.0) and h.max() == pytest.approx(1.0)


@pytest.mark.parametrize("L", [0.02, 0.10])
def test_swing_foot_lifts_reaches_height_and_lands_softly(walks, L):
    p = walks["linear", L]
    dt = p.dt_s
    h = p.config.swing_height_m
    swinging = {"left": np.zeros(p.t.shape, bool), "right": np.zeros(p.t.shape, bool)}
    for fs in p.footholds:
        foot = p.left_foot if fs.side == "left" else p.right_foot
        inside = (p.t > fs.t_liftoff_s) & (p.t < fs.t_touchdown_s)
        swinging[fs.side] |= inside
        assert np.all(foot[inside, 2] > 0.0)
        assert foot[inside, 2].max() == pytest.approx(h, rel=1e-3)
        assert foot[inside, 2].max() <= h * (1 + 1e-12)
        # velocity ~0 at lift-off and touch-down: the first and last moves of the swing are
        # tiny compared with its peak speed (the path is C² at both ends)
        idx = np.nonzero(inside)[0]
        i0, i1 = idx[0] - 1, idx[-1] + 1  # last sample at rest before, first after
        speed = np.linalg.norm(np.diff(foot[i0 : i1 + 1], axis=0), axis=1) / dt
        assert speed[0] < 0.02 * speed.max() and speed[-1] < 0.02 * speed.max()
        np.testing.assert_allclose(foot[i0], [fs.from_x_m, fs.y_m, 0.0], atol=1e-15)
        np.testing.assert_allclose(foot[i1], [fs.x_m, fs.y_m, 0.0], atol=1e-15)
        # the stance foot does not move during this swing
        stance = p.right_foot if fs.side == "left" else p.left_foot
        assert np.ptp(stance[inside], axis=0).max() == 0.0
    for side, foot in (("left", p.left_foot), ("right", p.right_foot)):
        assert np.all(foot[~swinging[side], 2] == 0.0)
        assert np.all(np.diff(foot[:, 0]) >= 0.0)


def test_phase_codes_and_loads(walks):
    p = walks["linear", 0.10]
    for fs in p.footholds:
        single = (p.t >= fs.t_liftoff_s) & (p.t < fs.t_touchdown_s)
        code = PHASE_RIGHT_STANCE if fs.side == "left" else PHASE_LEFT_STANCE
        assert np.all(p.phase[single] == code)
        assert np.all(p.left_load[single] == (1.0 if code == PHASE_LEFT_STANCE else 0.0))
    in_swing = np.zeros(p.t.shape, bool)
    for t0, t1 in p.swing_intervals:
        in_swing |= (p.t >= t0) & (p.t < t1)
    assert np.all(p.phase[~in_swing] == PHASE_DOUBLE_SUPPORT)
    assert np.all((p.left_load >= 0.0) & (p.left_load <= 1.0))
    assert p.left_load[0] == 0.5 and p.left_load[-1] == 0.5
    assert np.all(p.right_load + p.left_load == 1.0)
    # the load is continuous: at most one DS worth of change per sample
    assert np.abs(np.diff(p.left_load)).max() <= p.dt_s / (0.35 * p.step_period_s) + 1e-12


@pytest.mark.parametrize("interp", ["linear", "spline"])
def test_double_support_load_is_the_projection_of_the_zmp_reference(interp):
    p = make_pattern(0.06, 0.04, 0.05, cfg=PatternConfig(interpolation=interp))
    off = p.config.zmp_offset_x_m
    checked = 0
    for prev, nxt in zip(p.footholds[:-1], p.footholds[1:], strict=True):
        # DS between the touchdown of `prev` and the lift-off of `nxt`
        ds = (p.t >= prev.t_touchdown_s) & (p.t < nxt.t_liftoff_s)
        left_fs, right_fs = (prev, None) if prev.side == "left" else (None, prev)
        lx = p.left_foot[ds, 0] if left_fs is None else np.full(ds.sum(), prev.x_m)
        rx = p.right_foot[ds, 0] if right_fs is None else np.full(ds.sum(), prev.x_m)
        a = np.stack([rx + off, np.full_like(rx, -p.sway_m)], axis=1)  # right ZMP point
        b = np.stack([lx + off, np.full_like(lx, p.sway_m)], axis=1)  # left ZMP point
        ab = b - a
        proj = np.einsum("ij,ij->i", p.zmp_ref[ds] - a, ab) / np.einsum("ij,ij->i", ab, ab)
        np.testing.assert_allclose(p.left_load[ds], np.clip(proj, 0, 1), atol=1e-12)
        checked += ds.sum()
    assert checked > 100


@pytest.mark.parametrize("interp", ["linear", "spline"])
def test_zmp_reference_interpolates_the_corner_points(interp):
    p = make_pattern(0.08, 0.05, 0.05, cfg=PatternConfig(interpolation=interp))
    off, sway = p.config.zmp_offset_x_m, p.sway_m
    # corner points (t, x, y) of the plan, from its footholds
    corners = [(0.0, off, 0.0), (p.t_walk_start_s, off, 0.0)]
    stance_x = {"left": 0.0, "right": 0.0}
    for fs in p.footholds:
        stance = "right" if fs.side == "left" else "left"
        y = sway if stance == "left" else -sway
        corners += [
            (fs.t_liftoff_s, stance_x[stance] + off, y),
            (fs.t_touchdown_s, stance_x[stance] + off, y),
        ]
        stance_x[fs.side] = fs.x_m
    mid = 0.5 * (stance_x["left"] + stance_x["right"]) + off
    corners += [(p.t_walk_end_s, mid, 0.0), (p.duration_s + 1.0, mid, 0.0)]
    c = np.array(corners)
    if interp == "linear":
        expected = np.stack([np.interp(p.t, c[:, 0], c[:, k]) for k in (1, 2)], axis=1)
    else:
        expected = PchipInterpolator(c[:, 0], c[:, 1:], axis=0)(p.t)
    np.testing.assert_allclose(p.zmp_ref, expected, atol=1e-12)
    # shape-preserving: never beyond the corner values
    assert p.zmp_ref[:, 1].max() <= sway + 1e-15 and p.zmp_ref[:, 1].min() >= -sway - 1e-15
    assert np.all(np.diff(p.zmp_ref[:, 0]) >= -1e-15)


def test_spline_reference_is_smoother_than_linear():
    lin = make_pattern(0.05, 0.05, 0.05, cfg=PatternConfig(interpolation="linear"))
    spl = make_pattern(0.05, 0.05, 0.05, cfg=PatternConfig(interpolation="spline"))
    jump = lambda p: np.abs(np.diff(p.zmp_ref[:, 1], 2)).max()  # noqa: E731
    assert jump(spl) < 0.2 * jump(lin)
    np.testing.assert_array_equal(lin.left_foot, spl.left_foot)


@pytest.mark.parametrize("L, V", [(0.01, 0.15), (0.005, 0.15), (0.005, 0.05)])
def test_very_short_periods_build(L, V):
    p = make_pattern(L, 0.05, V)
    T = L / V
    assert p.step_period_s == pytest.approx(T)
    assert np.all(np.isfinite(p.com)) and np.all(np.isfinite(p.zmp))
    for fs in p.footholds:
        inside = (p.t > fs.t_liftoff_s) & (p.t < fs.t_touchdown_s)
        assert inside.sum() >= 1
    assert np.sum(p.phase == PHASE_LEFT_STANCE) >= 2 and np.sum(p.phase == PHASE_RIGHT_STANCE) >= 2
    # the sway cannot be tracked at 15 Hz (measured 17 mm lateral error), but the plan is sane
    assert np.abs(p.com[:, 1]).max() < p.sway_m
    assert p.planned_com_travel_m == pytest.approx((p.n_steps - 0.5) * L, abs=3e-4)


def test_small_sway_is_not_refused():
    p = make_pattern(0.05, 0.0, 0.05)
    assert np.all(p.zmp_ref[:, 1] == 0.0)
    assert p.left_load[0] == 0.5
    assert set(np.unique(p.left_load[p.phase == PHASE_LEFT_STANCE])) == {1.0}
    make_pattern(0.05, 0.01, 0.05)


@pytest.mark.parametrize(
    "args, name",
    [
        ((0.0, 0.05, 0.05), "step_size_m"),
        ((-0.01, 0.05, 0.05), "step_size_m"),
        ((float("nan"), 0.05, 0.05), "step_size_m"),
        ((0.05, 0.05, 0.0), "speed_mps"),
        ((0.05, 0.05, float("inf")), "speed_mps"),
        ((0.05, -0.01, 0.05), "sway_m"),
        ((0.05, float("nan"), 0.05), "sway_m"),
        ((0.05, 0.05, 0.05, 0), "n_steps"),
        ((0.05, 0.05, 0.05, 2.5), "n_steps"),
        ((0.005, 0.05, 0.5), "dt_s"),  # T = 10 ms: DS = 3.5 ms < one sample
        ((0.1, 0.05, 1e-5), "max_duration_s"),
    ],
)
def test_invalid_inputs_raise_pattern_error(args, name):
    with pytest.raises(PatternError, match=name):
        make_pattern(*args)
    assert issubclass(PatternError, ValueError)


def test_too_short_phase_names_step_size_and_speed():
    with pytest.raises(PatternError, match=r"step_size_m.*speed_mps"):
        make_pattern(0.005, 0.05, 0.5)


@pytest.mark.parametrize(
    "field, value",
    [
        ("com_height_m", 0.0),
        ("dt_s", -0.001),
        ("preview_time_s", 0.001),
        ("r", 0.0),
        ("double_support_fraction", 1.0),
        ("double_support_fraction", 0.0),
        ("swing_height_m", 0.0),
        ("foot_separation_m", float("nan")),
        ("start_hold_s", -1.0),
        ("min_transfer_s", -0.1),
        ("end_hold_s", -0.1),
        ("interpolation", "cubic"),
        ("first_swing", "middle"),
        ("zmp_offset_x_m", "0.03"),
    ],
)
def test_config_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PatternConfig(**{field: value})


def test_config_is_frozen_and_pattern_pickles():
    cfg = PatternConfig()
    assert cfg.n_preview == 320
    with pytest.raises(AttributeError):
        cfg.dt_s = 0.001  # type: ignore[misc]
    p = make_pattern(0.03, 0.05, 0.05, n_steps=2)
    q = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(q.com, p.com)
    assert q.footholds == p.footholds and q.config == p.config


def test_pattern_is_deterministic():
    a = make_pattern(0.04, 0.05, 0.05)
    b = make_pattern(0.04, 0.05, 0.05)
    for name in ("com", "zmp", "left_foot", "right_foot", "left_load", "phase"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_module_exports():
    for name in pat.__all__:
        assert hasattr(pat, name)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("dt_s", 1e-300),
        ("dt_s", 1e-7),
        ("dt_s", 0.5),
        ("preview_time_s", 1e300),
        ("com_height_m", 50.0),
        ("end_hold_s", 1e9),
        ("max_duration_s", 1e9),
        ("swing_height_m", 3.0),
        ("zmp_offset_x_m", -2.0),
    ],
)
def test_every_pattern_setting_has_bounds(name, value):
    """A setting that would ask for a plan of gigabytes (a 1e-7 s sample period, a 1e300 s
    preview) or of no physical meaning is refused with its name and bounds, before any
    array is built (issue 25: such values gave a MemoryError or a traceback)."""
    with pytest.raises(PatternError, match=rf"PatternConfig\.{name} must be in \["):
        PatternConfig(**{name: value})


def test_the_pattern_bounds_refuse_through_the_command_line_in_one_line():
    from support import assert_one_line_error, invoke

    r = invoke(
        "simulate", "--speed", "0.05", "--step-size", "0.05", "--sway", "0.06",
        "--set", "gait.pattern.dt_s=1e-7",
    )  # fmt: skip
    assert_one_line_error(r, "gait.pattern", "dt_s must be in [0.0001, 0.05]")
