"""Plane quadrilaterals as ``(4, 2)`` arrays of corners: signed area, convexity, clockwise
order, outward side normals. In image pixels (y down) "clockwise" means a positive signed area.

>>> import numpy as np
>>> sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])  # clockwise in the image
>>> poly_area(sq), poly_area(sq[::-1])
(2.0, -2.0)
>>> outward_normals(sq).tolist() == outward_normals(sq[::-1])[[2, 1, 0, 3]].tolist() == [[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]
True
>>> bool(is_convex_cw(sq, 25.0)), bool(np.array_equal(clockwise(sq[::-1]), sq))
(True, True)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["poly_area", "poly_areas", "is_convex_cw", "convex_cw", "clockwise", "outward_normals", "interior_grid", "side_points"]


# Scalar Python on the corners: for 4 points it is ~20x faster than the same formulas as
# NumPy calls, and gives the same floating-point results (the same operations in the same order).


def poly_area(c: np.ndarray) -> float:
    """Signed area (positive = clockwise in the image, y down)."""
    pts = np.asarray(c, dtype=float).tolist()
    n = len(pts)
    acc = 0.0
    for i in range(n):
        (x0, y0), (x1, y1) = pts[i], pts[(i + 1) % n]
        acc += x0 * y1 - x1 * y0
    return 0.5 * acc


def poly_areas(c: np.ndarray) -> np.ndarray:
    """Signed areas of quadrilaterals ``(..., 4, 2)`` (positive = clockwise in the image):
    :func:`poly_area` vectorised over many (the Hough candidates), NumPy twin of it."""
    x, y = c[..., 0], c[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def is_convex_cw(c: np.ndarray, min_angle_deg: float) -> bool:
    """Convex, clockwise, and every interior angle within ``[min_angle_deg, 180 - min_angle_deg]``."""
    pts = np.asarray(c, dtype=float).tolist()
    k = len(pts)
    e = [(pts[(i + 1) % k][0] - pts[i][0], pts[(i + 1) % k][1] - pts[i][1]) for i in range(k)]
    for i in range(k):
        (ax, ay), (bx, by) = e[i], e[(i + 1) % k]
        if not ax * by - ay * bx > 0:
            return False
    n = [math.sqrt(ex * ex + ey * ey) for ex, ey in e]
    if any(v <= 0 for v in n):
        return False
    for i in range(k):
        # interior angle at vertex i+1 between -e_i and e_{i+1}
        (ax, ay), (bx, by) = e[i], e[(i + 1) % k]
        cosang = (-ax * bx + -ay * by) / (n[i] * n[(i + 1) % k])
        ang = math.degrees(math.acos(min(max(cosang, -1.0), 1.0)))
        if not (ang >= min_angle_deg and ang <= 180 - min_angle_deg):
            return False
    return True


def convex_cw(c: np.ndarray, min_angle_deg: float) -> np.ndarray:
    """:func:`is_convex_cw` of quadrilaterals ``(..., 4, 2)``, as a boolean array (its NumPy
    twin, vectorised over many)."""
    e = np.roll(c, -1, axis=-2) - c
    e1 = np.roll(e, -1, axis=-2)
    cross = e[..., 0] * e1[..., 1] - e[..., 1] * e1[..., 0]
    n = np.linalg.norm(e, axis=-1)
    ok = np.all(cross > 0, axis=-1) & np.all(n > 0, axis=-1)
    # interior angle at vertex i+1 between -e_i and e_{i+1}
    with np.errstate(divide="ignore", invalid="ignore"):
        cosang = np.sum(-e * e1, axis=-1) / (n * np.roll(n, -1, axis=-1))
    ang = np.degrees(np.arccos(np.clip(np.nan_to_num(cosang, nan=1.0), -1, 1)))
    return ok & np.all((ang >= min_angle_deg) & (ang <= 180 - min_angle_deg), axis=-1)


def clockwise(c: np.ndarray) -> np.ndarray:
    """The corners in clockwise order (reversed if they are not)."""
    return c if poly_area(c) > 0 else c[::-1].copy()


def outward_normals(c: np.ndarray) -> np.ndarray:
    """Unit normals ``(4, 2)`` of the sides ``j -> j + 1`` of the convex quadrilateral ``c``,
    pointing away from its centre (either orientation)."""
    # (scalar Python, like poly_area: the refinement calls it for every candidate)
    p = np.asarray(c, dtype=float).tolist()
    mx, my = sum(q[0] for q in p) / 4.0, sum(q[1] for q in p) / 4.0
    out = []
    for j in range(4):
        (ax, ay), (bx, by) = p[j], p[(j + 1) % 4]
        nx, ny = by - ay, ax - bx
        s = 1.0 / math.hypot(nx, ny)
        if nx * (mx - ax) + ny * (my - ay) > 0:
            s = -s
        out.append((nx * s, ny * s))
    return np.array(out)


def interior_grid(c: np.ndarray, n: int, lo: float = 0.1, hi: float = 0.9) -> np.ndarray:
    """``n`` x ``n`` points ``(n * n, 2)`` inside the quadrilateral ``c``, bilinear in its
    corners, ``lo``-``hi`` of the way across each pair of opposite sides.

    >>> interior_grid(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]), 2, 0.2, 0.8).round(9).tolist()
    [[2.0, 2.0], [8.0, 2.0], [2.0, 8.0], [8.0, 8.0]]
    """
    c = np.asarray(c, dtype=np.float64)
    U, V = np.meshgrid(np.linspace(lo, hi, n), np.linspace(lo, hi, n))
    U, V = U.ravel()[:, None], V.ravel()[:, None]
    return (1 - U) * (1 - V) * c[0] + U * (1 - V) * c[1] + U * V * c[2] + (1 - U) * V * c[3]


def side_points(c: np.ndarray, n: int, offset: float = 0.0, lo: float = 0.1, hi: float = 0.9) -> np.ndarray:
    """``n`` points ``lo``-``hi`` of the way along each side ``j -> j + 1`` of the
    quadrilaterals ``c`` ``(..., 4, 2)``, clockwise in the image (y down), moved ``offset`` px
    along the side's outward normal (inward when negative): ``(..., 4, n, 2)``, in ``c``'s dtype.

    >>> sq = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    >>> side_points(sq, 2, 1.0, 0.2, 0.8)[:2].tolist()  # the top side 1 px above, the right one 1 px right
    [[[2.0, -1.0], [8.0, -1.0]], [[11.0, 2.0], [11.0, 8.0]]]
    """
    a = np.asarray(c)
    b = np.roll(a, -1, axis=-2)
    t = b - a
    t /= np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-6)
    out = np.stack([t[..., 1], -t[..., 0]], axis=-1)  # outward for a clockwise quadrilateral (y down)
    s = np.linspace(lo, hi, n, dtype=a.dtype)[:, None]
    return a[..., None, :] + s * (b - a)[..., None, :] + offset * out[..., None, :]
