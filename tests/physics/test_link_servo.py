"""The link-position servo (``servo = "link"``): one series-elastic joint tracks a step and a
ramp as the analytic two-inertia closed loop predicts, its design model is stable, a stiff
joint keeps the paper's motor servo, and the robot stands on it."""

import numpy as np
import pytest
from scipy.linalg import expm

from comanwalk import config as cfgmod
from comanwalk.errors import ConfigError
from comanwalk.physics.actuators import (
    SERVOS,
    TORQUE_DRIVE,
    ActuatorConfig,
    SeriesElasticActuators,
    closed_loop_model,
)
from comanwalk.robot import model
from comanwalk.runs.trial import standing_for
from comanwalk.sim.world import simulate
from comanwalk.tools.bench_servo import MAX_STAND_DRIFT_MRAD, MAX_STAND_OSCILLATION_MRAD

DT = 2.5e-4  # the simulator's timestep [s]
LINK_INERTIA = 0.3  # [kg·m²] about the joint axis: a leg about the hip
LOAD = -5.0  # constant load torque on the link [N·m] (gravity pulling it back)


def _model_response(cfg, t_end, q0, rate, load):
    """The continuous closed loop of :func:`closed_loop_model` from rest (x = 0) for
    q_ref = q0 + rate·t, q̇_ref = rate and a constant load: x(t) on the grid k·DT, exactly
    (the matrix exponential of the system augmented with the input's polynomial)."""
    a, b = closed_loop_model(cfg, LINK_INERTIA)
    w0 = b @ np.array([q0, rate, load])
    w1 = b @ np.array([rate, 0.0, 0.0])
    m = np.zeros((7, 7))
    m[:5, :5], m[:5, 5], m[:5, 6], m[5, 6] = a, w1, w0, 1.0
    step = expm(m * DT)
    z = np.zeros(7)
    z[6] = 1.0
    out = np.empty((int(round(t_end / DT)), 5))
    for k in range(out.shape[0]):
        out[k] = z[:5]
        z = step @ z
    return out


def _simulate_joint(cfg, t_end, q0, rate, load):
    """The actuator code on one series-elastic joint whose rigid link (LINK_INERTIA, the
    load) is integrated by semi-implicit Euler at DT, as PyBullet does: q per step [rad] and
    the largest |τ_m| [N·m]."""
    act = SeriesElasticActuators(cfg, DT, series_elastic=np.array([True]))
    act.reset(np.zeros(1))
    n = int(round(t_end / DT))
    q_ref = (q0 + rate * np.arange(n) * DT)[:, None]
    dq_ref = np.full((n, 1), rate)
    u = act.servo_input(q_ref, dq_ref, np.zeros((n, 1)))  # as the simulator precomputes it
    qm_ref = act.motor_reference(q_ref, np.zeros((n, 1)))
    y = np.zeros(2)  # link (q, q̇)
    qs = np.empty(n)
    tau_max = 0.0
    for k in range(n):
        qs[k] = y[0]
        tau = act.step_link(y, u[k], qm_ref[k])[0]
        tau_max = max(tau_max, abs(act.tau_m[0]))
        y[1] += DT * (tau + load) / LINK_INERTIA
        y[0] += DT * y[1]
    return qs, tau_max


@pytest.mark.parametrize(
    ("servo", "q0", "rate"),
    [("link", 0.01, 0.0), ("link", 0.0, 0.05), ("paper", 0.01, 0.0)],
    ids=["link-step", "link-ramp", "paper-step"],
)
def test_one_joint_follows_the_two_inertia_closed_loop(servo, q0, rate):
    """A 0.01 rad step, and a 0.05 rad/s ramp, of the reference with a constant 5 N·m load
    on a 0.3 kg·m² link, for 4 s at dt = 0.25 ms. Bounds from the model:

    * the semi-implicit Euler steps are first-order accurate, so the simulated link may
      differ from the analytic response by about one step's advance of that response,
      dt · max|q̇| (measured: 4e-5 rad, 0.3 % of the peak error);
    * the steady link error is the model's equilibrium: 0 with the link servo (its integral
      acts on the link), the springs' sag −τ_L / K_s = 12.5 mrad with the paper servo (its
      integral zeroes the motor error, and the spring deflects under the load); after 4 s
      the residual of the transient is the model's own e(4 s) − e(∞).
    The amplitudes keep |τ_m| below the 50 N·m limit, where the model (no saturation) holds.
    """
    cfg = ActuatorConfig(servo=servo, **TORQUE_DRIVE)
    t_end = 4.0
    x = _model_response(cfg, t_end, q0, rate, LOAD)
    q, tau_max = _simulate_joint(cfg, t_end, q0, rate, LOAD)
    assert tau_max < cfg.torque_limit_nm
    bound = DT * np.abs(x[:, 1]).max()
    assert np.abs(q - x[:, 0]).max() <= bound
    ref_end = q0 + rate * (q.size - 1) * DT
    e_model_end = ref_end - x[-1, 0]
    e_inf = 0.0 if servo == "link" else -LOAD / cfg.spring_stiffness_nm_per_rad
    a, b = closed_loop_model(cfg, LINK_INERTIA)
    assert _settled_error(a, b, rate, LOAD) == pytest.approx(e_inf, abs=1e-12)
    residual = abs(e_model_end - e_inf)
    assert abs((ref_end - q[-1]) - e_inf) <= residual + bound
    if servo == "link":
        assert abs(ref_end - q[-1]) < 1e-4  # [rad], against 12.5e-3 with the paper servo


def _settled_error(a, b, rate, load):
    """The link error q_ref − q [rad] that the closed loop settles to under q_ref = r0 + rate·t
    and a constant load: the error coordinates ε = x − q_ref·(1, 0, 1, 0, 0) obey
    ε̇ = A ε + B (0, rate, load) − rate·(1, 0, 1, 0, 0) (a common shift of reference, link and
    motor changes no force), whose equilibrium is solved for."""
    shift = np.array([1.0, 0.0, 1.0, 0.0, 0.0])
    assert np.allclose(a @ shift + b[:, 0], 0.0)  # the shift invariance used here
    eps = np.linalg.solve(a, rate * shift - b @ np.array([0.0, rate, load]))
    return -eps[0]


def _design_model_range():
    """The design model's link inertias [kg·m²] and gravity stiffnesses [N·m/rad]: free, and
    an upright pendulum k_g = I g / l with l = 0.42 m (the standing CoM above the ankles)."""
    for inertia in np.geomspace(0.005, 10.0, 25):
        for k_g in (0.0, inertia * model.GRAVITY_MPS2 / 0.42):
            yield inertia, k_g


def test_the_design_model_is_stable_and_damped():
    """Every closed-loop pole of the link servo's design model has a damping ratio ≥ 0.03
    (the gain criterion of comanwalk.physics.actuators; worst ≈ 0.04, the link's mode on its
    spring near I = 0.3 kg·m²)."""
    cfg = ActuatorConfig(servo="link", **TORQUE_DRIVE)
    worst = np.inf
    for inertia, k_g in _design_model_range():
        a, _ = closed_loop_model(cfg, inertia, k_g)
        ev = np.linalg.eigvals(a)
        worst = min(worst, float(np.min(-ev.real / np.abs(ev))))
    assert worst >= 0.03


def _one_step_map(cfg, inertia, k_g):
    """The implemented update (actuator step + semi-implicit Euler link at DT) as the 5×5
    matrix it is at small amplitude (no saturation): column c = the state after one step
    from the unit state c, scaled by 1e-6."""
    act = SeriesElasticActuators(cfg, DT, series_elastic=np.array([True]))
    out = np.empty((5, 5))
    zero = np.zeros(1)
    for c in range(5):
        x = np.zeros(5)
        x[c] = 1e-6
        act.reset(zero)
        act.s[:] = x[2:4]
        act.integral[:] = x[4]
        q, dq = x[0], x[1]
        tau = act.step(np.array([q]), np.array([dq]), zero, zero, zero)[0]
        dq += DT * (tau + k_g * q) / inertia
        q += DT * dq
        out[:, c] = np.array([q, dq, act.s[0], act.s[1], act.integral[0]]) / 1e-6
    return out


def test_the_implemented_update_is_stable_at_the_simulators_timestep():
    """The discrete loop actually computed (not the continuous model) has every eigenvalue
    inside the unit circle over the design model's range at dt = 0.25 ms."""
    cfg = ActuatorConfig(servo="link", **TORQUE_DRIVE)
    radius = max(
        np.abs(np.linalg.eigvals(_one_step_map(cfg, inertia, k_g))).max()
        for inertia, k_g in _design_model_range()
    )
    assert radius < 1.0


def test_a_large_step_saturates_and_recovers_without_a_limit_cycle():
    """A 0.3 rad step on a light link (0.05 kg·m², a foot) with the 5 N·m load asks the PID
    for 300 N·m of spring torque, six times the motor's limit. The demand is limited to
    ±50 N·m before the deflection loop, so the motor leaves saturation and the link settles:
    no saturated step in the last second and the error still shrinking. (Without that limit
    the same step holds the motor saturated in 99.6 % of the steps, a bang-bang oscillation
    with link errors up to 0.26 rad, measured with the limit removed.)"""
    cfg = ActuatorConfig(servo="link", **TORQUE_DRIVE)
    act = SeriesElasticActuators(cfg, DT, series_elastic=np.array([True]))
    act.reset(np.zeros(1))
    q_ref = np.array([0.3])
    u = act.servo_input(q_ref, np.zeros(1), np.zeros(1))
    y = np.zeros(2)
    n = int(round(4.0 / DT))
    err = np.empty(n)
    saturated = np.empty(n, dtype=bool)
    for k in range(n):
        tau = act.step_link(y, u, q_ref)[0]
        saturated[k] = abs(act.tau_m[0]) >= cfg.torque_limit_nm
        y[1] += DT * (tau + LOAD) / 0.05
        y[0] += DT * y[1]
        err[k] = q_ref[0] - y[0]
    assert saturated[:100].any()  # the step does saturate the motor
    last = slice(n - int(round(1.0 / DT)), n)
    assert not saturated[last].any()
    second = slice(n - 2 * int(round(1.0 / DT)), n - int(round(1.0 / DT)))
    assert np.abs(err[last]).max() < np.abs(err[second]).max()
    assert abs(err[-1]) < 0.01 * q_ref[0]


def test_a_stiff_joint_keeps_the_papers_motor_servo_bit_for_bit():
    """On a stiff joint (harmonic drive, no spring sensor) the link servo computes exactly the
    paper servo's torques, on a random sequence of link states and references."""
    rng = np.random.default_rng(5)
    stiff = np.array([False, False])
    acts = [
        SeriesElasticActuators(ActuatorConfig(servo=s, link_damping_nms_per_rad=30.0), DT, stiff)
        for s in ("paper", "link")
    ]
    for act in acts:
        act.reset(np.array([0.1, -0.2]))
    for _ in range(500):
        q, dq, q_ref, dq_ref = rng.normal(scale=0.1, size=(4, 2))
        out = [act.step(q, dq, q_ref, dq_ref, np.zeros(2)) for act in acts]
        assert np.array_equal(out[0], out[1])
        assert np.array_equal(acts[0].tau_m, acts[1].tau_m)


def test_link_is_a_servo_of_the_configuration():
    assert "link" in SERVOS
    cfg = cfgmod.with_overrides(
        cfgmod.Config(), {"sim": {"actuators": {"servo": "link", **TORQUE_DRIVE}}}
    )
    assert cfg.sim.actuators.servo == "link" and cfg.sim.actuators.link
    with pytest.raises(ConfigError, match="compensated"):
        closed_loop_model(ActuatorConfig(servo="compensated"), LINK_INERTIA)
    with pytest.raises(ConfigError, match="link_inertia_kgm2"):
        closed_loop_model(cfg.sim.actuators, 0.0)


def test_the_robot_stands_five_seconds_on_the_link_servo():
    """The initial posture held for 5 s with the link servo. Bounds: the standing acceptance
    of comanwalk.tools.bench_servo (trunk pitch drift from t = 1 s ≤ 5 mrad, oscillation over
    the last second ≤ 2 mrad); the trunk tilt at most half the paper servo's (0.025 rad,
    test_servo.py: its springs sag under the weight); and the link error at the end below a
    tenth of the springs' sag that the link servo is there to remove, the RMS of τ_ff / K_s
    over the series-elastic joints (what the paper servo leaves: τ / K_s). Measured: drift
    1.9 mrad, oscillation 0.17 mrad, tilt 8.4 mrad (in the first tenths of a second, while
    the unloaded springs take the weight), link error 0.009 mrad RMS over the 15 joints
    (paper servo: 8.9 mrad)."""
    cfg = cfgmod.with_overrides(
        cfgmod.Config(), {"sim": {"actuators": {"servo": "link", **TORQUE_DRIVE}}}
    )
    traj = standing_for(5.0, cfg)
    res = simulate(traj, cfg.sim, traces=True)
    assert res.status == "ok" and not res.fell, res.fall_reason
    assert res.max_trunk_tilt_rad < 0.5 * 0.025
    tr = res.traces
    t = tr["t"] - cfg.sim.settle_s
    pitch = tr["base_rpy"][:, 1]
    i1 = int(np.searchsorted(t, 1.0))
    assert abs(pitch[-1] - pitch[i1]) * 1e3 <= MAX_STAND_DRIFT_MRAD
    assert np.ptp(pitch[t >= t[-1] - 1.0]) * 1e3 <= MAX_STAND_OSCILLATION_MRAD
    se = model.IS_SERIES_ELASTIC
    sag = traj.tau_ff[-1][se] / cfg.sim.actuators.spring_stiffness_nm_per_rad
    err = (tr["q"][-1] - tr["q_ref"][-1])[se]
    assert np.sqrt(np.mean(err**2)) < 0.1 * np.sqrt(np.mean(sag**2))
