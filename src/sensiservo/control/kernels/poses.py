"""The float64 polishes of the pose-based laws, compiled: Gauss-Newton on the homography's
transfer error (2-1/2-D VS, ``hybrid.refine_homographies``) and on a planar pose's reprojection
error (PBVS, ``pbvs.polish_poses``), for ``k`` problems at once.

Both are small least squares solved per iteration through the triangle of :func:`_givens_row`
(the Cholesky factor of the normal equations, without forming them) and back substitution; in
NumPy each iteration was ~30 calls on tiny arrays (~50 us a problem), here it is a few hundred
flops. The single step and the batched engine call the same kernel (a single step is a batch
of one), so both give a view the same result.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import _jit
from .linalg import _clear_triangle, _givens_row


@_jit
def _back_substitute(R, z, x):
    """``R x = z`` for upper triangular ``R (n, n)``; False (x untouched) on a zero pivot."""
    n = R.shape[0]
    for j in range(n):
        if R[j, j] == 0.0:
            return False
    for p in range(n - 1, -1, -1):
        acc = z[p]
        for q in range(p + 1, n):
            acc -= R[p, q] * x[q]
        x[p] = acc / R[p, p]
    return True


@_jit
def _transfer_cost(h, src, dst, s):
    """``sum |dst - H(src)|^2`` of scene ``s`` for the homography ``h (9,)`` (inf where a point maps to infinity)."""
    c = 0.0
    for i in range(src.shape[1]):
        x = src[s, i, 0]
        y = src[s, i, 1]
        w = h[6] * x + h[7] * y + h[8]
        if w == 0.0:
            return math.inf
        du = (h[0] * x + h[1] * y + h[2]) / w - dst[s, i, 0]
        dv = (h[3] * x + h[4] * y + h[5]) / w - dst[s, i, 1]
        c += du * du + dv * dv
    return c


@_jit
def refine_homographies_batch(H, src, dst, iterations, out):
    """Gauss-Newton polish of ``k`` homographies ``H (k, 3, 3)`` (desired -> current, from
    ``src`` to ``dst (k, n, 2)``) into ``out (k, 3, 3)`` (unit Frobenius norm): the rule of
    ``hybrid.refine_homography``. ``J`` (``2n x 9``) has the scale of ``h`` in its null space
    (``J h = 0``), so the minimum-norm step minimises ``|J d + r|^2 + (h^T d)^2``: the row ``h``
    (right-hand side 0) joins ``J``'s rows in the triangle. A step is kept only if it lowers
    the cost; a scene stops at the first that does not, at cost 0, or after ``iterations``."""
    n = src.shape[1]
    R = np.empty((9, 9))
    z = np.empty(9)
    row = np.empty(9)
    d = np.empty(9)
    h = np.empty(9)
    hn = np.empty(9)
    for s in range(H.shape[0]):
        nrm = 0.0
        for a in range(3):
            for b in range(3):
                nrm += H[s, a, b] * H[s, a, b]
        nrm = math.sqrt(nrm)
        for a in range(9):
            h[a] = H[s, a // 3, a % 3] / nrm
        c = _transfer_cost(h, src, dst, s)
        for _ in range(iterations):
            if not (c < math.inf) or c == 0.0:
                break
            _clear_triangle(R, z)
            for i in range(n):
                x = src[s, i, 0]
                y = src[s, i, 1]
                w = h[6] * x + h[7] * y + h[8]
                u = (h[0] * x + h[1] * y + h[2]) / w
                v = (h[3] * x + h[4] * y + h[5]) / w
                # d u / d h = [P / w, 0, -(u / w) P], d v / d h = [0, P / w, -(v / w) P], P = (x, y, 1)
                row[0], row[1], row[2] = x / w, y / w, 1.0 / w
                row[3], row[4], row[5] = 0.0, 0.0, 0.0
                row[6], row[7], row[8] = -u / w * x, -u / w * y, -u / w
                _givens_row(R, z, row, dst[s, i, 0] - u)  # right-hand side -r
                row[0], row[1], row[2] = 0.0, 0.0, 0.0
                row[3], row[4], row[5] = x / w, y / w, 1.0 / w
                row[6], row[7], row[8] = -v / w * x, -v / w * y, -v / w
                _givens_row(R, z, row, dst[s, i, 1] - v)
            for a in range(9):
                row[a] = h[a]
            _givens_row(R, z, row, 0.0)  # the scale direction: no step along h
            if not _back_substitute(R, z, d):
                break
            nrm = 0.0
            for a in range(9):
                hn[a] = h[a] + d[a]
                nrm += hn[a] * hn[a]
            nrm = math.sqrt(nrm)
            for a in range(9):
                hn[a] /= nrm
            c_new = _transfer_cost(hn, src, dst, s)
            if not c_new < c:
                break
            c = c_new
            for a in range(9):
                h[a] = hn[a]
        for a in range(9):
            out[s, a // 3, a % 3] = h[a]


@_jit
def _reprojection_cost(model, pts, s, R, t):
    """``sum |pts - pi(R X + t)|^2`` of scene ``s`` (inf where a corner is not in front)."""
    c = 0.0
    for i in range(model.shape[0]):
        X0 = model[i, 0]
        X1 = model[i, 1]
        X2 = model[i, 2]
        pz = R[2, 0] * X0 + R[2, 1] * X1 + R[2, 2] * X2 + t[2]
        if not pz > 0.0:
            return math.inf
        px = R[0, 0] * X0 + R[0, 1] * X1 + R[0, 2] * X2 + t[0]
        py = R[1, 0] * X0 + R[1, 1] * X1 + R[1, 2] * X2 + t[1]
        du = px / pz - pts[s, i, 0]
        dv = py / pz - pts[s, i, 1]
        c += du * du + dv * dv
    return c


@_jit
def _rotation_exp(w0, w1, w2, E):
    """``E = exp([w]_x)`` (Rodrigues; series below 1e-4 rad), as ``rotation.rotation_exp``."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    th = math.sqrt(th2)
    if th < 1e-4:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / (th * th)
    E[0, 0] = 1.0 - b * (w1 * w1 + w2 * w2)
    E[1, 1] = 1.0 - b * (w0 * w0 + w2 * w2)
    E[2, 2] = 1.0 - b * (w0 * w0 + w1 * w1)
    E[0, 1] = -a * w2 + b * w0 * w1
    E[1, 0] = a * w2 + b * w0 * w1
    E[0, 2] = a * w1 + b * w0 * w2
    E[2, 0] = -a * w1 + b * w0 * w2
    E[1, 2] = -a * w0 + b * w1 * w2
    E[2, 1] = a * w0 + b * w1 * w2


@_jit
def polish_poses_batch(model, pts, R_in, t_in, iterations, R_out, t_out):
    """Gauss-Newton polish of ``k`` poses ``R_in (k, 3, 3)``, ``t_in (k, 3)`` of the planar
    ``model (n, 3)`` seen at the normalized corners ``pts (k, n, 2)``, into ``R_out``, ``t_out``:
    the rule of ``pbvs.polish_poses`` (update ``R <- exp([dw]_x) R``, ``t <- t + dt``; a step
    kept if it raises the cost by at most 1e-9 of it; a pose stops at the first that does, at a
    zero step or a rank-deficient Jacobian). Non-finite or not-in-front poses are copied."""
    n = model.shape[0]
    Rt = np.empty((6, 6))
    z = np.empty(6)
    row = np.empty(6)
    d = np.empty(6)
    R = np.empty((3, 3))
    Rn = np.empty((3, 3))
    E = np.empty((3, 3))
    t = np.empty(3)
    tn = np.empty(3)
    for s in range(R_in.shape[0]):
        for a in range(3):
            t[a] = t_in[s, a]
            for b in range(3):
                R[a, b] = R_in[s, a, b]
        c = _reprojection_cost(model, pts, s, R, t)
        for _ in range(iterations):
            if not (c < math.inf) or c == 0.0:
                break
            _clear_triangle(Rt, z)
            for i in range(n):
                X0 = model[i, 0]
                X1 = model[i, 1]
                X2 = model[i, 2]
                q0 = R[0, 0] * X0 + R[0, 1] * X1 + R[0, 2] * X2  # q = R X
                q1 = R[1, 0] * X0 + R[1, 1] * X1 + R[1, 2] * X2
                q2 = R[2, 0] * X0 + R[2, 1] * X1 + R[2, 2] * X2
                iz = 1.0 / (q2 + t[2])
                x = (q0 + t[0]) * iz
                y = (q1 + t[1]) * iz
                # d(x, y)/d(dt) = [[iz, 0, -x iz], [0, iz, -y iz]]; d(R X)/d(dw) = -[q]_x
                row[0], row[1], row[2] = iz, 0.0, -x * iz
                row[3] = -x * iz * q1
                row[4] = iz * q2 + x * iz * q0
                row[5] = -iz * q1
                _givens_row(Rt, z, row, pts[s, i, 0] - x)  # right-hand side -r
                row[0], row[1], row[2] = 0.0, iz, -y * iz
                row[3] = -iz * q2 - y * iz * q1
                row[4] = y * iz * q0
                row[5] = iz * q0
                _givens_row(Rt, z, row, pts[s, i, 1] - y)
            if not _back_substitute(Rt, z, d):
                break
            _rotation_exp(d[3], d[4], d[5], E)
            for a in range(3):
                tn[a] = t[a] + d[a]
                for b in range(3):
                    Rn[a, b] = E[a, 0] * R[0, b] + E[a, 1] * R[1, b] + E[a, 2] * R[2, b]
            c_new = _reprojection_cost(model, pts, s, Rn, tn)
            # the cost is known to ~1e-12 relative only (the residuals cancel): a step that does
            # not raise it beyond that is a step toward the fixed point, whose last digits are wanted
            if not c_new <= c * (1.0 + 1e-9):
                break
            c = c_new
            for a in range(3):
                t[a] = tn[a]
                for b in range(3):
                    R[a, b] = Rn[a, b]
            if d[0] == 0.0 and d[1] == 0.0 and d[2] == 0.0 and d[3] == 0.0 and d[4] == 0.0 and d[5] == 0.0:
                break
        for a in range(3):
            t_out[s, a] = t[a]
            for b in range(3):
                R_out[s, a, b] = R[a, b]


@_jit
def rotation_exp_batch(w, out):
    """``out[s] = exp([w_s]_x)`` for rotation vectors ``w (k, 3)`` (:func:`_rotation_exp`)."""
    E = np.empty((3, 3))
    for s in range(w.shape[0]):
        _rotation_exp(w[s, 0], w[s, 1], w[s, 2], E)
        for a in range(3):
            for b in range(3):
                out[s, a, b] = E[a, b]


@_jit
def reprojection_rms_batch(model, pts, rvecs, tvecs, out):
    """Reprojection RMS of the poses ``(exp([rvecs_s]_x), tvecs_s)`` against ``pts (k, n, 2)``
    into ``out (k,)`` (inf where a corner is not in front): ``sqrt(cost / n)``."""
    E = np.empty((3, 3))
    t = np.empty(3)
    for s in range(rvecs.shape[0]):
        _rotation_exp(rvecs[s, 0], rvecs[s, 1], rvecs[s, 2], E)
        t[0], t[1], t[2] = tvecs[s, 0], tvecs[s, 1], tvecs[s, 2]
        out[s] = math.sqrt(_reprojection_cost(model, pts, s, E, t) / model.shape[0])
