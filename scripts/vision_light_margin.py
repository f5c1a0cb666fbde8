"""The finder on single frames where all four sides of the target border a light background
with dark clutter nearby (issue 25's target: >= 95 % within 2 px), per split.

- synthetic: ``eval.composite``'s ``clutter`` condition, the images whose every clutter region
  leaves >= ``eval.metrics.LIGHT_MARGIN_PX`` (2 px) of the light card between it and the side
  (``eval.metrics.light_margin_clutter``, from the drawn parameters); development seeds
  0-999 and 2000-4999 (where the finder is tuned; 2000-4999 added on 2026-12-24, for more
  failures to learn from), validation seeds 1000-1999, 5000-7999, 8000-10999 and 11000-13999
  (reported, never tuned on; the last three added on 2026-12-24); from the second session of
  2026-12-24 on, all of seeds 0-16999 are development (``--seen``: every one had been looked
  at; 14000-16999, validation-5, after that session's first change) and seeds 17000-19999
  validation-6;
- mire-2 (``--mire2``): the clutter frames (``eval.mire2.frame_class``) whose every side is
  clear at ``--near-px`` outside (``frame_class`` at that distance: a light band) while
  something as dark lies within 4 px: frames 1-250 development, 251-501 validation; corners
  against the dot reference ``tests/data/mire2_corners.json``.

    PYTHONPATH=src python scripts/vision_light_margin.py [--split development|validation|validation-2|validation-3|validation-4|validation-5|validation-6] [--first-development | --seen] [--mire2] [--near-px 2]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from sensiservo.eval.composite import PhotosMissing, composite, photos_available
from sensiservo.eval.metrics import LIGHT_MARGIN_PX, Stats, cyclic_corner_error, evaluate_finder, light_margin_clutter
from sensiservo.eval.mire2 import frame_class, mire2, split_of
from sensiservo.vision.extract import extract
from sensiservo.vision.nominal import nominal_camera

REF = Path(__file__).resolve().parents[1] / "tests" / "data" / "mire2_corners.json"
WITHIN_PX = 2.0
# the seeds of each split (of the ``clutter`` condition; those with a light margin are used)
# "validation-2" (seeds 5000-7999) was added on 2026-12-24, after "validation" had been looked
# at once that day, and first run on 5c5a618; "validation-3" (8000-10999) first run on f115634;
# "validation-4" (11000-13999) first run on the finder of that day's last change (docs/vision.md)
SPLITS = {
    "development": (*range(0, 1000), *range(2000, 5000)),
    "validation": tuple(range(1000, 2000)),
    "validation-2": tuple(range(5000, 8000)),
    "validation-3": tuple(range(8000, 11000)),
    "validation-4": tuple(range(11000, 14000)),
    # the second session of 2026-12-24 tuned on every seed above (all had been looked at: they
    # are its development set, "seen"); seeds 14000-16999 were first run on its first change
    # (6f48adb), and so joined the development set for the second; seeds 17000-19999 were run
    # once, on its final code (docs/vision.md, "A dark background beyond the card, pale targets")
    "validation-5": tuple(range(14000, 17000)),
    "validation-6": tuple(range(17000, 20000)),
}
SEEN = range(0, 17000)  # --seen: the development set of the second session of 2026-12-24
FIRST_DEVELOPMENT = range(0, 1000)  # the development split until 2026-12-23


def _line(st: Stats) -> str:
    med, p90, mx = st.error_percentiles()
    nf = ", ".join(f"{k} {v}" for k, v in st.not_found().items()) or "none"
    return (f"{st.label}: n {st.n}, within {WITHIN_PX:g} px {st.within(WITHIN_PX):.1%}, found (3 px) {st.found}, wrong {st.wrong}, "
            f"not found: {nf}; corner error median {med:.3f} / p90 {p90:.3f} / max {mx:.3f} px")


def light_margin_seeds(seeds) -> tuple[list[int], list[int]]:
    """The seeds of ``seeds`` whose ``clutter`` composite has a light margin on every side
    (``light_margin_clutter``), and those whose composite cannot be drawn (``composite``
    refuses a pose whose card reaches behind the camera)."""
    keep, bad = [], []
    for s in seeds:
        try:
            img = composite(s, "clutter")
        except ValueError:
            bad.append(s)
            continue
        if light_margin_clutter(img):
            keep.append(s)
    return keep, bad


def _ranges(seeds) -> str:
    """``0-999, 2000-4999``: the runs of consecutive seeds."""
    seeds = sorted(seeds)
    cut = [k for k in range(1, len(seeds)) if seeds[k] != seeds[k - 1] + 1]
    runs = zip([0, *cut], [*cut, len(seeds)])
    return ", ".join(f"{seeds[i]}-{seeds[j - 1]}" for i, j in runs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", choices=tuple(SPLITS), help="only this split")
    ap.add_argument("--first-development", action="store_true", help="development: only seeds 0-999 (the split until 2026-12-23)")
    ap.add_argument("--seen", action="store_true", help="development: all seeds 0-16999 (every split before validation-6), the other splits but validation-6 left out")
    ap.add_argument("--no-synthetic", action="store_true", help="only mire-2 (with --mire2)")
    ap.add_argument("--mire2", action="store_true", help="also mire-2's frames of that description")
    ap.add_argument("--near-px", type=float, default=2.0, help="mire-2: the light band's width judged at this distance")
    ap.add_argument("--examples", type=int, default=12)
    a = ap.parse_args()
    if not photos_available():
        raise SystemExit(str(PhotosMissing("the background photographs are missing: apt-get install visp-images-data")))
    splits = dict(SPLITS, development=FIRST_DEVELOPMENT) if a.first_development else SPLITS
    if a.seen:
        splits = {"development": SEEN, "validation-6": SPLITS["validation-6"]}
    for name, seeds in splits.items():
        if a.no_synthetic or (a.split and name != a.split):
            continue
        keep, bad = light_margin_seeds(seeds)
        if bad:
            print(f"  ({len(bad)} seeds of {name} give no composite: {bad[: a.examples]})")
        st = evaluate_finder("clutter", keep, label=f"synthetic {name} (clutter, light margin >= {LIGHT_MARGIN_PX:g} px, seeds {_ranges(seeds)})")
        print(_line(st))
        over = [s for s, e in zip(st.seeds["found"], st.errors) if e.max() > WITHIN_PX]
        print(f"  beyond {WITHIN_PX:g} px: seeds {(over + st.seeds['wrong'] + [s for k in st.not_found() for s in st.seeds[k]])[: a.examples]}")
        for outcome, reasons in st.reasons.items():
            for r, k in reasons.most_common(3):
                print(f"  {outcome} x{k}: {r} (seeds {st.reason_seeds[r][: a.examples]})")
    if not a.mire2:
        return
    ref = json.loads(REF.read_text())["frames"]
    data = mire2()
    errs: dict[str, list] = {"development": [], "validation": []}
    for key, corners in sorted(ref.items()):
        if corners is None or (a.split and split_of(key) != a.split):
            continue
        g = cv2.imread(str(data / f"image.{key}.pgm"), cv2.IMREAD_GRAYSCALE)
        r = np.asarray(corners)
        if frame_class(g, r) != "clutter" or frame_class(g, r, d_px=a.near_px) != "isolated":
            continue
        ex = extract(g, nominal_camera(g.shape[1], g.shape[0]))
        errs[split_of(key)].append(float(cyclic_corner_error(ex.corners_px, r).max()) if ex.found else np.inf)
    for name, e in errs.items():
        if e:
            e = np.asarray(e)
            print(f"mire-2 {name}: {len(e)} clutter frames with a light band at {a.near_px:g} px on every side; within {WITHIN_PX:g} px {np.mean(e <= WITHIN_PX):.1%}, within 3 px {np.mean(e <= 3):.1%}, not found {int(np.sum(~np.isfinite(e)))}")


if __name__ == "__main__":
    main()
