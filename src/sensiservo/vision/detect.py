"""Detection: approximate corners of the dark quadrilaterals in a grey image (candidates for
the target), before any sub-pixel work (docs/vision.md, steps 1-2).

1. **edges**: Gaussian pre-blur, Canny (thresholds from the estimated sensor noise), and the
   probabilistic Hough transform (``cv2.HoughLinesP``);
2. **candidates**: (a) Hough segments are undistorted (``camera.normalize`` of their end
   points, so that the curved edges of a distorted image become straight), merged into lines
   by orientation and position; 4 lines close a quadrilateral when they form two roughly
   opposite pairs that meet at plausible corners (a corner graph: ``_corner_cycles``) and
   their segments cover enough of each side; (b) the dark regions of the image at a few grey
   thresholds whose convex hull is a quadrilateral. Straight-sided dark regions that touch
   the image border are returned apart, as *cut regions* (a target partly out of view?);
3. **ranking**: the candidates are ordered by their edge evidence (``_evidence``: along every
   whole side, the share of points darker just inside than just outside), so that the few the
   refinement verifies are the likeliest.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .camera import Camera
from .gray import noise_sigma, reduced
from .quad import clockwise, convex_cw, is_convex_cw, poly_areas, side_points

__all__ = ["DetectParams", "Candidate", "CutRegion", "Detection", "detect"]


@dataclass(frozen=True)
class DetectParams:
    """Tuning of :func:`detect` (pixels refer to the input image)."""

    # edge detection
    # an image with a side longer than this is searched k times smaller (k the least integer
    # that brings it within; the candidates are refined at full resolution); None: never
    max_detect_px: int | None = 900
    pre_blur_px: float = 1.0  # Gaussian sigma before Canny and thresholding (of the searched image)
    canny_low: float | None = None  # None: automatic (from the estimated noise)
    canny_high: float | None = None
    canny_min_high: float = 40.0  # floor of the automatic high threshold (Sobel units)
    canny_high_per_noise: float = 8.0  # the automatic high threshold: this x the noise sigma (at least the floor)...
    canny_low_share: float = 0.5  # ... and the automatic low one this share of the high one
    # line segments: "hough" (Canny + cv2.HoughLinesP) or "lsd" (cv2.LineSegmentDetector, on
    # the pre-blurred image; segments shorter than ``lsd_min_length_px`` dropped)
    segments: str = "hough"
    # when nothing found with ``segments`` is the target, ``extract`` searches once more with
    # these (None: not): the probabilistic Hough transform's walk along a line can eat the edge
    # pixels of a side it crosses, so that a clear side gets no segment; LSD grows its segments
    # from the gradient orientation instead, and finds it (ViSP mire-2: 8 of 82 isolated frames)
    fallback_segments: str | None = "lsd"
    # Hough (cv2.HoughLinesP)
    hough_threshold: int = 30
    hough_min_votes: int = 10  # the least vote threshold when a reduced search divides it
    hough_min_length_px: float = 30.0
    hough_max_gap_px: float = 6.0
    lsd_min_length_px: float = 10.0  # (of the input image)
    max_line_groups: int = 256
    corner_reach: float = 1.0  # a corner lies at most this x a group's covered extent beyond it
    max_quads: int = 50_000  # quadrilaterals from the corner graph (the first found)
    min_side_coverage: float = 0.3  # least share of every side of a Hough quadrilateral its segments cover
    group_angle_deg: float = 2.0
    group_angle_px: float = 0.5  # + the angle of this many px over a segment's length (rad = px / length)
    # 4 lines pair into 2 "opposite" pairs: each pair at most this far from parallel (a
    # rectangle tilted by 60 deg has opposite sides up to ~60 deg apart in the image)...
    max_opposite_angle_deg: float = 60.0
    min_adjacent_angle_deg: float = 30.0  # ... and every line this far from those of the other pair
    group_dist_px: float = 3.0
    # a corner's intersection lies within ``corner_reach`` x a group's extent + this many px of it
    corner_reach_px: float = 10.0
    # intersections and corners farther than this from the optical axis on the normalized plane
    # (56 deg off axis) are outside any sane field of view
    max_normalized: float = 1.5
    # candidates
    min_area_frac: float = 0.003  # of the image area
    max_area_frac: float = 0.9
    min_side_px: float = 25.0
    min_corner_angle_deg: float = 25.0
    max_candidates: int = 12  # Hough quadrilaterals kept: 4 x this, best covered first
    min_contrast_gray: float = 20.0  # a grey range (1-99 %) below this has no dark regions
    # ranking: grey levels compared this far each side of a candidate's sides ...
    evidence_step_px: float = 2.0
    # ... and a point counts where the outside is lighter by this x the step (grey), or by this
    # x the noise sigma, whichever is more
    evidence_min_step_per_px: float = 2.0
    evidence_min_step_per_noise: float = 4.0
    dedupe_px: float = 4.0  # candidates whose corners agree within this (any cyclic order) are one
    # dark regions: thresholds at Otsu's and at these shares of the grey range (1-99 % levels) ...
    dark_percentiles: tuple[float, float] = (1.0, 99.0)
    dark_level_shares: tuple[float, ...] = (0.3, 0.5)
    # ... a region at least this solid (area / convex hull area) is a quadrilateral candidate,
    # its hull approximated within these shares of its perimeter (the first with <= 4 corners)
    min_solidity: float = 0.8
    hull_approx_shares: tuple[float, ...] = (0.01, 0.02, 0.035, 0.05)
    # a region within this many px of the (half-resolution) border touches it; it is a cut region
    # (a quadrilateral cut by the border: its own sides and the border's) when its contour has
    # at most ``cut_max_sides`` within ``cut_approx_share`` of its perimeter, a corner at least
    # ``cut_inner_px`` inside and is ``cut_min_solidity`` solid (its own pixels too)
    touch_px: int = 1
    cut_max_sides: int = 6
    cut_approx_share: float = 0.01
    cut_inner_px: int = 2
    cut_min_solidity: float = 0.9
    # dark regions at the searched image's own resolution, not half of it (off; on in
    # ``extract``'s second look when nothing holds, ``PassParams.thin_gap_retry``): a light gap
    # of 2-3 px between the target and dark clutter is 1-1.5 px at half resolution, where the
    # blur fills it, so target and clutter are one region whose hull is no quadrilateral
    full_resolution_regions: bool = False

    def __post_init__(self) -> None:
        if self.segments not in _SEGMENTS or self.fallback_segments not in (*_SEGMENTS, None):
            raise ValueError(f"DetectParams: segments must be one of {_SEGMENTS} and fallback_segments too or None, not {self.segments!r}, {self.fallback_segments!r}")


_SEGMENTS = ("hough", "lsd")


@dataclass
class Candidate:
    """Approximate corners of a quadrilateral (distorted pixels, clockwise in the image)."""

    corners_px: np.ndarray  # (4, 2)
    source: str  # "hough", "contour" (a dark region), "track" (a prediction)
    score: float = 0.0  # Hough: least side coverage; contour: region area / hull area
    evidence: float = 0.0  # least share of a side's points darker inside than outside (``_evidence``)


@dataclass
class CutRegion:
    """A dark region touching the image border (a quadrilateral cut off by the border?)."""

    area_px: float
    mean_gray: float
    # its outline (``DetectParams.cut_approx_share``) is convex, as a quadrilateral cut by the
    # image border is (the intersection of two convex figures); a dark background round a
    # light disc or board is not (``IdentityParams.cut_off_convex``)
    convex: bool = True
    # its outline (the contour within ``cut_approx_share``), input pixels; None: not kept
    outline_px: np.ndarray | None = None


@dataclass
class Detection:
    candidates: list[Candidate]  # duplicates removed; the best edge evidence first
    cut_regions: list[CutRegion]
    diagnostics: dict  # noise_gray, canny (None with LSD), n_segments, n_line_groups, n_candidates, n_partial_regions


def detect(gray: np.ndarray, camera: Camera, p: DetectParams) -> Detection:
    """Candidate quadrilaterals of the grey uint8 image ``gray`` (the size of ``camera``).

    An image larger than ``max_detect_px`` is searched ``k`` times smaller (area-averaged:
    the candidates are approximate corners, refined at full resolution), with the pixel
    thresholds scaled to match."""
    h, w = gray.shape
    work, k = reduced(gray, p.max_detect_px)
    blurred = cv2.GaussianBlur(work, (0, 0), p.pre_blur_px) if p.pre_blur_px > 0 else work
    noise = noise_sigma(work)
    if p.segments == "lsd":
        # (a detector per call: one shared object would not be safe across threads)
        segs = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD).detect(blurred)[0]
        segs = np.zeros((0, 4)) if segs is None else np.asarray(segs, dtype=float).reshape(-1, 4)
        segs = segs[np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]) >= p.lsd_min_length_px / k]
        canny = None
    else:
        high = p.canny_high if p.canny_high is not None else max(p.canny_min_high, p.canny_high_per_noise * noise)
        low = p.canny_low if p.canny_low is not None else p.canny_low_share * high
        canny = (float(low), float(high))
        edges = cv2.Canny(blurred, low, high, L2gradient=True)
        votes = max(p.hough_min_votes, int(round(p.hough_threshold / k)))
        segs = cv2.HoughLinesP(edges, 1, np.pi / 360, votes, None, p.hough_min_length_px / k, p.hough_max_gap_px / k)
        segs = np.zeros((0, 4)) if segs is None else np.asarray(segs, dtype=float).reshape(-1, 4)
    segs = segs * k + 0.5 * (k - 1)  # working pixel i covers input pixels k i .. k i + k - 1

    min_area = p.min_area_frac * w * h
    groups = _group_segments(segs, camera, p)
    step = max(p.evidence_step_px * p.evidence_min_step_per_px, noise * p.evidence_min_step_per_noise)
    hough = _hough_candidates(groups, camera, p, min_area, blurred, step, k)
    contour, cut = _contour_candidates(blurred, p, min_area / k**2, halve=k == 1 and not p.full_resolution_regions)
    for c in contour:
        c.corners_px = c.corners_px * k + 0.5 * (k - 1)
    for q in cut:
        q.area_px *= k**2
        q.outline_px = q.outline_px * k + 0.5 * (k - 1)
    ev = _evidence(blurred, np.array([c.corners_px for c in contour]), p.evidence_step_px, step, scale=k)
    for c, e in zip(contour, ev):
        c.evidence = float(e)
    cands = _dedupe(hough + contour, p.dedupe_px)
    cands.sort(key=lambda c: -c.evidence)  # stable: Hough first among equals
    diag = dict(noise_gray=round(noise, 3), canny=canny, n_segments=len(segs), detect_scale=k)
    diag.update(n_line_groups=len(groups), n_candidates=len(cands), n_partial_regions=len(cut))
    return Detection(cands, cut, diag)


def _evidence(img: np.ndarray, corners_px: np.ndarray, d_px: float, min_step: float, n: int = 24, scale: int = 1) -> np.ndarray:
    """Least share, over the 4 sides, of ``n`` points along the side (its ends left out) where
    the grey level ``d_px`` outside exceeds that ``d_px`` inside by ``min_step``: the local
    contrast along each whole side, whatever lies beyond it (a thin light margin, then
    clutter). A cheap ranking of the candidates before the sub-pixel refinement; for
    quadrilaterals ``(Q, 4, 2)`` (clockwise), one value each, from one ``cv2.remap`` call.
    ``img`` may be ``scale`` times smaller than the image of ``corners_px`` (``d_px`` is
    ``img``'s)."""
    c = np.asarray(corners_px, dtype=np.float32).reshape(-1, 4, 2)
    if scale != 1:
        c = (c - 0.5 * (scale - 1)) / scale
    if len(c) == 0:
        return np.zeros(0)
    xy = np.stack([side_points(c, n, d_px), side_points(c, n, -d_px)])  # outside, inside: (2, Q, 4, n, 2)
    flat = xy.reshape(1, -1, 2)
    # cv2.remap takes at most 32767 columns: rows of that length
    m = flat.shape[1]
    cols = 16384
    pad = (-m) % cols
    grid = np.concatenate([flat, np.zeros((1, pad, 2), np.float32)], axis=1).reshape(-1, cols, 2)
    v = cv2.remap(img, grid[..., 0], grid[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    v = v.reshape(-1)[:m].astype(np.float32).reshape(2, len(c), 4, n)
    return np.min(np.mean(v[0] - v[1] >= min_step, axis=-1), axis=-1).astype(float)


def _dedupe(cands: list[Candidate], tol_px: float) -> list[Candidate]:
    """The first of every set of candidates whose corners agree within ``tol_px`` (any cyclic order)."""
    out: list[Candidate] = []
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


def _group_segments(segs: np.ndarray, camera: Camera, p: DetectParams) -> list[_Group]:
    """Merge Hough segments (px) into straight lines on the normalized plane."""
    if len(segs) == 0:
        return []
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    ends = camera.normalize(segs.reshape(-1, 2)).reshape(-1, 2, 2)
    f = 0.5 * (camera.fx + camera.fy)
    tol = p.group_dist_px / f
    # a short segment's direction is only as good as its ends (a fraction of a pixel each): the
    # angle tolerance widens by the angle of ``group_angle_px`` over its length
    cos_tol = np.cos(np.radians(p.group_angle_deg) + p.group_angle_px / np.maximum(lengths, 1.0))
    groups: list[_Group] = []
    for i in np.argsort(-lengths):
        a, b = ends[i]
        d = b - a
        nd = np.linalg.norm(d)
        if nd == 0:
            continue
        d = d / nd
        for g in groups:
            if abs(d @ np.array([-g.n[1], g.n[0]])) >= cos_tol[i] and abs(a @ g.n - g.c) < tol and abs(b @ g.n - g.c) < tol:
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


def _corner_cycles(N, C, X, T, ext, ang, p: DetectParams, px: float) -> np.ndarray:
    """Index quadruples ``(g1, g2, h1, h2)`` of line groups that close a quadrilateral: g1, g2
    roughly opposite (``max_opposite_angle_deg``), h1, h2 too, and every g meets every h at a
    plausible corner -- an intersection at most ``corner_reach`` times the covered extent of
    each of the two groups (+ ``corner_reach_px``) beyond it. A corner graph instead of every 4 of the
    longest lines: on a textured photograph the target's sides are rarely among the longest
    groups, and random far intersections are no corners. ``px``: one pixel on the normalized
    plane."""
    K = len(N)
    length = ext[:, 1] - ext[:, 0]
    reach = p.corner_reach * length + p.corner_reach_px * px
    with np.errstate(invalid="ignore"):
        near = (T >= ext[:, 0, None] - reach[:, None]) & (T <= ext[:, 1, None] + reach[:, None])  # X[g, h] near g's segments
        sane = np.all(np.isfinite(X), axis=-1) & np.all(np.abs(np.nan_to_num(X, nan=np.inf)) <= p.max_normalized, axis=-1)
    A = near & near.T & sane & (ang > p.min_adjacent_angle_deg)
    # opposite: nearly parallel, and apart (the distance of the middle of one's extent from the other)
    mid = 0.5 * (ext[:, 0] + ext[:, 1])
    Dd = np.column_stack([-N[:, 1], N[:, 0]])
    M = N * C[:, None] + Dd * mid[:, None]  # middle points
    dist = np.abs(M @ N.T - C[None, :])  # dist[g, h]: g's middle from h's line
    O = (ang < p.max_opposite_angle_deg) & (np.minimum(dist, dist.T) > p.min_side_px * px)
    np.fill_diagonal(O, False)
    Ai = A.astype(np.int32)
    pairs = np.argwhere(np.triu(O & ((Ai @ Ai) >= 2), 1))
    out = []
    for g1, g2 in pairs:
        hs = np.flatnonzero(A[g1] & A[g2])
        hs = hs[hs > g1]  # each quadrilateral once: g1 is its smallest index
        if len(hs) < 2:
            continue
        i, j = np.nonzero(np.triu(O[np.ix_(hs, hs)], 1))
        if len(i):
            out.append(np.column_stack([np.full(len(i), g1), np.full(len(i), g2), hs[i], hs[j]]))
        if sum(len(q) for q in out) >= p.max_quads:
            break
    return np.concatenate(out)[: p.max_quads] if out else np.zeros((0, 4), dtype=int)


def _hough_candidates(
    groups: list[_Group], camera: Camera, p: DetectParams, min_area: float, blurred: np.ndarray, evidence_min_step: float, scale: int = 1
) -> list[Candidate]:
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
    ext = np.empty((K, 2))  # the covered extent of each group along its line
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
        ext[g] = m[0, 0], m[-1, 1]
        bp = m.reshape(-1)  # breakpoints lo0 hi0 lo1 hi1 ...
        cum = np.concatenate([[0.0], np.cumsum(m[:, 1] - m[:, 0])])
        vals = np.empty(len(bp))
        vals[0::2] = cum[:-1]
        vals[1::2] = cum[1:]
        t = T[g]
        ok = np.isfinite(t)
        cov_at[g, ok] = np.interp(t[ok], bp, vals)
    ang = np.degrees(np.arccos(np.clip(np.abs(N @ N.T), 0, 1)))  # angle between lines, 0-90
    quads = _corner_cycles(N, C, X, T, ext, ang, p, 1.0 / (0.5 * (camera.fx + camera.fy)))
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
    keep = np.min(cover, axis=1) >= p.min_side_coverage
    keep &= np.all(np.abs(P) <= p.max_normalized, axis=(1, 2))  # far outside any sane field of view
    P, cover = P[keep], cover[keep]
    if len(P) == 0:
        return []
    uv = camera.project(P.reshape(-1, 2)).reshape(-1, 4, 2)
    area = poly_areas(uv)
    uv = np.where((area < 0)[:, None, None], uv[:, ::-1], uv)  # clockwise
    area = np.abs(area)
    sides = np.linalg.norm(np.roll(uv, -1, axis=1) - uv, axis=2)
    ok = (area >= min_area) & (area <= p.max_area_frac * camera.width * camera.height)
    ok &= np.min(sides, axis=1) >= p.min_side_px
    ok &= convex_cw(uv, p.min_corner_angle_deg)
    uv, cover = uv[ok], np.min(cover[ok], axis=1)
    # the likeliest first: edge evidence along every whole side, then segment coverage
    ev = _evidence(blurred, uv, p.evidence_step_px, evidence_min_step, scale=scale)
    order = np.lexsort((-cover, -ev))[: 4 * p.max_candidates]
    return [Candidate(uv[k].copy(), "hough", float(cover[k]), float(ev[k])) for k in order]


# ---------------------------------------------------------------------------------------------
# candidates from dark regions
# ---------------------------------------------------------------------------------------------


def _contour_candidates(blurred: np.ndarray, p: DetectParams, min_area: float, halve: bool = True):
    """Quadrilaterals from dark regions at a few thresholds (at half the resolution of
    ``blurred``, or at its own when ``halve`` is False: it is already smaller than the input);
    also the dark regions that look like a quadrilateral cut by the image border (cut
    regions). Corners and areas are in ``blurred``'s pixels."""
    f = 2 if halve else 1
    small = cv2.resize(blurred, (blurred.shape[1] // 2, blurred.shape[0] // 2), interpolation=cv2.INTER_AREA) if halve else blurred
    hs, ws = small.shape
    lo, hi = np.percentile(small[::2, ::2], list(p.dark_percentiles))
    if hi - lo < p.min_contrast_gray:
        return [], []
    otsu, _ = cv2.threshold(small, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    levels = sorted({int(otsu), *(int(lo + share * (hi - lo)) for share in p.dark_level_shares)})
    cands: list[Candidate] = []
    cut: list[CutRegion] = []
    kernel = np.ones((3, 3), np.uint8)
    for t in levels:
        mask = (small < t).astype(np.uint8) * 255
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        for cnt in contours:
            area = cv2.contourArea(cnt) * f * f
            if area < min_area:
                continue
            hull = cv2.convexHull(cnt)
            hull_area = cv2.contourArea(hull) * f * f
            if hull_area <= 0 or area / hull_area < p.min_solidity:
                continue
            pts = cnt.reshape(-1, 2)
            b = p.touch_px
            touches = pts[:, 0].min() <= b or pts[:, 1].min() <= b or pts[:, 0].max() >= ws - 1 - b or pts[:, 1].max() >= hs - 1 - b
            peri = cv2.arcLength(hull, True)
            approx = None
            for eps in p.hull_approx_shares:
                a = cv2.approxPolyDP(hull, eps * peri, True).reshape(-1, 2)
                if len(a) <= 4:
                    approx = a
                    break
            if touches:
                # a quadrilateral cut by the border has at most 6 straight sides (its own and the
                # border's): the contour itself, not its hull, within 1 % of its perimeter (a disc
                # or a blob needs more)
                a = cv2.approxPolyDP(cnt, p.cut_approx_share * cv2.arcLength(cnt, True), True).reshape(-1, 2)
                # ... with a corner in the image (a dark background round the whole scene, its
                # contour all along the border, is no cut-off target)
                q = p.cut_inner_px
                inner = (a[:, 0] > q) & (a[:, 1] > q) & (a[:, 0] < ws - 1 - q) & (a[:, 1] < hs - 1 - q)
                if len(a) <= p.cut_max_sides and inner.any() and area / hull_area > p.cut_min_solidity:
                    m = np.zeros_like(mask)
                    cv2.drawContours(m, [cnt], -1, 255, -1)
                    m &= mask  # the region's own pixels: holes (a light board inside it) are not
                    n_px = float(f * f * cv2.countNonZero(m))
                    if n_px / hull_area > p.cut_min_solidity:
                        convex = bool(cv2.isContourConvex(a.reshape(-1, 1, 2).astype(np.int32)))
                        cut.append(CutRegion(n_px, float(cv2.mean(small, m)[0]), convex, a.astype(float) * f + 0.5 * (f - 1)))
                continue
            if approx is None or len(approx) != 4:
                continue
            uv = clockwise(approx.astype(float) * f + 0.5 * (f - 1))  # half-res pixel i covers 2i, 2i + 1
            if area > p.max_area_frac * f * f * hs * ws or not is_convex_cw(uv, p.min_corner_angle_deg):
                continue
            cands.append(Candidate(uv, "contour", area / hull_area))
    return cands, cut
