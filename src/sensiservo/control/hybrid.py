"""2-1/2-D visual servoing (Malis, Chaumette, Boudet, "2-1/2-D visual servoing", IEEE Trans.
Robotics and Automation 15(2), 1999).

The law regulates a hybrid error: the rotation between the current and the desired camera
(from a homography), and the *extended image coordinates* of one reference point
``e_v = (x - x*, y - y*, log(Z / Z*))``. The rotation is decoupled from the translation and
the depth needs only the distance ``d*`` from the desired camera to the target plane.

Frames and conventions (cameras: x right, y down, z forward; normalized plane z = 1):

- ``c*`` desired camera, ``c`` current camera. The plane homography maps desired to current
  normalized points, ``m ~ H m*``. Its Euclidean form is ``H_e = R + t n^T`` with
  ``X_c = R X_c* + d* t`` -- so ``R = cR_c*`` (the desired frame in the current one) and
  ``t = ct_c* / d*`` is expressed in the *current* frame -- and ``n`` the unit plane
  normal in the *desired* frame, oriented so that the plane is ``n^T X_c* = d* > 0``. This is
  OpenCV's convention for ``cv2.decomposeHomographyMat(H, K)`` with the desired points as the
  source (``rotations[k]`` is "a change of basis from the source camera's coordinate system
  to the destination camera's"); the tests check it against ground-truth poses.
- Depths: ``Z m = Z* H_e m*`` (Malis et al. 1999, with the ratio ``r = Z / Z*``), so
  ``Z / Z* = (H_e m*)_z``; the desired depth of a point of the plane is
  ``Z* = d* / (n^T m*)``.
- Rotation error: ``theta u`` of ``c*R_c = R^T`` (the current camera frame in the desired
  one); for a body angular velocity ``w``, ``d(theta u)/dt = L_w w`` with ``L_w theta u =
  theta u`` (Malis et al. 1999), hence ``w = -lambda_w theta u``.

The translational part is the 2-1/2-D law of Malis et al. 1999: with ``e_v`` as above,
``d e_v/dt = L_v v + L_vw w`` where (written with the depth ``Z = (Z / Z*) Z*``)::

    L_v  = (1/Z) [[-1, 0, x], [0, -1, y], [0, 0, -1]]
    L_vw = [[x y, -(1 + x^2), y], [1 + y^2, -x y, -x], [-y, x, 0]]

(the log-depth row from ``dZ/dt = -v_z - w_x Y + w_y X``), and the command is
``v = -L_v^-1 (lambda_v e_v + L_vw w)``: exponential decrease of ``e_v`` with the rotational
motion compensated. All gains here are per control step (``lambda T_c``), so ``v`` and ``w``
are the displacement over one cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..features import FeatureError, FeatureSet
from ..features.point import point_rows
from . import kernels
from .base import MatrixReport, ServoLaw, StepDiagnostics, pinv_checked
from .depth import DepthEstimate
from .errors import ServoInputError
from .limits import StepLimits, Thresholds
from .rotation import theta_u

__all__ = [
    "HybridVS",
    "HomographyPose",
    "extended_interaction",
    "extended_interactions",
    "refine_homography",
    "refine_homographies",
    "euclidean_homographies",
    "hybrid_commands",
    "hybrid_converged",
    "decompose_with_normal",
]


def extended_interaction(x: float, y: float, Z: float) -> tuple[np.ndarray, np.ndarray]:
    """``(L_v, L_vw)`` of the extended image coordinates ``(x, y, log Z)`` of a point at depth
    ``Z`` (m) imaged at ``(x, y)``: ``d/dt (x, y, log Z) = L_v v + L_vw w`` (Malis et al.
    1999; rows 1-2 are the point interaction matrix, row 3 is ``(dZ/dt) / Z``)."""
    L_v, L_vw = extended_interactions(np.array([float(x)]), np.array([float(y)]), np.array([float(Z)]))
    return L_v[0], L_vw[0]


def extended_interactions(x: np.ndarray, y: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`extended_interaction` of ``k`` points at once: ``(L_v, L_vw)``, each ``(k, 3, 3)``."""
    rows = point_rows(x, y, 1.0 / Z)  # eq. (1)
    L_v = np.zeros((len(x), 3, 3))
    L_vw = np.zeros((len(x), 3, 3))
    L_v[:, :2], L_vw[:, :2] = rows[:, :, :3], rows[:, :, 3:]
    L_v[:, 2, 2] = -1.0 / Z
    L_vw[:, 2, 0], L_vw[:, 2, 1] = -y, x
    return L_v, L_vw


def refine_homography(H: np.ndarray, src: np.ndarray, dst: np.ndarray, iterations: int = 5) -> np.ndarray:
    """Gauss-Newton polish, in float64, of the transfer error ``sum |dst - H(src)|^2`` that
    ``cv2.findHomography`` minimises.

    Why: OpenCV converts the points to float32 first (its H equals the DLT of the float32-
    rounded points to 1e-15), which leaves ~6e-8 relative error in H. The decomposition's
    sensitivity is ~sqrt of that where its two solutions nearly coincide (translation along
    the normal, i.e. the camera backing away from the target), which gave up to 1.5e-4 rad of
    rotation error on exact features. A step is kept only if it lowers the cost, so noisy
    data cannot make things worse. It is :func:`refine_homographies` on one homography.
    """
    return refine_homographies(np.asarray(H, dtype=float)[None], np.asarray(src, dtype=float)[None], np.asarray(dst, dtype=float)[None], iterations)[0]


def refine_homographies(H: np.ndarray, src: np.ndarray, dst: np.ndarray, iterations: int = 5) -> np.ndarray:
    """:func:`refine_homography` of ``k`` homographies ``H (k, 3, 3)`` from ``src``, ``dst (k,
    n, 2)`` at once (the batched engine's 2.5-D VS), each with its own stopping rule: the
    compiled ``kernels.refine_homographies_batch`` (Gauss-Newton, the minimum-norm step through
    a Givens triangle: ``J`` has the scale of ``h`` in its null space)."""
    out = np.empty((len(H), 3, 3))
    kernels.refine_homographies_batch(np.ascontiguousarray(H, dtype=float), np.ascontiguousarray(src, dtype=float), np.ascontiguousarray(dst, dtype=float), int(iterations), out)
    return out


def euclidean_homographies(H: np.ndarray, src: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str | None]]:
    """Each ``H (k, 3, 3)`` (desired -> current, from the desired points ``src (k, n, 2)``) as a
    Euclidean homography: middle singular value 1, the sign that puts every point in front
    (``(H m*)_z = Z / Z* > 0``). Returns ``(H, ratio (k, n), problem)``, ``problem[i]`` None or
    why scene ``i`` has no rigid motion (degenerate, points behind a camera, mirrored)."""
    sv = np.linalg.svd(H, compute_uv=False)
    H = H / sv[:, 1, None, None]  # a Euclidean homography has middle singular value 1
    mstar = np.concatenate([src, np.ones(src.shape[:2] + (1,))], axis=2)
    ratio = np.matmul(mstar, H[:, 2, :, None])[..., 0]  # (H m*)_z = Z / Z*: must be > 0 for all, which fixes the sign of H
    flip = np.all(ratio < 0, axis=1)
    H[flip], ratio[flip] = -H[flip], -ratio[flip]
    det = np.linalg.det(H)
    problem: list[str | None] = [None] * len(H)
    for i in range(len(H)):
        if not sv[i, 2] > 1e-9 * sv[i, 0]:
            problem[i] = f"degenerate homography (singular values {sv[i]})"
        elif not np.all(ratio[i] > 0):
            problem[i] = f"homography puts some points behind a camera (Z/Z* = {ratio[i]})"
        # det(R + t n^T) = 1 + n^T R^T t = d / d* (distance ratio to the plane) > 0 for a rigid motion.
        elif not det[i] > 0:
            problem[i] = "orientation-reversing homography (mirrored points): no rigid motion"
    return H, ratio, problem


def hybrid_commands(law: "HybridVS", P: np.ndarray, Pd: np.ndarray, ratio: np.ndarray, n: np.ndarray, R: np.ndarray) -> dict:
    """The 2-1/2-D command of ``k`` scenes from their selected decompositions (``ratio (k,)``
    ``Z / Z*`` of the reference point, ``n (k, 3)``, ``R (k, 3, 3) = cR_c*``) and the reference
    point ``P``, ``Pd (k, 2)`` (current, desired): ``w = -lambda_w theta u``, ``v = -L_v^-1
    (lambda_v e_v + L_vw w)`` (Malis et al. 1999; module docstring). Returns the arrays ``v``,
    ``w``, ``v_error``, ``v_compensation``, ``e_v``, ``theta_u``, ``angle`` (``|theta u|``)
    and ``ok`` (False: a depth that is not finite and > 0, where L_v is not invertible; the
    reference raises through :func:`pinv_checked` there)."""
    x, y, xs, ys = P[:, 0], P[:, 1], Pd[:, 0], Pd[:, 1]
    mstar = np.stack([xs, ys, np.ones(len(xs))], axis=1)
    Zstar = law.desired_distance / np.matmul(n[:, None, :], mstar[..., None])[:, 0, 0]
    Z = ratio * Zstar
    tu = theta_u(np.swapaxes(R, 1, 2))  # c*R_c = (cR_c*)^T
    w = -law.gain_rotation * tu
    e_v = np.stack([x - xs, y - ys, np.log(ratio)], axis=1)
    _, L_vw = extended_interactions(x, y, Z)
    ok = np.isfinite(Z) & (Z > 0) & np.isfinite(x) & np.isfinite(y)
    # L_v = (1/Z) [[-1, 0, x], [0, -1, y], [0, 0, -1]] (extended_interaction) is invertible for
    # every finite Z > 0: L_v^-1 = Z [[-1, 0, -x], [0, -1, -y], [0, 0, -1]], so -L_v^-1 a is
    # Z (a_0 + x a_2, a_1 + y a_2, a_2)
    def minus_inv(a):
        return Z[:, None] * np.stack([a[:, 0] + x * a[:, 2], a[:, 1] + y * a[:, 2], a[:, 2]], axis=1)

    v_error = minus_inv(law.gain_translation * e_v)
    v_comp = minus_inv(np.matmul(L_vw, w[..., None])[..., 0])
    angle = np.sqrt(tu[:, 0] * tu[:, 0] + tu[:, 1] * tu[:, 1] + tu[:, 2] * tu[:, 2])
    return dict(v=v_error + v_comp, w=w, v_error=v_error, v_compensation=v_comp, e_v=e_v, theta_u=tu, angle=angle, ok=ok)


def hybrid_converged(th: Thresholds, angle: np.ndarray, point_error: np.ndarray, log_depth: np.ndarray) -> np.ndarray:
    """:meth:`HybridVS.is_converged` of ``k`` scenes: ``|theta u|``, the reference point's
    errors ``(k, 2)`` and ``|log(Z / Z*)|``."""
    return (angle < th.angle) & np.all(np.abs(point_error) < th.point, axis=1) & (log_depth < th.log_depth)


def decompose_with_normal(H: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` with ``H = R + t n^T`` for a *known* unit normal ``n``.

    On the plane orthogonal to ``n`` the homography acts as the rotation (``H a = R a`` for
    ``n^T a = 0``), which fixes R; then ``t = (H - R) n``. Used where OpenCV gives no normal
    (see :meth:`HybridVS.estimate`). A wrong ``n`` (angle ``delta``) costs at most about
    ``|t| delta`` in R, small exactly where this is used (``|t| < ~1e-3``).
    """
    n = np.asarray(n, dtype=float) / np.linalg.norm(n)
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)  # (a, b, n) right-handed
    Ha, Hb = H @ a, H @ b
    M = np.column_stack([Ha, Hb, np.cross(Ha, Hb)]) @ np.column_stack([a, b, n]).T
    U, _, Vt = np.linalg.svd(M)
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return R, (H - R) @ n


@dataclass(frozen=True)
class HomographyPose:
    """The selected decomposition of the desired -> current homography.

    ``H``: Euclidean homography ``R + t n^T`` (middle singular value 1, sign such that every
    ``(H m*)_z > 0``); ``R = cR_c*``; ``t = ct_c* / d*`` (current frame); ``n``: unit normal in
    the desired frame; ``ratio``: ``Z_i / Z*_i`` of every point; ``candidates``: solutions
    left after the visibility test; ``rule``: how the solution was chosen.
    """

    H: np.ndarray
    R: np.ndarray
    t: np.ndarray
    n: np.ndarray
    ratio: np.ndarray
    candidates: int
    rule: str


class HybridVS(ServoLaw):
    """2-1/2-D visual servoing (Malis, Chaumette, Boudet 1999); see the module docstring.

    ``desired_distance``: ``d*`` (m), desired camera to target plane (measured by hand in
    the paper); only the depth ``Z = (Z / Z*) d* / (n^T m*)`` in ``L_v`` depends on it, so an
    error in it scales ``v`` (its gain and its rotation compensation) but leaves the
    equilibrium unchanged.
    ``reference_point``: index of the point whose extended coordinates are regulated
    (default 2, corner C). Gains are per step (``lambda T_c``). ``normal_prior``: rough plane
    normal in the desired frame for the first step's choice (default the optical axis).

    Each step (:meth:`estimate`): ``cv2.findHomography(desired, current, 0)`` (least squares
    on all >= 4 points), polished in float64 (:func:`refine_homography`), normalised to a
    Euclidean homography, then ``cv2.decomposeHomographyMat(H, I)`` (Malis & Vargas 2007;
    up to 4 solutions) and ``cv2.filterHomographyDecompByVisibleRefpoints`` with the desired
    points as "before" and the current as "after" (it keeps the solutions with
    ``n^T m* > 0`` and ``(R n)^T m > 0`` for every point: the points in front of both
    cameras; it needs float32 points).

    Selection rule, when two candidates survive (the physical one and its companion): take
    the one whose normal (desired frame) is closest, by dot product, to the normal chosen at
    the previous step -- the normal of a static target in the fixed desired frame is
    constant, so this tracks the true one -- and on the first step (or after :meth:`reset`
    or a change of the desired features) the one closest to ``normal_prior``, by default the
    optical axis ``(0, 0, 1)``, assuming the desired view faces the target. That assumption
    matters: over random starts in the +-100 mm / 100-350 mm back / +-15 deg envelope the
    optical-axis rule picked the true solution in all 730 starts for a facing desired view,
    but the companion in ~30 % (~80 %) of the starts for a desired camera turned 10 deg
    (20 deg) about its x axis. Give ``normal_prior`` then, as accurate as possible: a prior ``delta`` off
    can still lose where the companion's normal is within ~``2 delta`` of the true one (for a
    21 deg tilt the companion came within 2.5-10 deg in 9 % of the starts; the two
    solutions' rotations then differ by up to ~7 deg). The loop still converged in all 63
    wrongly-started trials (of 72) at 20 deg, as the two solutions merge near the goal, but
    its first steps rotate the wrong way.

    When OpenCV finds ``H`` to be a rotation (``max |H^T H - I| < 1e-3``, i.e. roughly
    ``|t| < 5e-4``, always the case near convergence) it returns a single solution with
    ``R = H`` (not orthonormal), ``t = 0`` and ``n = 0``, which the visibility filter then
    rejects. Instead we keep the normal from the previous step (``normal_prior`` on a first
    step) and solve ``H = R + t n^T`` for that normal (:func:`decompose_with_normal`), which
    keeps R exact while ``t`` vanishes.

    A ``DepthEstimate`` is not used (the homography and ``d*`` give the depth) and is ignored,
    unchecked. Bad input (fewer than 4 points, non-finite values, collinear points, a
    homography with no decomposition that puts the points in front of both cameras) raises
    :class:`ServoInputError`.

    Diagnostics: ``errors["point"]`` is the reference point's max |x - x*|, |y - y*| (the
    base's all-point maximum is kept as ``"point_all"``, its line-angle maximum as
    ``"line_angle"``), ``errors["angle"]`` is ``|theta u|`` (rad), ``errors["log_depth"]``
    is ``|log(Z / Z*)|``; ``parts``: ``v``, ``w``, ``v_error`` (``-L_v^-1 lambda_v e_v``),
    ``v_compensation`` (``-L_v^-1 L_vw w``), ``e_v``, ``theta_u``, ``normal``;
    ``matrices``: ``L_v`` (inverted) and ``H``.
    Converged: ``|theta u| < thresholds.angle``, both reference-point errors
    ``< thresholds.point`` and ``|log(Z / Z*)| < thresholds.log_depth``.
    """

    name = "2.5d"
    needs_lines = False
    uses_depth = False

    def __init__(
        self,
        desired_distance: float = 0.48,
        reference_point: int = 2,
        gain_rotation: float = 0.6,
        gain_translation: float = 0.5,
        thresholds: Thresholds | None = None,
        limits: StepLimits | None = StepLimits(),
        *,
        normal_prior=(0.0, 0.0, 1.0),
    ):
        super().__init__(gain_rotation, gain_translation, thresholds, limits)
        prior = np.asarray(normal_prior, dtype=float).reshape(-1)
        if prior.shape != (3,) or not np.all(np.isfinite(prior)) or not np.linalg.norm(prior) > 0:
            raise ValueError("HybridVS: normal_prior must be a finite non-zero 3-vector")
        self.normal_prior = prior / np.linalg.norm(prior)
        if not (np.isfinite(desired_distance) and desired_distance > 0):
            raise ValueError("HybridVS: desired_distance must be > 0")
        if reference_point < 0:
            raise ValueError("HybridVS: reference_point must be >= 0")
        self.desired_distance = float(desired_distance)
        self.reference_point = int(reference_point)
        self._normal: np.ndarray | None = None
        self._desired_key: bytes | None = None

    def reset(self) -> None:
        """Forget the previous step's normal (start of a new servo run)."""
        self._normal = None
        self._desired_key = None

    # -- homography ----------------------------------------------------------------------------
    @staticmethod
    def desired_key(desired: FeatureSet) -> bytes:
        """The identity of a desired view: the normal the law holds belongs to one desired view."""
        return np.ascontiguousarray(np.asarray(desired.points, dtype=np.float64).reshape(-1, 2)).tobytes()

    def estimate(self, current: FeatureSet, desired: FeatureSet, notes: list[str] | None = None) -> HomographyPose:
        """Homography desired -> current and its selected decomposition (updates the held normal)."""
        notes = notes if notes is not None else []
        src = np.ascontiguousarray(np.asarray(desired.points, dtype=np.float64).reshape(-1, 2))
        dst = np.ascontiguousarray(np.asarray(current.points, dtype=np.float64).reshape(-1, 2))
        if len(src) < 4 or len(dst) != len(src):
            raise ServoInputError(f"{self.name} needs at least 4 matching points, got {len(dst)} and {len(src)}")
        if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
            raise ServoInputError(f"{self.name}: non-finite image points")
        key = self.desired_key(desired)
        if key != self._desired_key:
            self._normal, self._desired_key = None, key
        H = refine_homography(self.find_homography(src, dst), src, dst)
        (H,), (ratio,), (problem,) = euclidean_homographies(H[None], src[None])
        if problem is not None:
            raise ServoInputError(f"{self.name}: {problem}")
        prior = self._normal if self._normal is not None else self.normal_prior
        prior_name = "previous step's normal" if self._normal is not None else "normal prior"
        R, t, n, candidates, rule, held = self.decompose(H, src, dst, prior, prior_name, notes)
        if held:
            self._normal = n
        notes.append(f"2.5d: {rule}")
        return HomographyPose(H=H, R=R, t=t, n=n, ratio=ratio, candidates=candidates, rule=rule)

    def find_homography(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """``cv2.findHomography(src, dst, 0)`` (least squares on all points), checked."""
        try:
            H, _ = cv2.findHomography(src, dst, 0)
        except cv2.error as e:
            raise ServoInputError(f"{self.name}: findHomography failed: {e}") from None
        if H is None or np.shape(H) != (3, 3) or not np.all(np.isfinite(H)):
            raise ServoInputError(f"{self.name}: no homography (degenerate, e.g. collinear, points)")
        return H

    def decompose(self, H: np.ndarray, src: np.ndarray, dst: np.ndarray, prior: np.ndarray, prior_name: str, notes: list[str] | None, points32=None):
        """The selected decomposition of the Euclidean ``H`` (see the class docstring):
        ``(R, t, n, candidates, rule, held)``; ``held``: ``n`` is the normal to hold for the
        next step (False in the near-rotation branch, which keeps the held one). ``notes``
        None: no notes (the batched engine). ``points32``: ``(src, dst)`` as the float32
        ``(n, 1, 2)`` arrays the visibility filter takes (the batched engine converts all at once)."""
        try:
            _, Rs, ts, ns = cv2.decomposeHomographyMat(H, np.eye(3))
        except cv2.error as e:
            raise ServoInputError(f"{self.name}: decomposeHomographyMat failed: {e}") from None
        normals = np.asarray(ns, dtype=float).reshape(-1, 3)
        norms = np.sqrt((normals * normals).sum(axis=1))
        if len(normals) and np.all(norms > 0.5):
            s32, d32 = points32 if points32 is not None else (src.astype(np.float32).reshape(-1, 1, 2), dst.astype(np.float32).reshape(-1, 1, 2))
            keep = cv2.filterHomographyDecompByVisibleRefpoints(Rs, ns, s32, d32)
            keep = [] if keep is None else [int(k) for k in np.asarray(keep).ravel()]
            if not keep:
                raise ServoInputError(f"{self.name}: no homography decomposition puts the points in front of both cameras")
            dots = list((normals[keep] @ prior) / norms[keep])
            k = keep[int(np.argmax(dots))]
            R = np.asarray(Rs[k], dtype=float)
            t = np.asarray(ts[k], dtype=float).ravel()
            n = normals[k] / norms[k]
            if len(keep) == 1:
                rule = "unique visible solution"
            else:
                rule = f"{len(keep)} visible solutions: normal closest to the {prior_name}"
                if notes is not None:
                    ang = np.sort(np.degrees(np.arccos(np.clip(dots, -1.0, 1.0))))
                    # The two solutions merge as R^T t becomes parallel to n; near that the
                    # companion's normal is close to the true one and noise could swap them.
                    if ang[1] - ang[0] < 1.0:
                        notes.append(f"2.5d: candidate normals {ang[0]:.3f} and {ang[1]:.3f} deg from the {prior_name}")
            return R, t, n, len(keep), rule, True
        # OpenCV's pure-rotation branch (n = 0, t = 0, R = H): hold the normal, see class doc.
        n = prior / np.linalg.norm(prior)
        R, t = decompose_with_normal(H, n)
        mstar = np.column_stack([src, np.ones(len(src))])
        if not (np.all(mstar @ n > 0) and np.all(np.column_stack([dst, np.ones(len(dst))]) @ (R @ n) > 0)):
            raise ServoInputError(f"{self.name}: the held normal puts points behind a camera")
        return R, t, n, 1, f"near-rotation homography: decomposed with the {prior_name}", False

    # -- the law -------------------------------------------------------------------------------
    def validate(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> None:
        super().validate(current, desired, depth)
        if self.reference_point >= current.n_points:
            raise ServoInputError(f"{self.name}: reference point {self.reference_point} but only {current.n_points} points")

    def _command(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None, err: FeatureError, diag: StepDiagnostics) -> np.ndarray:
        est = self.estimate(current, desired, diag.notes)
        i = self.reference_point
        c = hybrid_commands(self, current.points[i][None], desired.points[i][None], est.ratio[i : i + 1], est.n[None], est.R[None])
        Z = float(est.ratio[i]) * self.desired_distance / float(est.n @ [*desired.points[i], 1.0])
        # L_v's report (and, for a depth that is not finite and > 0, its error) from the pseudo-inverse
        diag.matrices["L_v"] = pinv_checked(extended_interaction(*current.points[i], Z)[0], "L_v", need_rank=3)[1]
        if not c["ok"][0]:
            raise ServoInputError(f"{self.name}: depth of the reference point {Z} is not finite and > 0")
        v, w, tu, e_v = c["v"][0], c["w"][0], c["theta_u"][0], c["e_v"][0]
        sv = np.linalg.svd(est.H, compute_uv=False)
        diag.matrices["H"] = MatrixReport(shape=(3, 3), rank=3, cond=float(sv[0] / sv[2]))
        base = dict(diag.errors)
        diag.errors.update(
            point=float(max(abs(e_v[0]), abs(e_v[1]))),
            point_all=base.get("point", 0.0),
            line_angle=base.get("angle", 0.0),
            angle=float(c["angle"][0]),
            log_depth=float(abs(e_v[2])),
        )
        diag.parts.update(v=v, w=w, v_error=c["v_error"][0], v_compensation=c["v_compensation"][0], e_v=e_v, theta_u=tu, normal=est.n)
        diag.gain_rotation = self.gain_rotation
        return np.concatenate([v, w])

    def is_converged(self, err: FeatureError, diag: StepDiagnostics) -> bool:
        e = diag.errors
        return bool(hybrid_converged(self.thresholds, np.array([e["angle"]]), err.points[self.reference_point][None], np.array([e["log_depth"]]))[0])
