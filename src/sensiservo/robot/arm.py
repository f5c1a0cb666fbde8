"""A pose-command arm, like the paper's UP6 controller, and the camera-to-end-effector motion
conversion of eq. (36).

Frames: ``T_be`` flange (end-effector) pose in the robot base frame, ``T_ec`` camera pose in the
flange frame (hand-eye, fixed), so the camera pose is ``T_bc = T_be T_ec``. A camera motion
``M_c`` is the new camera frame expressed in the old one (``T_bc' = T_bc M_c``; for a servo twist
``M_c = SE3.Exp(twist)``). Then ``T_be' = T_bc M_c T_ec^-1 = T_be (T_ec M_c T_ec^-1)``: the flange
motion in the flange frame is ``M_e = T_ec M_c T_ec^-1`` -- the paper's
``T_e = M_ex T_ca M_ex^-1`` with ``M_ex = T_ec`` (see :func:`camera_motion_to_ee`).

Every refused command raises a :class:`PoseCommandError` and leaves the arm where it was;
nothing is clipped.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from spatialmath import SE3, SO3

from .kinematics import DHChain, so3_exp

__all__ = [
    "PoseCommandError",
    "UnreachablePose",
    "JointLimitError",
    "JointStepError",
    "PoseNoise",
    "PoseCommandArm",
    "camera_motion_to_ee",
    "CameraStep",
    "execute_camera_step",
    "pose_error",
    "limit_error",
    "unreachable_error",
    "step_error",
]


class PoseCommandError(RuntimeError):
    """A pose command the arm refused; the arm did not move."""


class UnreachablePose(PoseCommandError):
    """IK found no joints reaching the pose (to tolerance) from the current configuration."""


class JointLimitError(PoseCommandError):
    """The IK solution violates a joint limit."""


class JointStepError(PoseCommandError):
    """The IK solution is too far (in some joint) from the current joints for one command."""


def limit_error(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, what: str) -> JointLimitError | None:
    """The refusal of joints ``q`` outside ``[lo, hi]`` (None: inside), naming every joint out."""
    bad = np.flatnonzero((q < lo) | (q > hi))
    if not bad.size:
        return None
    detail = ", ".join(f"joint {i + 1}: {np.degrees(q[i]):.2f} deg not in [{np.degrees(lo[i]):.1f}, {np.degrees(hi[i]):.1f}]" for i in bad)
    return JointLimitError(f"{what} violate the joint limits ({detail})")


def unreachable_error(t: np.ndarray, tol_m: float, tol_rad: float, restarts: int) -> UnreachablePose:
    """The refusal of a flange pose at ``t`` (m) no IK candidate reaches."""
    return UnreachablePose(
        f"no IK solution reaches the pose (t = {np.round(np.asarray(t) * 1e3, 1).tolist()} mm) to {tol_m:g} m / {tol_rad:g} rad "
        f"from {'the current joints' if restarts == 0 else f'{restarts + 2} starts'}: out of reach"
    )


def step_error(dq: np.ndarray, max_step: float) -> JointStepError | None:
    """The refusal of a joint motion ``dq`` (rad) larger than ``max_step`` in some joint (None: within)."""
    step = np.abs(dq)
    if not np.any(step > max_step):
        return None
    i = int(np.argmax(step))
    return JointStepError(f"joint {i + 1} would move {np.degrees(step[i]):.1f} deg in one command (max {np.degrees(max_step):.1f})")


def pose_error(T_a: SE3, T_b: SE3) -> tuple[float, float]:
    """(translation distance (m), rotation angle (rad)) between two poses."""
    return _pose_error(T_a.A, T_b.A)


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle) of a rotation matrix; its norm is accurate at any angle,
    its axis loses accuracy near pi (where only the Jacobian prediction uses it)."""
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = float(np.linalg.norm(v))
    th = np.arctan2(s, 0.5 * (np.trace(R) - 1.0))
    return v * (th / s) if s > 1e-15 else v


def _pose_error(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """:func:`pose_error` of two 4x4 arrays (the IK's inner loop avoids SE3 objects)."""
    return float(np.linalg.norm(B[:3, 3] - A[:3, 3])), float(np.linalg.norm(_rotvec(A[:3, :3].T @ B[:3, :3])))


def camera_motion_to_ee(M_c: SE3, T_ec: SE3) -> SE3:
    """Eq. (36): the flange motion (in the flange frame) that moves the camera by ``M_c`` (in the
    camera frame): ``M_e = T_ec M_c T_ec^-1``, i.e. the paper's ``T_e = M_ex T_ca M_ex^-1`` with
    ``M_ex = T_ec``, the camera pose in the end-effector frame (the matrix mapping camera
    coordinates to end-effector coordinates). Reading ``M_ex`` as the map from end-effector to
    camera coordinates (``T_ce``) with the printed order would be wrong (tests/test_robot.py::
    test_eq36_printed_order_with_T_ce_is_wrong)."""
    return T_ec * M_c * T_ec.inv()


@dataclass(frozen=True)
class PoseNoise:
    """Pose-repeatability noise: the executed flange pose is ``T_cmd * SE3.Rt(R, t)`` with ``t`` ~
    N(0, sigma_mm^2) per axis and ``R = exp(w)``, ``w`` ~ N(0, sigma_deg^2) per axis, both in the
    flange frame. The UP6's published repeatability is +/-0.08 mm; :meth:`up6` reads it as 3 sigma."""

    sigma_mm: float = 0.0
    sigma_deg: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma_mm) and np.isfinite(self.sigma_deg) and self.sigma_mm >= 0 and self.sigma_deg >= 0):
            raise ValueError("PoseNoise: sigmas must be finite and >= 0")

    @classmethod
    def up6(cls, sigma_deg: float = 0.0) -> "PoseNoise":
        return cls(sigma_mm=0.08 / 3.0, sigma_deg=sigma_deg)

    @property
    def active(self) -> bool:
        return self.sigma_mm > 0 or self.sigma_deg > 0

    def sample(self, rng: np.random.Generator) -> SE3:
        t, w = self.draw(rng)
        return SE3.Rt(SO3.Exp(w).R, t)

    def sample_matrices(self, rngs) -> np.ndarray:
        """:meth:`sample` of each generator as ``(k, 4, 4)`` arrays, from the same draws (the
        compiled arm's)."""
        tw = np.array([np.concatenate(self.draw(r)) for r in rngs]).reshape(-1, 6)
        T = np.zeros((len(tw), 4, 4))
        T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = so3_exp(tw[:, 3:]), tw[:, :3], 1.0
        return T

    def draw(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The translation (m) and rotation vector (rad) of one sample, in the draw order."""
        t = rng.normal(0.0, self.sigma_mm * 1e-3, 3)
        w = rng.normal(0.0, np.radians(self.sigma_deg), 3)
        return t, w


_ETS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # rtb.DHRobot -> its rtb.ETS


class PoseCommandArm:
    """Joint state plus a pose-command interface (the controller accepts flange poses only).

    ``command_pose(T)`` solves IK (:meth:`solve`: the solution nearest the current joints),
    verifies it with ``fkine`` to ``tol_m`` / ``tol_rad``, checks the joint limits and that no
    joint moves more than ``max_joint_step_deg``, then moves. With ``noise`` the executed pose is
    the command times a random repeatability error (``rng``); the joints are those of the
    executed pose, and :attr:`measured_pose` (what the controller reports, ``fkine(q)``)
    differs from :attr:`commanded_pose`.
    """

    def __init__(
        self,
        robot,
        q0,
        *,
        max_joint_step_deg: float = 30.0,
        noise: PoseNoise | None = None,
        rng: np.random.Generator | None = None,
        tol_m: float = 1e-6,
        tol_rad: float = 1e-6,
        ilimit: int = 100,
    ) -> None:
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (robot.n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be {robot.n} finite joint angles (rad)")
        if not (max_joint_step_deg > 0):
            raise ValueError("max_joint_step_deg must be > 0")
        self.robot = robot
        if isinstance(robot, DHChain):  # our model: the reference solves on its roboticstoolbox twin
            robot = robot.to_rtb()
        # roboticstoolbox rebuilds the ETS (deep-copying the links, ~1 ms) inside every DHRobot
        # call; solving on one cached ETS per model with the compiled ik_LM is ~20x faster than
        # DHRobot.ikine_LM
        self._ets = _ETS.get(robot) or _ETS.setdefault(robot, robot.ets())
        self._lo, self._hi = np.asarray(robot.qlim[0], float), np.asarray(robot.qlim[1], float)
        self.max_joint_step = float(np.radians(max_joint_step_deg))
        self.noise = noise or PoseNoise()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.tol_m, self.tol_rad, self.ilimit = float(tol_m), float(tol_rad), int(ilimit)
        self._check_limits(q0, "initial joints")
        self._q = q0.copy()
        self._commanded = self.measured_pose
        self.n_commands = 0

    # -- state -------------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self._q.copy()

    @property
    def measured_pose(self) -> SE3:
        """The executed flange pose as the controller reports it (forward kinematics of the joints)."""
        return self._ets.fkine(self._q)

    @property
    def commanded_pose(self) -> SE3:
        return SE3(self._commanded)

    def camera_pose(self, T_ec: SE3) -> SE3:
        """Measured camera pose in the base frame."""
        return self.measured_pose * T_ec

    # -- IK ----------------------------------------------------------------------------------
    def _check_limits(self, q: np.ndarray, what: str) -> None:
        e = limit_error(q, self._lo, self._hi, what)
        if e is not None:
            raise e

    def _nearest_turn(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Each joint's 2 pi k equivalent nearest ``ref`` inside the limits (nearest overall if
        none is inside). LM does not wrap, but a long search can end a turn away; and a wrist
        roll of +/-360 deg has two equivalents inside its range, of which only the nearer one
        is continuous."""
        if np.all((np.abs(q - ref) <= np.pi) & (q >= self._lo) & (q <= self._hi)):
            return q  # already the nearest, and inside (the common case)
        k = np.arange(-2, 3)[:, None]
        cand = q + 2 * np.pi * k  # (5, n)
        inside = (cand >= self._lo) & (cand <= self._hi)
        dist = np.abs(cand - ref) + np.where(inside, 0.0, 100.0)
        return cand[np.argmin(dist, axis=0), np.arange(q.size)]

    def _lm(self, A: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
        """One roboticstoolbox LM search from ``q0`` (compiled ``ETS.ik_LM``); the joints if
        they reach the pose ``A`` (4x4) to tolerance."""
        sol = self._ets.ik_LM(A, q0=q0, ilimit=self.ilimit, slimit=1, tol=1e-24, joint_limits=False)
        q = np.asarray(sol.q, dtype=float)
        dt, dr = _pose_error(self._ets.eval(q), A)
        return q if (dt <= self.tol_m and dr <= self.tol_rad) else None

    def _track(self, A: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
        """Follow the straight Cartesian path from ``fkine(q0)`` to ``A`` in pieces of at most
        20 mm / 5 deg, one LM search per piece seeded with the previous solution: the solution
        continuous with ``q0`` when a single search converges to another branch."""
        A0 = self._ets.eval(q0)
        dt, dr = _pose_error(A0, A)
        n = int(np.clip(np.ceil(max(dt / 0.02, dr / np.radians(5.0))), 2, 64))
        T0, T1, q = SE3(A0, check=False), SE3(A, check=False), q0
        for s in np.arange(1, n + 1) / n:
            q = self._lm(A if s == 1 else T0.interp(T1, s).A, q)
            if q is None:
                return None
        return q

    def _implied_motion(self, q: np.ndarray, A: np.ndarray) -> float:
        """Largest joint motion a first-order (Jacobian) step from ``q`` to ``A`` implies (rad)."""
        A0 = self._ets.eval(q)
        d = np.concatenate([A[:3, 3] - A0[:3, 3], _rotvec(A[:3, :3] @ A0[:3, :3].T)])
        dq = np.linalg.lstsq(self._ets.jacob0(q), d, rcond=None)[0]
        return float(np.max(np.abs(dq)))

    def solve(self, T_base_ee: SE3, seed=None, restarts: int = 0, rng_seed: int = 0, continuous: bool = False) -> np.ndarray:
        """The joints reaching ``T_base_ee`` (verified) inside the limits that are nearest ``seed``
        (default: the current joints; nearest = smallest largest-joint motion). Does not move.

        Candidates, all found by roboticstoolbox's LM: one search seeded with ``seed`` (accepted
        at once when it is inside the limits and its motion is within twice what the Jacobian
        step implies, plus 0.1 deg -- the same branch); otherwise also the Cartesian path tracked from ``seed`` in small
        pieces (:meth:`_track`). ``restarts > 0`` (point-to-point positioning) adds the
        flipped wrist of ``seed`` and ``restarts`` random starts within the limits. Every
        joint is taken at its 2 pi k equivalent nearest ``seed`` (the wrist roll uses its
        whole +/-360 deg range; nothing wraps). Raises :class:`UnreachablePose` if no
        candidate reaches the pose, :class:`JointLimitError` if those that do violate a limit.

        ``continuous``: the solution reached from ``seed`` along the straight Cartesian path
        (:meth:`_track`, shortest rotation), when it is inside the limits, whatever its distance;
        the rules above otherwise. A joint of a 2 pi k family (the wrist roll T, +/-360 deg) then
        holds the turn the pose made: a pose turned 175 deg about the flange axis from the seed is
        joint T + ~175 deg, not the -185 deg equivalent a few degrees nearer the seed, from which
        the shortest turn back runs T past its limit (issue 23: the suite-like 175 deg pure turn
        at 800 mm stopped at step 21 with "joint 6 would move 354.6 deg")."""
        seed = self._q if seed is None else np.asarray(seed, dtype=float)
        A = T_base_ee.A
        if continuous:
            q = self._track(A, seed)
            if q is not None and np.all((q >= self._lo) & (q <= self._hi)):
                return q
        found: list[np.ndarray] = []

        def add(q) -> float | None:
            """Record a solution; its motion from the seed if it is inside the limits."""
            if q is None:
                return None
            found.append(self._nearest_turn(q, seed))
            inside = np.all((found[-1] >= self._lo) & (found[-1] <= self._hi))
            return float(np.max(np.abs(found[-1] - seed))) if inside else None

        motion = add(self._lm(A, seed))
        if motion is None or motion > 2 * self._implied_motion(seed, A) + np.radians(0.1):
            add(self._track(A, seed))
            if restarts > 0:
                flip = seed + np.array([0, 0, 0, np.pi, 0, np.pi])
                flip[4] = -seed[4]
                starts = [flip, *np.random.default_rng(rng_seed).uniform(self._lo, self._hi, (restarts, self.robot.n))]
                for q0 in starts:
                    add(self._lm(A, q0))
        ok = [q for q in found if np.all((q >= self._lo) & (q <= self._hi))]
        if ok:
            return min(ok, key=lambda q: (np.max(np.abs(q - seed)), np.linalg.norm(q - seed)))
        if found:
            self._check_limits(min(found, key=lambda q: np.max(np.abs(q - seed))), "IK solution joints")
        raise unreachable_error(T_base_ee.t, self.tol_m, self.tol_rad, restarts)

    # -- motion --------------------------------------------------------------------------------
    def _execute(self, T_cmd: SE3, q_cmd: np.ndarray) -> SE3:
        q = q_cmd
        if self.noise.active:
            q = self.solve(T_cmd * self.noise.sample(self.rng), seed=q_cmd)
        self._q, self._commanded = q, SE3(T_cmd)
        self.n_commands += 1
        return self.measured_pose

    def command_pose(self, T_base_ee: SE3) -> SE3:
        """Move the flange to ``T_base_ee``; return the measured executed pose. Raises
        :class:`UnreachablePose`, :class:`JointLimitError` or :class:`JointStepError` (state unchanged)."""
        q_cmd = self.solve(T_base_ee)
        e = step_error(q_cmd - self._q, self.max_joint_step)
        if e is not None:
            raise e
        return self._execute(T_base_ee, q_cmd)

    def move_to_pose(self, T_base_ee: SE3, restarts: int = 20, continuous: bool = False) -> SE3:
        """Point-to-point positioning (like a joint move to a taught point): no joint-step check,
        the wrist flip and random IK starts are candidates too (the nearest solution wins).
        Limits and reachability still apply. ``continuous``: the configuration reached along
        the Cartesian path from the current one when it is inside the limits (:meth:`solve`)."""
        return self._execute(T_base_ee, self.solve(T_base_ee, restarts=restarts, continuous=continuous))


@dataclass(frozen=True)
class CameraStep:
    commanded: SE3  # camera motion asked for (camera frame)
    executed: SE3  # camera motion executed, from the measured poses (noise included)
    T_bc_before: SE3  # measured camera poses in the base frame
    T_bc_after: SE3
    T_be_command: SE3  # the flange pose sent to the controller


def execute_camera_step(arm: PoseCommandArm, T_ec: SE3, step) -> CameraStep:
    """Execute one camera motion: ``step`` is an ``SE3`` (new camera frame in the old one) or a
    twist (6,) ``[v, w]`` in the camera frame (``SE3.Exp(twist)``). The flange command is the
    measured flange pose times eq. (36)'s ``M_e``; IK, checks and (noisy) execution as in
    :meth:`PoseCommandArm.command_pose`. Returns the executed camera motion from the measured
    poses -- what the depth estimators must be given. Raises :class:`PoseCommandError`."""
    if isinstance(step, SE3):
        M_c = SE3(step)
    else:
        tw = np.asarray(step, dtype=float)
        if tw.shape != (6,) or not np.all(np.isfinite(tw)):
            raise ValueError("step must be an SE3 or a finite twist (6,)")
        M_c = SE3.Exp(tw)
    T_be = arm.measured_pose
    T_bc0 = T_be * T_ec
    T_cmd = T_be * camera_motion_to_ee(M_c, T_ec)
    T_bc1 = arm.command_pose(T_cmd) * T_ec
    return CameraStep(M_c, T_bc0.inv() * T_bc1, T_bc0, T_bc1, T_cmd)
