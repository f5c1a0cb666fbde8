"""The closed loop's fast path: refine the 4 edges from a *prediction* of the corners (e.g.
the previous frame's corners moved by the executed motion) instead of detecting them.

No Canny, no Hough. Two coarse, lenient passes of the edge refinement with profiles long
enough to reach ``+/- search_px`` around the guessed sides land on the edges; one
full-density pass without RANSAC then refines them, with every acceptance test of the
refinement. Extract needs two full passes because its candidates are a few px off; here the
lines are already within a fraction of a pixel. ``extract.track`` wraps this with the
identity and border tests (docs/vision.md, "In the closed loop").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .camera import Camera
from .quad import clockwise
from .refine import PROFILE_SLACK_PX, Refined, RefineParams, refine

__all__ = ["TrackParams", "local_search"]


@dataclass(frozen=True)
class TrackParams:
    """Tuning of :func:`local_search` (pixels refer to the input image)."""

    search_px: float = 16.0  # how far from a guessed side its edge may be
    coarse_step_px: float = 4.0  # profile spacing of the coarse passes (at least the refinement's)
    coarse_support_frac: float = 0.5  # the coarse passes accept this fraction of min_support
    fine_step_px: float = 1.5  # profile spacing of the final pass (at least the refinement's)
    coarse_iterations: int = 2  # passes of the coarse search (the second centres the profiles on the edges)
    fine_iterations: int = 1  # passes of the final refinement (from lines within a fraction of a px)

    def __post_init__(self) -> None:
        if self.search_px <= 0 or self.coarse_step_px <= 0 or self.fine_step_px <= 0:
            raise ValueError("TrackParams: search_px, coarse_step_px and fine_step_px must be > 0")
        if not (0 < self.coarse_support_frac <= 1):
            raise ValueError("TrackParams.coarse_support_frac must lie in (0, 1]")
        if self.coarse_iterations < 1 or self.fine_iterations < 1:
            raise ValueError("TrackParams: coarse_iterations and fine_iterations must be >= 1")


def local_search(gray_f: np.ndarray, camera: Camera, guess_px: np.ndarray, rp: RefineParams, p: TrackParams) -> Refined:
    """The refined edges of the quadrilateral near the guessed corners ``guess_px`` ((4, 2)
    distorted pixels) of ``gray_f`` (float32 grey image); ``ok`` False with ``why`` (and the
    typed ``rejection``) if the local search or the final refinement fails. ``rp``: the
    tracking refinement (``ExtractParams.preset("tracking")``); its two passes here are
    derived from it with ``p``."""
    # coarse and lenient: it only has to land on the edges
    wide = dataclasses.replace(
        rp,
        profile_halfwidth_px=p.search_px + rp.centroid_halfwidth_px + PROFILE_SLACK_PX,
        sample_step_px=max(p.coarse_step_px, rp.sample_step_px),
        refine_iterations=p.coarse_iterations,
        min_support=p.coarse_support_frac * rp.min_support,
        min_seen_support=None if rp.min_seen_support is None else p.coarse_support_frac * rp.min_seen_support,
    )
    r = refine(gray_f, camera, clockwise(guess_px), wide)
    if not r.ok:
        return Refined(False, f"local search failed ({r.why})", rejection=r.rejection)
    fine = dataclasses.replace(rp, refine_iterations=p.fine_iterations, sample_step_px=max(p.fine_step_px, rp.sample_step_px))
    r = refine(gray_f, camera, camera.project(r.corners_xy), fine, ransac=False)
    if not r.ok:
        return Refined(False, f"local refinement failed ({r.why})", rejection=r.rejection)
    return r
