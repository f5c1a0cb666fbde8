"""The active first step (§IV-B): a small known translation that gives the depth estimator its
first parallax, chosen so that it keeps the target in view.

The paper moves the camera by (-20, -10, 0) mm. When the target fills the image that step
pushes corners out of view (after an 80 mm approach along the axis at 480 mm, every method
stopped at step 1 with "features_lost"). The rule here sees only what a real controller sees,
the measured corners in the image (no depth is known before this step):

1. The nominal lateral step moves the image points the opposite way. If the corners keep at
   least ``min_margin_px`` to the image borders on the sides they move toward, take it.
2. Else the opposite lateral step, if the corners have that margin on the other sides.
3. Else move back along the optical axis by the same distance: every point of a target in
   front of the camera moves toward the principal point, so nothing can leave the image,
   and corners away from the image centre still get the radial parallax the estimator needs.

The size stays the nominal one (22.4 mm by default). ``min_margin_px = 120`` is about twice
the image motion of the paper's step at 400 mm with the default 8 mm lens (1818 px x 22.4 mm /
0.4 m = 102 px); a target closer than that falls to the axial step.

>>> choose_active_step(np.array([[700.0, 500], [900, 500], [900, 700], [700, 700]]), (1626, 1238)).tolist()
[-20.0, -10.0, 0.0]
>>> choose_active_step(np.array([[20.0, 20], [1600, 20], [1600, 1200], [20, 1200]]), (1626, 1238)).tolist()
[0.0, 0.0, -22.360679774997898]
"""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER_ACTIVE_STEP_MM", "AUTO", "choose_active_step", "resolve_active_step"]

PAPER_ACTIVE_STEP_MM = (-20.0, -10.0, 0.0)
AUTO = "auto"


def _margins(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Distances (px) of the corners to the left, right, top and bottom borders."""
    w, h = size
    return np.array([uv[:, 0].min() + 0.5, w - 0.5 - uv[:, 0].max(), uv[:, 1].min() + 0.5, h - 0.5 - uv[:, 1].max()])


def _fits(step_mm: np.ndarray, m: np.ndarray, min_margin_px: float) -> bool:
    # a camera motion +x moves the points -x (toward the left border), +y toward the top one
    need = []
    if step_mm[0] > 0:
        need.append(m[0])
    elif step_mm[0] < 0:
        need.append(m[1])
    if step_mm[1] > 0:
        need.append(m[2])
    elif step_mm[1] < 0:
        need.append(m[3])
    return all(x >= min_margin_px for x in need)


def choose_active_step(corners_px: np.ndarray, image_size: tuple[int, int], nominal_mm=PAPER_ACTIVE_STEP_MM, min_margin_px: float = 120.0) -> np.ndarray:
    """The active step (mm, camera frame) for corners seen at ``corners_px (n, 2)`` in an image
    of ``image_size = (width, height)`` px, by the rule of the module docstring."""
    d = np.asarray(nominal_mm, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0:
        raise ValueError(f"the nominal active step must be 3 finite numbers (mm), not all zero, got {nominal_mm!r}")
    m = _margins(np.asarray(corners_px, dtype=float).reshape(-1, 2), image_size)
    if _fits(d, m, min_margin_px):
        return d
    lateral = np.array([-d[0], -d[1], d[2]])
    if _fits(lateral, m, min_margin_px):
        return lateral
    return np.array([0.0, 0.0, -np.linalg.norm(d)])


def resolve_active_step(active_step_mm, corners_px: np.ndarray | None, image_size: tuple[int, int] | None) -> np.ndarray | None:
    """The step a loop executes: None (no active step), a given 3-vector (mm), or ``"auto"``
    (:func:`choose_active_step` around the paper's step; the paper's step itself when the
    sensor reports no corners or image size)."""
    if active_step_mm is None:
        return None
    if isinstance(active_step_mm, str):
        if active_step_mm != AUTO:
            raise ValueError(f"active_step_mm must be a 3-vector (mm), None or 'auto', got {active_step_mm!r}")
        if corners_px is None or image_size is None:
            return np.asarray(PAPER_ACTIVE_STEP_MM, dtype=float)
        return choose_active_step(corners_px, image_size)
    return np.asarray(active_step_mm, dtype=float)
