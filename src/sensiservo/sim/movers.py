"""What the loop moves with: a camera step in, the new pose and the executed motion out.

The :class:`Mover` protocol, :class:`MotionRefused` (a mover's safe refusal) and the
feature-level :class:`IdealMover` (exactly the commanded increment, optionally through a
wrong hand-eye belief). The robot mover (eq. 36, inverse kinematics, joint limits) is
:class:`~sensiservo.sim.arm_mover.ArmMover`.

>>> from spatialmath import SE3
>>> T, executed = IdealMover().move(SE3.Trans(0, 0, -0.5), SE3.Trans(0.01, 0, 0))
>>> T.t.round(3).tolist(), executed.t.round(3).tolist()
([0.01, 0.0, -0.5], [0.01, 0.0, 0.0])
"""

from __future__ import annotations

from typing import Protocol

from spatialmath import SE3

__all__ = ["Mover", "MotionRefused", "IdealMover"]


class MotionRefused(RuntimeError):
    """The mover (robot) refused a command: unreachable, joint limits, ... The run stops safely."""


class Mover(Protocol):
    """Executes camera steps. May also define ``state() -> dict`` (logged after every move)."""

    def start(self, T_tc: SE3) -> SE3:
        """Put the camera at (or as near as the mover can to) ``T_tc``; return the actual pose."""

    def move(self, T_tc: SE3, step: SE3) -> tuple[SE3, SE3]:
        """Execute camera motion ``step`` (new camera frame in the old one) from ``T_tc``.
        Return ``(new pose, executed motion as measured)``; raise :class:`MotionRefused`."""


class IdealMover:
    """Moves the camera by exactly the commanded increment (``T <- T * step``).

    ``hand_eye_error`` ``E``: the controller believes the camera sits at ``T_ec E`` on the
    end-effector. It converts ``step`` to an end-effector motion with that belief (eq. 36),
    so the camera really moves by ``E step E^-1``, while the motion it reports (from the
    end-effector poses, through the same belief) is ``step``.
    """

    def __init__(self, hand_eye_error: SE3 | None = None):
        self.E = hand_eye_error

    def start(self, T_tc: SE3) -> SE3:
        return T_tc

    def move(self, T_tc: SE3, step: SE3) -> tuple[SE3, SE3]:
        actual = step if self.E is None else self.E * step * self.E.inv()
        return T_tc * actual, step
