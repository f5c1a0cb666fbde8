"""What moves N cameras at once in the batched engine (:func:`~sensiservo.sim.batch.run_batch`):
:class:`BatchIdealMover` (:class:`~sensiservo.sim.movers.IdealMover` per scene) and
:class:`BatchArmMover` (:class:`~sensiservo.sim.arm_mover.ArmMover` per scene: eq. (36), the
UP6's closed-form IK on :class:`~sensiservo.robot.BatchArm`, joint limits, the joint-step
check, the retries at 1/2, 1/4, 1/8 of a refused step, the repeatability noise from each
scene's own generator in the single loop's order).

Both take the scene rows ``idx`` they act on and poses as ``(k, 4, 4)`` arrays (camera in the
target frame), and return per row None or the reason the single mover's
:class:`~sensiservo.sim.movers.MotionRefused` would give, in the same words.
"""

from __future__ import annotations

import numpy as np
from spatialmath import SE3

from ..features.poses import rigid_inverse
from ..robot import BatchArm, PaperSetup, PoseCommandError, PoseNoise
from ..robot.kinematics import se3_exp
from .arm_rules import RETRIES, arm_setup, refused_after_retries

__all__ = ["BatchIdealMover", "BatchArmMover"]


class BatchIdealMover:
    """:class:`~sensiservo.sim.movers.IdealMover` for N scenes, each with its own hand-eye error
    ``E`` (None: none): the camera really moves by ``E step E^-1``, the reported motion is ``step``."""

    needs_rng = False

    def __init__(self, hand_eye_error: list[SE3 | None]):
        self.E = np.stack([np.eye(4) if e is None else np.asarray(e.A, float) for e in hand_eye_error])
        self.Einv = np.stack([np.eye(4) if e is None else np.asarray(e.inv().A, float) for e in hand_eye_error])
        self.has_E = np.array([e is not None for e in hand_eye_error])

    def start(self, idx, T, rngs=None):
        return T, [None] * len(idx)

    def move(self, idx, T, step, twist=None):
        actual = np.where(self.has_E[idx][:, None, None], self.E[idx] @ step @ self.Einv[idx], step)
        return T @ actual, step, [None] * len(idx)


class BatchArmMover:
    """:class:`~sensiservo.sim.arm_mover.ArmMover` for N scenes of one setup (board placement,
    hand-eye), one desired pose, each scene with its own hand-eye error (what the controller
    believes: ``T_ec E``) and, with ``noise``, its own generator (the one its sensor draws from,
    as ``run_method`` shares one generator between sensor and arm)."""

    def __init__(
        self,
        n_scenes: int,
        setup: PaperSetup | None = None,
        noise: PoseNoise | None = None,
        hand_eye_error: list[SE3 | None] | None = None,
        max_joint_step_deg: float = 30.0,
        T_desired: SE3 | None = None,
        retries: int = RETRIES,
    ):
        self.setup = setup or arm_setup()
        self.noise = noise
        self.needs_rng = bool(noise is not None and noise.active)
        he = [None] * n_scenes if hand_eye_error is None else list(hand_eye_error)
        if len(he) != n_scenes:
            raise ValueError("BatchArmMover: one hand-eye error (or None) per scene")
        T_ec = np.asarray(self.setup.T_ec.A, float)
        self.T_ec = T_ec
        self.T_ec_b = np.stack([T_ec if e is None else T_ec @ np.asarray(e.A, float) for e in he])  # believed
        self.T_ec_b_inv = rigid_inverse(self.T_ec_b)
        self.T_bt = np.asarray(self.setup.T_base_target.A, float)
        self.T_tb = rigid_inverse(self.T_bt)
        self.T_ce = rigid_inverse(T_ec)
        self.max_joint_step_deg, self.T_desired, self.retries = max_joint_step_deg, T_desired, int(retries)
        self.n_scenes = n_scenes
        self.arm: BatchArm | None = None

    @classmethod
    def for_scenario(cls, sc, n_scenes: int, hand_eye_error: list[SE3 | None] | None = None) -> "BatchArmMover":
        """The mover of ``n_scenes`` trials of scenario ``sc`` (its ``[robot]`` section and desired
        pose, as :meth:`ArmMover.for_scenario`), with each trial's hand-eye error."""
        r = sc.robot
        return cls(
            n_scenes, arm_setup(r.board_pose_mm_deg, r.hand_eye_pose_mm_deg), noise=PoseNoise.up6() if r.pose_noise else None,
            hand_eye_error=hand_eye_error, max_joint_step_deg=r.max_joint_step_deg, T_desired=sc.desired_pose(),
        )  # fmt: skip

    def _camera(self, T_be: np.ndarray) -> np.ndarray:
        """The true camera poses (target frame) of measured flange poses ``T_be (k, 4, 4)``."""
        return self.T_tb @ T_be @ self.T_ec

    def start(self, idx, T, rngs=None):
        """:meth:`ArmMover.start` for rows ``idx``: stand at the desired configuration, then the
        continuous point-to-point move to the flange pose that puts each camera at ``T[i]``."""
        idx = np.asarray(idx)
        q0 = self.setup.q_desired
        reasons: list[str | None] = [None] * len(idx)
        if self.T_desired is not None:
            try:
                q0 = self.setup.reach(self.T_desired)
            except PoseCommandError as e:  # every scene stops as the single mover does
                return T, [f"desired pose: {e}"] * len(idx)
        if self.needs_rng and rngs is None:
            raise ValueError("BatchArmMover: pose noise needs the scenes' generators")
        self.arm = BatchArm(
            self.setup.robot, np.repeat(q0[None], self.n_scenes, 0), max_joint_step_deg=self.max_joint_step_deg, noise=self.noise, rngs=rngs,
        )  # fmt: skip
        err = self.arm.move_to(idx, self.T_bt @ T @ self.T_ce, continuous=True)
        for i, e in enumerate(err):
            if e is not None:
                reasons[i] = f"initial pose: {e}"
        return self._camera(self.arm.measured(idx)), reasons

    def move(self, idx, T, step, twist=None):
        """:meth:`ArmMover.move` for rows ``idx``: ``step (k, 4, 4)`` = ``SE3.Exp(twist)``; a refused
        step is retried at 1/2, 1/4, ... of ``twist`` (None: the steps' logarithms, when needed). Returns the new true camera poses, the
        executed motions (from the measured poses, through the believed hand-eye) and the reasons."""
        idx = np.asarray(idx)
        k = len(idx)
        first: list = [None] * k
        done = np.zeros(k, bool)
        T_be0 = self.arm.measured(idx)  # a refused row does not move: its pose holds for the retries
        M = step
        rows = np.arange(k)
        for r in range(self.retries + 1):
            s = idx[rows]
            T_cmd = T_be0[rows] @ (self.T_ec_b[s] @ M @ self.T_ec_b_inv[s])  # eq. (36)
            err = self.arm.command(s, T_cmd)
            failed = []
            for j, e in enumerate(err):
                if e is None:
                    done[rows[j]] = True
                else:
                    first[rows[j]] = first[rows[j]] or e
                    failed.append(j)
            rows = rows[failed]
            if not len(rows):
                break
            if twist is None:  # only a refused step needs its twist
                twist = np.stack([SE3(S, check=False).log(twist=True) for S in step])
            M = se3_exp(twist[rows] * 0.5 ** (r + 1))
        reasons: list[str | None] = [None] * k
        for i in np.flatnonzero(~done):
            reasons[i] = refused_after_retries(first[i], self.retries)
        T_be1 = self.arm.measured(idx)
        executed = rigid_inverse(T_be0 @ self.T_ec_b[idx]) @ (T_be1 @ self.T_ec_b[idx])
        return self._camera(T_be1), executed, reasons
