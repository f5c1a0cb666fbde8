"""The outcome of one servo run: what a campaign row, ``summary.json`` and a study cell read.

Both loops produce it: :meth:`RunSummary.from_loop` reads a
:class:`~sensiservo.sim.loop.LoopResult`, :meth:`RunSummary.from_batch` one scene of a
:class:`~sensiservo.sim.batch.BatchResult`, with the same rules (steps as the paper counts
them, the final pose error from :func:`~sensiservo.sim.scene.pose_error_mm_deg`), so the two
engines give the same summary for the same scene (``tests/test_campaign.py``).

A campaign's outcome columns are the fields of :class:`RunSummary` (:meth:`RunSummary.columns`),
so a new per-run statistic is one field here plus its aggregate in ``sim.campaign.stats.method_stats``.

>>> from spatialmath import SE3
>>> from sensiservo.sim.loop import LoopResult
>>> r = LoopResult(converged=True, steps=4, reason="converged", pose_matrices=[SE3().A, SE3.Trans(0.003, 0, 0.004).A])
>>> s = RunSummary.from_loop(r, SE3())
>>> s.steps, round(s.final_pos_err_mm, 6), s.final_error[:3]
(5, 5.0, (3.0, 0.0, 4.0))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from spatialmath import SE3

from . import stops
from .scene import POSE_ERROR_KEYS, pose_error_mm_deg

__all__ = ["RunSummary", "paper_steps"]


def paper_steps(servo_steps: int, moved: bool) -> int:
    """Steps as the paper counts them (§IV-B): the servo steps plus the active first step, once
    it has been executed (a run stopped before any motion has taken none)."""
    return int(servo_steps) + (1 if moved else 0)


_KINDS = {"bool": bool, "int": int, "str": str, "float": float}


@dataclass(frozen=True)
class RunSummary:
    """One run. ``final_error``: the last pose w.r.t. the desired one, ``[x, y, z (mm), rx, ry,
    rz (deg)]`` (:data:`~sensiservo.sim.scene.POSE_ERROR_KEYS`), of the end-effector with an
    arm, of the camera otherwise. ``monitor_steps``: steps on which the proposed law's monitor
    reduced the rotation gain (§III-C)."""

    converged: bool
    steps: int  # the active step counted, as the paper does (:func:`paper_steps`)
    stop_reason: str
    final_error: tuple[float, ...]
    min_border_px: float  # smallest distance of a true corner to the image border over the run
    features_lost: bool
    monitor_steps: int

    @property
    def final_pos_err_mm(self) -> float:
        return math.sqrt(sum(e**2 for e in self.final_error[:3]))

    @property
    def final_rot_err_deg(self) -> float:
        """The rotation angle (the norm of the rotation vector)."""
        return math.sqrt(sum(e**2 for e in self.final_error[3:]))

    def error_dict(self) -> dict[str, float]:
        return dict(zip(POSE_ERROR_KEYS, self.final_error))

    # -- as a campaign row ---------------------------------------------------------------------
    @classmethod
    def columns(cls) -> dict[str, type]:
        """The outcome columns of a campaign row and their types, in file order:
        ``final_error`` becomes ``err_<key>`` and the two norms."""
        out: dict[str, type] = {}
        for f in fields(cls):
            if f.name == "final_error":
                out.update({f"err_{k}": float for k in POSE_ERROR_KEYS}, final_pos_err_mm=float, final_rot_err_deg=float)
            else:
                out[f.name] = _KINDS[f.type]
        return out

    def row(self) -> dict:
        """The values of :meth:`columns`."""
        out: dict = {}
        for f in fields(self):
            if f.name == "final_error":
                out.update({f"err_{k}": v for k, v in self.error_dict().items()})
                out.update(final_pos_err_mm=self.final_pos_err_mm, final_rot_err_deg=self.final_rot_err_deg)
            else:
                out[f.name] = getattr(self, f.name)
        return out

    # -- from the loops --------------------------------------------------------------------------
    @classmethod
    def from_loop(cls, result, T_desired: SE3, T_ec: SE3 | None = None) -> "RunSummary":
        """From a :class:`~sensiservo.sim.loop.LoopResult`. ``T_ec``: the camera in the
        end-effector frame (the error is then the end-effector's); None: the camera's. A run the
        mover refused to start has no pose: its error is NaN."""
        if result.poses:
            T_d, T = T_desired, result.poses[-1]
            if T_ec is not None:
                T_d, T = T_d * T_ec.inv(), T * T_ec.inv()
            error = _error(T_d, T)
        else:
            error = (math.nan,) * len(POSE_ERROR_KEYS)
        return cls(
            converged=bool(result.converged),
            steps=paper_steps(result.steps, len(result.poses) > 1),
            stop_reason=result.reason,
            final_error=error,
            min_border_px=float(result.min_border_px),
            features_lost=bool(result.features_lost),
            monitor_steps=sum(1 for r in result.results if r.diagnostics.monitor),
        )

    @classmethod
    def from_batch(cls, result, i: int, T_desired: SE3, T_ec: SE3 | None = None) -> "RunSummary":
        """From scene ``i`` of a :class:`~sensiservo.sim.batch.BatchResult`, as :meth:`from_loop`
        (``T_ec``: the arm's camera in the end-effector frame; a scene the mover refused to
        start has a NaN error)."""
        if result.started[i]:
            T_d, T = T_desired, SE3(result.poses[i], check=False)
            if T_ec is not None:
                T_d, T = T_d * T_ec.inv(), T * T_ec.inv()
            error = _error(T_d, T)
        else:
            error = (math.nan,) * len(POSE_ERROR_KEYS)
        return cls(
            converged=bool(result.converged[i]),
            steps=paper_steps(result.steps[i], bool(result.moved[i])),
            stop_reason=result.reason[i],
            final_error=error,
            min_border_px=float(result.min_border_px[i]),
            features_lost=stops.kind_of(result.reason[i]) == stops.FEATURES_LOST,
            monitor_steps=int(result.monitor_steps[i]),
        )


def _error(T_desired: SE3, T: SE3) -> tuple[float, ...]:
    return tuple(float(v) for v in pose_error_mm_deg(T_desired, T))
