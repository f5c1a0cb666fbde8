"""Sub-pixel edge refinement: from approximate corners of a dark quadrilateral to its 4 edge
lines and corners on the normalized plane, with the evidence that it is one (docs/vision.md).

Along every side, away from the corners, intensity profiles are sampled on the side's normals
*in the distorted image*; on each profile the edge is the centroid of the intensity derivative
(dark inside, bright outside), unbiased for any symmetric blur. The edge points are
undistorted with ``camera.normalize`` and a straight line is fitted on the normalized plane
(RANSAC start, then Tukey-weighted total least squares); the corners are the intersections of
adjacent lines. Edge support, contrast, the fit residual, straightness and the light-strip
test decide whether it is accepted: the named checks ``check_*`` below, each ``None`` or a
typed :class:`~.rejection.Rejection` (docs/vision.md, "The finder's policy").

The defaults of :class:`RefineParams` are the finder's (``vision.extract``): they are what runs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from . import kernels
from .camera import _UNDISTORT_CRITERIA, Camera
from .gray import sample
from .quad import clockwise, interior_grid, is_convex_cw, outward_normals, poly_area, side_points
from .rejection import Check, Rejection

__all__ = [
    "RefineParams",
    "Refined",
    "refine",
    "intersections",
    "PROFILE_SLACK_PX",
    "PLAIN_EDGES",
    "check_convex",
    "check_support",
    "check_contrast",
    "check_residual",
    "check_bow",
    "check_strip",
]

# The plain edge model: a step dark inside, light outside and nothing else round it (no local
# contrast, no falling steps, no light-strip, bow or hidden-side tests, the plain residual):
# a marker's border in its white quiet zone (``vision.markers``), or a baseline to compare
# the finder's defaults with: ``RefineParams(**PLAIN_EDGES)``
PLAIN_EDGES = {
    "local_contrast_px": None,
    "thin_gap_contrast": False,
    "edge_model": "rising",
    "max_strip_share": None,
    "max_rms_px": 1.0,
    "max_bow_px": None,
    "min_seen_support": None,
}
# a profile reaches at least this far past the derivative centroid's window (its outer
# samples difference the window's end points)
PROFILE_SLACK_PX = 1.0


@dataclass(frozen=True)
class RefineParams:
    """Tuning of :func:`refine` (pixels refer to the input image). The defaults are the
    finder's, chosen on the development split (docs/vision.md, "The finder's policy")."""

    profile_halfwidth_px: float = 8.0  # profile length each side of the current edge
    centroid_halfwidth_px: float = 4.0  # window of the derivative centroid around its peak
    corner_margin_px: float = 12.0  # no profiles this close to a corner (the other edge)...
    corner_margin_frac: float = 0.05  # ... or this fraction of the side, whichever is larger
    # ... but at most this fraction of it, so that a 40 px side keeps 24 px of profiles
    corner_margin_max_frac: float = 0.2
    sample_step_px: float = 1.0  # profile spacing along a side...
    min_profiles: int = 24  # ... or less, down to 1 px, so that a side has this many
    refine_iterations: int = 2  # passes, each resampling around the new lines
    min_side_px: float = 25.0
    min_corner_angle_deg: float = 25.0
    # between passes the corners are only checked for a convex quadrilateral with corner angles
    # of this share of ``min_corner_angle_deg`` (the lines still move: the final check is full)
    pass_angle_share: float = 0.5
    min_side_profiles: int = 8  # a side with fewer profiles is too short to measure
    # a side with fewer edge points than this many, or this share of its profiles, is not
    # supported (before the line fit; a RANSAC start needs them)
    min_edge_points: int = 8
    min_edge_point_share: float = 0.3
    # the line fit starts from the points within this many px of its start: a RANSAC line on
    # the first pass (the candidate's corners may be a few px off), the last pass's line after.
    # 2 px, not 2.5 (2026-12-21, chosen on the development split): dark clutter 2-3 px beyond a
    # side gives the thin light gap's far (falling) step, which a 2.5 px gate let into the fit
    # (light-margin development set 86.7 -> 88.0 % within 2 px, nothing lost elsewhere)
    ransac_gate_px: float = 1.5
    gate_px: float = 2.0
    # acceptance
    min_support: float = 0.6  # share of a side's profiles that show the edge and fit the line
    # None, or the least support of a side whose other profiles may count towards
    # ``min_support`` where they are *dark beyond* (``_dark_beyond``: no edge, and dark on both
    # sides, as dark as the target: clutter against that part of the side hides the edge
    # there, it is not elsewhere); one side of the four at most. The finder's 0.4: a side of a
    # real target may be partly hidden by dark clutter
    min_seen_support: float | None = 0.4
    # profiles count as dark beyond only on a target at least this many times
    # ``min_contrast_gray`` darker than its surround (on a pale one, noise and shading would
    # pass for dark)
    hidden_contrast_factor: float = 2.0
    # whether a profile whose edge point is off the side's line (an outlier of the fit) may
    # count as dark beyond too, not only one with no edge: dark clutter a thin light gap away
    # from the side gives the gap's far (falling) step there, not the side's own (2026-12-21,
    # chosen on the development split: synthetic clutter 84 -> 85, mire-2 frames 1-250 213 -> 215
    # found with gate_px, no more wrong)
    hidden_off_line: bool = True
    min_contrast_gray: float = 20.0  # a side's median contrast, at least (grey levels) ...
    # ... and a single profile shows the edge with this share of it
    profile_contrast_share: float = 1.0
    # None, or a pale target's ``min_contrast_gray`` (wherever it is used): one whose contrast
    # from the starting corners (``rough_contrast``: the median grey 4 px outside its sides
    # minus that inside) is below ``pale_contrast_gray``. A step of 25-50 grey, blurred and
    # shaded, leaves its profiles' local contrast near 20, so that a side falls short of
    # support; a dark target keeps the floor, which keeps weak texture and clutter steps off its
    # sides. Off; 14 in ``extract``'s second look (``PassParams.thin_gap_pale_contrast_gray``)
    pale_min_contrast_gray: float | None = None
    pale_contrast_gray: float = 50.0
    max_rms_px: float = 1.5
    # None, or the largest bow of an edge (px), + max_bow_frac x its length: edges are straight
    # (the tangent quadrilateral of a dark disc is no target; 1.5 % of a side allows an
    # uncalibrated lens's bend)
    max_bow_px: float | None = 0.5
    max_bow_frac: float = 0.015
    # None: a profile's contrast is the mean grey level beyond ``centroid_halfwidth_px`` outside
    # minus that inside. A number L: it is measured locally, the brightest level within L px
    # outside the edge minus the mean within L px inside, so that a side bordered by a thin
    # light margin and then dark clutter (a box's edge on a dark ground) still shows its edge.
    # The finder's 3 px: a side of a real target is often bordered by a thin light margin and
    # then dark clutter.
    local_contrast_px: float | None = 3.0
    # With ``local_contrast_px``: whether a step followed within ``local_contrast_px`` by a step
    # the other way (a thin light gap between the target and darker clutter, 2-3 px: blurred,
    # the gap never reaches its own light level, so its brightest level is short of the
    # card's) has at least its own rise (over the derivative's lobe round the peak, above the
    # centroid's 10 % threshold) as its contrast, not only the local one, which then falls
    # below ``min_contrast_gray`` on a pale or blurred target. Off: on every frame (2026-12-21,
    # the development split) it gains on the synthetic and light-margin sets but trades mire-2
    # frames both ways, and on the synthetic validation clutter it found 79 with 6 wrong against
    # 80 with 4; ``extract`` looks once more with it when nothing holds
    # (``PassParams.thin_gap_retry``; docs/vision.md, "Single frames where all four sides ...")
    thin_gap_contrast: bool = False
    # Which step on a profile is the edge. "rising": the strongest dark-to-bright step (the
    # target dark inside, bright outside). "either": that, or where a profile has none, its
    # strongest bright-to-dark step, so that a side whose outside changes along it (a box's
    # edge against a street scene: brighter here, darker there) keeps its edge points.
    edge_model: str = "either"
    # None, or the longest unbroken share of a side's profiles that may show a dark-to-bright
    # step (outward) on one straight line 6 px to 45 % of the quadrilateral inside it, bright
    # from it out to the side (``_inner_step``): a quadrilateral whose side is the far edge of
    # a light strip (a box's margin round the target) shows the target's own edge there
    max_strip_share: float | None = 0.15
    # With ``local_contrast_px``: whether a side's outside level (``Refined.outside_gray``, for
    # the darkness, dark-share, frame, cut-off and hidden-edge rules) is the inside level plus the
    # local contrast of its rising steps, the level just beyond the edge, rather than the mean
    # 4-8 px out (which dark clutter past a thin light gap pulls down to the target's own).
    # Off; on in ``extract``'s second look (``ExtractParams.preset_params("thin_gap")``)
    local_outside_level: bool = False
    # None, or ``(lo, hi)`` px: a side's falling steps off its line, ``lo``-``hi`` px outside
    # it and within ``gap_spread_px`` of their median (the far step of one thin light gap, dark
    # clutter beyond), count towards its support (``_gap_points``)
    gap_support_px: tuple[float, float] | None = (1.5, 5.0)
    gap_spread_px: float = 1.0
    # With ``edge_model`` "either": a side with at least ``min_edge_points`` rising steps and as
    # many falling ones ``gap_support_px`` beyond them is fitted as two parallel lines, the
    # target's edge the rising one (``_parallel_gap_fit``; on the same line, as a box's edge
    # against a scene lighter here and darker there, the plain fit stands)
    parallel_gap_fit: bool = True

    def __post_init__(self) -> None:
        if self.edge_model not in ("rising", "either"):
            raise ValueError(f"RefineParams.edge_model must be 'rising' or 'either', not {self.edge_model!r}")
        if self.centroid_halfwidth_px <= 0 or self.profile_halfwidth_px < self.centroid_halfwidth_px + PROFILE_SLACK_PX:
            raise ValueError("RefineParams: need 0 < centroid_halfwidth_px <= profile_halfwidth_px - 1")
        if not (0 < self.min_support <= 1):
            raise ValueError("RefineParams.min_support must lie in (0, 1]")
        if self.min_seen_support is not None and not (0 < self.min_seen_support <= self.min_support):
            raise ValueError("RefineParams.min_seen_support must be None or lie in (0, min_support]")
        if self.local_contrast_px is not None and self.local_contrast_px < 1:
            raise ValueError("RefineParams.local_contrast_px must be None or >= 1")
        if self.thin_gap_contrast and self.local_contrast_px is None:
            raise ValueError("RefineParams.thin_gap_contrast needs local_contrast_px (the gap's width is judged within it)")
        if self.sample_step_px <= 0 or self.refine_iterations < 1:
            raise ValueError("RefineParams: sample_step_px must be > 0 and refine_iterations >= 1")
        if self.gap_support_px is not None and not (len(self.gap_support_px) == 2 and 0 < self.gap_support_px[0] < self.gap_support_px[1]):
            raise ValueError(f"RefineParams.gap_support_px must be None or (lo, hi) px with 0 < lo < hi, not {self.gap_support_px!r}")
        if self.gap_spread_px <= 0:
            raise ValueError("RefineParams.gap_spread_px must be > 0")
        if self.pale_min_contrast_gray is not None and not 0 < self.pale_min_contrast_gray <= self.min_contrast_gray:
            raise ValueError(f"RefineParams.pale_min_contrast_gray must be None or in (0, min_contrast_gray], not {self.pale_min_contrast_gray}")
        if not self.pale_contrast_gray > 0:
            raise ValueError(f"RefineParams.pale_contrast_gray must be > 0, not {self.pale_contrast_gray}")
        if self.parallel_gap_fit and self.gap_support_px is None:
            raise ValueError("RefineParams.parallel_gap_fit needs gap_support_px (the gap's width is judged within it)")


@dataclass
class Refined:
    """The result of :func:`refine`: ``ok`` False with ``why`` when the edges failed; the
    per-edge numbers are those of the last pass that ran."""

    ok: bool
    why: str
    corners_xy: np.ndarray | None = None  # (4, 2) normalized plane, corner j = start of side j
    normals: np.ndarray | None = None  # (4, 2) outward unit normals (normalized plane)
    offsets: np.ndarray | None = None  # (4,)  n . p = c
    support: np.ndarray | None = None
    contrast: np.ndarray | None = None
    rms_px: np.ndarray | None = None
    n_points: np.ndarray | None = None
    inside_gray: float = np.nan  # median grey level just inside / outside the edges
    outside_gray: float = np.nan
    rising_share: np.ndarray | None = None  # (4,) per edge, share of the supported profiles whose step rises outward
    hidden: np.ndarray | None = None  # (4,) per edge, share of the profiles dark beyond (``RefineParams.min_seen_support``)
    rejection: Rejection | None = None  # the failed check when ``ok`` is False (``why`` is its message)

    def reject(self, rejection: Rejection) -> Refined:
        """This result turned down by ``rejection`` (``ok`` False, ``why`` its message)."""
        self.ok, self.why, self.rejection = False, rejection.message, rejection
        return self

    def edge_weight(self, falling: float = 0.5) -> float:
        """The least, over the 4 edges, of the edge support with the points where the edge
        falls outward (the outside darker: ``RefineParams.edge_model`` "either") counted
        ``falling`` times: a quadrilateral whose side is a bright strip's far edge ranks below
        the dark one inside it."""
        if self.support is None:
            return 0.0
        rise = np.ones(4) if self.rising_share is None else self.rising_share
        return float(np.min(self.support * (rise + falling * (1 - rise))))


def _failed(kind: Check, value: float, limit: float, message: str) -> Refined:
    return Refined(False, message, rejection=Rejection(kind, float(value), float(limit), message))


_ROUGH_OUT_PX = 4.0  # ``rough_contrast``: the outside is read this far beyond the sides (past the blur) ...
_ROUGH_PER_SIDE = 16  # ... at this many points along each (10-90 %)
_ROUGH_GRID = 8  # the inside on this grid a side (15-85 % across)


def rough_contrast(gray_f: np.ndarray, corners_px: np.ndarray) -> float:
    """The contrast of the quadrilateral ``corners_px`` (px, clockwise) in ``gray_f`` before
    any edge is measured: the median grey ``_ROUGH_OUT_PX`` outside its sides minus the median
    inside (``RefineParams.pale_contrast_gray``). Medians, so that marks inside and clutter
    beyond part of the sides leave it.

    >>> img = np.full((100, 100), 200, np.float32); img[20:80, 20:80] = 170
    >>> rough_contrast(img, np.array([[20.0, 20.0], [79.0, 20.0], [79.0, 79.0], [20.0, 79.0]]))
    30.0
    """
    c = np.asarray(corners_px, dtype=np.float64)
    outside = side_points(c, _ROUGH_PER_SIDE, _ROUGH_OUT_PX).reshape(-1, 2)
    return float(np.median(sample(gray_f, outside)) - np.median(sample(gray_f, interior_grid(c, _ROUGH_GRID, 0.15, 0.85))))


def refine(gray_f: np.ndarray, camera: Camera, corners_px: np.ndarray, p: RefineParams, ransac: bool = True) -> Refined:
    """Fit the 4 edge lines of ``gray_f`` (float32 grey image) from sub-pixel edge points,
    starting from approximate corners ``corners_px`` (distorted pixels, clockwise).

    ``ransac``: start the first pass from a RANSAC line (the corners may be a few px off);
    False when they are already within a pixel (the tracking pass)."""
    f = 0.5 * (camera.fx + camera.fy)
    xy = camera.normalize(corners_px)  # checks the corners are finite
    if p.pale_min_contrast_gray is not None and p.pale_min_contrast_gray < p.min_contrast_gray and rough_contrast(gray_f, corners_px) < p.pale_contrast_gray:
        p = dataclasses.replace(p, min_contrast_gray=p.pale_min_contrast_gray)
    normals = outward_normals(xy)
    offsets = normals[:, 0] * xy[:, 0] + normals[:, 1] * xy[:, 1]  # side j through corner j
    W, R = p.profile_halfwidth_px, p.centroid_halfwidth_px
    support = np.zeros(4)
    contrast = np.zeros(4)
    rms = np.zeros(4)
    npts = np.zeros(4, dtype=int)
    lv_in, lv_out = np.zeros(4), np.zeros(4)
    rising = np.zeros(4)
    hidden = np.zeros(4)  # share of a side's profiles dark beyond (``min_seen_support``)
    unseen: dict = {}  # the last pass's profiles of the sides short of ``min_support``
    arcs: list = [None] * 4  # the last pass's inliers of each side: (position along it, residual) px
    for it in range(p.refine_iterations):
        corners = intersections(normals, offsets)
        if corners is None:
            return _failed(Check.PARALLEL, np.nan, np.nan, "parallel edges")
        uv_c = _project(camera, corners)
        if not is_convex_cw(clockwise(uv_c), p.min_corner_angle_deg * p.pass_angle_share):
            return _failed(Check.CONVEXITY, np.nan, p.min_corner_angle_deg * p.pass_angle_share, "not a convex quadrilateral")
        new_n, new_c = normals.copy(), offsets.copy()
        for j in range(4):
            a, b = corners[j], corners[(j + 1) % 4]
            du, dv = uv_c[(j + 1) % 4] - uv_c[j]
            L = math.sqrt(du * du + dv * dv)
            if L < p.min_side_px:
                return _failed(Check.SIDE_LENGTH, L, p.min_side_px, "side too short")
            m = max(min(p.corner_margin_px, p.corner_margin_max_frac * L), p.corner_margin_frac * L)
            # a coarse step still leaves ``min_profiles`` on a short side (or all there are at 1 px)
            step = max(min(p.sample_step_px, (L - 2 * m) / p.min_profiles), min(1.0, p.sample_step_px))
            ns = int((L - 2 * m) / step)
            if ns < p.min_side_profiles:
                return _failed(Check.SIDE_LENGTH, ns, p.min_side_profiles, "side too short")
            s = (m + step * (np.arange(ns) + 0.5)) / L
            s = s[s < 1 - m / L]
            uv, nv = _side_profiles(camera, a, b, normals[j], 1.0 / f, s)
            e, con, valid, lvl, sgn = _edge_offsets(gray_f, uv, nv, W, R, p.profile_contrast_share * p.min_contrast_gray, p.local_contrast_px, p.edge_model, p.thin_gap_contrast)
            good, epts = _edge_points(camera, uv, nv, e, valid, W - R)
            least_points = max(p.min_edge_points, p.min_edge_point_share * len(s))
            if len(epts) < least_points:
                return _failed(Check.EDGE_POINTS, len(epts), least_points, f"edge {j} not supported ({good.mean():.0%} of {len(s)} profiles)")
            first, n0, c0 = it == 0 and ransac, normals[j], offsets[j]
            up_pts = sgn[good] > 0  # which edge points rise (all of them in the "rising" model)
            rise = up_pts if p.edge_model == "either" else None
            if rise is not None and first and not rise.all() and rise.sum() >= least_points:
                # the line through the rising steps first (the target's own edge), then all
                # points from it: falling steps off it (the far side of a thin light gap to
                # darker clutter, where the gap's own step is too weak) are outliers, whichever
                # half of the side they hold
                start = _robust_line(epts[rise], n0, c0, f, first=True, gate_px=p.ransac_gate_px)
                if start is not None:
                    first, n0, c0 = False, start[0], start[1]
            fit = _robust_line(epts, n0, c0, f, first=first, gate_px=p.ransac_gate_px if first else p.gate_px)
            if fit is None:
                return _failed(Check.LINE_FIT, np.nan, np.nan, f"edge {j}: line fit failed")
            if rise is not None and p.parallel_gap_fit and p.min_edge_points <= rise.sum() and (~rise).sum() >= p.min_edge_points:
                # rising steps and, a thin gap beyond them, its far (falling) steps: the two as
                # parallel lines, the target's edge through the rising ones (where they are too
                # few to start from, or the all-points fit let far steps within its gate pull it)
                fit = _parallel_gap_fit(epts, rise, fit, f, p) or fit
            n1, c1, inl, res_px = fit
            new_n[j], new_c[j] = n1, c1
            support[j] = (inl.sum() + _gap_points(sgn[good], inl, res_px, p).sum()) / len(s)
            contrast[j] = _median(con[good])
            lv_in[j], lv_out[j] = _median(lvl[0][good]), _median(lvl[1][good])
            if p.local_outside_level and up_pts.any():
                # the outside level just beyond the edge, where it rises: the inside level and
                # the step's own (local) contrast, not the mean 4-8 px out, which dark clutter
                # past a thin light gap pulls down to the target's level or below
                lv_out[j] = _median((lvl[0][good] + con[good])[up_pts])
            rms[j] = float(np.sqrt(np.mean(res_px[inl] ** 2)))
            npts[j] = int(inl.sum())
            rising[j] = float(np.mean(up_pts))
            if p.min_seen_support is not None and it == p.refine_iterations - 1 and support[j] < p.min_support:
                if p.hidden_off_line:
                    on_line = good.copy()
                    on_line[good] = inl  # (epts are the good profiles' points, in order)
                    unseen[j] = (uv, nv, on_line)
                else:
                    unseen[j] = (uv, nv, good)
            if p.max_bow_px is not None and it == p.refine_iterations - 1:
                arcs[j] = ((epts[inl] @ np.array([-n1[1], n1[0]])) * f, res_px[inl])
        normals, offsets = new_n, new_c
    corners = intersections(normals, offsets)
    if corners is None:
        return _failed(Check.PARALLEL, np.nan, np.nan, "parallel edges")
    uv_c = _project(camera, corners)
    # (the target's levels from all 4 sides: a side may have a falling step where it has one)
    level_in, level_out = float(np.median(lv_in)), float(np.median(lv_out))
    for j, (uv, nv, good) in unseen.items():
        # (only for a target clearly darker than its surround: on a pale one, noise and shading
        # would pass for dark)
        if level_out - level_in >= p.hidden_contrast_factor * p.min_contrast_gray:
            hidden[j] = _dark_beyond(gray_f, uv, nv, good, R + 1.0, level_in, level_out)
    r = Refined(True, "", corners, normals, offsets, support, contrast, rms, npts, level_in, level_out, rising, hidden)
    why = (
        check_convex(uv_c, p)
        or check_support(support, hidden, p)
        or check_contrast(contrast, p)
        or check_residual(rms, p)
        or check_bow(arcs, uv_c, p)
        or check_strip(gray_f, uv_c, p, level_in, level_out)
    )
    return r if why is None else r.reject(why)


def _parallel_gap_fit(pts: np.ndarray, rise: np.ndarray, fit: tuple, f: float, p: RefineParams) -> tuple | None:
    """A side's line when its edge points are of two kinds on two parallel lines: the rising
    steps ``pts[rise]`` (the target's own edge) and, ``gap_support_px``
    further out, the falling ones (the far step of a thin light gap to dark clutter along the
    side). Total least squares of both groups about their own centroids (one normal, an offset
    each), Tukey-weighted per group; ``fit`` (a :func:`_robust_line` result) starts it. The
    result is ``fit``'s form for the rising line, or None when the groups are not two parallel
    lines a gap apart (their offset outside ``gap_support_px``, or an rms above ``max_rms_px``)."""
    n, c = fit[0], fit[1]
    lo, hi = p.gap_support_px
    groups = (rise, ~rise)
    w = [np.ones(int(g.sum())) for g in groups]
    for _ in range(4):
        r = [(pts[g] @ n - c) * f for g in groups]
        mid = [np.median(ri) for ri in r]
        if not lo <= mid[1] - mid[0] <= hi:
            return None
        for k, ri in enumerate(r):
            w[k] = _tukey(ri - mid[k], _robust_scale(ri - mid[k]))
        if min(float(wk.sum()) for wk in w) < p.min_edge_points / 2:
            return None
        cen = [(wk @ pts[g]) / wk.sum() for wk, g in zip(w, groups)]
        S = sum(((pts[g] - m).T * wk) @ (pts[g] - m) for wk, g, m in zip(w, groups, cen))
        n_new = np.linalg.eigh(S)[1][:, 0]
        n = n_new if n_new @ fit[0] >= 0 else -n_new
        c = float(n @ cen[0])
    res = (pts @ n - c) * f
    r_rise = res[rise]
    inl_r = np.abs(r_rise) < p.gate_px
    if not inl_r.any():
        return None
    inl = _inliers(res, _robust_scale(r_rise[inl_r]))
    if float(np.sqrt(np.mean(res[inl] ** 2))) > p.max_rms_px:
        return None
    return n, c, inl, res


def _gap_points(sgn: np.ndarray, inl: np.ndarray, res_px: np.ndarray, p: RefineParams) -> np.ndarray:
    """Which of a side's edge points (their step's sign ``sgn``, whether they are ``inl``iers
    of its line, their residual ``res_px``, px outward) are the far step of a thin light gap
    beyond it (``RefineParams.gap_support_px``): falling steps off the line, ``lo``-``hi`` px
    outside it, within ``gap_spread_px`` of their median offset (one gap, parallel to the side).
    Dark clutter a thin light gap away hides the side's own (weak, blurred) rise there."""
    if p.gap_support_px is None or p.edge_model != "either":
        return np.zeros(len(sgn), dtype=bool)
    lo, hi = p.gap_support_px
    gap = (sgn < 0) & ~inl & (res_px >= lo) & (res_px <= hi)
    if gap.sum() == 0:
        return gap
    return gap & (np.abs(res_px - np.median(res_px[gap])) <= p.gap_spread_px)


def check_convex(uv_c: np.ndarray, p: RefineParams) -> Rejection | None:
    """The corners ``uv_c`` (px, clockwise) make a convex quadrilateral of positive area with
    every corner angle >= ``min_corner_angle_deg``."""
    if poly_area(uv_c) <= 0 or not is_convex_cw(uv_c, p.min_corner_angle_deg):
        return Rejection(Check.CONVEXITY, np.nan, p.min_corner_angle_deg, "not a convex quadrilateral")
    return None


def check_support(support: np.ndarray, hidden: np.ndarray, p: RefineParams) -> Rejection | None:
    """Every side has ``min_support`` (or, one side, ``min_seen_support`` with the profiles dark
    beyond making up the rest: :func:`_short_of_support`); the value is the least support."""
    if not _short_of_support(support, hidden, p):
        return None
    msg = f"edge support {np.round(support, 2).tolist()} < {p.min_support}" + (f" (dark beyond: {np.round(hidden, 2).tolist()})" if p.min_seen_support is not None else "")
    return Rejection(Check.SUPPORT, float(np.min(support)), p.min_support, msg)


def check_contrast(contrast: np.ndarray, p: RefineParams) -> Rejection | None:
    """Every side's median contrast (grey levels) is >= ``min_contrast_gray``."""
    if np.any(contrast < p.min_contrast_gray):
        return Rejection(Check.CONTRAST, float(np.min(contrast)), p.min_contrast_gray, f"edge contrast {np.round(contrast, 1).tolist()} < {p.min_contrast_gray}")
    return None


def check_residual(rms: np.ndarray, p: RefineParams) -> Rejection | None:
    """Every side's line-fit residual rms (px) is <= ``max_rms_px``."""
    if np.any(rms > p.max_rms_px):
        return Rejection(Check.RESIDUAL, float(np.max(rms)), p.max_rms_px, f"edge residual rms {np.round(rms, 2).tolist()} px > {p.max_rms_px}")
    return None


def check_bow(arcs: list, uv_c: np.ndarray, p: RefineParams) -> Rejection | None:
    """No side bows (:func:`_bow` of its inliers ``arcs[j]`` = (position, residual) px) by more
    than ``max_bow_px`` + ``max_bow_frac`` x its length (``uv_c``: the corners, px); off when
    ``max_bow_px`` is None. The value is the largest bow, the limit that side's."""
    if p.max_bow_px is None:
        return None
    bow = np.array([_bow(*a) for a in arcs])
    limit = p.max_bow_px + p.max_bow_frac * np.linalg.norm(np.roll(uv_c, -1, axis=0) - uv_c, axis=1)
    if np.any(bow > limit):
        j = int(np.argmax(bow))
        return Rejection(Check.BOW, float(bow[j]), float(limit[j]), f"edge {j} is curved (bow {np.max(bow):.1f} px)")
    return None


def check_strip(gray_f: np.ndarray, uv_c: np.ndarray, p: RefineParams, level_in: float, level_out: float) -> Rejection | None:
    """No side is the far edge of a light strip (:func:`_inner_step`'s share of its profiles
    <= ``max_strip_share``); off when ``max_strip_share`` is None."""
    if p.max_strip_share is None:
        return None
    side, share, depth = _inner_step(gray_f, uv_c, p, level_in, level_out)
    if share > p.max_strip_share:
        return Rejection(Check.STRIP, share, p.max_strip_share, f"edge {side} is the far side of a light strip ({share:.0%} of it shows an edge {depth:.0f} px inside)")
    return None


def _short_of_support(support: np.ndarray, hidden: np.ndarray, p: RefineParams) -> bool:
    """Whether the edges fail ``min_support``: a side short of it, unless (``min_seen_support``)
    it is the only one, has at least ``min_seen_support`` and its profiles dark beyond
    (``hidden``) make up the rest."""
    short = np.flatnonzero(support < p.min_support)
    if len(short) == 0:
        return False
    if p.min_seen_support is None or len(short) > 1:
        return True
    j = short[0]
    return bool(support[j] < p.min_seen_support or support[j] + hidden[j] < p.min_support)


def _dark_beyond(gray_f: np.ndarray, uv: np.ndarray, nv: np.ndarray, good: np.ndarray, d_px: float, level_in: float, level_out: float) -> float:
    """The share of a side's profiles (at ``uv``, outward ``nv``) that show no edge (not
    ``good``: an edge off the line is no hidden edge) and are dark beyond: the grey levels
    ``d_px`` inside and outside both nearer the quadrilateral's inside level ``level_in``
    than its outside level ``level_out`` (the medians over its sides), and the outside less
    than a quarter of that step above the inside. A side running on over a light surface (a
    card round the target) is not hidden there."""
    rest = ~good
    if not rest.any():
        return 0.0
    pts = np.concatenate([uv[rest] + d_px * nv[rest], uv[rest] - d_px * nv[rest]]).astype(np.float32)
    h, w = gray_f.shape
    seen = np.all((pts >= 0) & (pts <= np.array([w - 1, h - 1], np.float32)), axis=1)
    v = cv2.remap(gray_f, pts[None, :, 0], pts[None, :, 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
    m = int(rest.sum())
    step = level_out - level_in
    out, inn = v[:m], v[m:]
    # and no rise across it of a quarter of the target's step (a weak edge on a pale target is not hidden)
    dark = seen[:m] & seen[m:] & (np.maximum(out, inn) <= level_in + 0.5 * step) & (out - inn <= 0.25 * step)
    return float(dark.sum() / len(uv))


def _bow(t_px: np.ndarray, d_px: np.ndarray) -> float:
    """The bow (px) of a side's inliers, at position ``t_px`` along it with residual ``d_px``
    from its line: the largest deviation over their extent of the parabola through them. A
    straight edge, not an arc: a disc's tangent quadrilateral passes the line fit's residual
    test, its edge points bend away. (The quadratic term by projection on the centred t^2:
    the line fit leaves no constant or linear part in the residuals; np.polyfit costs ~40 us.)"""
    if len(t_px) < 8:
        return 0.0
    half = 0.5 * float(t_px.max() - t_px.min())
    if len(t_px) >= 32:
        # on the medians of 8 stretches along the side: a few stray points near an end (clutter
        # at a corner) pull the least-squares parabola, a bend moves a stretch
        # (one median call over 8 equal stretches; the few points past 8 x their size are left
        # out at both ends alike)
        k = len(t_px) // 8
        o = np.argsort(t_px)[(len(t_px) - 8 * k) // 2 :][: 8 * k]
        t_px = np.median(t_px[o].reshape(8, k), axis=1)
        d_px = np.median(d_px[o].reshape(8, k), axis=1)
        tc = t_px - t_px.mean()
        d_px = d_px - d_px.mean() - tc * (float(tc @ d_px) / float(tc @ tc))  # their own line removed
    t = t_px - t_px.mean()
    q = t * t
    q -= q.mean()
    c2 = float(d_px @ q) / max(float(q @ q), 1e-12)
    return abs(c2) * half * half


_STRIP_DEPTH_SHARE = 0.45  # how deep inside a quadrilateral ``_inner_step`` looks (share of its extent) ...
# ... from this many px inside its side (a step found at least the centroid window further in:
# 4 px until 2026-12-24, which left strips under 8 px unseen: a card's light margin 6-8 px wide
# between the target and a darker background was taken into the quadrilateral)
_STRIP_START_PX = 2.0


def _inner_step(gray_f: np.ndarray, uv_c: np.ndarray, p: RefineParams, level_in: float = np.nan, level_out: float = np.nan, n: int = 24) -> tuple[int, float, float]:
    """``(side, share, depth_px)``: the side of the quadrilateral ``uv_c`` (px, clockwise)
    with the most profiles, of ``n`` along it, that show a dark-to-bright step (outward) from
    6 px inside it (``_STRIP_START_PX`` + the centroid window) to 45 % of the quadrilateral's
    extent there (``_inner_reach``), on one straight line (within +/- 2 px of a line fitted to
    them): the inner edge of a light strip, when the side is the strip's far edge. A lit interior (a gradient) or marks inside the target (at scattered depths, on
    a few profiles) show none. Nor does a shadow across the target (an arm's, issue 24): its
    edge inside is a step of under a third of the edges' own (``level_out - level_in``) up to a
    level still within the darkest third (the lit part of a dark target is dark). A grey card
    round the target steps by half of the edges' step; a thin light gap, blurred, rises past
    the darkest third; a box's light margin does both."""
    c = np.asarray(uv_c, dtype=np.float64)
    s = np.linspace(0.1, 0.9, n)[:, None]
    R = p.centroid_halfwidth_px
    best = (0, 0.0, 0.0)
    inward = -outward_normals(c)
    for j in range(4):
        a, b = c[j], c[(j + 1) % 4]
        nin = inward[j]
        extent = float(np.max((c - a) @ nin))
        lo, hi = _STRIP_START_PX, _STRIP_DEPTH_SHARE * extent
        if hi <= lo + 2:
            continue
        mid = 0.5 * (lo + hi)
        pts = a + s * (b - a)
        e, _, valid, (lv_lo, lv_hi), _ = _edge_offsets(gray_f, pts + mid * nin, -np.tile(nin, (n, 1)), 0.5 * (hi - lo), R, p.min_contrast_gray, p.local_contrast_px, "rising", p.thin_gap_contrast)
        ok = valid & (np.abs(e) <= 0.5 * (hi - lo) - R)
        # a strip stays bright from its inner edge out to the side (a quarter, half and three
        # quarters of the way there, the level is nearer the bright one); a light mark (a dot,
        # a letter) is dark again beyond it
        depth = mid - e
        fr = np.array([0.25, 0.5, 0.75])
        way = (pts[:, None, :] + (fr[None, :, None] * depth[:, None, None]) * nin).astype(np.float32).reshape(1, -1, 2)
        lv_way = cv2.remap(gray_f, way[..., 0], way[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(n, 3)
        # (the side's own step is no strip: the centroid window stays clear of it)
        ok &= (depth > lo + R) & np.all(lv_way > 0.5 * (lv_lo + lv_hi)[:, None], axis=1)
        # ... and lies within 45 % of the quadrilateral's extent *at that profile*: where the
        # opposite side converges on this one (a steep view, a wedge) the profile runs out of
        # the quadrilateral, across its far side and onto whatever lies beyond it
        ok &= depth <= _STRIP_DEPTH_SHARE * _inner_reach(c, inward, j, pts)
        if np.isfinite(level_in) and np.isfinite(level_out):
            third = max(level_out - level_in, 0.0) / 3.0
            ok &= ~(((lv_hi - lv_lo) < third) & (lv_hi < level_in + third))  # a shadow's edge: a small step between two dark levels
        if ok.sum() < 3:
            continue
        # the strip's inner edge is a straight line, not parallel under perspective: depth
        # linear along the side, fitted to the points near the median depth (marks are
        # outliers), then again to those near that fit
        x, y = s[ok, 0], e[ok]
        fit = np.array([0.0, float(np.median(y))])
        for tol in (6.0, 2.0):
            near = np.abs(np.polyval(fit, x) - y) <= tol
            if near.sum() < 2:
                break
            fit = np.polyfit(x[near], y[near], 1)
        on = ok & (np.abs(np.polyval(fit, s[:, 0]) - e) <= 2.0)
        # its longest unbroken run: a strip's edge is one stretch; marks in a row (dots
        # parallel to the side) are several short ones
        runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))))[::2]
        share = float(runs.max() / n) if len(runs) else 0.0
        if share > best[1]:
            best = (j, share, mid - float(np.polyval(fit, 0.5)))
    return best




def _inner_reach(c: np.ndarray, inward: np.ndarray, j: int, pts: np.ndarray) -> np.ndarray:
    """How far (px) the convex quadrilateral ``c`` (corners, px) reaches from each point
    ``pts`` of its side ``j`` along that side's inward normal (``inward``: the unit inward
    normals of its sides, ``-quad.outward_normals(c)``): the distance to its boundary there."""
    reach = np.full(len(pts), np.inf)
    for k in range(4):
        toward = float(inward[k] @ inward[j])
        if k != j and toward < 0:  # the ray leaves through side k: inward[k] . (p + d inward[j] - c[k]) = 0
            reach = np.minimum(reach, ((pts - c[k]) @ inward[k]) / -toward)
    return reach


def _side_profiles(camera: Camera, a: np.ndarray, b: np.ndarray, n: np.ndarray, step: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pixels where the profiles cross side ``a``-``b`` (normalized plane) at the
    fractions ``s``, and the unit pixel directions of its outward normal ``n`` there."""
    if not kernels.JIT:
        pts = a + s[:, None] * (b - a)
        both = camera.project(np.concatenate([pts, pts + n * step]))  # one call for both
        uv, nv = both[: len(pts)], both[len(pts) :] - both[: len(pts)]
        return uv, nv / np.linalg.norm(nv, axis=1, keepdims=True)
    uv, nv = np.empty((len(s), 2)), np.empty((len(s), 2))
    kernels.side_profiles(float(a[0]), float(a[1]), float(b[0]), float(b[1]), float(n[0]), float(n[1]), step, s, *_intrinsics(camera), uv, nv)
    return uv, nv


def _edge_points(camera: Camera, uv, nv, e, valid, max_abs_e: float) -> tuple[np.ndarray, np.ndarray]:
    """``good``: the profiles that show the edge within ``max_abs_e`` px of the side; and
    their edge points, undistorted to the normalized plane."""
    if not kernels.JIT:
        good = valid & (np.abs(e) <= max_abs_e)
        return good, camera.normalize(uv[good] + e[good, None] * nv[good])
    good, xy = np.empty(len(uv), dtype=np.bool_), np.empty((len(uv), 2))
    _, max_iter, eps = _UNDISTORT_CRITERIA
    k = kernels.edge_points(uv, nv, e, valid, float(max_abs_e), *_intrinsics(camera), max_iter, eps, good, xy)
    return good, xy[:k]


def _intrinsics(camera: Camera) -> tuple[float, ...]:
    """``fx, fy, cx, cy, k1, k2, p1, p2, k3`` as floats, for the kernels."""
    d = camera.distortion
    return (camera.fx, camera.fy, camera.cx, camera.cy, d[0], d[1], d[2], d[3], d[4] if len(d) > 4 else 0.0)


def _project(camera: Camera, xy: np.ndarray) -> np.ndarray:
    """``camera.project`` of finite points; compiled (``kernels.distort``) when numba is there."""
    if not kernels.JIT:
        return camera.project(xy)
    xy = np.ascontiguousarray(xy, dtype=float).reshape(-1, 2)
    out = np.empty_like(xy)
    kernels.distort(xy, *_intrinsics(camera), out)
    return out


def intersections(normals: np.ndarray, offsets: np.ndarray) -> np.ndarray | None:
    """Corner j = line (j-1) x line j, i.e. the start of side j; None if two adjacent lines
    are parallel.

    >>> intersections(np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]), np.array([1.0, 2.0, 1.0, 2.0]))
    array([[-2., -1.],
           [ 2., -1.],
           [ 2.,  1.],
           [-2.,  1.]])
    """
    N, C = np.asarray(normals, dtype=float).tolist(), np.asarray(offsets, dtype=float).tolist()
    out = np.empty((4, 2))
    for j in range(4):  # Cramer's rule: scalar Python is ~10x faster than 2x2 LAPACK calls
        (a, b), (c, d) = N[j - 1], N[j]
        det = a * d - b * c
        if abs(det) < 1e-9:
            return None
        e, g = C[j - 1], C[j]
        out[j, 0], out[j, 1] = (e * d - b * g) / det, (a * g - e * c) / det
    return out


def _median(a: np.ndarray) -> float:
    """Median of a 1-D array via one partition (np.median's generality costs ~10 us a call,
    and the refinement takes thousands of medians per frame)."""
    n = a.size
    if n == 0:
        return float("nan")
    k = n // 2
    p = np.partition(a, k - 1 if n % 2 == 0 else k)
    return float(p[k]) if n % 2 else float(0.5 * (p[k - 1] + np.min(p[k:])))


def _profiles(gray_f, uv, nv, W):
    """The normal intensity profiles: rows of float32 grey levels sampled every ``dt`` = 0.5 px
    from ``-W`` to ``W`` px along ``nv`` around ``uv``; the positions ``tm`` of their
    derivative's samples (the mid points); and whether each lies wholly in the image."""
    dt = 0.5
    t = np.arange(-W, W + dt / 2, dt, dtype=np.float32)
    uv32, nv32 = uv.astype(np.float32), nv.astype(np.float32)
    X = uv32[:, None, 0] + t[None, :] * nv32[:, None, 0]
    Y = uv32[:, None, 1] + t[None, :] * nv32[:, None, 1]
    h, w = gray_f.shape
    # a profile is a straight segment: its extremes are its ends
    x0, x1, y0, y1 = X[:, 0], X[:, -1], Y[:, 0], Y[:, -1]
    inside = (np.minimum(x0, x1) >= 0) & (np.minimum(y0, y1) >= 0) & (np.maximum(x0, x1) <= w - 1) & (np.maximum(y0, y1) <= h - 1)
    # float32 throughout: grey levels need no more, and it halves the memory traffic
    prof = cv2.remap(gray_f, X, Y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    tm = (0.5 * (t[1:] + t[:-1])).astype(np.float32)
    return prof, tm, dt, inside


def _edge_offsets(gray_f, uv, nv, W, R, min_contrast, local_px=None, model="rising", thin_gap=False):
    """Sub-pixel edge position along each normal profile (px from ``uv``, positive outward),
    the profile's contrast (``RefineParams.local_contrast_px``, ``thin_gap_contrast``), whether it shows the edge, the
    mean grey levels inside / outside, and the sign of the step taken (+1 rising outward, -1
    falling; ``RefineParams.edge_model``): the profiles sampled by ``cv2.remap``, analysed by
    ``kernels.profile_edges`` when numba is there, else by :func:`_analyse_profiles`."""
    if not kernels.JIT:
        return _edge_offsets_reference(gray_f, uv, nv, W, R, min_contrast, local_px, model, thin_gap)
    t, tm = _profile_grid(float(W))
    n, m = len(uv), len(t)
    X, Y = np.empty((n, m), np.float32), np.empty((n, m), np.float32)
    inside = np.empty(n, dtype=np.bool_)
    h, w = gray_f.shape
    kernels.profile_maps(uv.astype(np.float32), nv.astype(np.float32), t, X, Y, inside, w, h)
    prof = cv2.remap(gray_f, X, Y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return _steps(_rising_steps, prof, tm, inside, R, min_contrast, local_px, model, thin_gap)


def _steps(analyse, prof, tm, inside, R, min_contrast, local_px, model, thin_gap=False):
    """The edge of each profile by ``model`` (``RefineParams.edge_model``), with ``analyse``
    (:func:`_rising_steps` or its reference :func:`_analyse_profiles`) finding the strongest
    dark-to-bright step: ``e, con, valid, (lo, hi), sign``."""
    e, con, valid, (lo, hi) = analyse(prof, tm, inside, R, min_contrast, local_px, thin_gap)
    sgn = np.ones(len(prof), np.float32)
    if model == "either":
        # where no dark-to-bright step shows, the strongest bright-to-dark one is the edge
        # (the outside is darker there); a rising step is preferred, so a thin light margin's
        # far side (falling, further out) is never taken where the target's own step shows
        rest = np.flatnonzero(~valid & inside)  # only these need the second look
        if len(rest):
            e2, con2, valid2, (lo2, hi2) = analyse(np.ascontiguousarray(-prof[rest]), tm, inside[rest], R, min_contrast, local_px, thin_gap)
            use = rest[valid2]
            e[use], con[use], valid[use] = e2[valid2], con2[valid2], True
            lo[use], hi[use] = -lo2[valid2], -hi2[valid2]
            sgn[use] = -1.0
    return e, con, valid, (lo, hi), sgn


def _rising_steps(prof, tm, inside, R, min_contrast, local_px, thin_gap=False):
    """The strongest dark-to-bright step of each profile (``kernels.profile_edges``, or its
    reference :func:`_analyse_profiles`)."""
    if not kernels.JIT:
        return _reference_steps(prof, tm, inside, R, min_contrast, local_px, thin_gap)
    n = len(prof)
    e, con, lo, hi = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    valid = np.empty(n, dtype=np.bool_)
    kernels.profile_edges(prof, inside, tm, _DT, float(R), float(min_contrast), -1.0 if local_px is None else float(local_px), bool(thin_gap), e, con, valid, lo, hi)
    return e, con, valid, (lo, hi)


_DT = 0.5  # sample spacing along a profile (px)


@functools.lru_cache(maxsize=16)
def _profile_grid(W: float) -> tuple[np.ndarray, np.ndarray]:
    """A profile's sample positions ``t`` (``-W..W`` every 0.5 px) and the mid points ``tm``,
    float32 (read-only: cached)."""
    t = np.arange(-W, W + _DT / 2, _DT, dtype=np.float32)
    tm = (0.5 * (t[1:] + t[:-1])).astype(np.float32)
    t.flags.writeable = tm.flags.writeable = False
    return t, tm


def _edge_offsets_reference(gray_f, uv, nv, W, R, min_contrast, local_px=None, model="rising", thin_gap=False):
    """:func:`_edge_offsets` in NumPy and OpenCV only (the reference of the kernels)."""
    if gray_f.dtype != np.float32:
        gray_f = gray_f.astype(np.float32)
    prof, tm, _, inside = _profiles(gray_f, uv, nv, W)
    return _steps(_reference_steps, prof, tm, inside, R, min_contrast, local_px, model, thin_gap)


def _reference_steps(prof, tm, inside, R, min_contrast, local_px, thin_gap=False):
    return _analyse_profiles(prof, tm, _DT, inside, R, min_contrast, local_px, thin_gap)


def _analyse_profiles(prof, tm, dt, inside, R, min_contrast, local_px, thin_gap=False):
    """The strongest dark-to-bright step of each profile (at least ``R`` from its ends): its sub-pixel position (centroid of
    the derivative within +/- ``R`` of its peak), contrast (with ``thin_gap``, at least its rise
    where a thin light gap follows it: ``RefineParams.thin_gap_contrast``), whether it is an
    edge (and the profile wholly in the image), and the mean levels before / after it."""
    d = np.diff(prof, axis=1) / np.float32(dt)  # derivative at the mid points
    # the peak where its window fits in the profile (``kernels.profile_edges``)
    R32 = np.float32(R)
    fits = (tm >= tm[0] + R32) & (tm <= tm[-1] - R32)
    k = np.argmax(np.where(fits[None, :], d, -np.inf), axis=1)
    e = tm[k]
    dmax = d[np.arange(len(d)), k]
    base = np.maximum(d - 0.1 * dmax[:, None], 0.0)
    for _ in range(4):
        wgt = base * (np.abs(tm[None, :] - e[:, None]) <= R)
        s = wgt.sum(axis=1)
        e = np.where(s > 0, (wgt @ tm) / np.where(s > 0, s, 1), e)
    e = e.astype(float)
    lo_side = tm[None, :] < e[:, None] - R
    hi_side = tm[None, :] > e[:, None] + R
    pm = 0.5 * (prof[:, 1:] + prof[:, :-1])
    n_lo, n_hi = lo_side.sum(axis=1), hi_side.sum(axis=1)
    mean_lo = np.where(n_lo > 0, (pm * lo_side).sum(axis=1) / np.maximum(n_lo, 1), np.nan)
    mean_hi = np.where(n_hi > 0, (pm * hi_side).sum(axis=1) / np.maximum(n_hi, 1), np.nan)
    con = mean_hi - mean_lo
    if local_px is not None:
        rel = tm[None, :] - e[:, None]
        near_out = (rel >= 0.5) & (rel <= local_px)
        near_in = (rel <= -0.5) & (rel >= -local_px)
        n_in = near_in.sum(axis=1)
        hi_lvl = np.where(near_out.any(axis=1), np.max(np.where(near_out, pm, -np.inf), axis=1), np.nan)
        lo_lvl = np.where(n_in > 0, (pm * near_in).sum(axis=1) / np.maximum(n_in, 1), np.nan)
        con = hi_lvl - lo_lvl
        if thin_gap:
            con = _gap_contrast(prof, d, k, dmax, int(local_px / dt), con)
    valid = inside & (n_lo > 0) & (n_hi > 0) & (con >= min_contrast) & (dmax > 0)
    return e, np.nan_to_num(con), valid, (np.nan_to_num(mean_lo), np.nan_to_num(mean_hi))


def _gap_contrast(prof, d, k, dmax, n_local: int, con):
    """``con``, or where a falling step (below -10 % of the peak ``dmax``) follows the lobe of
    each profile's peak ``k`` (the run of ``d`` above 10 % of it) within ``n_local`` samples,
    at least the rise over that lobe (``RefineParams.thin_gap_contrast``; NaN ``con`` too)."""
    n, md = d.shape
    thr = (np.float32(0.1) * dmax)[:, None]
    idx = np.arange(md)[None, :]
    below = ~(d > thr)
    kk = k[:, None]
    l0 = np.max(np.where(below & (idx < kk), idx, -1), axis=1) + 1
    l1 = np.min(np.where(below & (idx > kk), idx, md), axis=1)
    gap = np.any((d < -thr) & (idx >= l1[:, None]) & (idx < (l1 + n_local + 1)[:, None]), axis=1)
    rows = np.arange(n)
    rise = prof[rows, l1].astype(np.float64) - prof[rows, l0].astype(np.float64)
    return np.where(gap & ~(con >= rise), rise, con)


def _robust_line(pts: np.ndarray, n0: np.ndarray, c0: float, f: float, first: bool, gate_px: float):
    """Tukey-weighted total least squares line ``n . p = c`` (n oriented like ``n0``).

    First pass (the line is a candidate's, a few px off): the start is the best of a fixed
    set of two-point hypotheses (most points within 1 px; RANSAC with a seeded generator).
    Later passes start from the current line; either way the fit starts from the points
    within ``gate_px`` of the start (``RefineParams.ransac_gate_px``, ``gate_px``).
    Then Tukey iterations with the scale from the median absolute residual."""
    if not kernels.JIT:
        return _robust_line_reference(pts, n0, c0, f, first, gate_px)
    m = len(pts)
    hi, hj = _hypotheses(m) if (first and m >= 8) else _NO_HYPOTHESES
    n, r, inl = np.empty(2), np.empty(m), np.empty(m, dtype=np.bool_)
    c = kernels.robust_line(np.ascontiguousarray(pts, dtype=float), float(n0[0]), float(n0[1]), float(c0), float(f), hi, hj, float(gate_px), n, r, inl)
    if np.isnan(c):
        return None
    return n, float(c), inl, r


_NO_HYPOTHESES = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))


@functools.lru_cache(maxsize=1024)
def _hypotheses(m: int) -> tuple[np.ndarray, np.ndarray]:
    """The RANSAC pairs of :func:`_robust_line` for ``m`` points: 64 from the first and last
    thirds, from a generator seeded with 0 (so, cached by ``m``); below 16 points (a short
    side), every pair of the first and last halves."""
    if m < 16:
        i, j = np.meshgrid(np.arange(m // 2), np.arange(m - m // 2, m), indexing="ij")
        return i.ravel().astype(np.int64), j.ravel().astype(np.int64)
    g = np.random.default_rng(0)
    i = g.integers(0, m // 3, 64)
    j = g.integers(m - m // 3, m, 64)
    return i, j


def _robust_line_reference(pts: np.ndarray, n0: np.ndarray, c0: float, f: float, first: bool, gate_px: float):
    """:func:`_robust_line` in NumPy (the reference of ``kernels.robust_line``)."""
    n, c = n0, c0
    if first and len(pts) >= 8:
        i, j = _hypotheses(len(pts))
        d = pts[j] - pts[i]
        nn = np.column_stack([d[:, 1], -d[:, 0]])
        nn /= np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-15)
        cc = np.sum(nn * pts[i], axis=1)
        score = (np.abs(pts @ nn.T - cc) * f < 1.0).sum(axis=0)
        k = int(np.argmax(score))
        n, c = nn[k] if nn[k] @ n0 >= 0 else -nn[k], cc[k] if nn[k] @ n0 >= 0 else -cc[k]
    r = (pts @ n - c) * f
    w = (np.abs(r) < gate_px).astype(float)
    if w.sum() < 8:
        return None
    x, y = pts[:, 0], pts[:, 1]
    scale = 0.05
    for _ in range(5):
        sw = w.sum()
        mx, my = (w @ x) / sw, (w @ y) / sw
        dx, dy = x - mx, y - my
        sxx, syy, sxy = w @ (dx * dx), w @ (dy * dy), w @ (dx * dy)
        # normal = eigenvector of the smallest eigenvalue of [[sxx, sxy], [sxy, syy]]
        phi = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # direction of the largest spread
        n = np.array([-np.sin(phi), np.cos(phi)])
        if n @ n0 < 0:
            n = -n
        c = float(n[0] * mx + n[1] * my)
        r = (pts @ n - c) * f
        scale = _robust_scale(r[w > 0])
        w = _tukey(r, scale)
        if w.sum() < 8:
            return None
    return n, c, _inliers(r, scale), r


# the robust line fits' constants (mirrored in ``kernels.robust_line``)
_MAD_SIGMA = 1.4826  # a normal distribution's sigma per median absolute deviation
_MIN_SCALE_PX = 0.05  # the least residual scale (px): exact points would give zero
_TUKEY_C = 4.685  # Tukey's cut, in scales (95 % efficiency)


def _robust_scale(r: np.ndarray) -> float:
    """The residuals' robust scale (px): the median absolute value as a sigma, at least
    ``_MIN_SCALE_PX``."""
    return max(_MAD_SIGMA * _median(np.abs(r)), _MIN_SCALE_PX)


def _tukey(r: np.ndarray, scale: float) -> np.ndarray:
    """Tukey's biweight of residuals ``r`` at ``scale``: (1 - u^2)^2 for |u| < 1, u = r / (c scale)."""
    u = r / (_TUKEY_C * scale)
    return np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0)


def _inliers(r: np.ndarray, scale: float) -> np.ndarray:
    """The residuals within three scales (at least 0.3 px) of the line."""
    return np.abs(r) < max(3 * scale, 0.3)
