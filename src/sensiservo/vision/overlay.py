"""A picture of an extraction: the image with the found edges, the corners labelled A-D, or
the failure reason (``sensiservo extract --overlay``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from .camera import Camera
from .gray import to_gray

if TYPE_CHECKING:
    from .extract import Extraction

__all__ = ["draw_overlay"]

_LABELS = "ABCD"


def draw_overlay(image: np.ndarray, extraction: Extraction, camera: Camera | None = None) -> np.ndarray:
    """A BGR copy of ``image`` with the found edges (green), corners (red) labelled A-D, or
    the failure reason. Without ``camera`` the edges are drawn straight between the corners;
    with it they follow the lens distortion."""
    img = to_gray(image) if image.ndim == 2 or image.shape[2] == 1 else np.ascontiguousarray(image[..., :3])
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
    scale = max(1, int(round(max(out.shape[:2]) / 800)))
    e = extraction
    if not e.found:
        cv2.putText(out, (e.reason or "not found")[:90], (10, 30 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.7 * scale, (0, 0, 255), scale, cv2.LINE_AA)
        return out
    c = np.asarray(e.corners_px, dtype=float)
    for j in range(4):
        p, q = c[j], c[(j + 1) % 4]
        if camera is not None and e.features is not None:
            a, b = e.features.points[j], e.features.points[(j + 1) % 4]
            s = np.linspace(0, 1, 50)[:, None]
            pts = camera.project(a * (1 - s) + b * s)
        else:
            pts = np.array([p, q])
        cv2.polylines(out, [np.round(pts * 16).astype(np.int32).reshape(-1, 1, 2)], False, (0, 200, 0), scale, cv2.LINE_AA, 4)
    centre = c.mean(axis=0)
    for j in range(4):
        cv2.circle(out, (int(round(c[j, 0] * 16)), int(round(c[j, 1] * 16))), 6 * scale * 16, (0, 0, 255), scale, cv2.LINE_AA, 4)
        d = c[j] - centre
        d = d / (np.linalg.norm(d) + 1e-9)
        org = c[j] + d * 22 * scale - np.array([8, -8]) * scale
        cv2.putText(out, _LABELS[j], (int(org[0]), int(org[1])), cv2.FONT_HERSHEY_SIMPLEX, 0.8 * scale, (0, 0, 255), 2 * scale, cv2.LINE_AA)
    return out
