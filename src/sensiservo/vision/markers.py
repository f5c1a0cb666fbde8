"""Fiducial markers: ArUco and AprilTag detection with sub-pixel corners (docs/vision.md#markers).

A marker is a square of ``n x n`` black and white cells inside a one-cell black border; its
corners in the printed order (top-left, top-right, bottom-right, bottom-left) fix its
orientation, which a plain rectangle cannot (it looks the same after a half turn).

Detection and decoding are OpenCV's (``cv2.aruco.ArucoDetector``). OpenCV's corners are not
sub-pixel accurate (docs/vision.md#markers measures them): with the default settings they sit
about half a pixel inside the marker. Here they only seed a line fit of the marker's four outer
edges (:func:`sensiservo.vision.refine.refine`: derivative-centroid edge points on profiles
across each edge, undistorted, a straight line per edge on the normalized plane, the corners
the intersections of adjacent lines), which is unbiased for any symmetric blur and follows the
lens distortion when the camera is given. A marker whose edges do not fit (too little support
or contrast, not straight) is dropped: a decoded pattern without four straight contrasted
edges is not a marker.

>>> import numpy as np, cv2
>>> img = np.full((240, 240), 255, np.uint8)
>>> img[40:200, 40:200] = cv2.aruco.generateImageMarker(dictionary("tag36h11"), 7, 160)
>>> [(m.family, m.id, m.corners_px.round(1).tolist()) for m in detect_markers(img, "tag36h11")]
[('tag36h11', 7, [[39.5, 39.5], [199.5, 39.5], [199.5, 199.5], [39.5, 199.5]])]
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .camera import Camera
from .gray import to_gray
from .refine import RefineParams, refine

__all__ = ["FAMILIES", "MarkerError", "Marker", "dictionary", "marker_count", "marker_cells", "detect_markers", "to_json_dict"]

# Family names (AprilTag's own names for its families, OpenCV's without the DICT_ prefix for ArUco's).
FAMILIES: dict[str, int] = {
    **{f"{n}x{n}_{k}": getattr(cv2.aruco, f"DICT_{n}X{n}_{k}") for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)},
    "aruco_original": cv2.aruco.DICT_ARUCO_ORIGINAL,
    "aruco_mip_36h12": cv2.aruco.DICT_ARUCO_MIP_36h12,
    "tag16h5": cv2.aruco.DICT_APRILTAG_16h5,
    "tag25h9": cv2.aruco.DICT_APRILTAG_25h9,
    "tag36h10": cv2.aruco.DICT_APRILTAG_36h10,
    "tag36h11": cv2.aruco.DICT_APRILTAG_36h11,
}


class MarkerError(ValueError):
    """A bad family name or marker id."""


@dataclass(frozen=True)
class Marker:
    """A detected marker: ``corners_px`` (4, 2) distorted pixels, top-left, top-right,
    bottom-right, bottom-left of the marker as printed (its outer black border)."""

    family: str
    id: int
    corners_px: np.ndarray


def _check_family(family: str) -> str:
    if family not in FAMILIES:
        raise MarkerError(f"unknown marker family {family!r}; choose from {', '.join(FAMILIES)}")
    return family


@lru_cache(maxsize=None)
def dictionary(family: str) -> cv2.aruco.Dictionary:
    """OpenCV's dictionary of ``family``; :class:`MarkerError` listing the families if unknown."""
    return cv2.aruco.getPredefinedDictionary(FAMILIES[_check_family(family)])


def marker_count(family: str) -> int:
    """Number of markers (ids 0 .. count-1) in ``family``."""
    return int(dictionary(family).bytesList.shape[0])


def marker_cells(family: str, marker_id: int) -> np.ndarray:
    """The marker's cells with its border, ``(n + 2, n + 2)`` bool, True = black, row 0 at the top.

    >>> c = marker_cells("4x4_50", 0)
    >>> c.shape, bool(c[0].all() and c[-1].all() and c[:, 0].all() and c[:, -1].all())   # 4 x 4 bits in a black border
    ((6, 6), True)
    """
    n = marker_count(family)
    if int(marker_id) != marker_id or not (0 <= marker_id < n):
        raise MarkerError(f"marker id {marker_id!r} is not in {family} (ids 0-{n - 1})")
    d = dictionary(family)
    side = d.markerSize + 2
    return cv2.aruco.generateImageMarker(d, int(marker_id), side, borderBits=1) < 128


@lru_cache(maxsize=None)
def _detector(family: str) -> cv2.aruco.ArucoDetector:
    p = cv2.aruco.DetectorParameters()
    # No OpenCV refinement: the edge-line fit below replaces it (docs/vision.md#markers).
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    return cv2.aruco.ArucoDetector(dictionary(family), p)


def _refine_params(corners_px: np.ndarray, cells: int) -> RefineParams:
    """Profiles no longer than the border cell is wide: further in, the inner white cells would
    be taken for the edge's inside."""
    side = float(np.min(np.linalg.norm(corners_px - np.roll(corners_px, -1, axis=0), axis=1)))
    cell = side / cells
    W = float(np.clip(0.9 * cell, 2.0, 8.0))
    return RefineParams(profile_halfwidth_px=W, centroid_halfwidth_px=min(4.0, W / 2), corner_margin_px=min(12.0, cell), min_side_px=2.0 * cells)


def detect_markers(image: np.ndarray, family: str = "tag36h11", camera: Camera | None = None) -> list[Marker]:
    """The markers of ``family`` in ``image`` (grey, BGR or BGRA uint8), sorted by id.

    ``camera``: its distortion is followed by the edge fit (edges are straight on the
    normalized plane, not in the image); None: a distortion-free camera of the image's size.
    """
    gray = to_gray(image)
    det = _detector(_check_family(family))
    cam = camera or Camera(1000.0, 1000.0, (gray.shape[1] - 1) / 2, (gray.shape[0] - 1) / 2, gray.shape[1], gray.shape[0])
    if (cam.width, cam.height) != (gray.shape[1], gray.shape[0]):
        raise ValueError(f"detect_markers: the image is {gray.shape[1]}x{gray.shape[0]} px but the camera is {cam.width}x{cam.height}")
    corners, ids, _ = det.detectMarkers(gray)
    if ids is None:
        return []
    gray_f = gray.astype(np.float32)
    cells = dictionary(family).markerSize + 2
    out = []
    for c, i in zip(corners, ids.ravel()):
        c0 = np.asarray(c, dtype=float).reshape(4, 2)
        r = refine(gray_f, cam, c0, _refine_params(c0, cells), ransac=True)
        if r.ok:
            out.append(Marker(family, int(i), cam.project(r.corners_xy)))
    return sorted(out, key=lambda m: m.id)


def to_json_dict(markers: list[Marker]) -> dict:
    """The ``sensiservo markers --json`` contract: ``{"markers": [{"family", "id", "corners_px"}]}``."""
    return {"markers": [{"family": m.family, "id": m.id, "corners_px": np.asarray(m.corners_px, float).round(3).tolist()} for m in markers]}
