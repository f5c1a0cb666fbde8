"""The compiled control steps: the proposed law (eqs. 19-29, the monitor) and classical IBVS,
for one scene or N at once."""

from __future__ import annotations

import math

import numpy as np

from .jit import STATUS_BAD_INPUT, STATUS_ILL, _jit
from .layout import (
    I_CONV, I_COND, I_EPOINT, I_OUT, I_SCALE, I_STATUS, I_TWIST,
    K_DEROTATE, K_GAIN_V, K_GAIN_W, K_MAX_COND, K_PER_AXIS, K_UNDIRECTED, K_MAX_R, K_MAX_T, K_MONITOR, K_SIGN, K_T_ANGLE, K_T_AREA, K_T_POINT,
    P_COND, P_CONV, P_EANGLE, P_EAREA, P_EPOINT, P_ERHO, P_GAIN, P_NCAW, P_OUT, P_SCALE, P_STATUS, P_SW, P_TWIST, P_VCAP, P_VCAW, P_W,
)
from .linalg import _finish_row, _gram_solve, _limit, _triangular_cond, solve3
from .rows import _angle_error_cs, _circular_mean, _distance_row, _line_error, _lw_row, _point_rotation_rates, _point_rows, _xv_transpose


@_jit
def proposed_step(P, L, Pd, Ld, Ldcs, Sd, Zp, Zl, areas, prm, out, sw):
    """One step of the partially decoupled law (eqs. 19-29 and the monitor, §III-C), into ``out``.

    ``P (n, 2)``, ``L (m, 2)``: current points and lines ``(rho, theta)``; ``Pd``, ``Ld``:
    desired, ``Ldcs (m, 2)`` the cosines and sines of the desired line angles (constant over a
    run: computed once by the caller); ``Sd (k,)``: desired area sizes; ``Zp (n,)`` point depths, ``Zl (m,)`` the lines'
    foot-point depths; ``areas (k, 3)`` int ``(point, line_a, line_b)``; ``prm``: see ``K_*``;
    ``sw (k,)`` receives every area's ``S_w`` (eq. 26).
    Same mathematics as :meth:`PartiallyDecoupledIBVS._command` with ``use_lambda_theta=False``
    (``lambda_theta = 0`` in the distance rows, eq. 16 corrected). It is
    :func:`proposed_step_batch` on a batch of one (``[None]`` views): a single step and a
    batch's scene run the same code.
    """
    proposed_step_batch(P[None], L[None], Pd[None], Ld[None], Ldcs[None], Sd[None], Zp[None], Zl[None], areas, prm, out[None], sw[None])


@_jit
def proposed_step_batch(P, L, Pd, Ld, Ldcs, Sd, Zp, Zl, areas, prm, out, sw):
    """:func:`proposed_step` for scenes ``s = 0..N-1``: ``P (N, n, 2)``, ``L (N, m, 2)``,
    ``Pd (N, n, 2)``, ``Ld (N, m, 2)``, ``Ldcs (N, m, 2)``, ``Sd (N, k)``, ``Zp (N, n)``, ``Zl (N, m)``,
    ``out (N, P_OUT)``, ``sw (N, k)`` (each scene has its own desired features: with noise, each
    saw its own).

    The scenes are one loop in one function, and every array is indexed through the scene
    ``s`` rather than sliced to it: a slice, or an array handed to another compiled function,
    costs two atomic reference-count updates (numba's), which were about a sixth of a step. The
    scratch ``cs``, ``Ls`` is allocated once per batch; every Gram matrix is held in six
    scalars and solved by :func:`solve3`. A scene that cannot be solved here ``continue``s
    with its status set.
    """
    n = P.shape[1]
    m = L.shape[1]
    k_areas = areas.shape[0]
    gain_w = prm[K_GAIN_W]
    max_cond = prm[K_MAX_COND]
    cs = np.empty((m, 2))  # cos, sin of the scene's line angles
    Ls = np.empty((k_areas, 6))  # the scene's area rows
    for s in range(P.shape[0]):
        for i in range(P_OUT):
            out[s, i] = 0.0
        ok = True
        for i in range(n):
            ok = ok and Zp[s, i] > 0.0 and Zp[s, i] < math.inf
        for j in range(m):
            ok = ok and Zl[s, j] > 0.0 and Zl[s, j] < math.inf
        if not ok:
            out[s, P_STATUS] = STATUS_BAD_INPUT
            continue

        # -- errors (FeatureSet.error) and orientation, eqs. (19)-(22): w = -g L_lw^+ dtheta
        e_angle = 0.0
        e_rho = 0.0
        g00 = g01 = g02 = g11 = g12 = 0.0
        b0 = b1 = b2 = 0.0
        # cos, sin of every line angle: L_lw, the mean error and the area rows use them
        ss = 0.0
        cc = 0.0
        for j in range(m):
            c = math.cos(L[s, j, 1])
            sn = math.sin(L[s, j, 1])
            cs[j, 0] = c
            cs[j, 1] = sn
            es, ec = _angle_error_cs(c, sn, Ldcs[s, j, 0], Ldcs[s, j, 1])
            ss += es
            cc += ec
        undirected = prm[K_UNDIRECTED] != 0.0
        mu = _circular_mean(ss, cc, m)  # the lines' common rotation about the optical axis (as _angle_mean)
        for j in range(m):
            drho, dth = _line_error(L[s, j, 0], L[s, j, 1], Ld[s, j, 0], Ld[s, j, 1], undirected, mu)
            e_angle = max(e_angle, abs(dth))
            e_rho = max(e_rho, abs(drho))
            r0, r1 = _lw_row(L[s, j, 0], cs[j, 0], cs[j, 1])  # row of L_lw (eq. 19): [r0, r1, -1]
            tgt = -gain_w * dth
            g00 += r0 * r0
            g01 += r0 * r1
            g02 -= r0
            g11 += r1 * r1
            g12 -= r1
            b0 += r0 * tgt
            b1 += r1 * tgt
            b2 -= tgt
        w0, w1, w2, cond = solve3(g00, g01, g02, g11, g12, float(m), b0, b1, b2, max_cond)
        if cond < 0.0:
            out[s, P_STATUS] = STATUS_ILL
            continue
        out[s, P_COND] = cond
        if prm[K_PER_AXIS] != 0.0:  # clip the rotation before the compensation is computed from it
            mr = prm[K_MAX_R]
            w0, w1, w2 = min(mr, max(-mr, w0)), min(mr, max(-mr, w1)), min(mr, max(-mr, w2))
        # the point goal: R(mu) x* (derotated_point_error); mu = 0 without de-rotation
        if undirected:
            mu = 0.0
            if prm[K_DEROTATE] != 0.0:  # the mean of the undirected errors
                ss = 0.0
                cc = 0.0
                for j in range(m):
                    dth = _line_error(L[s, j, 0], L[s, j, 1], Ld[s, j, 0], Ld[s, j, 1], True, 0.0)[1]
                    ss += math.sin(dth)
                    cc += math.cos(dth)
                if math.sqrt(ss * ss + cc * cc) > 1e-12 * m:
                    mu = math.atan2(ss, cc)
        elif prm[K_DEROTATE] == 0.0:
            mu = 0.0
        cmu = math.cos(mu)
        smu = math.sin(mu)

        # -- compensation, eqs. (23)-(25): v_caw = -L_xv^+ L_xw w; and the position Gram (28)
        g00 = g02 = g12 = g22 = 0.0  # L_xv^T L_xv: g11 = g00, g01 = 0
        bw0 = bw1 = bw2 = 0.0  # L_xv^T (L_xw w)
        be0 = be1 = be2 = 0.0  # L_xv^T e_points
        e_point = 0.0
        for i in range(n):
            x = P[s, i, 0]
            y = P[s, i, 1]
            iz = 1.0 / Zp[s, i]
            e_point = max(e_point, abs(x - Pd[s, i, 0]), abs(y - Pd[s, i, 1]))
            ex = x - (cmu * Pd[s, i, 0] - smu * Pd[s, i, 1])
            ey = y - (smu * Pd[s, i, 0] + cmu * Pd[s, i, 1])
            ux, uy = _point_rotation_rates(x, y, w0, w1, w2)  # L_xw w (eq. 23)
            t0, t1, t2 = _xv_transpose(x, y, iz, ux, uy)
            bw0 += t0
            bw1 += t1
            bw2 += t2
            t0, t1, t2 = _xv_transpose(x, y, iz, ex, ey)
            be0 += t0
            be1 += t1
            be2 += t2
            iz2 = iz * iz
            g00 += iz2
            g02 -= iz2 * x
            g12 -= iz2 * y
            g22 += iz2 * (x * x + y * y)
        c0, c1, c2, cond = solve3(g00, 0.0, g02, g00, g12, g22, bw0, bw1, bw2, max_cond)
        if cond < 0.0:
            out[s, P_STATUS] = STATUS_ILL
            continue
        out[s, P_COND + 1] = cond
        vc0, vc1, vc2 = -c0, -c1, -c2

        # -- area rows, eqs. (16)-(18) with lambda_theta = 0: L_s = L_d1 d2 + L_d2 d1
        # Ls columns: vx, vy, vz, wx, wy and the area error (the wz entry is exactly 0)
        h00, h01, h02, h11, h12, h22 = g00, 0.0, g02, g00, g12, g22  # L_xsv^T L_xsv, eq. (28)
        e_area = 0.0
        for a in range(k_areas):
            ip = areas[a, 0]
            x = P[s, ip, 0]
            y = P[s, ip, 1]
            iz = 1.0 / Zp[s, ip]
            d0 = 0.0
            for h in range(2):
                jl = areas[a, 1 + h]
                d, r0, r1, r2, r3, r4 = _distance_row(x, y, iz, L[s, jl, 0], cs[jl, 0], cs[jl, 1], 1.0 / Zl[s, jl])
                if h == 0:
                    d0 = d
                    Ls[a, 0], Ls[a, 1], Ls[a, 2], Ls[a, 3], Ls[a, 4] = r0, r1, r2, r3, r4
                else:
                    # eq. (18): L_s = L_d1 d2 + L_d2 d1 (L_d1 was stored for h = 0)
                    Ls[a, 0] = Ls[a, 0] * d + r0 * d0
                    Ls[a, 1] = Ls[a, 1] * d + r1 * d0
                    Ls[a, 2] = Ls[a, 2] * d + r2 * d0
                    Ls[a, 3] = Ls[a, 3] * d + r3 * d0
                    Ls[a, 4] = Ls[a, 4] * d + r4 * d0
                    Ls[a, 5] = d0 * d - Sd[s, a]
            e_area = max(e_area, abs(Ls[a, 5]))
            h00 += Ls[a, 0] * Ls[a, 0]
            h01 += Ls[a, 0] * Ls[a, 1]
            h02 += Ls[a, 0] * Ls[a, 2]
            h11 += Ls[a, 1] * Ls[a, 1]
            h12 += Ls[a, 1] * Ls[a, 2]
            h22 += Ls[a, 2] * Ls[a, 2]
        out[s, P_EPOINT] = e_point
        out[s, P_EANGLE] = e_angle
        out[s, P_ERHO] = e_rho
        out[s, P_EAREA] = e_area

        # -- the monitor (§III-C): |v_caw| above the limit -> scale the rotation gain
        n_caw = math.sqrt(vc0 * vc0 + vc1 * vc1 + vc2 * vc2)
        out[s, P_NCAW] = n_caw
        gain_eff = gain_w
        if n_caw > prm[K_MONITOR]:
            alpha = prm[K_MONITOR] / n_caw
            w0, w1, w2 = alpha * w0, alpha * w1, alpha * w2
            vc0, vc1, vc2 = alpha * vc0, alpha * vc1, alpha * vc2
            gain_eff *= alpha
        out[s, P_GAIN] = gain_eff

        # -- position, eqs. (26)-(28): v_cap = -g L_xsv^+ [dx; dS + sign S_w]
        for a in range(k_areas):
            S_w = Ls[a, 3] * w0 + Ls[a, 4] * w1  # eq. (26)
            sw[s, a] = S_w
            if a == 0:
                out[s, P_SW] = S_w
            ea = Ls[a, 5] + prm[K_SIGN] * S_w
            be0 += Ls[a, 0] * ea
            be1 += Ls[a, 1] * ea
            be2 += Ls[a, 2] * ea
        p0, p1, p2, cond = solve3(h00, h01, h02, h11, h12, h22, be0, be1, be2, max_cond)
        if cond < 0.0:
            out[s, P_STATUS] = STATUS_ILL
            continue
        out[s, P_COND + 2] = cond
        gv = -prm[K_GAIN_V]
        p0, p1, p2 = gv * p0, gv * p1, gv * p2
        out[s, P_W], out[s, P_W + 1], out[s, P_W + 2] = w0, w1, w2
        out[s, P_VCAW], out[s, P_VCAW + 1], out[s, P_VCAW + 2] = vc0, vc1, vc2
        out[s, P_VCAP], out[s, P_VCAP + 1], out[s, P_VCAP + 2] = p0, p1, p2
        out[s, P_TWIST], out[s, P_TWIST + 1], out[s, P_TWIST + 2] = p0 + vc0, p1 + vc1, p2 + vc2  # eq. (29)
        out[s, P_TWIST + 3], out[s, P_TWIST + 4], out[s, P_TWIST + 5] = w0, w1, w2
        for i in range(6):
            ok = ok and abs(out[s, P_TWIST + i]) < math.inf
        if not ok:
            out[s, P_STATUS] = STATUS_BAD_INPUT
            continue
        conv = e_angle < prm[K_T_ANGLE] and e_point < prm[K_T_POINT] and e_area < prm[K_T_AREA]
        _finish_row(out, s, P_TWIST, P_CONV, P_SCALE, conv, prm[K_MAX_T], prm[K_MAX_R], prm[K_PER_AXIS] != 0.0)


@_jit
def ibvs_step(P, Pd, Zp, gains, max_t, max_r, per_axis, t_point, max_cond, out):
    """Classical IBVS ``-diag(gains) L_x^+ (s - s*)`` (eq. 1 stacked) through the 6x6 Gram
    matrix, into ``out`` (``I_*`` layout). Same mathematics as :class:`ClassicalIBVS`."""
    n = P.shape[0]
    for i in range(I_OUT):
        out[i] = 0.0
    G = np.zeros((6, 6))
    b = np.zeros(6)
    r = np.empty((2, 6))
    e = np.empty(2)
    e_point = 0.0
    for i in range(n):
        x = P[i, 0]
        y = P[i, 1]
        z = Zp[i]
        if not (z > 0.0 and z < math.inf):
            out[I_STATUS] = STATUS_BAD_INPUT
            return
        e[0] = x - Pd[i, 0]
        e[1] = y - Pd[i, 1]
        e_point = max(e_point, abs(e[0]), abs(e[1]))
        _point_rows(x, y, 1.0 / z, r)  # eq. (1)
        for h in range(2):
            for p in range(6):
                b[p] += r[h, p] * e[h]
                for q in range(p, 6):
                    G[p, q] += r[h, p] * r[h, q]
    for p in range(6):
        for q in range(p):
            G[p, q] = G[q, p]
    V = np.empty((6, 6))
    lam = np.empty(6)
    x6 = np.zeros(6)
    out[I_EPOINT] = e_point
    cond = _gram_solve(G, b, x6, max_cond, V, lam)
    if cond < 0.0:
        out[I_STATUS] = STATUS_ILL
        return
    out[I_COND] = cond
    for i in range(6):
        out[I_TWIST + i] = -gains[i] * x6[i]
        if not (abs(out[I_TWIST + i]) < math.inf):
            out[I_STATUS] = STATUS_BAD_INPUT
            return
    if e_point < t_point:
        out[I_CONV] = 1.0
        out[I_SCALE] = 1.0
        for i in range(6):
            out[I_TWIST + i] = 0.0
        return
    out[I_SCALE] = _limit(out[I_TWIST : I_TWIST + 6], max_t, max_r, per_axis)


@_jit
def ibvs_step_batch(P, Pd, Zp, gains, max_t, max_r, per_axis, t_point, max_cond, out):
    """Classical IBVS for scenes ``s = 0..N-1`` (``P``, ``Pd (N, n, 2)``, ``Zp (N, n)``, ``out
    (N, I_OUT)``): the twist of :func:`ibvs_step` (eq. 1 stacked, ``-diag(gains) L_x^+ (s -
    s*)``), without its iterative eigen-decomposition.

    The 6x6 normal equations ``L^T L x = L^T e`` are solved in closed form: their Cholesky factor
    ``U``, ``U^-1`` by back substitution, ``x = U^-1 U^-T L^T e``, then one
    correction from the rows' own residual, ``x += U^-1 U^-T L^T (e - L x)`` (the corrected
    semi-normal equations, Bjorck 1987: the correction removes the ``eps cond(L)^2`` that
    forming ``L^T L`` costs, for ``cond(L)`` well below ``1 / sqrt(eps)``). The condition test
    uses ``cond_F(U) = |U|_F |U^-1|_F`` (:func:`_triangular_cond`), an upper bound of the 2-norm
    condition number of ``L`` (at most ``n = 6`` times it): a scene with ``cond_F > max_cond``
    (or a pivot that is not > 0: rank < 6) reports ``STATUS_ILL`` and the caller takes the
    reference SVD path, as for the other kernels. The ``cond`` slot holds that bound (the
    single step's is the exact 2-norm value). Same twist as ``ClassicalIBVS``'s SVD reference
    to ~2e-14 relative (``tests/test_kernels.py``). Every array is indexed through the scene
    (no per-scene slice: see :func:`proposed_step_batch`).
    """
    # (the helpers' loops -- _point_rows, _clear_triangle, _cholesky, the solves -- are written
    # out here: handing an array to a compiled function costs two atomic reference-count
    # updates a call, which made this kernel 30 % slower than the proposed one)
    n = P.shape[1]
    G = np.empty((6, 6))
    U = np.empty((6, 6))
    Ui = np.empty((6, 6))
    b = np.empty(6)
    x6 = np.empty(6)
    y6 = np.empty(6)
    r = np.empty((2, 6))
    e = np.empty(2)
    for s in range(P.shape[0]):
        for i in range(I_OUT):
            out[s, i] = 0.0
        for p in range(6):
            b[p] = 0.0
            for q in range(6):
                G[p, q] = 0.0
        e_point = 0.0
        ok = True
        for i in range(n):
            z = Zp[s, i]
            if not (z > 0.0 and z < math.inf):
                ok = False
                break
            x = P[s, i, 0]
            y = P[s, i, 1]
            iz = 1.0 / z
            e[0] = x - Pd[s, i, 0]
            e[1] = y - Pd[s, i, 1]
            e_point = max(e_point, abs(e[0]), abs(e[1]))
            # the rows of eq. (1), as _point_rows writes them
            r[0, 0], r[0, 1], r[0, 2], r[0, 3], r[0, 4], r[0, 5] = -iz, 0.0, x * iz, x * y, -(1.0 + x * x), y
            r[1, 0], r[1, 1], r[1, 2], r[1, 3], r[1, 4], r[1, 5] = 0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x
            for h in range(2):
                for p in range(6):
                    b[p] += r[h, p] * e[h]
                    for q in range(p, 6):
                        G[p, q] += r[h, p] * r[h, q]
        if not ok:
            out[s, I_STATUS] = STATUS_BAD_INPUT
            continue
        out[s, I_EPOINT] = e_point
        # G = U^T U (Cholesky); a pivot that is not > 0: rank < 6
        for j in range(6):
            d = G[j, j]
            for k in range(j):
                d -= U[k, j] * U[k, j]
            if not d > 0.0:
                ok = False
                break
            U[j, j] = math.sqrt(d)
            inv = 1.0 / U[j, j]
            for q in range(j + 1, 6):
                a = G[j, q]
                for k in range(j):
                    a -= U[k, j] * U[k, q]
                U[j, q] = a * inv
            for q in range(j):
                U[j, q] = 0.0
        cond = _triangular_cond(U, Ui) if ok else -1.0
        if not (cond > 0.0 and cond <= max_cond):
            out[s, I_STATUS] = STATUS_ILL
            continue
        out[s, I_COND] = cond
        # x = U^-1 U^-T b, then the correction x += U^-1 U^-T L^T (e - L x)
        for it in range(2):
            for p in range(6):
                acc = 0.0
                for q in range(p + 1):
                    acc += Ui[q, p] * b[q]
                y6[p] = acc
            for p in range(6):
                acc = 0.0
                for q in range(p, 6):
                    acc += Ui[p, q] * y6[q]
                x6[p] = acc if it == 0 else x6[p] + acc
            if it == 1:
                break
            for p in range(6):
                b[p] = 0.0
            for i in range(n):
                x = P[s, i, 0]
                y = P[s, i, 1]
                iz = 1.0 / Zp[s, i]
                r[0, 0], r[0, 1], r[0, 2], r[0, 3], r[0, 4], r[0, 5] = -iz, 0.0, x * iz, x * y, -(1.0 + x * x), y
                r[1, 0], r[1, 1], r[1, 2], r[1, 3], r[1, 4], r[1, 5] = 0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x
                e[0] = x - Pd[s, i, 0]
                e[1] = y - Pd[s, i, 1]
                for h in range(2):
                    res = e[h]
                    for p in range(6):
                        res -= r[h, p] * x6[p]
                    for p in range(6):
                        b[p] += r[h, p] * res
        for p in range(6):
            v = -gains[p] * x6[p]
            ok = ok and abs(v) < math.inf
            out[s, I_TWIST + p] = v
        if not ok:
            out[s, I_STATUS] = STATUS_BAD_INPUT
            continue
        _finish_row(out, s, I_TWIST, I_CONV, I_SCALE, e_point < t_point, max_t, max_r, per_axis)
