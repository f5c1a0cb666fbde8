"""Corner accuracy of the marker detector on rendered images (docs/vision.md#markers).

    python scripts/marker_accuracy.py [--poses 40] [--seed 2017] [--clutter-images 20]

A 200 mm marker of each family below, seen by the default camera from ``--poses`` random poses
(distance 0.5-1.4 m, any rotation about the optical axis, tilts up to 35 deg, the marker in
view), rendered by ``sim.render`` with the default settings (blur 0.8 px, noise 2 grey levels,
15 % illumination gradient). The corner error is the Euclidean distance between a detected
corner and the true projection of the marker's 3-D corner (``camera.project``), matched by
the corner's identity (top-left = A, ...), so a corner labelled wrongly counts as a large error.
Compared: ``vision.markers.detect_markers`` (edge-line fit) and OpenCV's ``ArucoDetector``
corners with each ``cornerRefinementMethod``, as they come and shifted by the pixel-centre
half pixel. Then false markers: detections on rendered boards with no marker (plain and
cluttered) and on uniform noise images.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np
from spatialmath import SE3

from sensiservo.sim.render import RenderSettings, render
from sensiservo.sim.scene import MarkerTarget, RectangleTarget
from sensiservo.vision import Camera
from sensiservo.vision.markers import FAMILIES, detect_markers, dictionary

CAM = Camera.Example()
FAMS = ("tag36h11", "tag25h9", "tag16h5", "4x4_50", "6x6_250")
MODES = {"none": cv2.aruco.CORNER_REFINE_NONE, "subpix": cv2.aruco.CORNER_REFINE_SUBPIX, "contour": cv2.aruco.CORNER_REFINE_CONTOUR, "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG}


def random_pose(rng, target) -> SE3:
    while True:
        d = rng.uniform(0.5, 1.4)
        T = SE3.Trans(rng.uniform(-0.15, 0.15) * d, rng.uniform(-0.1, 0.1) * d, -d) * SE3.Rz(rng.uniform(-np.pi, np.pi))
        T = T * SE3.Rx(np.radians(rng.uniform(-35, 35))) * SE3.Ry(np.radians(rng.uniform(-35, 35)))
        P = target.corners_camera(T)
        if np.all(P[:, 2] > 0) and CAM.in_image(CAM.project(P[:, :2] / P[:, 2:3]), 40).all():
            return T


def opencv_corners(img, family, mode):
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = MODES[mode]
    corners, ids, _ = cv2.aruco.ArucoDetector(dictionary(family), p).detectMarkers(img)
    return [] if ids is None else [(int(i), np.asarray(c, float).reshape(4, 2)) for c, i in zip(corners, ids.ravel())]


def stats(e):
    e = np.concatenate(e) if e else np.array([np.nan])
    return f"median {np.median(e):.3f}  p95 {np.percentile(e, 95):.3f}  max {np.max(e):.3f} px"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--poses", type=int, default=40)
    ap.add_argument("--seed", type=int, default=2017)
    ap.add_argument("--clutter-images", type=int, default=20)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    ours: list = []
    theirs = {(m, s): [] for m in MODES for s in (0.0, 0.5)}
    missed = {"ours": 0, **{m: 0 for m in MODES}}
    n = 0
    for family in FAMS:
        for k in range(a.poses):
            tgt = MarkerTarget.square(0.2, family, int(rng.integers(0, min(30, len(dictionary(family).bytesList)))))
            T = random_pose(rng, tgt)
            img = render(tgt, T, CAM, RenderSettings(), rng)
            P = tgt.corners_camera(T)
            truth = CAM.project(P[:, :2] / P[:, 2:3])
            n += 1
            found = [m for m in detect_markers(img, family, CAM) if m.id == tgt.marker_id]
            if found:
                ours.append(np.linalg.norm(found[0].corners_px - truth, axis=1))
            else:
                missed["ours"] += 1
            for mode in MODES:
                hit = [c for i, c in opencv_corners(img, family, mode) if i == tgt.marker_id]
                if not hit:
                    missed[mode] += 1
                    continue
                for s in (0.0, 0.5):  # as they come, and minus half a pixel (AprilTag puts pixel centres at +0.5)
                    theirs[(mode, s)].append(np.linalg.norm(hit[0] - s - truth, axis=1))
    print(f"{n} images ({len(FAMS)} families x {a.poses} poses), 4 corners each; corner error vs the true projection")
    print(f"  detect_markers (edge-line fit)      {stats(ours)}  missed {missed['ours']}")
    for mode in MODES:
        for s in (0.0, 0.5):
            print(f"  OpenCV {mode:<8} {'as is' if s == 0 else '-0.5 px':>8}         {stats(theirs[(mode, s)])}  missed {missed[mode]}")

    false = 0
    n_img = 0
    for k in range(a.clutter_images):
        T = random_pose(rng, RectangleTarget())
        for s in (RenderSettings(), RenderSettings(clutter=True, clutter_seed=k, shadow=0.3)):
            img = render(RectangleTarget(), T, CAM, s, rng)
            noise = rng.integers(0, 256, img.shape, dtype=np.uint8)
            for im in (img, noise):
                n_img += 1
                false += sum(len(detect_markers(im, f, CAM)) for f in FAMILIES)
    print(f"false markers: {false} in {n_img} images without a marker x {len(FAMILIES)} families (plain and cluttered boards, uniform noise)")


if __name__ == "__main__":
    main()
