"""A standard-DH chain as arrays: forward kinematics for N joint vectors at once and the UP6's
closed-form inverse kinematics, compiled.

roboticstoolbox (the reference: :class:`~.arm.PoseCommandArm` solves with its compiled
``ETS.ik_LM``) has no batched IK and takes ~1.8 s to import; a campaign of 10^5 trials makes
~10^7 IK calls. The UP6 has a spherical wrist (axes R, B, T meet at the wrist centre), so its
IK is Pieper's closed form: the wrist centre gives S, L, U (a shoulder and an elbow choice),
the wrist rotation gives R, B, T (a wrist choice) -- eight solutions, from which the
controller's rule (:func:`nearest_solution`, the same as :meth:`PoseCommandArm.solve`) picks.
``tests/test_kinematics.py`` checks everything here against roboticstoolbox (fkine, ik_LM and
the per-scene arm's choices).

Standard DH: ``A_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` (as ``rtb.RevoluteDH``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from spatialmath import SE3

from .._jit import jit

__all__ = ["DHChain", "so3_exp", "se3_exp", "IK_OK", "IK_UNREACHABLE", "IK_LIMIT"]

IK_OK, IK_UNREACHABLE, IK_LIMIT = 0, 1, 2  # statuses of the compiled solve
_EPS20 = 20 * np.finfo(float).eps  # spatialmath's iszerovec tolerance
# the UP6 family: the alphas and offsets of the UP6's DH table (robot.up6.UP6_DH); d and a vary
_UP6_ALPHA = (-np.pi / 2, np.pi, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0)
_UP6_OFFSET = (0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0)


def so3_exp(w: np.ndarray) -> np.ndarray:
    """``SO3.Exp`` of rotation vectors ``(N, 3)`` as ``(N, 3, 3)`` (Rodrigues, spatialmath's
    ``trexp``), for all rows at once."""
    return se3_exp(np.concatenate([np.zeros_like(w), w], axis=1))[:, :3, :3]


def se3_exp(tw: np.ndarray) -> np.ndarray:
    """``SE3.Exp`` of ``(N, 6)`` twists ``[v, w]``, as ``(N, 4, 4)``.

    spatialmath's ``trexp`` (Rodrigues for R, ``V = I th + (1 - cos th) K + (th - sin th) K^2``
    on the unit twist for t), compiled, for all rows at once: spatialmath has no batched
    exponential, and one ``SE3.Exp`` (~30 us) would cost more than a whole batched step or a
    third of a single-scene step. ``tests/test_batch.py`` checks it against ``SE3.Exp`` row by row.
    """
    tw = np.ascontiguousarray(tw, dtype=float)
    if tw.ndim != 2 or tw.shape[1] != 6:
        raise ValueError("se3_exp: twists must be (N, 6)")
    out = np.empty((len(tw), 4, 4))
    _se3_exp(tw, _EPS20, out)
    return out


@jit
def _se3_exp(tw, eps, out):
    """:func:`se3_exp` row by row: ``th = |w|`` (or ``|v|`` for a pure translation), the unit
    twist ``u = tw / th``, ``R = I + sin(th) K + (1 - cos th) K^2``, ``t = V u_v``."""
    for s in range(tw.shape[0]):
        T = out[s]
        nw = math.sqrt(tw[s, 3] ** 2 + tw[s, 4] ** 2 + tw[s, 5] ** 2)
        nv = math.sqrt(tw[s, 0] ** 2 + tw[s, 1] ** 2 + tw[s, 2] ** 2)
        for i in range(4):
            for j in range(4):
                T[i, j] = 1.0 if i == j else 0.0
        rot = nw >= eps
        if not rot and nv < eps:
            continue
        th = nw if rot else nv
        vx, vy, vz = tw[s, 0] / th, tw[s, 1] / th, tw[s, 2] / th
        wx, wy, wz = tw[s, 3] / th, tw[s, 4] / th, tw[s, 5] / th
        K = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
        K2 = K @ K
        sn, c = math.sin(th), math.cos(th)
        for i in range(3):
            t = 0.0
            for j in range(3):
                if rot:
                    T[i, j] = (1.0 if i == j else 0.0) + sn * K[i, j] + (1.0 - c) * K2[i, j]
                V = (th if i == j else 0.0) + (1.0 - c) * K[i, j] + (th - sn) * K2[i, j]
                t += V * (vx if j == 0 else (vy if j == 1 else vz))
            T[i, 3] = t


@jit
def _dh_mul(T, th, d, a, alpha):
    """``T <- T A`` in place for ``A = Rz(th) Tz(d) Tx(a) Rx(alpha)`` (``T`` 4x4 rigid; no
    temporary matrix: a compiled allocation per joint was half the IK's time)."""
    ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
    for i in range(3):
        r0, r1, r2 = T[i, 0], T[i, 1], T[i, 2]
        T[i, 3] += r0 * a * ct + r1 * a * st + r2 * d
        T[i, 0] = r0 * ct + r1 * st
        T[i, 1] = -r0 * st * ca + r1 * ct * ca + r2 * sa
        T[i, 2] = r0 * st * sa - r1 * ct * sa + r2 * ca


@jit
def _fkine(dh, q, out):
    """Flange poses ``out (N, 4, 4)`` of joints ``q (N, n)`` for DH rows ``dh (n, 4)`` =
    ``(d, a, alpha, offset)``: the product of ``A_i`` in order, row by row."""
    n = dh.shape[0]
    for s in range(q.shape[0]):
        T = out[s]
        for i in range(4):
            for j in range(4):
                T[i, j] = 1.0 if i == j else 0.0
        for i in range(n):
            _dh_mul(T, q[s, i] + dh[i, 3], dh[i, 0], dh[i, 1], dh[i, 2])


@jit
def _unwrap(q, ref, lo, hi, continuous):
    """:meth:`PoseCommandArm._nearest_turn`: each joint's ``2 pi k`` equivalent nearest ``ref``
    inside the limits (nearest overall if none is inside), in place; the common case (already
    nearest and inside) unchanged. ``continuous``: the equivalent nearest ``ref`` whatever the
    limits (a local search's continuation, as the reference's path tracking gives)."""
    n = q.shape[0]
    keep = True
    for j in range(n):
        if not (abs(q[j] - ref[j]) <= math.pi and (continuous or lo[j] <= q[j] <= hi[j])):
            keep = False
    if keep:
        return
    for j in range(n):
        best, best_d = q[j], np.inf
        for k in range(-2, 3):
            c = q[j] + 2.0 * math.pi * k
            d = abs(c - ref[j]) + (0.0 if (continuous or lo[j] <= c <= hi[j]) else 100.0)
            if d < best_d:
                best, best_d = c, d
        q[j] = best


@jit
def _up6_solutions(T, d1, a1, a2, a3, d4, d6, seed, sols):
    """The UP6's closed-form IK of one flange pose ``T (4, 4)`` into ``sols (8, 6)``; returns the
    number found (0: the wrist centre is out of reach). Pieper: the wrist centre
    ``p_w = p - d6 z6`` fixes S (two choices), L and U (two: the elbow); then
    ``R_36 = R_03^T R = Rz(R) Ry(-B) Rz(T)`` (alphas pi/2, -pi/2) fixes the wrist (two). At the
    wrist singularity (B = 0 or pi) only R + T (or R - T) is defined: R is kept at the seed's."""
    px, py, pz = T[0, 3] - d6 * T[0, 2], T[1, 3] - d6 * T[1, 2], T[2, 3] - d6 * T[2, 2]
    L3 = math.sqrt(a3 * a3 + d4 * d4)
    phi = math.atan2(d4, a3)
    rho = math.sqrt(px * px + py * py)
    R = np.empty((4, 4))
    W = np.empty((3, 3))
    nsol = 0
    for shoulder in range(2):
        q1 = math.atan2(py, px) if shoulder == 0 else math.atan2(py, px) + math.pi
        r = rho if shoulder == 0 else -rho
        u, v = r - a1, pz - d1
        # wrist centre in the arm plane: (u, v) = a2 (sin L, cos L) + L3 (sin g, cos g), g - L = delta
        c = (u * u + v * v - a2 * a2 - L3 * L3) / (2.0 * a2 * L3)
        if c > 1.0 + 1e-12 or c < -1.0 - 1e-12:
            continue
        c = min(1.0, max(-1.0, c))
        for elbow in range(2):
            delta = math.acos(c) if elbow == 0 else -math.acos(c)
            k1, k2 = a2 + L3 * math.cos(delta), L3 * math.sin(delta)
            q2 = math.atan2(u, v) - math.atan2(k2, k1)
            q3 = phi - delta
            # R_03 of (q1, q2, q3): the first three DH frames (translations unused)
            R[:, :] = 0.0
            R[0, 0], R[1, 1], R[2, 2], R[3, 3] = 1.0, 1.0, 1.0, 1.0
            _dh_mul(R, q1, 0.0, 0.0, -math.pi / 2)
            _dh_mul(R, q2 - math.pi / 2, 0.0, 0.0, math.pi)
            _dh_mul(R, q3, 0.0, 0.0, math.pi / 2)
            # R_36 = R_03^T R = Rz(q4) Ry(-q5) Rz(q6)
            for i in range(3):
                for j in range(3):
                    W[i, j] = R[0, i] * T[0, j] + R[1, i] * T[1, j] + R[2, i] * T[2, j]
            s5 = math.sqrt(W[0, 2] * W[0, 2] + W[1, 2] * W[1, 2])
            for wrist in range(2):
                sg = 1.0 if wrist == 0 else -1.0
                if s5 > 1e-12:
                    q5 = math.atan2(sg * s5, W[2, 2])
                    q4 = math.atan2(-sg * W[1, 2], -sg * W[0, 2])
                    q6 = math.atan2(-sg * W[2, 1], sg * W[2, 0])
                elif W[2, 2] > 0:  # B = 0: W = Rz(q4 + q6)
                    q5, q4 = 0.0, seed[3]
                    q6 = math.atan2(W[1, 0], W[0, 0]) - q4
                else:  # B = pi: W = Rz(q4) diag(-1, 1, -1) Rz(q6) = Rz(q4 - q6) diag(-1, 1, -1)
                    q5, q4 = math.pi, seed[3]
                    q6 = q4 - math.atan2(-W[0, 1], W[1, 1])
                sols[nsol, 0], sols[nsol, 1], sols[nsol, 2] = q1, q2, q3
                sols[nsol, 3], sols[nsol, 4], sols[nsol, 5] = q4, q5, q6
                nsol += 1
    return nsol


@jit
def _up6_nearest(T, prm, seed, lo, hi, inside_only, continuous, q_out, status):
    """For every pose ``T[s]`` the closed-form solution nearest ``seed[s]`` (each joint at its
    2 pi k turn of :func:`_unwrap`; nearest = smallest largest-joint motion, then smallest norm):
    ``inside_only`` False -- the nearest overall (the branch a local search from the seed
    converges to), status ``IK_LIMIT`` when it violates a limit; True -- the nearest inside the
    limits (point-to-point positioning, where the reference also tries the flipped wrist and
    random starts), ``IK_LIMIT`` when none is. ``IK_UNREACHABLE``: no solution. ``continuous``:
    turns by :func:`_unwrap`'s continuous rule (one piece of a tracked path)."""
    sols = np.empty((8, 6))
    for s in range(T.shape[0]):
        nsol = _up6_solutions(T[s], prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], seed[s], sols)
        if nsol == 0:
            status[s] = 1
            for j in range(6):
                q_out[s, j] = np.nan
            continue
        best_m, best_n, best_i, best_in = np.inf, np.inf, -1, False
        for i in range(nsol):
            _unwrap(sols[i], seed[s], lo, hi, continuous)
            m, nn, inside = 0.0, 0.0, True
            for j in range(6):
                dq = abs(sols[i, j] - seed[s, j])
                m = max(m, dq)
                nn += dq * dq
                if not (lo[j] <= sols[i, j] <= hi[j]):
                    inside = False
            if inside_only and not inside:
                continue
            if m < best_m or (m == best_m and nn < best_n):
                best_m, best_n, best_i, best_in = m, nn, i, inside
        if best_i < 0:  # inside_only and no solution inside: report the nearest overall
            for i in range(nsol):
                m = 0.0
                for j in range(6):
                    m = max(m, abs(sols[i, j] - seed[s, j]))
                if m < best_m:
                    best_m, best_i = m, i
        for j in range(6):
            q_out[s, j] = sols[best_i, j]
        status[s] = 0 if best_in else 2


@dataclass(frozen=True, eq=False)
class DHChain:
    """A serial arm of revolute joints by its standard-DH rows ``(d, a, alpha, offset)`` (SI) and
    joint limits ``qlim (2, n)`` (rad); the same model as ``rtb.DHRobot`` of ``rtb.RevoluteDH``
    links (:meth:`to_rtb`), without importing roboticstoolbox.

    >>> from sensiservo.robot import up6
    >>> arm = up6()
    >>> q = np.radians([35.0, 49.0, -37.0, 127.0, 86.0, -90.0])
    >>> T = arm.fkine(q)
    >>> q2, status = arm.ik_nearest(T.A[None], q[None] + 0.01)
    >>> bool(status[0] == IK_OK and np.allclose(q2[0], q))
    True
    """

    dh: np.ndarray  # (n, 4): d, a, alpha, offset
    qlim: np.ndarray  # (2, n)
    name: str = "arm"
    manufacturer: str = ""
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        dh, qlim = np.asarray(self.dh, dtype=float), np.asarray(self.qlim, dtype=float)
        if dh.ndim != 2 or dh.shape[1] != 4 or not np.all(np.isfinite(dh)):
            raise ValueError("DHChain: dh must be (n, 4) finite rows (d, a, alpha, offset)")
        if qlim.shape != (2, dh.shape[0]) or np.any(qlim[0] >= qlim[1]):
            raise ValueError("DHChain: qlim must be (2, n) with lower < upper")
        object.__setattr__(self, "dh", dh)
        object.__setattr__(self, "qlim", qlim)

    @property
    def n(self) -> int:
        return self.dh.shape[0]

    def fkine_array(self, q) -> np.ndarray:
        """Flange poses ``(N, 4, 4)`` (or ``(4, 4)`` for one ``(n,)`` joint vector)."""
        q = np.asarray(q, dtype=float)
        one = q.ndim == 1
        q2 = np.ascontiguousarray(q[None] if one else q)
        if q2.ndim != 2 or q2.shape[1] != self.n:
            raise ValueError(f"fkine: joints must be ({self.n},) or (N, {self.n})")
        out = np.empty((len(q2), 4, 4))
        _fkine(self.dh, q2, out)
        return out[0] if one else out

    def fkine(self, q) -> SE3:
        """The flange pose of joints ``q (n,)`` as an ``SE3`` (as ``rtb.DHRobot.fkine``)."""
        return SE3(self.fkine_array(q), check=False)

    @cached_property
    def _ik_params(self) -> np.ndarray:
        """``(d1, a1, a2, a3, d4, d6)`` if the chain is of the UP6 family (its alphas and offsets,
        the other d and a zero: a spherical wrist); else a ValueError."""
        d, a, al, off = self.dh.T
        ok = self.n == 6 and np.allclose(al, _UP6_ALPHA, atol=1e-12) and np.allclose(off, _UP6_OFFSET, atol=1e-12)
        ok = ok and np.allclose(d[[1, 2, 4]], 0.0) and np.allclose(a[3:], 0.0) and a[1] > 0 and np.hypot(a[2], d[3]) > 0
        if not ok:
            raise ValueError(f"{self.name}: the closed-form IK covers the UP6's DH family only (alphas {_UP6_ALPHA}, a spherical wrist)")
        return np.array([d[0], a[0], a[1], a[2], d[3], d[5]])

    def ik_nearest(self, T, seed, inside_only: bool = False, continuous: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Closed-form IK of flange poses ``T (N, 4, 4)``: per pose the solution nearest
        ``seed (N, n)`` (:func:`_up6_nearest`), and a status ``(N,)`` (``IK_OK``,
        ``IK_UNREACHABLE``, ``IK_LIMIT``)."""
        T = np.ascontiguousarray(T, dtype=float)
        seed = np.ascontiguousarray(seed, dtype=float)
        if T.ndim != 3 or T.shape[1:] != (4, 4) or seed.shape != (len(T), self.n):
            raise ValueError(f"ik_nearest: T must be (N, 4, 4) and seed (N, {self.n})")
        q = np.empty((len(T), self.n))
        status = np.empty(len(T), np.int64)
        _up6_nearest(T, self._ik_params, seed, self.qlim[0], self.qlim[1], bool(inside_only), bool(continuous), q, status)
        return q, status

    def to_rtb(self):
        """The same model as ``rtb.DHRobot`` (built once; the reference arm and tests use it)."""
        if "rtb" not in self._cache:
            import roboticstoolbox as rtb  # ~1.8 s to import: only for the reference arm

            links = [rtb.RevoluteDH(d=d, a=a, alpha=al, offset=off, qlim=self.qlim[:, i]) for i, (d, a, al, off) in enumerate(self.dh)]
            self._cache["rtb"] = rtb.DHRobot(links, name=self.name, manufacturer=self.manufacturer)
        return self._cache["rtb"]
