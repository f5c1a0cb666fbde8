"""Rotation helpers shared by the pose-based laws."""

from __future__ import annotations

import numpy as np

from . import kernels

__all__ = ["theta_u", "rotation_exp"]


def theta_u(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta u`` (rad) of a rotation matrix ``(3, 3)``, or of a stack
    ``(k, 3, 3)`` (then ``(k, 3)``: the batched engine's pose-based laws), ``theta`` in ``[0, pi]``.

    Not ``cv2.Rodrigues``: in OpenCV 5.1 it returns exactly 0 for ``sin(theta) < 1e-5``
    (a 5e-6 rad rotation comes back as 0), a dead band that hides small rotation errors.
    A single matrix is a stack of one: both engines compute each rotation the same way.
    """
    R = np.asarray(R, dtype=float)
    one = R.ndim == 2
    R = R.reshape(-1, 3, 3)
    c = np.clip((R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0) / 2.0, -1.0, 1.0)
    r = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)  # sin(theta) u
    s = np.sqrt(r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1] + r[:, 2] * r[:, 2])
    theta = np.arctan2(s, c)
    # theta < ~134 deg (c > -0.7): sin(theta) is either large or ~theta, so r / s is accurate
    out = r * np.where(s > 0, theta / np.where(s > 0, s, 1.0), 0.0)[:, None]
    for i in np.flatnonzero(c <= -0.7):
        # Near pi the antisymmetric part vanishes; the symmetric part (1 - c) u u^T carries u.
        B = 0.5 * (R[i] + R[i].T) - c[i] * np.eye(3)
        k = int(np.argmax(np.diag(B)))
        u = B[:, k] / np.sqrt(B[k, k] * (1.0 - c[i]))
        if u @ r[i] < 0:
            u = -u
        out[i] = theta[i] * u / np.linalg.norm(u)
    return out[0] if one else out


def rotation_exp(w: np.ndarray) -> np.ndarray:
    """``exp([w]_x)`` of rotation vectors ``w (k, 3)`` (Rodrigues' formula), ``(k, 3, 3)``;
    ``sin(th) / th`` and ``(1 - cos th) / th^2`` by their series below ``th = 1e-4``. Compiled
    (``kernels.rotation_exp_batch``): the pose polish uses the same formula."""
    w = np.ascontiguousarray(w, dtype=float).reshape(-1, 3)
    out = np.empty((len(w), 3, 3))
    kernels.rotation_exp_batch(w, out)
    return out
