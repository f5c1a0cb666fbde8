"""The paper's visual sensing on an image array: find the dark rectangle, measure its 4 edge
lines to sub-pixel accuracy, and return the features (points, lines, area) on the normalized
plane (docs/vision.md).

Pipeline:

1. **edges**: Gaussian pre-blur, Canny (thresholds from the estimated sensor noise), and the
   probabilistic Hough transform (``cv2.HoughLinesP``);
2. **candidates**: (a) Hough segments are undistorted (``camera.normalize`` of their end
   points, so that the curved edges of a distorted image become straight), merged into lines
   by orientation and position, and every 4 lines that pair into a convex quadrilateral are
   scored by how much of each side the segments cover; (b) the dark regions of the image at a
   few grey thresholds whose convex hull is a quadrilateral. Both give *approximate* corners
   only;
3. **verification and refinement**: along every side, intensity profiles are sampled on the
   side's normals (in the distorted image) and the edge is located on each profile as the
   centroid of the intensity derivative (dark inside, bright outside; unbiased for any
   symmetric blur); the sub-pixel edge points are undistorted with ``camera.normalize`` and
   a straight line is fitted on the normalized plane (total least squares, Tukey weights).
   The corners are the intersections of adjacent lines. Edge support (the share of a side's
   profiles that show the edge), contrast and the fit residual decide whether a candidate is
   the target; among the accepted ones the largest wins (or, with ``previous``, the nearest);
4. **identity**: corners clockwise in the image, ``A`` = the corner towards the top-left,
   line ``j`` through corners ``j`` and ``j + 1`` (``FeatureSet.from_corners``); with
   ``previous`` the cyclic order that best matches the previous corners.

The final lines come from the edge refinement (step 3), never from a contour. When the target
is not found, is partly out of view, or the result is inconsistent, ``found`` is False and
``reason`` says why (it starts with a code: ``not_found``, ``partly_out_of_view``, ``lost``,
``inconsistent``).
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..features import RECTANGLE_AREAS, FeatureSet
from .camera import Camera

__all__ = ["ExtractParams", "Extraction", "extract", "track", "to_json_dict", "draw_overlay"]

_LABELS = "ABCD"


@dataclass(frozen=True)
class ExtractParams:
    """Tuning of :func:`extract` (pixels refer to the input image)."""

    # edge detection
    pre_blur_px: float = 1.0  # Gaussian sigma before Canny and thresholding
    canny_low: float | None = None  # None: automatic (from the estimated noise)
    canny_high: float | None = None
    canny_min_high: float = 40.0  # floor of the automatic high threshold (Sobel units)
    # Hough (cv2.HoughLinesP)
    hough_threshold: int = 40
    hough_min_length_px: float = 40.0
    hough_max_gap_px: float = 6.0
    max_line_groups: int = 16
    group_angle_deg: float = 2.0
    group_dist_px: float = 3.0
    # candidates
    min_area_frac: float = 0.003  # of the image area
    max_area_frac: float = 0.9
    min_side_px: float = 25.0
    min_corner_angle_deg: float = 25.0
    max_candidates: int = 8
    # refinement
    profile_halfwidth_px: float = 8.0
    centroid_halfwidth_px: float = 4.0
    corner_margin_px: float = 12.0
    corner_margin_frac: float = 0.05
    sample_step_px: float = 1.0
    refine_iterations: int = 2
    # acceptance
    min_support: float = 0.6
    min_contrast_gray: float = 20.0
    max_rms_px: float = 1.0
    border_margin_px: float = 5.0
    max_jump_frac: float = 0.25  # with ``previous``: max mean corner shift / previous diagonal
    # Without ``previous``: a dark region cut by the image border, larger than the best
    # candidate and at most this fraction of the candidate's contrast brighter than its
    # inside, is probably the target partly out of view: found=False rather than a wrong
    # identity (None: no such check)
    partial_dark_frac: float | None = 0.25
    # Optional shape prior: the target's width / height (e.g. features.target's TARGET_WIDTH_M / TARGET_HEIGHT_M). A candidate whose
    # mean opposite-side length ratio on the normalized plane differs by more than
    # ``aspect_tolerance`` (relative) is rejected -- e.g. a dark square sticker when the target
    # itself is out of view. None: any dark quadrilateral.
    aspect_ratio: float | None = None
    aspect_tolerance: float = 0.2

    def __post_init__(self) -> None:
        if self.centroid_halfwidth_px <= 0 or self.profile_halfwidth_px < self.centroid_halfwidth_px + 1:
            raise ValueError("ExtractParams: need 0 < centroid_halfwidth_px <= profile_halfwidth_px - 1")
        if not (0 < self.min_support <= 1):
            raise ValueError("ExtractParams.min_support must lie in (0, 1]")
        if self.sample_step_px <= 0 or self.refine_iterations < 1:
            raise ValueError("ExtractParams: sample_step_px must be > 0 and refine_iterations >= 1")


@dataclass
class Extraction:
    """The result of :func:`extract`. When ``found`` is False every feature field is None and
    ``reason`` says why; ``diagnostics`` holds intermediate numbers either way."""

    found: bool
    reason: str | None
    features: FeatureSet | None
    corners_px: np.ndarray | None  # (4, 2) distorted pixels, A B C D
    lines: np.ndarray | None  # (4, 2) (rho, theta) on the normalized plane, lines AB BC CD DA
    area: float | None  # FeatureSet.area_values()[0]
    diagnostics: dict = field(default_factory=dict)


@dataclass
class _Candidate:
    corners_px: np.ndarray  # (4, 2), clockwise in the image
    source: str
    score: float = 0.0


@dataclass
class _Refined:
    ok: bool
    why: str
    corners_xy: np.ndarray | None = None
    normals: np.ndarray | None = None  # (4, 2) outward unit normals (normalized plane)
    offsets: np.ndarray | None = None  # (4,)  n . p = c
    support: np.ndarray | None = None
    contrast: np.ndarray | None = None
    rms_px: np.ndarray | None = None
    n_points: np.ndarray | None = None
    inside_gray: float = np.nan  # median grey level just inside / outside the edges
    outside_gray: float = np.nan


@dataclass
class _Partial:
    """A dark region touching the image border (a quadrilateral cut off by the border?)."""

    area_px: float
    mean_gray: float


# ---------------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------------


def extract(
    image: np.ndarray, camera: Camera, previous: FeatureSet | None = None, params: ExtractParams | None = None
) -> Extraction:
    """Find the dark rectangle in ``image`` (uint8, grey ``(H, W)`` or BGR/BGRA ``(H, W, 3|4)``,
    the size of ``camera``) and measure its features. See the module docstring."""
    t_start = time.perf_counter()
    p = params or ExtractParams()
    gray = _to_gray(image)
    if gray.shape != (camera.height, camera.width):
        raise ValueError(f"extract: image is {gray.shape[1]}x{gray.shape[0]} px, the camera {camera.width}x{camera.height}")
    if previous is not None and (previous.n_points != 4):
        raise ValueError("extract: previous must be a 4-corner FeatureSet")
    h, w = gray.shape
    diag: dict = {}

    # 1. edges and segments
    blurred = cv2.GaussianBlur(gray, (0, 0), p.pre_blur_px) if p.pre_blur_px > 0 else gray
    noise = _noise_sigma(gray)
    high = p.canny_high if p.canny_high is not None else max(p.canny_min_high, 8.0 * noise)
    low = p.canny_low if p.canny_low is not None else 0.5 * high
    edges = cv2.Canny(blurred, low, high, L2gradient=True)
    segs = cv2.HoughLinesP(edges, 1, np.pi / 360, p.hough_threshold, None, p.hough_min_length_px, p.hough_max_gap_px)
    segs = np.zeros((0, 4)) if segs is None else np.asarray(segs, dtype=float).reshape(-1, 4)
    diag.update(noise_gray=round(noise, 3), canny=(float(low), float(high)), n_segments=len(segs))

    # 2. candidates
    min_area = p.min_area_frac * w * h
    groups = _group_segments(segs, camera, p)
    hough = _hough_candidates(groups, camera, p, min_area)
    contour, partial = _contour_candidates(blurred, p, min_area)
    cands = _dedupe(hough + contour)
    diag.update(n_line_groups=len(groups), n_candidates=len(cands), n_partial_regions=len(partial))

    # 3. verification (coarse) of every candidate, then full refinement of the best
    gray_f = gray.astype(np.float32)
    cut_quads = 0
    coarse_p = dataclasses.replace(p, sample_step_px=max(4.0, p.sample_step_px), refine_iterations=2)
    verified: list[tuple[_Candidate, _Refined]] = []
    rejected: list[str] = []
    for c in cands[: p.max_candidates * 2]:
        if not np.all(camera.in_image(c.corners_px, p.border_margin_px)):
            rejected.append("corner near or beyond the border")
            cut_quads += 1
            continue
        r = _refine(gray_f, camera, c.corners_px, coarse_p)
        if r.ok and p.aspect_ratio is not None:
            a = _aspect(r.corners_xy)
            want = max(p.aspect_ratio, 1 / p.aspect_ratio)
            if abs(a / want - 1) > p.aspect_tolerance:
                r.ok, r.why = False, f"aspect ratio {a:.2f}, expected {want:.2f}"
        if r.ok:
            verified.append((c, r))
        else:
            rejected.append(r.why)
    diag["n_verified"] = len(verified)

    order = _rank(verified, camera, previous, p)
    if previous is not None and verified and not order:
        if partial or cut_quads:
            return _fail("partly_out_of_view: no candidate near the previous features, a dark region touches the border", diag, t_start)
        return _fail("lost: no candidate near the previous features (max_jump_frac)", diag, t_start)
    last_why = None
    for k in order:
        cand, _ = verified[k]
        r = _refine(gray_f, camera, cand.corners_px, p)
        if not r.ok:
            last_why = r.why
            continue
        corners_px = camera.project(r.corners_xy)
        inside = camera.in_image(corners_px, p.border_margin_px)
        if not np.all(inside):
            bad = ", ".join(f"({u:.1f}, {v:.1f})" for u, v in corners_px[~inside])
            return _fail(
                f"partly_out_of_view: corner(s) at {bad} px outside the image or within "
                f"{p.border_margin_px:g} px of its border",
                diag,
                t_start,
            )
        area = _poly_area(corners_px)
        bigger = []
        if previous is None and p.partial_dark_frac is not None:
            level = r.inside_gray + p.partial_dark_frac * (r.outside_gray - r.inside_gray)
            bigger = [q for q in partial if q.area_px > area and q.mean_gray <= level]
        if bigger:
            return _fail(
                f"partly_out_of_view: a dark region larger than the best quadrilateral ({bigger[0].area_px:.0f} > "
                f"{area:.0f} px^2, grey {bigger[0].mean_gray:.0f} <= {level:.0f}) touches the image border",
                diag,
                t_start,
            )
        return _success(r, cand, camera, previous, diag, t_start)

    if last_why is not None:
        return _fail(f"inconsistent: the refined edges failed ({last_why})", diag, t_start)
    if partial or cut_quads:
        return _fail("partly_out_of_view: the dark quadrilateral touches the image border", diag, t_start)
    if cands:
        why = "; ".join(sorted(set(rejected)))[:300]
        return _fail(f"not_found: {len(cands)} candidate quadrilateral(s), none with 4 supported edges ({why})", diag, t_start)
    return _fail("not_found: no dark quadrilateral in the image", diag, t_start)


def track(
    image: np.ndarray,
    camera: Camera,
    guess_px: np.ndarray,
    previous: FeatureSet | None = None,
    params: ExtractParams | None = None,
    search_px: float = 16.0,
) -> Extraction:
    """Local search: refine the 4 edges starting from approximate corners ``guess_px`` (A-D,
    distorted pixels), e.g. the previous frame's corners moved by the executed motion.

    No Canny, no Hough: the edge profiles of the refinement are first searched within
    ``+/- search_px`` of the guessed sides, then refined as in :func:`extract` (same sub-pixel
    edges, same acceptance tests: support, contrast, residual, convexity, border). This is
    the closed loop's fast path; a failure (``found=False``, reason ``lost: ...``) means the
    caller should fall back to :func:`extract`.
    """
    t_start = time.perf_counter()
    p = params or ExtractParams()
    gray = _to_gray(image)
    if gray.shape != (camera.height, camera.width):
        raise ValueError(f"track: image is {gray.shape[1]}x{gray.shape[0]} px, the camera {camera.width}x{camera.height}")
    guess = np.asarray(guess_px, dtype=float).reshape(4, 2)
    diag: dict = {"mode": "track"}
    if not np.all(np.isfinite(guess)):
        return _fail("lost: non-finite guess", diag, t_start)
    if not np.all(camera.in_image(guess, p.border_margin_px)):
        return _fail("lost: the guessed corners are not all in the image", diag, t_start)
    gray_f = gray.astype(np.float32)
    # a wide first pass locates the edges near the guess; the standard pass then refines them
    # coarse (a profile every 4 px) and lenient: it only has to land on the edges
    wide = dataclasses.replace(
        p, profile_halfwidth_px=search_px + p.centroid_halfwidth_px + 1, sample_step_px=max(4.0, p.sample_step_px), refine_iterations=2, min_support=0.5 * p.min_support
    )
    r = _refine(gray_f, camera, _clockwise(guess), wide)
    if not r.ok:
        return _fail(f"lost: local search failed ({r.why})", diag, t_start)
    # one full-density pass from lines already within a fraction of a pixel (extract needs two:
    # its candidates are a few px off), with every acceptance test of extract
    r = _refine(gray_f, camera, camera.project(r.corners_xy), dataclasses.replace(p, refine_iterations=1, sample_step_px=max(1.5, p.sample_step_px)), ransac=False)
    if not r.ok:
        return _fail(f"lost: local refinement failed ({r.why})", diag, t_start)
    corners_px = camera.project(r.corners_xy)
    if not np.all(camera.in_image(corners_px, p.border_margin_px)):
        return _fail("partly_out_of_view: a tracked corner is outside the image or at its border", diag, t_start)
    return _success(r, _Candidate(corners_px, "track"), camera, previous, diag, t_start)


def to_json_dict(extraction: Extraction) -> dict:
    """``{"found", "reason", "corners_px", "lines", "area"}`` with plain Python types."""
    e = extraction
    ok = bool(e.found)
    return {
        "found": ok,
        "reason": None if e.reason is None else str(e.reason),
        "corners_px": [[float(u), float(v)] for u, v in e.corners_px] if ok else None,
        "lines": [{"rho": float(r), "theta": float(t)} for r, t in e.lines] if ok else None,
        "area": float(e.area) if ok else None,
    }


def draw_overlay(image: np.ndarray, extraction: Extraction, camera: Camera | None = None) -> np.ndarray:
    """A BGR copy of ``image`` with the found edges (green), corners (red) labelled A-D, or
    the failure reason. Without ``camera`` the edges are drawn straight between the corners;
    with it they follow the lens distortion."""
    img = _to_gray(image) if image.ndim == 2 or image.shape[2] == 1 else np.ascontiguousarray(image[..., :3])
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


# ---------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------


def _fail(reason: str, diag: dict, t_start: float) -> Extraction:
    diag["time_ms"] = round((time.perf_counter() - t_start) * 1e3, 2)
    return Extraction(False, reason, None, None, None, None, diag)


def _success(r: _Refined, cand: _Candidate, camera: Camera, previous, diag: dict, t_start: float) -> Extraction:
    xy = r.corners_xy
    shift = _identity_shift(camera.project(xy), xy, previous)
    xy = np.roll(xy, -shift, axis=0)
    fs = FeatureSet.from_corners(xy, areas=RECTANGLE_AREAS)
    roll = lambda a: np.roll(a, -shift, axis=0).round(4).tolist()  # noqa: E731
    diag.update(
        source=cand.source,
        support=roll(r.support),
        contrast_gray=roll(r.contrast),
        rms_px=roll(r.rms_px),
        n_edge_points=np.roll(r.n_points, -shift).tolist(),
    )
    diag["time_ms"] = round((time.perf_counter() - t_start) * 1e3, 2)
    return Extraction(True, None, fs, camera.project(xy), fs.lines.copy(), float(fs.area_values()[0]), diag)


def _identity_shift(corners_px: np.ndarray, xy: np.ndarray, previous: FeatureSet | None) -> int:
    """Cyclic shift that makes corner 0 the point A (corners are clockwise in the image)."""
    if previous is not None:
        d = [np.sum((np.roll(xy, -k, axis=0) - previous.points) ** 2) for k in range(4)]
        return int(np.argmin(d))
    v = corners_px - corners_px.mean(axis=0)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    return int(np.argmax(v @ np.array([-1.0, -1.0]) / np.sqrt(2)))


def _rank(verified, camera: Camera, previous, p: ExtractParams) -> list[int]:
    """Indices of verified candidates, best first: nearest to ``previous`` or largest."""
    if not verified:
        return []
    if previous is None:
        areas = [_poly_area(camera.project(r.corners_xy)) for _, r in verified]
        return list(np.argsort(areas)[::-1])
    prev = previous.points
    diag = max(np.linalg.norm(prev[0] - prev[2]), np.linalg.norm(prev[1] - prev[3]))
    dist = []
    for _, r in verified:
        dist.append(min(np.mean(np.linalg.norm(np.roll(r.corners_xy, -k, axis=0) - prev, axis=1)) for k in range(4)))
    dist = np.asarray(dist)
    return [int(i) for i in np.argsort(dist) if dist[i] <= p.max_jump_frac * diag]


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def _to_gray(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"extract: expected a uint8 image, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim == 2:
        return np.ascontiguousarray(a)
    if a.ndim == 3 and a.shape[2] == 3:
        return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_BGR2GRAY)
    if a.ndim == 3 and a.shape[2] == 4:
        return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_BGRA2GRAY)
    raise ValueError(f"extract: expected a grey (H, W) or BGR (H, W, 3) image, got shape {a.shape}")


def _noise_sigma(gray: np.ndarray) -> float:
    """Robust sensor-noise estimate (grey levels) from horizontal pixel differences."""
    d = np.abs(np.diff(gray[::4].astype(np.int16), axis=1))
    return float(1.4826 * np.median(d) / np.sqrt(2.0))


def _aspect(c: np.ndarray) -> float:
    """Mean ratio of the longer to the shorter pair of opposite sides (>= 1)."""
    L = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
    a, b = L[0] + L[2], L[1] + L[3]
    return float(max(a, b) / max(min(a, b), 1e-12))


def _poly_area(c: np.ndarray) -> float:
    """Signed area (positive = clockwise in the image, y down)."""
    x, y = c[:, 0], c[:, 1]
    return float(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _is_convex_cw(c: np.ndarray, min_angle_deg: float) -> bool:
    e = np.roll(c, -1, axis=0) - c
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    if not np.all(cross > 0):
        return False
    n = np.linalg.norm(e, axis=1)
    if np.any(n <= 0):
        return False
    # interior angle at vertex i+1 between -e_i and e_{i+1}
    cosang = np.sum(-e * np.roll(e, -1, axis=0), axis=1) / (n * np.roll(n, -1))
    ang = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    return bool(np.all(ang >= min_angle_deg) and np.all(ang <= 180 - min_angle_deg))


def _clockwise(c: np.ndarray) -> np.ndarray:
    return c if _poly_area(c) > 0 else c[::-1].copy()


def _dedupe(cands: list[_Candidate], tol_px: float = 4.0) -> list[_Candidate]:
    out: list[_Candidate] = []
    for c in cands:
        dup = False
        for o in out:
            d = min(np.max(np.linalg.norm(np.roll(c.corners_px, -k, axis=0) - o.corners_px, axis=1)) for k in range(4))
            if d < tol_px:
                dup = True
                break
        if not dup:
            out.append(c)
    return out


# ---------------------------------------------------------------------------------------------
# candidates from Hough segments
# ---------------------------------------------------------------------------------------------


@dataclass
class _Group:
    n: np.ndarray  # unit normal (normalized plane)
    c: float  # n . p = c
    pts: list  # end points (normalized), pairs
    wts: list  # segment lengths (px)
    length: float = 0.0

    def refit(self) -> None:
        P = np.asarray(self.pts).reshape(-1, 2)
        wt = np.repeat(np.asarray(self.wts), 2)
        m = (P * wt[:, None]).sum(axis=0) / wt.sum()
        Q = (P - m) * np.sqrt(wt)[:, None]
        _, _, vt = np.linalg.svd(Q, full_matrices=False)
        n = vt[-1]
        if n @ self.n < 0:
            n = -n
        self.n, self.c = n, float(n @ m)


def _group_segments(segs: np.ndarray, camera: Camera, p: ExtractParams) -> list[_Group]:
    """Merge Hough segments (px) into straight lines on the normalized plane."""
    if len(segs) == 0:
        return []
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    ends = camera.normalize(segs.reshape(-1, 2)).reshape(-1, 2, 2)
    f = 0.5 * (camera.fx + camera.fy)
    tol = p.group_dist_px / f
    cos_tol = np.cos(np.radians(p.group_angle_deg))
    groups: list[_Group] = []
    for i in np.argsort(-lengths):
        a, b = ends[i]
        d = b - a
        nd = np.linalg.norm(d)
        if nd == 0:
            continue
        d = d / nd
        for g in groups:
            if abs(d @ np.array([-g.n[1], g.n[0]])) >= cos_tol and abs(a @ g.n - g.c) < tol and abs(b @ g.n - g.c) < tol:
                g.pts.append((a, b))
                g.wts.append(lengths[i])
                g.length += lengths[i]
                g.refit()
                break
        else:
            n = np.array([d[1], -d[0]])
            groups.append(_Group(n, float(n @ a), [(a, b)], [lengths[i]], float(lengths[i])))
    groups.sort(key=lambda g: -g.length)
    return groups[: p.max_line_groups]


def _hough_candidates(groups: list[_Group], camera: Camera, p: ExtractParams, min_area: float) -> list[_Candidate]:
    """Quadrilaterals from 4 line groups (2 pairs of 'opposite' lines), scored by segment coverage."""
    K = len(groups)
    if K < 4:
        return []
    N = np.array([g.n for g in groups])
    C = np.array([g.c for g in groups])
    D = np.column_stack([-N[:, 1], N[:, 0]])  # line directions
    # pairwise intersections X[g, h] and the parameter of X along g
    det = N[:, None, 0] * N[None, :, 1] - N[:, None, 1] * N[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        X = np.stack(
            [(C[:, None] * N[None, :, 1] - C[None, :] * N[:, None, 1]) / det, (N[:, None, 0] * C[None, :] - N[None, :, 0] * C[:, None]) / det],
            axis=-1,
        )
    T = np.einsum("ghk,gk->gh", X, D)  # position of X[g, h] along g
    # coverage: cumulative covered length of each group's segments along its line
    cov_at = np.zeros((K, K))
    for g, grp in enumerate(groups):
        iv = np.array([sorted((a @ D[g], b @ D[g])) for a, b in grp.pts])
        iv = iv[np.argsort(iv[:, 0])]
        merged = []
        for lo, hi in iv:
            if merged and lo <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], hi)
            else:
                merged.append([lo, hi])
        m = np.array(merged)
        bp = m.reshape(-1)  # breakpoints lo0 hi0 lo1 hi1 ...
        cum = np.concatenate([[0.0], np.cumsum(m[:, 1] - m[:, 0])])
        vals = np.empty(len(bp))
        vals[0::2] = cum[:-1]
        vals[1::2] = cum[1:]
        t = T[g]
        ok = np.isfinite(t)
        cov_at[g, ok] = np.interp(t[ok], bp, vals)
    ang = np.degrees(np.arccos(np.clip(np.abs(N @ N.T), 0, 1)))  # angle between lines, 0-90

    combos = np.array(list(itertools.combinations(range(K), 4)))
    quads = np.concatenate([combos[:, [0, 1, 2, 3]], combos[:, [0, 2, 1, 3]], combos[:, [0, 3, 1, 2]]])
    a1, a2, b1, b2 = quads.T
    ok = (ang[a1, a2] < 45) & (ang[b1, b2] < 45)
    for u in (a1, a2):
        for v in (b1, b2):
            ok &= ang[u, v] > 30
    quads = quads[ok]
    if len(quads) == 0:
        return []
    a1, a2, b1, b2 = quads.T
    # corners in order around: a1 from (a1 x b1) to (a1 x b2), b2 to (a2 x b2), a2 to (a2 x b1), b1 back
    P = np.stack([X[a1, b1], X[a1, b2], X[a2, b2], X[a2, b1]], axis=1)  # (Q, 4, 2)
    finite = np.all(np.isfinite(P), axis=(1, 2))
    P, quads = P[finite], quads[finite]
    a1, a2, b1, b2 = quads.T
    sides = [(a1, b1, b2), (b2, a1, a2), (a2, b2, b1), (b1, a2, a1)]
    cover = np.empty((len(quads), 4))
    for k, (g, h1, h2) in enumerate(sides):
        L = np.abs(T[g, h1] - T[g, h2])
        cover[:, k] = np.abs(cov_at[g, h1] - cov_at[g, h2]) / np.maximum(L, 1e-12)
    keep = np.min(cover, axis=1) >= 0.5
    P, cover = P[keep], cover[keep]
    out: list[_Candidate] = []
    for k in np.argsort(-np.min(cover, axis=1))[: 4 * p.max_candidates]:
        xy = P[k]
        if np.any(np.abs(xy) > 1.5):  # far outside any sane field of view
            continue
        uv = _clockwise(camera.project(xy))
        area = _poly_area(uv)
        if not (min_area <= area <= p.max_area_frac * camera.width * camera.height):
            continue
        if np.min(np.linalg.norm(np.roll(uv, -1, axis=0) - uv, axis=1)) < p.min_side_px:
            continue
        if not _is_convex_cw(uv, p.min_corner_angle_deg):
            continue
        out.append(_Candidate(uv, "hough", float(np.min(cover[k]))))
    return out


# ---------------------------------------------------------------------------------------------
# candidates from dark regions
# ---------------------------------------------------------------------------------------------


def _contour_candidates(blurred: np.ndarray, p: ExtractParams, min_area: float):
    """Quadrilaterals from dark regions at a few thresholds (half resolution); also the dark
    regions that look like a quadrilateral cut by the image border (``partial``)."""
    small = cv2.resize(blurred, (blurred.shape[1] // 2, blurred.shape[0] // 2), interpolation=cv2.INTER_AREA)
    hs, ws = small.shape
    lo, hi = np.percentile(small[::2, ::2], [1, 99])
    if hi - lo < p.min_contrast_gray:
        return [], []
    otsu, _ = cv2.threshold(small, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    levels = sorted({int(otsu), int(lo + 0.3 * (hi - lo)), int(lo + 0.5 * (hi - lo))})
    cands: list[_Candidate] = []
    partial: list[_Partial] = []
    kernel = np.ones((3, 3), np.uint8)
    for t in levels:
        mask = (small < t).astype(np.uint8) * 255
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        for cnt in contours:
            area = cv2.contourArea(cnt) * 4
            if area < min_area:
                continue
            hull = cv2.convexHull(cnt)
            hull_area = cv2.contourArea(hull) * 4
            if hull_area <= 0 or area / hull_area < 0.8:
                continue
            pts = cnt.reshape(-1, 2)
            touches = pts[:, 0].min() <= 1 or pts[:, 1].min() <= 1 or pts[:, 0].max() >= ws - 2 or pts[:, 1].max() >= hs - 2
            peri = cv2.arcLength(hull, True)
            approx = None
            for eps in (0.01, 0.02, 0.035, 0.05):
                a = cv2.approxPolyDP(hull, eps * peri, True).reshape(-1, 2)
                if len(a) <= 4:
                    approx = a
                    break
            if touches:
                a = cv2.approxPolyDP(hull, 0.02 * peri, True)
                if len(a) <= 6 and area / hull_area > 0.9:
                    m = np.zeros_like(mask)
                    cv2.drawContours(m, [cnt], -1, 255, -1)
                    partial.append(_Partial(area, float(cv2.mean(small, m)[0])))
                continue
            if approx is None or len(approx) != 4:
                continue
            uv = _clockwise(approx.astype(float) * 2 + 0.5)  # half-res pixel i covers 2i, 2i + 1
            if area > p.max_area_frac * 4 * hs * ws or not _is_convex_cw(uv, p.min_corner_angle_deg):
                continue
            cands.append(_Candidate(uv, "contour", area / hull_area))
    return cands, partial


# ---------------------------------------------------------------------------------------------
# sub-pixel edge refinement
# ---------------------------------------------------------------------------------------------


def _refine(gray_f: np.ndarray, camera: Camera, corners_px: np.ndarray, p: ExtractParams, ransac: bool = True) -> _Refined:
    """Fit the 4 edge lines from sub-pixel edge points, starting from approximate corners.

    ``ransac``: start the first pass from a RANSAC line (the corners may be a few px off);
    False when they are already within a pixel (the tracking pass)."""
    f = 0.5 * (camera.fx + camera.fy)
    xy = camera.normalize(corners_px)
    centre = xy.mean(axis=0)
    normals = np.empty((4, 2))
    offsets = np.empty(4)
    for j in range(4):
        a, b = xy[j], xy[(j + 1) % 4]
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([d[1], -d[0]])
        if n @ (centre - a) > 0:  # outward
            n = -n
        normals[j], offsets[j] = n, n @ a
    W, R = p.profile_halfwidth_px, p.centroid_halfwidth_px
    support = np.zeros(4)
    contrast = np.zeros(4)
    rms = np.zeros(4)
    npts = np.zeros(4, dtype=int)
    lv_in, lv_out = np.zeros(4), np.zeros(4)
    for it in range(p.refine_iterations):
        corners = _intersections(normals, offsets)
        if corners is None:
            return _Refined(False, "parallel edges")
        uv_c = camera.project(corners)
        if not _is_convex_cw(_clockwise(uv_c), p.min_corner_angle_deg * 0.5):
            return _Refined(False, "not a convex quadrilateral")
        new_n, new_c = normals.copy(), offsets.copy()
        for j in range(4):
            a, b = corners[j], corners[(j + 1) % 4]
            L = float(np.linalg.norm(uv_c[(j + 1) % 4] - uv_c[j]))
            if L < p.min_side_px:
                return _Refined(False, "side too short")
            m = max(p.corner_margin_px, p.corner_margin_frac * L)
            ns = int((L - 2 * m) / p.sample_step_px)
            if ns < 8:
                return _Refined(False, "side too short")
            s = (m + p.sample_step_px * (np.arange(ns) + 0.5)) / L
            s = s[s < 1 - m / L]
            pts = a + s[:, None] * (b - a)
            both = camera.project(np.concatenate([pts, pts + normals[j] * (1.0 / f)]))  # one OpenCV call
            uv, nv = both[: len(pts)], both[len(pts) :] - both[: len(pts)]
            nv /= np.linalg.norm(nv, axis=1, keepdims=True)
            e, con, valid, lvl = _edge_offsets(gray_f, uv, nv, W, R, p.min_contrast_gray)
            good = valid & (np.abs(e) <= W - R)
            if good.sum() < max(8, 0.3 * len(s)):
                return _Refined(False, f"edge {j} not supported ({good.mean():.0%} of {len(s)} profiles)")
            epts = camera.normalize(uv[good] + e[good, None] * nv[good])
            fit = _robust_line(epts, normals[j], offsets[j], f, first=(it == 0 and ransac))
            if fit is None:
                return _Refined(False, f"edge {j}: line fit failed")
            n1, c1, inl, res_px = fit
            new_n[j], new_c[j] = n1, c1
            support[j] = inl.sum() / len(s)
            contrast[j] = _median(con[good])
            lv_in[j], lv_out[j] = _median(lvl[0][good]), _median(lvl[1][good])
            rms[j] = float(np.sqrt(np.mean(res_px[inl] ** 2)))
            npts[j] = int(inl.sum())
        normals, offsets = new_n, new_c
    corners = _intersections(normals, offsets)
    if corners is None:
        return _Refined(False, "parallel edges")
    uv_c = camera.project(corners)
    r = _Refined(True, "", corners, normals, offsets, support, contrast, rms, npts, float(np.median(lv_in)), float(np.median(lv_out)))
    if _poly_area(uv_c) <= 0 or not _is_convex_cw(uv_c, p.min_corner_angle_deg):
        r.ok, r.why = False, "not a convex quadrilateral"
    elif np.any(support < p.min_support):
        r.ok, r.why = False, f"edge support {np.round(support, 2).tolist()} < {p.min_support}"
    elif np.any(contrast < p.min_contrast_gray):
        r.ok, r.why = False, f"edge contrast {np.round(contrast, 1).tolist()} < {p.min_contrast_gray}"
    elif np.any(rms > p.max_rms_px):
        r.ok, r.why = False, f"edge residual rms {np.round(rms, 2).tolist()} px > {p.max_rms_px}"
    return r


def _intersections(normals: np.ndarray, offsets: np.ndarray) -> np.ndarray | None:
    """Corner j = line (j-1) x line j, i.e. the start of side j."""
    out = np.empty((4, 2))
    for j in range(4):
        A = np.array([normals[j - 1], normals[j]])
        if abs(np.linalg.det(A)) < 1e-9:
            return None
        out[j] = np.linalg.solve(A, [offsets[j - 1], offsets[j]])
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


def _edge_offsets(gray_f, uv, nv, W, R, min_contrast):
    """Sub-pixel edge position along each normal profile (px from ``uv``, positive outward)."""
    dt = 0.5
    t = np.arange(-W, W + dt / 2, dt, dtype=np.float32)
    uv32, nv32 = uv.astype(np.float32), nv.astype(np.float32)
    X = uv32[:, None, 0] + t[None, :] * nv32[:, None, 0]
    Y = uv32[:, None, 1] + t[None, :] * nv32[:, None, 1]
    h, w = gray_f.shape
    inside = (X.min(axis=1) >= 0) & (Y.min(axis=1) >= 0) & (X.max(axis=1) <= w - 1) & (Y.max(axis=1) <= h - 1)
    # float32 throughout: grey levels need no more, and it halves the memory traffic
    prof = cv2.remap(gray_f, X, Y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    d = np.diff(prof, axis=1) / np.float32(dt)  # derivative at the mid points
    tm = (0.5 * (t[1:] + t[:-1])).astype(np.float32)
    k = np.argmax(d, axis=1)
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
    valid = inside & (n_lo > 0) & (n_hi > 0) & (con >= min_contrast) & (dmax > 0)
    return e, np.nan_to_num(con), valid, (np.nan_to_num(mean_lo), np.nan_to_num(mean_hi))


def _robust_line(pts: np.ndarray, n0: np.ndarray, c0: float, f: float, first: bool):
    """Tukey-weighted total least squares line ``n . p = c`` (n oriented like ``n0``).

    First pass (the line is a candidate's, a few px off): the start is the best of a fixed
    set of two-point hypotheses (most points within 1 px; RANSAC with a seeded generator).
    Later passes start from the current line, ignoring points more than 2.5 px from it.
    Then Tukey iterations with the scale from the median absolute residual."""
    n, c = n0, c0
    if first and len(pts) >= 16:
        g = np.random.default_rng(0)
        m = len(pts)
        i = g.integers(0, m // 3, 64)
        j = g.integers(m - m // 3, m, 64)
        d = pts[j] - pts[i]
        nn = np.column_stack([d[:, 1], -d[:, 0]])
        nn /= np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-15)
        cc = np.sum(nn * pts[i], axis=1)
        score = (np.abs(pts @ nn.T - cc) * f < 1.0).sum(axis=0)
        k = int(np.argmax(score))
        n, c = nn[k] if nn[k] @ n0 >= 0 else -nn[k], cc[k] if nn[k] @ n0 >= 0 else -cc[k]
    r = (pts @ n - c) * f
    w = (np.abs(r) < (1.5 if first else 2.5)).astype(float)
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
        scale = max(1.4826 * _median(np.abs(r[w > 0])), 0.05)
        u = r / (4.685 * scale)
        w = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0)
        if w.sum() < 8:
            return None
    inl = np.abs(r) < max(3 * scale, 0.3)
    return n, c, inl, r
