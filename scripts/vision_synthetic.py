"""Detection rate and corner accuracy of the rectangle finder (``vision.extract``) and the
marker detector (``vision.markers``) on synthetic photographs with known corners
(``eval.composite``: the target or a marker warped onto crops of ViSP's photographs, Debian
package visp-images-data), per condition. The evaluation is ``eval.metrics``'s, the one
``tests/test_composite.py`` asserts.

    PYTHONPATH=src python scripts/vision_synthetic.py [--n 200] [--seed 0] [--size 320x240]
    PYTHONPATH=src python scripts/vision_synthetic.py --split development|validation|both [--finder-only]

``--split``: the seeds of ``eval.composite.SPLITS`` (development 0-99: the finder's parameters
are chosen there; validation 100-199: reported, never tuned on), one table per split.
"""

from __future__ import annotations

import argparse

from sensiservo.eval.composite import CONDITIONS, SPLITS, PhotosMissing, photos_available
from sensiservo.eval.metrics import (
    Stats,
    evaluate_finder,
    evaluate_markers,
    false_markers,
)


def _report(st: Stats, examples: int) -> None:
    if st.label.startswith("markers on"):
        print(f"{st.label:28s} n {st.n:4d}  false markers in {st.wrong} images" + (f" (seeds {st.seeds['wrong'][:examples]})" if st.wrong else ""))
        return
    med, p90, mx = st.error_percentiles()
    nf = ", ".join(f"{k} {v}" for k, v in st.not_found().items()) or "none"
    print(f"{st.label:28s} n {st.n:4d}  found {st.found:4d} ({st.rate:5.1%})  wrong {st.wrong:3d}  not found: {nf}")
    print(f"{'':28s} corner error median {med:.3f} / p90 {p90:.3f} / max {mx:.3f} px")
    if st.min_side_px:
        print(f"{'':28s} found by shortest side: " + ", ".join(f"{b} {f}/{n}" for b, n, f in st.rate_by_side()))
    if st.seeds.get("wrong"):
        print(f"{'':28s} wrong: seeds {st.seeds['wrong'][:examples]}")
    for outcome, reasons in st.reasons.items():
        for r, k in reasons.most_common(4):
            print(f"{'':28s} {outcome} x{k}: {r}")
            print(f"{'':32s} seeds {st.reason_seeds[r][:examples]}")
    for outcome in st.not_found():
        print(f"{'':28s} {outcome}: seeds {st.seeds[outcome][:examples]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200, help="images per condition")
    ap.add_argument("--seed", type=int, default=0, help="first seed (seeds seed .. seed + n - 1)")
    ap.add_argument("--size", default="320x240", help="W x H px")
    ap.add_argument("--examples", type=int, default=6, help="seeds listed per failure kind")
    ap.add_argument("--split", choices=(*SPLITS, "both"), help="the seeds of a split (instead of --seed/--n)")
    ap.add_argument("--finder-only", action="store_true", help="only the rectangle finder, no markers")
    a = ap.parse_args()
    if not photos_available():
        raise SystemExit(str(PhotosMissing("the background photographs are missing: apt-get install visp-images-data")))
    size = tuple(int(v) for v in a.size.lower().split("x"))
    if a.split is None:
        runs = [("", range(a.seed, a.seed + a.n))]
    else:
        runs = [(f"{name} ", SPLITS[name]) for name in (SPLITS if a.split == "both" else (a.split,))]
    for name, seeds in runs:
        if name:
            print(f"== {name}(seeds {seeds.start}-{seeds.stop - 1})")
        for cond in CONDITIONS:
            _report(evaluate_finder(cond, seeds, size), a.examples)
        if a.finder_only:
            continue
        for cond in ("isolated", "hard"):
            _report(evaluate_markers(cond, seeds, size), a.examples)
        for cond in CONDITIONS:
            _report(false_markers(cond, seeds, size), a.examples)

if __name__ == "__main__":
    main()
