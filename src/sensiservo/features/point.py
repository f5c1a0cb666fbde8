"""Image point feature (paper §II-A)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._checks import finite, positive_depth

__all__ = ["point_L", "point_rows"]


def point_L(x: ArrayLike, y: ArrayLike, z: ArrayLike) -> np.ndarray:
    """Interaction matrix of normalized image points, eq. (1).

    ``[x_dot, y_dot]^T = L_x [v; w]`` with, per point,

    ``[[-1/z, 0, x/z, x y, -(1 + x^2), y], [0, -1/z, y/z, 1 + y^2, -x y, -x]]``.

    ``x, y, z`` broadcast together; N points give the stacked ``(2N, 6)`` matrix with rows
    ``x_1, y_1, x_2, y_2, ...``; scalars give ``(2, 6)``. Depths must be > 0.

    >>> point_L(0.0, 0.0, 0.5).round(3).tolist()[0]
    [-2.0, 0.0, 0.0, 0.0, -1.0, 0.0]
    """
    x, y = finite("x", x), finite("y", y)
    z = positive_depth("z", z)
    x, y, z = (a.ravel() for a in np.broadcast_arrays(x, y, z))
    return point_rows(x, y, 1.0 / z).reshape(-1, 6)


def point_rows(x: np.ndarray, y: np.ndarray, iz) -> np.ndarray:
    """Eq. (1) without input checks: ``(N, 2, 6)`` rows of points ``x, y (N,)`` at inverse
    depths ``iz`` (``(N,)`` or a scalar). The one NumPy home of the point rows: the
    translational columns ``[..., :3]`` are eq. (25)'s ``L_xv``, the rotational ones
    ``[..., 3:]`` eq. (23)'s ``L_xw`` (which does not depend on depth: pass ``iz = 0``).
    Compiled twin: ``control.kernels._point_rows``."""
    iz = np.broadcast_to(iz, x.shape)
    L = np.empty((x.size, 2, 6))
    L[:, 0, 0] = -iz
    L[:, 0, 1] = 0.0
    L[:, 0, 2] = x * iz
    L[:, 0, 3] = x * y
    L[:, 0, 4] = -(1.0 + x * x)
    L[:, 0, 5] = y
    L[:, 1, 0] = 0.0
    L[:, 1, 1] = -iz
    L[:, 1, 2] = y * iz
    L[:, 1, 3] = 1.0 + y * y
    L[:, 1, 4] = -x * y
    L[:, 1, 5] = -x
    return L
