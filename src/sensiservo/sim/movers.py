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

import numpy as np
from spatialmath import SE3

from ..features.poses import pose_matrix, rigid_inverse

__all__ = ["Mover", "MotionRefused", "MatrixMover", "matrix_mover", "IdealMover"]


class MotionRefused(RuntimeError):
    """The mover (robot) refused a command: unreachable, joint limits, ... The run stops safely."""


class Mover(Protocol):
    """Executes camera steps. May also define ``state() -> dict`` (logged after every move)."""

    def start(self, T_tc: SE3) -> SE3:
        """Put the camera at (or as near as the mover can to) ``T_tc``; return the actual pose."""

    def move(self, T_tc: SE3, step: SE3) -> tuple[SE3, SE3]:
        """Execute camera motion ``step`` (new camera frame in the old one) from ``T_tc``.
        Return ``(new pose, executed motion as measured)``; raise :class:`MotionRefused`."""


class MatrixMover:
    """A mover that works on 4 x 4 matrices, what the loops call: :meth:`start_matrix` and
    :meth:`move_matrix` (which may also be given the step's twist, for its retries); :meth:`start`
    and :meth:`move` are the :class:`Mover` protocol on top of them."""

    def start(self, T_tc: SE3 | np.ndarray) -> SE3:
        return SE3(self.start_matrix(pose_matrix(T_tc)), check=False)

    def move(self, T_tc: SE3 | np.ndarray, step: SE3 | np.ndarray) -> tuple[SE3, SE3]:
        T, executed = self.move_matrix(pose_matrix(T_tc), pose_matrix(step))
        return SE3(T, check=False), SE3(executed, check=False)

    def start_matrix(self, T_tc: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def move_matrix(self, T_tc: np.ndarray, step: np.ndarray, twist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


def matrix_mover(mover: Mover):
    """``(start(T), move(T, step, twist=None))`` on 4 x 4 matrices for the loops: a
    :class:`MatrixMover`'s own methods, unless a subclass redefines :meth:`~MatrixMover.start` or
    :meth:`~MatrixMover.move` (then those, as for any other :class:`Mover`, with ``SE3`` poses)."""
    cls = type(mover)
    if isinstance(mover, MatrixMover) and cls.start is MatrixMover.start and cls.move is MatrixMover.move:
        return mover.start_matrix, mover.move_matrix

    def start(T):
        return pose_matrix(mover.start(SE3(T, check=False)))

    def move(T, step, twist=None):
        T1, executed = mover.move(SE3(T, check=False), SE3(step, check=False))
        return pose_matrix(T1), pose_matrix(executed)

    return start, move


class IdealMover(MatrixMover):
    """Moves the camera by exactly the commanded increment (``T <- T * step``).

    ``hand_eye_error`` ``E``: the controller believes the camera sits at ``T_ec E`` on the
    end-effector. It converts ``step`` to an end-effector motion with that belief (eq. 36),
    so the camera really moves by ``E step E^-1``, while the motion it reports (from the
    end-effector poses, through the same belief) is ``step``.
    """

    def __init__(self, hand_eye_error: SE3 | None = None):
        self.E = hand_eye_error
        self._E = None if hand_eye_error is None else (pose_matrix(hand_eye_error), rigid_inverse(pose_matrix(hand_eye_error)))

    def start_matrix(self, T_tc: np.ndarray) -> np.ndarray:
        return T_tc

    def move_matrix(self, T_tc: np.ndarray, step: np.ndarray, twist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        actual = step if self._E is None else self._E[0] @ step @ self._E[1]
        return T_tc @ actual, step
