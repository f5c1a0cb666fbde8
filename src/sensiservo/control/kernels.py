"""Compiled control steps: the proposed law and classical IBVS for one scene or N at once.

The reference laws (:mod:`.proposed`, :mod:`.ibvs`) build interaction matrices with NumPy
and pseudo-invert them by SVD / batched ``eigh``: clear, general, ~200 us a step, most of
it NumPy call overhead on 4x3 arrays. Here the *same mathematics* runs as scalar loops,
compiled by numba when it is installed:

- no matrix is formed: every pseudo-inverse is of a tall matrix ``A`` with full column
  rank, ``A^+ b = (A^T A)^-1 A^T b``, so only the Gram matrix ``A^T A`` (3x3 or 6x6) and
  ``A^T b`` are accumulated, feature by feature;
- the Gram matrix is diagonalised by cyclic Jacobi (:func:`sym_eig`), which gives its
  eigenvalues to high *relative* accuracy, hence the condition number the reference reports
  and the rank test; a matrix whose condition exceeds ``max_cond`` (forming ``A^T A``
  squares it) is *not* solved here: the step reports ``STATUS_ILL`` and the caller takes the
  reference SVD path (``tests/test_kernels.py`` checks both paths agree where both apply);
- the batched kernels loop the single-scene kernel over scenes, so one scene of a batch is
  computed by exactly the code of a single step (bit-for-bit, tested).

Without numba (or with ``SENSISERVO_NO_JIT=1``) the same functions run as plain Python:
correct, slow; the laws then keep their NumPy reference path (:data:`JIT` tells which).

Output layout of one proposed step (``OUT_*`` indices into a float64 vector): the limited
twist, ``w`` (after the monitor), ``v_caw``, ``v_cap``, ``S_w`` of the first area, the
effective ``lambda_w T_c``, ``|v_caw|`` before the monitor, the limit scale, converged flag,
max |error| per group, the condition numbers of L_lw, L_xv and L_xsv, and a status.
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = [
    "JIT",
    "STATUS_OK",
    "STATUS_ILL",
    "STATUS_BAD_INPUT",
    "sym_eig",
    "proposed_step",
    "proposed_step_batch",
    "ibvs_step",
    "ibvs_step_batch",
    "P_OUT",
    "I_OUT",
]

try:  # numba is a core dependency; the fallback keeps a broken/missing install usable
    if os.environ.get("SENSISERVO_NO_JIT", "") == "1":
        raise ImportError("disabled by SENSISERVO_NO_JIT=1")
    import numba

    JIT = True

    def _jit(f):
        # cache=True: compiled once per machine (into __pycache__), not once per process.
        # No fastmath: results must equal the reference to rounding, in a fixed order.
        return numba.njit(cache=True, fastmath=False, nogil=True)(f)

except ImportError:  # pragma: no cover - exercised by the SENSISERVO_NO_JIT=1 test
    JIT = False

    def _jit(f):
        return f


STATUS_OK = 0.0  # solved here
STATUS_ILL = 1.0  # a Gram matrix is singular or too ill-conditioned: use the SVD path
STATUS_BAD_INPUT = 2.0  # a depth is not finite and > 0, or the result is not finite

# proposed-step output layout
P_TWIST, P_W, P_VCAW, P_VCAP = 0, 6, 9, 12
P_SW, P_GAIN, P_NCAW, P_SCALE, P_CONV = 15, 16, 17, 18, 19
P_EPOINT, P_EANGLE, P_ERHO, P_EAREA = 20, 21, 22, 23
P_COND = 24  # 24, 25, 26: L_lw, L_xv, L_xsv
P_STATUS = 27
P_OUT = 28

# IBVS-step output layout
I_TWIST, I_SCALE, I_CONV, I_EPOINT, I_COND, I_STATUS = 0, 6, 7, 8, 9, 10
I_OUT = 11

# the proposed kernel's parameter vector (built by PartiallyDecoupledIBVS._kernel_params)
K_GAIN_W, K_GAIN_V, K_MONITOR, K_SIGN, K_MAX_T, K_MAX_R, K_T_ANGLE, K_T_POINT, K_T_AREA, K_MAX_COND = range(10)
K_N = 10


@_jit
def sym_eig(A, V, lam):
    """Eigen-decomposition of a symmetric ``(n, n)`` matrix by cyclic Jacobi rotations.

    ``A`` is destroyed (it ends diagonal); ``V`` receives the eigenvectors as columns and
    ``lam`` the eigenvalues, ascending, so ``A_in = V diag(lam) V^T``. Jacobi is used (not a
    tridiagonal QR) because for a symmetric positive definite matrix it determines small
    eigenvalues to high relative accuracy, which the condition test needs, and for n <= 6
    it converges in a handful of sweeps.
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(60):
        off = 0.0
        dia = 0.0
        for p in range(n):
            dia += A[p, p] * A[p, p]
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if off <= 1e-36 * dia or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                tau = (A[q, q] - A[p, p]) / (2.0 * apq)
                if abs(tau) > 1e150:  # the rotation is below rounding: t = 1 / (2 tau)
                    t = 0.5 / tau
                else:
                    t = (1.0 if tau >= 0.0 else -1.0) / (abs(tau) + math.sqrt(tau * tau + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # A <- A J
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(n):  # A <- J^T A
                    apk = A[p, k]
                    aqk = A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(n):
        lam[i] = A[i, i]
    # ascending order (insertion sort of <= 6 values, moving the eigenvector columns along)
    for i in range(1, n):
        j = i
        while j > 0 and lam[j - 1] > lam[j]:
            tmp = lam[j - 1]
            lam[j - 1] = lam[j]
            lam[j] = tmp
            for k in range(n):
                tmp = V[k, j - 1]
                V[k, j - 1] = V[k, j]
                V[k, j] = tmp
            j -= 1


@_jit
def _gram_solve(G, b, x, max_cond, V, lam):
    """``x = G^-1 b`` for a symmetric positive definite Gram matrix ``G = A^T A`` (destroyed),
    through its eigen-decomposition, as :func:`~sensiservo.control.base.pinv_columns3` does.

    Returns the 2-norm condition number of ``A`` (``sqrt(lam_max / lam_min)``), or -1 when
    ``A`` is rank-deficient or its condition exceeds ``max_cond`` (x untouched): the SVD path.
    """
    n = G.shape[0]
    sym_eig(G, V, lam)
    if not (lam[0] > 0.0 and lam[n - 1] < max_cond * max_cond * lam[0]):
        return -1.0
    for i in range(n):
        x[i] = 0.0
    for k in range(n):
        ck = 0.0
        for i in range(n):
            ck += V[i, k] * b[i]
        ck /= lam[k]
        for i in range(n):
            x[i] += V[i, k] * ck
    return math.sqrt(lam[n - 1] / lam[0])


@_jit
def _wrap(a):
    """Wrap to (-pi, pi] as ``features.wrap_angle``."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if w == -math.pi else w


@_jit
def _limit(twist, max_t, max_r):
    """``limits.limit_step`` in place: one scale for the whole step; returns the scale."""
    t = max(abs(twist[0]), abs(twist[1]), abs(twist[2]))
    r = max(abs(twist[3]), abs(twist[4]), abs(twist[5]))
    scale = 1.0
    if t > 0.0 and max_t / t < scale:
        scale = max_t / t
    if r > 0.0 and max_r / r < scale:
        scale = max_r / r
    for i in range(6):
        twist[i] *= scale
    return scale


@_jit
def proposed_step(P, L, Pd, Ld, Sd, Zp, Zl, areas, prm, out, sw):
    """One step of the partially decoupled law (eqs. 19-29 and the monitor, §III-C), into ``out``.

    ``P (n, 2)``, ``L (m, 2)``: current points and lines ``(rho, theta)``; ``Pd``, ``Ld``:
    desired; ``Sd (k,)``: desired area sizes; ``Zp (n,)`` point depths, ``Zl (m,)`` the lines'
    foot-point depths; ``areas (k, 3)`` int ``(point, line_a, line_b)``; ``prm``: see ``K_*``;
    ``sw (k,)`` receives every area's ``S_w`` (eq. 26).
    Same mathematics as :meth:`PartiallyDecoupledIBVS._command` with ``use_lambda_theta=False``
    (``lambda_theta = 0`` in the distance rows, eq. 16 corrected).
    """
    n = P.shape[0]
    m = L.shape[0]
    k_areas = areas.shape[0]
    gain_w = prm[K_GAIN_W]
    gain_v = prm[K_GAIN_V]
    max_cond = prm[K_MAX_COND]
    for i in range(P_OUT):
        out[i] = 0.0
    for i in range(n):
        if not (Zp[i] > 0.0 and Zp[i] < math.inf):
            out[P_STATUS] = STATUS_BAD_INPUT
            return
    for j in range(m):
        if not (Zl[j] > 0.0 and Zl[j] < math.inf):
            out[P_STATUS] = STATUS_BAD_INPUT
            return
    G = np.zeros((3, 3))
    V = np.empty((3, 3))
    lam = np.empty(3)
    b = np.zeros(3)
    w = np.zeros(3)

    # -- errors (FeatureSet.error) and orientation, eqs. (19)-(22): w = -g L_lw^+ dtheta
    e_angle = 0.0
    e_rho = 0.0
    for j in range(m):
        rho = L[j, 0]
        c = math.cos(L[j, 1])
        s = math.sin(L[j, 1])
        dth = _wrap(L[j, 1] - Ld[j, 1])
        if abs(dth) > 0.5 * math.pi:  # undirected lines (features.line_difference)
            drho = rho + Ld[j, 0]
            dth = _wrap(dth - math.pi)
        else:
            drho = rho - Ld[j, 0]
        e_angle = max(e_angle, abs(dth))
        e_rho = max(e_rho, abs(drho))
        r0 = -rho * c
        r1 = -rho * s
        tgt = -gain_w * dth
        G[0, 0] += r0 * r0
        G[0, 1] += r0 * r1
        G[0, 2] -= r0
        G[1, 1] += r1 * r1
        G[1, 2] -= r1
        G[2, 2] += 1.0
        b[0] += r0 * tgt
        b[1] += r1 * tgt
        b[2] -= tgt
    G[1, 0] = G[0, 1]
    G[2, 0] = G[0, 2]
    G[2, 1] = G[1, 2]
    cond = _gram_solve(G, b, w, max_cond, V, lam)
    if cond < 0.0:
        out[P_STATUS] = STATUS_ILL
        return
    out[P_COND] = cond

    # -- compensation, eqs. (23)-(25): v_caw = -L_xv^+ L_xw w; and the position Gram (28)
    Gxv = np.zeros((3, 3))
    bw = np.zeros(3)  # L_xv^T (L_xw w)
    be = np.zeros(3)  # L_xv^T e_points
    e_point = 0.0
    for i in range(n):
        x = P[i, 0]
        y = P[i, 1]
        iz = 1.0 / Zp[i]
        ex = x - Pd[i, 0]
        ey = y - Pd[i, 1]
        e_point = max(e_point, abs(ex), abs(ey))
        ux = x * y * w[0] - (1.0 + x * x) * w[1] + y * w[2]  # row x of L_xw w (eq. 23)
        uy = (1.0 + y * y) * w[0] - x * y * w[1] - x * w[2]  # row y
        # rows of L_xv (eq. 25): [-iz, 0, x iz] and [0, -iz, y iz]
        bw[0] -= iz * ux
        bw[1] -= iz * uy
        bw[2] += iz * (x * ux + y * uy)
        be[0] -= iz * ex
        be[1] -= iz * ey
        be[2] += iz * (x * ex + y * ey)
        iz2 = iz * iz
        Gxv[0, 0] += iz2
        Gxv[1, 1] += iz2
        Gxv[0, 2] -= iz2 * x
        Gxv[1, 2] -= iz2 * y
        Gxv[2, 2] += iz2 * (x * x + y * y)
    Gxv[2, 0] = Gxv[0, 2]
    Gxv[2, 1] = Gxv[1, 2]
    Gxsv = Gxv.copy()
    G[:, :] = Gxv
    v_caw = np.zeros(3)
    cond = _gram_solve(G, bw, v_caw, max_cond, V, lam)
    if cond < 0.0:
        out[P_STATUS] = STATUS_ILL
        return
    out[P_COND + 1] = cond
    for i in range(3):
        v_caw[i] = -v_caw[i]

    # -- area rows, eqs. (16)-(18) with lambda_theta = 0: L_s = L_d1 d2 + L_d2 d1
    Ls = np.zeros((k_areas, 5))  # columns vx, vy, vz, wx, wy (the wz entry is exactly 0)
    e_area = 0.0
    eS = np.empty(k_areas)
    for a in range(k_areas):
        ip = areas[a, 0]
        x = P[ip, 0]
        y = P[ip, 1]
        z = Zp[ip]
        d = np.empty(2)
        row = np.empty((2, 5))
        for h in range(2):
            jl = areas[a, 1 + h]
            rho = L[jl, 0]
            c = math.cos(L[jl, 1])
            s = math.sin(L[jl, 1])
            z0 = Zl[jl]
            d[h] = rho - x * c - y * s  # eq. (13)
            kk = x * s - y * c
            aa = 1.0 / z - 1.0 / z0
            row[h, 0] = aa * c
            row[h, 1] = aa * s
            row[h, 2] = rho / z0 - (x * c + y * s) / z
            row[h, 3] = (1.0 + rho * rho) * s - x * y * c - (1.0 + y * y) * s - rho * c * kk
            row[h, 4] = -(1.0 + rho * rho) * c + (1.0 + x * x) * c + x * y * s - rho * s * kk
        for q in range(5):
            Ls[a, q] = row[0, q] * d[1] + row[1, q] * d[0]
        eS[a] = d[0] * d[1] - Sd[a]
        e_area = max(e_area, abs(eS[a]))
        for p in range(3):
            for q in range(3):
                Gxsv[p, q] += Ls[a, p] * Ls[a, q]
    out[P_EPOINT] = e_point
    out[P_EANGLE] = e_angle
    out[P_ERHO] = e_rho
    out[P_EAREA] = e_area

    # -- the monitor (§III-C): |v_caw| above the limit -> scale the rotation gain
    n_caw = math.sqrt(v_caw[0] * v_caw[0] + v_caw[1] * v_caw[1] + v_caw[2] * v_caw[2])
    out[P_NCAW] = n_caw
    gain_eff = gain_w
    if n_caw > prm[K_MONITOR]:
        alpha = prm[K_MONITOR] / n_caw
        for i in range(3):
            w[i] *= alpha
            v_caw[i] *= alpha
        gain_eff *= alpha
    out[P_GAIN] = gain_eff

    # -- position, eqs. (26)-(28): v_cap = -g L_xsv^+ [dx; dS + sign S_w]
    bsv = be.copy()
    for a in range(k_areas):
        S_w = Ls[a, 3] * w[0] + Ls[a, 4] * w[1]  # eq. (26)
        sw[a] = S_w
        if a == 0:
            out[P_SW] = S_w
        ea = eS[a] + prm[K_SIGN] * S_w
        for p in range(3):
            bsv[p] += Ls[a, p] * ea
    v_cap = np.zeros(3)
    cond = _gram_solve(Gxsv, bsv, v_cap, max_cond, V, lam)
    if cond < 0.0:
        out[P_STATUS] = STATUS_ILL
        return
    out[P_COND + 2] = cond
    for i in range(3):
        v_cap[i] *= -gain_v
        out[P_W + i] = w[i]
        out[P_VCAW + i] = v_caw[i]
        out[P_VCAP + i] = v_cap[i]
        out[P_TWIST + i] = v_cap[i] + v_caw[i]  # eq. (29)
        out[P_TWIST + 3 + i] = w[i]
    for i in range(6):
        if not (abs(out[P_TWIST + i]) < math.inf):
            out[P_STATUS] = STATUS_BAD_INPUT
            return
    if e_angle < prm[K_T_ANGLE] and e_point < prm[K_T_POINT] and e_area < prm[K_T_AREA]:
        out[P_CONV] = 1.0
        out[P_SCALE] = 1.0
        for i in range(6):
            out[P_TWIST + i] = 0.0
        return
    out[P_SCALE] = _limit(out[P_TWIST : P_TWIST + 6], prm[K_MAX_T], prm[K_MAX_R])


@_jit
def proposed_step_batch(P, L, Pd, Ld, Sd, Zp, Zl, areas, prm, out, sw):
    """:func:`proposed_step` for scenes ``s = 0..N-1``: ``P (N, n, 2)``, ``L (N, m, 2)``,
    ``Pd (N, n, 2)``, ``Ld (N, m, 2)``, ``Sd (N, k)``, ``Zp (N, n)``, ``Zl (N, m)``, ``out (N, P_OUT)``,
    ``sw (N, k)`` (each scene has its own desired features: with noise, each saw its own)."""
    for s in range(P.shape[0]):
        proposed_step(P[s], L[s], Pd[s], Ld[s], Sd[s], Zp[s], Zl[s], areas, prm, out[s], sw[s])


@_jit
def ibvs_step(P, Pd, Zp, gains, max_t, max_r, t_point, max_cond, out):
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
        iz = 1.0 / z
        e[0] = x - Pd[i, 0]
        e[1] = y - Pd[i, 1]
        e_point = max(e_point, abs(e[0]), abs(e[1]))
        r[0, 0] = -iz
        r[0, 1] = 0.0
        r[0, 2] = x * iz
        r[0, 3] = x * y
        r[0, 4] = -(1.0 + x * x)
        r[0, 5] = y
        r[1, 0] = 0.0
        r[1, 1] = -iz
        r[1, 2] = y * iz
        r[1, 3] = 1.0 + y * y
        r[1, 4] = -x * y
        r[1, 5] = -x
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
    out[I_SCALE] = _limit(out[I_TWIST : I_TWIST + 6], max_t, max_r)


@_jit
def ibvs_step_batch(P, Pd, Zp, gains, max_t, max_r, t_point, max_cond, out):
    """:func:`ibvs_step` for scenes ``s = 0..N-1`` (``P``, ``Pd (N, n, 2)``, ``Zp (N, n)``)."""
    for s in range(P.shape[0]):
        ibvs_step(P[s], Pd[s], Zp[s], gains, max_t, max_r, t_point, max_cond, out[s])
