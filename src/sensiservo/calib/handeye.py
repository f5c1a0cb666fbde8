"""Eye-in-hand calibration: the camera pose in the flange frame ``T_ec`` (the paper's M_ex,
eq. 36) from flange poses in the robot base frame and pattern poses in the camera frame.

Every pair of views ``(i, j)`` gives a flange motion ``A = T_be_i^-1 T_be_j`` and a camera motion
``B = T_cp_i T_cp_j^-1``, and ``A X = X B`` with ``X = T_ec``. ``cv2.calibrateHandEye`` solves it
five ways (Tsai-Lenz, Park-Martin, Horaud, Andreff, Daniilidis); each solution is scored by

- its ``A X = X B`` residual over all pairs: rotation (deg) and translation (mm), RMS;
- the board spread: the pattern, carried into the base frame through each view's chain
  ``T_be_i X T_cp_i``, must not move (it is fixed to the world); the RMS distance (mm) of the
  pattern's outline corners from their mean over the views. It weighs rotation and translation
  errors as they move the board, so the recommendation is the method with the smallest (the
  first of Tsai, Park, Horaud, Andreff, Daniilidis within 1 % of it).

The motions themselves are checked first: rotations that are all small, or whose axes are all
nearly parallel, leave the translation (and a rotation about the common axis) undetermined.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from spatialmath import SE3

from .errors import CalibrationError

__all__ = ["HAND_EYE_METHODS", "HandEyeSolution", "HandEyeResult", "MotionSpread", "motion_spread", "solve_hand_eye"]

HAND_EYE_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
MIN_POSES = 3  # two motions with non-parallel rotation axes are the minimum
# below these the motions do not determine the hand-eye well (Tsai & Lenz 1989, §V: the error
# falls with the angle between the rotation axes and with the rotation angles)
MIN_ROTATION_DEG = 10.0
MIN_AXIS_SPREAD_DEG = 20.0


@dataclass(frozen=True)
class MotionSpread:
    """The flange motions between views: the largest rotation angle (deg) and the largest
    angle (deg, 0-90) between the rotation axes of two motions that rotate at least 2 deg."""

    n_poses: int
    max_rotation_deg: float
    axis_spread_deg: float

    def warnings(self) -> list[str]:
        out = []
        if self.max_rotation_deg < MIN_ROTATION_DEG:
            out.append(f"the flange rotates at most {self.max_rotation_deg:.1f} deg between views (want > {MIN_ROTATION_DEG:g}): rotate the wrist more between poses, or the hand-eye translation is poorly determined")
        elif self.axis_spread_deg < MIN_AXIS_SPREAD_DEG:
            out.append(f"the rotation axes of the motions are within {self.axis_spread_deg:.1f} deg of parallel (want > {MIN_AXIS_SPREAD_DEG:g}): rotate about different axes (tilt the camera both ways, and roll it)")
        return out


def motion_spread(T_be: list[SE3]) -> MotionSpread:
    """The :class:`MotionSpread` of all pairs of flange poses.

    >>> poses = [SE3(), SE3.Rx(30, 'deg'), SE3.Ry(30, 'deg')]
    >>> s = motion_spread(poses); round(s.max_rotation_deg, 3), round(s.axis_spread_deg, 1)
    (42.181, 90.0)
    """
    R = np.array([T.R for T in T_be])
    i, j = np.triu_indices(len(R), 1)
    rv = Rotation.from_matrix(np.einsum("nki,nkj->nij", R[i], R[j])).as_rotvec()  # R_i^T R_j
    ang = np.linalg.norm(rv, axis=1)
    max_rot = float(np.degrees(ang.max())) if len(ang) else 0.0
    axes = rv[ang > np.radians(2.0)]
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True) if len(axes) else axes
    spread = 0.0
    if len(axes) > 1:
        c = np.clip(np.abs(axes @ axes.T), 0.0, 1.0)
        spread = float(np.degrees(np.arccos(c.min())))
    return MotionSpread(len(T_be), max_rot, spread)


@dataclass(frozen=True)
class HandEyeSolution:
    method: str
    T_ec: SE3
    rotation_residual_deg: float
    translation_residual_mm: float
    board_spread_mm: float

    def to_json(self) -> dict:
        return {
            "method": self.method,
            "hand_eye_pose_mm_deg": pose_mm_deg(self.T_ec),
            "rotation_residual_deg": self.rotation_residual_deg,
            "translation_residual_mm": self.translation_residual_mm,
            "board_spread_mm": self.board_spread_mm,
        }


@dataclass
class HandEyeResult:
    solutions: list[HandEyeSolution]
    recommended: str
    spread: MotionSpread
    warnings: list[str] = field(default_factory=list)

    @property
    def best(self) -> HandEyeSolution:
        return next(s for s in self.solutions if s.method == self.recommended)

    def to_json(self) -> dict:
        return {
            "recommended": self.recommended,
            "hand_eye_pose_mm_deg": pose_mm_deg(self.best.T_ec),
            "methods": [s.to_json() for s in self.solutions],
            "n_poses": self.spread.n_poses,
            "max_rotation_deg": self.spread.max_rotation_deg,
            "axis_spread_deg": self.spread.axis_spread_deg,
            "warnings": self.warnings,
        }


def pose_mm_deg(T: SE3) -> list[float]:
    """``[x, y, z (mm), rx, ry, rz (rotation vector, deg)]`` of a pose (the scenario convention)."""
    return [float(v) for v in np.concatenate([T.t * 1e3, np.degrees(Rotation.from_matrix(T.R).as_rotvec())])]


def _residuals(X: SE3, T_be: list[SE3], T_cp: list[SE3], outline: np.ndarray) -> tuple[float, float, float]:
    Xm = X.A
    Be = np.array([T.A for T in T_be])
    Cp = np.array([T.A for T in T_cp])
    i, j = np.triu_indices(len(Be), 1)
    A = np.linalg.inv(Be[i]) @ Be[j]
    B = Cp[i] @ np.linalg.inv(Cp[j])
    D = np.linalg.inv(A @ Xm) @ (Xm @ B)  # identity when A X = X B
    rot = np.linalg.norm(Rotation.from_matrix(D[:, :3, :3]).as_rotvec(), axis=1)
    trans = np.linalg.norm(D[:, :3, 3], axis=1)
    chain = Be @ Xm @ Cp  # the pattern in the base frame, once per view
    P = np.einsum("nij,kj->nki", chain[:, :3, :3], outline) + chain[:, None, :3, 3]
    spread = np.sqrt(np.mean(np.sum((P - P.mean(axis=0)) ** 2, axis=2)))
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    return float(np.degrees(rms(rot))), 1e3 * rms(trans), 1e3 * float(spread)


def solve_hand_eye(T_be: list[SE3], T_cp: list[SE3], outline: np.ndarray | None = None, methods=tuple(HAND_EYE_METHODS)) -> HandEyeResult:
    """Solve ``T_ec`` from flange poses ``T_be`` (base frame) and pattern poses ``T_cp`` (camera
    frame), one of each per view, with every method of ``methods``. ``outline``: (N, 3) pattern
    points (m) for the board spread (default: a 0.2 m square at the pattern origin). Raises
    :class:`CalibrationError` with fewer than :data:`MIN_POSES` views or mismatched lists."""
    if len(T_be) != len(T_cp):
        raise CalibrationError(f"{len(T_be)} flange poses but {len(T_cp)} pattern poses: one of each per view")
    if len(T_be) < MIN_POSES:
        raise CalibrationError(f"{len(T_be)} view(s) with both a flange pose and a pattern pose; hand-eye calibration needs at least {MIN_POSES} (ideally 10+, with varied rotations)")
    unknown = [m for m in methods if m not in HAND_EYE_METHODS]
    if unknown:
        raise CalibrationError(f"unknown hand-eye method(s) {unknown}; choose from {', '.join(HAND_EYE_METHODS)}")
    outline = np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 0.2, 0], [0, 0.2, 0]], float) if outline is None else np.asarray(outline, float)
    spread = motion_spread(T_be)
    R_g = [T.R for T in T_be]
    t_g = [T.t.reshape(3, 1) for T in T_be]
    R_t = [T.R for T in T_cp]
    t_t = [T.t.reshape(3, 1) for T in T_cp]
    sols = []
    for m in methods:
        R, t = cv2.calibrateHandEye(R_g, t_g, R_t, t_t, method=HAND_EYE_METHODS[m])
        if R is None or not np.all(np.isfinite(R)) or not np.all(np.isfinite(t)):
            continue
        U, _, Vt = np.linalg.svd(R)
        X = SE3.Rt(U @ Vt, t.ravel())
        sols.append(HandEyeSolution(m, X, *_residuals(X, T_be, T_cp, outline)))
    if not sols:
        raise CalibrationError("every hand-eye method failed: the motions are degenerate (no rotation, or all about one axis)")
    # within 1 % of the smallest spread the methods are equally good: the first in
    # HAND_EYE_METHODS' order wins, so noise does not flip the recommendation
    least = min(s.board_spread_mm for s in sols)
    best = next(s for s in sols if s.board_spread_mm <= 1.01 * least + 1e-9)
    return HandEyeResult(sols, best.method, spread, spread.warnings())
