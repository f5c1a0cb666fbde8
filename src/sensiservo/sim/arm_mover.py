"""The UP6 as the loop's mover: camera steps become flange pose commands (eq. 36), IK, limits.

A step the arm refuses (:class:`~sensiservo.robot.PoseCommandError`: unreachable, joint limit,
joint step) is retried at half the scale, then a quarter, ... (:data:`RETRIES` times, the step's
twist scaled); the motion reported to the loop is the one actually made, from the measured
poses. If every try is refused the run stops safely with
:class:`~sensiservo.sim.movers.MotionRefused`.
"""

from __future__ import annotations

import numpy as np
from spatialmath import SE3

from ..features.poses import pose_matrix
from ..robot import CompiledArm, PaperSetup, PoseCommandArm, PoseCommandError, PoseNoise, execute_camera_step
from .arm_rules import RETRIES, arm_setup, refused_after_retries
from .batch_movers import BatchArmMover
from .movers import MatrixMover, MotionRefused

__all__ = ["ArmMover", "RETRIES", "arm_setup", "refused_after_retries"]

class ArmMover(MatrixMover):
    """Moves the camera with the arm of ``setup`` (default :func:`~sensiservo.robot.paper_setup`).

    :meth:`start`: the arm stands at the joints of ``T_desired`` (the camera's desired pose in
    the target frame; nearest the setup's nominal joints; None: the nominal joints), then makes
    a joint move to the initial pose. :meth:`move`: one camera step through eq. (36) and IK; a
    refused step is retried at 1/2, 1/4, ... of its twist (``retries`` times) before the run
    stops with :class:`MotionRefused`; the executed motion returned is the one the arm made.

    ``hand_eye_error`` ``E``: the controller believes the camera is at ``T_ec E`` on the flange;
    it uses that belief to convert camera steps to flange commands (eq. 36) and to compute the
    executed camera motion from the measured flange poses (what the depth estimator gets),
    while the true camera moves with the true ``T_ec``. ``noise``: pose repeatability.
    ``compiled``: the arm on the closed-form IK (:class:`~sensiservo.robot.CompiledArm`, the
    default); False: the reference :class:`~sensiservo.robot.PoseCommandArm` (roboticstoolbox).
    """

    def __init__(
        self,
        setup: PaperSetup | None = None,
        noise: PoseNoise | None = None,
        rng: np.random.Generator | None = None,
        hand_eye_error: SE3 | None = None,
        max_joint_step_deg: float = 30.0,
        T_desired: SE3 | None = None,
        retries: int = RETRIES,
        compiled: bool = True,
    ):
        self.setup = setup or arm_setup()
        self.noise = noise
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.T_ec_believed = self.setup.T_ec * hand_eye_error if hand_eye_error is not None else self.setup.T_ec
        self.max_joint_step_deg = max_joint_step_deg
        self.T_desired = T_desired
        self.retries = int(retries)
        self.compiled = bool(compiled)
        self.hand_eye_error = hand_eye_error
        self.arm: PoseCommandArm | CompiledArm | None = None
        self._batch: BatchArmMover | None = None  # the compiled arm: a one-scene batched mover, the batched engine's code

    @classmethod
    def for_scenario(cls, sc, rng: np.random.Generator | None = None, compiled: bool = True) -> "ArmMover":
        """The mover of a :class:`~sensiservo.sim.scenario.Scenario`: its ``[robot]`` section
        (placement, hand-eye, pose noise, joint step), its hand-eye error and desired pose."""
        r = sc.robot
        return cls(
            arm_setup(r.board_pose_mm_deg, r.hand_eye_pose_mm_deg),
            noise=PoseNoise.up6() if r.pose_noise else None,
            rng=rng,
            hand_eye_error=sc.hand_eye_error(),
            max_joint_step_deg=r.max_joint_step_deg,
            T_desired=sc.desired_pose(),
            compiled=compiled,
        )

    def start_matrix(self, T_tc: np.ndarray) -> np.ndarray:
        """Stand at the desired configuration, then joint-move to the flange pose that puts the
        camera at ``T_tc``: the configuration reached from the desired one along the Cartesian
        path (``continuous``), so each joint's turn (the wrist roll's 2 pi k) is the one the
        servo undoes on its way back, not an equivalent from which that way leaves the range."""
        if self.compiled:
            self._batch = BatchArmMover(
                1, self.setup, self.noise, [self.hand_eye_error], self.max_joint_step_deg, self.T_desired, self.retries,
            )  # fmt: skip
            T, (reason,) = self._batch.start(np.zeros(1, int), T_tc[None], rngs=[self.rng])
            self.arm = None if self._batch.arm is None else CompiledArm.of(self._batch.arm)
            if reason is not None:
                raise MotionRefused(reason)
            return T[0]
        q0 = self.setup.q_desired
        if self.T_desired is not None:
            try:
                q0 = self.setup.reach(self.T_desired)
            except PoseCommandError as e:
                raise MotionRefused(f"desired pose: {e}") from None
        self.arm = self.setup.arm(q0, noise=self.noise, rng=self.rng, max_joint_step_deg=self.max_joint_step_deg)
        try:
            # continuous with the desired configuration: the servo's way back stays in the joint ranges
            self.arm.move_to_pose(self.setup.ee_pose_for_camera(SE3(T_tc, check=False)), continuous=True)
        except PoseCommandError as e:
            raise MotionRefused(f"initial pose: {e}") from None
        return self.setup.camera_in_target(self.arm.measured_pose).A

    def move_matrix(self, T_tc: np.ndarray, step: np.ndarray, twist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One camera ``step`` (its ``twist``, if given, scales the retries; else its logarithm)."""
        if self.arm is None:
            raise RuntimeError("ArmMover.move before start")
        if self.compiled:
            T, executed, (reason,) = self._batch.move(np.zeros(1, int), T_tc[None], step[None], None if twist is None else twist[None])
            if reason is not None:
                raise MotionRefused(reason)
            return T[0], executed[0]
        first, M = None, SE3(step, check=False)
        for k in range(self.retries + 1):
            try:
                cs = execute_camera_step(self.arm, self.T_ec_believed, M)
                break
            except PoseCommandError as e:
                first = first or e
                if twist is None:  # only a refused step needs its twist
                    twist = M.log(twist=True)
                M = SE3.Exp(twist * 0.5 ** (k + 1))
        else:
            raise MotionRefused(refused_after_retries(first, self.retries)) from None
        return self.setup.camera_in_target(self.arm.measured_pose).A, cs.executed.A

    def state(self) -> dict:
        """The joints and the measured flange pose (base frame, 4 x 4)."""
        if self.arm is None:
            return {}
        return {"q": self.arm.q, "T_be": self.arm.measured_matrix if self.compiled else pose_matrix(self.arm.measured_pose)}
