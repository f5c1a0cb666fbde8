"""Classical IBVS with image points (Hutchinson, Hager, Corke 1996; Chaumette & Hutchinson 2006)."""

from __future__ import annotations

import numpy as np

from ..features import FeatureError, FeatureSet, point_L
from . import kernels
from .base import MatrixReport, ServoLaw, StepDiagnostics, StepResult, pinv_checked
from .depth import DepthEstimate
from .limits import StepLimits, Thresholds

__all__ = ["ClassicalIBVS"]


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

    def _fast_step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> StepResult | None:
        n = current.n_points
        if depth is None or n < 4 or (n, current.n_lines, current.areas) != (desired.n_points, desired.n_lines, desired.areas) or len(depth.points) != n:
            return None
        out = np.empty(kernels.IBVS.size)
        kernels.ibvs_step(current.points, desired.points, depth.points, *self.kernel_params(), out)
        if out[kernels.IBVS.index("status")] != kernels.STATUS_OK:
            return None  # SVD path: ill-conditioned (or rank-deficient: it raises), or bad depths
        return self._result_from_kernel(out, n, current, desired)

    def _result_from_kernel(self, out: np.ndarray, n: int, current: FeatureSet, desired: FeatureSet) -> StepResult:
        r = kernels.IBVS.view(out)
        errors = {"point": r.e_point, "angle": 0.0, "rho": 0.0, "area": 0.0}
        if current.n_lines or current.areas:  # the other groups only when present (rare for IBVS)
            errors = current.error(desired).max_abs()
        diag = StepDiagnostics(errors=errors)
        diag.matrices["L_x"] = MatrixReport((2 * n, 6), 6, r.cond)
        return self._finish(r.twist.copy(), r.scale, bool(r.converged), diag)

    def _command(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate, err: FeatureError, diag: StepDiagnostics) -> np.ndarray:
        L = point_L(current.points[:, 0], current.points[:, 1], depth.points)
        L_pinv, diag.matrices["L_x"] = pinv_checked(L, "L_x (eq. 1, stacked)", 6)
        return -self.gains * (L_pinv @ err.points.ravel())

    def is_converged(self, err, diag) -> bool:
        return diag.errors["point"] < self.thresholds.point
