"""Detection rate and corner accuracy of ``vision.extract`` on ViSP's real ``mire-2`` sequence
(Debian package visp-images-data), against independent reference corners: ``--reference dots``
(default) ``tests/data/mire2_corners.json`` (scripts/mire2_reference.py: a homography from the
dots), or ``--reference visp`` ``tests/data/mire2_visp_corners.json``
(scripts/mire2_visp_reference.py: ViSP's moving-edges line tracker on the square's sides).

Frames are split into ``isolated`` (every side of the square clear of anything as dark as
it, judged from the image at the reference corners: :func:`frame_class`) and ``clutter``.

The square has no distinguishable corners, so the error of a frame is taken over the best of
the 4 cyclic labellings. A result more than ``--wrong-px`` from the reference is counted as
wrong, not as found. The nominal camera of the image size is used (``vision.nominal``): the
corners do not depend on it.

Each table is given per split (``eval.mire2``): ``development`` (frames 1-250: the finder's
parameters are chosen there) and ``validation`` (frames 251-501: reported, never tuned on).

    python scripts/vision_real.py [--step 1] [--reference dots|visp] [--split development|validation]
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import cv2
import numpy as np

from sensiservo.eval.data import DataMissing
from sensiservo.eval.metrics import cyclic_corner_offsets
from sensiservo.eval.mire2 import frame_class, mire2, split_of
from sensiservo.vision.extract import extract
from sensiservo.vision.nominal import nominal_camera

REFS = {
    "dots": Path(__file__).resolve().parents[1] / "tests" / "data" / "mire2_corners.json",
    "visp": Path(__file__).resolve().parents[1] / "tests" / "data" / "mire2_visp_corners.json",
}
REF = REFS["dots"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--step", type=int, default=1, help="every n-th frame")
    ap.add_argument("--wrong-px", type=float, default=3.0)
    ap.add_argument("--reference", choices=sorted(REFS), default="dots", help="the reference corners measured against")
    ap.add_argument("--split", choices=("development", "validation"), help="only this split's frames")
    a = ap.parse_args()
    try:
        data = mire2()
    except DataMissing as e:
        raise SystemExit(str(e)) from None
    ref = json.loads(REFS[a.reference].read_text())["frames"]
    # the frame classes are always judged at the dot reference's corners (it exists in clutter
    # frames too), so both references split the frames alike
    dots = json.loads(REFS["dots"].read_text())["frames"]
    outcome: dict[tuple[str, str], collections.Counter] = collections.defaultdict(collections.Counter)
    errs: dict[tuple[str, str], list] = collections.defaultdict(list)
    offs: dict[tuple[str, str], list] = collections.defaultdict(list)  # finder - reference, (4, 2) a frame
    for key, corners in sorted(ref.items()):
        if corners is None or int(key) % a.step:
            continue
        split = split_of(key)
        if a.split and split != a.split:
            continue
        g = cv2.imread(str(data / f"image.{key}.pgm"), cv2.IMREAD_GRAYSCALE)
        r = np.asarray(corners)
        ex = extract(g, nominal_camera(g.shape[1], g.shape[0]))
        cls = frame_class(g, np.asarray(dots[key]) if dots.get(key) is not None else r)
        if not ex.found:
            res = ex.reason.split(":")[0]
        else:
            d = cyclic_corner_offsets(ex.corners_px, r)
            e = np.linalg.norm(d, axis=1)
            res = "wrong" if e.max() > a.wrong_px else "found"
        for group in ((split, "all"), (split, cls), ("all", "all"), ("all", cls)):
            outcome[group][res] += 1
            if res == "found":
                errs[group].append(e)
                offs[group].append(d)
    for split in ("development", "validation", "all"):
        for cls in ("all", "isolated", "clutter"):
            o = +outcome[split, cls]
            n = sum(o.values())
            if not n:
                continue
            print(f"mire-2 {split}, {cls}: {n} frames with a {a.reference} reference; " + ", ".join(f"{k} {v} ({v / n:.0%})" for k, v in o.most_common()))
            if errs[split, cls]:
                e = np.concatenate(errs[split, cls])
                print(f"  corner error vs reference (found frames): median {np.median(e):.3f} px, p90 {np.percentile(e, 90):.3f} px, max {e.max():.3f} px")
                m = np.mean(offs[split, cls], axis=0)
                print("  mean offset finder - reference (dx, dy) per reference corner: " + ", ".join(f"({x:+.2f}, {y:+.2f})" for x, y in m))

if __name__ == "__main__":
    main()
