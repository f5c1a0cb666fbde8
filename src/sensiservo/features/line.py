"""Image line feature ``(rho, theta)`` (paper §II-B) and the classical plane-based form.

Conventions: ``x cos(theta) + y sin(theta) = rho`` on the normalized plane, twist
``[vx, vy, vz, wx, wy, wz]`` in the camera frame. ``c = cos(theta)``, ``s = sin(theta)``.

Every line matrix here has the same structure (proved in ``docs/equations.md``)::

    rho row   [lr c, lr s, -lr rho, (1 + rho^2) s, -(1 + rho^2) c,  0]
    theta row [lt c, lt s, -lt rho, -rho c,        -rho s,         -1]

where ``lr = -1/z0`` (z0 = depth of the line point imaged at the foot point) and ``lt`` is
the rate of change of inverse depth along the image line (``1/Z(t) = 1/z0 + t lt``, t the
normalized arc length from the foot point in direction ``(-s, c)``). The paper's eq. (11)
gets ``lt`` from the depths z1, z2 of the line points imaged at polar angles
``theta +/- dtheta``; Espiau/Chaumette get ``lr, lt`` from a plane containing the line.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._checks import finite, positive_depth

__all__ = [
    "line_L",
    "line_L_lambda",
    "line_L_rotation",
    "line_L_plane",
    "line_lambda_theta",
    "line_neighbour_depths",
]


def _check_dtheta(dtheta: float) -> float:
    dtheta = float(dtheta)
    if not (0.0 < dtheta < np.pi / 2):
        raise ValueError(f"dtheta must lie in (0, pi/2), got {dtheta!r}")
    return dtheta


def line_lambda_theta(rho: ArrayLike, dtheta: float, z1: ArrayLike, z2: ArrayLike) -> np.ndarray:
    """``lt = (1/z1 - 1/z2) / (2 rho tan(dtheta))``: translational factor of the theta row.

    Derived from eq. (10): the paper's ``L_theta_vx = lt cos(theta)`` and
    ``L_theta_vy = lt sin(theta)`` exactly, for any ``dtheta`` (docs/errata.md#eq-11-theta).
    """
    dtheta = _check_dtheta(dtheta)
    rho = finite("rho", rho)
    z1, z2 = positive_depth("z1", z1), positive_depth("z2", z2)
    if np.any(rho <= 0):
        raise ValueError("line_lambda_theta needs rho > 0 (the neighbour points collapse for rho = 0)")
    return (1.0 / z1 - 1.0 / z2) / (2.0 * rho * np.tan(dtheta))


def line_neighbour_depths(
    rho: ArrayLike, z0: ArrayLike, lambda_theta: ArrayLike, dtheta: float
) -> tuple[np.ndarray, np.ndarray]:
    """Depths ``(z1, z2)`` of the line points imaged at ``theta +/- dtheta``.

    Inverse depth is affine along the image line, and P1, P2 sit at arc length
    ``+/- rho tan(dtheta)`` from the foot point: ``1/z_{1,2} = 1/z0 +/- rho tan(dtheta) lt``.
    The inverse of :func:`line_lambda_theta` (together with ``2/z0 = 1/z1 + 1/z2``).
    Raises ``ValueError`` if the resulting depth is not positive (the neighbour point would
    be behind the camera: choose a smaller ``dtheta``).
    """
    dtheta = _check_dtheta(dtheta)
    rho = finite("rho", rho)
    z0 = positive_depth("z0", z0)
    lt = finite("lambda_theta", lambda_theta)
    k = rho * np.tan(dtheta) * lt
    inv1, inv2 = 1.0 / z0 + k, 1.0 / z0 - k
    if np.any(inv1 <= 0) or np.any(inv2 <= 0):
        raise ValueError("line_neighbour_depths: a neighbour point lies at or behind infinity; reduce dtheta")
    return 1.0 / inv1, 1.0 / inv2


def _rows(rho, theta, lr, lt) -> np.ndarray:
    rho, theta, lr, lt = (a.ravel() for a in np.broadcast_arrays(rho, theta, lr, lt))
    c, s = np.cos(theta), np.sin(theta)
    L = np.empty((rho.size, 2, 6))
    q = 1.0 + rho * rho
    L[:, 0, 0] = lr * c
    L[:, 0, 1] = lr * s
    L[:, 0, 2] = -lr * rho
    L[:, 0, 3] = q * s
    L[:, 0, 4] = -q * c
    L[:, 0, 5] = 0.0
    L[:, 1, 0] = lt * c
    L[:, 1, 1] = lt * s
    L[:, 1, 2] = -lt * rho
    L[:, 1, 3] = -rho * c
    L[:, 1, 4] = -rho * s
    L[:, 1, 5] = -1.0
    return L.reshape(-1, 6)


def line_L(
    rho: ArrayLike, theta: ArrayLike, z0: ArrayLike, z1: ArrayLike, z2: ArrayLike, dtheta: float
) -> np.ndarray:
    """The paper's plane-free line interaction matrix, eqs. (4), (9)-(11), **corrected**.

    ``[rho_dot, theta_dot]^T = L [v; w]`` from the depth ``z0`` of the line point imaged at the
    foot point and the depths ``z1, z2`` of the line points imaged at polar angles
    ``theta + dtheta`` and ``theta - dtheta``:

    - rho row (11): ``[-c/z0, -s/z0, rho/z0, (1+rho^2) s, -(1+rho^2) c, 0]`` (exact; the
      printed 6th entry is garbled, it is 0);
    - theta row (9)/(10): ``[L_thvx, L_thvy, cot(dtheta)/2 (1/z2 - 1/z1), -rho c, -rho s, -1]``
      with ``L_thvx, L_thvy`` as printed in (10), where ``rho1 = rho / cos(dtheta)`` is the polar
      radius of P1 (eq. 6).

    Corrections (docs/errata.md#eq-11-theta, verified by finite differences in ``tests/test_line.py``): the
    printed vz entry ``1/(2 z2) - 1/(2 z1)`` lacks the factor ``cot(dtheta)``; the printed
    w entries ``-rho1 c, -rho1 s`` are exact only with ``rho1`` read as the line's rho. With
    these, the matrix equals the exact line Jacobian for **every** ``dtheta`` in (0, pi/2).

    Scalars give ``(2, 6)``; M lines give ``(2M, 6)`` with rows ``rho_1, theta_1, rho_2, ...``.

    >>> L = line_L(0.2, 0.3, 0.5, 0.5, 0.5, 0.05)   # a fronto-parallel line: lt = 0
    >>> L[1].round(6).tolist()[3:]
    [-0.191067, -0.059104, -1.0]
    """
    dtheta = _check_dtheta(dtheta)
    rho, theta = finite("rho", rho), finite("theta", theta)
    z0, z1, z2 = positive_depth("z0", z0), positive_depth("z1", z1), positive_depth("z2", z2)
    if np.any(rho <= 0):
        raise ValueError("line_L needs rho > 0: the paper's construction (eqs. 5-8) divides by rho1")
    rho, theta, z0, z1, z2 = (a.ravel() for a in np.broadcast_arrays(rho, theta, z0, z1, z2))
    c, s = np.cos(theta), np.sin(theta)
    t1, t2 = theta + dtheta, theta - dtheta
    rho1 = rho / np.cos(dtheta)  # polar radius of P1 and P2, eq. (6)
    cot = 1.0 / np.tan(dtheta)
    # eq. (10), as printed
    L_thvx = (np.cos(t1) / z1 - np.cos(t2) / z2) * cot / (2 * rho1) + (np.sin(t2) / z2 + np.sin(t1) / z1) / (2 * rho1)
    L_thvy = (np.sin(t1) / z1 - np.sin(t2) / z2) * cot / (2 * rho1) - (np.cos(t1) / z1 + np.cos(t2) / z2) / (2 * rho1)
    L = np.empty((rho.size, 2, 6))
    q = 1.0 + rho * rho
    L[:, 0, :] = np.stack([-c / z0, -s / z0, rho / z0, q * s, -q * c, np.zeros_like(rho)], axis=-1)
    L[:, 1, 0] = L_thvx
    L[:, 1, 1] = L_thvy
    L[:, 1, 2] = 0.5 * cot * (1.0 / z2 - 1.0 / z1)  # corrected (9)/(11): factor cot(dtheta)
    L[:, 1, 3] = -rho * c  # corrected: rho of the line, not rho1
    L[:, 1, 4] = -rho * s
    L[:, 1, 5] = -1.0
    return L.reshape(-1, 6)


def line_L_lambda(rho: ArrayLike, theta: ArrayLike, z0: ArrayLike, lambda_theta: ArrayLike = 0.0) -> np.ndarray:
    """Exact line matrix from the foot-point depth ``z0`` and the theta factor ``lambda_theta``.

    Same matrix as :func:`line_L` (eq. 11 corrected), parametrised by what the depth estimator
    measures: ``z0`` from eq. (31) and ``lt`` from the theta change (companion of eq. 31).
    ``lambda_theta = 0`` gives the rho row of (11) over the theta row of (12).
    """
    rho, theta = finite("rho", rho), finite("theta", theta)
    z0 = positive_depth("z0", z0)
    return _rows(rho, theta, -1.0 / z0, finite("lambda_theta", lambda_theta))


def line_L_rotation(rho: ArrayLike, theta: ArrayLike) -> np.ndarray:
    """The simplified theta row, eq. (12): ``[0, 0, 0, -rho c, -rho s, -1]``.

    Exact only for lines parallel to the image plane (``z1 = z2``, ``lt = 0``); otherwise it
    ignores the theta change caused by translation (docs/errata.md#eq-12 gives its size). Scalars
    give ``(1, 6)``, M lines give ``(M, 6)``; these rows stacked are ``[0 | L_lw]`` of eq. (19).
    """
    rho, theta = finite("rho", rho), finite("theta", theta)
    rho, theta = (a.ravel() for a in np.broadcast_arrays(rho, theta))
    L = np.zeros((rho.size, 6))
    L[:, 3] = -rho * np.cos(theta)
    L[:, 4] = -rho * np.sin(theta)
    L[:, 5] = -1.0
    return L


def line_L_plane(
    rho: ArrayLike, theta: ArrayLike, A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike
) -> np.ndarray:
    """Classical Espiau/Chaumette line matrix from a plane ``A X + B Y + C Z + D = 0`` containing the line.

    ``lr = (A rho c + B rho s + C) / D`` and ``lt = (A s - B c) / D`` (Chaumette &
    Hutchinson 2006, Espiau et al. 1992; the form ViSP's ``vpFeatureLine`` and the MVTB use).
    Any plane through the 3-D line but not through the optical centre (``D != 0``) gives the
    same matrix. Scalars give ``(2, 6)``; M lines give ``(2M, 6)``.
    """
    rho, theta = finite("rho", rho), finite("theta", theta)
    A, B, C, D = (finite(n, v) for n, v in zip("ABCD", (A, B, C, D)))
    if np.any(D == 0):
        raise ValueError("line_L_plane: the plane must not contain the optical centre (D != 0)")
    c, s = np.cos(theta), np.sin(theta)
    lr = (A * rho * c + B * rho * s + C) / D
    lt = (A * s - B * c) / D
    return _rows(rho, theta, lr, lt)
