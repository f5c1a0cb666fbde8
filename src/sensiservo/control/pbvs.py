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

import math

import cv2
import numpy as np
from spatialmath import SE3

from ..features import FeatureError, FeatureSet
from ..features.target import TARGET_HEIGHT_M, TARGET_WIDTH_M
from . import kernels
from .base import ServoLaw, StepDiagnostics
from .depth import DepthEstimate
from .errors import ServoInputError
from .limits import StepLimits, Thresholds
from .rotation import rotation_exp, theta_u

__all__ = ["PBVS", "polish_poses", "relative_poses", "pbvs_commands", "pbvs_converged"]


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
    def rms_errors(self, rvecs: np.ndarray, tvecs: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Reprojection RMS (normalized units) of ``k`` poses (rotation vectors ``rvecs (k, 3)``,
        ``tvecs (k, 3)``) against the corners ``pts (k, 4, 2)``; inf where a corner is behind."""
        out = np.empty(len(rvecs))
        kernels.reprojection_rms_batch(self.model, np.ascontiguousarray(pts, dtype=float), np.ascontiguousarray(rvecs, dtype=float).reshape(-1, 3),
                                       np.ascontiguousarray(tvecs, dtype=float).reshape(-1, 3), out)  # fmt: skip
        return out

    def target_pose_rt(self, features: FeatureSet, notes: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(cR_t, ct_t)``: the target frame in the camera frame from the 4 corners.

        IPPE gives both planar solutions; the one with the smaller reprojection error is
        polished by ``cv2.solvePnPRefineLM``, then by :func:`polish_poses` in float64. Why the
        polish: OpenCV 5.1's IPPE loses precision where its two solutions merge (plane
        perpendicular to the line of sight to the target centre -- the desired view itself, and
        every pure rotation about the camera centre from it): 3e-8 rad instead of 1e-13. Why
        the second: LM stops at a relative change of ``FLT_EPSILON``, which on noisy corners
        leaves ~1e-8 in the pose -- enough for two evaluations of the same view whose corners
        differ by rounding (the batched and the single-scene engines) to part by 1e-8. Why the fallback to ``SOLVEPNP_SQPNP``:
        at some such poses IPPE returns NaN (e.g. ``offset_pose(SE3.Trans(0, 0, -0.48),
        [10, 0, 0, 6, -4, 9])``).
        """
        return self.pose_from_points(np.ascontiguousarray(np.asarray(features.points, dtype=np.float64).reshape(-1, 2)), notes)

    def pose_from_points(self, pts: np.ndarray, notes: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`target_pose_rt` of the corners ``pts (4, 2)`` (C-contiguous float64): it is
        :meth:`opencv_poses`, :func:`polish_poses` and :meth:`pose_problems` on one view."""
        (R,), (t,), (problem,), (cands,) = self.opencv_poses(pts[None])
        if problem is not None:
            raise ServoInputError(problem)
        sols, rms = cands
        order = np.argsort(rms)
        if notes is not None and len(order) > 1 and rms[order[1]] < self.AMBIGUITY_RATIO * rms[order[0]] + 1e-12:
            other = rotation_exp(sols[order[1]][0][None])[0]
            gap = float(np.linalg.norm(theta_u(R.T @ other)))
            if gap > 1e-6:  # where the two solutions merge they are the same pose: no ambiguity
                notes.append(f"pbvs: IPPE ambiguity, reprojection RMS {rms[order[0]]:.3g} vs {rms[order[1]]:.3g}, poses {np.degrees(gap):.2f} deg apart")
        (R,), (t,) = polish_poses(self.model, pts[None], R[None], t[None])
        problem = self.pose_problems(R[None], t[None])[0]
        if problem is not None:
            raise ServoInputError(f"{self.name}: {problem}")
        return R, t

    def opencv_poses(self, pts: np.ndarray):
        """OpenCV's part of :meth:`pose_from_points` for ``k`` views ``pts (k, 4, 2)`` (the batched
        engine's, and the single step's with ``k = 1``): IPPE (SQPNP where it gives no finite
        pose) scene by scene, the solution of smaller reprojection error (:meth:`rms_errors`, all
        scenes at once), ``solvePnPRefineLM`` scene by scene, kept where it does not raise the
        error. Returns ``(R (k, 3, 3), t (k, 3), problem, candidates)``: ``problem[i]`` the
        :class:`ServoInputError` message of a view with no pose (its R, t are placeholders),
        ``candidates[i]`` the view's ``(solutions, their RMS)``; before the polish and the
        checks (:func:`polish_poses`, :meth:`pose_problems`)."""
        k = len(pts)
        K = np.eye(3)
        problem: list[str | None] = [None] * k
        sols: list[list] = [[] for _ in range(k)]
        for i in range(k):
            p = pts[i]
            if p.shape != (4, 2):
                problem[i] = f"{self.name} needs the 4 rectangle corners A, B, C, D, got {len(p)} points"
                continue
            if not math.isfinite(p.sum()):  # (a sum is finite iff every entry is: one call, not three)
                problem[i] = f"{self.name}: non-finite image points"
                continue
            try:
                for flag in (cv2.SOLVEPNP_IPPE, cv2.SOLVEPNP_SQPNP):
                    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(self.model, np.ascontiguousarray(p), K, None, flags=flag)
                    cand = [(np.asarray(r, float).ravel(), np.asarray(t, float).ravel()) for r, t in zip(rvecs[:n], tvecs[:n])]
                    sols[i] = [(r, t) for r, t in cand if math.isfinite(r.sum() + t.sum())]
                    if sols[i]:
                        break
            except cv2.error as e:
                problem[i] = f"{self.name}: solvePnP failed: {e}"
                continue
            if not sols[i]:
                problem[i] = f"{self.name}: solvePnP found no pose"
        rv, tv = np.zeros((k, 3)), np.tile([0.0, 0.0, 1.0], (k, 1))
        owner = [i for i in range(k) for _ in sols[i]]
        rms_all = self.rms_errors(np.array([r for c in sols for r, _ in c]).reshape(-1, 3), np.array([t for c in sols for _, t in c]).reshape(-1, 3), pts[owner])
        rms: list[np.ndarray] = [np.zeros(0)] * k
        at = 0
        for i in range(k):
            rms[i] = rms_all[at : at + len(sols[i])]
            at += len(sols[i])
            if sols[i]:
                rv[i], tv[i] = sols[i][int(np.argsort(rms[i])[0])]
        best = np.array([float(np.min(r)) if len(r) else np.inf for r in rms])
        r2s, t2s = np.full((k, 3), np.nan), np.full((k, 3), np.nan)
        for i in range(k):
            if problem[i] is not None:
                continue
            try:
                r2, t2 = cv2.solvePnPRefineLM(self.model, np.ascontiguousarray(pts[i]), K, None, rv[i].reshape(3, 1).copy(), tv[i].reshape(3, 1).copy())
            except cv2.error:
                continue  # keep the unrefined solution
            r2s[i], t2s[i] = np.asarray(r2, float).ravel(), np.asarray(t2, float).ravel()
        got = np.isfinite(r2s).all(axis=1) & np.isfinite(t2s).all(axis=1) & np.array([p is None for p in problem], bool)
        g = np.flatnonzero(got)
        keep = g[self.rms_errors(r2s[g], t2s[g], pts[g]) <= best[g]]
        rv[keep], tv[keep] = r2s[keep], t2s[keep]
        return rotation_exp(rv), tv, problem, list(zip(sols, rms))

    def pose_problems(self, R: np.ndarray, t: np.ndarray) -> list[str | None]:
        """Why each pose ``R (k, 3, 3)``, ``t (k, 3)`` cannot be used (None: it can): non-finite,
        or a corner behind the camera."""
        finite = np.all(np.isfinite(R), axis=(1, 2)) & np.all(np.isfinite(t), axis=1)
        z = np.matmul(self.model[None], np.swapaxes(np.where(finite[:, None, None], R, np.eye(3)), 1, 2))[..., 2] + np.where(finite, t[:, 2], 1.0)[:, None]
        return [
            None if f and np.all(zi > 0) else ("solvePnP returned a non-finite pose" if not f else "the estimated pose puts a corner behind the camera")
            for f, zi in zip(finite, z)
        ]

    @staticmethod
    def desired_key(desired: FeatureSet) -> bytes:
        """The identity of a desired view: its estimated pose is computed once per desired view."""
        return np.asarray(desired.points, dtype=float).tobytes()

    def relative_pose(self, current: FeatureSet, desired: FeatureSet, notes: list[str] | None = None) -> SE3:
        """``c*T_c``: the current camera frame expressed in the desired camera frame."""
        key = self.desired_key(desired)
        if self._desired_key != key:
            self._desired_pose = self.target_pose_rt(desired, notes)
            self._desired_key = key
        Rd, td = self._desired_pose
        Rc, tc = self.target_pose_rt(current, notes)
        R, t = relative_poses(Rd[None], td[None], Rc[None], tc[None])
        return SE3.Rt(R[0], t[0], check=False)

    # -- the law ----------------------------------------------------------------------------
    def validate(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> None:
        super().validate(current, desired, depth)
        if current.n_points != 4:
            raise ServoInputError(f"{self.name} needs the 4 rectangle corners, got {current.n_points} points")

    def _command(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None, err: FeatureError, diag: StepDiagnostics) -> np.ndarray:
        T = self.relative_pose(current, desired, diag.notes)
        R, t = T.R, T.t
        c = pbvs_commands(self, R[None], t[None])
        diag.errors["line_angle"] = diag.errors.get("angle", 0.0)
        diag.errors["angle"] = float(c["angle"][0])
        diag.errors["translation_m"] = float(np.linalg.norm(t))
        diag.parts.update({"v": c["v"][0], "w": c["w"][0], "cstar_t_c": t, "theta_u": c["theta_u"][0]})
        diag.gain_rotation = self.gain_rotation
        return np.concatenate([c["v"][0], c["w"][0]])

    def is_converged(self, err: FeatureError, diag: StepDiagnostics) -> bool:
        return bool(pbvs_converged(self.thresholds, np.array([diag.errors["angle"]]), err.points[None])[0])


def polish_poses(model: np.ndarray, pts: np.ndarray, R: np.ndarray, t: np.ndarray, iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton polish, in float64, of the reprojection error ``sum |pts - pi(R X + t)|^2``
    of ``k`` poses ``R (k, 3, 3)``, ``t (k, 3)`` of the planar ``model (n, 3)`` seen at ``pts
    (k, n, 2)`` (normalized), the error ``solvePnPRefineLM`` minimises, to the precision of
    float64 (see :meth:`PBVS.target_pose_rt`). The update is ``R <- exp([dw]_x) R``,
    ``t <- t + dt`` (the rotation stays orthonormal); a step is kept if it does not raise the
    cost by more than 1e-9 of it (its own rounding is ~1e-12), and a pose stops at the first
    that does, or at a zero step. GN converges linearly here (~1e-3 a step on noisy corners:
    from LM's 1e-7 to 1e-16 in 4-6 steps). Non-finite poses and poses with a corner behind the
    camera are returned as they are. The compiled ``kernels.polish_poses_batch`` (each step's
    least squares through a Givens triangle)."""
    R_out, t_out = np.empty((len(R), 3, 3)), np.empty((len(R), 3))
    kernels.polish_poses_batch(
        np.ascontiguousarray(model, dtype=float), np.ascontiguousarray(pts, dtype=float), np.ascontiguousarray(R, dtype=float),
        np.ascontiguousarray(t, dtype=float), int(iterations), R_out, t_out,
    )  # fmt: skip
    return R_out, t_out


def relative_poses(Rd: np.ndarray, td: np.ndarray, Rc: np.ndarray, tc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``c*T_c = c*T_t (cT_t)^-1`` of ``k`` scenes from the target's pose in the desired
    (``Rd (k, 3, 3)``, ``td (k, 3)``) and the current camera: ``(c*R_c (k, 3, 3), c*t_c (k, 3))``."""
    R = np.matmul(Rd, np.swapaxes(Rc, 1, 2))  # c*R_c = c*R_t (cR_t)^T
    t = td - np.matmul(R, tc[..., None])[..., 0]  # c*t_c = c*t_t - c*R_c ct_t
    # Re-orthonormalise: SE3 checks orthonormality, and the product of two Rodrigues
    # matrices is orthonormal only to rounding.
    U, _, Vt = np.linalg.svd(R)
    return np.matmul(U, Vt), t


def pbvs_commands(law: PBVS, R: np.ndarray, t: np.ndarray) -> dict:
    """The PBVS command of ``k`` scenes from ``c*R_c (k, 3, 3)``, ``c*t_c (k, 3)``:
    ``v = -lambda_v c*R_c^T c*t_c``, ``w = -lambda_w theta u`` (Chaumette & Hutchinson 2006,
    Part I; module docstring). Returns ``v``, ``w``, ``theta_u`` and ``angle`` (``|theta u|``)."""
    tu = theta_u(R)
    v = -law.gain_translation * np.matmul(np.swapaxes(R, 1, 2), t[..., None])[..., 0]
    angle = np.sqrt(tu[:, 0] * tu[:, 0] + tu[:, 1] * tu[:, 1] + tu[:, 2] * tu[:, 2])
    return dict(v=v, w=-law.gain_rotation * tu, theta_u=tu, angle=angle)


def pbvs_converged(th: Thresholds, angle: np.ndarray, point_error: np.ndarray) -> np.ndarray:
    """:meth:`PBVS.is_converged` of ``k`` scenes: ``|theta u|`` and every point's error ``(k, n, 2)``."""
    big = np.max(np.abs(point_error.reshape(len(angle), -1)), axis=1, initial=0.0)
    return (angle < th.angle) & (big < th.point)
