"""Detection rate and corner accuracy of ``vision.extract`` on ViSP's real ``mire-2`` sequence
(Debian package visp-images-data), against the independent reference corners of
``tests/data/mire2_corners.json`` (scripts/mire2_reference.py: a homography from the dots).

The square has no distinguishable corners, so the error of a frame is taken over the best of
the 4 cyclic labellings. A result more than ``--wrong-px`` from the reference is counted as
wrong, not as found. The nominal camera of the image size is used (``vision.nominal``): the
corners do not depend on it.

    python scripts/vision_real.py [--step 1]
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import cv2
import numpy as np

from sensiservo.vision.extract import extract
from sensiservo.vision.nominal import nominal_camera

DATA = Path("/usr/share/visp-images-data/ViSP-images/mire-2")
REF = Path(__file__).resolve().parents[1] / "tests" / "data" / "mire2_corners.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--step", type=int, default=1, help="every n-th frame")
    ap.add_argument("--wrong-px", type=float, default=3.0)
    a = ap.parse_args()
    if not DATA.is_dir():
        raise SystemExit(f"{DATA} is missing: apt-get install visp-images-data")
    ref = json.loads(REF.read_text())["frames"]
    outcome: collections.Counter = collections.Counter()
    errs = []
    for key, corners in sorted(ref.items()):
        if corners is None or int(key) % a.step:
            continue
        g = cv2.imread(str(DATA / f"image.{key}.pgm"), cv2.IMREAD_GRAYSCALE)
        ex = extract(g, nominal_camera(g.shape[1], g.shape[0]))
        if not ex.found:
            outcome[ex.reason.split(":")[0]] += 1
            continue
        r = np.asarray(corners)
        e = min((np.linalg.norm(np.roll(ex.corners_px, -k, axis=0) - r, axis=1) for k in range(4)), key=np.max)
        if e.max() > a.wrong_px:
            outcome["wrong"] += 1
            continue
        outcome["found"] += 1
        errs.append(e)
    n = sum(outcome.values())
    print(f"mire-2: {n} frames with a reference; " + ", ".join(f"{k} {v} ({v / n:.0%})" for k, v in outcome.most_common()))
    if errs:
        e = np.concatenate(errs)
        print(f"corner error vs reference (found frames): median {np.median(e):.3f} px, p90 {np.percentile(e, 90):.3f} px, max {e.max():.3f} px")


if __name__ == "__main__":
    main()
