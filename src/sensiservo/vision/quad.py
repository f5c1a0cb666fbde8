"""Plane quadrilaterals as ``(4, 2)`` arrays of corners: signed area, convexity, clockwise
order, aspect ratio. In image pixels (y down) "clockwise" means a positive signed area.

>>> import numpy as np
>>> sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])  # clockwise in the image
>>> poly_area(sq), poly_area(sq[::-1]), aspect(sq)
(2.0, -2.0, 2.0)
>>> bool(is_convex_cw(sq, 25.0)), bool(np.array_equal(clockwise(sq[::-1]), sq))
(True, True)
"""

from __future__ import annotations

import numpy as np

__all__ = ["poly_area", "poly_areas", "is_convex_cw", "convex_cw", "clockwise", "aspect"]


def poly_area(c: np.ndarray) -> float:
    """Signed area (positive = clockwise in the image, y down)."""
    return float(poly_areas(c))


def poly_areas(c: np.ndarray) -> np.ndarray:
    """Signed areas of quadrilaterals ``(..., 4, 2)`` (positive = clockwise in the image)."""
    x, y = c[..., 0], c[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def is_convex_cw(c: np.ndarray, min_angle_deg: float) -> bool:
    """Convex, clockwise, and every interior angle within ``[min_angle_deg, 180 - min_angle_deg]``."""
    return bool(convex_cw(c, min_angle_deg))


def convex_cw(c: np.ndarray, min_angle_deg: float) -> np.ndarray:
    """:func:`is_convex_cw` of quadrilaterals ``(..., 4, 2)``, as a boolean array."""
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


def aspect(c: np.ndarray) -> float:
    """Mean ratio of the longer to the shorter pair of opposite sides (>= 1)."""
    L = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
    a, b = L[0] + L[2], L[1] + L[3]
    return float(max(a, b) / max(min(a, b), 1e-12))
