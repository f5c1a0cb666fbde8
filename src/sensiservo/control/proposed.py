"""The partially decoupled IBVS of Xu et al. 2017 (paper §III-A, §III-C), block by block.

Orientation from line angles (19)-(22); compensation of the point motion that the rotation
causes (23)-(25); position from points and area sizes with the rotation-induced area change
removed (26)-(28); their sum (29); the monitor on the rotation gain (§III-C). All quantities
are per control step (the gains are ``lambda T_c``), so "rates" are changes over one cycle.

Each block is a pure function so it can be tested alone; :class:`PartiallyDecoupledIBVS`
wires them into the common :class:`~sensiservo.control.base.ServoLaw` interface.
"""

from __future__ import annotations

import numpy as np

from ..features import FeatureSet, circular_mean
from ..features.distance import distance_rows
from ..features.point import point_rows
from . import kernels
from .base import (
    KernelRow,
    MatrixReport,
    ServoLaw,
    StepDiagnostics,
    StepResult,
    pinv_columns3,
)
from .depth import DepthEstimate
from .errors import ServoInputError
from .ibvs import ClassicalIBVS
from .limits import StepLimits, Thresholds
from .visibility import FieldOfView, keep_in_view

__all__ = [
    "L_lw",
    "L_theta_v",
    "L_xv",
    "L_xw",
    "area_rows",
    "orientation_step",
    "compensation",
    "position_step",
    "PartiallyDecoupledIBVS",
    "ProposedRow",
    "monitor_note",
]


def L_lw(lines: np.ndarray) -> np.ndarray:
    """Eq. (19): rows ``[-rho_j cos(theta_j), -rho_j sin(theta_j), -1]`` (the w-part of (12)), ``(m, 3)``."""
    rho, theta = lines[:, 0], lines[:, 1]
    return np.column_stack([-rho * np.cos(theta), -rho * np.sin(theta), -np.ones(len(rho))])


def L_theta_v(lines: np.ndarray, lambda_theta: np.ndarray) -> np.ndarray:
    """Translational part of the exact theta rows (corrected eq. 11): ``lt [c, s, -rho]``, ``(m, 3)``.

    Eq. (19) neglects it (it is (12)); the optional full-row orientation law uses it.
    """
    rho, theta = lines[:, 0], lines[:, 1]
    return lambda_theta[:, None] * np.column_stack([np.cos(theta), np.sin(theta), -rho])


def L_xv(points: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Eq. (25): translational columns of the point matrix (1), ``(2n, 3)``."""
    return point_rows(points[:, 0], points[:, 1], 1.0 / z)[:, :, :3].reshape(-1, 3)


def L_xw(points: np.ndarray) -> np.ndarray:
    """Eq. (23): rotational columns of the point matrix (1), ``(2n, 3)``."""
    return point_rows(points[:, 0], points[:, 1], 0.0)[:, :, 3:].reshape(-1, 3)


def area_rows(features: FeatureSet, depth: DepthEstimate, use_lambda_theta: bool = False) -> np.ndarray:
    """Eq. (18): interaction rows ``L_s = L_d1 d2 + L_d2 d1`` of every area, ``(k, 6)``.

    The distance rows are eq. (16) with its vz sign corrected (``features.distance_L``), in
    the lines' oriented form (``FeatureSet.oriented_lines``: the same rows, signed with the
    distances); with ``use_lambda_theta`` they include the lines' estimated ``lambda_theta``
    (exact rows).
    """
    if not features.areas:
        return np.zeros((0, 6))
    a = np.array(features.areas)
    p = features.points[a[:, 0]]
    z = depth.points[a[:, 0]]
    d1, d2 = features.distances()
    k = len(a)
    j = np.concatenate([a[:, 1], a[:, 2]])  # both distances of every area in one pass
    lt = depth.lines_lt[j] if (use_lambda_theta and depth.lines_lt is not None) else np.zeros(2 * k)
    lines = features.oriented_lines  # the distances' own form (signed when directed)
    if features.directions is not None:
        lt = lt * features.directions[j]  # lambda_theta of the (rho, theta) form changes sign with it
    rows = distance_rows(np.tile(p[:, 0], 2), np.tile(p[:, 1], 2), np.tile(z, 2), lines[j, 0], lines[j, 1], depth.lines_z0[j], lt)
    return rows[:k] * d2[:, None] + rows[k:] * d1[:, None]  # eq. (18), area_L without its input checks


def orientation_step(L_lw_pinv: np.ndarray, dtheta: np.ndarray, gain: float, theta_v_step: np.ndarray | None = None) -> np.ndarray:
    """Eq. (22): ``w = -lambda_w L_lw^+ Delta theta`` (per step; ``Delta theta`` wrapped).

    ``theta_v_step`` (optional, ``(m,)``): the theta change the step's translation will cause
    (``L_theta_v v``); it is subtracted so that the lines' total change is ``-lambda_w Delta theta``.
    """
    target = -gain * dtheta
    if theta_v_step is not None:
        target = target - theta_v_step
    return L_lw_pinv @ target


def compensation(L_xv_pinv: np.ndarray, L_xw_: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Eq. (24): ``v_caw = -L_xv^+ L_xw w``, the translation that cancels the points' rotational motion."""
    return -L_xv_pinv @ (L_xw_ @ w)


def derotated_point_error(points: np.ndarray, desired: np.ndarray, mu: float) -> np.ndarray:
    """The point error the position law (27) regulates: ``x_i - R(mu) x_i*``, ``(n, 2)``.

    ``mu`` is the circular mean of the line-angle errors (``features.circular_mean``): a
    rotation of the camera by ``-mu`` about its optical axis turns every line and every
    point by ``mu`` about the image origin, exactly, wherever the target is. ``R(mu) x*`` is
    where the desired points are seen while that rotation remains, so the error above holds
    only what the rotation will not remove. Without it the position law reads the point
    error that the remaining orientation error leaves as a translation error (a half turn
    about the axis puts every point at ``-x*``: the law then drives the board out of view).
    The rows of ``L_xsv`` (28) need no change: ``d/dv (R(-mu) x) = R(-mu) L_xv``, and
    ``R`` is orthogonal, so the least-squares translation is the same as for the raw rows
    with this error (docs/equations.md).
    """
    c, s = np.cos(mu), np.sin(mu)
    return points - np.column_stack([c * desired[:, 0] - s * desired[:, 1], s * desired[:, 0] + c * desired[:, 1]])


def position_step(L_xsv_pinv: np.ndarray, e_points: np.ndarray, e_areas: np.ndarray, S_w: np.ndarray, gain: float, sign: float = 1.0) -> np.ndarray:
    """Eq. (27): ``v_cap = -lambda_v L_xsv^+ [Delta x; Delta S + sign * S_dot_w T_c]``.

    ``S_w = L_sw w_xy`` is the area change the step's rotation causes (eq. 26). The printed
    (27) has ``Delta S - S_dot_w T_c`` (``sign = -1``); with ``Delta = current - desired`` the
    rotation's area change belongs in the predicted error, ``+`` (docs/errata.md#eq-27), which
    ``tests/test_proposed.py::test_area_rotation_sign`` confirms by simulating one step.
    """
    e = np.concatenate([e_points.ravel(), e_areas + sign * S_w])
    return -gain * (L_xsv_pinv @ e)


def monitor_note(n_caw: float, gain_w: float, gain0: float, monitor_limit: float) -> str:
    """The monitor's message when it reduced ``lambda_w T_c`` from ``gain0`` to ``gain_w``."""
    return f"|v_caw| = {1e3 * n_caw:.1f} mm > {1e3 * monitor_limit:.1f} mm: lambda_w T_c reduced from {gain0:.3g} to {gain_w:.3g}"


def visibility_note(a: float, margin_px: float, required_px: float) -> str:
    """The field-of-view rule's message when it blended a step toward classical IBVS."""
    return f"field of view: a corner predicted {margin_px:.0f} px from the border (< {required_px:.0f} px): step blended {a:.3g} toward classical IBVS"


_TWIST = slice(kernels.PROPOSED.index("twist"), kernels.PROPOSED.index("twist") + 6)
_STATUS = kernels.PROPOSED.index("status")
_CONVERGED = kernels.PROPOSED.index("converged")


class ProposedRow(KernelRow):
    """The diagnostics of one compiled proposed step, read from its output row on demand
    (:meth:`StepDiagnostics.deferred`), with the law's gain and monitor limit of that step."""

    __slots__ = ("sw", "n", "m", "k", "gain0", "monitor_limit")
    SCALE = kernels.PROPOSED.index("scale")

    def __init__(self, out: np.ndarray, sw: np.ndarray, n: int, m: int, k: int, gain0: float, monitor_limit: float | None):
        self.out, self.converged = out, bool(out[_CONVERGED] != 0.0)
        self.sw, self.n, self.m, self.k, self.gain0, self.monitor_limit = sw, n, m, k, gain0, monitor_limit

    def errors(self) -> dict[str, float]:
        r = kernels.PROPOSED.view(self.out)
        return {"point": r.e_point, "angle": r.e_angle, "rho": r.e_rho, "area": r.e_area}

    def matrices(self) -> dict[str, MatrixReport]:
        cond, n = kernels.PROPOSED.view(self.out).cond, self.n
        return {
            "L_lw": MatrixReport((self.m, 3), 3, float(cond[0])),
            "L_xv": MatrixReport((2 * n, 3), 3, float(cond[1])),
            "L_xsv": MatrixReport((2 * n + self.k, 3), 3, float(cond[2])),
        }

    def parts(self) -> dict[str, np.ndarray]:
        r = kernels.PROPOSED.view(self.out)
        return {"w": r.w, "v_cap": r.v_cap, "v_caw": r.v_caw, "S_w": self.sw}

    def gain_rotation(self) -> float:
        return kernels.PROPOSED.view(self.out).gain

    def monitor(self) -> list[str]:
        r = kernels.PROPOSED.view(self.out)
        return [monitor_note(r.n_caw, r.gain, self.gain0, self.monitor_limit)] if r.gain < self.gain0 else []


LINE_ANGLES = ("directed", "undirected")
PRESETS = ("default", "paper")


class PartiallyDecoupledIBVS(ServoLaw):
    """The proposed method (Fig. 2): lines -> rotation, points + areas -> translation.

    Parameters
    ----------
    gain_rotation, gain_translation
        ``lambda_w T_c`` and ``lambda_v T_c`` (the paper's 0.6 and 0.5).
    monitor_limit
        Largest ``|v_caw|`` (m per step) the monitor accepts; above it the rotation gain is
        reduced (``w`` and ``v_caw`` scale together, both linear in it) until
        ``|v_caw| = monitor_limit``. None disables the monitor. The paper gives no value;
        0.05 m is a quarter of the per-axis translation limit.
    area_rotation_sign
        Sign of the rotation term in eq. (27); +1 (corrected), -1 (as printed).
    use_lambda_theta
        Use the lines' estimated ``lambda_theta`` (full theta rows) in the orientation law
        and the area rows instead of the paper's rotation-only eq. (12). Off by default.
    line_angles
        ``"directed"`` (default): each line oriented from corner ``j`` to ``j + 1``, angle
        errors over the full circle, taken about their circular mean
        (``features.directed_line_difference``); both feature sets must carry directions.
        ``"undirected"``: the paper's comparison modulo pi (a rotation beyond 90 deg about the
        optical axis reads as its supplement: the law turns the wrong way).
    derotate
        Regulate the point error ``x - R(mu) x*`` (:func:`derotated_point_error`) instead of
        ``x - x*``: the translation does not chase the point motion that the remaining
        rotation about the optical axis will undo. On by default; the paper has no such term.
    limits
        Per-step limits; with ``rule="per_axis"`` the rotation is clipped before the
        compensation is computed (see :class:`~sensiservo.control.StepLimits`).
    field_of_view
        A :class:`~sensiservo.control.visibility.FieldOfView` (the controller's camera and
        margin): every step's next image is predicted from the law's own point interaction
        matrix, and where a corner would come nearer the border than the margin the step is
        blended toward classical IBVS's until it does not (:mod:`~sensiservo.control.visibility`).
        None (the constructor's default, and the paper's law): no check. ``sim.experiment.make_law``
        gives the ``"default"`` preset the scenario's believed camera and the loop's gate.
    refusal_fallback
        When the mover refuses a step (the arm's joint limits or joint-step check), the loop
        executes classical IBVS's step from the same features instead (:meth:`fallback_step`),
        once; the run stops only if that is refused too. Why: far from the target the monitor
        and the step limits leave this law little rotation (a 200 mm approach step with under
        1 deg of turn), and a tilted camera carried straight in drives the UP6's wrist pitch B
        past its 135 deg limit, where IBVS, turning while it approaches, stays inside
        (docs/control.md). On by default; off in the ``"paper"`` preset.

    ``PartiallyDecoupledIBVS.preset("paper")`` is the law as printed in its choices
    (undirected line angles, no de-rotation, per-axis limits) with the errata corrected;
    ``preset("default")`` is the constructor's defaults.
    """

    name = "proposed"
    needs_lines = True

    def __init__(
        self,
        gain_rotation: float = 0.6,
        gain_translation: float = 0.5,
        monitor_limit: float | None = 0.05,
        area_rotation_sign: float = 1.0,
        use_lambda_theta: bool = False,
        thresholds: Thresholds | None = None,
        limits: StepLimits | None = StepLimits(),
        line_angles: str = "directed",
        derotate: bool = True,
        field_of_view: FieldOfView | None = None,
        refusal_fallback: bool = True,
    ):
        super().__init__(gain_rotation, gain_translation, thresholds, limits)
        self.refusal_fallback = bool(refusal_fallback)
        if field_of_view is not None and not isinstance(field_of_view, FieldOfView):
            raise ValueError(f"field_of_view must be a FieldOfView or None, got {type(field_of_view).__name__}")
        self.field_of_view = field_of_view
        if line_angles not in LINE_ANGLES:
            raise ValueError(f"line_angles must be one of {LINE_ANGLES}, got {line_angles!r}")
        self.line_angles = line_angles
        self.derotate = bool(derotate)
        if monitor_limit is not None and not monitor_limit > 0:
            raise ValueError("monitor_limit must be > 0 or None")
        if area_rotation_sign not in (1.0, -1.0, 1, -1):
            raise ValueError("area_rotation_sign must be +1 or -1")
        self.monitor_limit = monitor_limit
        self.area_rotation_sign = float(area_rotation_sign)
        self.use_lambda_theta = bool(use_lambda_theta)

    @classmethod
    def preset(cls, name: str, **kw) -> "PartiallyDecoupledIBVS":
        """``"default"``: the constructor's defaults. ``"paper"``: the paper's own choices --
        undirected line angles, no de-rotation, each axis clipped to 5 deg / 200 mm (§IV-B) --
        with its printed errors corrected. Keyword arguments override either."""
        if name == "paper":
            lim = kw.pop("limits", StepLimits(rule="per_axis"))
            return cls(**{"line_angles": "undirected", "derotate": False, "limits": lim, "field_of_view": None, "refusal_fallback": False, **kw})
        if name == "default":
            return cls(**kw)
        raise ValueError(f"unknown preset {name!r}; choose from {PRESETS}")

    def ibvs(self):
        """Classical IBVS with this law's gains, thresholds and limits: the step the field-of-view
        rule blends toward."""
        key = (self.gain_rotation, self.gain_translation, self.thresholds, self.limits)
        cached = self.__dict__.get("_ibvs")
        if cached is None or cached[0] != key:
            cached = self._ibvs = (key, ClassicalIBVS(self.gain_rotation, self.gain_translation, self.thresholds, self.limits))
        return cached[1]

    def fallback_step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None = None) -> StepResult | None:
        """Classical IBVS's step (:meth:`ibvs`) when ``refusal_fallback`` is on and IBVS can step
        from these features (None otherwise): what the loop executes when the mover refuses
        this law's step."""
        if not self.refusal_fallback:
            return None
        try:
            return self.ibvs().step(current, desired, depth)
        except ServoInputError:
            return None

    def step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None = None) -> StepResult:
        """One control step (:meth:`ServoLaw.step`), then the field-of-view rule if it is on."""
        res = super().step(current, desired, depth)
        if self.field_of_view is None or res.converged:
            return res
        def ibvs_twist(rows):
            try:
                return self.ibvs().step(current, desired, depth).twist[None]
            except ServoInputError:
                return np.full((1, 6), np.nan)

        fov = self.field_of_view
        twist, a, margin_px, required = keep_in_view(
            [fov], np.zeros(1, dtype=np.int64), current.points[None], depth.points[None], desired.points[None], np.asarray(res.twist)[None], ibvs_twist
        )
        if a[0] == 0.0:
            return res
        res.diagnostics.notes.append(visibility_note(float(a[0]), float(margin_px[0]), float(required[0] * fov.camera.fx)))
        return StepResult(twist[0].copy(), res.diagnostics, False)

    def error(self, current: FeatureSet, desired: FeatureSet):
        try:
            return current.error(desired, lines=self.line_angles)
        except ValueError as e:
            raise ServoInputError(f"{e} (or use line_angles='undirected')") from None

    def kernel_params(self) -> np.ndarray:
        """The parameter vector of :func:`kernels.proposed_step` (laid out by ``kernels.PROPOSED_PARAMS``)."""
        inf = np.inf
        t, lim = self.thresholds, self.limits
        return kernels.PROPOSED_PARAMS.pack(
            gain_w=self.gain_rotation, gain_v=self.gain_translation,
            monitor=inf if self.monitor_limit is None else self.monitor_limit, sign=self.area_rotation_sign,
            max_t=inf if lim is None else lim.max_translation_m, max_r=inf if lim is None else lim.max_rotation_rad,
            t_angle=t.angle, t_point=t.point, t_area=t.area, max_cond=kernels.MAX_COND,
            undirected=float(self.line_angles == "undirected"), derotate=float(self.derotate),
            per_axis=float(lim is not None and lim.rule == "per_axis"),
        )

    _areas_cache: dict = {}

    @staticmethod
    def areas_array(areas: tuple) -> np.ndarray:
        """``FeatureSet.areas`` as the kernels' ``(k, 3)`` int64 array (cached per structure)."""
        a = PartiallyDecoupledIBVS._areas_cache.get(areas)
        if a is None:
            a = np.array(areas, dtype=np.int64).reshape(-1, 3)
            PartiallyDecoupledIBVS._areas_cache[areas] = a
        return a

    def _params_key(self) -> tuple:
        # thresholds and limits are frozen dataclasses: the tuple of settings tells every change
        return (self.gain_rotation, self.gain_translation, self.monitor_limit, self.area_rotation_sign, self.thresholds, self.limits, self.line_angles, self.derotate)

    def _fast_step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> StepResult | None:
        n, m, areas = current.n_points, current.n_lines, current.areas
        if (
            self.use_lambda_theta
            or depth is None
            or (n, m, areas) != (desired.n_points, desired.n_lines, desired.areas)
            or n < 4
            or m < 3
            or len(depth.points) != n
            or len(depth.lines_z0) != m
            or (self.line_angles == "directed" and (current.directions is None or desired.directions is None))
        ):
            return None  # the reference path computes it, or raises the explicit error
        out = np.empty(kernels.PROPOSED.size)
        sw = np.empty(len(areas))
        kernels.proposed_step(
            current.points, current.oriented_lines, desired.points, desired.oriented_lines, desired.oriented_line_cs, desired.area_values(),
            depth.points, depth.lines_z0, self.areas_array(areas), self._params(), out, sw,
        )
        if out[_STATUS] != kernels.STATUS_OK:
            return None
        return self._result_from_kernel(out, sw, n, m, len(areas))

    def _result_from_kernel(self, out: np.ndarray, sw: np.ndarray, n: int, m: int, k: int) -> StepResult:
        """A :class:`StepResult` with the reference's diagnostics, deferred, from a kernel
        output row (:class:`ProposedRow`). ``out`` must be fresh for this step: the twist and
        the parts are views into it."""
        row = ProposedRow(out, sw, n, m, k, self.gain_rotation, self.monitor_limit)
        return StepResult(out[_TWIST], StepDiagnostics.deferred(row), row.converged)

    def validate(self, current, desired, depth) -> None:
        super().validate(current, desired, depth)
        if self.use_lambda_theta and depth.lines_lt is None:
            raise ServoInputError("use_lambda_theta needs the lines' lambda_theta estimates")

    def _command(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate, err, diag: StepDiagnostics) -> np.ndarray:
        Lxv = L_xv(current.points, depth.points)
        Lxw = L_xw(current.points)
        Ls = area_rows(current, depth, self.use_lambda_theta)
        (Llw_pinv, diag.matrices["L_lw"]), (Lxv_pinv, diag.matrices["L_xv"]), (Lxsv_pinv, diag.matrices["L_xsv"]) = pinv_columns3(
            [L_lw(current.oriented_lines), Lxv, np.vstack([Lxv, Ls[:, :3]])], ["L_lw (eq. 19)", "L_xv (eq. 25)", "L_xsv (eq. 28)"]
        )
        e_points = derotated_point_error(current.points, desired.points, float(circular_mean(err.line_theta))) if self.derotate else err.points

        def position(w):
            S_w = Ls[:, 3:5] @ w[:2]  # eq. (26); the wz column of L_s is exactly 0
            return position_step(Lxsv_pinv, e_points, err.areas, S_w, self.gain_translation, self.area_rotation_sign), S_w

        w = orientation_step(Llw_pinv, err.line_theta, self.gain_rotation)
        if self.use_lambda_theta:
            # One refinement: the translation this step will make also turns the lines
            # (full theta row); ask the rotation for the remainder only.
            Ltv = L_theta_v(current.lines, depth.lines_lt)
            w = orientation_step(Llw_pinv, err.line_theta, self.gain_rotation, Ltv @ (position(w)[0] + compensation(Lxv_pinv, Lxw, w)))
        if self.limits is not None and self.limits.rule == "per_axis":
            # clip the rotation before the compensation (23)-(25) is computed from it, so that
            # v_caw is the translation for the rotation actually made
            w = np.clip(w, -self.limits.max_rotation_rad, self.limits.max_rotation_rad)
        gain_w = self.gain_rotation
        v_caw = compensation(Lxv_pinv, Lxw, w)
        n_caw = float(np.linalg.norm(v_caw))
        if self.monitor_limit is not None and n_caw > self.monitor_limit:
            alpha = self.monitor_limit / n_caw  # v_caw is linear in w, so this is exactly "until it fits"
            w, v_caw = alpha * w, alpha * v_caw
            gain_w *= alpha
            diag.monitor.append(monitor_note(n_caw, gain_w, self.gain_rotation, self.monitor_limit))
        v_cap, S_w = position(w)
        diag.gain_rotation = gain_w
        diag.parts.update(w=w, v_cap=v_cap, v_caw=v_caw, S_w=S_w)
        return np.concatenate([v_cap + v_caw, w])  # eq. (29)

    def is_converged(self, err, diag) -> bool:
        t = self.thresholds
        e = diag.errors
        return e["angle"] < t.angle and e["point"] < t.point and e["area"] < t.area
