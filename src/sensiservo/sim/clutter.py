"""Clutter on the synthetic board (dots, handwriting, pen strokes, stickers, marks inside the
target) and a soft shadow band, laid out once per seed in metres on the board so that they
move with it from frame to frame. Drawn with OpenCV's anti-aliased primitives: they do not
need the sub-pixel fidelity of the target's edges (``texture``).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .texture import Texture

__all__ = ["clutter_layout", "draw_clutter", "shadow_factor"]

_LETTERS = "ABCDEFGHKLMNPRSTUVXYZ0123456789"


@lru_cache(maxsize=16)
def clutter_layout(seed: int, board: tuple[float, float], rect: tuple[float, float], margin: float, rect_gray: float, inside_marks: bool = True):
    """``(items, band)``: the clutter marks (kept ``margin`` clear of the target's edges) and
    the shadow band. ``inside_marks``: also lighter marks inside the target (not on a fiducial
    marker, whose cells they would change; the outside marks are the same either way)."""
    rng = np.random.default_rng(seed)
    bw, bh = board
    rw, rh = rect
    items: list[tuple] = []

    def outside(x0, y0, x1, y1):  # the bbox avoids the rectangle grown by the margin, and stays on the board
        inside_board = x0 > -bw / 2 + 0.01 and x1 < bw / 2 - 0.01 and y0 > -bh / 2 + 0.01 and y1 < bh / 2 - 0.01
        clear = x1 < -rw / 2 - margin or x0 > rw / 2 + margin or y1 < -rh / 2 - margin or y0 > rh / 2 + margin
        return inside_board and clear

    def inside(x0, y0, x1, y1):
        m = margin + 0.004
        return x0 > -rw / 2 + m and x1 < rw / 2 - m and y0 > -rh / 2 + m and y1 < rh / 2 - m

    def place(test, half_w, half_h, tries=200):
        for _ in range(tries):
            x, y = rng.uniform(-bw / 2, bw / 2), rng.uniform(-bh / 2, bh / 2)
            if test(x - half_w, y - half_h, x + half_w, y + half_h):
                return x, y
        return None

    for _ in range(60):  # dark dots of various sizes
        r = rng.uniform(0.0015, 0.008)
        p = place(outside, r, r)
        if p:
            items.append(("circle", p, r, rng.uniform(10, 120)))
    for _ in range(10):  # handwriting-like text
        n = int(rng.integers(3, 9))
        text = "".join(rng.choice(list(_LETTERS), n))
        hgt = rng.uniform(0.012, 0.035)
        wid = 0.75 * hgt * n
        p = place(outside, wid / 2 + 0.004, hgt / 2 + 0.004)
        if p:
            items.append(("text", (p[0] - wid / 2, p[1] + hgt / 2), text, hgt, rng.uniform(0.08, 0.16) * hgt, rng.uniform(20, 90)))
    for _ in range(8):  # pen strokes (polylines)
        k = int(rng.integers(2, 5))
        p = place(outside, 0.06, 0.06)
        if p:
            pts = np.asarray(p) + np.cumsum(rng.uniform(-0.04, 0.04, (k, 2)), axis=0)
            lo, hi = pts.min(axis=0) - 0.003, pts.max(axis=0) + 0.003
            if outside(lo[0], lo[1], hi[0], hi[1]):
                items.append(("stroke", pts, rng.uniform(0.001, 0.003), rng.uniform(20, 80)))
    for _ in range(3):  # small dark squares (magnets, stickers): quadrilaterals that are not the target
        s = rng.uniform(0.02, 0.05)
        p = place(outside, s, s)
        if p:
            a = rng.uniform(0, np.pi / 2)
            c, sn = np.cos(a) * s / 2, np.sin(a) * s / 2
            quad = np.asarray(p) + np.array([[-c + sn, -sn - c], [c + sn, sn - c], [c - sn, sn + c], [-c - sn, -sn + c]])
            items.append(("poly", quad, rng.uniform(rect_gray, rect_gray + 30)))
    n_outside = len(items)
    for _ in range(14):  # lighter marks inside the rectangle (scratches, a label, reflections)
        r = rng.uniform(0.002, 0.01)
        p = place(inside, r, r)
        if p:
            items.append(("circle", p, r, rng.uniform(rect_gray + 30, rect_gray + 110)))
    text = "".join(rng.choice(list(_LETTERS), 5))  # a light label at the centre
    hgt = 0.02
    wid = 0.75 * hgt * len(text)
    if inside(-wid / 2, -hgt / 2, wid / 2, hgt / 2):
        items.append(("text", (-wid / 2, hgt / 2), text, hgt, 0.003, min(rect_gray + 120, 255)))
    if not inside_marks:  # drawn after the draws above, so the band below is the same
        del items[n_outside:]
    # shadow band: a direction and an offset
    band = (rng.uniform(0, np.pi), rng.uniform(-0.1, 0.1), rng.uniform(0.08, 0.2), rng.uniform(0.005, 0.02))
    return tuple(items), band


def draw_clutter(tex: Texture, items) -> None:
    ny, nx = tex.shape
    S = 16  # 4 fractional bits
    lt = cv2.LINE_AA
    for it in items:
        kind = it[0]
        if kind == "circle":
            (x, y), r, g = it[1], it[2], it[3]
            c = tex.to_texel([x, y])
            rr = r / tex.tau
            if -rr < c[0] < nx + rr and -rr < c[1] < ny + rr:
                cv2.circle(tex.img, (int(round(c[0] * S)), int(round(c[1] * S))), max(int(round(rr * S)), 1), int(g), -1, lt, 4)
        elif kind in ("stroke", "poly"):
            pts = tex.to_texel(it[1])
            if pts[:, 0].max() < 0 or pts[:, 0].min() > nx or pts[:, 1].max() < 0 or pts[:, 1].min() > ny:
                continue
            p = np.round(pts * S).astype(np.int32).reshape(-1, 1, 2)
            if kind == "stroke":
                th = max(int(round(it[2] / tex.tau)), 1)
                cv2.polylines(tex.img, [p], False, int(it[3]), th, lt, 4)
            else:
                cv2.fillPoly(tex.img, [p], int(it[2]), lt, 4)
        elif kind == "text":
            (x, y), text, hgt, thick, g = it[1], it[2], it[3], it[4], it[5]
            o = tex.to_texel([x, y])
            h_tex = hgt / tex.tau
            if o[0] > nx or o[1] < 0 or o[1] - h_tex > ny or o[0] + 0.8 * h_tex * len(text) < 0:
                continue
            font = cv2.FONT_HERSHEY_SIMPLEX
            (_, h1), _ = cv2.getTextSize(text, font, 1.0, 1)
            cv2.putText(tex.img, text, (int(round(o[0])), int(round(o[1]))), font, h_tex / h1, int(g), max(int(round(thick / tex.tau)), 1), lt)


def shadow_factor(maps: np.ndarray, tex: Texture, band, depth: float) -> np.ndarray:
    """Multiplicative gain of a soft straight shadow band on the board, per output pixel."""
    angle, offset, width, soft = band
    c, s = np.float32(np.cos(angle)), np.float32(np.sin(angle))
    # signed distance (m) of the plane point from the band's centre line
    d = (maps[..., 0] * np.float32(tex.tau) + np.float32(tex.X0)) * c + (maps[..., 1] * np.float32(tex.tau) + np.float32(tex.Y0)) * s
    d -= np.float32(offset)
    inside = np.clip((np.float32(width / 2) - np.abs(d)) / np.float32(soft) + np.float32(0.5), 0, 1)
    return np.float32(1.0) - np.float32(depth) * inside
