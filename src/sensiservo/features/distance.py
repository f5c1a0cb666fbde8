"""Point-to-line distance (paper §II-C) and area size (paper §II-D)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._checks import finite, positive_depth

__all__ = ["distance_L", "distance_rows", "area_L"]


def distance_L(
    x: ArrayLike,
    y: ArrayLike,
    z: ArrayLike,
    rho: ArrayLike,
    theta: ArrayLike,
    z0: ArrayLike,
    lambda_theta: ArrayLike = 0.0,
) -> np.ndarray:
    """Interaction matrix of the distance ``d = rho - x cos(theta) - y sin(theta)``, eqs. (13)-(16).

    From (14), ``d_dot = rho_dot - c x_dot - s y_dot + (x s - y c) theta_dot``, with the point
    rows of (1) and the line rows of (11). All six columns are returned (the printed (15)
    drops wz; that entry is exactly 0). Corrections to the printed (16) (docs/errata.md#eq-16):

    - vz: ``rho/z0 - (x c + y s)/z`` -- the printed ``x c - y s`` has a sign error;
    - with ``lambda_theta`` (the theta row's translational factor, see ``line_L_lambda``)
      the result is exact: ``(x s - y c) lt [c, s, -rho]`` is added to the v-columns. The
      default ``lambda_theta = 0`` is the paper's (16), built on the rotation-only theta row
      (12), exact only for lines parallel to the image plane.

    ``(x, y, z)`` is the point (depth z), ``(rho, theta)`` the line, ``z0`` the depth of the line
    point imaged at its foot point. Arrays broadcast: N pairs give ``(N, 6)``, scalars ``(6,)``.

    >>> distance_L(0.1, 0.1, 0.5, 0.3, 0.0, 0.5).round(6).tolist()
    [0.0, 0.0, 0.4, 0.02, -0.08, 0.0]
    """
    x, y, rho, theta = (finite(n, a) for n, a in (("x", x), ("y", y), ("rho", rho), ("theta", theta)))
    z, z0 = positive_depth("z", z), positive_depth("z0", z0)
    lt = finite("lambda_theta", lambda_theta)
    scalar = all(np.ndim(a) == 0 for a in (x, y, z, rho, theta, z0, lt))
    x, y, z, rho, theta, z0, lt = (a.ravel() for a in np.broadcast_arrays(x, y, z, rho, theta, z0, lt))
    L = distance_rows(x, y, z, rho, theta, z0, lt)
    return L[0] if scalar else L


def distance_rows(x, y, z, rho, theta, z0, lt) -> np.ndarray:
    """:func:`distance_L` without input checks, on 1-D arrays of equal length (hot paths that
    have validated their inputs already). Returns ``(N, 6)``."""
    c, s = np.cos(theta), np.sin(theta)
    k = x * s - y * c  # coefficient of theta_dot in (14)
    L = np.empty((len(x), 6))
    a = 1.0 / z - 1.0 / z0
    L[:, 0] = (a + k * lt) * c
    L[:, 1] = (a + k * lt) * s
    L[:, 2] = rho / z0 - (x * c + y * s) / z - k * lt * rho
    L[:, 3] = (1 + rho**2) * s - x * y * c - (1 + y**2) * s - rho * c * k
    L[:, 4] = -(1 + rho**2) * c + (1 + x**2) * c + x * y * s - rho * s * k
    L[:, 5] = 0.0  # -c y + s x - k: identically zero, so rotation about the optical axis keeps d
    return L


def area_L(d1: ArrayLike, L_d1: ArrayLike, d2: ArrayLike, L_d2: ArrayLike) -> np.ndarray:
    """Interaction matrix of the area size ``S = d1 d2``, eqs. (17)-(18): ``L_s = L_d1 d2 + L_d2 d1``.

    ``d1, d2`` are two point-to-line distances (e.g. a corner to its two opposite edges of
    the rectangle) and ``L_d1, L_d2`` their ``(6,)`` (or ``(N, 6)``) rows from
    :func:`distance_L`. The product rule is exact; the accuracy of ``L_s`` is that of the
    distance rows it is given (pass ``lambda_theta`` to ``distance_L`` for the exact one).

    >>> area_L(0.5, [1, 0, 0, 0, 0, 0], 0.4, [0, 1, 0, 0, 0, 0]).tolist()
    [0.4, 0.5, 0.0, 0.0, 0.0, 0.0]
    """
    d1, d2 = finite("d1", d1), finite("d2", d2)
    L_d1, L_d2 = finite("L_d1", L_d1), finite("L_d2", L_d2)
    if L_d1.shape[-1] != 6 or L_d2.shape[-1] != 6:
        raise ValueError("area_L: L_d1 and L_d2 must have 6 columns")
    return L_d1 * d2[..., None] + L_d2 * d1[..., None]
