"""Per-step motion limits and convergence thresholds (paper §IV-B)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StepLimits", "Thresholds", "limit_step", "limit_steps", "LIMIT_RULES"]


LIMIT_RULES = ("scale", "per_axis")


@dataclass(frozen=True)
class StepLimits:
    """Largest camera motion per control step, per axis: the paper's 5 deg and 200 mm.

    ``rule`` says what happens to a step over a limit:

    - ``"scale"`` (default): the whole step ``[v, w]`` is scaled by one factor until every axis
      fits. Its direction is kept, so the proposed law's compensation ``v_caw`` (eq. 24, linear
      in ``w``) still matches the rotation it was computed for.
    - ``"per_axis"``: each axis is clipped to its limit separately, as the paper's §IV-B words it
      ("the orientation adjustment of one step for each direction was limited to 5 deg"); the
      step's direction changes. The proposed law then clips ``w`` *before* computing ``v_caw``
      so that the compensation is the one for the rotation actually made. The ``paper`` preset
      of ``PartiallyDecoupledIBVS`` uses this rule.
    """

    max_rotation_rad: float = np.radians(5.0)
    max_translation_m: float = 0.200
    rule: str = "scale"

    def __post_init__(self) -> None:
        if not (self.max_rotation_rad > 0 and self.max_translation_m > 0):
            raise ValueError("StepLimits: limits must be > 0")
        if self.rule not in LIMIT_RULES:
            raise ValueError(f"StepLimits: rule must be one of {LIMIT_RULES}, got {self.rule!r}")


def limit_step(twist: np.ndarray, limits: StepLimits | None) -> tuple[np.ndarray, float]:
    """Apply the per-step limits to ``[v, w]`` by the limits' rule (see :class:`StepLimits`).

    Returns ``(twist, scale)``: for ``"scale"`` the factor applied (``<= 1``); for
    ``"per_axis"`` the smallest ratio of a clipped axis to its request (1 when nothing was
    clipped). ``scale < 1`` means the step was limited. It is :func:`limit_steps` on one twist.

    >>> limit_step(np.array([0.0, 0, 0.4, 0, 0, 0.0]), StepLimits())[1]
    0.5
    >>> limit_step(np.array([0.4, 0.1, 0, 0, 0, 0.0]), StepLimits(rule="per_axis"))[0][:2].tolist()
    [0.2, 0.1]
    """
    if limits is None:
        return twist, 1.0
    tw, scale = limit_steps(np.asarray(twist, dtype=float)[None], limits)
    return tw[0], float(scale[0])


def limit_steps(twists: np.ndarray, limits: StepLimits | None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`limit_step` of every row of ``twists (k, 6)``: ``(limited (k, 6), scales (k,))``."""
    twists = np.asarray(twists, dtype=float)
    if limits is None:
        return twists, np.ones(len(twists))
    if limits.rule == "per_axis":
        cap = np.array([limits.max_translation_m] * 3 + [limits.max_rotation_rad] * 3)
        clipped = np.clip(twists, -cap, cap)
        big = np.abs(twists) > cap
        with np.errstate(divide="ignore"):
            ratio = np.where(big, cap / np.where(big, np.abs(twists), 1.0), np.inf)
        return clipped, np.minimum(1.0, ratio.min(axis=1))
    t = np.max(np.abs(twists[:, :3]), axis=1)
    r = np.max(np.abs(twists[:, 3:]), axis=1)
    st = np.where(t > 0, limits.max_translation_m / np.where(t > 0, t, 1.0), np.inf)
    sr = np.where(r > 0, limits.max_rotation_rad / np.where(r > 0, r, 1.0), np.inf)
    scale = np.minimum(1.0, np.minimum(st, sr))
    return twists * scale[:, None], scale


@dataclass(frozen=True)
class Thresholds:
    """Convergence thresholds on feature errors (all must hold).

    ``angle`` (rad) applies to line angles and to theta-u; ``point`` and ``area`` are in
    normalized-plane units (docs/errata.md#tables-units: the paper's "mm" labels are unitless normalized
    values); ``log_depth`` is for the 2.5-D law's log(Z/Z*).
    """

    angle: float
    point: float
    area: float
    log_depth: float

    @classmethod
    def preset(cls, name: str, fx: float = 8e-3 / 4.4e-6) -> "Thresholds":
        """``"paper"``: 0.5 deg, 0.02, 0.01, 0.01 as printed (§IV-B, §IV-C).

        ``"tight"``: 0.05 deg, 0.5 px (= 0.5 / fx normalized; 2.75e-4 for the default camera),
        area 3e-4 (what a 0.5 px change of both distances does to an area of ~0.28:
        ``(d1 + d2) 0.5 / fx``), log-depth 1e-3 (0.5 mm at 0.48 m).
        """
        if name == "paper":
            return cls(angle=np.radians(0.5), point=0.02, area=0.01, log_depth=0.01)
        if name == "tight":
            px = 0.5 / fx
            return cls(angle=np.radians(0.05), point=px, area=1.1 * px, log_depth=1e-3)
        raise ValueError(f"unknown threshold preset {name!r}; choose 'paper' or 'tight'")
