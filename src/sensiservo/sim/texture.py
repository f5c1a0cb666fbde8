"""The per-frame board texture of the renderer and its exact box-filter anti-aliasing.

A texture covers a region of the target plane with texels of side ``tau`` (m); its values are
the *exact* coverage, by a box of one image pixel seen on the plane (``bx`` x ``by``, across
each edge), of the shapes painted into it. Every shape is a union of axis-aligned boxes in the
texture, so the coverage of a texel is a product (or a sum of products) of 1-D overlaps.

>>> tex = Texture(-0.5, -0.5, 1.0, 2, 2, 0)
>>> tex.paint_box(-1.0, 0.0, -1.0, 1.0, 100, 0, 1.0, 1.0)   # the left half: texel centres at x = -0.5, 0.5
>>> tex.img.tolist()
[[100, 0], [100, 0]]
"""

from __future__ import annotations

import numpy as np

__all__ = ["coverage", "Texture", "paint_grid"]


def coverage(centres: np.ndarray, lo: float, hi: float, b: float) -> np.ndarray:
    """Fraction of the box ``[c - b/2, c + b/2]`` inside ``[lo, hi]`` for every centre ``c``."""
    c = (np.minimum(centres + b / 2, hi) - np.maximum(centres - b / 2, lo)) / b
    c[c > 1.0 - 1e-9] = 1.0  # full texels exactly 1 (rounding would make them "partial")
    c[c < 1e-9] = 0.0
    return c


class Texture:
    """A uint8 texture of the board region ``[X0, X0 + (nx-1) tau] x [Y0, ...]`` (texel centres)."""

    def __init__(self, X0: float, Y0: float, tau: float, nx: int, ny: int, fill: float):
        self.X0, self.Y0, self.tau = X0, Y0, tau
        self.img = np.full((ny, nx), int(round(fill)), dtype=np.uint8)

    @property
    def shape(self) -> tuple[int, int]:
        return self.img.shape

    def to_texel(self, XY: np.ndarray) -> np.ndarray:
        return (np.asarray(XY, dtype=float) - [self.X0, self.Y0]) / self.tau

    def paint_box(self, x_lo, x_hi, y_lo, y_hi, value: float, base: float, bx: float, by: float) -> None:
        """Paint the axis-aligned box with exact box-filter anti-aliasing over ``base``."""
        ny, nx = self.img.shape
        c0 = max(int(np.ceil((x_lo - bx / 2 - self.X0) / self.tau)), 0)
        c1 = min(int(np.floor((x_hi + bx / 2 - self.X0) / self.tau)), nx - 1)
        r0 = max(int(np.ceil((y_lo - by / 2 - self.Y0) / self.tau)), 0)
        r1 = min(int(np.floor((y_hi + by / 2 - self.Y0) / self.tau)), ny - 1)
        if c1 < c0 or r1 < r0:
            return
        cx = coverage(self.X0 + self.tau * np.arange(c0, c1 + 1), x_lo, x_hi, bx)
        cy = coverage(self.Y0 + self.tau * np.arange(r0, r1 + 1), y_lo, y_hi, by)
        block = self.img[r0 : r1 + 1, c0 : c1 + 1]
        fx, fy = np.flatnonzero(cx >= 1.0), np.flatnonzero(cy >= 1.0)
        if fx.size and fy.size:  # the fully covered interior (contiguous: the coverage is unimodal)
            block[fy[0] : fy[-1] + 1, fx[0] : fx[-1] + 1] = int(round(value))
        dv = value - base
        for r in np.flatnonzero(cy < 1.0):
            block[r, :] = np.rint(base + dv * cy[r] * cx).astype(np.uint8)
        for c in np.flatnonzero(cx < 1.0):
            block[:, c] = np.rint(base + dv * cy * cx[c]).astype(np.uint8)


def paint_grid(tex: Texture, dark_cells: np.ndarray, half_side: float, value: float, base: float, bx: float, by: float) -> None:
    """Paint a square ``[-half_side, half_side]^2`` divided into ``n x n`` equal cells (row 0 at
    the top, y down), the cells where ``dark_cells`` is true at ``value``, over ``base``, with
    the same exact box-filter coverage as :meth:`Texture.paint_box`: the dark coverage of a texel
    is ``sum over dark cells of cy[row] * cx[col]`` (the cells tile the square, so the sum is
    exact, also where two dark cells meet).

    >>> tex = Texture(-0.75, -0.75, 0.5, 4, 4, 200)
    >>> paint_grid(tex, np.array([[True, False], [False, True]]), 1.0, 0, 200, 0.5, 0.5)
    >>> tex.img.tolist()
    [[0, 0, 200, 200], [0, 0, 200, 200], [200, 200, 0, 0], [200, 200, 0, 0]]
    """
    D = np.asarray(dark_cells, dtype=float)
    n = D.shape[0]
    if D.shape != (n, n):
        raise ValueError(f"paint_grid: dark_cells must be square, got shape {D.shape}")
    ny, nx = tex.img.shape
    c0 = max(int(np.ceil((-half_side - bx / 2 - tex.X0) / tex.tau)), 0)
    c1 = min(int(np.floor((half_side + bx / 2 - tex.X0) / tex.tau)), nx - 1)
    r0 = max(int(np.ceil((-half_side - by / 2 - tex.Y0) / tex.tau)), 0)
    r1 = min(int(np.floor((half_side + by / 2 - tex.Y0) / tex.tau)), ny - 1)
    if c1 < c0 or r1 < r0:
        return
    edges = np.linspace(-half_side, half_side, n + 1)
    xs = tex.X0 + tex.tau * np.arange(c0, c1 + 1)
    ys = tex.Y0 + tex.tau * np.arange(r0, r1 + 1)
    # float32: the values end as uint8, and the block can hold millions of texels
    Cx = np.stack([coverage(xs, edges[k], edges[k + 1], bx) for k in range(n)]).astype(np.float32)  # (n, cols)
    Cy = np.stack([coverage(ys, edges[k], edges[k + 1], by) for k in range(n)]).astype(np.float32)  # (n, rows)
    g = Cy.T @ (D.astype(np.float32) * np.float32(value - base)) @ Cx  # the grey-level change, texel by texel
    g += np.float32(base + 0.5)  # + 0.5 and truncation: rounding (g >= 0)
    np.clip(g, 0, 255, out=g)
    tex.img[r0 : r1 + 1, c0 : c1 + 1] = g.astype(np.uint8)
