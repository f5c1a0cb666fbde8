"""Rigid poses as the loops carry them: ``SE3`` at the API, 4 x 4 homogeneous matrices inside.

A closed loop composes a few poses every step (the camera, the step, the executed motion); a
``spatialmath.SE3`` costs microseconds each time it is built, multiplied or asked for ``.t``,
which is most of what a feature-level step costs beyond the mathematics. So the loops, sensors,
movers and depth estimators speak 4 x 4 ``float64`` matrices among themselves and accept an
``SE3`` wherever a pose comes in from a user.

>>> from spatialmath import SE3
>>> T = SE3.Trans(0.1, 0.0, -0.5) * SE3.Rz(0.3)
>>> A = pose_matrix(T)
>>> bool(np.allclose(rigid_inverse(A) @ A, np.eye(4)))
True
>>> pose_matrix(np.eye(4)).shape
(4, 4)
"""

from __future__ import annotations

import numpy as np
from spatialmath import SE3

__all__ = ["pose_matrix", "rigid_inverse"]


def pose_matrix(T) -> np.ndarray:
    """The 4 x 4 matrix of one pose: an ``SE3`` (its ``.A``) or a ``(4, 4)`` float array (itself,
    not copied: the callers never write into a pose). Anything else is a ``TypeError``: a pose
    given as something else (an SE3 list, a twist) must not be guessed at."""
    if isinstance(T, np.ndarray):
        if T.shape != (4, 4):
            raise TypeError(f"a pose matrix is 4 x 4, got shape {T.shape}")
        return T
    if isinstance(T, SE3):
        if len(T) != 1:
            raise TypeError(f"one pose expected, got an SE3 of {len(T)}")
        return T.A
    raise TypeError(f"a pose is an SE3 or a 4 x 4 matrix, got {type(T).__name__}")


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)``: ``[R^T, -R^T t]`` (exact, no general solve)."""
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out
