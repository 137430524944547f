"""Closed-form leg inverse kinematics of COMAN (paper §3, Fig. 5 "inverse kinematics").

COMAN's three hip axes (HipSag → HipLat → HipYaw, in that order from the pelvis) meet at
the hip centre and its two ankle axes (AnkLat → AnkSag) meet at the ankle centre; thigh
and shank lie along the leg's local z axis with no lateral offsets. So, with the hip
centre H, the ankle centre A and the foot orientation R_f all in the world frame:

1. r = R_fᵀ (H − A), the hip seen from the foot, fixes the knee through the law of cosines
   (KneeSag ≥ 0 is flexion), then the ankle roll d and pitch e in closed form;
2. the remaining hip rotation R_pᵀ R_thigh = R_y(HipSag) R_x(HipLat) R_z(HipYaw) is a
   Y-X-Z Euler decomposition. (This order is why a flat foot under a pitched and rolled hip
   needs a non-zero hip yaw.)

Everything is vectorised over N samples. The left and right legs use the same axes (not
mirrored), so the same formulas serve both; only the hip centre differs. The arithmetic is
:func:`comanwalk.robot.kernels.leg_ik` (compiled, the same bits on every CPU).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from comanwalk.robot import model


@dataclass(frozen=True)
class LegIKResult:
    """Joint angles of one leg for N samples.

    Attributes:
        q: (N, 6) [rad] in the order HipSag, HipLat, HipYaw, KneeSag, AnkLat, AnkSag.
        reachable: (N,) False where the ankle is farther from the hip than the leg reaches
            (or closer than a fully folded knee allows).
    """

    q: np.ndarray
    reachable: np.ndarray


def leg_ik(
    side: str,
    pelvis_pos: np.ndarray,
    pelvis_rot: np.ndarray,
    ankle_pos: np.ndarray,
    foot_rot: np.ndarray,
) -> LegIKResult:
    """Joint angles placing one ankle frame at a commanded pose.

    Args:
        side: "L" or "R".
        pelvis_pos: (N, 3) Waist frame origin, world frame [m].
        pelvis_rot: (N, 3, 3) Waist orientation (Waist → world).
        ankle_pos: (N, 3) ankle centre (Foot link frame origin), world frame [m].
        foot_rot: (N, 3, 3) Foot link orientation (foot → world).
    """
    from comanwalk.robot import kernels

    ankle_pos = np.ascontiguousarray(np.atleast_2d(np.asarray(ankle_pos, dtype=float)))
    n = ankle_pos.shape[0]

    def stack(a, shape):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), shape))

    pelvis_pos = stack(np.atleast_2d(pelvis_pos), (n, 3))
    pelvis_rot = stack(np.asarray(pelvis_rot, dtype=float).reshape(-1, 3, 3), (n, 3, 3))
    foot_rot = stack(np.asarray(foot_rot, dtype=float).reshape(-1, 3, 3), (n, 3, 3))
    q = np.empty((n, 6))
    reachable = np.empty(n, dtype=bool)
    kernels.leg_ik(
        np.asarray(model.HIP_CENTER_M[side], dtype=float),
        pelvis_pos,
        pelvis_rot,
        ankle_pos,
        foot_rot,
        model.THIGH_LENGTH_M,
        model.SHANK_LENGTH_M,
        q,
        reachable,
    )
    return LegIKResult(q=q, reachable=reachable)


def limit_violations(q: np.ndarray, margin_rad: float = 0.0) -> list[str]:
    """Names of the joints whose angles in ``q`` (N, 15) leave their limits (minus a margin)."""
    lim = model.joint_limits_rad()
    q = np.atleast_2d(q)
    bad = (q < lim[:, 0] + margin_rad) | (q > lim[:, 1] - margin_rad)
    return [model.JOINT_NAMES[j] for j in np.flatnonzero(bad.any(axis=0))]
