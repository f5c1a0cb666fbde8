"""The compiled steps (control.kernels) against the NumPy reference laws and LAPACK.

The reference laws are themselves checked against finite differences of the true projection
(test_proposed.py, which now runs the kernel path by default); here the kernels must give
the reference's step to rounding, hand ill-conditioned cases to the SVD path, and compute a
batch scene by scene exactly as single steps.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from sensiservo.control import (
    ClassicalIBVS,
    DepthEstimate,
    PartiallyDecoupledIBVS,
    ServoInputError,
    StepLimits,
    kernels,
)
from sensiservo.control.base import pinv_checked
from sensiservo.eval.groundtruth import project, random_rectangle, rectangle_truth
from sensiservo.features import RECTANGLE_AREAS_ALL, FeatureSet

ATOL = 1e-12


def scene(rng, depth_error=0.2):
    """A random rectangle view (current), a desired view, and perturbed depth estimates."""
    C = random_rectangle(rng)
    Cd = random_rectangle(rng, tilt_deg=(0.0, 5.0), dist=(0.45, 0.5), centre=0.02)
    zp, z0 = rectangle_truth(C)[:2]
    k = rng.uniform(1 - depth_error, 1 + depth_error, 2)
    return FeatureSet.from_corners(project(C)), FeatureSet.from_corners(project(Cd)), DepthEstimate(zp * k[0], z0 * k[1])


def both(law, cur, des, dep):
    law.engine = "reference"
    ref = law.step(cur, des, dep)
    law.engine = "kernel"
    fast = law.step(cur, des, dep)
    return ref, fast


def assert_same_step(ref, fast):
    np.testing.assert_allclose(fast.twist, ref.twist, atol=ATOL, rtol=0)
    assert fast.converged == ref.converged
    dr, df = ref.diagnostics, fast.diagnostics
    assert set(df.parts) == set(dr.parts)
    for k in dr.parts:
        np.testing.assert_allclose(df.parts[k], dr.parts[k], atol=ATOL, rtol=0, err_msg=k)
    assert set(df.matrices) == set(dr.matrices)
    for k, m in dr.matrices.items():
        assert df.matrices[k].shape == m.shape and df.matrices[k].rank == m.rank
        assert df.matrices[k].cond == pytest.approx(m.cond, rel=1e-7)  # diagnostics (solve3's eigenvalues)
    for k, v in dr.errors.items():
        assert df.errors[k] == pytest.approx(v, abs=1e-15)
    assert df.gain_rotation == pytest.approx(dr.gain_rotation, rel=1e-12) if dr.gain_rotation is not None else df.gain_rotation is None
    assert df.monitor == dr.monitor and df.notes == dr.notes
    assert df.limited == dr.limited and df.limit_scale == pytest.approx(dr.limit_scale, rel=1e-12)


def test_sym_eig_matches_lapack(rng):
    for n in (3, 6):
        for _ in range(200):
            A = rng.normal(size=(2 * n, n)) * rng.uniform(0.01, 10, n)
            G = A.T @ A
            V, lam = np.empty((n, n)), np.empty(n)
            kernels.sym_eig(G.copy(), V, lam)
            np.testing.assert_allclose(lam, np.linalg.eigvalsh(G), rtol=1e-11, atol=1e-13 * lam.max())
            np.testing.assert_allclose(V @ np.diag(lam) @ V.T, G, atol=1e-12 * lam.max())
            np.testing.assert_allclose(V.T @ V, np.eye(n), atol=1e-13)


def test_closed_form_solve_agrees_with_svd(rng):
    """``(A^T A)^-1 A^T b`` through Jacobi = SVD pseudo-inverse where cond(A) <= max_cond, and
    the kernel refuses (-1: the SVD path) above it and for rank-deficient A."""
    for n in (3, 6):
        for cond in (1.0, 1e2, 3e3, 1e5):
            for _ in range(20):
                U, _ = np.linalg.qr(rng.normal(size=(2 * n, n)))
                W, _ = np.linalg.qr(rng.normal(size=(n, n)))
                s = np.geomspace(1.0, 1.0 / cond, n)
                A = (U * s) @ W.T
                b = rng.normal(size=2 * n)
                x, V, lam = np.empty(n), np.empty((n, n)), np.empty(n)
                c = kernels._gram_solve(A.T @ A, A.T @ b, x, 1e6, V, lam)
                Ap, rep = pinv_checked(A, "A", n)
                assert c == pytest.approx(rep.cond, rel=1e-6)
                # forming A^T A costs cond^2 eps relative accuracy, the reason for max_cond
                np.testing.assert_allclose(x, Ap @ b, atol=max(1e-13, 1e-15 * cond**2) * np.linalg.norm(Ap @ b))
                if n == 3 and cond > 1e4:  # beyond the kernels' max_cond: declined, reference path
                    G = A.T @ A
                    assert kernels.solve3(G[0, 0], G[0, 1], G[0, 2], G[1, 1], G[1, 2], G[2, 2], *(A.T @ b), kernels.MAX_COND)[3] == -1.0
                elif n == 3:  # the proposed law's closed form
                    G = A.T @ A
                    r = kernels.solve3(G[0, 0], G[0, 1], G[0, 2], G[1, 1], G[1, 2], G[2, 2], *(A.T @ b), kernels.MAX_COND)
                    assert r[3] == pytest.approx(rep.cond, rel=1e-7 + 1e-13 * cond**2)  # 1e-7: two close eigenvalues, as roots of a quadratic
                    # (measured: error / cond^2 ~ 1e-16 up to cond 1e4)
                    np.testing.assert_allclose(r[:3], Ap @ b, atol=max(1e-13, 1e-15 * cond**2) * np.linalg.norm(Ap @ b))
        A = rng.normal(size=(2 * n, n))
        A[:, -1] = A[:, 0] * (1 + 1e-8)  # cond ~ 1e8
        for _ in range(2):
            G = A.T @ A
            assert kernels._gram_solve(G.copy(), A.T @ b, x, 1e6, V, lam) == -1.0
            if n == 3:
                assert kernels.solve3(G[0, 0], G[0, 1], G[0, 2], G[1, 1], G[1, 2], G[2, 2], *(A.T @ b), 1e6)[3] == -1.0
            A[:, -1] = A[:, 0]


@pytest.mark.parametrize(
    "kw",
    [
        {},  # the paper's law: monitor, limits, paper thresholds
        {"monitor_limit": None, "limits": None},
        {"monitor_limit": 0.002},  # the monitor acts on most steps
        {"area_rotation_sign": -1.0, "gain_rotation": 0.3, "gain_translation": 0.9},
        {"limits": StepLimits(np.radians(0.5), 0.005)},  # the limits act on most steps
        {"limits": StepLimits(np.radians(0.5), 0.005, rule="per_axis")},
        {"line_angles": "undirected", "derotate": False, "limits": StepLimits(rule="per_axis")},  # the paper preset
        {"line_angles": "undirected"},
        {"derotate": False},
    ],
)
def test_proposed_kernel_equals_reference(rng, kw):
    law = PartiallyDecoupledIBVS(**kw)
    monitored = limited = 0
    for _ in range(150):
        cur, des, dep = scene(rng)
        ref, fast = both(law, cur, des, dep)
        assert_same_step(ref, fast)
        monitored += bool(ref.diagnostics.monitor)
        limited += ref.diagnostics.limited
    if kw.get("monitor_limit") == 0.002:
        assert monitored > 100
    if "limits" in kw and kw["limits"] is not None and kw["limits"].max_translation_m < 0.1:
        assert limited > 100


def test_proposed_kernel_all_four_areas_and_converged(rng):
    law = PartiallyDecoupledIBVS()
    for _ in range(50):
        C = random_rectangle(rng)
        cur = FeatureSet.from_corners(project(C), areas=RECTANGLE_AREAS_ALL)
        dep = DepthEstimate(*rectangle_truth(C)[:2])
        des = FeatureSet.from_corners(project(C) + rng.normal(0, 1e-3, (4, 2)), areas=RECTANGLE_AREAS_ALL)
        ref, fast = both(law, cur, des, dep)
        assert ref.diagnostics.parts["S_w"].shape == (4,)
        assert_same_step(ref, fast)
    ref, fast = both(law, cur, cur, dep)  # at the goal: converged, zero twist
    assert ref.converged and fast.converged and not fast.twist.any()
    assert_same_step(ref, fast)


def test_ibvs_kernel_equals_reference(rng):
    for limits in (StepLimits(), None):
        law = ClassicalIBVS(limits=limits)
        for _ in range(150):
            cur, des, dep = scene(rng)
            assert_same_step(*both(law, cur, des, dep))
            pts = FeatureSet(points=cur.points)  # points only, as ViSP's 4-point IBVS
            assert_same_step(*both(law, pts, FeatureSet(points=des.points), DepthEstimate(dep.points)))


def test_ill_conditioned_goes_to_svd_path(rng):
    """Nearly parallel lines: L_lw has cond ~1e7 > max_cond; the kernel declines and the law's
    answer is the reference SVD path's; exactly parallel ones raise (rank 2) on either engine."""
    cur, des, dep = scene(rng)
    law = PartiallyDecoupledIBVS()
    for eps, cond in ((1e-7, 1e6), (0.0, None)):
        th = np.arange(4) * eps
        fs = FeatureSet(points=cur.points, lines=np.column_stack([[0.1, 0.2, 0.3, 0.4], th]), areas=cur.areas, directions=np.ones(4))
        out, sw = np.empty(kernels.PROPOSED.size), np.empty(1)
        kernels.proposed_step(fs.points, fs.lines, des.points, des.oriented_lines, des.oriented_line_cs, des.area_values(), dep.points, dep.lines_z0, law.areas_array(fs.areas), law.kernel_params(), out, sw)
        assert out[kernels.PROPOSED.index("status")] == kernels.STATUS_ILL
        if cond is None:
            for engine in ("kernel", "reference"):
                law.engine = engine
                with pytest.raises(ServoInputError, match="rank 2"):
                    law.step(fs, des, dep)
            continue
        ref, fast = both(law, fs, des, dep)
        assert ref.diagnostics.matrices["L_lw"].cond > cond
        assert np.array_equal(ref.twist, fast.twist) and fast.diagnostics.matrices == ref.diagnostics.matrices


def test_bad_depth_raises_like_reference(rng):
    cur, des, dep = scene(rng)
    for bad in (np.nan, 0.0, -0.5, np.inf):
        z = dep.points.copy()
        z[2] = bad
        for law in (PartiallyDecoupledIBVS(), ClassicalIBVS()):
            law.engine = "kernel"
            with pytest.raises(ServoInputError, match="finite and > 0"):
                law.step(cur, des, DepthEstimate(z, dep.lines_z0))


def test_engine_name_checked():
    law = PartiallyDecoupledIBVS()
    law.engine = "fast"
    with pytest.raises(ValueError, match="engine"):
        law.step(FeatureSet(), FeatureSet())


def test_batch_is_bit_equal_to_single_steps(rng):
    N = 64
    law = PartiallyDecoupledIBVS(monitor_limit=0.01)
    scenes = [scene(rng) for _ in range(N)]
    des = scenes[0][1]
    P = np.stack([s[0].points for s in scenes])
    L = np.stack([s[0].oriented_lines for s in scenes])
    Zp = np.stack([s[2].points for s in scenes])
    Zl = np.stack([s[2].lines_z0 for s in scenes])
    ar, prm = law.areas_array(des.areas), law.kernel_params()
    out, sw = np.empty((N, kernels.PROPOSED.size)), np.empty((N, 1))
    Pd, Ld, Ldcs, Sd = (np.repeat(a[None], N, 0) for a in (des.points, des.oriented_lines, des.oriented_line_cs, des.area_values()))
    kernels.proposed_step_batch(P, L, Pd, Ld, Ldcs, Sd, Zp, Zl, ar, prm, out, sw)
    o1, s1 = np.empty(kernels.PROPOSED.size), np.empty(1)
    for i in range(N):
        kernels.proposed_step(P[i], L[i], des.points, des.oriented_lines, des.oriented_line_cs, des.area_values(), Zp[i], Zl[i], ar, prm, o1, s1)
        assert np.array_equal(out[i], o1) and np.array_equal(sw[i], s1)


def test_batched_ibvs_equals_the_svd_reference(rng):
    """The batched IBVS kernel (the normal equations by Cholesky plus one correction from the
    rows' residual, no eigen-decomposition) against ``ClassicalIBVS``'s NumPy/SVD reference: the same twist to
    1e-12 relative, its condition bound within [cond_2, 6 cond_2] of the SVD's, convergence and
    limits as the reference; points in a line (rank < 6) and bad depths handed back."""
    N = 200
    scenes = [scene(rng) for _ in range(N)]
    P = np.stack([s[0].points for s in scenes])
    Pd = np.stack([s[1].points for s in scenes])
    Zp = np.stack([s[2].points for s in scenes])
    Pd[:10] = P[:10] + rng.normal(0, 1e-3, (10, 4, 2))  # converged scenes (errors below the threshold)
    P[10] = P[10, 0]  # one point four times: L_x has rank 2
    Zp[11, 2] = -0.3  # a bad depth
    for law in (ClassicalIBVS(), ClassicalIBVS(limits=StepLimits(rule="per_axis")), ClassicalIBVS(limits=None)):
        out = np.empty((N, kernels.IBVS.size))
        kernels.ibvs_step_batch(P, Pd, Zp, *law.kernel_params(), out)
        r = kernels.IBVS.view(out)
        assert r.status[10] == kernels.STATUS_ILL and r.status[11] == kernels.STATUS_BAD_INPUT
        for i in range(N):
            if i in (10, 11):
                continue
            ref = law.reference_step(FeatureSet(points=P[i]), FeatureSet(points=Pd[i]), DepthEstimate(Zp[i]))
            assert r.status[i] == kernels.STATUS_OK and bool(r.converged[i]) == ref.converged == (i < 10)
            np.testing.assert_allclose(r.twist[i], ref.twist, rtol=0, atol=1e-12 * max(np.max(np.abs(ref.twist)), 1e-300))
            if not ref.converged:
                c = ref.diagnostics.matrices["L_x"].cond
                assert c * (1 - 1e-9) <= r.cond[i] <= 6 * c and r.scale[i] == pytest.approx(ref.diagnostics.limit_scale, rel=1e-12)
    # ill-conditioned but full rank: the kernel declines above max_cond
    out = np.empty((1, kernels.IBVS.size))
    kernels.ibvs_step_batch(P[12:13], Pd[12:13], Zp[12:13] * 1e5, *ClassicalIBVS().kernel_params(), out)
    assert kernels.IBVS.view(out).status[0] == kernels.STATUS_ILL


@pytest.mark.skipif(not kernels.JIT, reason="numba not installed: the kernels already run as Python")
def test_plain_python_kernel_equals_compiled(rng):
    """The fallback (same source, no numba) computes the same step."""
    law = PartiallyDecoupledIBVS()
    for _ in range(20):
        cur, des, dep = scene(rng)
        args = (cur.points, cur.oriented_lines, des.points, des.oriented_lines, des.oriented_line_cs, des.area_values(), dep.points, dep.lines_z0, law.areas_array(cur.areas), law.kernel_params())
        a, b = np.empty(kernels.PROPOSED.size), np.empty(kernels.PROPOSED.size)
        kernels.proposed_step(*args, a, np.empty(1))
        kernels.proposed_step.py_func(*args, b, np.empty(1))
        np.testing.assert_allclose(a, b, atol=1e-14, rtol=0)


def test_no_jit_environment_falls_back():
    code = (
        "from sensiservo.control import kernels;"
        "print(kernels.JIT, kernels.use_kernel('auto'))"
    )
    env = {**os.environ, "SENSISERVO_NO_JIT": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_scalar_helpers_equal_their_numpy_twins(rng):
    """Each compiled feature formula against the NumPy function it names as its twin (the
    NumPy functions are checked against finite differences of the projection elsewhere)."""
    from sensiservo.control.proposed import L_lw, L_xv, L_xw
    from sensiservo.features import (
        circular_mean,
        directed_line_difference,
        line_difference,
        wrap_angle,
    )
    from sensiservo.features.distance import distance_rows
    from sensiservo.features.point import point_rows

    for _ in range(200):
        x, y = rng.uniform(-0.6, 0.6, 2)
        z, z0 = rng.uniform(0.3, 2.0, 2)
        rho, rho_d = rng.uniform(0.0, 0.6, 2)
        theta, theta_d = rng.uniform(-np.pi, np.pi, 2)
        w = rng.normal(size=3)
        e = rng.normal(size=2)
        r = np.empty((2, 6))
        kernels._point_rows(x, y, 1 / z, r)
        np.testing.assert_allclose(r, point_rows(np.array([x]), np.array([y]), 1 / z)[0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(kernels._point_rotation_rates(x, y, *w), L_xw(np.array([[x, y]])) @ w, rtol=0, atol=1e-14)
        np.testing.assert_allclose(kernels._xv_transpose(x, y, 1 / z, *e), L_xv(np.array([[x, y]]), np.array([z])).T @ e, rtol=0, atol=1e-14)
        np.testing.assert_allclose(kernels._lw_row(rho, np.cos(theta), np.sin(theta)), L_lw(np.array([[rho, theta]]))[0, :2], rtol=0, atol=1e-15)
        np.testing.assert_allclose(kernels._line_error(rho, theta, rho_d, theta_d, True, 0.0), line_difference([rho, theta], [rho_d, theta_d]), rtol=0, atol=1e-15)
        Lc, Ld = np.column_stack([rng.uniform(-0.6, 0.6, 4), rng.uniform(-np.pi, np.pi, 4)]), np.column_stack([rng.uniform(-0.6, 0.6, 4), rng.uniform(-np.pi, np.pi, 4)])
        cs = lambda A: np.column_stack([np.cos(A[:, 1]), np.sin(A[:, 1])])  # noqa: E731
        mu = kernels._angle_mean(cs(Lc), cs(Ld))
        assert mu == pytest.approx(float(circular_mean(wrap_angle(Lc[:, 1] - Ld[:, 1]))), abs=1e-14)
        ref = directed_line_difference(Lc, Ld)
        for j in range(4):
            np.testing.assert_allclose(kernels._line_error(*Lc[j], *Ld[j], False, mu), [ref[0][j], ref[1][j]], rtol=0, atol=1e-14)
        d, *row = kernels._distance_row(x, y, 1 / z, rho, np.cos(theta), np.sin(theta), 1 / z0)
        ref = distance_rows(*(np.array([a]) for a in (x, y, z, rho, theta, z0, 0.0)))[0]
        np.testing.assert_allclose(row, ref[:5], rtol=0, atol=1e-14)
        assert ref[5] == 0.0
        assert d == pytest.approx(rho - x * np.cos(theta) - y * np.sin(theta), abs=1e-15)


def test_wrap_equals_numpy_twin_bit_for_bit(rng):
    """``_wrap`` (which skips the remainder inside (-pi, pi]) gives exactly
    ``features.wrap_angle``'s value, at the boundaries and far outside them too."""
    from sensiservo.features import wrap_angle

    pi = np.pi
    edges = [0.0, -0.0, pi, -pi, 2 * pi, -2 * pi, 3 * pi, -3 * pi, 1e-20, -1e-20, 1e3, -1e3]
    edges += [np.nextafter(v, t) for v in (pi, -pi, 2 * pi, -2 * pi) for t in (-np.inf, np.inf)]
    angles = np.concatenate([edges, rng.uniform(-4 * pi, 4 * pi, 2000), rng.uniform(-pi, pi, 2000)])
    ours = np.array([kernels._wrap(a) for a in angles])
    ref = wrap_angle(angles)
    assert np.array_equal(ours, ref) and np.array_equal(np.signbit(ours), np.signbit(ref))


def test_layout_views_and_pack():
    lay = kernels.PROPOSED
    out = np.arange(float(lay.size))
    v = lay.view(out)
    assert v.twist.tolist() == list(range(6)) and v.status == lay.size - 1
    batch = np.vstack([out, out + 100])
    assert kernels.PROPOSED.view(batch).gain.tolist() == [lay.index("gain"), lay.index("gain") + 100]
    with pytest.raises(ValueError, match="missing"):
        kernels.PROPOSED_PARAMS.pack(gain_w=1.0)
    with pytest.raises(AttributeError):
        v.no_such_field


@pytest.mark.parametrize("kw", [{}, {"line_angles": "undirected", "derotate": False, "limits": StepLimits(rule="per_axis")}])
def test_proposed_kernel_equals_reference_at_any_rotation_about_the_axis(rng, kw):
    """Current views turned by up to a half turn about the optical axis and shifted so that
    lines cross the image centre: directed errors near +-pi, signed distances, de-rotation."""
    from sensiservo.eval.groundtruth import rotation

    law = PartiallyDecoupledIBVS(**kw)
    for a in np.radians(np.r_[rng.uniform(-180, 180, 60), 179.9, -179.9, 180.0, 90.0]):
        C = random_rectangle(rng, centre=0.5) @ rotation([0, 0, 1], a).T
        Cd = random_rectangle(rng, tilt_deg=(0.0, 5.0), dist=(0.45, 0.5), centre=0.02)
        zp, z0 = rectangle_truth(C)[:2]
        cur, des = FeatureSet.from_corners(project(C)), FeatureSet.from_corners(project(Cd))
        assert_same_step(*both(law, cur, des, DepthEstimate(zp, z0)))
