"""Classical IBVS with image points (Hutchinson, Hager, Corke 1996; Chaumette & Hutchinson 2006)."""

from __future__ import annotations

import numpy as np

from ..features import FeatureError, FeatureSet, point_L
from . import kernels
from .base import KernelRow, MatrixReport, ServoLaw, StepDiagnostics, StepResult, pinv_checked
from .depth import DepthEstimate
from .limits import StepLimits, Thresholds

__all__ = ["ClassicalIBVS", "IBVSRow"]


_TWIST = slice(kernels.IBVS.index("twist"), kernels.IBVS.index("twist") + 6)
_STATUS = kernels.IBVS.index("status")
_CONVERGED = kernels.IBVS.index("converged")


class IBVSRow(KernelRow):
    """The diagnostics of one compiled IBVS step, read from its output row on demand."""

    __slots__ = ("n", "current", "desired")
    SCALE = kernels.IBVS.index("scale")

    def __init__(self, out: np.ndarray, n: int, current: FeatureSet, desired: FeatureSet):
        self.out, self.converged = out, bool(out[_CONVERGED] != 0.0)
        self.n, self.current, self.desired = n, current, desired

    def errors(self) -> dict[str, float]:
        if self.current.n_lines or self.current.areas:  # the other groups only when present (rare for IBVS)
            return self.current.error(self.desired).max_abs()
        return {"point": kernels.IBVS.view(self.out).e_point, "angle": 0.0, "rho": 0.0, "area": 0.0}

    def matrices(self) -> dict[str, MatrixReport]:
        return {"L_x": MatrixReport((2 * self.n, 6), 6, kernels.IBVS.view(self.out).cond)}


class ClassicalIBVS(ServoLaw):
    """``[v; w] = -diag(lambda_v, lambda_w) L_x^+ (s - s*)`` with ``L_x`` (eq. 1) at the
    *current* points and the *estimated* depths.

    The paper's comparison (§IV-C) uses the same per-step gains as the proposed method
    (``lambda_w T_c = 0.6`` on the rotation, ``lambda_v T_c = 0.5`` on the translation) and the
    same active first step for the depth estimates. Converged when every point error is below
    ``thresholds.point``.
    """

    name = "ibvs"

    def __init__(self, gain_rotation: float = 0.6, gain_translation: float = 0.5, thresholds: Thresholds | None = None, limits: StepLimits | None = StepLimits()):
        super().__init__(gain_rotation, gain_translation, thresholds, limits)
        self.gains = np.array([gain_translation] * 3 + [gain_rotation] * 3)

    def kernel_params(self) -> tuple[np.ndarray, float, float, bool, float, float]:
        """``(gains, max_t, max_r, per_axis, point threshold, max_cond)`` for :func:`kernels.ibvs_step`."""
        lim = self.limits
        per_axis = lim is not None and lim.rule == "per_axis"
        return (self.gains, np.inf if lim is None else lim.max_translation_m, np.inf if lim is None else lim.max_rotation_rad, per_axis, self.thresholds.point, kernels.MAX_COND)

    def _params_key(self) -> tuple:
        # limits and thresholds are frozen dataclasses; gains is an array one may edit: by value
        return (self.limits, self.thresholds, self.gains.tobytes())

    def _fast_step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> StepResult | None:
        n = current.n_points
        if depth is None or n < 4 or (n, current.n_lines, current.areas) != (desired.n_points, desired.n_lines, desired.areas) or len(depth.points) != n:
            return None
        out = np.empty(kernels.IBVS.size)
        kernels.ibvs_step(current.points, desired.points, depth.points, *self._params(), out)
        if out[_STATUS] != kernels.STATUS_OK:
            return None  # SVD path: ill-conditioned (or rank-deficient: it raises), or bad depths
        return self._result_from_kernel(out, n, current, desired)

    def _result_from_kernel(self, out: np.ndarray, n: int, current: FeatureSet, desired: FeatureSet) -> StepResult:
        """A :class:`StepResult` whose diagnostics are read from the kernel row on demand
        (:class:`IBVSRow`); the twist is a view of the fresh row."""
        row = IBVSRow(out, n, current, desired)
        return StepResult(out[_TWIST], StepDiagnostics.deferred(row), row.converged)

    def _command(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate, err: FeatureError, diag: StepDiagnostics) -> np.ndarray:
        L = point_L(current.points[:, 0], current.points[:, 1], depth.points)
        L_pinv, diag.matrices["L_x"] = pinv_checked(L, "L_x (eq. 1, stacked)", 6)
        return -self.gains * (L_pinv @ err.points.ravel())

    def is_converged(self, err, diag) -> bool:
        return diag.errors["point"] < self.thresholds.point
