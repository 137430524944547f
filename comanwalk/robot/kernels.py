"""Compiled arithmetic of the kinematics: forward kinematics, whole-body CoM, leg IK, joint
torques (numba, no fastmath; :mod:`comanwalk.exact` says why).

Every product is written out as a sum in a fixed order, ``(a₀b₀ + a₁b₁) + a₂b₂``, and every
transcendental function is a scalar ``libm`` call, so a plan is the same to the last bit on
any x86-64 CPU. :mod:`comanwalk.robot.kinematics` and :mod:`comanwalk.robot.ik` are the
interfaces (arrays in, arrays out, units and frames documented there); this module is
imported on first use, so that reading a configuration does not load numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from comanwalk import _numba_cache
from comanwalk.exact import check_numba

check_numba()
_numba_cache.install()


@njit(cache=True)
def axis_rotations(axis, angle, out):
    """out[n] = I + sin(angle[n]) K + (1 − cos(angle[n])) K K, K the cross-product matrix
    of the unit ``axis`` (3,): rotation matrices (N, 3, 3) about a fixed axis."""
    k = np.zeros((3, 3))
    k[0, 1], k[0, 2] = -axis[2], axis[1]
    k[1, 0], k[1, 2] = axis[2], -axis[0]
    k[2, 0], k[2, 1] = -axis[1], axis[0]
    kk = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            kk[i, j] = (k[i, 0] * k[0, j] + k[i, 1] * k[1, j]) + k[i, 2] * k[2, j]
    for n in range(angle.shape[0]):
        s = math.sin(angle[n])
        omc = 1.0 - math.cos(angle[n])
        for i in range(3):
            for j in range(3):
                eye = 1.0 if i == j else 0.0
                out[n, i, j] = (eye + s * k[i, j]) + omc * kk[i, j]


@njit(cache=True, inline="always")
def _mat_mul(a, b, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = (a[i, 0] * b[0, j] + a[i, 1] * b[1, j]) + a[i, 2] * b[2, j]


@njit(cache=True)
def matmul3(a, b, out):
    """out[n] = a[n] b[n] for stacks of 3 × 3 matrices (N, 3, 3)."""
    for n in range(a.shape[0]):
        _mat_mul(a[n], b[n], out[n])


@njit(cache=True, inline="always")
def _axis_matrices(axis, kmat, kk):
    """kmat[i] = K, kk[i] = K K for each link's unit joint axis ``axis[i]`` (link 0, the
    base, has none)."""
    for i in range(1, axis.shape[0]):
        a = axis[i]
        kmat[i, 0, 1], kmat[i, 0, 2] = -a[2], a[1]
        kmat[i, 1, 0], kmat[i, 1, 2] = a[2], -a[0]
        kmat[i, 2, 0], kmat[i, 2, 1] = -a[1], a[0]
        _mat_mul(kmat[i], kmat[i], kk[i])


@njit(cache=True, inline="always")
def _frames_of(base_pos, base_rot, sn, cs, parent, origin, kmat, kk, rot, pos, rj):
    """One configuration's link frames into ``rot`` (L, 3, 3) and ``pos`` (L, 3), world
    frame, from the sines ``sn`` and cosines ``cs`` of its joint angles (``rj`` is 3 × 3
    scratch): the arithmetic of :func:`forward_kinematics`."""
    for r in range(3):
        pos[0, r] = base_pos[r]
        for c in range(3):
            rot[0, r, c] = base_rot[r, c]
    for i in range(1, parent.shape[0]):
        p = parent[i]
        rp = rot[p]
        o = origin[i]
        for r in range(3):
            pos[i, r] = pos[p, r] + ((rp[r, 0] * o[0] + rp[r, 1] * o[1]) + rp[r, 2] * o[2])
        s = sn[i - 1]
        omc = 1.0 - cs[i - 1]
        for r in range(3):
            for c in range(3):
                eye = 1.0 if r == c else 0.0
                rj[r, c] = (eye + s * kmat[i, r, c]) + omc * kk[i, r, c]
        _mat_mul(rp, rj, rot[i])


@njit(cache=True, inline="always")
def _link_com(rot, pos, com_local, i, r):
    """Component ``r`` of link ``i``'s CoM in the world frame."""
    ri = rot[i]
    cl = com_local[i]
    return pos[i, r] + ((ri[r, 0] * cl[0] + ri[r, 1] * cl[1]) + ri[r, 2] * cl[2])


@njit(cache=True)
def forward_kinematics(base_pos, base_rot, q, parent, origin, axis, com_local, rot, pos, com):
    """Link frames of N configurations into ``rot`` (N, L, 3, 3), ``pos`` (N, L, 3) and
    ``com`` (N, L, 3), world frame: link i ≥ 1 hangs on joint i − 1 (angle ``q[:, i − 1]``,
    unit axis ``axis[i]`` in the link frame) at ``origin[i]`` in its parent's frame;
    ``com_local[l]`` is link l's CoM in its own frame."""
    n_links = parent.shape[0]
    kmat = np.zeros((n_links, 3, 3))
    kk = np.zeros((n_links, 3, 3))
    _axis_matrices(axis, kmat, kk)
    rj = np.empty((3, 3))
    sn = np.empty(q.shape[1])
    cs = np.empty(q.shape[1])
    for n in range(q.shape[0]):
        for j in range(q.shape[1]):
            sn[j] = math.sin(q[n, j])
            cs[j] = math.cos(q[n, j])
        _frames_of(base_pos[n], base_rot[n], sn, cs, parent, origin, kmat, kk, rot[n], pos[n], rj)
        for i in range(n_links):
            for r in range(3):
                com[n, i, r] = _link_com(rot[n], pos[n], com_local, i, r)


@njit(cache=True)
def center_of_mass(mass, com, out):
    """out[n] = Σ_l m_l c_{n,l} / Σ_l m_l (links in order): the whole-body CoM (N, 3)."""
    m_total = 0.0
    for lk in range(mass.shape[0]):
        m_total += mass[lk]
    for n in range(com.shape[0]):
        for r in range(3):
            acc = 0.0
            for lk in range(mass.shape[0]):
                acc += mass[lk] * com[n, lk, r]
            out[n, r] = acc / m_total


@njit(cache=True)
def joint_axes(rot, axis, out):
    """out[n, j] = rot[n, j + 1] axis[j + 1]: the joints' axes (N, J, 3) in the world frame."""
    for n in range(rot.shape[0]):
        for j in range(out.shape[1]):
            rr = rot[n, j + 1]
            a = axis[j + 1]
            for r in range(3):
                out[n, j, r] = (rr[r, 0] * a[0] + rr[r, 1] * a[1]) + rr[r, 2] * a[2]


@njit(cache=True)
def angular_rates(rot, rdot, out):
    """ω of every link (N, L, 3) from its orientation R and rate Ṙ: the axial vector of
    ½ (Ṙ Rᵀ − (Ṙ Rᵀ)ᵀ)."""
    w = np.empty((3, 3))
    for n in range(rot.shape[0]):
        for lk in range(rot.shape[1]):
            r, d = rot[n, lk], rdot[n, lk]
            for i in range(3):
                for j in range(3):
                    w[i, j] = (d[i, 0] * r[j, 0] + d[i, 1] * r[j, 1]) + d[i, 2] * r[j, 2]
            out[n, lk, 0] = 0.5 * (w[2, 1] - w[1, 2])
            out[n, lk, 1] = 0.5 * (w[0, 2] - w[2, 0])
            out[n, lk, 2] = 0.5 * (w[1, 0] - w[0, 1])


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def joint_torques(
    rot,
    pos,
    com,
    mass,
    subtree,
    foot_links,
    foot_force,
    foot_point,
    axes,
    g,
    acc,
    omega,
    alpha,
    inertia,
    dynamic,
    out,
):
    """Joint torques (N, J) [N·m] of N configurations: τ_j = −a_j · M_j, M_j the moment
    about joint j of gravity, the ground forces ``foot_force`` (N, 2, 3) at ``foot_point``
    (N, 2, 3) on the feet ``foot_links`` in its subtree and, with ``dynamic``, the
    d'Alembert forces −m_l a_l and moments −(I_l α_l + ω_l × I_l ω_l) of its links
    (:func:`comanwalk.robot.kinematics.joint_torques` states the derivation). ``subtree``
    (J, L) marks the links joint j moves, ``axes`` (N, J, 3) the world-frame joint axes."""
    n_links = mass.shape[0]
    n_joints = subtree.shape[0]
    n_pts = n_links + 2
    pts = np.empty((n_pts, 3))
    frc = np.empty((n_pts, 3))
    mom = np.empty((n_pts, 3))
    spin = np.zeros((n_links, 3))
    iw = np.empty((3, 3))
    tmp = np.empty((3, 3))
    member = np.zeros((n_joints, n_pts), dtype=np.bool_)
    for j in range(n_joints):
        for lk in range(n_links):
            member[j, lk] = subtree[j, lk]
        for f in range(2):
            member[j, n_links + f] = subtree[j, foot_links[f]]
    for n in range(rot.shape[0]):
        for lk in range(n_links):
            for r in range(3):
                pts[lk, r] = com[n, lk, r]
            fx, fy, fz = 0.0, 0.0, -g * mass[lk]
            if dynamic:
                fx -= mass[lk] * acc[n, lk, 0]
                fy -= mass[lk] * acc[n, lk, 1]
                fz -= mass[lk] * acc[n, lk, 2]
            frc[lk, 0], frc[lk, 1], frc[lk, 2] = fx, fy, fz
        for f in range(2):
            for r in range(3):
                pts[n_links + f, r] = foot_point[n, f, r]
                frc[n_links + f, r] = foot_force[n, f, r]
        for p in range(n_pts):
            c = _cross(pts[p, 0], pts[p, 1], pts[p, 2], frc[p, 0], frc[p, 1], frc[p, 2])
            mom[p, 0], mom[p, 1], mom[p, 2] = c
        if dynamic:
            for lk in range(n_links):
                r_l = rot[n, lk]
                for i in range(3):
                    for k in range(3):
                        tmp[i, k] = (
                            r_l[i, 0] * inertia[lk, 0, k] + r_l[i, 1] * inertia[lk, 1, k]
                        ) + r_l[i, 2] * inertia[lk, 2, k]
                for i in range(3):
                    for k in range(3):
                        iw[i, k] = (tmp[i, 0] * r_l[k, 0] + tmp[i, 1] * r_l[k, 1]) + tmp[
                            i, 2
                        ] * r_l[k, 2]
                w0, w1, w2 = omega[n, lk, 0], omega[n, lk, 1], omega[n, lk, 2]
                a0, a1, a2 = alpha[n, lk, 0], alpha[n, lk, 1], alpha[n, lk, 2]
                h0 = (iw[0, 0] * w0 + iw[0, 1] * w1) + iw[0, 2] * w2
                h1 = (iw[1, 0] * w0 + iw[1, 1] * w1) + iw[1, 2] * w2
                h2 = (iw[2, 0] * w0 + iw[2, 1] * w1) + iw[2, 2] * w2
                c = _cross(w0, w1, w2, h0, h1, h2)
                spin[lk, 0] = ((iw[0, 0] * a0 + iw[0, 1] * a1) + iw[0, 2] * a2) + c[0]
                spin[lk, 1] = ((iw[1, 0] * a0 + iw[1, 1] * a1) + iw[1, 2] * a2) + c[1]
                spin[lk, 2] = ((iw[2, 0] * a0 + iw[2, 1] * a1) + iw[2, 2] * a2) + c[2]
        for j in range(n_joints):
            m0 = m1 = m2 = 0.0
            s0 = s1 = s2 = 0.0
            for p in range(n_pts):
                if member[j, p]:
                    m0 += mom[p, 0]
                    m1 += mom[p, 1]
                    m2 += mom[p, 2]
                    s0 += frc[p, 0]
                    s1 += frc[p, 1]
                    s2 += frc[p, 2]
            if dynamic:
                for lk in range(n_links):
                    if subtree[j, lk]:
                        m0 -= spin[lk, 0]
                        m1 -= spin[lk, 1]
                        m2 -= spin[lk, 2]
            jp = pos[n, j + 1]
            c = _cross(jp[0], jp[1], jp[2], s0, s1, s2)
            a = axes[n, j]
            out[n, j] = -((a[0] * (m0 - c[0]) + a[1] * (m1 - c[1])) + a[2] * (m2 - c[2]))


@njit(cache=True, inline="always")
def _clip1(x):
    if x < -1.0:
        return -1.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True, inline="always")
def _rot_x(s, c, out):
    """Rotation about x by the angle whose sine and cosine are ``s`` and ``c``."""
    out[0, 0], out[0, 1], out[0, 2] = 1.0, 0.0, 0.0
    out[1, 0], out[1, 1], out[1, 2] = 0.0, c, -s
    out[2, 0], out[2, 1], out[2, 2] = 0.0, s, c


@njit(cache=True, inline="always")
def _rot_y(s, c, out):
    """Rotation about y by the angle whose sine and cosine are ``s`` and ``c``."""
    out[0, 0], out[0, 1], out[0, 2] = c, 0.0, s
    out[1, 0], out[1, 1], out[1, 2] = 0.0, 1.0, 0.0
    out[2, 0], out[2, 1], out[2, 2] = -s, 0.0, c


@njit(cache=True, inline="always")
def _leg_ik_of(hip_local, pelvis_pos, rp, ankle_pos, rf, l1, l2, q, k0, sn, cs, scratch, d):
    """One sample of :func:`leg_ik`: the leg's six angles into ``q[k0:k0 + 6]``, and the
    sines and cosines it computed of the last three (knee, ankle roll, ankle pitch) into
    ``sn[k0 + 3:k0 + 6]`` and ``cs[k0 + 3:k0 + 6]``; returns whether the ankle is within
    reach. ``scratch`` (6, 3, 3) and ``d`` (3,) are scratch."""
    ry_k, rx_d, ry_e = scratch[0], scratch[1], scratch[2]
    t1, rkf, fr = scratch[3], scratch[4], scratch[5]
    pi = math.pi
    for i in range(3):
        hip_i = pelvis_pos[i] + (
            (rp[i, 0] * hip_local[0] + rp[i, 1] * hip_local[1]) + rp[i, 2] * hip_local[2]
        )
        d[i] = hip_i - ankle_pos[i]
    r0 = (rf[0, 0] * d[0] + rf[1, 0] * d[1]) + rf[2, 0] * d[2]  # R_fᵀ (H − A)
    r1 = (rf[0, 1] * d[0] + rf[1, 1] * d[1]) + rf[2, 1] * d[2]
    r2 = (rf[0, 2] * d[0] + rf[1, 2] * d[1]) + rf[2, 2] * d[2]
    c2 = (r0 * r0 + r1 * r1) + r2 * r2
    cos_k = (c2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    reachable = abs(cos_k) <= 1.0
    knee = math.acos(_clip1(cos_k))
    s_k, c_k = math.sin(knee), math.cos(knee)
    x = -l1 * s_k
    z = l1 * c_k + l2
    ank_lat = math.asin(_clip1(r1 / z))
    s_d, c_d = math.sin(ank_lat), math.cos(ank_lat)
    w = z * c_d
    ank_sag = math.atan2(r2, r0) - math.atan2(w, x)
    ank_sag = (ank_sag + pi) % (2.0 * pi) - pi
    s_e, c_e = math.sin(ank_sag), math.cos(ank_sag)
    sn[k0 + 3], sn[k0 + 4], sn[k0 + 5] = s_k, s_d, s_e
    cs[k0 + 3], cs[k0 + 4], cs[k0 + 5] = c_k, c_d, c_e
    # Thigh (HipYaw child) orientation in the pelvis frame:
    # R_pᵀ R_f (R_y(knee) R_x(ank_lat) R_y(ank_sag))ᵀ
    _rot_y(s_k, c_k, ry_k)
    _rot_x(s_d, c_d, rx_d)
    _rot_y(s_e, c_e, ry_e)
    _mat_mul(ry_k, rx_d, t1)
    _mat_mul(t1, ry_e, rkf)
    for i in range(3):
        for j in range(3):
            fr[i, j] = (rf[i, 0] * rkf[j, 0] + rf[i, 1] * rkf[j, 1]) + rf[i, 2] * rkf[j, 2]
    m10 = (rp[0, 1] * fr[0, 0] + rp[1, 1] * fr[1, 0]) + rp[2, 1] * fr[2, 0]
    m11 = (rp[0, 1] * fr[0, 1] + rp[1, 1] * fr[1, 1]) + rp[2, 1] * fr[2, 1]
    m12 = (rp[0, 1] * fr[0, 2] + rp[1, 1] * fr[1, 2]) + rp[2, 1] * fr[2, 2]
    m02 = (rp[0, 0] * fr[0, 2] + rp[1, 0] * fr[1, 2]) + rp[2, 0] * fr[2, 2]
    m22 = (rp[0, 2] * fr[0, 2] + rp[1, 2] * fr[1, 2]) + rp[2, 2] * fr[2, 2]
    q[k0] = math.atan2(m02, m22)
    q[k0 + 1] = math.asin(_clip1(-m12))
    q[k0 + 2] = math.atan2(m10, m11)
    q[k0 + 3] = knee
    q[k0 + 4] = ank_lat
    q[k0 + 5] = ank_sag
    return reachable


@njit(cache=True)
def leg_ik(hip_local, pelvis_pos, pelvis_rot, ankle_pos, foot_rot, l1, l2, q, reachable):
    """Closed-form IK of one leg for N samples into ``q`` (N, 6) [rad] (HipSag, HipLat,
    HipYaw, KneeSag, AnkLat, AnkSag) and ``reachable`` (N,) (:mod:`comanwalk.robot.ik`
    derives it): ``hip_local`` the hip centre in the Waist frame, the pelvis and foot poses
    and the ankle centre in the world frame, ``l1``/``l2`` thigh and shank [m]."""
    scratch = np.empty((6, 3, 3))
    d = np.empty(3)
    sn = np.empty(6)
    cs = np.empty(6)
    for n in range(q.shape[0]):
        reachable[n] = _leg_ik_of(
            hip_local,
            pelvis_pos[n],
            pelvis_rot[n],
            ankle_pos[n],
            foot_rot[n],
            l1,
            l2,
            q[n],
            0,
            sn,
            cs,
            scratch,
            d,
        )


@njit(cache=True)
def posture_iterations(
    com_target,
    ankle_l,
    ankle_r,
    hip_l,
    hip_r,
    k_l,
    k_r,
    l1,
    l2,
    parent,
    origin,
    axis,
    com_local,
    mass,
    iterations,
    tol_m,
    pelvis,
    q,
    reachable,
):
    """The fixed-point iterations of :func:`comanwalk.gait.planner.whole_body_posture`, one
    sample at a time: leg IK of both legs (angles into ``q[:, k_l:k_l + 6]`` and
    ``q[:, k_r:k_r + 6]``, pelvis and feet upright with zero yaw), the whole-body CoM of that
    posture, and the pelvis shifted by the CoM error ``com_target − CoM`` until the largest
    error component over all samples is below ``tol_m`` or ``iterations`` are done (the
    pelvis the angles were solved for is kept). ``pelvis`` (N, 3) holds the start and gets
    the result, ``reachable`` (N,) both legs' reach in the last iteration. The joints
    outside the legs stay at the angle ``q`` holds (zero: the waist). Returns the largest
    error [m] (NaN if any error is NaN, as numpy's max).

    The same operations in the same order as the array-at-a-time loop it replaces
    (:func:`comanwalk.gait.planner.posture_reference`, which the tests compare bit for
    bit), without writing the frames of every link at every iteration to memory, and with
    each sine and cosine computed once: the IK's of the knee and ankle angles serve the
    forward kinematics (the same function of the same angle, so the same bits)."""
    n_links = parent.shape[0]
    kmat = np.zeros((n_links, 3, 3))
    kk = np.zeros((n_links, 3, 3))
    _axis_matrices(axis, kmat, kk)
    rot = np.empty((n_links, 3, 3))
    pos = np.empty((n_links, 3))
    rj = np.empty((3, 3))
    eye = np.eye(3)
    scratch = np.empty((6, 3, 3))
    d = np.empty(3)
    n_joints = q.shape[1]
    sn = np.empty(n_joints)
    cs = np.empty(n_joints)
    fixed = np.ones(n_joints, dtype=np.bool_)  # joints the IK does not set
    for k in range(6):
        fixed[k_l + k] = False
        fixed[k_r + k] = False
    fixed_sn = np.empty(q.shape)  # their sines and cosines, the same at every iteration
    fixed_cs = np.empty(q.shape)
    for n in range(q.shape[0]):
        for j in range(n_joints):
            if fixed[j]:
                fixed_sn[n, j] = math.sin(q[n, j])
                fixed_cs[n, j] = math.cos(q[n, j])
    delta = np.empty(pelvis.shape)
    m_total = 0.0
    for lk in range(n_links):
        m_total += mass[lk]
    err = np.inf
    for it in range(iterations):
        err = 0.0
        nan = False
        for n in range(com_target.shape[0]):
            qn = q[n]
            ok_l = _leg_ik_of(
                hip_l, pelvis[n], eye, ankle_l[n], eye, l1, l2, qn, k_l, sn, cs, scratch, d
            )
            ok_r = _leg_ik_of(
                hip_r, pelvis[n], eye, ankle_r[n], eye, l1, l2, qn, k_r, sn, cs, scratch, d
            )
            reachable[n] = ok_l and ok_r
            for j in range(n_joints):
                if fixed[j]:
                    sn[j] = fixed_sn[n, j]
                    cs[j] = fixed_cs[n, j]
            for k0 in (k_l, k_r):  # the hips' angles
                for k in range(3):
                    sn[k0 + k] = math.sin(qn[k0 + k])
                    cs[k0 + k] = math.cos(qn[k0 + k])
            _frames_of(pelvis[n], eye, sn, cs, parent, origin, kmat, kk, rot, pos, rj)
            for r in range(3):
                acc = 0.0
                for lk in range(n_links):
                    acc += mass[lk] * _link_com(rot, pos, com_local, lk, r)
                e = com_target[n, r] - acc / m_total
                delta[n, r] = e
                a = abs(e)
                if a != a:
                    nan = True
                elif a > err:
                    err = a
        if nan:
            err = np.nan
        if err < tol_m or it == iterations - 1:
            break
        for n in range(pelvis.shape[0]):
            for r in range(3):
                pelvis[n, r] = pelvis[n, r] + delta[n, r]
    return err
