"""The prediction gate: is the new view the same target, moved as the camera moved?

After every executed step the loop predicts where the points must appear, from the previous
points, their estimated depths and the executed motion, and rejects a view whose points are
farther than the gate from their predictions (half the target hidden, a wrong quadrilateral
picked). The predicted points are also the image sensor's search hint.

What a depth error can explain is not a reason to reject: a point seen again after a known
motion lies on the image of its viewing ray (its epipolar line), where along it depending on
its depth. So the deviation is measured from the segment of that line that the depths within
:data:`DEPTH_FACTOR` of the estimate give (:func:`predicted_span`; the image of a 3-D segment
ahead of the camera is a segment), not from the one point of the estimated depth. A wrong or
half-hidden target moves points off their rays, or along them beyond any plausible depth.

Both loops (one scene, ``run_loop``; N scenes, ``run_batch``) call these functions on arrays
with any leading scene axes, so they apply the same rules: a prediction is usable only when
every depth is finite and every point stays ahead of the camera.

>>> import numpy as np
>>> pts, z = np.array([[0.1, 0.0], [-0.1, 0.0]]), np.array([1.0, 1.0])
>>> xy, usable = predict_points(pts, z, np.eye(3), np.array([0.0, 0.0, -1.0]))  # 1 m back
>>> xy.tolist(), bool(usable)
([[0.05, 0.0], [-0.05, 0.0]], True)
>>> rejected(xy + [0.0, 0.06], xy, usable, gate=0.05)[0].tolist()
True
>>> span = predicted_span(pts, z, np.eye(3), np.array([0.0, 0.0, -1.0]))   # depths 0.5 to 2 m
>>> round(float(span[0][0, 0]), 4), round(float(span[1][0, 0]), 4)  # point 0's x, along its ray
(0.0333, 0.0667)
>>> rejected(xy + [0.015, 0.0], xy, usable, gate=0.01, span=span)[0].tolist()   # a depth 1.5x short explains it
False
"""

from __future__ import annotations

import numpy as np

__all__ = ["GATE", "DEPTH_FACTOR", "moved_points", "predict_points", "predicted_span", "rejected"]

#: the loops' default gate (normalized units, ~90 px for the default camera); also the margin
#: the proposed law's field-of-view rule keeps (``control.visibility``)
GATE = 0.05

#: the depths the gate allows a point: its estimate divided or multiplied by this. A depth is
#: accepted by the estimator from ~4 sigma of parallax (``min_parallax``), where it is only about
#: 25 % accurate (1 sigma): a factor 2 is -50 % / +100 %, two to four sigma either way
DEPTH_FACTOR = 2.0


def _moved(points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray):
    """:func:`moved_points` with the in-front test per point ``(..., n)``."""
    P = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1) * z[..., None]
    Q = np.matmul(P - t[..., None, :], R)  # coordinates in the new camera frame: R^T (P - t), row by row
    with np.errstate(invalid="ignore", divide="ignore"):
        return Q[..., :2] / Q[..., 2:3], Q[..., 2] > 0


def moved_points(points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Image points ``(..., n, 2)`` at depths ``z (..., n)`` seen again after the camera moved by
    ``(R, t)`` (``(..., 3, 3)``, ``(..., 3)``: new frame in the old): ``project(R^T (z m - t))``.
    Returns ``(points, in front)``, the second ``(...)`` bool (all points ahead of the camera)."""
    xy, front = _moved(points, z, R, t)
    return xy, np.all(front, axis=-1)


def predicted_span(points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray, factor: float = DEPTH_FACTOR):
    """``(near, far)``, each ``(..., n, 2)``: where each point appears after the motion at its depth
    divided and multiplied by ``factor``, the ends of the segment of its epipolar line that
    :func:`rejected` measures from. An end behind the camera after the motion (a step forward
    past the nearer depth) is replaced by the prediction at the estimated depth itself, so the
    segment only shortens (toward the one-point prediction, never beyond what is in view)."""
    xy, front = _moved(points, z, R, t)
    ends = []
    for zk in (z / factor, z * factor):
        e, ok = _moved(points, zk, R, t)
        ends.append(np.where(ok[..., None], e, xy))
    return ends[0], ends[1]


def predict_points(points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray):
    """:func:`moved_points` and whether the prediction is usable ``(...)``: every depth finite
    (estimated) and every point ahead of the camera after the motion."""
    xy, front = moved_points(points, z, R, t)
    return xy, front & np.all(np.isfinite(z), axis=-1)


def rejected(measured: np.ndarray, predicted: np.ndarray, usable: np.ndarray, gate: float, span=None):
    """``(rejected, deviation)``, both ``(...)``: the largest distance of a measured point
    ``(..., n, 2)`` from its prediction, and whether it exceeds ``gate`` where the prediction
    is usable (an unusable prediction rejects nothing). ``span``: :func:`predicted_span`'s
    ``(near, far)``; the distance is then from the segment between them, which holds the
    prediction (so it is never larger than without)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        if span is None:
            off = measured - predicted
        else:
            near, far = span
            d, w = far - near, measured - near
            dd = (d * d).sum(-1)
            s = np.clip(np.where(dd > 0, (w * d).sum(-1) / np.where(dd > 0, dd, 1.0), 0.0), 0.0, 1.0)
            off = w - s[..., None] * d
        dev = np.sqrt((off**2).sum(-1)).max(-1)
        return usable & (dev > gate), dev
