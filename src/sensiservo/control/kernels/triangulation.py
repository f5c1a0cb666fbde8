"""The triangulation depth estimator's update, compiled (``TriangulationDepthEstimator``)."""

from __future__ import annotations

import math

import numpy as np

from .jit import MAX_COND, _jit
from .linalg import solve3, sym_eig


# T_INFORMATIVE: new estimates computed; T_UNINFORMATIVE: the window's baseline is too short
T_INFORMATIVE, T_UNINFORMATIVE = 0, 1
_LINE_STEP = 0.1  # features.space.line_depths' step along the image line (1/Z is affine there: exact)


@_jit
def _ray_line_depth(r0, r1, r2, X, u):
    """Depth where the ray ``lambda r`` meets the 3-D line ``X + s u``. NumPy twin:
    ``features`` ``ray_line_depth`` (used by ``line_depths``)."""
    m0 = r1 * u[2] - r2 * u[1]
    m1 = r2 * u[0] - r0 * u[2]
    m2 = r0 * u[1] - r1 * u[0]
    c0 = X[1] * u[2] - X[2] * u[1]
    c1 = X[2] * u[0] - X[0] * u[2]
    c2 = X[0] * u[1] - X[1] * u[0]
    return (c0 * m0 + c1 * m1 + c2 * m2) / (m0 * m0 + m1 * m1 + m2 * m2) * r2


@_jit
def triangulation_update(R, t, rays, normals, count, Pb, Lb, Pa, La, Rm, tm, min_translation, min_parallax, zp, okp, z0, lt, okl):
    """One update of :class:`~sensiservo.control.TriangulationDepthEstimator` (its window
    rules and least squares) in place on the window ``R (W, 3, 3)``, ``t (W, 3)``, ``rays
    (W, n, 3)``, ``normals (W, m, 3)`` holding ``count`` views; ``Pb, Lb`` / ``Pa, La``: the
    features before / after the executed motion ``(Rm, tm)`` (new camera frame in the old).

    Points: ``X`` minimising the squared distances to every view's ray, ``sum_v (I - d d^T) X
    = sum_v (I - d d^T) c_v``, solved by :func:`solve3` (a point whose system is too
    ill-conditioned is not ok). Lines: the 3-D line closest to every interpretation plane,
    from the eigen-decomposition of ``N^T N`` (:func:`sym_eig`): direction = the smallest
    eigenvector (the reference's least right singular vector), a point = the least-squares
    solution in the two others, ok when the second singular value ``sqrt(lam_1)`` exceeds
    ``min_parallax``. Writes ``zp, okp (n,)``, ``z0, lt, okl (m,)``; returns
    ``(new count, T_INFORMATIVE or T_UNINFORMATIVE, baseline)``.
    """
    W = R.shape[0]
    n = Pa.shape[0]
    m = La.shape[0]
    tmp = np.empty((3, 3))
    # the window in the new frame: R_v <- Rm^T R_v, t_v <- Rm^T (t_v - tm)
    for v in range(count):
        for i in range(3):
            for k in range(3):
                tmp[i, k] = Rm[0, i] * R[v, 0, k] + Rm[1, i] * R[v, 1, k] + Rm[2, i] * R[v, 2, k]
        R[v] = tmp
        d0 = t[v, 0] - tm[0]
        d1 = t[v, 1] - tm[1]
        d2 = t[v, 2] - tm[2]
        for i in range(3):
            t[v, i] = Rm[0, i] * d0 + Rm[1, i] * d1 + Rm[2, i] * d2
    # the previous view joins only if it adds baseline (or the window is empty)
    if count == 0 or math.sqrt(tm[0] * tm[0] + tm[1] * tm[1] + tm[2] * tm[2]) >= min_translation:
        if count == W:
            for v in range(W - 1):
                R[v] = R[v + 1]
                t[v] = t[v + 1]
                rays[v] = rays[v + 1]
                normals[v] = normals[v + 1]
            count = W - 1
        for i in range(3):
            for k in range(3):
                R[count, i, k] = Rm[k, i]
            t[count, i] = -(tm[0] * Rm[0, i] + tm[1] * Rm[1, i] + tm[2] * Rm[2, i])
        for i in range(Pb.shape[0]):
            nr = math.sqrt(Pb[i, 0] * Pb[i, 0] + Pb[i, 1] * Pb[i, 1] + 1.0)
            rays[count, i, 0] = Pb[i, 0] / nr
            rays[count, i, 1] = Pb[i, 1] / nr
            rays[count, i, 2] = 1.0 / nr
        for j in range(Lb.shape[0]):
            c = math.cos(Lb[j, 1])
            s = math.sin(Lb[j, 1])
            nr = math.sqrt(c * c + s * s + Lb[j, 0] * Lb[j, 0])
            normals[count, j, 0] = c / nr
            normals[count, j, 1] = s / nr
            normals[count, j, 2] = -Lb[j, 0] / nr
        count += 1
    baseline = 0.0
    for v in range(count):
        baseline = max(baseline, math.sqrt(t[v, 0] * t[v, 0] + t[v, 1] * t[v, 1] + t[v, 2] * t[v, 2]))
    if baseline < min_translation:
        return count, T_UNINFORMATIVE, baseline

    D = np.empty(3)
    for i in range(n):
        nr = math.sqrt(Pa[i, 0] * Pa[i, 0] + Pa[i, 1] * Pa[i, 1] + 1.0)
        e0 = Pa[i, 0] / nr
        e1 = Pa[i, 1] / nr
        e2 = 1.0 / nr
        a00 = 1.0 - e0 * e0  # the current view's projector (centre at the origin: no b term)
        a01 = -e0 * e1
        a02 = -e0 * e2
        a11 = 1.0 - e1 * e1
        a12 = -e1 * e2
        a22 = 1.0 - e2 * e2
        b0 = b1 = b2 = 0.0
        par = 0.0
        for v in range(count):
            for k in range(3):
                D[k] = R[v, k, 0] * rays[v, i, 0] + R[v, k, 1] * rays[v, i, 1] + R[v, k, 2] * rays[v, i, 2]
            a00 += 1.0 - D[0] * D[0]
            a01 -= D[0] * D[1]
            a02 -= D[0] * D[2]
            a11 += 1.0 - D[1] * D[1]
            a12 -= D[1] * D[2]
            a22 += 1.0 - D[2] * D[2]
            dt = D[0] * t[v, 0] + D[1] * t[v, 1] + D[2] * t[v, 2]  # (I - D D^T) t_v
            b0 += t[v, 0] - D[0] * dt
            b1 += t[v, 1] - D[1] * dt
            b2 += t[v, 2] - D[2] * dt
            c0 = e1 * D[2] - e2 * D[1]
            c1 = e2 * D[0] - e0 * D[2]
            c2 = e0 * D[1] - e1 * D[0]
            par = max(par, math.sqrt(c0 * c0 + c1 * c1 + c2 * c2))
        x0, x1, x2, cond = solve3(a00, a01, a02, a11, a12, a22, b0, b1, b2, MAX_COND)
        zp[i] = x2
        okp[i] = par > min_parallax and cond > 0.0

    G = np.empty((3, 3))
    V = np.empty((3, 3))
    lam = np.empty(3)
    X = np.empty(3)
    u = np.empty(3)
    for j in range(m):
        rho = La[j, 0]
        c = math.cos(La[j, 1])
        s = math.sin(La[j, 1])
        nr = math.sqrt(c * c + s * s + rho * rho)
        q0 = c / nr
        q1 = s / nr
        q2 = -rho / nr
        G[0, 0] = q0 * q0
        G[0, 1] = q0 * q1
        G[0, 2] = q0 * q2
        G[1, 1] = q1 * q1
        G[1, 2] = q1 * q2
        G[2, 2] = q2 * q2
        h0 = h1 = h2 = 0.0  # N^T d (the current view's plane passes through the origin: d = 0)
        for v in range(count):
            for k in range(3):
                D[k] = R[v, k, 0] * normals[v, j, 0] + R[v, k, 1] * normals[v, j, 1] + R[v, k, 2] * normals[v, j, 2]
            dv = D[0] * t[v, 0] + D[1] * t[v, 1] + D[2] * t[v, 2]
            G[0, 0] += D[0] * D[0]
            G[0, 1] += D[0] * D[1]
            G[0, 2] += D[0] * D[2]
            G[1, 1] += D[1] * D[1]
            G[1, 2] += D[1] * D[2]
            G[2, 2] += D[2] * D[2]
            h0 += D[0] * dv
            h1 += D[1] * dv
            h2 += D[2] * dv
        G[1, 0] = G[0, 1]
        G[2, 0] = G[0, 2]
        G[2, 1] = G[1, 2]
        sym_eig(G, V, lam)  # ascending: lam[0] ~ 0 along the line, lam[1] = (2nd singular value)^2
        for k in range(3):
            u[k] = V[k, 0]
            X[k] = 0.0
        for e in range(1, 3):
            ce = (V[0, e] * h0 + V[1, e] * h1 + V[2, e] * h2) / lam[e]
            for k in range(3):
                X[k] += ce * V[k, e]
        okl[j] = lam[1] > 0.0 and math.sqrt(lam[1]) > min_parallax
        zf = _ray_line_depth(rho * c, rho * s, 1.0, X, u)
        z1 = _ray_line_depth(rho * c - _LINE_STEP * s, rho * s + _LINE_STEP * c, 1.0, X, u)
        z0[j] = zf
        lt[j] = (1.0 / z1 - 1.0 / zf) / _LINE_STEP
    return count, T_INFORMATIVE, baseline


@_jit
def triangulation_update_batch(R, t, rays, normals, count, idx, Pb, Lb, Pa, La, Rm, tm, min_translation, min_parallax, zp, okp, z0, lt, okl, status):
    """:func:`triangulation_update` for scenes ``idx`` (window arrays indexed by scene, the
    other inputs and the outputs by position in ``idx``); ``status (k,)`` receives each scene's."""
    for r in range(idx.shape[0]):
        s = idx[r]
        c, st, _b = triangulation_update(R[s], t[s], rays[s], normals[s], count[s], Pb[r], Lb[r], Pa[r], La[r], Rm[r], tm[r], min_translation, min_parallax, zp[r], okp[r], z0[r], lt[r], okl[r])
        count[s] = c
        status[r] = st
