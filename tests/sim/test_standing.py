"""Standing on the Table-1 ground: load, steadiness, heel/toe split, spring deflections,
determinism."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from comanwalk.gait import planner as gait
from comanwalk.physics.actuators import TORQUE_DRIVE, ActuatorConfig
from comanwalk.robot import kinematics, model
from comanwalk.sim import world as sim
from comanwalk.sim.config import SimConfig

MG = model.total_mass_kg() * model.GRAVITY_MPS2
SEA = ["RKneeSag", "LKneeSag", "RAnkSag", "LAnkSag"]


#: The standing tests hold the planned posture with the compensated servo (the springs
#: pre-deflected, the links on their references), so that the ground's statics are measured
#: at a known posture; the paper servo's standing is tested in test_servo.py.
COMPENSATED = ActuatorConfig(servo="compensated", **TORQUE_DRIVE)


@pytest.fixture(scope="module")
def stand():
    """5 s holding the initial posture with the CoM over the ankles (x = 0 in the ankle
    frame), so that heel and toe carry unequal loads (the heel at -0.07 m carries 65 %)."""
    traj = gait.standing_trajectory(5.0, zmp_offset_x_m=0.0)
    res = sim.simulate(traj, SimConfig(trace_every=1, actuators=COMPENSATED), traces=True)
    return traj, res


@pytest.fixture(scope="module")
def stand_default():
    """5 s in the default initial posture (CoM over the sole centre, 3 cm ahead of the
    ankles), where the ankle springs carry a clear load."""
    traj = gait.standing_trajectory(5.0)
    res = sim.simulate(traj, SimConfig(trace_every=50, actuators=COMPENSATED), traces=True)
    return traj, res


def _last_second(res):
    t = res.traces["t"]
    return t > t[-1] - 1.0


def test_stands_for_5_s(stand, stand_default):
    """Not fallen, and the pelvis stays within 0.01 rad of upright (measured: 2.5 mrad with
    the CoM over the ankles, where the heel-loaded soles sink unevenly into the ground;
    6e-6 rad over the sole centre)."""
    for _, res in (stand, stand_default):
        assert res.status == "ok" and not res.fell, res.fall_reason
        assert res.sim_time_s >= 5.0
        assert res.max_trunk_tilt_rad < 0.01


def test_vertical_contact_force_equals_weight_within_1_percent(stand):
    _, res = stand
    fz = res.traces["foot_fz"].sum(axis=1)[_last_second(res)]
    assert fz.mean() == pytest.approx(MG, rel=0.01)


def test_no_hidden_limit_cycle(stand):
    """Bound: the step-to-step variation of the summed vertical force stays below 0.5 % of
    the weight and no corner ever unloads. At dt = 0.5 ms the same stance shows a 12 %
    standard deviation (measured with this code), so the bound separates a steady stance
    from the chattering one by more than an order of magnitude."""
    _, res = stand
    last = _last_second(res)
    fz = res.traces["foot_fz"].sum(axis=1)[last]
    assert np.abs(np.diff(fz)).max() < 0.005 * MG
    assert fz.std() < 0.005 * MG
    assert res.traces["corner_fz"][last].min() > 0.0


def test_heel_toe_split_matches_the_com_statics(stand):
    _, res = stand
    last = _last_second(res)
    cz = res.traces["corner_fz"][last].mean(axis=0)  # TL TR HR HL for L then R
    toe_share = (cz[[0, 1, 4, 5]].sum()) / cz.sum()
    # Whole-body CoM x in the ankle frame (feet at x = 0, flat).
    com_x = res.traces["com"][last, 0].mean()
    ankle_x = np.mean([p[0][0] for p in res.traces["foot_pos"][last]])
    x = com_x - ankle_x
    expected = (x - model.HEEL_X_M) / (model.TOE_X_M - model.HEEL_X_M)
    assert toe_share == pytest.approx(expected, rel=0.10)
    assert 0.25 < expected < 0.45  # the CoM is over the ankles, off the sole's centre


def test_springs_carry_the_gravity_torque(stand_default):
    """Knee and ankle deflections q_m - q equal the quasi-static joint torque / K_s within 10 %,
    with the torque computed from the measured posture and the measured foot loads."""
    _, res = stand_default
    tr = res.traces
    i = -1
    base_rot = Rotation.from_quat(tr["base_quat"][i]).as_matrix()
    fr = kinematics.forward_kinematics(tr["base_pos"][i][None], base_rot[None], tr["q"][i][None])
    force, point = {}, {}
    for side, sl in (("L", slice(0, 4)), ("R", slice(4, 8))):
        li = model.LINK_NAMES.index(model.FOOT_LINKS[side])
        corners = fr.pos[0, li] + model.SOLE_CORNERS_M @ fr.rot[0, li].T
        fz = tr["corner_fz"][i][sl]
        force[side] = np.array([[0.0, 0.0, fz.sum()]])
        point[side] = (fz @ corners / fz.sum())[None]
    tau = kinematics.static_joint_torques(fr, force, point)[0]
    k = model.SPRING_STIFFNESS_NM_PER_RAD
    defl = tr["qm"][i] - tr["q"][i]
    for name in SEA:
        j = model.JOINT_INDEX[name]
        assert abs(tau[j]) > 1.0  # a real load, not a near-zero torque
        assert defl[j] == pytest.approx(tau[j] / k, rel=0.10), name


def _stand_result(duration):
    return sim.simulate(gait.standing_trajectory(duration)).to_dict()


def _strip(d):
    return {k: v for k, v in d.items() if k != "wall_time_s"}


def test_deterministic_across_processes_and_after_another_trial():
    from joblib import Parallel, delayed

    here = _strip(_stand_result(0.5))
    sim.simulate(gait.standing_trajectory(0.8, com_height_m=0.49))  # a different trial first
    again = _strip(_stand_result(0.5))
    assert again == here
    other = Parallel(n_jobs=2, backend="loky")(delayed(_stand_result)(0.5) for _ in range(2))
    assert [_strip(o) for o in other] == [here, here]


def test_pybullet_ground_alternative_holds_the_weight_at_twice_the_timestep():
    """The selectable engine contact (ground.model = "pybullet") is steady at dt = 0.5 ms,
    where the faithful explicit corner law chatters; it carries m*g like the faithful one."""
    from comanwalk.physics.ground import GroundConfig

    cfg = SimConfig(timestep_s=0.0005, trace_every=1, ground=GroundConfig(model="pybullet"))
    res = sim.simulate(gait.standing_trajectory(2.0), cfg, traces=True)
    assert not res.fell
    last = _last_second(res)
    fz = res.traces["foot_fz"].sum(axis=1)[last]
    assert fz.mean() == pytest.approx(MG, rel=0.01)
    assert fz.std() < 0.005 * MG
