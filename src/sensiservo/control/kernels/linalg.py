"""Small dense linear algebra for the compiled steps: Jacobi eigen-decomposition, Gram solves,
the closed-form 3x3 solve, angle wrapping and the whole-step limit."""

from __future__ import annotations

import math

import numpy as np

from .jit import _jit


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
def _givens_row(R, z, row, beta):
    """Add the row ``row (n,)`` with right-hand side ``beta`` to the least-squares triangle
    ``(R, z)`` (``R`` upper triangular ``(n, n)``): after every row of ``A`` and entry of ``b``,
    ``R^T R = A^T A`` and ``R^T z = A^T b`` (the Cholesky factor of the normal equations,
    without forming them). One Givens rotation per column zeroes the row against ``R``;
    ``row`` is destroyed."""
    n = R.shape[0]
    for j in range(n):
        a = row[j]
        if a == 0.0:
            continue
        d = R[j, j]
        rho = math.sqrt(d * d + a * a)
        inv = 1.0 / rho  # (one division, not two: most of a rotation's cost)
        c = d * inv
        s = a * inv
        R[j, j] = rho
        for k in range(j + 1, n):
            rk = R[j, k]
            ak = row[k]
            R[j, k] = c * rk + s * ak
            row[k] = c * ak - s * rk
        zj = z[j]
        z[j] = c * zj + s * beta
        beta = c * beta - s * zj


@_jit
def _clear_triangle(R, z):
    """An empty least-squares triangle for :func:`_givens_row`: ``R = 0``, ``z = 0``."""
    n = R.shape[0]
    for p in range(n):
        z[p] = 0.0
        for q in range(n):
            R[p, q] = 0.0


@_jit
def _finish_row(out, s, at, conv_at, scale_at, converged, max_t, max_r, per_axis):
    """The end of a compiled step, as ``ServoLaw._finish``: scene ``s``'s twist (``out[s, at :
    at + 6]``) is zero with scale 1 and the converged flag when ``converged``, else limited by
    :func:`_limit6` with its scale."""
    if converged:
        out[s, conv_at] = 1.0
        out[s, scale_at] = 1.0
        for i in range(6):
            out[s, at + i] = 0.0
        return
    t0, t1, t2, t3, t4, t5, scale = _limit6(out[s, at], out[s, at + 1], out[s, at + 2], out[s, at + 3], out[s, at + 4], out[s, at + 5], max_t, max_r, per_axis)
    out[s, at], out[s, at + 1], out[s, at + 2], out[s, at + 3], out[s, at + 4], out[s, at + 5] = t0, t1, t2, t3, t4, t5
    out[s, scale_at] = scale


@_jit
def _triangular_cond(R, Ri):
    """``|R|_F |R^-1|_F`` of an upper triangular ``R (n, n)``, with ``R^-1`` into ``Ri`` (upper
    triangular, by back substitution), or -1 for a zero pivot. It bounds the 2-norm condition
    number: ``cond_2(R) <= cond_F(R) <= n cond_2(R)``."""
    n = R.shape[0]
    nr = 0.0
    ni = 0.0
    for j in range(n):
        if R[j, j] == 0.0:
            return -1.0
    for j in range(n):
        Ri[j, j] = 1.0 / R[j, j]  # the diagonal of R^-1: the only divisions
    for j in range(n - 1, -1, -1):  # column j of R^-1
        for i in range(j + 1, n):
            Ri[i, j] = 0.0
        for i in range(j - 1, -1, -1):
            acc = 0.0
            for k in range(i + 1, j + 1):
                acc += R[i, k] * Ri[k, j]
            Ri[i, j] = -acc * Ri[i, i]
        for i in range(j + 1):
            nr += R[i, j] * R[i, j]
            ni += Ri[i, j] * Ri[i, j]
    return math.sqrt(nr * ni)


@_jit
def solve3(g00, g01, g02, g11, g12, g22, b0, b1, b2, max_cond):
    """Closed-form ``x = G^-1 b`` for a symmetric 3x3 Gram matrix ``G = A^T A`` (upper entries).

    The condition number ``sqrt(lam_max / lam_min)`` of ``A``: ``lam_max`` from the trigonometric
    solution of the characteristic cubic (Smith 1961), the two smaller eigenvalues from their
    sum ``tr G - lam_max`` and product ``det G / lam_max``; the solve is the adjugate over the
    determinant plus one refinement step. Returns
    ``(x0, x1, x2, cond)``, ``cond = -1`` when ``A`` is rank-deficient or ``cond > max_cond``
    (then use the SVD path).
    """
    c00 = g11 * g22 - g12 * g12  # cofactors (G symmetric: adj(G) is too)
    c01 = g02 * g12 - g01 * g22
    c02 = g01 * g12 - g02 * g11
    c11 = g00 * g22 - g02 * g02
    c12 = g01 * g02 - g00 * g12
    c22 = g00 * g11 - g01 * g01
    det = g00 * c00 + g01 * c01 + g02 * c02
    tr = g00 + g11 + g22
    q = tr / 3.0
    a = g00 - q
    b = g11 - q
    c = g22 - q
    p2 = a * a + b * b + c * c + 2.0 * (g01 * g01 + g02 * g02 + g12 * g12)
    if p2 == 0.0:  # G = q I
        lmax = q
    else:
        pp = math.sqrt(p2 / 6.0)
        detB = (a * (b * c - g12 * g12) - g01 * (g01 * c - g12 * g02) + g02 * (g01 * g12 - b * g02)) / (pp * pp * pp)
        lmax = q + 2.0 * pp * math.cos(math.acos(min(1.0, max(-1.0, 0.5 * detB))) / 3.0)
    if not (det > 0.0 and lmax > 0.0):
        return 0.0, 0.0, 0.0, -1.0
    # the two smaller eigenvalues from their sum and product, not from the cubic's third root,
    # which loses half the digits when they are close (acos near +-1)
    ssum = tr - lmax
    prod = det / lmax
    lmin = prod / (0.5 * (ssum + math.sqrt(max(ssum * ssum - 4.0 * prod, 0.0))))
    if not (lmin > 0.0 and lmax < max_cond * max_cond * lmin):
        return 0.0, 0.0, 0.0, -1.0
    x0 = (c00 * b0 + c01 * b1 + c02 * b2) / det
    x1 = (c01 * b0 + c11 * b1 + c12 * b2) / det
    x2 = (c02 * b0 + c12 * b1 + c22 * b2) / det
    # one step of iterative refinement: the adjugate alone loses ~cond(G) more digits than
    # a backward-stable solve; with it the result matches the SVD path to ~eps cond(A)^2
    r0 = b0 - (g00 * x0 + g01 * x1 + g02 * x2)
    r1 = b1 - (g01 * x0 + g11 * x1 + g12 * x2)
    r2 = b2 - (g02 * x0 + g12 * x1 + g22 * x2)
    x0 += (c00 * r0 + c01 * r1 + c02 * r2) / det
    x1 += (c01 * r0 + c11 * r1 + c12 * r2) / det
    x2 += (c02 * r0 + c12 * r1 + c22 * r2) / det
    return x0, x1, x2, math.sqrt(lmax / lmin)


@_jit
def _wrap(a):
    """Wrap to (-pi, pi] as ``features.wrap_angle``."""
    t = a + math.pi
    # for t in [0, 2 pi) the modulo is t itself, exactly: skip the floating-point remainder
    # (a library call, the slowest operation of a step), which only the rare |a| > pi needs
    w = (t - math.pi) if (t >= 0.0 and t < 2.0 * math.pi) else (t % (2.0 * math.pi) - math.pi)
    return math.pi if w == -math.pi else w


@_jit
def _limit6(t0, t1, t2, t3, t4, t5, max_t, max_r, per_axis):
    """``limits.limit_step`` of the twist ``(t0..t5)``: returns the limited twist and the scale.
    ``per_axis``: each axis clipped to its limit (the scale is the smallest clipped/requested
    ratio); else one scale for the whole step. Scalars in and out, so a caller's result row
    needs no slice (see :func:`_limit`)."""
    if per_axis:
        scale = 1.0
        t0, scale = _clip(t0, max_t, scale)
        t1, scale = _clip(t1, max_t, scale)
        t2, scale = _clip(t2, max_t, scale)
        t3, scale = _clip(t3, max_r, scale)
        t4, scale = _clip(t4, max_r, scale)
        t5, scale = _clip(t5, max_r, scale)
        return t0, t1, t2, t3, t4, t5, scale
    scale = 1.0
    t = max(abs(t0), abs(t1), abs(t2))
    r = max(abs(t3), abs(t4), abs(t5))
    if t > 0.0 and max_t / t < scale:
        scale = max_t / t
    if r > 0.0 and max_r / r < scale:
        scale = max_r / r
    return t0 * scale, t1 * scale, t2 * scale, t3 * scale, t4 * scale, t5 * scale, scale


@_jit
def _clip(v, cap, scale):
    """One axis of :func:`_limit6`'s per-axis rule: ``(clipped v, updated scale)``."""
    a = abs(v)
    if a > cap:
        return (cap if v > 0.0 else -cap), min(scale, cap / a)
    return v, scale


@_jit
def _limit(twist, max_t, max_r, per_axis):
    """``limits.limit_step`` in place on ``twist (6,)``; returns the scale (:func:`_limit6`)."""
    t0, t1, t2, t3, t4, t5, scale = _limit6(twist[0], twist[1], twist[2], twist[3], twist[4], twist[5], max_t, max_r, per_axis)
    twist[0], twist[1], twist[2], twist[3], twist[4], twist[5] = t0, t1, t2, t3, t4, t5
    return scale
