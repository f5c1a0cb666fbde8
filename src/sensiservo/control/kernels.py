"""Compiled control steps: the proposed law and classical IBVS for one scene or N at once.

The reference laws (:mod:`.proposed`, :mod:`.ibvs`) build interaction matrices with NumPy
and pseudo-invert them by SVD / batched ``eigh``: clear, general, ~200 us a step, most of
it NumPy call overhead on 4x3 arrays. Here the *same mathematics* runs as scalar loops,
compiled by numba when it is installed:

- no matrix is formed: every pseudo-inverse is of a tall matrix ``A`` with full column
  rank, ``A^+ b = (A^T A)^-1 A^T b``, so only the Gram matrix ``A^T A`` (3x3 or 6x6) and
  ``A^T b`` are accumulated, feature by feature;
- a 3x3 Gram matrix (the proposed law's L_lw, L_xv, L_xsv) is solved in closed form
  (:func:`solve3`: eigenvalues of the characteristic cubic for the condition number, the
  adjugate for the solve); the 6x6 one of IBVS is diagonalised by cyclic Jacobi
  (:func:`sym_eig`). A matrix whose condition exceeds ``max_cond`` (forming ``A^T A``
  squares it) is *not* solved here: the step reports ``STATUS_ILL`` and the caller takes the
  reference SVD path (``tests/test_kernels.py`` checks both paths agree where both apply);
- the batched kernels loop the single-scene kernel over scenes, so one scene of a batch is
  computed by exactly the code of a single step (bit-for-bit, tested).

Without numba (or with ``SENSISERVO_NO_JIT=1``) the same functions run as plain Python:
correct, slow; the laws then keep their NumPy reference path (:data:`JIT` tells which).

Results and parameters are float64 vectors laid out by :class:`Layout` (:data:`PROPOSED`,
:data:`IBVS`, :data:`PROPOSED_PARAMS`); read them by name through ``Layout.view``.

Every feature formula here is a small scalar helper citing its equation and naming its
NumPy twin (``_point_rows`` <-> ``features.point.point_rows``, ``_distance_row`` <->
``features.distance.distance_rows``, ...); docs/control.md has the table of which test
holds each pair equal.
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = [
    "JIT",
    "use_kernel",
    "STATUS_OK",
    "STATUS_ILL",
    "STATUS_BAD_INPUT",
    "sym_eig",
    "solve3",
    "proposed_step",
    "proposed_step_batch",
    "ibvs_step",
    "ibvs_step_batch",
    "triangulation_update",
    "triangulation_update_batch",
    "MAX_COND",
    "Layout",
    "ResultView",
    "PROPOSED",
    "IBVS",
    "PROPOSED_PARAMS",
]

try:  # numba is a core dependency; the fallback keeps a broken/missing install usable
    if os.environ.get("SENSISERVO_NO_JIT", "") == "1":
        raise ImportError("disabled by SENSISERVO_NO_JIT=1")
    import numba

    JIT = True

    def _jit(f):
        # cache=True: compiled once per machine (into __pycache__), not once per process.
        # No fastmath: results must equal the reference to rounding, in a fixed order.
        # error_model="numpy": 1/0 is inf (as in the NumPy reference), not ZeroDivisionError.
        return numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")(f)

except ImportError:  # pragma: no cover - exercised by the SENSISERVO_NO_JIT=1 test
    JIT = False

    def _jit(f):
        return f


# Largest condition number of A solved here through A^T A: the Gram matrix squares it, so at
# 1e4 the result is good to ~1e-8 relative (measured, tests/test_kernels.py); above, the laws'
# reference path (eigh of the Gram matrix up to 1e6, SVD beyond) answers. Typical values in
# servoing are 4-12 (proposed) and 10-100 (IBVS).
MAX_COND = 1e4

def use_kernel(engine: str) -> bool:
    """Whether an object with this ``engine`` setting runs its kernel: ``"kernel"`` always,
    ``"auto"`` when numba compiled it, ``"reference"`` never; anything else is a ValueError."""
    if engine == "auto":
        return JIT
    if engine in ("kernel", "reference"):
        return engine == "kernel"
    raise ValueError(f"engine must be 'auto', 'kernel' or 'reference', got {engine!r}")


STATUS_OK = 0.0  # solved here
STATUS_ILL = 1.0  # a Gram matrix is singular or too ill-conditioned: use the SVD path
STATUS_BAD_INPUT = 2.0  # a depth is not finite and > 0, or the result is not finite

class Layout:
    """Named slots of a kernel's float64 vector (a result row or a parameter vector).

    The one place that says where each quantity lives: the kernels index with the module
    constants derived from it (numba needs plain integers), Python reads results through
    :meth:`view`. ``Layout(twist=6, gain=1)`` puts ``twist`` at 0..5 and ``gain`` at 6.

    >>> lay = Layout(twist=6, gain=1)
    >>> lay.index("gain"), lay.size
    (6, 7)
    >>> lay.view(np.arange(7.0)).gain
    6.0
    """

    def __init__(self, **sizes: int):
        self.slots: dict[str, tuple[int, int]] = {}
        off = 0
        for name, n in sizes.items():
            self.slots[name] = (off, n)
            off += n
        self.size = off

    def index(self, name: str) -> int:
        return self.slots[name][0]

    def view(self, out: np.ndarray) -> "ResultView":
        """Named read access to ``out`` (``(size,)`` or ``(N, size)``, the last axis laid out)."""
        return ResultView(self, out)

    def pack(self, **values) -> np.ndarray:
        """A vector with every slot filled by name (all names required: nothing is guessed)."""
        missing = set(self.slots) - set(values)
        extra = set(values) - set(self.slots)
        if missing or extra:
            raise ValueError(f"Layout.pack: missing {sorted(missing)}, unknown {sorted(extra)}")
        out = np.empty(self.size)
        for name, v in values.items():
            i, n = self.slots[name]
            out[i : i + n] = v
        return out


class ResultView:
    """Attribute access to a kernel result: a size-1 slot is a float (or an ``(N,)`` column
    for a batch), a longer slot a view ``(n,)`` (or ``(N, n)``)."""

    __slots__ = ("_layout", "_out")

    def __init__(self, layout: Layout, out: np.ndarray):
        self._layout = layout
        self._out = out

    def __getattr__(self, name: str):
        try:
            i, n = self._layout.slots[name]
        except KeyError:
            raise AttributeError(name) from None
        if n == 1:
            v = self._out[..., i]
            return float(v) if np.ndim(v) == 0 else v
        return self._out[..., i : i + n]


#: one proposed step's result (``proposed_step``): the limited twist; ``w`` after the monitor;
#: ``v_caw``, ``v_cap``; ``S_w`` of the first area; the effective ``lambda_w T_c``; ``|v_caw|``
#: before the monitor; the limit scale; converged flag; max |error| per group; the condition
#: numbers of L_lw, L_xv, L_xsv; status.
PROPOSED = Layout(twist=6, w=3, v_caw=3, v_cap=3, s_w=1, gain=1, n_caw=1, scale=1, converged=1,
                  e_point=1, e_angle=1, e_rho=1, e_area=1, cond=3, status=1)
#: one IBVS step's result (``ibvs_step``)
IBVS = Layout(twist=6, scale=1, converged=1, e_point=1, cond=1, status=1)
#: the proposed kernel's parameters (``PartiallyDecoupledIBVS.kernel_params``)
PROPOSED_PARAMS = Layout(gain_w=1, gain_v=1, monitor=1, sign=1, max_t=1, max_r=1,
                         t_angle=1, t_point=1, t_area=1, max_cond=1)

# integer slots for the compiled code (numba freezes module-level ints as constants)
P_TWIST, P_W, P_VCAW, P_VCAP, P_SW, P_GAIN, P_NCAW, P_SCALE, P_CONV = (PROPOSED.index(f) for f in ("twist", "w", "v_caw", "v_cap", "s_w", "gain", "n_caw", "scale", "converged"))
P_EPOINT, P_EANGLE, P_ERHO, P_EAREA, P_COND, P_STATUS = (PROPOSED.index(f) for f in ("e_point", "e_angle", "e_rho", "e_area", "cond", "status"))
P_OUT = PROPOSED.size
I_TWIST, I_SCALE, I_CONV, I_EPOINT, I_COND, I_STATUS = (IBVS.index(f) for f in ("twist", "scale", "converged", "e_point", "cond", "status"))
I_OUT = IBVS.size
K_GAIN_W, K_GAIN_V, K_MONITOR, K_SIGN, K_MAX_T, K_MAX_R, K_T_ANGLE, K_T_POINT, K_T_AREA, K_MAX_COND = (
    PROPOSED_PARAMS.index(f) for f in ("gain_w", "gain_v", "monitor", "sign", "max_t", "max_r", "t_angle", "t_point", "t_area", "max_cond"))


@_jit
def sym_eig(A, V, lam):
    """Eigen-decomposition of a symmetric ``(n, n)`` matrix by cyclic Jacobi rotations.

    ``A`` is destroyed (it ends diagonal); ``V`` receives the eigenvectors as columns and
    ``lam`` the eigenvalues, ascending, so ``A_in = V diag(lam) V^T``. Jacobi is used (not a
    tridiagonal QR) because for a symmetric positive definite matrix it determines small
    eigenvalues to high relative accuracy, which the condition test needs, and for n <= 6
    it converges in a handful of sweeps.
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(60):
        off = 0.0
        dia = 0.0
        for p in range(n):
            dia += A[p, p] * A[p, p]
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if off <= 1e-36 * dia or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                tau = (A[q, q] - A[p, p]) / (2.0 * apq)
                if abs(tau) > 1e150:  # the rotation is below rounding: t = 1 / (2 tau)
                    t = 0.5 / tau
                else:
                    t = (1.0 if tau >= 0.0 else -1.0) / (abs(tau) + math.sqrt(tau * tau + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # A <- A J
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(n):  # A <- J^T A
                    apk = A[p, k]
                    aqk = A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(n):
        lam[i] = A[i, i]
    # ascending order (insertion sort of <= 6 values, moving the eigenvector columns along)
    for i in range(1, n):
        j = i
        while j > 0 and lam[j - 1] > lam[j]:
            tmp = lam[j - 1]
            lam[j - 1] = lam[j]
            lam[j] = tmp
            for k in range(n):
                tmp = V[k, j - 1]
                V[k, j - 1] = V[k, j]
                V[k, j] = tmp
            j -= 1


@_jit
def _gram_solve(G, b, x, max_cond, V, lam):
    """``x = G^-1 b`` for a symmetric positive definite Gram matrix ``G = A^T A`` (destroyed),
    through its eigen-decomposition, as :func:`~sensiservo.control.base.pinv_columns3` does.

    Returns the 2-norm condition number of ``A`` (``sqrt(lam_max / lam_min)``), or -1 when
    ``A`` is rank-deficient or its condition exceeds ``max_cond`` (x untouched): the SVD path.
    """
    n = G.shape[0]
    sym_eig(G, V, lam)
    if not (lam[0] > 0.0 and lam[n - 1] < max_cond * max_cond * lam[0]):
        return -1.0
    for i in range(n):
        x[i] = 0.0
    for k in range(n):
        ck = 0.0
        for i in range(n):
            ck += V[i, k] * b[i]
        ck /= lam[k]
        for i in range(n):
            x[i] += V[i, k] * ck
    return math.sqrt(lam[n - 1] / lam[0])


@_jit
def solve3(g00, g01, g02, g11, g12, g22, b0, b1, b2, max_cond):
    """Closed-form ``x = G^-1 b`` for a symmetric 3x3 Gram matrix ``G = A^T A`` (upper entries).

    The condition number ``sqrt(lam_max / lam_min)`` of ``A``: ``lam_max`` from the trigonometric
    solution of the characteristic cubic (Smith 1961), the two smaller eigenvalues from their
    sum ``tr G - lam_max`` and product ``det G / lam_max``; the solve is the adjugate over the
    determinant plus one refinement step. Returns
    ``(x0, x1, x2, cond)``, ``cond = -1`` when ``A`` is rank-deficient or ``cond > max_cond``
    (then use the SVD path).
    """
    c00 = g11 * g22 - g12 * g12  # cofactors (G symmetric: adj(G) is too)
    c01 = g02 * g12 - g01 * g22
    c02 = g01 * g12 - g02 * g11
    c11 = g00 * g22 - g02 * g02
    c12 = g01 * g02 - g00 * g12
    c22 = g00 * g11 - g01 * g01
    det = g00 * c00 + g01 * c01 + g02 * c02
    tr = g00 + g11 + g22
    q = tr / 3.0
    a = g00 - q
    b = g11 - q
    c = g22 - q
    p2 = a * a + b * b + c * c + 2.0 * (g01 * g01 + g02 * g02 + g12 * g12)
    if p2 == 0.0:  # G = q I
        lmax = q
    else:
        pp = math.sqrt(p2 / 6.0)
        detB = (a * (b * c - g12 * g12) - g01 * (g01 * c - g12 * g02) + g02 * (g01 * g12 - b * g02)) / (pp * pp * pp)
        lmax = q + 2.0 * pp * math.cos(math.acos(min(1.0, max(-1.0, 0.5 * detB))) / 3.0)
    if not (det > 0.0 and lmax > 0.0):
        return 0.0, 0.0, 0.0, -1.0
    # the two smaller eigenvalues from their sum and product, not from the cubic's third root,
    # which loses half the digits when they are close (acos near +-1)
    ssum = tr - lmax
    prod = det / lmax
    lmin = prod / (0.5 * (ssum + math.sqrt(max(ssum * ssum - 4.0 * prod, 0.0))))
    if not (lmin > 0.0 and lmax < max_cond * max_cond * lmin):
        return 0.0, 0.0, 0.0, -1.0
    x0 = (c00 * b0 + c01 * b1 + c02 * b2) / det
    x1 = (c01 * b0 + c11 * b1 + c12 * b2) / det
    x2 = (c02 * b0 + c12 * b1 + c22 * b2) / det
    # one step of iterative refinement: the adjugate alone loses ~cond(G) more digits than
    # a backward-stable solve; with it the result matches the SVD path to ~eps cond(A)^2
    r0 = b0 - (g00 * x0 + g01 * x1 + g02 * x2)
    r1 = b1 - (g01 * x0 + g11 * x1 + g12 * x2)
    r2 = b2 - (g02 * x0 + g12 * x1 + g22 * x2)
    x0 += (c00 * r0 + c01 * r1 + c02 * r2) / det
    x1 += (c01 * r0 + c11 * r1 + c12 * r2) / det
    x2 += (c02 * r0 + c12 * r1 + c22 * r2) / det
    return x0, x1, x2, math.sqrt(lmax / lmin)


@_jit
def _wrap(a):
    """Wrap to (-pi, pi] as ``features.wrap_angle``."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if w == -math.pi else w


@_jit
def _limit(twist, max_t, max_r):
    """``limits.limit_step`` in place: one scale for the whole step; returns the scale."""
    t = max(abs(twist[0]), abs(twist[1]), abs(twist[2]))
    r = max(abs(twist[3]), abs(twist[4]), abs(twist[5]))
    scale = 1.0
    if t > 0.0 and max_t / t < scale:
        scale = max_t / t
    if r > 0.0 and max_r / r < scale:
        scale = max_r / r
    for i in range(6):
        twist[i] *= scale
    return scale


# -- the feature formulas, one scalar helper each (NumPy twin named; docs/control.md) --------


@_jit
def _point_rows(x, y, iz, r):
    """Both rows of eq. (1) for the point ``(x, y)`` at inverse depth ``iz`` into ``r (2, 6)``.
    NumPy twin: ``features.point.point_rows``."""
    r[0, 0] = -iz
    r[0, 1] = 0.0
    r[0, 2] = x * iz
    r[0, 3] = x * y
    r[0, 4] = -(1.0 + x * x)
    r[0, 5] = y
    r[1, 0] = 0.0
    r[1, 1] = -iz
    r[1, 2] = y * iz
    r[1, 3] = 1.0 + y * y
    r[1, 4] = -x * y
    r[1, 5] = -x


@_jit
def _point_rotation_rates(x, y, w0, w1, w2):
    """``L_xw w`` for one point, eq. (23) (columns 4-6 of eq. 1). NumPy twin:
    ``control.proposed.L_xw`` (from ``features.point.point_rows``)."""
    return x * y * w0 - (1.0 + x * x) * w1 + y * w2, (1.0 + y * y) * w0 - x * y * w1 - x * w2


@_jit
def _xv_transpose(x, y, iz, ex, ey):
    """``L_xv^T [ex, ey]`` for one point, eq. (25) (rows ``[-iz, 0, x iz]``, ``[0, -iz, y iz]``).
    NumPy twin: ``control.proposed.L_xv``."""
    return -iz * ex, -iz * ey, iz * (x * ex + y * ey)


@_jit
def _lw_row(rho, theta):
    """The first two entries of a row of eq. (19), ``[-rho cos, -rho sin, -1]``. NumPy twin:
    ``control.proposed.L_lw``."""
    return -rho * math.cos(theta), -rho * math.sin(theta)


@_jit
def _line_error(rho, theta, rho_d, theta_d):
    """``(drho, dtheta)`` of a line against its desired value compared as undirected lines.
    NumPy twin: ``features.line_difference``."""
    dth = _wrap(theta - theta_d)
    if abs(dth) > 0.5 * math.pi:
        return rho + rho_d, _wrap(dth - math.pi)
    return rho - rho_d, dth


@_jit
def _distance_row(x, y, iz, rho, c, s, iz0):
    """The distance ``d`` (eq. 13) of ``(x, y)`` (inverse depth ``iz``) to the line ``(rho,
    theta)`` (``c, s`` its cosine and sine, ``iz0`` its foot point's inverse depth) and the
    first five entries of its row, eq. (16) with the vz sign corrected and ``lambda_theta = 0``
    (the wz entry is exactly 0). NumPy twin: ``features.distance.distance_rows``."""
    kk = x * s - y * c
    aa = iz - iz0
    d = rho - x * c - y * s
    r2 = rho * iz0 - (x * c + y * s) * iz
    r3 = (1.0 + rho * rho) * s - x * y * c - (1.0 + y * y) * s - rho * c * kk
    r4 = -(1.0 + rho * rho) * c + (1.0 + x * x) * c + x * y * s - rho * s * kk
    return d, aa * c, aa * s, r2, r3, r4


@_jit
def proposed_step(P, L, Pd, Ld, Sd, Zp, Zl, areas, prm, out, sw):
    """One step of the partially decoupled law (eqs. 19-29 and the monitor, §III-C), into ``out``.

    ``P (n, 2)``, ``L (m, 2)``: current points and lines ``(rho, theta)``; ``Pd``, ``Ld``:
    desired; ``Sd (k,)``: desired area sizes; ``Zp (n,)`` point depths, ``Zl (m,)`` the lines'
    foot-point depths; ``areas (k, 3)`` int ``(point, line_a, line_b)``; ``prm``: see ``K_*``;
    ``sw (k,)`` receives every area's ``S_w`` (eq. 26).
    Same mathematics as :meth:`PartiallyDecoupledIBVS._command` with ``use_lambda_theta=False``
    (``lambda_theta = 0`` in the distance rows, eq. 16 corrected). Every Gram matrix is held in
    six scalars and solved by :func:`solve3`: no array is allocated per step but the area rows.
    """
    n = P.shape[0]
    m = L.shape[0]
    k_areas = areas.shape[0]
    gain_w = prm[K_GAIN_W]
    max_cond = prm[K_MAX_COND]
    for i in range(P_OUT):
        out[i] = 0.0
    for i in range(n):
        if not (Zp[i] > 0.0 and Zp[i] < math.inf):
            out[P_STATUS] = STATUS_BAD_INPUT
            return
    for j in range(m):
        if not (Zl[j] > 0.0 and Zl[j] < math.inf):
            out[P_STATUS] = STATUS_BAD_INPUT
            return

    # -- errors (FeatureSet.error) and orientation, eqs. (19)-(22): w = -g L_lw^+ dtheta
    e_angle = 0.0
    e_rho = 0.0
    g00 = g01 = g02 = g11 = g12 = 0.0
    b0 = b1 = b2 = 0.0
    for j in range(m):
        drho, dth = _line_error(L[j, 0], L[j, 1], Ld[j, 0], Ld[j, 1])
        e_angle = max(e_angle, abs(dth))
        e_rho = max(e_rho, abs(drho))
        r0, r1 = _lw_row(L[j, 0], L[j, 1])  # row of L_lw (eq. 19): [r0, r1, -1]
        tgt = -gain_w * dth
        g00 += r0 * r0
        g01 += r0 * r1
        g02 -= r0
        g11 += r1 * r1
        g12 -= r1
        b0 += r0 * tgt
        b1 += r1 * tgt
        b2 -= tgt
    w0, w1, w2, cond = solve3(g00, g01, g02, g11, g12, float(m), b0, b1, b2, max_cond)
    if cond < 0.0:
        out[P_STATUS] = STATUS_ILL
        return
    out[P_COND] = cond

    # -- compensation, eqs. (23)-(25): v_caw = -L_xv^+ L_xw w; and the position Gram (28)
    g00 = g02 = g12 = g22 = 0.0  # L_xv^T L_xv: g11 = g00, g01 = 0
    bw0 = bw1 = bw2 = 0.0  # L_xv^T (L_xw w)
    be0 = be1 = be2 = 0.0  # L_xv^T e_points
    e_point = 0.0
    for i in range(n):
        x = P[i, 0]
        y = P[i, 1]
        iz = 1.0 / Zp[i]
        ex = x - Pd[i, 0]
        ey = y - Pd[i, 1]
        e_point = max(e_point, abs(ex), abs(ey))
        ux, uy = _point_rotation_rates(x, y, w0, w1, w2)  # L_xw w (eq. 23)
        t0, t1, t2 = _xv_transpose(x, y, iz, ux, uy)
        bw0 += t0
        bw1 += t1
        bw2 += t2
        t0, t1, t2 = _xv_transpose(x, y, iz, ex, ey)
        be0 += t0
        be1 += t1
        be2 += t2
        iz2 = iz * iz
        g00 += iz2
        g02 -= iz2 * x
        g12 -= iz2 * y
        g22 += iz2 * (x * x + y * y)
    c0, c1, c2, cond = solve3(g00, 0.0, g02, g00, g12, g22, bw0, bw1, bw2, max_cond)
    if cond < 0.0:
        out[P_STATUS] = STATUS_ILL
        return
    out[P_COND + 1] = cond
    vc0, vc1, vc2 = -c0, -c1, -c2

    # -- area rows, eqs. (16)-(18) with lambda_theta = 0: L_s = L_d1 d2 + L_d2 d1
    Ls = np.empty((k_areas, 6))  # columns vx, vy, vz, wx, wy and the area error (wz entry is exactly 0)
    h00, h01, h02, h11, h12, h22 = g00, 0.0, g02, g00, g12, g22  # L_xsv^T L_xsv, eq. (28)
    e_area = 0.0
    for a in range(k_areas):
        ip = areas[a, 0]
        x = P[ip, 0]
        y = P[ip, 1]
        iz = 1.0 / Zp[ip]
        d0 = 0.0
        for h in range(2):
            jl = areas[a, 1 + h]
            d, r0, r1, r2, r3, r4 = _distance_row(x, y, iz, L[jl, 0], math.cos(L[jl, 1]), math.sin(L[jl, 1]), 1.0 / Zl[jl])
            if h == 0:
                d0 = d
                Ls[a, 0], Ls[a, 1], Ls[a, 2], Ls[a, 3], Ls[a, 4] = r0, r1, r2, r3, r4
            else:
                # eq. (18): L_s = L_d1 d2 + L_d2 d1 (L_d1 was stored for h = 0)
                Ls[a, 0] = Ls[a, 0] * d + r0 * d0
                Ls[a, 1] = Ls[a, 1] * d + r1 * d0
                Ls[a, 2] = Ls[a, 2] * d + r2 * d0
                Ls[a, 3] = Ls[a, 3] * d + r3 * d0
                Ls[a, 4] = Ls[a, 4] * d + r4 * d0
                Ls[a, 5] = d0 * d - Sd[a]
        e_area = max(e_area, abs(Ls[a, 5]))
        h00 += Ls[a, 0] * Ls[a, 0]
        h01 += Ls[a, 0] * Ls[a, 1]
        h02 += Ls[a, 0] * Ls[a, 2]
        h11 += Ls[a, 1] * Ls[a, 1]
        h12 += Ls[a, 1] * Ls[a, 2]
        h22 += Ls[a, 2] * Ls[a, 2]
    out[P_EPOINT] = e_point
    out[P_EANGLE] = e_angle
    out[P_ERHO] = e_rho
    out[P_EAREA] = e_area

    # -- the monitor (§III-C): |v_caw| above the limit -> scale the rotation gain
    n_caw = math.sqrt(vc0 * vc0 + vc1 * vc1 + vc2 * vc2)
    out[P_NCAW] = n_caw
    gain_eff = gain_w
    if n_caw > prm[K_MONITOR]:
        alpha = prm[K_MONITOR] / n_caw
        w0, w1, w2 = alpha * w0, alpha * w1, alpha * w2
        vc0, vc1, vc2 = alpha * vc0, alpha * vc1, alpha * vc2
        gain_eff *= alpha
    out[P_GAIN] = gain_eff

    # -- position, eqs. (26)-(28): v_cap = -g L_xsv^+ [dx; dS + sign S_w]
    for a in range(k_areas):
        S_w = Ls[a, 3] * w0 + Ls[a, 4] * w1  # eq. (26)
        sw[a] = S_w
        if a == 0:
            out[P_SW] = S_w
        ea = Ls[a, 5] + prm[K_SIGN] * S_w
        be0 += Ls[a, 0] * ea
        be1 += Ls[a, 1] * ea
        be2 += Ls[a, 2] * ea
    p0, p1, p2, cond = solve3(h00, h01, h02, h11, h12, h22, be0, be1, be2, max_cond)
    if cond < 0.0:
        out[P_STATUS] = STATUS_ILL
        return
    out[P_COND + 2] = cond
    gv = -prm[K_GAIN_V]
    p0, p1, p2 = gv * p0, gv * p1, gv * p2
    out[P_W], out[P_W + 1], out[P_W + 2] = w0, w1, w2
    out[P_VCAW], out[P_VCAW + 1], out[P_VCAW + 2] = vc0, vc1, vc2
    out[P_VCAP], out[P_VCAP + 1], out[P_VCAP + 2] = p0, p1, p2
    out[P_TWIST], out[P_TWIST + 1], out[P_TWIST + 2] = p0 + vc0, p1 + vc1, p2 + vc2  # eq. (29)
    out[P_TWIST + 3], out[P_TWIST + 4], out[P_TWIST + 5] = w0, w1, w2
    for i in range(6):
        if not (abs(out[P_TWIST + i]) < math.inf):
            out[P_STATUS] = STATUS_BAD_INPUT
            return
    if e_angle < prm[K_T_ANGLE] and e_point < prm[K_T_POINT] and e_area < prm[K_T_AREA]:
        out[P_CONV] = 1.0
        out[P_SCALE] = 1.0
        for i in range(6):
            out[P_TWIST + i] = 0.0
        return
    out[P_SCALE] = _limit(out[P_TWIST : P_TWIST + 6], prm[K_MAX_T], prm[K_MAX_R])


@_jit
def proposed_step_batch(P, L, Pd, Ld, Sd, Zp, Zl, areas, prm, out, sw):
    """:func:`proposed_step` for scenes ``s = 0..N-1``: ``P (N, n, 2)``, ``L (N, m, 2)``,
    ``Pd (N, n, 2)``, ``Ld (N, m, 2)``, ``Sd (N, k)``, ``Zp (N, n)``, ``Zl (N, m)``, ``out (N, P_OUT)``,
    ``sw (N, k)`` (each scene has its own desired features: with noise, each saw its own)."""
    for s in range(P.shape[0]):
        proposed_step(P[s], L[s], Pd[s], Ld[s], Sd[s], Zp[s], Zl[s], areas, prm, out[s], sw[s])


@_jit
def ibvs_step(P, Pd, Zp, gains, max_t, max_r, t_point, max_cond, out):
    """Classical IBVS ``-diag(gains) L_x^+ (s - s*)`` (eq. 1 stacked) through the 6x6 Gram
    matrix, into ``out`` (``I_*`` layout). Same mathematics as :class:`ClassicalIBVS`."""
    n = P.shape[0]
    for i in range(I_OUT):
        out[i] = 0.0
    G = np.zeros((6, 6))
    b = np.zeros(6)
    r = np.empty((2, 6))
    e = np.empty(2)
    e_point = 0.0
    for i in range(n):
        x = P[i, 0]
        y = P[i, 1]
        z = Zp[i]
        if not (z > 0.0 and z < math.inf):
            out[I_STATUS] = STATUS_BAD_INPUT
            return
        e[0] = x - Pd[i, 0]
        e[1] = y - Pd[i, 1]
        e_point = max(e_point, abs(e[0]), abs(e[1]))
        _point_rows(x, y, 1.0 / z, r)  # eq. (1)
        for h in range(2):
            for p in range(6):
                b[p] += r[h, p] * e[h]
                for q in range(p, 6):
                    G[p, q] += r[h, p] * r[h, q]
    for p in range(6):
        for q in range(p):
            G[p, q] = G[q, p]
    V = np.empty((6, 6))
    lam = np.empty(6)
    x6 = np.zeros(6)
    out[I_EPOINT] = e_point
    cond = _gram_solve(G, b, x6, max_cond, V, lam)
    if cond < 0.0:
        out[I_STATUS] = STATUS_ILL
        return
    out[I_COND] = cond
    for i in range(6):
        out[I_TWIST + i] = -gains[i] * x6[i]
        if not (abs(out[I_TWIST + i]) < math.inf):
            out[I_STATUS] = STATUS_BAD_INPUT
            return
    if e_point < t_point:
        out[I_CONV] = 1.0
        out[I_SCALE] = 1.0
        for i in range(6):
            out[I_TWIST + i] = 0.0
        return
    out[I_SCALE] = _limit(out[I_TWIST : I_TWIST + 6], max_t, max_r)


@_jit
def ibvs_step_batch(P, Pd, Zp, gains, max_t, max_r, t_point, max_cond, out):
    """:func:`ibvs_step` for scenes ``s = 0..N-1`` (``P``, ``Pd (N, n, 2)``, ``Zp (N, n)``)."""
    for s in range(P.shape[0]):
        ibvs_step(P[s], Pd[s], Zp[s], gains, max_t, max_r, t_point, max_cond, out[s])


# -- depth estimation: the triangulation estimator's update ------------------------------------
# T_INFORMATIVE: new estimates computed; T_UNINFORMATIVE: the window's baseline is too short
T_INFORMATIVE, T_UNINFORMATIVE = 0, 1
_LINE_STEP = 0.1  # depth.line_depths' step along the image line (1/Z is affine there: exact)


@_jit
def _ray_line_depth(r0, r1, r2, X, u):
    """Depth where the ray ``lambda r`` meets the 3-D line ``X + s u``. NumPy twin:
    ``features`` ``ray_line_depth`` (used by ``line_depths``)."""
    m0 = r1 * u[2] - r2 * u[1]
    m1 = r2 * u[0] - r0 * u[2]
    m2 = r0 * u[1] - r1 * u[0]
    c0 = X[1] * u[2] - X[2] * u[1]
    c1 = X[2] * u[0] - X[0] * u[2]
    c2 = X[0] * u[1] - X[1] * u[0]
    return (c0 * m0 + c1 * m1 + c2 * m2) / (m0 * m0 + m1 * m1 + m2 * m2) * r2


@_jit
def triangulation_update(R, t, rays, normals, count, Pb, Lb, Pa, La, Rm, tm, min_translation, min_parallax, zp, okp, z0, lt, okl):
    """One update of :class:`~sensiservo.control.TriangulationDepthEstimator` (its window
    rules and least squares) in place on the window ``R (W, 3, 3)``, ``t (W, 3)``, ``rays
    (W, n, 3)``, ``normals (W, m, 3)`` holding ``count`` views; ``Pb, Lb`` / ``Pa, La``: the
    features before / after the executed motion ``(Rm, tm)`` (new camera frame in the old).

    Points: ``X`` minimising the squared distances to every view's ray, ``sum_v (I - d d^T) X
    = sum_v (I - d d^T) c_v``, solved by :func:`solve3` (a point whose system is too
    ill-conditioned is not ok). Lines: the 3-D line closest to every interpretation plane,
    from the eigen-decomposition of ``N^T N`` (:func:`sym_eig`): direction = the smallest
    eigenvector (the reference's least right singular vector), a point = the least-squares
    solution in the two others, ok when the second singular value ``sqrt(lam_1)`` exceeds
    ``min_parallax``. Writes ``zp, okp (n,)``, ``z0, lt, okl (m,)``; returns
    ``(new count, T_INFORMATIVE or T_UNINFORMATIVE, baseline)``.
    """
    W = R.shape[0]
    n = Pa.shape[0]
    m = La.shape[0]
    tmp = np.empty((3, 3))
    # the window in the new frame: R_v <- Rm^T R_v, t_v <- Rm^T (t_v - tm)
    for v in range(count):
        for i in range(3):
            for k in range(3):
                tmp[i, k] = Rm[0, i] * R[v, 0, k] + Rm[1, i] * R[v, 1, k] + Rm[2, i] * R[v, 2, k]
        R[v] = tmp
        d0 = t[v, 0] - tm[0]
        d1 = t[v, 1] - tm[1]
        d2 = t[v, 2] - tm[2]
        for i in range(3):
            t[v, i] = Rm[0, i] * d0 + Rm[1, i] * d1 + Rm[2, i] * d2
    # the previous view joins only if it adds baseline (or the window is empty)
    if count == 0 or math.sqrt(tm[0] * tm[0] + tm[1] * tm[1] + tm[2] * tm[2]) >= min_translation:
        if count == W:
            for v in range(W - 1):
                R[v] = R[v + 1]
                t[v] = t[v + 1]
                rays[v] = rays[v + 1]
                normals[v] = normals[v + 1]
            count = W - 1
        for i in range(3):
            for k in range(3):
                R[count, i, k] = Rm[k, i]
            t[count, i] = -(tm[0] * Rm[0, i] + tm[1] * Rm[1, i] + tm[2] * Rm[2, i])
        for i in range(Pb.shape[0]):
            nr = math.sqrt(Pb[i, 0] * Pb[i, 0] + Pb[i, 1] * Pb[i, 1] + 1.0)
            rays[count, i, 0] = Pb[i, 0] / nr
            rays[count, i, 1] = Pb[i, 1] / nr
            rays[count, i, 2] = 1.0 / nr
        for j in range(Lb.shape[0]):
            c = math.cos(Lb[j, 1])
            s = math.sin(Lb[j, 1])
            nr = math.sqrt(c * c + s * s + Lb[j, 0] * Lb[j, 0])
            normals[count, j, 0] = c / nr
            normals[count, j, 1] = s / nr
            normals[count, j, 2] = -Lb[j, 0] / nr
        count += 1
    baseline = 0.0
    for v in range(count):
        baseline = max(baseline, math.sqrt(t[v, 0] * t[v, 0] + t[v, 1] * t[v, 1] + t[v, 2] * t[v, 2]))
    if baseline < min_translation:
        return count, T_UNINFORMATIVE, baseline

    D = np.empty(3)
    for i in range(n):
        nr = math.sqrt(Pa[i, 0] * Pa[i, 0] + Pa[i, 1] * Pa[i, 1] + 1.0)
        e0 = Pa[i, 0] / nr
        e1 = Pa[i, 1] / nr
        e2 = 1.0 / nr
        a00 = 1.0 - e0 * e0  # the current view's projector (centre at the origin: no b term)
        a01 = -e0 * e1
        a02 = -e0 * e2
        a11 = 1.0 - e1 * e1
        a12 = -e1 * e2
        a22 = 1.0 - e2 * e2
        b0 = b1 = b2 = 0.0
        par = 0.0
        for v in range(count):
            for k in range(3):
                D[k] = R[v, k, 0] * rays[v, i, 0] + R[v, k, 1] * rays[v, i, 1] + R[v, k, 2] * rays[v, i, 2]
            a00 += 1.0 - D[0] * D[0]
            a01 -= D[0] * D[1]
            a02 -= D[0] * D[2]
            a11 += 1.0 - D[1] * D[1]
            a12 -= D[1] * D[2]
            a22 += 1.0 - D[2] * D[2]
            dt = D[0] * t[v, 0] + D[1] * t[v, 1] + D[2] * t[v, 2]  # (I - D D^T) t_v
            b0 += t[v, 0] - D[0] * dt
            b1 += t[v, 1] - D[1] * dt
            b2 += t[v, 2] - D[2] * dt
            c0 = e1 * D[2] - e2 * D[1]
            c1 = e2 * D[0] - e0 * D[2]
            c2 = e0 * D[1] - e1 * D[0]
            par = max(par, math.sqrt(c0 * c0 + c1 * c1 + c2 * c2))
        x0, x1, x2, cond = solve3(a00, a01, a02, a11, a12, a22, b0, b1, b2, MAX_COND)
        zp[i] = x2
        okp[i] = par > min_parallax and cond > 0.0

    G = np.empty((3, 3))
    V = np.empty((3, 3))
    lam = np.empty(3)
    X = np.empty(3)
    u = np.empty(3)
    for j in range(m):
        rho = La[j, 0]
        c = math.cos(La[j, 1])
        s = math.sin(La[j, 1])
        nr = math.sqrt(c * c + s * s + rho * rho)
        q0 = c / nr
        q1 = s / nr
        q2 = -rho / nr
        G[0, 0] = q0 * q0
        G[0, 1] = q0 * q1
        G[0, 2] = q0 * q2
        G[1, 1] = q1 * q1
        G[1, 2] = q1 * q2
        G[2, 2] = q2 * q2
        h0 = h1 = h2 = 0.0  # N^T d (the current view's plane passes through the origin: d = 0)
        for v in range(count):
            for k in range(3):
                D[k] = R[v, k, 0] * normals[v, j, 0] + R[v, k, 1] * normals[v, j, 1] + R[v, k, 2] * normals[v, j, 2]
            dv = D[0] * t[v, 0] + D[1] * t[v, 1] + D[2] * t[v, 2]
            G[0, 0] += D[0] * D[0]
            G[0, 1] += D[0] * D[1]
            G[0, 2] += D[0] * D[2]
            G[1, 1] += D[1] * D[1]
            G[1, 2] += D[1] * D[2]
            G[2, 2] += D[2] * D[2]
            h0 += D[0] * dv
            h1 += D[1] * dv
            h2 += D[2] * dv
        G[1, 0] = G[0, 1]
        G[2, 0] = G[0, 2]
        G[2, 1] = G[1, 2]
        sym_eig(G, V, lam)  # ascending: lam[0] ~ 0 along the line, lam[1] = (2nd singular value)^2
        for k in range(3):
            u[k] = V[k, 0]
            X[k] = 0.0
        for e in range(1, 3):
            ce = (V[0, e] * h0 + V[1, e] * h1 + V[2, e] * h2) / lam[e]
            for k in range(3):
                X[k] += ce * V[k, e]
        okl[j] = lam[1] > 0.0 and math.sqrt(lam[1]) > min_parallax
        zf = _ray_line_depth(rho * c, rho * s, 1.0, X, u)
        z1 = _ray_line_depth(rho * c - _LINE_STEP * s, rho * s + _LINE_STEP * c, 1.0, X, u)
        z0[j] = zf
        lt[j] = (1.0 / z1 - 1.0 / zf) / _LINE_STEP
    return count, T_INFORMATIVE, baseline


@_jit
def triangulation_update_batch(R, t, rays, normals, count, idx, Pb, Lb, Pa, La, Rm, tm, min_translation, min_parallax, zp, okp, z0, lt, okl, status):
    """:func:`triangulation_update` for scenes ``idx`` (window arrays indexed by scene, the
    other inputs and the outputs by position in ``idx``); ``status (k,)`` receives each scene's."""
    for r in range(idx.shape[0]):
        s = idx[r]
        c, st, _b = triangulation_update(R[s], t[s], rays[s], normals[s], count[s], Pb[r], Lb[r], Pa[r], La[r], Rm[r], tm[r], min_translation, min_parallax, zp[r], okp[r], z0[r], lt[r], okl[r])
        count[s] = c
        status[r] = st
