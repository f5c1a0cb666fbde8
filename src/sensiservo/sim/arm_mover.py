"""The UP6 as the loop's mover: camera steps become flange pose commands (eq. 36), IK, limits.

A step the arm refuses (:class:`~sensiservo.robot.PoseCommandError`: unreachable, joint limit,
joint step) is retried at half the scale, then a quarter, ... (:data:`RETRIES` times, the step's
twist scaled); the motion reported to the loop is the one actually made, from the measured
poses. If every try is refused the run stops safely with
:class:`~sensiservo.sim.movers.MotionRefused`.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from spatialmath import SE3

from ..robot import CompiledArm, PaperSetup, PoseCommandArm, PoseCommandError, PoseNoise, execute_camera_step, paper_setup
from .movers import MotionRefused

__all__ = ["ArmMover", "RETRIES", "arm_setup", "refused_after_retries"]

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


class ArmMover:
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
        self.arm: PoseCommandArm | CompiledArm | None = None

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

    def start(self, T_tc: SE3) -> SE3:
        """Stand at the desired configuration, then joint-move to the flange pose that puts the
        camera at ``T_tc``: the configuration reached from the desired one along the Cartesian
        path (``continuous``), so each joint's turn (the wrist roll's 2 pi k) is the one the
        servo undoes on its way back, not an equivalent from which that way leaves the range."""
        q0 = self.setup.q_desired
        if self.T_desired is not None:
            try:
                q0 = self.setup.reach(self.T_desired)
            except PoseCommandError as e:
                raise MotionRefused(f"desired pose: {e}") from None
        make = self.setup.compiled_arm if self.compiled else self.setup.arm
        self.arm = make(q0, noise=self.noise, rng=self.rng, max_joint_step_deg=self.max_joint_step_deg)
        try:
            # continuous with the desired configuration: the servo's way back stays in the joint ranges
            self.arm.move_to_pose(self.setup.ee_pose_for_camera(T_tc), continuous=True)
        except PoseCommandError as e:
            raise MotionRefused(f"initial pose: {e}") from None
        return self.setup.camera_in_target(self.arm.measured_pose)

    def move(self, T_tc: SE3, step: SE3) -> tuple[SE3, SE3]:
        if self.arm is None:
            raise RuntimeError("ArmMover.move before start")
        first, M = None, step
        for k in range(self.retries + 1):
            try:
                cs = execute_camera_step(self.arm, self.T_ec_believed, M)
                break
            except PoseCommandError as e:
                first = first or e
                M = SE3.Exp(SE3(step).log(twist=True) * 0.5 ** (k + 1))
        else:
            raise MotionRefused(refused_after_retries(first, self.retries)) from None
        return self.setup.camera_in_target(self.arm.measured_pose), cs.executed

    def state(self) -> dict:
        return {"q": self.arm.q, "T_be": self.arm.measured_pose} if self.arm is not None else {}
