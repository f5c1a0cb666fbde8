"""Drawing on the camera's image: the features a run measured, where they should go, how they moved.

Every function takes and returns plain arrays (an image ``(H, W)`` or ``(H, W, 3)`` BGR
uint8, pixels ``(n, 2)`` as ``(u, v)``, OpenCV's convention: the centre of the top-left pixel
at ``(0, 0)``), so any command that has an image and corners can use it: ``sensiservo run``
(its first/final images and animations), a tracker's ``--overlay``.

- :func:`to_bgr`, :func:`plain_canvas`: the picture to draw on (a camera frame, or the projected
  target on a plain canvas when there is no image, the feature-level mode);
- :func:`draw_features`: the measured corners (filled disks, one colour per point A-D, the
  colours of the figures), their desired positions (hollow squares), their trails;
- :func:`draw_desired_view`: the paper's Fig. 4 annotation: points A-D, lines 1-4 (line ``j``
  from corner ``j`` to ``j + 1``), the area feature's corner and its two distances;
- :func:`add_caption`: text lines in a strip *below* the image, so no text hides a feature;
- :func:`scale_px`, :func:`resize`: the same picture smaller (pixel centres kept).

Marker centres are drawn at sub-pixel positions, so the pixel at ``round(u), round(v)`` of a
measured corner has its point's colour (what ``tests/test_report.py`` samples).

>>> import numpy as np
>>> img = plain_canvas((320, 240), np.array([[100., 80], [220, 80], [220, 160], [100, 160]]))
>>> out = draw_features(img, np.array([[100., 80], [220, 80], [220, 160], [100, 160]]))
>>> out[80, 100].tolist() == list(POINT_COLORS_BGR[0]), out.shape
(True, (240, 320, 3))
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "POINT_NAMES", "POINT_COLORS_BGR", "DESIRED_COLOR_BGR", "AREA_COLOR_BGR", "to_bgr", "plain_canvas", "draw_features",
    "draw_desired_view", "add_caption", "scale_px", "resize",
]  # fmt: skip

POINT_NAMES = "ABCD"
# matplotlib's tab:blue, tab:orange, tab:green, tab:red (report.figures.COLORS), as BGR
POINT_COLORS_BGR = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214))
DESIRED_COLOR_BGR = (0, 215, 255)  # gold: the lines and labels of the desired view
AREA_COLOR_BGR = (255, 255, 0)  # cyan: the area feature's corner and distances
_SHIFT = 4  # sub-pixel drawing: coordinates in 1/16 px
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _unit(img: np.ndarray) -> int:
    """Line width (px) that reads the same on a 640 px and a 1626 px image."""
    return max(1, int(round(max(img.shape[:2]) / 700)))


def _fix(uv) -> tuple[int, int]:
    return int(round(float(uv[0]) * (1 << _SHIFT))), int(round(float(uv[1]) * (1 << _SHIFT)))


def _text(img, text: str, org, color, size: float, thick: int) -> None:
    o = (int(round(org[0])), int(round(org[1])))
    cv2.putText(img, text, o, _FONT, size, (0, 0, 0), thick + 2, cv2.LINE_AA)  # outline: readable on any grey
    cv2.putText(img, text, o, _FONT, size, color, thick, cv2.LINE_AA)


def to_bgr(image: np.ndarray) -> np.ndarray:
    """A BGR uint8 copy of a grey or BGR image (the image to draw on)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(1.0, float(img.max())))
    if img.ndim == 2 or img.shape[2] == 1:
        return cv2.cvtColor(img.reshape(img.shape[:2]), cv2.COLOR_GRAY2BGR)
    return np.ascontiguousarray(img[..., :3]).copy()


def plain_canvas(size: tuple[int, int], quad_px: np.ndarray | None = None, background: int = 215, fill: int = 70) -> np.ndarray:
    """A ``size = (width, height)`` light canvas with the quadrilateral ``quad_px (4, 2)`` filled
    dark (the projected target); None: the canvas alone (e.g. the target behind the camera)."""
    w, h = size
    img = np.full((h, w, 3), background, np.uint8)
    if quad_px is not None:
        q = np.asarray(quad_px, float)
        if np.all(np.isfinite(q)) and np.abs(q).max() < 1e6:  # cv2's fixed point overflows beyond
            cv2.fillPoly(img, [np.round(q * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)], (fill,) * 3, cv2.LINE_AA, _SHIFT)
    return img


def draw_features(
    image: np.ndarray,
    corners_px: np.ndarray | None,
    desired_px: np.ndarray | None = None,
    trails: np.ndarray | None = None,
    labels: bool = True,
) -> np.ndarray:
    """``image`` (copied to BGR) with the desired corners as hollow squares, the ``trails``
    ``(K, 4, 2)`` (earlier corners, oldest first) as thin polylines, the measured
    ``corners_px (4, 2)`` as filled disks labelled A-D (None: nothing measured in this frame)."""
    img = to_bgr(image)
    t = _unit(img)
    if trails is not None and len(trails) > 1:
        tr = np.asarray(trails, float)
        for i in range(tr.shape[1]):
            pts = np.round(tr[:, i] * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [pts], False, POINT_COLORS_BGR[i % 4], t, cv2.LINE_AA, _SHIFT)
            for p in tr[:-1, i]:
                cv2.circle(img, _fix(p), (2 * t) << _SHIFT, POINT_COLORS_BGR[i % 4], -1, cv2.LINE_AA, _SHIFT)
    if desired_px is not None:
        s = 9 * t
        for i, p in enumerate(np.asarray(desired_px, float)):
            a, b = _fix(p - s), _fix(p + s)
            cv2.rectangle(img, a, b, (0, 0, 0), 3 * t, cv2.LINE_AA, _SHIFT)
            cv2.rectangle(img, a, b, POINT_COLORS_BGR[i % 4], 2 * t, cv2.LINE_AA, _SHIFT)
    if corners_px is not None:
        c = np.asarray(corners_px, float)
        centre = c.mean(axis=0)
        for i, p in enumerate(c):
            cv2.circle(img, _fix(p), (6 * t + 1) << _SHIFT, (0, 0, 0), -1, cv2.LINE_AA, _SHIFT)
            cv2.circle(img, _fix(p), (6 * t) << _SHIFT, POINT_COLORS_BGR[i % 4], -1, cv2.LINE_AA, _SHIFT)
            if labels:
                d = p - centre
                d = d / (np.linalg.norm(d) + 1e-9)
                _text(img, POINT_NAMES[i % 4], p + d * 24 * t - np.array([7, -7]) * t, POINT_COLORS_BGR[i % 4], 0.7 * t, t + 1)
    return img


def draw_desired_view(image: np.ndarray, corners_px: np.ndarray, areas=((0, 1, 2),)) -> np.ndarray:
    """The paper's Fig. 4 on ``image``: the lines 1-4 (line ``j`` joins corner ``j`` and
    ``j + 1``, drawn a little past the corners and numbered inside the rectangle), the points
    A-D, and for each area ``(point, line_a, line_b)`` its corner ringed and its distances to
    the two lines as dimension lines (their product is the area size, eq. 13)."""
    img = to_bgr(image)
    t = _unit(img)
    c = np.asarray(corners_px, float)
    n = len(c)
    centre = c.mean(axis=0)
    for j in range(n):
        p, q = c[j], c[(j + 1) % n]
        d = q - p
        cv2.line(img, _fix(p - 0.12 * d), _fix(q + 0.12 * d), DESIRED_COLOR_BGR, t, cv2.LINE_AA, _SHIFT)
        mid = (p + q) / 2
        out = mid - centre
        out = out / (np.linalg.norm(out) + 1e-9)
        _text(img, f"line {j + 1}", mid - out * 40 * t - np.array([30, -8]) * t, DESIRED_COLOR_BGR, 0.7 * t, t + 1)
    for k, (i, la, lb) in enumerate(areas):
        p = c[i]
        for ln in (la, lb):
            a, b = c[ln], c[(ln + 1) % n]
            u = (b - a) / (np.linalg.norm(b - a) + 1e-12)
            foot = a + u * np.dot(p - a, u)
            # a dimension line: the perpendicular runs along an edge of a rectangle, so it is
            # drawn beside it, on the side away from the centre, with ticks to its ends
            along = (foot - p) / (np.linalg.norm(foot - p) + 1e-12)
            off = np.array([-along[1], along[0]])
            off = off if np.dot(off, p - centre) > 0 else -off
            d0, d1 = p + off * 38 * t, foot + off * 38 * t
            for e0, e1 in ((p + off * 8 * t, d0 + off * 6 * t), (foot + off * 8 * t, d1 + off * 6 * t)):
                cv2.line(img, _fix(e0), _fix(e1), AREA_COLOR_BGR, t, cv2.LINE_AA, _SHIFT)
            cv2.arrowedLine(img, _fix((d0 + d1) / 2), _fix(d0), AREA_COLOR_BGR, 2 * t, cv2.LINE_AA, _SHIFT, 12 * t / np.linalg.norm(d1 - d0))
            cv2.arrowedLine(img, _fix((d0 + d1) / 2), _fix(d1), AREA_COLOR_BGR, 2 * t, cv2.LINE_AA, _SHIFT, 12 * t / np.linalg.norm(d1 - d0))
            _text(img, f"d{ln + 1}", (d0 + d1) / 2 + off * 22 * t - np.array([12, -8]) * t, AREA_COLOR_BGR, 0.6 * t, t)
        cv2.circle(img, _fix(p), (14 * t) << _SHIFT, AREA_COLOR_BGR, 2 * t, cv2.LINE_AA, _SHIFT)
        inward = centre - p
        inward = inward / (np.linalg.norm(inward) + 1e-9)
        _text(img, f"area {k + 1} (corner {POINT_NAMES[i % 4]}): d{la + 1} x d{lb + 1}", p + inward * 150 * t, AREA_COLOR_BGR, 0.6 * t, t)
    return draw_features(img, c)


def add_caption(image: np.ndarray, lines: list[str], width_chars: int = 110) -> np.ndarray:
    """``image`` with a dark strip below it holding ``lines`` of text (each cut to ``width_chars``).
    The image's own pixels are unchanged, at the same coordinates."""
    img = to_bgr(image)
    w = img.shape[1]
    size = w / 1300  # ~110 characters of HERSHEY_SIMPLEX across the image
    (_, th), base = cv2.getTextSize("Ag", _FONT, size, 1)
    step = th + base + 6
    strip = np.full((step * len(lines) + 10, w, 3), 25, np.uint8)
    for k, s in enumerate(lines):
        cv2.putText(strip, s[:width_chars], (8, 6 + th + k * step), _FONT, size, (235, 235, 235), 1, cv2.LINE_AA)
    return np.vstack([img, strip])


def scale_px(uv: np.ndarray | None, s: float) -> np.ndarray | None:
    """Pixel positions in an image resized by ``s`` (pixel centres map to pixel centres)."""
    return None if uv is None else (np.asarray(uv, float) + 0.5) * s - 0.5


def resize(image: np.ndarray, s: float) -> np.ndarray:
    """``image`` resized by ``s`` (area averaging when smaller)."""
    if s == 1.0:
        return image
    h, w = image.shape[:2]
    return cv2.resize(image, (max(1, int(round(w * s))), max(1, int(round(h * s)))), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
