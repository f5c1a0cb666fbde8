"""The pose-based laws -- 2-1/2-D VS (:class:`~.hybrid.HybridVS`) and PBVS (:class:`~.pbvs.PBVS`)
-- for N scenes at once: the batched engine's (``sim.batch.run_batch``) step of these laws.

Each law's step is its reference step, with the work split where it can be:

- what is OpenCV's stays one call per scene, the same calls with the same arguments as the
  single step (``cv2.findHomography``, ``decomposeHomographyMat`` and the visibility filter;
  ``solvePnPGeneric`` (IPPE), ``solvePnPRefineLM``): no homography decomposition or pose
  estimation is rewritten here;
- what is ours runs for all scenes in one set of NumPy calls, through the *same* functions the
  single step calls with a batch of one (the homography polish ``refine_homographies``, its
  Euclidean normalisation, the 2-1/2-D and PBVS commands, ``theta_u``, the limits), so a
  scene's step is the single step's, to rounding.

The per-scene state a law carries between steps (2-1/2-D VS's held plane normal, PBVS's desired
pose) is kept per scene in arrays. A scene whose step cannot be made here (bad input that must
raise, a non-finite command) is handed back: :meth:`reference` runs the law's own reference step
on it with that scene's state, raising :class:`ServoInputError` as a single step would.
"""

from __future__ import annotations

import numpy as np

from ..features import FeatureSet
from .base import StepResult
from .depth import DepthEstimate
from .errors import ServoInputError
from .hybrid import HybridVS, euclidean_homographies, hybrid_commands, hybrid_converged, refine_homographies
from .limits import limit_steps
from .pbvs import PBVS, pbvs_commands, pbvs_converged, polish_poses, relative_poses

__all__ = ["BatchedHybrid", "BatchedPBVS", "batched_law"]


class _Batched:
    """Per-scene state of one law over ``n_scenes`` scenes; ``step`` gives ``(twist (k, 6),
    converged (k,), ok (k,))`` for the scenes ``idx`` (``ok`` False: hand the scene back to
    :meth:`reference`)."""

    law: HybridVS | PBVS

    def _finish(self, twist: np.ndarray, conv: np.ndarray, ok: np.ndarray):
        """The base class's ending (``ServoLaw.reference_step``): a non-finite command goes back
        (the reference raises), a converged scene's twist is zero, the others are limited."""
        ok &= np.all(np.isfinite(twist), axis=1)
        conv &= ok
        twist = np.where(conv[:, None], 0.0, twist)
        live = ok & ~conv
        twist[live] = limit_steps(twist[live], self.law.limits)[0]
        return twist, conv, ok


class BatchedHybrid(_Batched):
    """:class:`HybridVS` for many scenes; each scene holds its own plane normal (NaN: none yet)."""

    def __init__(self, law: HybridVS, n_scenes: int):
        self.law = law
        self.normal = np.full((n_scenes, 3), np.nan)

    def step(self, idx: np.ndarray, P: np.ndarray, Pd: np.ndarray):
        """The step of scenes ``idx`` from their points ``P``, ``Pd (k, n, 2)`` (current, desired)."""
        law, k = self.law, len(idx)
        ok = np.ones(k, bool)
        H = np.zeros((k, 3, 3))
        for i in range(k):  # OpenCV's least squares, scene by scene
            try:
                H[i] = law.find_homography(Pd[i], P[i])
            except ServoInputError:
                ok[i] = False
        r = np.flatnonzero(ok)
        H[r] = refine_homographies(H[r], Pd[r], P[r])
        H[r], ratio_r, problem = euclidean_homographies(H[r], Pd[r])
        ratio = np.ones((k, P.shape[1]))
        ratio[r] = ratio_r
        ok[r[[p is not None for p in problem]]] = False
        ratio[~ok] = 1.0  # (the scenes handed back: a harmless value for the batched command)
        R, n = np.tile(np.eye(3), (k, 1, 1)), np.tile([0.0, 0.0, 1.0], (k, 1))
        held = np.zeros(k, bool)
        s32, d32 = Pd.astype(np.float32)[:, :, None, :], P.astype(np.float32)[:, :, None, :]  # the visibility filter's input
        prev_all = self.normal[idx]
        for i in np.flatnonzero(ok):  # OpenCV's decomposition and visibility filter, scene by scene
            prev = prev_all[i]
            have = prev[0] == prev[0]  # not NaN: the scene holds a normal
            try:
                R[i], _, n[i], _, _, held[i] = law.decompose(
                    H[i], Pd[i], P[i], prev if have else law.normal_prior, "previous step's normal" if have else "normal prior", None, (s32[i], d32[i])
                )
            except ServoInputError:
                ok[i] = False
        j = law.reference_point
        c = hybrid_commands(law, P[:, j], Pd[:, j], ratio[:, j], n, R)
        ok &= c["ok"]
        conv = hybrid_converged(law.thresholds, c["angle"], P[:, j] - Pd[:, j], np.abs(c["e_v"][:, 2]))
        twist, conv, ok = self._finish(np.concatenate([c["v"], c["w"]], axis=1), conv, ok)
        keep = ok & held  # the normal a scene holds for its next step (only from a step made here)
        self.normal[idx[keep]] = n[keep]
        return twist, conv, ok

    def reference(self, s: int, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> StepResult:
        """Scene ``s``'s step by the law's reference path, with (and updating) the scene's normal."""
        law = self.law
        law._desired_key = law.desired_key(desired)
        law._normal = None if not np.isfinite(self.normal[s, 0]) else self.normal[s].copy()
        try:
            return law.reference_step(current, desired, depth)
        finally:
            if law._normal is not None:
                self.normal[s] = law._normal


class BatchedPBVS(_Batched):
    """:class:`PBVS` for many scenes; each scene's desired pose is estimated once, on its first step."""

    def __init__(self, law: PBVS, n_scenes: int):
        self.law = law
        self.Rd = np.full((n_scenes, 3, 3), np.nan)
        self.td = np.full((n_scenes, 3), np.nan)

    def step(self, idx: np.ndarray, P: np.ndarray, Pd: np.ndarray):
        """The step of scenes ``idx`` from their corners ``P``, ``Pd (k, 4, 2)`` (current, desired)."""
        law, k = self.law, len(idx)
        ok = np.ones(k, bool)
        first = np.flatnonzero(~np.isfinite(self.td[idx, 0]))  # the desired view's pose, once per scene
        if len(first):
            Rf, tf, okf = self._poses(Pd[first])
            s = idx[first[okf]]
            self.Rd[s], self.td[s] = Rf[okf], tf[okf]
            ok[first[~okf]] = False
        Rc, tc, okc = self._poses(P)
        ok &= okc
        Rd = np.where(ok[:, None, None], self.Rd[idx], np.eye(3))
        td = np.where(ok[:, None], self.td[idx], 0.0)
        R, t = relative_poses(Rd, td, Rc, tc)
        c = pbvs_commands(law, R, t)
        conv = pbvs_converged(law.thresholds, c["angle"], P - Pd)
        return self._finish(np.concatenate([c["v"], c["w"]], axis=1), conv, ok)

    def _poses(self, pts: np.ndarray):
        """:meth:`PBVS.pose_from_points` of ``k`` views: ``(R, t, ok)``; OpenCV scene by scene,
        the polish and the checks at once (``ok`` False: the reference raises there)."""
        law = self.law
        R, t, problem, _ = law.opencv_poses(pts)
        ok = np.array([p is None for p in problem], bool)
        r = np.flatnonzero(ok)
        R[r], t[r] = polish_poses(law.model, pts[r], R[r], t[r])
        ok[r[[p is not None for p in law.pose_problems(R[r], t[r])]]] = False
        R[~ok], t[~ok] = np.eye(3), [0.0, 0.0, 1.0]
        return R, t, ok

    def reference(self, s: int, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> StepResult:
        """Scene ``s``'s step by the law's reference path, with the scene's desired pose."""
        law = self.law
        if np.isfinite(self.td[s, 0]):
            law._desired_key = law.desired_key(desired)
            law._desired_pose = (self.Rd[s].copy(), self.td[s].copy())
        else:
            law._desired_key, law._desired_pose = None, None
        return law.reference_step(current, desired, depth)


def batched_law(law, n_scenes: int) -> BatchedHybrid | BatchedPBVS | None:
    """The batched form of ``law`` over ``n_scenes`` (None: the law has none here)."""
    if isinstance(law, HybridVS):
        return BatchedHybrid(law, n_scenes)
    if isinstance(law, PBVS):
        return BatchedPBVS(law, n_scenes)
    return None
