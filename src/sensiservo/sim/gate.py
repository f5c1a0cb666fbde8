"""The prediction gate: is the new view the same target, moved as the camera moved?

After every executed step the loop predicts where the points must appear, from the previous
points, their estimated depths and the executed motion, and rejects a view whose points are
farther than the gate from their predictions (half the target hidden, a wrong quadrilateral
picked). The predicted points are also the image sensor's search hint.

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
"""

from __future__ import annotations

import numpy as np

__all__ = ["GATE", "moved_points", "predict_points", "rejected"]

#: the loops' default gate (normalized units, ~90 px for the default camera); also the margin
#: the proposed law's field-of-view rule keeps (``control.visibility``)
GATE = 0.05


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


def rejected(measured: np.ndarray, predicted: np.ndarray, usable: np.ndarray, gate: float):
    """``(rejected, deviation)``, both ``(...)``: the largest distance of a measured point
    ``(..., n, 2)`` from its prediction, and whether it exceeds ``gate`` where the prediction
    is usable (an unusable prediction rejects nothing)."""
    with np.errstate(invalid="ignore"):
        dev = np.sqrt(((measured - predicted) ** 2).sum(-1)).max(-1)
        return usable & (dev > gate), dev
