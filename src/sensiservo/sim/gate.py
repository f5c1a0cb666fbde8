"""The prediction gate: is the new view the same target, moved as the camera moved?

After every executed step the loop predicts where the points must appear, from the previous
points, their estimated depths and the executed motion, and rejects a view whose points are
farther than the gate from their predictions (half the target hidden, a wrong quadrilateral
picked). The predicted points are also the image sensor's search hint.

What a depth error can explain is not a reason to reject: a point seen again after a known
motion lies on the image of its viewing ray (its epipolar line), where along it depending on
its depth. So the deviation is measured from the segment of that line that the depths within
:data:`DEPTH_FACTOR` of the estimate give (:func:`rejected`; the image of a 3-D segment ahead
of the camera is a segment), not from the one point of the estimated depth. A wrong or
half-hidden target moves points off their rays, or along them beyond any plausible depth.

Both loops (one scene, ``run_loop``; N scenes, ``run_batch``) call these functions on arrays
with any leading scene axes, so they apply the same rules: a prediction is usable only when
every depth is finite and every point stays ahead of the camera.

>>> import numpy as np
>>> pts, z = np.array([[0.1, 0.0], [-0.1, 0.0]]), np.array([1.0, 1.0])
>>> xy, usable = predict_points(pts, z, np.eye(3), np.array([0.0, 0.0, -1.0]))  # 1 m back
>>> xy.tolist(), bool(usable)
([[0.05, 0.0], [-0.05, 0.0]], True)
>>> rejected(xy + [0.0, 0.06], pts, z, np.eye(3), np.array([0.0, 0.0, -1.0]), usable, gate=0.05)[0].tolist()
True
>>> # 0.015 along the ray (the x axis here): what a depth 1.5x too short gives -- no rejection
>>> rejected(xy + [0.015, 0.0], pts, z, np.eye(3), np.array([0.0, 0.0, -1.0]), usable, gate=0.01)[0].tolist()
False
>>> rejected(xy + [0.015, 0.0], pts, z, np.eye(3), np.array([0.0, 0.0, -1.0]), usable, gate=0.01, factor=1.0)[0].tolist()
True
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit

__all__ = ["GATE", "DEPTH_FACTOR", "moved_points", "predict_points", "rejected"]

#: the loops' default gate (normalized units, ~90 px for the default camera); also the margin
#: the proposed law's field-of-view rule keeps (``control.visibility``)
GATE = 0.05

#: the depths the gate allows a point: its estimate divided or multiplied by this. A depth is
#: accepted by the estimator from ~4 sigma of parallax (``min_parallax``), where it is only about
#: 25 % accurate (1 sigma): a factor 2 is -50 % / +100 %, two to four sigma either way
DEPTH_FACTOR = 2.0


def moved_points(points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Image points ``(..., n, 2)`` at depths ``z (..., n)`` seen again after the camera moved by
    ``(R, t)`` (``(..., 3, 3)``, ``(..., 3)``: new frame in the old): ``project(R^T (z m - t))``.
    Returns ``(points, in front)``, the second ``(...)`` bool (all points ahead of the camera)."""
    P = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1) * z[..., None]
    Q = np.matmul(P - t[..., None, :], R)  # coordinates in the new camera frame: R^T (P - t), row by row
    front = np.all(Q[..., 2] > 0, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return Q[..., :2] / Q[..., 2:3], front


def predict_points(points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray):
    """:func:`moved_points` and whether the prediction is usable ``(...)``: every depth finite
    (estimated) and every point ahead of the camera after the motion."""
    xy, front = moved_points(points, z, R, t)
    return xy, front & np.all(np.isfinite(z), axis=-1)


def rejected(measured: np.ndarray, points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray, usable: np.ndarray, gate: float, factor: float = DEPTH_FACTOR):
    """``(rejected, deviation)``, both ``(...)``, for measured points ``(..., n, 2)`` after the
    motion ``(R, t)`` of :func:`moved_points` from ``points`` at depths ``z``: the largest
    distance of a measured point from the image of its viewing ray between the depths
    ``z / factor`` and ``z * factor`` (the module docstring; ``factor`` 1: from the one
    prediction), and whether it exceeds ``gate`` where the prediction is usable (an unusable
    prediction rejects nothing). An end of that segment behind the camera after the motion (a
    step forward past the nearer depth) is replaced by the estimated depth's prediction, so the
    segment only shortens, toward the one-point prediction, which it always holds: this gate
    never rejects what the one-point gate accepts. One compiled pass over scenes and points."""
    lead = measured.shape[:-2]
    n = measured.shape[-2]
    S = int(np.prod(lead))
    dev = np.empty(S)
    _deviation(
        np.ascontiguousarray(measured, float).reshape(S, n, 2), np.ascontiguousarray(points, float).reshape(S, n, 2),
        np.ascontiguousarray(z, float).reshape(S, n), np.ascontiguousarray(R, float).reshape(S, 3, 3),
        np.ascontiguousarray(t, float).reshape(S, 3), float(factor), dev,
    )  # fmt: skip
    dev = dev.reshape(lead)
    with np.errstate(invalid="ignore"):
        return usable & (dev > gate), dev


@jit
def _deviation(meas, pts, z, R, t, factor, out):
    """:func:`rejected`'s deviation: per scene the largest distance of ``meas`` from the segment
    ``[near, far]``, each end ``project(zz a - b)`` with ``a = R^T (x, y, 1)``, ``b = R^T t``."""
    for s in range(meas.shape[0]):
        worst = 0.0
        for i in range(meas.shape[1]):
            x, y = pts[s, i, 0], pts[s, i, 1]
            a0 = R[s, 0, 0] * x + R[s, 1, 0] * y + R[s, 2, 0]
            a1 = R[s, 0, 1] * x + R[s, 1, 1] * y + R[s, 2, 1]
            a2 = R[s, 0, 2] * x + R[s, 1, 2] * y + R[s, 2, 2]
            b0 = R[s, 0, 0] * t[s, 0] + R[s, 1, 0] * t[s, 1] + R[s, 2, 0] * t[s, 2]
            b1 = R[s, 0, 1] * t[s, 0] + R[s, 1, 1] * t[s, 1] + R[s, 2, 1] * t[s, 2]
            b2 = R[s, 0, 2] * t[s, 0] + R[s, 1, 2] * t[s, 1] + R[s, 2, 2] * t[s, 2]
            zi = z[s, i]
            q2 = zi * a2 - b2
            px, py = (zi * a0 - b0) / q2, (zi * a1 - b1) / q2  # the prediction at the estimated depth
            zn, zf = zi / factor, zi * factor
            n2, f2 = zn * a2 - b2, zf * a2 - b2
            nx, ny = ((zn * a0 - b0) / n2, (zn * a1 - b1) / n2) if n2 > 0 else (px, py)
            fx, fy = ((zf * a0 - b0) / f2, (zf * a1 - b1) / f2) if f2 > 0 else (px, py)
            dx, dy = fx - nx, fy - ny
            wx, wy = meas[s, i, 0] - nx, meas[s, i, 1] - ny
            dd = dx * dx + dy * dy
            u = (wx * dx + wy * dy) / dd if dd > 0 else 0.0
            u = min(max(u, 0.0), 1.0)
            ex, ey = wx - u * dx, wy - u * dy
            d = math.sqrt(ex * ex + ey * ey)
            if d > worst or d != d:  # NaN (no depth) propagates, as the NumPy max does
                worst = d
                if d != d:
                    break
        out[s] = worst
