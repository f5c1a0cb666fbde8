"""The paper's visual sensing on an image array: find the dark rectangle, measure its 4 edge
lines to sub-pixel accuracy, and return the features (points, lines, area) on the normalized
plane (docs/vision.md). This module composes the stages; each has its own module and its
own frozen parameters:

1. **detection** (``vision.detect``, :class:`DetectParams`): Canny + Hough quadrilaterals and
   dark regions, approximate corners only (when none holds, once more with LSD segments);
2. **refinement** (``vision.refine``, :class:`RefineParams`): sub-pixel edge points on
   normal profiles, straight lines on the normalized plane, corners as their intersections,
   and the evidence (support, contrast, residual) that decides whether a candidate is one;
3. **identity** (``vision.identity``, :class:`IdentityParams`): which accepted quadrilateral
   is the target (the largest, or the nearest to ``previous``), whether all of it is in view,
   and which corner is ``A``;
4. **tracking** (``vision.tracking``, :class:`TrackParams`): :func:`track`, the closed loop's
   local search around predicted corners instead of detection.

The final lines come from the refinement, never from a contour. When the target is not
found, is partly out of view, or the result is inconsistent, ``found`` is False and
``reason`` says why (it starts with a code: ``not_found``, ``partly_out_of_view``, ``lost``,
``inconsistent``).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..features import RECTANGLE_AREAS, FeatureSet
from .camera import Camera
from .detect import Candidate, DetectParams, Detection, detect
from .gray import to_gray
from .identity import IdentityParams, shape_mismatch, cut_off_target, dark_share, frames_around, label_shift, rank
from .overlay import draw_overlay
from .quad import poly_area
from .refine import Refined, RefineParams, refine
from .tracking import TrackParams, local_search

__all__ = [
    "ExtractParams",
    "DetectParams",
    "RefineParams",
    "IdentityParams",
    "TrackParams",
    "Extraction",
    "extract",
    "track",
    "to_json_dict",
    "draw_overlay",
]

_STAGES = {"detect": DetectParams, "refine": RefineParams, "identity": IdentityParams, "track": TrackParams}
# the extractor's edges are tested by their local contrast (a side of a real target is often
# bordered by a thin light margin and then dark clutter: ``RefineParams.local_contrast_px``),
# may be partly hidden by dark clutter (``min_seen_support``), and are straight (``max_bow_px``:
# the tangent quadrilateral of a dark disc is no target; 1.5 % of a side allows an
# uncalibrated lens's bend)
_STAGE_DEFAULTS = {
    "refine": RefineParams(
        local_contrast_px=3.0, edge_model="either", max_strip_share=0.15, max_rms_px=1.5, max_bow_px=0.5, max_bow_frac=0.015, min_seen_support=0.4
    )
}


@dataclass(frozen=True, init=False)
class ExtractParams:
    """Tuning of :func:`extract` and :func:`track`: one frozen parameter object per stage.

    Besides the stage objects, every stage parameter may be given by name; it goes to every
    stage that has it (``min_side_px``, ``min_corner_angle_deg`` and ``min_contrast_gray`` are
    both detection's and refinement's):

    >>> p = ExtractParams(aspect_ratio=1.5, min_contrast_gray=30)
    >>> p.identity.aspect_ratio, p.detect.min_contrast_gray, p.refine.min_contrast_gray
    (1.5, 30, 30)
    >>> ExtractParams(refine=RefineParams(max_rms_px=0.5)).refine.max_rms_px
    0.5
    """

    detect: DetectParams
    refine: RefineParams
    identity: IdentityParams
    track: TrackParams

    def __init__(
        self,
        detect: DetectParams | None = None,
        refine: RefineParams | None = None,
        identity: IdentityParams | None = None,
        track: TrackParams | None = None,
        **by_name,
    ) -> None:
        given = {"detect": detect, "refine": refine, "identity": identity, "track": track}
        known = set()
        for stage, cls in _STAGES.items():
            names = {f.name for f in dataclasses.fields(cls)}
            known |= names
            obj = given[stage] if given[stage] is not None else _STAGE_DEFAULTS.get(stage, cls())
            own = {k: v for k, v in by_name.items() if k in names}
            object.__setattr__(self, stage, dataclasses.replace(obj, **own) if own else obj)
        unknown = sorted(set(by_name) - known)
        if unknown:
            raise TypeError(f"ExtractParams: unknown parameter(s) {', '.join(unknown)}")


_DEFAULT = ExtractParams()


@dataclass
class Extraction:
    """The result of :func:`extract` or :func:`track`. When ``found`` is False every feature
    field is None and ``reason`` says why; ``diagnostics`` holds intermediate numbers either
    way. ``fallback``: :func:`track`'s local search failed and this is :func:`extract`'s result."""

    found: bool
    reason: str | None
    features: FeatureSet | None
    corners_px: np.ndarray | None  # (4, 2) distorted pixels, A B C D
    lines: np.ndarray | None  # (4, 2) (rho, theta) on the normalized plane, lines AB BC CD DA
    area: float | None  # FeatureSet.area_values()[0]
    diagnostics: dict = field(default_factory=dict)
    fallback: bool = False


def extract(
    image: np.ndarray,
    camera: Camera,
    previous: FeatureSet | None = None,
    params: ExtractParams | None = None,
    reference: FeatureSet | None = None,
) -> Extraction:
    """Find the dark rectangle in ``image`` (uint8, grey ``(H, W)`` or BGR/BGRA ``(H, W, 3|4)``,
    the size of ``camera``) and measure its features. See the module docstring.

    Corner labels (``vision.identity.label_shift``): ``AB`` is a long side; ``previous`` (the
    last frame's features) keeps the labels of the tracked target; without it ``reference``
    (e.g. the desired view's features) resolves the half-turn ambiguity by the smaller rotation
    from it."""
    t_start = time.perf_counter()
    p = params or _DEFAULT
    gray = _checked_gray(image, camera, "extract")
    if previous is not None and (previous.n_points != 4):
        raise ValueError("extract: previous must be a 4-corner FeatureSet")
    gray_f = gray.astype(np.float32)
    search = _search(gray, gray_f, camera, p, p.detect)
    if not search[1] and search[0].diagnostics.get("detect_scale", 1) > 1:
        # the reduced search found nothing that holds: search the full resolution
        search = _search(gray, gray_f, camera, p, dataclasses.replace(p.detect, max_detect_px=None))
    ex = _choose(*search, gray_f, camera, p, previous, reference, t_start)
    hidden = ex.found and ex.diagnostics["hidden_sides"] > 0
    if (ex.found and not hidden) or p.detect.fallback_segments in (None, p.detect.segments):
        return ex
    # no candidate of these segments held: search once more with the other line detector (the
    # probabilistic Hough transform's walk along a line clears the edge pixels of the sides it
    # crosses, so a clear side may get no segment; LSD grows its segments from the gradient
    # orientation, but proposes more quadrilaterals and costs more on texture: the second search)
    dp = dataclasses.replace(p.detect, segments=p.detect.fallback_segments, fallback_segments=None)
    again = _choose(*_search(gray, gray_f, camera, p, dp), gray_f, camera, p, previous, reference, t_start)
    again.diagnostics["fallback_segments"] = dp.segments
    if hidden and not (again.found and again.diagnostics["hidden_sides"] == 0):
        # a target whose side is partly hidden (``RefineParams.min_seen_support``) holds unless
        # the other search finds one with all its edges in view
        return ex
    return again


def _search(gray: np.ndarray, gray_f: np.ndarray, camera: Camera, p: ExtractParams, dp: DetectParams) -> tuple[Detection, list[tuple[Candidate, Refined]], list[str], int]:
    """Detection with ``dp``, then the coarse check of its candidates (:func:`_verify`)."""
    found = detect(gray, camera, dp)
    return (found, *_verify(found.candidates, gray_f, camera, p, found.diagnostics.get("detect_scale", 1)))


def _choose(
    found: Detection,
    verified: list[tuple[Candidate, Refined]],
    rejected: list[str],
    cut_quads: int,
    gray_f: np.ndarray,
    camera: Camera,
    p: ExtractParams,
    previous: FeatureSet | None,
    reference: FeatureSet | None,
    t_start: float,
) -> Extraction:
    """The target among the verified candidates of one search (``extract``'s steps 3-4)."""
    ip = p.identity
    cands, cut = found.candidates, found.cut_regions
    diag = dict(found.diagnostics)
    diag["n_verified"] = len(verified)
    quads_px = [camera.project(r.corners_xy) for _, r in verified]  # once: the frame rule and the weights use them

    if previous is None:
        # a quadrilateral round a clearly darker verified one is its frame (a grey card on a
        # white wall, a box's light face): the darker one inside is the target
        frames = frames_around(quads_px, [r.inside_gray for _, r in verified], [r.outside_gray for _, r in verified])
        verified = [v for k, v in enumerate(verified) if k not in frames]
        quads_px = [uv for k, uv in enumerate(quads_px) if k not in frames]
    # the ranking weight: the edge evidence, and how much of the inside is dark
    shares = [dark_share(gray_f, uv, r.inside_gray, r.outside_gray) for uv, (_, r) in zip(quads_px, verified)]
    weights = [r.edge_weight() * ds for ds, (_, r) in zip(shares, verified)]
    order = rank([r.corners_xy for _, r in verified], camera, previous, ip, weights)
    if ip.min_dark_share is not None and previous is None:
        order = [k for k in order if shares[k] >= ip.min_dark_share]
    if previous is not None and verified and not order:
        if cut or cut_quads:
            return _fail("partly_out_of_view: no candidate near the previous features, a dark region touches the border", diag, t_start)
        return _fail("lost: no candidate near the previous features (max_jump_frac)", diag, t_start)
    last_why = None
    # the full refinement starts from the coarse lines (already within a few tenths of a px):
    # one pass, no RANSAC start
    full = dataclasses.replace(p.refine, refine_iterations=1) if p.refine.refine_iterations > 1 else p.refine
    failed: list[np.ndarray] = []
    for k in order:
        cand, coarse_r = verified[k]
        if ip.skip_around_failed and any(_covers(quads_px[k], q) for q in failed):
            # a quadrilateral round a better-ranked one that failed is that one merged with a
            # neighbour (or its frame): not a fallback
            continue
        r = refine(gray_f, camera, quads_px[k], full, ransac=False)
        if not r.ok:
            last_why = r.why
            failed.append(quads_px[k])
            continue
        corners_px = camera.project(r.corners_xy)
        inside = camera.in_image(corners_px, ip.border_margin_px)
        if not np.all(inside):
            bad = ", ".join(f"({u:.1f}, {v:.1f})" for u, v in corners_px[~inside])
            return _fail(
                f"partly_out_of_view: corner(s) at {bad} px outside the image or within "
                f"{ip.border_margin_px:g} px of its border",
                diag,
                t_start,
            )
        if previous is None and (why := cut_off_target(poly_area(corners_px), r.inside_gray, r.outside_gray, cut, ip)):
            return _fail(f"partly_out_of_view: {why}", diag, t_start)
        diag["hidden_sides"] = int(np.sum(r.support < full.min_support))
        return _success(r, cand, camera, previous, diag, t_start, reference)

    if last_why is not None:
        return _fail(f"inconsistent: the refined edges failed ({last_why})", diag, t_start)
    best = next((w for w in rejected if w != "corner near or beyond the border"), None)
    if cut or cut_quads:
        flaw = f" (the best-ranked candidate in view: {best})" if best else ""
        return _fail(f"partly_out_of_view: the dark quadrilateral touches the image border{flaw}", diag, t_start)
    if cands:
        why = f"best-ranked: {best}; all: " + "; ".join(sorted(set(rejected)))
        why = why[:300]
        return _fail(f"not_found: {len(cands)} candidate quadrilateral(s), none with 4 supported edges ({why})", diag, t_start)
    return _fail("not_found: no dark quadrilateral in the image", diag, t_start)


def _covers(outer: np.ndarray, inner: np.ndarray, share: float = 0.8, growth: float = 1.1) -> bool:
    """Whether quadrilateral ``outer`` (px) holds at least ``share`` of ``inner``'s area and is
    at least ``growth`` times larger."""
    a_in, a_out = abs(poly_area(inner)), abs(poly_area(outer))
    if a_out < growth * a_in or a_in <= 0:
        return False
    both, _ = cv2.intersectConvexConvex(np.asarray(outer, np.float32), np.asarray(inner, np.float32))
    return both >= share * a_in


def track(
    image: np.ndarray,
    camera: Camera,
    guess_px: np.ndarray,
    previous: FeatureSet | None = None,
    params: ExtractParams | None = None,
    fallback: bool = False,
    reference: FeatureSet | None = None,
) -> Extraction:
    """Local search: refine the 4 edges starting from approximate corners ``guess_px`` (A-D,
    distorted pixels), e.g. the previous frame's corners moved by the executed motion; the
    found corners take the labels of the guessed ones they are nearest
    (``vision.tracking``: no Canny, no Hough; the same sub-pixel edges and acceptance tests as
    :func:`extract`: support, contrast, residual, convexity, border).

    A failure gives ``found=False`` with reason ``lost: ...`` (the local search failed) or
    ``partly_out_of_view: ...``. With ``fallback=True`` :func:`extract` runs instead, and its
    result comes back with ``fallback=True`` and the failure in ``diagnostics["track_failure"]``.
    """
    t_start = time.perf_counter()
    p = params or _DEFAULT
    gray = _checked_gray(image, camera, "track")
    ex = _track(gray, camera, np.asarray(guess_px, dtype=float).reshape(4, 2), p, t_start)
    if ex.found or not fallback:
        return ex
    full = extract(gray, camera, previous, p, reference)
    full.fallback = True
    full.diagnostics.update(track_failure=ex.reason, time_ms=round((time.perf_counter() - t_start) * 1e3, 2))
    return full


def _track(gray: np.ndarray, camera: Camera, guess: np.ndarray, p: ExtractParams, t_start: float) -> Extraction:
    diag: dict = {"mode": "track"}
    margin = p.identity.border_margin_px
    if not np.all(np.isfinite(guess)):
        return _fail("lost: non-finite guess", diag, t_start)
    if not np.all(camera.in_image(guess, margin)):
        return _fail("lost: the guessed corners are not all in the image", diag, t_start)
    # tracking knows which quadrilateral is the target (the prediction): no light-strip or bow test
    r = local_search(gray.astype(np.float32), camera, guess, _tracking_refine(p.refine), p.track)
    if not r.ok:
        return _fail(f"lost: {r.why}", diag, t_start)
    corners_px = camera.project(r.corners_xy)
    if not np.all(camera.in_image(corners_px, margin)):
        return _fail("partly_out_of_view: a tracked corner is outside the image or at its border", diag, t_start)
    labels = FeatureSet.from_corners(camera.normalize(guess), areas=RECTANGLE_AREAS)  # A-D as guessed
    return _success(r, Candidate(corners_px, "track"), camera, labels, diag, t_start)


def _verify(cands: list[Candidate], gray_f: np.ndarray, camera: Camera, p: ExtractParams, scale: int = 1) -> tuple[list[tuple[Candidate, Refined]], list[str], int]:
    """The coarse check of the candidates: the verified ones with their coarse refinement, the
    reasons of the others, and how many had a corner at the border. ``scale``: the candidates
    come from a search ``scale`` times smaller (their lines are that much coarser: the first
    profiles reach that much further)."""
    ip = p.identity
    cut_quads = 0
    # the coarse check of every candidate leaves the light-strip test to the full refinement of
    # the chosen one (which falls back to the next candidate when it fails)
    W = max(p.refine.profile_halfwidth_px, 4.0 * scale + 4.0)
    coarse = dataclasses.replace(p.refine, sample_step_px=max(4.0, p.refine.sample_step_px), refine_iterations=2, max_strip_share=None, profile_halfwidth_px=W)
    verified: list[tuple[Candidate, Refined]] = []
    rejected: list[str] = []
    for c in cands[: p.detect.max_candidates * 2]:
        if not np.all(camera.in_image(c.corners_px, ip.border_margin_px)):
            rejected.append("corner near or beyond the border")
            cut_quads += 1
            continue
        r = refine(gray_f, camera, c.corners_px, coarse)
        if r.ok and (why := shape_mismatch(r.corners_xy, ip)) is not None:
            r.ok, r.why = False, why
        if r.ok and ip.min_darkness_gray is not None and not r.inside_gray <= r.outside_gray - ip.min_darkness_gray:
            r.ok, r.why = False, f"not dark inside (grey {r.inside_gray:.0f} just inside the edges, {r.outside_gray:.0f} outside)"
        if r.ok:
            verified.append((c, r))
        else:
            rejected.append(r.why)
    return verified, rejected, cut_quads


@functools.lru_cache(maxsize=8)
def _tracking_refine(rp: RefineParams) -> RefineParams:
    return dataclasses.replace(rp, max_strip_share=None, max_bow_px=None)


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


def _checked_gray(image: np.ndarray, camera: Camera, who: str) -> np.ndarray:
    gray = to_gray(image)
    if gray.shape != (camera.height, camera.width):
        raise ValueError(f"{who}: image is {gray.shape[1]}x{gray.shape[0]} px, the camera {camera.width}x{camera.height}")
    return gray


def _fail(reason: str, diag: dict, t_start: float) -> Extraction:
    diag["time_ms"] = round((time.perf_counter() - t_start) * 1e3, 2)
    return Extraction(False, reason, None, None, None, None, diag)


def _success(r: Refined, cand: Candidate, camera: Camera, previous, diag: dict, t_start: float, reference=None) -> Extraction:
    xy = r.corners_xy
    shift = label_shift(camera.project(xy), xy, previous, reference)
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
