"""The pose-command arm on the closed-form IK, for N arms at once (:class:`BatchArm`) or one
(:class:`CompiledArm`, :class:`~.arm.PoseCommandArm`'s interface).

The rules are :class:`~.arm.PoseCommandArm`'s -- the solution nearest the current joints,
each joint at its 2 pi k turn nearest them, the joint limits, the joint-step check, the
repeatability noise drawn from the arm's generator in the same order, the point-to-point and
continuous (Cartesian path) positioning -- with :meth:`DHChain.ik_nearest` in place of
roboticstoolbox's LM search, and the same refusals with the same words
(:func:`~.arm.limit_error`, :func:`~.arm.unreachable_error`, :func:`~.arm.step_error`).
``PoseCommandArm`` stays the reference: ``tests/test_kinematics.py`` runs both on the same
commands. Where they may differ: a local LM search that ends on another IK branch than the
nearest (at a singularity), which the reference then resolves by tracking the path -- to the
same branch in every case tested.
"""

from __future__ import annotations

import numpy as np
from spatialmath import SE3

from .arm import PoseCommandError, PoseNoise, _rotvec, limit_error, step_error, unreachable_error
from .kinematics import IK_LIMIT, IK_UNREACHABLE, DHChain, so3_exp

__all__ = ["BatchArm", "CompiledArm", "solve_poses"]

_PIECE_M, _PIECE_RAD = 0.02, np.radians(5.0)  # the reference's path pieces (PoseCommandArm._track)


def _rotvecs(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of ``(k, 3, 3)`` rotations (:func:`~.arm._rotvec` row by row)."""
    return np.stack([_rotvec(r) for r in R]) if len(R) else np.zeros((0, 3))


def _track(chain: DHChain, T: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`PoseCommandArm._track` for every row: the straight Cartesian path from
    ``fkine(seed)`` to ``T`` in pieces of at most 20 mm / 5 deg (2 to 64), each solved nearest
    the previous piece's joints (continuous turns). Returns the joints and whether every piece
    was reachable."""
    A0 = chain.fkine_array(seed)
    dt = np.linalg.norm(T[:, :3, 3] - A0[:, :3, 3], axis=1)
    w = _rotvecs(np.einsum("kji,kjl->kil", A0[:, :3, :3], T[:, :3, :3]))  # R0^T R1
    dr = np.linalg.norm(w, axis=1)
    n = np.clip(np.ceil(np.maximum(dt / _PIECE_M, dr / _PIECE_RAD)), 2, 64).astype(int)
    q, ok = seed.copy(), np.ones(len(T), bool)
    for j in range(1, int(n.max()) + 1):
        rows = np.flatnonzero(ok & (j <= n))
        if not len(rows):
            break
        s = j / n[rows]
        P = np.empty((len(rows), 4, 4))
        P[:, 3] = (0.0, 0.0, 0.0, 1.0)
        P[:, :3, :3] = A0[rows, :3, :3] @ so3_exp(w[rows] * s[:, None])  # geodesic, as SE3.interp
        P[:, :3, 3] = (1.0 - s)[:, None] * A0[rows, :3, 3] + s[:, None] * T[rows, :3, 3]
        last = j == n[rows]
        P[last] = T[rows[last]]
        qj, st = chain.ik_nearest(P, q[rows], continuous=True)
        ok[rows[st == IK_UNREACHABLE]] = False
        q[rows] = np.where((st == IK_UNREACHABLE)[:, None], q[rows], qj)
    return q, ok


def solve_poses(
    chain: DHChain, T, seed, *, restarts: int = 0, continuous: bool = False, tol_m: float = 1e-6, tol_rad: float = 1e-6
) -> tuple[np.ndarray, list[PoseCommandError | None]]:
    """:meth:`PoseCommandArm.solve` for flange poses ``T (k, 4, 4)`` from joints ``seed (k, n)``:
    the joints per row, and per row None or the refusal it would raise. ``restarts > 0``
    (point-to-point): the nearest solution inside the limits among all eight (the reference
    tries the flipped wrist and random starts); otherwise the nearest overall, refused when it
    leaves a limit. ``continuous``: first the joints tracked along the Cartesian path, when
    they are inside the limits."""
    T, seed = np.asarray(T, dtype=float), np.asarray(seed, dtype=float)
    lo, hi = chain.qlim
    q = np.full(seed.shape, np.nan)
    err: list[PoseCommandError | None] = [None] * len(T)
    todo = np.ones(len(T), bool)
    if continuous and len(T):
        qt, ok = _track(chain, T, seed)
        ok &= np.all((qt >= lo) & (qt <= hi), axis=1)
        q[ok], todo = qt[ok], ~ok
    rows = np.flatnonzero(todo)
    if len(rows):
        qn, st = chain.ik_nearest(T[rows], seed[rows], inside_only=restarts > 0)
        q[rows] = qn
        for i in np.flatnonzero(st == IK_UNREACHABLE):
            err[rows[i]] = unreachable_error(T[rows[i], :3, 3], tol_m, tol_rad, restarts)
        for i in np.flatnonzero(st == IK_LIMIT):
            err[rows[i]] = limit_error(qn[i], lo, hi, "IK solution joints")
    return q, err


class BatchArm:
    """``N`` pose-command arms of one model (:class:`DHChain`), one row of joints each, with
    :class:`~.arm.PoseCommandArm`'s rules. Every method takes the rows ``idx`` it acts on and
    returns per row None or the refusal (:class:`~.arm.PoseCommandError`); a refused row does
    not move. ``rngs``: each row's generator for the repeatability noise (needed with noise).
    """

    def __init__(
        self,
        chain: DHChain,
        q0,
        *,
        max_joint_step_deg: float = 30.0,
        noise: PoseNoise | None = None,
        rngs=None,
        tol_m: float = 1e-6,
        tol_rad: float = 1e-6,
    ) -> None:
        q0 = np.array(q0, dtype=float)
        if q0.ndim != 2 or q0.shape[1] != chain.n or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be (N, {chain.n}) finite joint angles (rad)")
        if not (max_joint_step_deg > 0):
            raise ValueError("max_joint_step_deg must be > 0")
        self.noise = noise or PoseNoise()
        if self.noise.active and (rngs is None or len(rngs) != len(q0)):
            raise ValueError("BatchArm: pose noise needs one generator per arm (rngs)")
        for q in q0:
            e = limit_error(q, chain.qlim[0], chain.qlim[1], "initial joints")
            if e is not None:
                raise e
        self.chain, self.q, self.rngs = chain, q0, rngs
        self.max_joint_step = float(np.radians(max_joint_step_deg))
        self.tol_m, self.tol_rad = float(tol_m), float(tol_rad)
        self.n_commands = np.zeros(len(q0), int)

    def measured(self, idx) -> np.ndarray:
        """The flange poses ``(k, 4, 4)`` of rows ``idx`` (forward kinematics of their joints)."""
        return self.chain.fkine_array(self.q[idx])

    def _solve(self, T, seed, **kw):
        return solve_poses(self.chain, T, seed, tol_m=self.tol_m, tol_rad=self.tol_rad, **kw)

    def command(self, idx, T_cmd) -> list[PoseCommandError | None]:
        """:meth:`PoseCommandArm.command_pose` for rows ``idx`` and flange poses ``T_cmd (k, 4, 4)``."""
        idx = np.asarray(idx)
        q_cmd, err = self._solve(T_cmd, self.q[idx])
        with np.errstate(invalid="ignore"):  # unreachable rows are NaN (and refused already)
            far = np.flatnonzero(np.max(np.abs(q_cmd - self.q[idx]), axis=1) > self.max_joint_step)
        for i in far:
            if err[i] is None:
                err[i] = step_error(q_cmd[i] - self.q[idx[i]], self.max_joint_step)
        return self._execute(idx, T_cmd, q_cmd, err)

    def move_to(self, idx, T, restarts: int = 20, continuous: bool = False) -> list[PoseCommandError | None]:
        """:meth:`PoseCommandArm.move_to_pose`: point-to-point, no joint-step check."""
        idx = np.asarray(idx)
        q, err = self._solve(T, self.q[idx], restarts=restarts, continuous=continuous)
        return self._execute(idx, T, q, err)

    def _execute(self, idx, T_cmd, q_cmd, err) -> list[PoseCommandError | None]:
        rows = np.array([i for i in range(len(idx)) if err[i] is None], dtype=int)
        if self.noise.active and len(rows):  # the executed pose: the command times the arm's error
            Tn = T_cmd[rows] @ self.noise.sample_matrices([self.rngs[idx[i]] for i in rows])
            qn, en = self._solve(Tn, q_cmd[rows])
            for i, e in zip(rows, en):
                err[i] = e
            q_cmd = q_cmd.copy()
            q_cmd[rows] = qn
        moved = np.array([err[i] is None for i in range(len(idx))], dtype=bool)
        self.q[idx[moved]] = q_cmd[moved]
        self.n_commands[idx[moved]] += 1
        return err


class CompiledArm:
    """One :class:`BatchArm` row behind :class:`~.arm.PoseCommandArm`'s interface (poses as
    ``SE3``, refusals raised): the arm of ``sensiservo run`` without roboticstoolbox.

    >>> from sensiservo.robot import paper_setup
    >>> setup = paper_setup()
    >>> arm = CompiledArm(setup.robot, setup.q_desired)
    >>> T = arm.command_pose(arm.measured_pose * SE3.Tz(0.01))
    >>> bool(np.allclose(T.A, (setup.robot.fkine(setup.q_desired) * SE3.Tz(0.01)).A, atol=1e-9))
    True
    """

    def __init__(self, robot: DHChain, q0, *, max_joint_step_deg: float = 30.0, noise: PoseNoise | None = None, rng=None, tol_m: float = 1e-6, tol_rad: float = 1e-6):
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (robot.n,):
            raise ValueError(f"q0 must be {robot.n} finite joint angles (rad)")
        rng = rng if rng is not None else np.random.default_rng(0)
        self._bind(BatchArm(robot, q0[None], max_joint_step_deg=max_joint_step_deg, noise=noise, rngs=[rng], tol_m=tol_m, tol_rad=tol_rad))

    @classmethod
    def of(cls, b: BatchArm) -> "CompiledArm":
        """The arm of a one-row :class:`BatchArm`, sharing its state (what the single-scene
        :class:`~sensiservo.sim.arm_mover.ArmMover` moves through the batched mover)."""
        if len(b.q) != 1:
            raise ValueError(f"CompiledArm.of: a one-row BatchArm, got {len(b.q)} rows")
        arm = cls.__new__(cls)
        arm._bind(b)
        return arm

    def _bind(self, b: BatchArm) -> None:
        self.robot, self._b, self._one = b.chain, b, np.zeros(1, int)
        self.rng = b.rngs[0] if b.rngs is not None else None

    @property
    def q(self) -> np.ndarray:
        return self._b.q[0].copy()

    @property
    def n_commands(self) -> int:
        return int(self._b.n_commands[0])

    @property
    def measured_pose(self) -> SE3:
        return SE3(self.measured_matrix, check=False)

    @property
    def measured_matrix(self) -> np.ndarray:
        """The measured flange pose as a 4 x 4 matrix (no SE3 built)."""
        return self._b.measured(self._one)[0]

    def camera_pose(self, T_ec: SE3) -> SE3:
        return self.measured_pose * T_ec

    @staticmethod
    def _raise(err) -> None:
        if err[0] is not None:
            raise err[0]

    def solve(self, T_base_ee: SE3, seed=None, restarts: int = 0, continuous: bool = False) -> np.ndarray:
        seed = self._b.q[0] if seed is None else np.asarray(seed, dtype=float)
        q, err = self._b._solve(T_base_ee.A[None], seed[None], restarts=restarts, continuous=continuous)
        self._raise(err)
        return q[0]

    def command_pose(self, T_base_ee: SE3) -> SE3:
        self._raise(self._b.command(self._one, T_base_ee.A[None]))
        return self.measured_pose

    def move_to_pose(self, T_base_ee: SE3, restarts: int = 20, continuous: bool = False) -> SE3:
        self._raise(self._b.move_to(self._one, T_base_ee.A[None], restarts=restarts, continuous=continuous))
        return self.measured_pose
