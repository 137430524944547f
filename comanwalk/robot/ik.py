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
mirrored), so the same formulas serve both; only the hip centre differs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from comanwalk.robot import model
from comanwalk.robot.kinematics import rot_x, rot_y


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
    l1, l2 = model.THIGH_LENGTH_M, model.SHANK_LENGTH_M
    pelvis_pos = np.atleast_2d(pelvis_pos)
    ankle_pos = np.atleast_2d(ankle_pos)
    pelvis_rot = np.asarray(pelvis_rot).reshape(-1, 3, 3)
    foot_rot = np.asarray(foot_rot).reshape(-1, 3, 3)
    hip = pelvis_pos + pelvis_rot @ model.HIP_CENTER_M[side]
    r = np.einsum("nji,nj->ni", foot_rot, hip - ankle_pos)  # R_fᵀ (H − A)
    c2 = np.einsum("ni,ni->n", r, r)
    cos_k = (c2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    reachable = np.abs(cos_k) <= 1.0
    knee = np.arccos(np.clip(cos_k, -1.0, 1.0))
    x = -l1 * np.sin(knee)
    z = l1 * np.cos(knee) + l2
    ank_lat = np.arcsin(np.clip(r[:, 1] / z, -1.0, 1.0))
    w = z * np.cos(ank_lat)
    ank_sag = np.arctan2(r[:, 2], r[:, 0]) - np.arctan2(w, x)
    ank_sag = (ank_sag + np.pi) % (2.0 * np.pi) - np.pi
    # Thigh (HipYaw child) orientation: R_f (R_y(k) R_x(d) R_y(e))ᵀ
    r_knee_foot = rot_y(knee) @ rot_x(ank_lat) @ rot_y(ank_sag)
    m = np.einsum("nji,njk->nik", pelvis_rot, foot_rot @ np.transpose(r_knee_foot, (0, 2, 1)))
    hip_lat = np.arcsin(np.clip(-m[:, 1, 2], -1.0, 1.0))
    hip_yaw = np.arctan2(m[:, 1, 0], m[:, 1, 1])
    hip_sag = np.arctan2(m[:, 0, 2], m[:, 2, 2])
    q = np.stack([hip_sag, hip_lat, hip_yaw, knee, ank_lat, ank_sag], axis=1)
    return LegIKResult(q=q, reachable=reachable)


def limit_violations(q: np.ndarray, margin_rad: float = 0.0) -> list[str]:
    """Names of the joints whose angles in ``q`` (N, 15) leave their limits (minus a margin)."""
    lim = model.joint_limits_rad()
    q = np.atleast_2d(q)
    bad = (q < lim[:, 0] + margin_rad) | (q > lim[:, 1] - margin_rad)
    return [model.JOINT_NAMES[j] for j in np.flatnonzero(bad.any(axis=0))]
