"""The divergence guard: stop a run that is going nowhere before it commands something absurd.

Without it a diverging law keeps commanding until ``max_steps`` (a camera that retreats 11 m
from a target 0.8 m away, an estimate that runs off to the estimator's 20 m cap). Three rules,
checked on every servo step that the law did not report converged, *before* the step is
executed (checked in this order; the first that fires is the stop reason):

- ``workspace`` -- the commanded pose (current pose x commanded step) would put the camera
  farther than ``workspace_factor`` x ``d_ref`` from the target's centre, where ``d_ref`` is
  the larger of the initial and the desired camera distances from it. Default 3: a servo from
  0.8 m never needs 2.4 m, while a retreat to infinity is stopped while the target is still
  in view. The step is not executed (and not counted).
- ``depth`` -- the median of the depth estimates (points and line foot points, the
  estimator's own, before any ``ScaledDepthEstimator`` factor) exceeds ``depth_factor`` x
  ``d_ref``. Default 10: inside the workspace no true depth exceeds ~3 ``d_ref`` plus the
  target's size, so the estimate as a whole has run away (a drifting scale, features
  mismatched), not the scene; it is caught long before the estimator's 20 m range cap. The
  median, not the largest: one feature's estimate from a near-degenerate baseline can spike
  to 20 m for a step in runs that converge (the differential estimator's first steps, a
  camera hovering at the noise floor), and the law rides it out.
- ``diverging`` -- the feature error (RMS distance of the image points from their desired
  positions, normalized units; the same for every law, whatever features it servos on) rose
  on each of the last ``diverge_steps`` servo steps and is now above both its value at the
  first servo step and ``diverge_ratio`` x its smallest value of the run: worse than where
  the run started, and still getting worse. Default 5 steps, ratio 2: a gain past the
  stability limit (error x |1 - g| per step) is caught within ~5 steps of leaving its best,
  while a converging law's transient rise stays below the start, and noise at the noise floor
  (a run whose thresholds are below it rises 5 times in a row now and then) stays far below
  the error the run started from.

``None`` disables a rule; :class:`Guard` ``(None, None, None)`` (or ``guard=None`` in the
loops) disables all. The rules are vectorized over scenes so that ``run_loop`` (one scene)
and ``run_batch`` (N scenes) run the same code.

>>> import numpy as np
>>> w = Guard().watch(np.array([0.8]))
>>> w.check(np.array([0]), np.array([0.01]), np.array([0.8]), np.array([2.5]))
['workspace: camera would leave the allowed workspace (2.50 m from the target centre > 3 x 0.80 m)']
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import jit

from .stops import DEPTH, DIVERGING, WORKSPACE, reason

__all__ = ["Guard", "Watch", "feature_error", "depth_median"]


def feature_error(points: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """RMS distance ``(...)`` of the image points ``(..., n, 2)`` from their desired positions."""
    return np.sqrt(((points - desired) ** 2).sum(-1).mean(-1))


def depth_median(*depths: np.ndarray) -> np.ndarray:
    """Median ``(...)`` of the finite depths over the last axis of the given arrays, together
    (NaN where none is finite: nothing estimated yet)."""
    z = np.concatenate([np.asarray(d, float) for d in depths], axis=-1)
    shape = z.shape[:-1]
    out = np.empty(int(np.prod(shape)))
    _median_finite(np.ascontiguousarray(z.reshape(-1, z.shape[-1])), out)  # np.nanmedian: ~60 us a call
    return out.reshape(shape)


@jit
def _median_finite(z, out):
    """Each row's median of its finite values (NaN if none), as ``np.nanmedian`` after mapping
    +-inf to NaN."""
    buf = np.empty(z.shape[1])
    for s in range(z.shape[0]):
        k = 0
        for j in range(z.shape[1]):
            if math.isfinite(z[s, j]):
                buf[k] = z[s, j]
                k += 1
        if k == 0:
            out[s] = np.nan
            continue
        v = np.sort(buf[:k])
        out[s] = v[k // 2] if k % 2 == 1 else 0.5 * (v[k // 2 - 1] + v[k // 2])


@dataclass(frozen=True)
class Guard:
    """Thresholds of the divergence guard (module docstring); ``None`` disables a rule."""

    diverge_steps: int | None = 5
    diverge_ratio: float = 2.0
    workspace_factor: float | None = 3.0
    depth_factor: float | None = 10.0

    def __post_init__(self) -> None:
        if self.diverge_steps is not None and self.diverge_steps < 1:
            raise ValueError("Guard: diverge_steps must be >= 1 (or None)")
        if not self.diverge_ratio >= 1.0:
            raise ValueError("Guard: diverge_ratio must be >= 1")
        for name in ("workspace_factor", "depth_factor"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"Guard: {name} must be finite and > 0 (or None)")

    def watch(self, d_ref: np.ndarray) -> "Watch":
        """The guard's state for scenes whose reference distances (m) are ``d_ref (N,)``."""
        return Watch(self, np.asarray(d_ref, float))


class Watch:
    """Per-scene state of the guard over one run: the feature error's history."""

    def __init__(self, guard: Guard, d_ref: np.ndarray):
        self.guard, self.d_ref = guard, d_ref
        n = len(d_ref)
        self.first = np.full(n, np.nan)  # the feature error at the first servo step
        self.best = np.full(n, np.inf)  # smallest feature error so far
        self.last = np.full(n, np.nan)  # the previous servo step's feature error
        self.rises = np.zeros(n, dtype=int)  # consecutive servo steps on which it rose

    def check(self, idx: np.ndarray, error: np.ndarray, depth: np.ndarray, distance: np.ndarray) -> list[str | None]:
        """One servo step of scenes ``idx (k,)``: their feature errors, median depth estimates
        (NaN: none) and the commanded poses' distances from the target centre, each ``(k,)``.
        Returns each scene's stop reason, None to go on."""
        g, d = self.guard, self.d_ref[idx]
        rose = error > self.last[idx]  # False on the first step (last is NaN)
        self.rises[idx] = np.where(rose, self.rises[idx] + 1, 0)
        self.last[idx] = error
        self.best[idx] = np.minimum(self.best[idx], error)
        self.first[idx] = np.where(np.isnan(self.first[idx]), error, self.first[idx])
        out: list[str | None] = [None] * len(idx)
        with np.errstate(invalid="ignore"):  # NaN depths compare False
            far = np.zeros(len(idx), bool) if g.workspace_factor is None else distance > g.workspace_factor * d
            deep = np.zeros(len(idx), bool) if g.depth_factor is None else depth > g.depth_factor * d
        grew = np.zeros(len(idx), bool)
        if g.diverge_steps is not None:
            grew = (self.rises[idx] >= g.diverge_steps) & (error > self.first[idx]) & (error > g.diverge_ratio * self.best[idx])
        for i in np.flatnonzero(far | deep | grew):
            if far[i]:
                out[i] = reason(WORKSPACE, f"camera would leave the allowed workspace ({distance[i]:.2f} m from the target centre > {g.workspace_factor:g} x {d[i]:.2f} m)")
            elif deep[i]:
                out[i] = reason(DEPTH, f"estimate ran away (median depth {depth[i]:.2f} m > {g.depth_factor:g} x {d[i]:.2f} m)")
            else:
                s = idx[i]
                out[i] = reason(DIVERGING, f"feature error grew for {self.rises[s]} steps (to {error[i]:.4f}; first {self.first[s]:.4f}, best {self.best[s]:.4f})")
        return out
