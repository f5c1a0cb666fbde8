"""Detection rate and corner accuracy of the rectangle finder (``vision.extract``) and the
marker detector (``vision.markers``) on the composites of :mod:`.composite`: the one
evaluation behind ``scripts/vision_synthetic.py`` and ``tests/test_composite.py``.

A rectangle's labels are not compared (a plain rectangle looks the same after a half turn,
and without a reference the finder labels it from the image axes): its error is that of the
best of the 4 cyclic labellings, as in ``scripts/vision_real.py``. A marker's must match: it
carries its identity. A result more than ``wrong_px`` from the truth is *wrong*, not found.
"""

from __future__ import annotations

import collections
import re
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ..vision.extract import extract
from ..vision.markers import detect_markers
from ..vision.nominal import nominal_camera
from .composite import CompositeImage, composite

__all__ = ["WRONG_PX", "LIGHT_MARGIN_PX", "Stats", "light_margin_clutter", "cyclic_corner_offsets", "cyclic_corner_error", "evaluate_finder", "evaluate_markers", "false_markers"]

WRONG_PX = 3.0
# "every side borders a light background": the clutter drawn near a side leaves at least this
# much of the light card between it and the side (``composite``'s ``clutter[i]["gap_px"]``)
LIGHT_MARGIN_PX = 2.0


def light_margin_clutter(img: CompositeImage, min_gap_px: float = LIGHT_MARGIN_PX) -> bool:
    """Whether ``img`` (a ``clutter`` composite) has dark clutter near its sides and at least
    ``min_gap_px`` of its light card between every clutter region and the target: all four
    sides border a light background with clutter nearby (from the drawn parameters, not the
    finder)."""
    gaps = [c["gap_px"] for c in img.params.get("clutter", [])]
    return bool(gaps) and min(gaps) >= min_gap_px


@dataclass
class Stats:
    """Outcomes over ``n`` images: ``found`` (within ``wrong_px``), ``wrong``, and the rest not
    found by reason code (``not_found``, ``partly_out_of_view``, ...; markers: ``missed``).
    ``errors``: (n_found, 4) corner errors (px) of the found images; ``seeds``: the seeds of
    every outcome, for looking at them."""

    label: str
    n: int = 0
    outcomes: collections.Counter = field(default_factory=collections.Counter)
    seeds: dict[str, list[int]] = field(default_factory=lambda: collections.defaultdict(list))
    errors: list[np.ndarray] = field(default_factory=list)
    reasons: dict[str, collections.Counter] = field(default_factory=lambda: collections.defaultdict(collections.Counter))
    reason_seeds: dict[str, list[int]] = field(default_factory=lambda: collections.defaultdict(list))
    min_side_px: dict[int, float] = field(default_factory=dict)  # seed -> the target's shortest side in the image

    def add(self, seed: int, outcome: str, err: np.ndarray | None = None, reason: str | None = None, min_side_px: float | None = None) -> None:
        self.n += 1
        if min_side_px is not None:
            self.min_side_px[seed] = float(min_side_px)
        self.outcomes[outcome] += 1
        self.seeds[outcome].append(seed)
        if err is not None and outcome == "found":
            self.errors.append(np.asarray(err, float))
        if reason:
            self.reasons[outcome][reason] += 1
            self.reason_seeds[reason].append(seed)

    @property
    def found(self) -> int:
        return self.outcomes["found"]

    @property
    def wrong(self) -> int:
        return self.outcomes["wrong"]

    @property
    def rate(self) -> float:
        return self.found / self.n if self.n else float("nan")

    def error_percentiles(self) -> tuple[float, float, float]:
        """Median, p90 and max over every corner of the found images (nan if none)."""
        if not self.errors:
            return (float("nan"),) * 3
        e = np.concatenate(self.errors)
        return float(np.median(e)), float(np.percentile(e, 90)), float(e.max())

    def rate_by_side(self, edges: tuple[float, ...] = (40, 56, 80)) -> list[tuple[str, int, int]]:
        """(bin, n, found) per bin of the shortest side (px): where the rate depends on size."""
        found = set(self.seeds["found"])
        out = []
        for i, lo in enumerate(edges):
            hi = edges[i + 1] if i + 1 < len(edges) else np.inf
            ss = [s for s, m in self.min_side_px.items() if lo <= m < hi]
            out.append((f"{lo:g}-{hi:g} px" if np.isfinite(hi) else f">= {lo:g} px", len(ss), sum(s in found for s in ss)))
        return out

    def within(self, px: float) -> float:
        """The share of the ``n`` images found with every corner within ``px``."""
        return sum(float(e.max()) <= px for e in self.errors) / self.n if self.n else float("nan")

    def not_found(self) -> dict[str, int]:
        return {k: v for k, v in self.outcomes.most_common() if k not in ("found", "wrong")}


def cyclic_corner_offsets(found_px: np.ndarray, truth_px: np.ndarray) -> np.ndarray:
    """``found - truth`` (4, 2) for the cyclic relabelling of ``found_px`` with the smallest
    largest corner distance (a plain rectangle has no marked corner)."""
    f, t = np.asarray(found_px, float), np.asarray(truth_px, float)
    return min((np.roll(f, -k, axis=0) - t for k in range(4)), key=lambda d: np.linalg.norm(d, axis=1).max())


def cyclic_corner_error(found_px: np.ndarray, truth_px: np.ndarray) -> np.ndarray:
    """Per-corner distance (4,) for the cyclic relabelling of ``found_px`` with the smallest maximum."""
    return np.linalg.norm(cyclic_corner_offsets(found_px, truth_px), axis=1)


def _short_reason(reason: str) -> str:
    """The reason without its numbers, for counting kinds of failure."""

    return re.sub(r"[-+]?\d+(\.\d+)?", "#", reason.split(":", 1)[-1]).strip()[:120]


def evaluate_finder(
    condition: str,
    seeds: Iterable[int],
    size: tuple[int, int] = (320, 240),
    wrong_px: float = WRONG_PX,
    label: str | None = None,
) -> Stats:
    """``vision.extract.extract`` with the nominal camera on the rectangle composites of ``seeds``."""
    st = Stats(label or f"finder/{condition}")
    cam = nominal_camera(*size)
    for s in seeds:
        img = composite(s, condition, size)
        ex = extract(img.gray, cam)
        side = float(np.min(np.linalg.norm(np.roll(img.corners_px, -1, axis=0) - img.corners_px, axis=1)))
        if not ex.found:
            st.add(s, ex.reason.split(":")[0], reason=_short_reason(ex.reason), min_side_px=side)
            continue
        e = cyclic_corner_error(ex.corners_px, img.corners_px)
        st.add(s, "found" if e.max() <= wrong_px else "wrong", e, min_side_px=side)
    return st


def _marker_outcome(img: CompositeImage, family: str, wrong_px: float) -> tuple[str, np.ndarray | None]:
    found = detect_markers(img.gray, family, nominal_camera(img.gray.shape[1], img.gray.shape[0]))
    true_id = img.params["marker_id"]
    hits = [m for m in found if m.id == true_id and np.linalg.norm(m.corners_px - img.corners_px, axis=1).max() <= wrong_px]
    if len(found) > len(hits) or len(hits) > 1:
        return "wrong", None  # a marker that is not there, or the true one twice
    if not hits:
        return "missed", None
    return "found", np.linalg.norm(hits[0].corners_px - img.corners_px, axis=1)


def evaluate_markers(condition: str, seeds: Iterable[int], size: tuple[int, int] = (320, 240), family: str = "tag36h11", wrong_px: float = WRONG_PX) -> Stats:
    """``vision.markers.detect_markers`` on the marker composites of ``seeds``: found = the
    true id within ``wrong_px`` and nothing else; wrong = any other detection."""
    st = Stats(f"markers/{condition}")
    for s in seeds:
        img = composite(s, condition, size, target="marker", family=family)
        outcome, e = _marker_outcome(img, family, wrong_px)
        st.add(s, outcome, e, min_side_px=float(np.min(np.linalg.norm(np.roll(img.corners_px, -1, axis=0) - img.corners_px, axis=1))))
    return st


def false_markers(condition: str, seeds: Iterable[int], size: tuple[int, int] = (320, 240), family: str = "tag36h11") -> Stats:
    """``detect_markers`` on the rectangle composites (no marker in them): every detection is false."""
    st = Stats(f"markers on rectangles/{condition}")
    cam = nominal_camera(*size)
    for s in seeds:
        img = composite(s, condition, size)
        st.add(s, "wrong" if detect_markers(img.gray, family, cam) else "none")
    return st
