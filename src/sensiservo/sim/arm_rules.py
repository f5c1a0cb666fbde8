"""What the arm movers share (:class:`~sensiservo.sim.arm_mover.ArmMover`, one scene, and
:class:`~sensiservo.sim.batch_movers.BatchArmMover`, N scenes): the setups by placement, built
once per process, and the retry rule of a refused step with its wording."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from spatialmath import SE3

from ..robot import PaperSetup, paper_setup

__all__ = ["RETRIES", "arm_setup", "refused_after_retries"]

RETRIES = 3  # a refused step is tried again at 1/2, 1/4 and 1/8 of its twist


def refused_after_retries(first, retries: int) -> str:
    """The refusal of a step the arm refused at full scale (``first``, its refusal) and at each
    of ``retries`` halvings."""
    tried = ", ".join(f"1/{2**k}" for k in range(1, retries + 1))
    return f"{first}" + (f" (also refused at {tried} of the step)" if retries else "")


@lru_cache(maxsize=16)
def _setup(board_mm_deg: tuple | None, hand_eye_mm_deg: tuple | None) -> PaperSetup:
    """A setup, built once per process and placement (it solves IK for the nominal joints;
    nothing in it is mutated by the arms built from it)."""
    return paper_setup(T_ec=_pose(hand_eye_mm_deg), T_base_target=_pose(board_mm_deg))


def _pose(p: tuple | None) -> SE3 | None:
    """``[x, y, z (mm), rotation vector (deg)]`` as an SE3 (None stays None: the default)."""
    if p is None:
        return None
    p = np.asarray(p, dtype=float)
    return SE3.Rt(SE3.EulerVec(np.radians(p[3:])).R, p[:3] * 1e-3)


def arm_setup(board_mm_deg=None, hand_eye_mm_deg=None) -> PaperSetup:
    """The (cached) setup for a board placement in the robot base frame and a hand-eye (camera
    in the flange frame), each ``[x, y, z (mm), rx, ry, rz (rotation vector, deg)]``; None:
    :data:`~sensiservo.robot.DEFAULT_T_BASE_TARGET` / :data:`~sensiservo.robot.DEFAULT_T_EC`.
    Raises :class:`~sensiservo.robot.PoseCommandError` if the nominal desired pose (480 mm in
    front of the board centre) is out of the arm's reach."""
    return _setup(_key(board_mm_deg), _key(hand_eye_mm_deg))


def _key(p) -> tuple | None:
    """A hashable cache key for a pose list."""
    return None if p is None else tuple(float(v) for v in p)
