"""The trial's initial state when it starts at rest (``SimConfig.start = "rest"``).

A robot placed on undeflected springs drops onto them: the springs take the load within the
first tenths of a second, and the pelvis pitch rings through the settle into the walk
(measured standing at V_d = 0, ``start = "reference"``: the pitch dips to −1.47° at 0.5 s and
is at −1.08° after the 0.3 s settle, where it ends at −1.06°). Starting at rest means starting
at the static equilibrium of the whole robot on its servos: every joint carries the
quasi-static load of the posture it is in, its spring deflected by that load and its motor
where its servo holds it under that load
(:meth:`comanwalk.physics.actuators.SeriesElasticActuators.reset_at_rest`), the links where
that leaves them, and the Waist placed so that the feet lie on their planned places
(:func:`comanwalk.robot.kinematics.base_pose_for_feet`).

The load depends on the posture it bends the robot into (the links sag by τ (1/K_s + 1/K_p)
under the paper's servo, 2–3 mrad at the knees, and the torso leans on the WaistSag spring), so
the equilibrium is found by a fixed-point iteration: start from the plan's feed-forward of
the first sample (the quasi-static torques of the planned posture), then repeatedly take the
quasi-static torques of the posture the last load gives, with the body's weight shared
equally by the two feet (the plan's initial double support, its ZMP at the feet's midpoint)
and the centre of pressure under the whole-body CoM. The load changes by ~10 % in the first
iteration and converges geometrically; :data:`ITERATIONS` leave a change below 1e-6 N·m.
No engine is imported here.
"""

from __future__ import annotations

import numpy as np

from comanwalk.physics.actuators import SeriesElasticActuators
from comanwalk.robot import model
from comanwalk.robot.kinematics import (
    base_pose_for_feet,
    center_of_mass,
    forward_kinematics,
    static_joint_torques,
)

#: Fixed-point iterations of the load (module docstring).
ITERATIONS = 8


def rest_state(
    act: SeriesElasticActuators,
    q_ref0: np.ndarray,
    tau_ff0: np.ndarray,
    base_pos: np.ndarray,
    base_rot: np.ndarray,
    camera_staff: bool = False,
    log_steps: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Put the actuators at rest under the initial posture's load and return the state the
    robot starts in: (Waist position (3,) [m], Waist rotation (3, 3), link angles (15,)
    [rad], the load (15,) [N·m]), world frame.

    Args:
        act: the trial's actuators (reset here; ``log_steps`` preallocates their log).
        q_ref0, tau_ff0: the first reference [rad] and its feed-forward torques [N·m].
        base_pos, base_rot: the planned initial Waist pose, feet on the ground.
    """
    feet = [model.LINK_NAMES.index(model.FOOT_LINKS[s]) for s in ("L", "R")]
    weight_n = model.total_mass_kg(camera_staff) * model.GRAVITY_MPS2
    planned = forward_kinematics(base_pos, base_rot, q_ref0, camera_staff)
    soles = [planned.pos[0, f].copy() for f in feet]
    mid = [0.5 * (soles[0][i] + soles[1][i]) for i in range(2)]
    tau = np.asarray(tau_ff0, dtype=float)
    for _ in range(ITERATIONS):
        q = act.reset_at_rest(q_ref0, tau, tau_ff0)
        pos, rot = base_pose_for_feet(base_pos, base_rot, q_ref0, q, camera_staff)
        frames = forward_kinematics(pos, rot, q, camera_staff)
        com = center_of_mass(frames, camera_staff)[0]
        force, point = {}, {}
        for side, sole in zip(("L", "R"), soles, strict=True):
            force[side] = np.array([[0.0, 0.0, 0.5 * weight_n]])
            point[side] = np.array(
                [[sole[0] + (com[0] - mid[0]), sole[1] + (com[1] - mid[1]), 0.0]]
            )
        tau = static_joint_torques(frames, force, point, camera_staff=camera_staff)[0]
    q = act.reset_at_rest(q_ref0, tau, tau_ff0, log_steps=log_steps)
    pos, rot = base_pose_for_feet(base_pos, base_rot, q_ref0, q, camera_staff)
    return pos, rot, q, tau
