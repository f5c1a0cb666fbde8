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

When nothing holds, :func:`extract` looks once more with the thin gap's contrast
(``RefineParams.thin_gap_contrast``, ``PassParams.thin_gap_retry``: a pale or blurred target
whose thin light margin is cut short by darker clutter), a second look only.

**The policy in one place.** :class:`ExtractParams` holds every value the finder uses: the
stage objects above and :class:`PassParams` (how the refinement passes differ). Its defaults
are what runs, chosen on the development split (mire-2 frames 1-250, synthetic seeds 0-99;
docs/vision.md, "The finder's policy"). The refinement passes are the named presets of
:meth:`ExtractParams.preset` (``"coarse"``: every candidate's check; ``"full"``: the chosen
one's; ``"tracking"``: the local search's), the detection's second searches those of
:meth:`ExtractParams.detect_preset` (``"full_resolution"``, ``"fallback"``). Every acceptance
check is a named function returning ``None`` or a typed :class:`~.rejection.Rejection`
(``refine.check_*``, ``identity.check_*``); the reason strings are their messages.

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
from .identity import IdentityParams, check_cut_off, check_darkness, check_dark_share, check_in_view, check_shape, dark_share, frames_around, label_shift, rank
from .overlay import draw_overlay
from .quad import poly_area
from .refine import Refined, RefineParams, refine
from .rejection import Check, Rejection
from .tracking import TrackParams, local_search

__all__ = [
    "ExtractParams",
    "PassParams",
    "PRESETS",
    "DETECT_PRESETS",
    "Check",
    "Rejection",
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

@dataclass(frozen=True)
class PassParams:
    """How the refinement passes of :func:`extract` differ from :class:`RefineParams` (the
    presets of :meth:`ExtractParams.preset`; the local search's are :class:`TrackParams`)."""

    # "coarse", the check of every candidate: sparser profiles, a RANSAC start and one more
    # pass (a candidate's corners are a few px off), long enough to reach the edges from a
    # reduced search's corners; no light-strip test (the full refinement of the chosen one
    # has it, and falls back to the next candidate)
    coarse_step_px: float = 4.0  # profile spacing, at least
    coarse_iterations: int = 2
    coarse_reach_px: float = 4.0  # the profiles' half-length, at least this ...
    coarse_reach_per_scale_px: float = 4.0  # ... + this x the reduction of the search
    # "full", the chosen candidate's refinement: it starts from the coarse lines (already
    # within a few tenths of a px), so at most this many passes, without a RANSAC start
    full_iterations: int = 1
    # when nothing holds, look once more with ``RefineParams.thin_gap_contrast`` (the preset
    # ``"thin_gap"``), a second look only: a frame found without it is not changed (2026-12-21,
    # chosen on the development split: docs/vision.md, "Single frames where all four sides
    # border a light background"; the rule on every frame found more there but lost on mire-2)
    thin_gap_retry: bool = True
    # ... with the dark regions at full resolution too (``DetectParams.full_resolution_regions``):
    # the thin gap that the refinement must see is also what separates the target's region from
    # the clutter's (2026-12-21, task 25c, chosen on the development split)
    thin_gap_full_regions: bool = True
    # ... and the outside level just beyond the edges (``RefineParams.local_outside_level``):
    # clutter past a thin gap on 2-3 sides makes a pale target "not dark inside" by the mean
    # 4-8 px out (2026-12-24, chosen on the development split)
    thin_gap_local_outside: bool = True
    # ... and a pale candidate's least contrast (``RefineParams.pale_min_contrast_gray``; the
    # first look's is 20 grey) this (None: the first look's): a pale target's step of 25-50
    # grey, blurred and shaded, leaves its profiles' local contrast near 20, so that a side
    # falls short of support (2026-12-24, second session: chosen on the light-margin
    # development seeds 0-13999; docs/vision.md, "A dark background beyond the card, pale
    # targets in the second look")
    thin_gap_pale_contrast_gray: float | None = 14.0

    def __post_init__(self) -> None:
        if self.coarse_step_px <= 0 or self.coarse_reach_px <= 0 or self.coarse_reach_per_scale_px < 0:
            raise ValueError("PassParams: coarse_step_px and coarse_reach_px must be > 0, coarse_reach_per_scale_px >= 0")
        if self.coarse_iterations < 1 or self.full_iterations < 1:
            raise ValueError("PassParams: coarse_iterations and full_iterations must be >= 1")
        if self.thin_gap_pale_contrast_gray is not None and not self.thin_gap_pale_contrast_gray > 0:
            raise ValueError(f"PassParams: thin_gap_pale_contrast_gray must be > 0 or None, not {self.thin_gap_pale_contrast_gray}")


_STAGES = {"detect": DetectParams, "refine": RefineParams, "identity": IdentityParams, "track": TrackParams, "passes": PassParams}
PRESETS = ("full", "coarse", "tracking")  # the refinement passes (:meth:`ExtractParams.preset`)
DETECT_PRESETS = ("full_resolution", "fallback")  # the second searches (:meth:`ExtractParams.detect_preset`)


@dataclass(frozen=True, init=False)
class ExtractParams:
    """The finder's policy: every value :func:`extract` and :func:`track` use, one frozen
    parameter object per stage (and :class:`PassParams`). The defaults are what runs.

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
    passes: PassParams

    def __init__(
        self,
        detect: DetectParams | None = None,
        refine: RefineParams | None = None,
        identity: IdentityParams | None = None,
        track: TrackParams | None = None,
        passes: PassParams | None = None,
        **by_name,
    ) -> None:
        given = {"detect": detect, "refine": refine, "identity": identity, "track": track, "passes": passes}
        known = set()
        for stage, cls in _STAGES.items():
            names = {f.name for f in dataclasses.fields(cls)}
            known |= names
            obj = given[stage] if given[stage] is not None else cls()
            own = {k: v for k, v in by_name.items() if k in names}
            object.__setattr__(self, stage, dataclasses.replace(obj, **own) if own else obj)
        unknown = sorted(set(by_name) - known)
        if unknown:
            raise TypeError(f"ExtractParams: unknown parameter(s) {', '.join(unknown)}")

    def preset(self, name: str, scale: int = 1) -> RefineParams:
        """The refinement of one pass, from :attr:`refine` and :attr:`passes`:

        - ``"coarse"``: the check of every candidate (of a search ``scale`` times reduced);
        - ``"full"``: the full refinement of the chosen candidate;
        - ``"tracking"``: the local search's (``vision.tracking``: it knows which quadrilateral
          is the target, the prediction, so no light-strip or bow test).

        >>> p = ExtractParams()
        >>> c = p.preset("coarse", scale=2)
        >>> c.sample_step_px, c.refine_iterations, c.max_strip_share, c.profile_halfwidth_px
        (4.0, 2, None, 12.0)
        >>> p.preset("full").refine_iterations, p.preset("tracking").max_bow_px
        (1, None)
        """
        return _preset(self, name, int(scale))

    def preset_params(self, name: str) -> ExtractParams:
        """The whole parameter set of a second look: ``"thin_gap"``, this one with
        ``RefineParams.thin_gap_contrast`` and (``PassParams.thin_gap_full_regions``)
        ``DetectParams.full_resolution_regions``, the outside level beyond the edges
        (``PassParams.thin_gap_local_outside``) and the least contrast
        of a pale candidate ``PassParams.thin_gap_pale_contrast_gray`` (:func:`extract` when nothing held,
        ``PassParams.thin_gap_retry``).

        >>> t = ExtractParams().preset_params("thin_gap")
        >>> t.refine.thin_gap_contrast, t.detect.full_resolution_regions, t.refine.pale_min_contrast_gray
        (True, True, 14.0)
        >>> ExtractParams().refine.pale_min_contrast_gray is None  # the first look's: 20 grey for all
        True
        """
        if name != "thin_gap":
            raise ValueError(f"ExtractParams.preset_params: unknown preset {name!r}; choose from thin_gap")
        return _thin_gap(self)

    def detect_preset(self, name: str) -> DetectParams:
        """The detection of :func:`extract`'s second searches: ``"full_resolution"`` (a reduced
        search found nothing that holds) or ``"fallback"`` (the other line detector,
        ``DetectParams.fallback_segments``, when nothing found with the first holds)."""
        if name == "full_resolution":
            return dataclasses.replace(self.detect, max_detect_px=None)
        if name == "fallback":
            if self.detect.fallback_segments is None:
                raise ValueError("ExtractParams.detect_preset: no 'fallback' (DetectParams.fallback_segments is None)")
            return dataclasses.replace(self.detect, segments=self.detect.fallback_segments, fallback_segments=None)
        raise ValueError(f"ExtractParams.detect_preset: unknown preset {name!r}; choose from {', '.join(DETECT_PRESETS)}")


@functools.lru_cache(maxsize=8)
def _thin_gap(p: ExtractParams) -> ExtractParams:
    dp = dataclasses.replace(p.detect, full_resolution_regions=True) if p.passes.thin_gap_full_regions else p.detect
    rp = dataclasses.replace(p.refine, thin_gap_contrast=True, local_outside_level=p.passes.thin_gap_local_outside)
    if p.passes.thin_gap_pale_contrast_gray is not None:
        rp = dataclasses.replace(rp, pale_min_contrast_gray=p.passes.thin_gap_pale_contrast_gray)
    return ExtractParams(dp, rp, p.identity, p.track, p.passes)


@functools.lru_cache(maxsize=32)
def _preset(p: ExtractParams, name: str, scale: int) -> RefineParams:
    rp, pp = p.refine, p.passes
    if name == "coarse":
        reach = max(rp.profile_halfwidth_px, pp.coarse_reach_per_scale_px * scale + pp.coarse_reach_px)
        return dataclasses.replace(rp, sample_step_px=max(pp.coarse_step_px, rp.sample_step_px), refine_iterations=pp.coarse_iterations, max_strip_share=None, profile_halfwidth_px=reach)
    if name == "full":
        return dataclasses.replace(rp, refine_iterations=pp.full_iterations) if rp.refine_iterations > pp.full_iterations else rp
    if name == "tracking":
        return dataclasses.replace(rp, max_strip_share=None, max_bow_px=None)
    raise ValueError(f"ExtractParams.preset: unknown preset {name!r}; choose from {', '.join(PRESETS)}")


_DEFAULT = ExtractParams()
_AT_BORDER = "corner near or beyond the border"  # a candidate's border rejection (``check_in_view``): its message
_MAX_REASON_CHARS = 300  # a not_found reason lists the candidates' rejections up to this length


@dataclass
class Extraction:
    """The result of :func:`extract` or :func:`track`. When ``found`` is False every feature
    field is None and ``reason`` says why; ``diagnostics`` holds intermediate numbers either
    way. ``fallback``: :func:`track`'s local search failed and this is :func:`extract`'s result.
    ``rejection``: the typed acceptance check behind ``reason`` (``rejection.kind``), when a
    check of the chosen quadrilateral decided it."""

    found: bool
    reason: str | None
    features: FeatureSet | None
    corners_px: np.ndarray | None  # (4, 2) distorted pixels, A B C D
    lines: np.ndarray | None  # (4, 2) (rho, theta) on the normalized plane, lines AB BC CD DA
    area: float | None  # FeatureSet.area_values()[0]
    diagnostics: dict = field(default_factory=dict)
    fallback: bool = False
    rejection: Rejection | None = None  # when not found: the failed acceptance check, if one decided it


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
    detections: dict = {}  # the detections by their parameters: the second look reuses them
    ex = _extract(gray, gray_f, camera, p, previous, reference, t_start, detections)
    if ex.found or not p.passes.thin_gap_retry or p.refine.thin_gap_contrast:
        return ex
    # nothing held: look once more with the thin gap's contrast (``RefineParams.thin_gap_contrast``:
    # a pale or blurred target whose light margin, 2-3 px, is cut short by darker clutter), as
    # a second look only, so that nothing found without it changes
    again = _extract(gray, gray_f, camera, p.preset_params("thin_gap"), previous, reference, t_start, detections)
    if not again.found:
        ex.diagnostics["time_ms"] = again.diagnostics["time_ms"]  # (both looks)
        return ex
    again.diagnostics["thin_gap_retry"] = True
    return again


def _extract(gray, gray_f, camera: Camera, p: ExtractParams, previous, reference, t_start: float, detections: dict) -> Extraction:
    """:func:`extract` with the parameters ``p``: the search, the choice, the other line
    detector's search when nothing held (``detections``: the detections already made)."""
    search = _search(gray, gray_f, camera, p, p.detect, detections)
    if not search[1] and search[0].diagnostics.get("detect_scale", 1) > 1:
        # the reduced search found nothing that holds: search the full resolution
        search = _search(gray, gray_f, camera, p, p.detect_preset("full_resolution"), detections)
    ex = _choose(*search, gray_f, camera, p, previous, reference, t_start)
    hidden = ex.found and ex.diagnostics["hidden_sides"] > 0
    if (ex.found and not hidden) or p.detect.fallback_segments in (None, p.detect.segments):
        return ex
    # no candidate of these segments held: search once more with the other line detector (the
    # probabilistic Hough transform's walk along a line clears the edge pixels of the sides it
    # crosses, so a clear side may get no segment; LSD grows its segments from the gradient
    # orientation, but proposes more quadrilaterals and costs more on texture: the second search)
    dp = p.detect_preset("fallback")
    again = _choose(*_search(gray, gray_f, camera, p, dp, detections), gray_f, camera, p, previous, reference, t_start)
    again.diagnostics["fallback_segments"] = dp.segments
    if hidden and not (again.found and again.diagnostics["hidden_sides"] == 0):
        # a target whose side is partly hidden (``RefineParams.min_seen_support``) holds unless
        # the other search finds one with all its edges in view
        return ex
    return again


def _search(gray: np.ndarray, gray_f: np.ndarray, camera: Camera, p: ExtractParams, dp: DetectParams, detections: dict) -> tuple[Detection, list[tuple[Candidate, Refined]], list[Rejection], list[float], tuple | None]:
    """Detection with ``dp`` (once per image: ``detections``), then the coarse check of its
    candidates (:func:`_verify`)."""
    if dp not in detections:
        detections[dp] = detect(gray, camera, dp)
    found = detections[dp]
    return (found, *_verify(found.candidates, gray_f, camera, p, found.diagnostics.get("detect_scale", 1)))


def _choose(
    found: Detection,
    verified: list[tuple[Candidate, Refined]],
    rejected: list[Rejection],
    cut_quads: list[float],
    first_rejected: tuple[np.ndarray, Refined] | None,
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
        frames = frames_around(quads_px, [r.inside_gray for _, r in verified], [r.outside_gray for _, r in verified], ip.frame_contrast_share)
        verified = [v for k, v in enumerate(verified) if k not in frames]
        quads_px = [uv for k, uv in enumerate(quads_px) if k not in frames]
    # the ranking weight: the edge evidence, and how much of the inside is dark
    shares = [dark_share(gray_f, uv, r.inside_gray, r.outside_gray, ip.dark_share_grid) for uv, (_, r) in zip(quads_px, verified)]
    weights = [r.edge_weight(ip.falling_edge_weight) * ds for ds, (_, r) in zip(shares, verified)]
    order = rank([r.corners_xy for _, r in verified], camera, previous, ip, weights)
    if previous is None:
        order = [k for k in order if check_dark_share(shares[k], ip) is None]
    if previous is not None and verified and not order:
        if cut or cut_quads:
            return _fail("partly_out_of_view: no candidate near the previous features, a dark region touches the border", diag, t_start)
        return _fail("lost: no candidate near the previous features (max_jump_frac)", diag, t_start)
    last_why: Refined | None = None
    full = p.preset("full")  # from the coarse lines: no RANSAC start
    failed: list[np.ndarray] = []
    for k in order:
        cand, coarse_r = verified[k]
        if ip.skip_around_failed and any(_covers(quads_px[k], q, ip.cover_share, ip.cover_growth) for q in failed):
            # a quadrilateral round a better-ranked one that failed is that one merged with a
            # neighbour (or its frame): not a fallback
            continue
        r = refine(gray_f, camera, quads_px[k], full, ransac=False)
        if not r.ok:
            last_why = r
            failed.append(quads_px[k])
            continue
        corners_px = camera.project(r.corners_xy)
        if (why := check_in_view(corners_px, camera, ip)) is not None:
            return _fail(f"partly_out_of_view: {why}", diag, t_start, why)
        if previous is None and (why := check_cut_off(poly_area(corners_px), r.inside_gray, r.outside_gray, cut, ip, gray_f, corners_px)) is not None:
            return _fail(f"partly_out_of_view: {why}", diag, t_start, why)
        diag["hidden_sides"] = int(np.sum(r.support < full.min_support))
        return _success(r, cand, camera, previous, diag, t_start, reference)

    if last_why is not None:
        return _fail(f"inconsistent: the refined edges failed ({last_why.why})", diag, t_start, last_why.rejection)
    best = next((w for w in rejected if w.kind is not Check.BORDER), None)
    if (cut or cut_quads) and not _only_other_dark_regions(first_rejected, cut, cut_quads, ip):
        flaw = f" (the best-ranked candidate in view: {best})" if best else ""
        at_border = next((w for w in rejected if w.kind is Check.BORDER), None)
        return _fail(f"partly_out_of_view: the dark quadrilateral touches the image border{flaw}", diag, t_start, at_border)
    if cands:
        why = f"best-ranked: {best}; all: " + "; ".join(sorted({w.message for w in rejected}))
        why = why[:_MAX_REASON_CHARS]
        return _fail(f"not_found: {len(cands)} candidate quadrilateral(s), none with 4 supported edges ({why})", diag, t_start, best)
    return _fail("not_found: no dark quadrilateral in the image", diag, t_start)


def _only_other_dark_regions(first_rejected: tuple[np.ndarray, Refined] | None, cut: list, cut_quads: list[float], ip: IdentityParams) -> bool:
    """Whether what touches the border (the dark regions ``cut``, the candidates of areas
    ``cut_quads`` with a corner at it) is something else than the target cut off, the
    best-ranked candidate in view (``first_rejected``: its corners, px, and its failed coarse
    refinement) being the target that failed a check: none is larger than ``partial_area_ratio``
    times it, nor a cut region as large and about as dark (``identity.check_cut_off``, the rule
    for a found quadrilateral). False when that candidate has no grey levels (it failed before
    its edges were measured)."""
    if first_rejected is None:
        return False
    corners_px, r = first_rejected
    if not (np.isfinite(r.inside_gray) and np.isfinite(r.outside_gray)):
        return False
    area = abs(poly_area(corners_px))
    if any(a > ip.partial_area_ratio * area for a in cut_quads):
        return False
    return check_cut_off(area, r.inside_gray, r.outside_gray, cut, ip) is None


def _covers(outer: np.ndarray, inner: np.ndarray, share: float, growth: float) -> bool:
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
    if not np.all(np.isfinite(guess)):
        return _fail("lost: non-finite guess", diag, t_start)
    if (why := check_in_view(guess, camera, p.identity)) is not None:
        return _fail("lost: the guessed corners are not all in the image", diag, t_start, why)
    r = local_search(gray.astype(np.float32), camera, guess, p.preset("tracking"), p.track)
    if not r.ok:
        return _fail(f"lost: {r.why}", diag, t_start, r.rejection)
    corners_px = camera.project(r.corners_xy)
    if (why := check_in_view(corners_px, camera, p.identity)) is not None:
        return _fail("partly_out_of_view: a tracked corner is outside the image or at its border", diag, t_start, why)
    labels = FeatureSet.from_corners(camera.normalize(guess), areas=RECTANGLE_AREAS)  # A-D as guessed
    return _success(r, Candidate(corners_px, "track"), camera, labels, diag, t_start)


def _verify(cands: list[Candidate], gray_f: np.ndarray, camera: Camera, p: ExtractParams, scale: int = 1) -> tuple[list[tuple[Candidate, Refined]], list[Rejection], list[float], tuple[np.ndarray, Refined] | None]:
    """The coarse check of the candidates: the verified ones with their coarse refinement, the
    reasons of the others, the areas (px^2) of those with a corner at the border, and the first
    rejected in view (its corners and refinement). ``scale``: the candidates
    come from a search ``scale`` times smaller (their lines are that much coarser: the first
    profiles reach that much further)."""
    ip = p.identity
    cut_quads: list[float] = []
    first_rejected = None
    coarse = p.preset("coarse", scale)
    verified: list[tuple[Candidate, Refined]] = []
    rejected: list[str] = []
    for c in cands[: p.detect.max_candidates * 2]:
        if (why := check_in_view(c.corners_px, camera, ip)) is not None:
            rejected.append(Rejection(why.kind, why.value, why.limit, _AT_BORDER))
            cut_quads.append(abs(poly_area(c.corners_px)))
            continue
        r = refine(gray_f, camera, c.corners_px, coarse)
        if r.ok and (why := check_shape(r.corners_xy, ip) or check_darkness(r.inside_gray, r.outside_gray, ip)) is not None:
            r.reject(why)
        if r.ok:
            verified.append((c, r))
        else:
            rejected.append(r.rejection)
            first_rejected = first_rejected or (c.corners_px, r)
    return verified, rejected, cut_quads, first_rejected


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


def _fail(reason: str, diag: dict, t_start: float, rejection: Rejection | None = None) -> Extraction:
    diag["time_ms"] = round((time.perf_counter() - t_start) * 1e3, 2)
    return Extraction(False, reason, None, None, None, None, diag, rejection=rejection)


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
