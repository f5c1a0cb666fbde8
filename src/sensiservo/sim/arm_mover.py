"""The UP6 as the loop's mover: camera steps become flange pose commands (eq. 36), IK, limits.

A refused command (:class:`~sensiservo.robot.PoseCommandError`: unreachable, joint limit,
joint step) stops the run safely as :class:`~sensiservo.sim.movers.MotionRefused`.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from spatialmath import SE3

from ..robot import PaperSetup, PoseCommandArm, PoseCommandError, PoseNoise, execute_camera_step, paper_setup
from .movers import MotionRefused

__all__ = ["ArmMover"]


@lru_cache(maxsize=1)
def _default_setup() -> PaperSetup:
    """The default paper setup, built once per process (it solves IK for the desired joints;
    nothing in it is mutated by the arms built from it)."""
    return paper_setup()


class ArmMover:
    """Moves the camera with the arm of ``setup`` (default :func:`~sensiservo.robot.paper_setup`).

    ``hand_eye_error`` ``E``: the controller believes the camera is at ``T_ec E`` on the flange;
    it uses that belief to convert camera steps to flange commands (eq. 36) and to compute the
    executed camera motion from the measured flange poses (what the depth estimator gets),
    while the true camera moves with the true ``T_ec``. ``noise``: pose repeatability.
    """

    def __init__(
        self,
        setup: PaperSetup | None = None,
        noise: PoseNoise | None = None,
        rng: np.random.Generator | None = None,
        hand_eye_error: SE3 | None = None,
        max_joint_step_deg: float = 30.0,
    ):
        self.setup = setup or _default_setup()
        self.noise = noise
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.T_ec_believed = self.setup.T_ec * hand_eye_error if hand_eye_error is not None else self.setup.T_ec
        self.max_joint_step_deg = max_joint_step_deg
        self.arm: PoseCommandArm | None = None

    def start(self, T_tc: SE3) -> SE3:
        """Joint move from the desired configuration to the flange pose that puts the camera at ``T_tc``."""
        self.arm = self.setup.arm(noise=self.noise, rng=self.rng, max_joint_step_deg=self.max_joint_step_deg)
        try:
            self.arm.move_to_pose(self.setup.ee_pose_for_camera(T_tc))
        except PoseCommandError as e:
            raise MotionRefused(f"initial pose: {e}") from None
        return self.setup.camera_in_target(self.arm.measured_pose)

    def move(self, T_tc: SE3, step: SE3) -> tuple[SE3, SE3]:
        if self.arm is None:
            raise RuntimeError("ArmMover.move before start")
        try:
            cs = execute_camera_step(self.arm, self.T_ec_believed, step)
        except PoseCommandError as e:
            raise MotionRefused(str(e)) from None
        return self.setup.camera_in_target(self.arm.measured_pose), cs.executed

    def state(self) -> dict:
        return {"q": self.arm.q, "T_be": self.arm.measured_pose} if self.arm is not None else {}
