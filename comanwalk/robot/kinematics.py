"""Forward kinematics, whole-body CoM and quasi-static joint torques of COMAN.

All functions are vectorised over a leading batch axis of N configurations (time samples
of a gait, say). Frames: the world frame has z up; a configuration is the Waist (base)
link-frame pose in the world frame plus the 15 joint angles in
:data:`comanwalk.robot.model.JOINT_NAMES` order.

The arithmetic runs in the compiled kernels of :mod:`comanwalk.robot.kernels` (explicit sums
in a fixed order, scalar ``libm`` calls): the same bits on every CPU, no BLAS, no einsum
(:mod:`comanwalk.exact`). They load on first use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from comanwalk.exact import matrix_quaternion
from comanwalk.robot import model


def _kernels():
    from comanwalk.robot import kernels

    return kernels


@dataclass(frozen=True)
class _Tree:
    parent: np.ndarray  # (16,) parent link index, −1 for the base
    origin: np.ndarray  # (16, 3) child origin in the parent frame [m]
    axis: np.ndarray  # (16, 3) joint axis in the link frame (zeros for the base)
    mass: np.ndarray  # (16,) [kg]
    com: np.ndarray  # (16, 3) CoM in the link frame [m]
    inertia: np.ndarray  # (16, 3, 3) inertia about the CoM, link-frame axes [kg·m²]
    subtree: np.ndarray  # (15, 16) subtree[j, l] = link l is moved by joint j


@lru_cache(maxsize=2)
def _tree(camera_staff: bool = False) -> _Tree:
    lks = model.links(camera_staff)
    n = len(lks)
    parent = np.array([lk.parent for lk in lks], dtype=np.int64)
    subtree = np.zeros((n - 1, n), dtype=bool)
    for j in range(n - 1):
        child = j + 1
        for lidx in range(n):
            k = lidx
            while k >= 0:
                if k == child:
                    subtree[j, lidx] = True
                    break
                k = parent[k]
    return _Tree(
        parent=parent,
        origin=np.array([lk.origin_m for lk in lks]),
        axis=np.array([lk.axis for lk in lks]),
        mass=np.array([lk.mass_kg for lk in lks]),
        com=np.array([lk.com_m for lk in lks]),
        inertia=np.array([lk.inertia_kgm2 for lk in lks]),
        subtree=subtree,
    )


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) about a fixed unit ``axis`` by ``angle`` (N,) [rad]:
    I + sin(θ) K + (1 − cos θ) K², K the cross-product matrix of the axis (a scalar angle
    gives one (3, 3) matrix)."""
    a = np.ascontiguousarray(axis, dtype=float).reshape(3)
    ang = np.asarray(angle, dtype=float)
    flat = np.ascontiguousarray(ang.reshape(-1))
    out = np.empty((flat.shape[0], 3, 3))
    _kernels().axis_rotations(a, flat, out)
    return out.reshape(ang.shape + (3, 3))


def rot_x(a):
    """Rotation about x by ``a`` [rad] (array-valued, shape (..., 3, 3))."""
    return axis_angle_matrix((1.0, 0.0, 0.0), a)


def rot_y(a):
    """Rotation about y by ``a`` [rad]."""
    return axis_angle_matrix((0.0, 1.0, 0.0), a)


def rot_z(a):
    """Rotation about z by ``a`` [rad]."""
    return axis_angle_matrix((0.0, 0.0, 1.0), a)


@dataclass(frozen=True)
class Frames:
    """Link frames of a batch of configurations, in the world frame.

    Attributes:
        rot: (N, 16, 3, 3) link-frame orientations (link frame → world frame).
        pos: (N, 16, 3) link-frame origins [m]; for link i ≥ 1 this is also the position of
            joint i − 1 (every joint sits at its child's frame origin).
        com: (N, 16, 3) link CoM positions [m].
    """

    rot: np.ndarray
    pos: np.ndarray
    com: np.ndarray

    def joint_axes(self, camera_staff: bool = False) -> np.ndarray:
        """(N, 15, 3) joint axes in the world frame."""
        t = _tree(camera_staff)
        out = np.empty((self.rot.shape[0], self.rot.shape[1] - 1, 3))
        _kernels().joint_axes(np.ascontiguousarray(self.rot), t.axis, out)
        return out


def forward_kinematics(
    base_pos: np.ndarray, base_rot: np.ndarray, q: np.ndarray, camera_staff: bool = False
) -> Frames:
    """Link frames for base poses and joint angles.

    Args:
        base_pos: (N, 3) Waist link-frame origin in the world frame [m].
        base_rot: (N, 3, 3) Waist orientation (Waist frame → world frame).
        q: (N, 15) joint angles [rad].
    """
    t = _tree(camera_staff)
    q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
    n = q.shape[0]
    base_pos = np.ascontiguousarray(
        np.broadcast_to(np.atleast_2d(np.asarray(base_pos, dtype=float)), (n, 3))
    )
    base_rot = np.ascontiguousarray(
        np.broadcast_to(np.asarray(base_rot, dtype=float).reshape(-1, 3, 3), (n, 3, 3))
    )
    rot = np.empty((n, 16, 3, 3))
    pos = np.empty((n, 16, 3))
    com = np.empty((n, 16, 3))
    _kernels().forward_kinematics(
        base_pos, base_rot, q, t.parent, t.origin, t.axis, t.com, rot, pos, com
    )
    return Frames(rot=rot, pos=pos, com=com)


def center_of_mass(frames: Frames, camera_staff: bool = False) -> np.ndarray:
    """(N, 3) whole-body CoM in the world frame [m]."""
    com = np.ascontiguousarray(frames.com)
    out = np.empty((com.shape[0], 3))
    _kernels().center_of_mass(_tree(camera_staff).mass, com, out)
    return out


def link_motion(frames: Frames, dt_s: float) -> dict[str, np.ndarray]:
    """Link CoM accelerations, angular velocities and accelerations of a sampled trajectory,
    by central finite differences over its time axis (world frame).

    Returns:
        {"acc": (N, 16, 3) [m/s²], "omega": (N, 16, 3) [rad/s], "alpha": (N, 16, 3) [rad/s²]}
    """
    vel = np.gradient(frames.com, dt_s, axis=0)
    acc = np.gradient(vel, dt_s, axis=0)
    rdot = np.gradient(frames.rot, dt_s, axis=0)
    omega = np.empty(frames.pos.shape)
    _kernels().angular_rates(np.ascontiguousarray(frames.rot), rdot, omega)  # skew(ω) = Ṙ Rᵀ
    alpha = np.gradient(omega, dt_s, axis=0)
    return {"acc": acc, "omega": omega, "alpha": alpha}


def joint_torques(
    frames: Frames,
    foot_force: dict[str, np.ndarray],
    foot_point: dict[str, np.ndarray],
    motion: dict[str, np.ndarray] | None = None,
    g: float = model.GRAVITY_MPS2,
    camera_staff: bool = False,
) -> np.ndarray:
    """Joint torques that produce a configuration's motion (or hold it, quasi-statically).

    For joint j the subtree it moves (the links on the side away from the Waist) obeys
    Newton–Euler about the joint: τ_j a_j plus the moments of gravity, of the ground forces
    on any foot in the subtree and of the joint's constraint (⊥ a_j) equal the rate of change
    of the subtree's angular momentum, Σ (c_l − p_j) × m_l a_l + I_l α_l + ω_l × I_l ω_l.
    Hence τ_j = −a_j · M_j with M_j the moment about p_j of gravity, the ground forces and
    the d'Alembert forces −m_l a_l and moments −(I_l α_l + ω_l × I_l ω_l). Without
    ``motion`` the accelerations are zero: the quasi-static torques the springs must carry.

    Args:
        frames: link frames of N configurations.
        foot_force: {"L": (N, 3), "R": (N, 3)} ground force on each foot, world frame [N].
        foot_point: {"L": (N, 3), "R": (N, 3)} its point of application, world frame [m].
        motion: optional :func:`link_motion` of the same samples.

    Returns:
        (N, 15) joint torques [N·m], positive about the joint axis acting on the child.
    """
    t = _tree(camera_staff)
    n = frames.pos.shape[0]
    foot_links = np.array([model.LINK_NAMES.index(model.FOOT_LINKS[s]) for s in ("L", "R")])
    force = np.ascontiguousarray(np.stack([foot_force["L"], foot_force["R"]], axis=1), float)
    point = np.ascontiguousarray(np.stack([foot_point["L"], foot_point["R"]], axis=1), float)
    dynamic = motion is not None
    if dynamic:
        acc, omega, alpha = (np.ascontiguousarray(motion[k]) for k in ("acc", "omega", "alpha"))
        inertia = _tree(camera_staff).inertia
    else:
        acc = omega = alpha = np.zeros((1, 16, 3))
        inertia = np.zeros((16, 3, 3))
    out = np.empty((n, 15))
    _kernels().joint_torques(
        np.ascontiguousarray(frames.rot),
        np.ascontiguousarray(frames.pos),
        np.ascontiguousarray(frames.com),
        t.mass,
        t.subtree,
        foot_links,
        force,
        point,
        frames.joint_axes(camera_staff),
        float(g),
        acc,
        omega,
        alpha,
        inertia,
        dynamic,
        out,
    )
    return out


def static_joint_torques(
    frames: Frames,
    foot_force: dict[str, np.ndarray],
    foot_point: dict[str, np.ndarray],
    g: float = model.GRAVITY_MPS2,
    camera_staff: bool = False,
) -> np.ndarray:
    """Quasi-static joint torques (N, 15) [N·m] holding a configuration against gravity and
    the given ground forces: :func:`joint_torques` without motion."""
    return joint_torques(frames, foot_force, foot_point, None, g, camera_staff)


def base_pose_for_feet(
    base_pos: np.ndarray,
    base_rot: np.ndarray,
    q_from: np.ndarray,
    q_to: np.ndarray,
    camera_staff: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The Waist pose that keeps the feet where they are when the joints move.

    With the Waist at ``base_pos`` [m] / ``base_rot`` (Waist → world) and joint angles
    ``q_from`` (15,) [rad] the feet have world poses; this returns the Waist pose (position
    (3,) [m], rotation (3, 3)) with which joint angles ``q_to`` put them back: for each foot
    the Waist rotation that restores its orientation, the two averaged (their normalized
    quaternion sum), then the position that restores the mean of the two foot positions
    under that rotation. Exact for a change that moves both feet alike relative to the
    Waist (a symmetric sag of the legs); otherwise the feet's mismatch is split between
    them. Plain float arithmetic (:mod:`comanwalk.exact`).
    """
    feet = [model.LINK_NAMES.index(model.FOOT_LINKS[s]) for s in ("L", "R")]
    zero, eye = np.zeros(3), np.eye(3)
    old = forward_kinematics(zero, eye, q_from, camera_staff)
    new = forward_kinematics(zero, eye, q_to, camera_staff)
    rb = [[float(base_rot[i][j]) for j in range(3)] for i in range(3)]
    pb = [float(v) for v in base_pos]
    quats = []
    for f in feet:
        r_world = _mul3(rb, old.rot[0, f])
        quats.append(matrix_quaternion(_mul3(r_world, _transpose3(new.rot[0, f]))))
    qa, qb = quats
    if sum(a * b for a, b in zip(qa, qb, strict=True)) < 0.0:
        qb = tuple(-v for v in qb)
    qs = [a + b for a, b in zip(qa, qb, strict=True)]
    norm = math.sqrt(((qs[0] * qs[0] + qs[1] * qs[1]) + qs[2] * qs[2]) + qs[3] * qs[3])
    rot = _quat_matrix([v / norm for v in qs])
    pos = [0.0, 0.0, 0.0]
    for f in feet:
        world = _add3(pb, _mulv3(rb, old.pos[0, f]))
        moved = _mulv3(rot, new.pos[0, f])
        for i in range(3):
            pos[i] += 0.5 * (world[i] - moved[i])
    return np.array(pos), np.array(rot)


def _mul3(a, b) -> list[list[float]]:
    return [
        [(float(a[i][0]) * float(b[0][j]) + float(a[i][1]) * float(b[1][j]))
         + float(a[i][2]) * float(b[2][j]) for j in range(3)]
        for i in range(3)
    ]  # fmt: skip


def _mulv3(a, v) -> list[float]:
    return [
        (float(a[i][0]) * float(v[0]) + float(a[i][1]) * float(v[1])) + float(a[i][2]) * float(v[2])
        for i in range(3)
    ]


def _add3(a, b) -> list[float]:
    return [float(a[i]) + float(b[i]) for i in range(3)]


def _transpose3(a) -> list[list[float]]:
    return [[float(a[j][i]) for j in range(3)] for i in range(3)]


def _quat_matrix(q) -> list[list[float]]:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ]
