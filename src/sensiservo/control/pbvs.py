"""Position-based visual servoing (PBVS), the ``s = (c*t_c, theta u)`` variant.

Chaumette, F. and Hutchinson, S., "Visual servo control, Part I: Basic approaches", IEEE
Robotics & Automation Magazine 13(4), 2006, §"Position-based visual servo": with
``s = (c*t_c, theta u)``, ``s* = 0`` and ``R = c*R_c``, the interaction matrix is block
diagonal (``L_v = R`` for the translation, ``L_theta_u`` with ``L_theta_u theta u = theta u``
for the rotation) and the control is::

    v_c = -lambda R^T c*t_c          w_c = -lambda theta u

It decouples translation from rotation and makes the camera centre move along a straight
line in the desired frame (``d(c*t_c)/dt = R v_c = -lambda c*t_c``).

Frames (all right-handed, x right, y down, z forward for cameras):

- target frame ``t``: the rectangle's centre, x right, y down, z into the board; corners
  A, B, C, D at ``(-w/2, -h/2, 0)``, ``(w/2, -h/2, 0)``, ``(w/2, h/2, 0)``, ``(-w/2, h/2, 0)``
  (as ``sim.RectangleTarget``);
- current camera ``c`` and desired camera ``c*``;
- ``cT_t`` (what ``solvePnP`` returns): the target frame expressed in the camera frame,
  ``X_c = cR_t X_t + ct_t``;
- ``c*T_c = c*T_t (cT_t)^-1``: the current camera expressed in the desired one
  (``X_c* = c*R_c X_c + c*t_c``).
"""

from __future__ import annotations

import cv2
import numpy as np
from spatialmath import SE3

from ..features import FeatureError, FeatureSet
from ..features.target import TARGET_HEIGHT_M, TARGET_WIDTH_M
from .base import ServoLaw, StepDiagnostics
from .depth import DepthEstimate
from .errors import ServoInputError
from .limits import StepLimits, Thresholds
from .rotation import theta_u

__all__ = ["PBVS"]


class PBVS(ServoLaw):
    """Position-based VS (Chaumette & Hutchinson 2006, Part I), ``s = (c*t_c, theta u)``.

    Each step estimates the target pose in the current camera and in the desired camera with
    ``cv2.solvePnPGeneric(..., flags=cv2.SOLVEPNP_IPPE)`` (infinitesimal plane-based pose,
    Collins & Bartoli 2014: made for a planar model with >= 4 points, exact for exact points;
    it returns both solutions of the planar ambiguity and we keep the one with the smaller
    reprojection error), polished by ``cv2.solvePnPRefineLM`` (see :meth:`target_pose_rt`
    for why, and for the SQPNP fallback), on the normalized points (camera matrix =
    identity, no distortion), with the known ``target_width`` x ``target_height`` (m)
    rectangle model. The desired pose is computed once per desired ``FeatureSet`` and cached.

    With ``c*T_c = c*T_t (cT_t)^-1``, ``e = (c*t_c, theta u(c*R_c))`` and the step is
    ``v = -gain_translation c*R_c^T c*t_c``, ``w = -gain_rotation theta u`` (gains are
    ``lambda T_c`` per step). The points must be the rectangle's corners A, B, C, D in order;
    a ``DepthEstimate`` is not used (the model gives the depths) and is ignored, unchecked.

    Diagnostics: ``errors["point"]`` = max |image point error|, ``errors["angle"]`` =
    ``|theta u|`` (rad; the base's max line-angle error is kept as ``"line_angle"``),
    ``errors["translation_m"]`` = ``|c*t_c|``; ``parts`` holds ``v``, ``w``, ``c*t_c``,
    ``theta_u``; ``notes`` flags an ambiguous IPPE choice.
    Converged: ``|theta u| < thresholds.angle`` and max point error ``< thresholds.point``.
    """

    name = "pbvs"
    needs_lines = False
    uses_depth = False
    # IPPE's two solutions with reprojection errors closer than this factor are ambiguous:
    # noise could flip the choice, and the two poses differ by a reflection about the line of sight.
    AMBIGUITY_RATIO = 2.0

    def __init__(
        self,
        target_width: float = TARGET_WIDTH_M,
        target_height: float = TARGET_HEIGHT_M,
        gain_rotation: float = 0.6,
        gain_translation: float = 0.5,
        thresholds: Thresholds | None = None,
        limits: StepLimits | None = StepLimits(),
    ):
        super().__init__(gain_rotation, gain_translation, thresholds, limits)
        if not (target_width > 0 and target_height > 0):
            raise ValueError("PBVS: target_width and target_height must be > 0")
        self.target_width = float(target_width)
        self.target_height = float(target_height)
        w, h = self.target_width / 2, self.target_height / 2
        self.model = np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]])
        self._desired_key: bytes | None = None
        self._desired_pose: tuple[np.ndarray, np.ndarray] | None = None

    # -- pose estimation --------------------------------------------------------------------
    def _rms(self, rvec: np.ndarray, tvec: np.ndarray, pts: np.ndarray) -> float:
        R, _ = cv2.Rodrigues(rvec)
        P = self.model @ R.T + np.asarray(tvec, dtype=float).ravel()
        with np.errstate(divide="ignore", invalid="ignore"):
            r = P[:, :2] / P[:, 2:3] - pts
        return float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) if np.all(P[:, 2] > 0) else np.inf

    def target_pose_rt(self, features: FeatureSet, notes: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(cR_t, ct_t)``: the target frame in the camera frame from the 4 corners.

        IPPE gives both planar solutions; the one with the smaller reprojection error is
        polished by ``cv2.solvePnPRefineLM``. Why the polish: OpenCV 5.1's IPPE loses
        precision where its two solutions merge (plane perpendicular to the line of sight to
        the target centre -- the desired view itself, and every pure rotation about the camera
        centre from it): 3e-8 rad instead of 1e-13. Why the fallback to ``SOLVEPNP_SQPNP``:
        at some such poses IPPE returns NaN (e.g. ``offset_pose(SE3.Trans(0, 0, -0.48),
        [10, 0, 0, 6, -4, 9])``).
        """
        pts = np.ascontiguousarray(np.asarray(features.points, dtype=np.float64).reshape(-1, 2))
        if pts.shape != (4, 2):
            raise ServoInputError(f"{self.name} needs the 4 rectangle corners A, B, C, D, got {len(pts)} points")
        if not np.all(np.isfinite(pts)):
            raise ServoInputError(f"{self.name}: non-finite image points")
        K = np.eye(3)
        sols = []
        try:
            for flag in (cv2.SOLVEPNP_IPPE, cv2.SOLVEPNP_SQPNP):
                n, rvecs, tvecs, _ = cv2.solvePnPGeneric(self.model, pts, K, None, flags=flag)
                sols = [(np.asarray(r, float).reshape(3, 1), np.asarray(t, float).reshape(3, 1)) for r, t in zip(rvecs[:n], tvecs[:n])]
                sols = [(r, t) for r, t in sols if np.all(np.isfinite(r)) and np.all(np.isfinite(t))]
                if sols:
                    break
                if notes is not None:
                    notes.append("pbvs: IPPE returned no finite pose; used SQPNP")
        except cv2.error as e:
            raise ServoInputError(f"{self.name}: solvePnP failed: {e}") from None
        if not sols:
            raise ServoInputError(f"{self.name}: solvePnP found no pose")
        rms = np.array([self._rms(r, t, pts) for r, t in sols])
        order = np.argsort(rms)
        rvec, tvec = sols[int(order[0])]
        try:
            r2, t2 = cv2.solvePnPRefineLM(self.model, pts, K, None, rvec.copy(), tvec.copy())
            if np.all(np.isfinite(r2)) and np.all(np.isfinite(t2)) and self._rms(r2, t2, pts) <= rms[order[0]]:
                rvec, tvec = r2, t2
        except cv2.error:
            pass  # keep the unrefined solution
        R, _ = cv2.Rodrigues(rvec)
        t = np.asarray(tvec, dtype=float).ravel()
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise ServoInputError(f"{self.name}: solvePnP returned a non-finite pose")
        if np.any((self.model @ R.T + t)[:, 2] <= 0):
            raise ServoInputError(f"{self.name}: the estimated pose puts a corner behind the camera")
        if notes is not None and len(order) > 1 and rms[order[1]] < self.AMBIGUITY_RATIO * rms[order[0]] + 1e-12:
            other, _ = cv2.Rodrigues(sols[int(order[1])][0])
            gap = float(np.linalg.norm(theta_u(R.T @ other)))
            if gap > 1e-6:  # where the two solutions merge they are the same pose: no ambiguity
                notes.append(f"pbvs: IPPE ambiguity, reprojection RMS {rms[order[0]]:.3g} vs {rms[order[1]]:.3g}, poses {np.degrees(gap):.2f} deg apart")
        return R, t

    def relative_pose(self, current: FeatureSet, desired: FeatureSet, notes: list[str] | None = None) -> SE3:
        """``c*T_c``: the current camera frame expressed in the desired camera frame."""
        key = np.asarray(desired.points, dtype=float).tobytes()
        if self._desired_key != key:
            self._desired_pose = self.target_pose_rt(desired, notes)
            self._desired_key = key
        Rd, td = self._desired_pose
        Rc, tc = self.target_pose_rt(current, notes)
        R = Rd @ Rc.T  # c*R_c = c*R_t (cR_t)^T
        t = td - R @ tc  # c*t_c = c*t_t - c*R_c ct_t
        # Re-orthonormalise: SE3 checks orthonormality, and the product of two Rodrigues
        # matrices is orthonormal only to rounding.
        U, _, Vt = np.linalg.svd(R)
        return SE3.Rt(U @ Vt, t, check=False)

    # -- the law ----------------------------------------------------------------------------
    def validate(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> None:
        super().validate(current, desired, depth)
        if current.n_points != 4:
            raise ServoInputError(f"{self.name} needs the 4 rectangle corners, got {current.n_points} points")

    def _command(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None, err: FeatureError, diag: StepDiagnostics) -> np.ndarray:
        T = self.relative_pose(current, desired, diag.notes)
        R, t = T.R, T.t
        tu = theta_u(R)
        v = -self.gain_translation * (R.T @ t)
        w = -self.gain_rotation * tu
        diag.errors["line_angle"] = diag.errors.get("angle", 0.0)
        diag.errors["angle"] = float(np.linalg.norm(tu))
        diag.errors["translation_m"] = float(np.linalg.norm(t))
        diag.parts.update({"v": v, "w": w, "cstar_t_c": t, "theta_u": tu})
        diag.gain_rotation = self.gain_rotation
        return np.concatenate([v, w])

    def is_converged(self, err: FeatureError, diag: StepDiagnostics) -> bool:
        point = float(np.max(np.abs(err.points))) if err.points.size else 0.0
        return diag.errors["angle"] < self.thresholds.angle and point < self.thresholds.point
