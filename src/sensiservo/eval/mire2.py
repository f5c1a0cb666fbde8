"""ViSP's real ``mire-2`` sequence (497 frames, 384 x 288): where it is (:func:`.data.mire2`) and
how its frames are split for the measured numbers (:func:`frame_class`), the one split that
``scripts/vision_real.py``, ``scripts/mire2_visp_reference.py`` and ``tests/test_real_photos.py`` use.

The finder's and the edge tracker's parameters are chosen on the *development* frames
(:data:`DEVELOPMENT_FRAMES`, 1-250) and reported on the *validation* frames
(:data:`VALIDATION_FRAMES`, 251-501), never tuned on (docs/vision.md).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..vision.quad import outward_normals
from .data import mire2

__all__ = ["DEVELOPMENT_FRAMES", "VALIDATION_FRAMES", "frame_class", "mire2", "split_of"]

DEVELOPMENT_FRAMES = range(1, 251)  # frame numbers the parameters are chosen on
VALIDATION_FRAMES = range(251, 502)  # frame numbers they are reported on, never tuned on


def split_of(frame: int | str) -> str:
    """``"development"`` or ``"validation"``: the split of mire-2's frame number ``frame``."""
    k = int(frame)
    if k in DEVELOPMENT_FRAMES:
        return "development"
    if k in VALIDATION_FRAMES:
        return "validation"
    raise ValueError(f"split_of: mire-2 has no frame {frame!r} (frames {DEVELOPMENT_FRAMES.start}-{VALIDATION_FRAMES.stop - 1})")


def frame_class(gray: np.ndarray, corners: np.ndarray, d_px: float = 4.0, step_gray: float = 40.0) -> str:
    """``"isolated"`` when every side of the reference quadrilateral is clear: at >= 90 % of 24
    points along it, the grey level ``d_px`` outside is >= ``step_gray`` above the median level
    ``d_px`` inside (all sides); else ``"clutter"`` (a side touched by something about as dark
    as the target). From the image and the reference only, not from the finder."""
    c = np.asarray(corners, dtype=float)
    s = np.linspace(0.1, 0.9, 24)[:, None]
    g = gray.astype(np.float32)
    inner, outer = [], []
    for j, n in enumerate(outward_normals(c)):
        a, b = c[j], c[(j + 1) % 4]
        pts = a + s * (b - a)
        xy = np.concatenate([pts - d_px * n, pts + d_px * n]).astype(np.float32).reshape(1, -1, 2)
        v = cv2.remap(g, xy[..., 0], xy[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
        inner.append(v[:24])
        outer.append(v[24:])
    level = float(np.median(np.concatenate(inner)))
    clear = all(np.mean(o >= level + step_gray) >= 0.9 for o in outer)
    return "isolated" if clear else "clutter"
