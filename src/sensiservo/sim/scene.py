"""The feature-level world: a planar rectangle target and exact projection of its features.

Frames: the *target frame* has its origin at the rectangle's centre, x to the right, y down
(so the corner order A, B, C, D is clockwise from the top-left in the image, as in the
paper's Fig. 4) and z into the board. A camera pose ``T_tc`` (``SE3``) is the camera frame
expressed in the target frame; a camera at ``SE3.Trans(0, 0, -d)`` looks straight at the
target from distance ``d``.

>>> from spatialmath import SE3
>>> target = RectangleTarget()
>>> fs = target.features(SE3.Trans(0, 0, -0.48))
>>> fs.points.round(4).tolist()[0]          # corner A
[-0.3411, -0.2083]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from spatialmath import SE3

from ..control.depth import DepthEstimate
from ..features import RECTANGLE_AREAS, FeatureSet, line_depths
from ..features.poses import pose_matrix
from ..features.target import TARGET_HEIGHT_M, TARGET_WIDTH_M
from ..vision.markers import marker_cells

__all__ = ["RectangleTarget", "MarkerTarget", "offset_pose", "pose_error_mm_deg", "POSE_ERROR_KEYS", "PAPER_DESIRED_CORNERS"]

# the components of :func:`pose_error_mm_deg`, as every table, log and results file names them
POSE_ERROR_KEYS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")

# Table II of the paper: desired corners A, B, C, D on the normalized plane.
PAPER_DESIRED_CORNERS = np.array([[-0.3188, -0.1846], [0.3608, -0.1958], [0.3689, 0.2189], [-0.3148, 0.2338]])


@dataclass(frozen=True)
class RectangleTarget:
    """A ``width`` x ``height`` (m) rectangle; default 327.5 x 200 mm, the size the paper's
    Tables I-II imply at the 480 mm desired distance (docs/errata.md#rectangle-size)."""

    width: float = TARGET_WIDTH_M
    height: float = TARGET_HEIGHT_M
    areas: tuple[tuple[int, int, int], ...] = RECTANGLE_AREAS

    def __post_init__(self) -> None:
        if not (self.width > 0 and self.height > 0):
            raise ValueError("RectangleTarget: width and height must be > 0")

    def corners(self) -> np.ndarray:
        """Corners A, B, C, D in the target frame, (4, 3)."""
        w, h = self.width / 2, self.height / 2
        return np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]])

    def corners_camera(self, T_tc: SE3 | np.ndarray) -> np.ndarray:
        """Corners in the camera frame, (4, 3): ``R^T (P - t)`` for ``T_tc = (R, t)`` (an ``SE3``
        or its 4 x 4 matrix)."""
        A = pose_matrix(T_tc)
        return (self.corners() - A[:3, 3]) @ A[:3, :3]

    def features(self, T_tc: SE3) -> FeatureSet:
        """Exact features seen from camera pose ``T_tc``; raises ``ValueError`` if a corner is behind the camera."""
        P = self.corners_camera(T_tc)
        if np.any(P[:, 2] <= 0):
            raise ValueError("a target corner is behind the camera")
        return FeatureSet.from_corners(P[:, :2] / P[:, 2:3], areas=self.areas)

    def depths(self, T_tc: SE3) -> DepthEstimate:
        """True depths: corners, each edge's foot point and its ``lambda_theta``."""
        P = self.corners_camera(T_tc)
        fs = self.features(T_tc)
        Q = np.roll(P, -1, axis=0)
        z0, lt = line_depths(fs.lines, P, (Q - P) / np.linalg.norm(Q - P, axis=1, keepdims=True))
        return DepthEstimate(P[:, 2].copy(), z0, lt)


@dataclass(frozen=True)
class MarkerTarget(RectangleTarget):
    """A square fiducial marker (``vision.markers``) of side ``width`` = ``height`` (m), drawn
    dark on the board: its corners top-left, top-right, bottom-right, bottom-left as printed
    are A, B, C, D, so the features and every law are those of a square rectangle target; the
    image sensor finds it with the marker detector, which knows which corner is which at any
    rotation.

    >>> MarkerTarget.square(0.2, "tag36h11", 5).corners()[0].tolist()
    [-0.1, -0.1, 0.0]
    """

    family: str = "tag36h11"
    marker_id: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.width != self.height:
            raise ValueError(f"MarkerTarget: a marker is square, got {self.width} x {self.height} m")
        self.cells()  # an unknown family or id fails here, not at the first frame

    @classmethod
    def square(cls, side_m: float, family: str = "tag36h11", marker_id: int = 0) -> "MarkerTarget":
        return cls(side_m, side_m, family=family, marker_id=marker_id)

    def cells(self) -> np.ndarray:
        """The marker's cells with its border, True = dark, row 0 at the top (target y down)."""

        return marker_cells(self.family, self.marker_id)


def offset_pose(T_desired: SE3, offset_mm_deg) -> SE3:
    """Camera pose from an offset ``[dx, dy, dz, rx, ry, rz]`` expressed in the desired camera
    frame: translation in mm, rotation as a rotation vector in degrees."""
    o = np.asarray(offset_mm_deg, dtype=float)
    if o.shape != (6,) or not np.all(np.isfinite(o)):
        raise ValueError("offset_mm_deg must be 6 finite numbers [dx, dy, dz (mm), rx, ry, rz (deg)]")
    return T_desired * SE3.Rt(SE3.EulerVec(np.radians(o[3:])).R, o[:3] * 1e-3)


def pose_error_mm_deg(T_desired: SE3, T: SE3) -> np.ndarray:
    """``[x, y, z (mm), rx, ry, rz (deg)]`` of ``T`` in the frame of ``T_desired`` (rotation vector)."""
    E = T_desired.inv() * T
    theta, axis = E.angvec()
    return np.concatenate([1e3 * E.t, np.degrees(theta * np.asarray(axis, float))])
