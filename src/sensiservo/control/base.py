"""The one interface every servo law implements, and what a step reports.

A law maps (current features, desired features, depth estimates) to one control step: the
camera displacement over one cycle as a twist ``[v, w]`` (m, rad, camera frame; the gain
``lambda T_c`` is included, as in the paper's pose-command experiment) plus a
:class:`StepDiagnostics` record. Bad input raises :class:`ServoInputError` and commands no
motion.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..features import FeatureError, FeatureSet
from .depth import DepthEstimate
from .errors import ServoInputError
from .kernels import use_kernel
from .limits import StepLimits, Thresholds, limit_step

__all__ = ["ServoInputError", "MatrixReport", "StepDiagnostics", "KernelRow", "StepResult", "ServoLaw", "pinv_checked", "pinv_columns3"]


class MatrixReport(NamedTuple):
    """Rank and 2-norm condition number of a pseudo-inverted matrix (a named tuple: one is
    made per matrix per step, and a tuple costs a fifth of a frozen dataclass)."""

    shape: tuple[int, int]
    rank: int
    cond: float


def pinv_checked(A: np.ndarray, name: str, need_rank: int, rcond: float = 1e-10) -> tuple[np.ndarray, MatrixReport]:
    """Moore-Penrose pseudo-inverse through one SVD, with its rank and condition number.

    Raises :class:`ServoInputError` when ``rank(A) < need_rank`` (e.g. all lines parallel for
    L_lw), because a least-squares command from a rank-deficient matrix moves the camera
    along directions the features cannot see.
    """
    if not np.all(np.isfinite(A)):
        raise ServoInputError(f"{name} has non-finite entries")
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    tol = rcond * (s[0] if s.size else 0.0)
    rank = int(np.sum(s > tol))
    cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")
    report = MatrixReport(shape=A.shape, rank=rank, cond=cond)
    if rank < need_rank:
        raise ServoInputError(f"{name} {A.shape} has rank {rank} < {need_rank} (condition {cond:.3g})")
    inv_s = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    return (Vt.T * inv_s) @ U.T, report


def pinv_columns3(mats: list[np.ndarray], names: list[str], need_rank: int = 3, max_cond: float = 1e6) -> list[tuple[np.ndarray, MatrixReport]]:
    """Pseudo-inverses of several tall ``(k_i, 3)`` matrices through one batched eigen-
    decomposition of their 3x3 Gram matrices, ``A^+ = (A^T A)^-1 A^T``.

    Same results as :func:`pinv_checked` (``tests/test_proposed.py::test_pinv_columns3_agrees_with_svd``)
    for full-rank, well-conditioned matrices at a fraction of the cost (one ``eigh`` call for all
    of them instead of one SVD each). Forming ``A^T A`` squares the condition number, so any
    matrix with condition above ``max_cond`` goes through the SVD path instead, as do
    rank-deficient ones (which then raise as in :func:`pinv_checked`).
    """
    G = np.stack([A.T @ A for A in mats])
    if not np.all(np.isfinite(G)):
        return [pinv_checked(A, n, need_rank) for A, n in zip(mats, names)]
    w, V = np.linalg.eigh(G)  # ascending eigenvalues = squared singular values
    out = []
    for A, name, wi, Vi in zip(mats, names, w, V):
        if not (wi[0] > 0 and wi[2] < max_cond**2 * wi[0]):
            out.append(pinv_checked(A, name, need_rank))
            continue
        out.append(((Vi / wi) @ Vi.T @ A.T, MatrixReport(shape=A.shape, rank=3, cond=float(np.sqrt(wi[2] / wi[0])))))
    return out


_DIAGNOSTIC_FIELDS = ("errors", "matrices", "parts", "gain_rotation", "monitor", "limited", "limit_scale", "notes")


def limit_note(scale: float) -> str:
    """The note of a step the limits scaled (one text for both engines)."""
    return f"step scaled by {scale:.3f} to respect the per-axis limits"


class StepDiagnostics:
    """What one step did and why: errors, partial commands, gains, limits, matrix health.

    ``errors``: max |error| per feature group; ``matrices``: a :class:`MatrixReport` per
    pseudo-inverted matrix; ``parts``: partial commands (e.g. ``v_cap``, ``v_caw``, ``w``);
    ``gain_rotation``: the effective ``lambda_w T_c`` after the monitor; ``monitor``: one
    message per intervention; ``limited``, ``limit_scale``: the step limits' action; ``notes``.

    The reference path fills every field as it goes. The compiled path hands over its output
    row instead (:meth:`deferred`): each field is built from it on first access, so a step
    whose diagnostics nobody reads costs no dicts, reports or strings (most of a compiled
    step's time was spent building them). Either way the fields are plain attributes with the
    same values (``tests/test_kernels.py``, ``tests/test_step_result.py``).

    >>> d = StepDiagnostics(errors={"point": 0.01})
    >>> d.limited, d.limit_scale, d.notes
    (False, 1.0, [])
    """

    __slots__ = _DIAGNOSTIC_FIELDS + ("_source",)

    def __init__(
        self,
        errors: dict[str, float],
        matrices: dict[str, MatrixReport] | None = None,
        parts: dict[str, np.ndarray] | None = None,
        gain_rotation: float | None = None,
        monitor: list[str] | None = None,
        limited: bool = False,
        limit_scale: float = 1.0,
        notes: list[str] | None = None,
    ):
        self.errors = errors
        self.matrices = {} if matrices is None else matrices
        self.parts = {} if parts is None else parts
        self.gain_rotation = gain_rotation
        self.monitor = [] if monitor is None else monitor
        self.limited = limited
        self.limit_scale = limit_scale
        self.notes = [] if notes is None else notes
        self._source = None

    @classmethod
    def deferred(cls, source: "KernelRow") -> "StepDiagnostics":
        """Diagnostics whose field ``f`` is ``source.f()``, computed on first access and kept."""
        d = cls.__new__(cls)
        d._source = source
        return d

    def __getattr__(self, name: str):
        # only reached for an unset slot, i.e. a field of deferred diagnostics not yet read
        if name not in _DIAGNOSTIC_FIELDS:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value = getattr(self._source, name)()
        setattr(self, name, value)
        return value

    def _values(self) -> tuple:
        return tuple(getattr(self, f) for f in _DIAGNOSTIC_FIELDS)

    def __reduce__(self):  # pickles (campaign workers) as plain values
        return (type(self), self._values())

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and self._values() == other._values()

    __hash__ = None  # mutable, like the dataclass it replaces

    def __repr__(self) -> str:
        return f"StepDiagnostics({', '.join(f'{f}={v!r}' for f, v in zip(_DIAGNOSTIC_FIELDS, self._values()))})"


class KernelRow:
    """The source of :meth:`StepDiagnostics.deferred`: one compiled step's output row ``out``,
    read on demand. This base gives the fields every kernel step shares: the limits, from the
    row's scale (slot ``SCALE``) and converged flag, exactly as :meth:`ServoLaw._finish` sets
    them. A law's subclass sets ``SCALE`` and adds the rest (``errors``, ``matrices``, ...)."""

    __slots__ = ("out", "converged")
    SCALE: int  # index of the limit scale in ``out``

    def matrices(self) -> dict:
        return {}

    def parts(self) -> dict:
        return {}

    def gain_rotation(self) -> float | None:
        return None

    def monitor(self) -> list[str]:
        return []

    def limited(self) -> bool:
        return not self.converged and float(self.out[self.SCALE]) < 1.0

    def limit_scale(self) -> float:
        return 1.0 if self.converged else float(self.out[self.SCALE])

    def notes(self) -> list[str]:
        return [limit_note(float(self.out[self.SCALE]))] if self.limited() else []


@dataclass(slots=True)
class StepResult:
    twist: np.ndarray  # (6,) camera displacement for this cycle, [v (m), w (rad)], camera frame
    diagnostics: StepDiagnostics
    converged: bool  # the errors were already below the thresholds (twist is then zero)


class ServoLaw(ABC):
    """Base class: validates input, runs the law, applies the step limits."""

    name: str = "law"
    needs_lines: bool = False
    uses_depth: bool = True  # False: the law ignores any DepthEstimate (and does not check it)
    #: ``"auto"``: the compiled kernel (``control.kernels``) where the law has one and numba
    #: is installed, else the NumPy reference; ``"kernel"``: the kernel even as plain Python
    #: (tests); ``"reference"``: always the NumPy reference. Both give the same step (tested);
    #: the kernel hands ill-conditioned matrices and bad input to the reference path.
    engine: str = "auto"

    def __init__(
        self,
        gain_rotation: float = 0.6,
        gain_translation: float = 0.5,
        thresholds: Thresholds | None = None,
        limits: StepLimits | None = StepLimits(),
    ):
        """Per-step gains ``lambda_w T_c`` and ``lambda_v T_c`` (the paper's 0.6 and 0.5),
        convergence thresholds (default: the paper's) and per-step limits (None: unlimited)."""
        if not (np.isfinite(gain_rotation) and np.isfinite(gain_translation) and gain_rotation > 0 and gain_translation > 0):
            raise ValueError(f"{self.name}: gains must be finite and > 0, got {gain_rotation}, {gain_translation}")
        self.gain_rotation = float(gain_rotation)
        self.gain_translation = float(gain_translation)
        self.thresholds = thresholds or Thresholds.preset("paper")
        self.limits = limits

    # -- to implement -----------------------------------------------------------------------
    @abstractmethod
    def _command(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None, err: FeatureError, diag: StepDiagnostics) -> np.ndarray:
        """The unlimited twist (6,); ``err = current.error(desired)``, computed once by :meth:`step`."""

    @abstractmethod
    def is_converged(self, err: FeatureError, diag: StepDiagnostics) -> bool:
        """Whether the task is done, from this step's errors."""

    # -- shared -----------------------------------------------------------------------------
    def validate(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> None:
        try:
            current.check_matches(desired)
        except ValueError as e:
            raise ServoInputError(str(e)) from None
        # (a FeatureSet is finite by construction and read-only, so it is not re-checked here)
        if current.n_points < 4:
            raise ServoInputError(f"{self.name} needs at least 4 points, got {current.n_points}")
        if self.needs_lines and current.n_lines < 3:
            raise ServoInputError(f"{self.name} needs at least 3 lines, got {current.n_lines}")
        if self.uses_depth:
            if depth is None:
                raise ServoInputError(f"{self.name} needs depth estimates (run the active step first)")
            depth.check(current)

    def error(self, current: FeatureSet, desired: FeatureSet) -> FeatureError:
        """``current - desired`` as this law compares them (``FeatureSet.error``)."""
        return current.error(desired)

    def reset(self) -> None:
        """Forget any state carried between steps (call at the start of a new servo run)."""

    def _params_key(self) -> tuple:
        """The settings a law's kernel parameters are built from (laws with a kernel)."""
        raise NotImplementedError

    def _params(self):
        """``kernel_params()``, rebuilt only when :meth:`_params_key` changed (building it is
        most of a compiled step's fixed cost)."""
        key = self._params_key()
        cached = self.__dict__.get("_params_cache")
        if cached is None or cached[0] != key:
            cached = self._params_cache = (key, self.kernel_params())
        return cached[1]

    def _fast_step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None) -> StepResult | None:
        """The compiled step, or None to take the reference path (no kernel, or a case the
        kernel hands over: ill-conditioned matrices, bad input that must raise)."""
        return None

    def step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None = None) -> StepResult:
        """One control step. Raises :class:`ServoInputError` (no motion) on bad input."""
        if use_kernel(self.engine):
            res = self._fast_step(current, desired, depth)
            if res is not None:
                return res
        return self.reference_step(current, desired, depth)

    def _finish(self, twist: np.ndarray, scale: float, converged: bool, diag: StepDiagnostics) -> StepResult:
        """The result of a step (either engine): the limited twist and the limit's note."""
        if converged:
            return StepResult(twist=twist, diagnostics=diag, converged=True)
        diag.limited, diag.limit_scale = scale < 1.0, scale
        if scale < 1.0:
            diag.notes.append(limit_note(scale))
        return StepResult(twist=twist, diagnostics=diag, converged=False)

    def fallback_step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None = None) -> StepResult | None:
        """The step the loop executes instead when the mover refuses this law's step (the arm's
        joint limits or joint-step check, a world's reach), or None: the run stops with the
        refusal. None for every law but the proposed one (:class:`PartiallyDecoupledIBVS`'s
        ``refusal_fallback``)."""
        return None

    def reference_step(self, current: FeatureSet, desired: FeatureSet, depth: DepthEstimate | None = None) -> StepResult:
        """The NumPy step: validate, :meth:`_command`, convergence, limits."""
        self.validate(current, desired, depth)
        err = self.error(current, desired)
        diag = StepDiagnostics(errors=err.max_abs())
        twist = np.asarray(self._command(current, desired, depth, err, diag), dtype=float)
        if not np.all(np.isfinite(twist)):
            raise ServoInputError(f"{self.name} produced a non-finite command: {twist}")
        if self.is_converged(err, diag):
            return self._finish(np.zeros(6), 1.0, True, diag)
        return self._finish(*limit_step(twist, self.limits), False, diag)
