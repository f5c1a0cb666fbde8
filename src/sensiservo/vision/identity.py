"""Identity: which of the verified quadrilaterals is the target, is all of it in view, and
which of its corners is ``A`` (docs/vision.md, step 4).

- the target is the largest accepted quadrilateral (weighted by its edge support), or, with the previous frame's features,
  the nearest one (within ``max_jump_frac`` of the previous diagonal); an optional shape
  prior (``aspect_ratio``) rejects quadrilaterals of the wrong proportions, and one that is no
  rectangle in space (``max_skew_deg``) is none;
- it must lie ``border_margin_px`` inside the image, and (without previous features) no dark
  region cut by the image border may be much larger and about as dark: that is probably the
  target partly out of view, and the quadrilateral found something else;
- its corner labels come from the target's geometry, not from the image axes: the corners are
  clockwise in the image and ``AB`` is a long side (the 327.5 mm side), which fixes the labels
  up to a half turn; the previous frame's features (tracking) fix them completely; without
  them the *reference* (e.g. the desired view) picks the labelling with the smaller rotation
  from it, and without a reference ``A`` is the end of a long side towards the top-left.
  Line ``j`` runs through corners ``j`` and ``j + 1`` (``FeatureSet.from_corners``).

The acceptance checks here (``check_shape``, ``check_darkness``, ``check_dark_share``,
``check_in_view``, ``check_cut_off``) return ``None`` or a typed :class:`~.rejection.Rejection`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..features import FeatureSet
from .camera import Camera
from .detect import CutRegion
from .gray import reduced, sample
from .quad import interior_grid, poly_area
from .rejection import Check, Rejection

__all__ = [
    "IdentityParams",
    "rectangle_shape",
    "check_shape",
    "shape_mismatch",
    "check_darkness",
    "check_dark_share",
    "check_in_view",
    "check_cut_off",
    "rank",
    "dark_share",
    "surround_shares",
    "frames_around",
    "label_shift",
]


@dataclass(frozen=True)
class IdentityParams:
    """Tuning of the choice of the target and of its corner labels."""

    border_margin_px: float = 5.0  # a corner this close to the image border: partly out of view
    max_jump_frac: float = 0.25  # with ``previous``: max mean corner shift / previous diagonal
    # no fallback to a quadrilateral round a better-ranked one that failed its full refinement
    # (it is that one merged with a neighbour, or its frame)
    skip_around_failed: bool = True
    # ... "round" it: holding at least ``cover_share`` of its area and ``cover_growth`` times larger
    cover_share: float = 0.8
    cover_growth: float = 1.1
    # a quadrilateral holding a verified one whose inside is darker by more than this share of
    # its own contrast (outside - inside) is its frame (a grey card on a white wall), not the target
    frame_contrast_share: float = 0.5
    # the ranking weight of an edge's points where it falls outward (``Refined.edge_weight``)
    falling_edge_weight: float = 0.5
    dark_share_grid: int = 12  # ``dark_share``'s grid is this many points a side
    # ``AB`` is a long side when the mean of the two opposite sides is larger by this share
    # (``label_shift``); else all four labellings are left to the reference or the image axes
    long_side_margin: float = 0.05
    # None, or the target is this much darker (grey levels) just inside its edges than just
    # outside them (the medians over its edges): a light strip between the target and dark
    # clutter, bounded by both, is not
    min_darkness_gray: float | None = 10.0
    # None, or the least share of the inside that is dark (``dark_share``) for the target without
    # ``previous``: a quadrilateral largely light inside is the target with a light neighbour
    min_dark_share: float | None = 0.75
    # Without ``previous``: a dark region cut by the image border, larger than the best
    # candidate and within this fraction of the candidate's contrast of its inside level (in
    # grey, either way), is probably the target partly out of view: found=False rather than a
    # wrong identity (None: no such check). A region much darker than the candidate is
    # something else (a photograph's dark area)
    partial_dark_frac: float | None = 0.25
    # ... and at least this many times the candidate's area: a dark region of about the
    # candidate's size is as likely background (mire-2's black cloth across the top, 1.05 x
    # the square) as a cut-off target, and the candidate has 4 supported edges of its own
    partial_area_ratio: float = 1.5
    # ... and only a convex region (``CutRegion.convex``) may be the target cut off: the target
    # cut by the border is a convex quadrilateral cut by a rectangle, while a dark background
    # bounded by a light disc or curved shape is not (False: any region, the rule before
    # 2026-12-21)
    cut_off_convex: bool = True
    # ... and only a region on the candidate's own light surround (``surround_shares``): the
    # target cut off lies on the surface the candidate lies on, so that surface's light region
    # (the component round the candidate) wraps round it; a dark background beyond the light
    # card that holds the candidate lies outside that card's hull. A region counts when at
    # least this share of it is inside the hull (None: any, the rule before 2026-12-24; chosen
    # on the light-margin development split, docs/vision.md)
    cut_off_surround_share: float | None = 0.8
    # the candidate's surround is read this far outside its edges (px, from-to)
    surround_ring_px: tuple[float, float] = (2.0, 6.0)
    # Optional shape prior: the target's width / height (e.g. 0.3275 / 0.2). A candidate whose
    # aspect ratio as a rectangle in space (``rectangle_shape``: recovered through the camera,
    # whatever the tilt) differs by more than ``aspect_tolerance`` (relative) is rejected --
    # e.g. a dark square sticker when the target itself is out of view. None: any.
    aspect_ratio: float | None = None
    aspect_tolerance: float = 0.2
    # None, or the target is a rectangle: the corner angle of the candidate as a figure in
    # space (``rectangle_shape``) at most this far from 90 deg. With the true camera a
    # rectangle's is 90 deg at any tilt; with a nominal one (an unknown focal length) mire-2's
    # square gives 81-92 deg, random dark quadrilaterals mostly far more
    max_skew_deg: float | None = 15.0

    def __post_init__(self) -> None:
        if self.cut_off_surround_share is not None and not 0.0 < self.cut_off_surround_share <= 1.0:
            raise ValueError(f"IdentityParams: cut_off_surround_share must be in (0, 1] or None, not {self.cut_off_surround_share}")
        r0, r1 = self.surround_ring_px
        if not 0.0 <= r0 < r1:
            raise ValueError(f"IdentityParams: surround_ring_px must be (from, to) px with 0 <= from < to, not {self.surround_ring_px}")


def rectangle_shape(corners_xy: np.ndarray) -> tuple[float, float]:
    """The corner angle (deg) and aspect ratio (longer / shorter side, >= 1) of the
    quadrilateral ``corners_xy`` (normalized plane, in order around) as a figure in space: the
    parallelogram on the plane through the camera whose image it is. For the image of a
    rectangle: 90 deg and the rectangle's width / height, at any pose.

    Zhang and He, "Whiteboard scanning and image enhancement" (Digital Signal Processing 17,
    2007), eqs. (11)-(12) and (16) with the intrinsic matrix the identity (normalized
    coordinates): the corners m1..m4 are A, B, D, C (m4 opposite m1); with
    k2 = (m1 x m4) . m3 / ((m2 x m4) . m3) and k3 = (m1 x m4) . m2 / ((m3 x m4) . m2), the
    edge directions in space are n2 = k2 m2 - m1 and n3 = k3 m3 - m1 (up to scale).

    >>> import numpy as np
    >>> P = np.array([[-0.2, -0.1, 1.0], [0.2, -0.1, 1.3], [0.2, 0.1, 1.3], [-0.2, 0.1, 1.0]])  # 0.5 x 0.2 m, tilted
    >>> ang, asp = rectangle_shape(P[:, :2] / P[:, 2:])
    >>> round(ang, 6), round(asp, 6)
    (90.0, 2.5)
    """
    m1, m2, m4, m3 = (np.array([x, y, 1.0]) for x, y in np.asarray(corners_xy, dtype=float))
    c14 = np.cross(m1, m4)
    den2, den3 = np.cross(m2, m4) @ m3, np.cross(m3, m4) @ m2
    if abs(den2) < 1e-15 or abs(den3) < 1e-15:
        return float("nan"), float("nan")
    n2 = (c14 @ m3) / den2 * m2 - m1
    n3 = (c14 @ m2) / den3 * m3 - m1
    l2, l3 = float(np.linalg.norm(n2)), float(np.linalg.norm(n3))
    ang = float(np.degrees(np.arccos(np.clip(n2 @ n3 / max(l2 * l3, 1e-300), -1.0, 1.0))))
    return ang, max(l2, l3) / max(min(l2, l3), 1e-300)


_RIGHT_ANGLE_DEG = 90.0  # a rectangle's corner angle


def check_shape(corners_xy: np.ndarray, p: IdentityParams) -> Rejection | None:
    """The quadrilateral (normalized plane) has the target's shape as a figure in space
    (``rectangle_shape``): its corner angle within ``max_skew_deg`` of 90 deg (value: the
    angle's deviation, deg) and, with the prior ``aspect_ratio``, its aspect ratio within
    ``aspect_tolerance`` (value: the relative difference).

    >>> sq = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]])
    >>> r = check_shape(sq, IdentityParams(aspect_ratio=0.3275 / 0.2))
    >>> r.kind.value, round(r.value, 3), r.limit, r.message
    ('aspect', 0.389, 0.2, 'aspect ratio 1.00 as a rectangle, expected 1.64')
    >>> r = check_shape(np.array([[0.0, 0.0], [0.1, 0.0], [0.15, 0.1], [0.05, 0.1]]), IdentityParams())
    >>> r.kind.value, round(r.value), r.limit, r.message
    ('skew', 27, 15.0, 'not a rectangle: its corner angle in space is 63 deg')
    """
    if p.max_skew_deg is None and p.aspect_ratio is None:
        return None
    ang, asp = rectangle_shape(corners_xy)
    if not np.isfinite(ang):
        return Rejection(Check.SKEW, float("nan"), float("nan") if p.max_skew_deg is None else p.max_skew_deg, "not a rectangle: degenerate quadrilateral")
    if p.max_skew_deg is not None and abs(ang - _RIGHT_ANGLE_DEG) > p.max_skew_deg:
        return Rejection(Check.SKEW, abs(ang - _RIGHT_ANGLE_DEG), p.max_skew_deg, f"not a rectangle: its corner angle in space is {min(ang, 180 - ang):.0f} deg")
    if p.aspect_ratio is not None:
        want = max(p.aspect_ratio, 1 / p.aspect_ratio)
        if abs(asp / want - 1) > p.aspect_tolerance:
            return Rejection(Check.ASPECT, abs(asp / want - 1), p.aspect_tolerance, f"aspect ratio {asp:.2f} as a rectangle, expected {want:.2f}")
    return None


def shape_mismatch(corners_xy: np.ndarray, p: IdentityParams) -> str | None:
    """:func:`check_shape`'s message (None if it passes), for callers that report a string.

    >>> shape_mismatch(np.array([[0.0, 0.0], [0.1, 0.0], [0.15, 0.1], [0.05, 0.1]]), IdentityParams())
    'not a rectangle: its corner angle in space is 63 deg'
    """
    why = check_shape(corners_xy, p)
    return None if why is None else why.message


def check_darkness(inside_gray: float, outside_gray: float, p: IdentityParams) -> Rejection | None:
    """The quadrilateral is ``min_darkness_gray`` darker just inside its edges than just outside
    (value: outside - inside, grey levels); off when ``min_darkness_gray`` is None.

    >>> check_darkness(40.0, 200.0, IdentityParams()) is None
    True
    >>> check_darkness(120.0, 125.0, IdentityParams()).message
    'not dark inside (grey 120 just inside the edges, 125 outside)'
    """
    if p.min_darkness_gray is None or inside_gray <= outside_gray - p.min_darkness_gray:
        return None
    return Rejection(Check.DARKNESS, outside_gray - inside_gray, p.min_darkness_gray, f"not dark inside (grey {inside_gray:.0f} just inside the edges, {outside_gray:.0f} outside)")


def check_dark_share(share: float, p: IdentityParams) -> Rejection | None:
    """At least ``min_dark_share`` of the inside is dark (``share``: :func:`dark_share`); off
    when ``min_dark_share`` is None."""
    if p.min_dark_share is None or share >= p.min_dark_share:
        return None
    return Rejection(Check.DARK_SHARE, share, p.min_dark_share, f"only {share:.0%} of the inside is dark (< {p.min_dark_share:.0%})")


def check_in_view(corners_px: np.ndarray, camera: Camera, p: IdentityParams) -> Rejection | None:
    """Every corner (distorted px) is in the image, at least ``border_margin_px`` from its
    border (value: the least distance to the border, px; negative outside)."""
    c = np.asarray(corners_px, dtype=float)
    inside = camera.in_image(c, p.border_margin_px)
    if np.all(inside):
        return None
    # distance of a corner to the image's pixel-edge border (pixel centres 0 .. W - 1)
    gap = np.min(np.minimum(np.minimum(c[:, 0] + 0.5, camera.width - 0.5 - c[:, 0]), np.minimum(c[:, 1] + 0.5, camera.height - 0.5 - c[:, 1])))
    bad = ", ".join(f"({u:.1f}, {v:.1f})" for u, v in c[~inside])
    return Rejection(Check.BORDER, float(gap), p.border_margin_px, f"corner(s) at {bad} px outside the image or within {p.border_margin_px:g} px of its border")


def rank(
    corners_xy: list[np.ndarray], camera: Camera, previous: FeatureSet | None, p: IdentityParams, support: list[float] | None = None
) -> list[int]:
    """Indices of the quadrilaterals (normalized corners), best first: the largest in the image
    (its area weighted by the square of ``support``, the least edge support of each, when
    given: a quadrilateral joining the target to a strip of clutter is larger but one of its
    sides is only partly an edge), or with ``previous`` the nearest to its points, those
    farther than ``max_jump_frac`` of its diagonal left out."""
    if not corners_xy:
        return []
    if previous is None:
        areas = np.array([poly_area(camera.project(xy)) for xy in corners_xy])
        if support is not None:
            areas = areas * np.asarray(support, dtype=float) ** 2
        return [int(i) for i in np.argsort(-areas, kind="stable")]
    prev = previous.points
    diag = max(np.linalg.norm(prev[0] - prev[2]), np.linalg.norm(prev[1] - prev[3]))
    dist = np.asarray([min(np.mean(np.linalg.norm(np.roll(xy, -k, axis=0) - prev, axis=1)) for k in range(4)) for xy in corners_xy])
    return [int(i) for i in np.argsort(dist) if dist[i] <= p.max_jump_frac * diag]


def dark_share(gray_f: np.ndarray, corners_px: np.ndarray, inside_gray: float, outside_gray: float, n: int = IdentityParams.dark_share_grid) -> float:
    """Share of an ``n`` x ``n`` grid of points inside the quadrilateral (bilinear in its
    corners, 10-90 % across) darker than midway between the grey levels inside and outside
    its edges: ~1 for the target (less its marks), lower for a quadrilateral that edges of
    the background happen to close round a mix of dark and light.

    >>> img = np.full((100, 100), 200, np.float32); img[20:80, 20:80] = 40
    >>> sq = np.array([[20.0, 20.0], [79.0, 20.0], [79.0, 79.0], [20.0, 79.0]])
    >>> dark_share(img, sq, 40.0, 200.0), dark_share(img, sq + [30.0, 0.0], 40.0, 200.0)
    (1.0, 0.5)
    """
    v = sample(gray_f, interior_grid(corners_px, n, 0.1, 0.9))
    return float(np.mean(v < 0.5 * (inside_gray + outside_gray)))


def frames_around(corners_px: list[np.ndarray], inside_gray: list[float], outside_gray: list[float], share: float = IdentityParams.frame_contrast_share) -> set[int]:
    """Indices of the quadrilaterals (px) that hold another one wholly inside them whose inside
    is darker by more than ``share`` (half) of their own contrast (outside - inside): a frame
    round the target (a grey card on a white wall), not the target.

    >>> big = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 80.0], [0.0, 80.0]])
    >>> frames_around([big, big * 0.5 + 20], [180.0, 120.0], [230.0, 180.0])
    {0}
    """
    out: set[int] = set()
    for i, outer in enumerate(corners_px):
        poly = np.asarray(outer, dtype=np.float32).reshape(-1, 1, 2)
        for j, inner in enumerate(corners_px):
            if i == j or not inside_gray[j] < inside_gray[i] - share * (outside_gray[i] - inside_gray[i]):
                continue
            if all(cv2.pointPolygonTest(poly, (float(u), float(v)), False) > 0 for u, v in inner):
                out.add(i)
                break
    return out


_SURROUND_MAX_PX = 640  # ``surround_shares`` works on the image reduced to at most this (its longer side)


def surround_shares(
    gray_f: np.ndarray,
    corners_px: np.ndarray,
    inside_gray: float,
    outside_gray: float,
    outlines_px: list[np.ndarray],
    ring_px: tuple[float, float] = IdentityParams.surround_ring_px,
) -> np.ndarray:
    """The share of each region of ``outlines_px`` (polygons, px) inside the convex hull of the
    quadrilateral ``corners_px``'s light surround: the 4-connected component of pixels at least
    halfway from ``inside_gray`` to ``outside_gray`` that holds most of the light pixels
    ``ring_px`` outside its edges. 1 for a dark region on the surface round the quadrilateral,
    small for one beyond the light card that holds it; 0 when the ring has no light pixel. An
    image larger than ``_SURROUND_MAX_PX`` is read k times smaller (area-averaged, the ring
    too): the question is one of topology, and the components of a 2-megapixel image cost
    ~0.2 s.

    >>> img = np.full((100, 100), 30, np.float32); img[10:90, 5:60] = 200  # a card on dark
    >>> img[30:60, 20:45] = 40  # the quadrilateral on the card
    >>> quad = np.array([[20.0, 30.0], [44.0, 30.0], [44.0, 59.0], [20.0, 59.0]])
    >>> beyond = np.array([[65.0, 0.0], [99.0, 0.0], [99.0, 99.0], [65.0, 99.0]])  # the dark right part
    >>> on_card = np.array([[5.0, 70.0], [30.0, 70.0], [30.0, 89.0], [5.0, 89.0]])
    >>> surround_shares(img, quad, 40.0, 200.0, [beyond, on_card]).round(2).tolist()
    [0.0, 1.0]
    """
    g, k = reduced(np.asarray(gray_f, dtype=np.float32), _SURROUND_MAX_PX)
    to_small = lambda pts: np.round((np.asarray(pts, dtype=np.float64) - 0.5 * (k - 1)) / k).astype(np.int32)  # small pixel i covers k i .. k i + k - 1
    light = (g >= 0.5 * (inside_gray + outside_gray)).astype(np.uint8)
    _, labels = cv2.connectedComponents(light, connectivity=4)
    quad = np.zeros_like(light)
    cv2.fillPoly(quad, [to_small(corners_px)], 1)
    r0 = int(round(ring_px[0] / k))
    r1 = max(r0 + 1, int(round(ring_px[1] / k)))
    disc = lambda r: cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    ring = (cv2.dilate(quad, disc(r1)) > cv2.dilate(quad, disc(r0))) & (light > 0)
    if not ring.any():
        return np.zeros(len(outlines_px))
    own = (labels == np.bincount(labels[ring]).argmax()).astype(np.uint8)
    contours, _ = cv2.findContours(own, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)  # the hull needs only the outer boundary
    hull = np.zeros_like(light)
    cv2.fillPoly(hull, [cv2.convexHull(np.vstack(contours))], 1)
    shares = []
    for outline in outlines_px:
        region = np.zeros_like(light)
        cv2.fillPoly(region, [to_small(outline)], 1)
        n = int(region.sum())
        shares.append(float((hull & region).sum() / n) if n else 0.0)
    return np.asarray(shares)


def check_cut_off(
    area_px: float,
    inside_gray: float,
    outside_gray: float,
    cut_regions: list[CutRegion],
    p: IdentityParams,
    gray_f: np.ndarray | None = None,
    corners_px: np.ndarray | None = None,
) -> Rejection | None:
    """The quadrilateral of ``area_px`` (grey ``inside_gray`` inside its edges,
    ``outside_gray`` outside) is probably not the target when a dark region cut by the image
    border is larger (``partial_area_ratio``) and about as dark (``partial_dark_frac``) and,
    given the image ``gray_f`` and the quadrilateral's ``corners_px``, lies on its light
    surround (``cut_off_surround_share``, :func:`surround_shares`): the rejection's value is
    that region's area / the quadrilateral's. None if there is none (or the rule is off)."""
    if p.partial_dark_frac is None:
        return None
    tol = p.partial_dark_frac * (outside_gray - inside_gray)
    bigger = [q for q in cut_regions if q.area_px > p.partial_area_ratio * area_px and abs(q.mean_gray - inside_gray) <= tol and (q.convex or not p.cut_off_convex)]
    if bigger and p.cut_off_surround_share is not None and gray_f is not None and corners_px is not None:
        # (only when a region passed the cheap tests: the surround costs ~1 ms at 320 x 240,
        # ~8 ms at 1626 x 1238, reduced)
        known = [i for i, q in enumerate(bigger) if q.outline_px is not None]
        shares = surround_shares(gray_f, corners_px, inside_gray, outside_gray, [bigger[i].outline_px for i in known], p.surround_ring_px)
        off = {i for i, sh in zip(known, shares) if sh < p.cut_off_surround_share}
        bigger = [q for i, q in enumerate(bigger) if i not in off]
    if not bigger:
        return None
    msg = (
        f"a dark region larger than the best quadrilateral ({bigger[0].area_px:.0f} > "
        f"{area_px:.0f} px^2, grey {bigger[0].mean_gray:.0f} within {tol:.0f} of its {inside_gray:.0f}) touches the image border"
    )
    return Rejection(Check.CUT_OFF, bigger[0].area_px / area_px if area_px > 0 else float("inf"), p.partial_area_ratio, msg)


def label_shift(
    corners_px: np.ndarray,
    xy: np.ndarray,
    previous: FeatureSet | None,
    reference: FeatureSet | None = None,
    long_side_margin: float = IdentityParams.long_side_margin,
) -> int:
    """Cyclic shift that makes corner 0 the point A (corners clockwise in the image).

    1. with ``previous``: the order nearest its points (tracking keeps the identity);
    2. else ``AB`` must be a long side (on the normalized plane, the mean of the two opposite
       sides larger by ``long_side_margin``): two labellings a half turn apart are left (all
       four when the sides are about equal, e.g. a square seen at a slant);
    3. of those, the one whose direction A->B is nearest the reference's (the smaller rotation
       from the reference view), or without ``reference`` the one whose A is nearest the
       top-left of the image.

    >>> uv = np.array([[10.0, 0.0], [10.0, 5.0], [0.0, 5.0], [0.0, 0.0]])  # clockwise, A last
    >>> label_shift(uv, uv, None)
    3
    >>> tall = np.array([[5.0, 0.0], [5.0, 10.0], [0.0, 10.0], [0.0, 0.0]])  # rotated 90 deg
    >>> label_shift(tall, tall, None)  # AB a long side: A top-right (not the top-left corner), B below
    0
    """
    if previous is not None:
        d = [np.sum((np.roll(xy, -k, axis=0) - previous.points) ** 2) for k in range(4)]
        return int(np.argmin(d))
    L = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1)
    even, odd = L[0] + L[2], L[1] + L[3]
    if even > (1 + long_side_margin) * odd:
        shifts = [0, 2]
    elif odd > (1 + long_side_margin) * even:
        shifts = [1, 3]
    else:
        shifts = [0, 1, 2, 3]
    if reference is not None:
        ref = reference.points[1] - reference.points[0]
        ang = [abs(np.angle(complex(*(xy[(k + 1) % 4] - xy[k])) / complex(*ref))) for k in shifts]
        return int(shifts[int(np.argmin(ang))])
    v = corners_px - corners_px.mean(axis=0)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    score = v @ np.array([-1.0, -1.0]) / np.sqrt(2)
    return int(max(shifts, key=lambda k: score[k]))
