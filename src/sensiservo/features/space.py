"""3-D lines seen from the camera: where a viewing ray meets a line, and an image line's depths.

Coordinates are the camera frame (x right, y down, z forward); a 3-D line is ``X + t u``
(a point ``X`` on it and a direction ``u``), an image line ``(rho, theta)`` on the
normalized plane. Used by the depth estimator (the lines it triangulates) and by the
simulated target (the true depths of its edges).

>>> import numpy as np
>>> X, u = np.array([[0.0, 0.1, 2.0]]), np.array([[1.0, 0.0, 0.0]])  # a horizontal line 2 m ahead
>>> ray_line_depth(np.array([[0.0, 0.05, 1.0]]), X, u).round(6).tolist()
[2.0]
>>> z0, lt = line_depths(np.array([[0.05, np.pi / 2]]), X, u)   # its image: y = 0.05
>>> z0.round(6).tolist(), lt.round(6).tolist()                   # 1/Z constant along it
([2.0], [0.0])
"""

from __future__ import annotations

import numpy as np

__all__ = ["cross", "ray_line_depth", "line_depths"]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis of (..., 3) arrays; ~10x cheaper than np.cross for small arrays."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def ray_line_depth(ray: np.ndarray, X: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Depth (z) where the ray ``lambda * ray`` meets the 3-D line ``X + t u`` (closest approach)."""
    mu = cross(ray, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.einsum("ij,ij->i", cross(X, u), mu) / np.einsum("ij,ij->i", mu, mu)
    return lam * ray[:, 2]


def line_depths(lines: np.ndarray, X: np.ndarray, u: np.ndarray, step: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """``(z0, lambda_theta)`` of image lines ``(m, 2)`` whose 3-D lines are ``X + t u`` (current frame).

    ``z0``: depth where the line meets the ray of its foot point; ``lambda_theta``: the slope of
    ``1/Z`` along the image line (``1/Z`` is affine there, so the finite ``step`` is exact).
    """
    rho, theta = lines[:, 0], lines[:, 1]
    m = len(rho)
    c, s = np.cos(theta), np.sin(theta)
    rays = np.empty((2 * m, 3))  # the foot point's ray and one `step` further along the image line
    rays[:m, 0], rays[:m, 1], rays[:m, 2] = rho * c, rho * s, 1.0
    rays[m:, 0], rays[m:, 1], rays[m:, 2] = rho * c - step * s, rho * s + step * c, 1.0
    z = ray_line_depth(rays, np.concatenate([X, X]), np.concatenate([u, u]))
    z0, z1 = z[:m], z[m:]
    with np.errstate(divide="ignore", invalid="ignore"):
        return z0, (1.0 / z1 - 1.0 / z0) / step
