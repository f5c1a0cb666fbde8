"""The compiled inner loops of the edge refinement (vision.kernels) against their NumPy /
OpenCV twins: the profile analysis, the robust line fit, the distortion model both ways, and
whole refinements and tracked frames with the kernels switched off."""

import cv2
import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.sim import Envelope, RectangleTarget
from sensiservo.sim.render import RenderSettings, render
from sensiservo.vision import Camera, kernels
from sensiservo.vision import refine as R
from sensiservo.vision.camera import _UNDISTORT_CRITERIA
from sensiservo.vision.extract import extract, track

pytestmark = pytest.mark.skipif(not kernels.JIT, reason="numba not available: the NumPy path is the only one")

CAM = Camera.Example()
TARGET = RectangleTarget()


def _frame(seed: int, **settings):
    rng = np.random.default_rng(seed)
    T = Envelope().sample(rng, TARGET, SE3.Trans(0, 0, -0.48), CAM)[1]
    truth = CAM.project(TARGET.features(T).points)
    return render(TARGET, T, CAM, RenderSettings(**settings), rng), truth, rng


def _side_profiles(truth, rng, n=600, jitter_px=3.0):
    """Profile centres scattered about the true top side, normals roughly outward."""
    a, b = truth[0], truth[1]
    s = rng.uniform(0.05, 0.95, n)
    uv = a + s[:, None] * (b - a) + rng.normal(0, jitter_px, (n, 2))
    d = (b - a) / np.linalg.norm(b - a)
    nrm = np.array([d[1], -d[0]])
    if nrm @ (truth.mean(axis=0) - a) > 0:
        nrm = -nrm
    nv = nrm + rng.normal(0, 0.02, (n, 2))
    return uv, nv / np.linalg.norm(nv, axis=1, keepdims=True)


@pytest.mark.parametrize("W", [8.0, 21.0])
@pytest.mark.parametrize("local_px", [None, 3.0])
@pytest.mark.parametrize("noise", [0.0, 4.0])
@pytest.mark.parametrize("model", ["rising", "either"])
@pytest.mark.parametrize("thin_gap", [False, True])
def test_profile_analysis_equals_the_numpy_reference(W, local_px, noise, model, thin_gap):
    img, truth, rng = _frame(3, noise_gray=noise)
    uv, nv = _side_profiles(truth, rng)
    uv[:5] = [[-3.0, 10.0], [5.0, 5.0], [CAM.width - 2.0, 400.0], [800.0, CAM.height + 4.0], [1.0, 1.0]]  # off the image
    gray_f = img.astype(np.float32)
    e, con, valid, (lo, hi), sgn = R._edge_offsets(gray_f, uv, nv, W, 4.0, 20.0, local_px, model, thin_gap)
    e0, con0, valid0, (lo0, hi0), sgn0 = R._edge_offsets_reference(gray_f, uv, nv, W, 4.0, 20.0, local_px, model, thin_gap)
    assert np.array_equal(valid, valid0) and np.array_equal(sgn, sgn0)
    assert 0.3 < valid.mean() < 1.0  # both kinds of profile occur
    # float32 sums in another order: ~1e-6 px, ~1e-5 grey levels
    assert np.abs(e - e0).max() < 1e-4
    assert np.abs(con - con0).max() < 1e-3
    assert np.abs(lo - lo0).max() < 1e-3 and np.abs(hi - hi0).max() < 1e-3


@pytest.mark.parametrize("first", [True, False])
def test_robust_line_equals_the_numpy_reference(first):
    rng = np.random.default_rng(5)
    f = 0.5 * (CAM.fx + CAM.fy)
    for trial in range(20):
        m = int(rng.integers(10, 400))
        phi = rng.uniform(0, np.pi)
        n_true = np.array([-np.sin(phi), np.cos(phi)])
        c_true = rng.uniform(-0.3, 0.3)
        along = np.column_stack([np.cos(phi), np.sin(phi)]) * rng.uniform(-0.3, 0.3, (m, 1))
        pts = along + (c_true + rng.normal(0, 0.3 / f, (m, 1))) * n_true
        out = rng.random(m) < 0.15  # outliers, a few px off
        pts[out] += rng.normal(0, 6 / f, (out.sum(), 1)) * n_true
        n0 = n_true + rng.normal(0, 1e-3, 2)
        n0 /= np.linalg.norm(n0)
        c0 = c_true + rng.normal(0, 0.5 / f)
        gate = 1.5 if first else 2.5  # RefineParams.ransac_gate_px, gate_px
        got, ref = R._robust_line(pts, n0, c0, f, first, gate), R._robust_line_reference(pts, n0, c0, f, first, gate)
        assert (got is None) == (ref is None)
        if ref is None:
            continue
        assert np.abs(got[0] - ref[0]).max() < 1e-12 and abs(got[1] - ref[1]) < 1e-12
        assert np.array_equal(got[2], ref[2])
        assert np.abs(got[3] - ref[3]).max() < 1e-9  # px
    assert R._robust_line(np.zeros((5, 2)), np.array([0.0, 1.0]), 0.0, f, first, 2.5) is None


@pytest.mark.parametrize("cam", [CAM, Camera(900.0, 910.0, 330.0, 250.0, 640, 480, (0.2, -0.3, 1e-3, -2e-3))], ids=["example", "4-coefficient"])
def test_distortion_kernels_equal_opencv(cam):
    rng = np.random.default_rng(7)
    uv = rng.uniform([-20, -20], [cam.width + 20, cam.height + 20], (2000, 2))
    xy = cam.normalize(uv)  # OpenCV
    if kernels.JIT:  # the kernel undistortion that kernels.edge_points uses, against OpenCV's
        got = np.empty_like(uv)
        _, max_iter, eps = _UNDISTORT_CRITERIA
        kernels.undistort(np.ascontiguousarray(uv), *R._intrinsics(cam), max_iter, eps, got)
        assert np.abs(got - xy).max() * cam.fx < 1e-9
    assert np.abs(R._project(cam, xy) - cam.project(xy)).max() < 1e-9


def _no_jit(monkeypatch):
    monkeypatch.setattr(kernels, "JIT", False)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_refine_with_and_without_the_kernels(seed, monkeypatch):
    img, truth, rng = _frame(seed, noise_gray=2.0)
    start = truth + rng.normal(0, 2.0, truth.shape)
    gray_f = img.astype(np.float32)
    p = R.RefineParams(**{**R.PLAIN_EDGES, "local_contrast_px": 3.0})
    fast = R.refine(gray_f, CAM, start, p)
    _no_jit(monkeypatch)
    ref = R.refine(gray_f, CAM, start, p)
    assert fast.ok and ref.ok
    assert np.abs(CAM.project(fast.corners_xy) - CAM.project(ref.corners_xy)).max() < 1e-4  # px
    assert np.array_equal(fast.n_points, ref.n_points)
    assert np.allclose(fast.support, ref.support) and np.allclose(fast.contrast, ref.contrast, atol=1e-3)


def test_track_and_extract_with_and_without_the_kernels(monkeypatch):
    img, truth, rng = _frame(4)
    guess = truth + rng.normal(0, 5.0, truth.shape)
    fast_t, fast_e = track(img, CAM, guess), extract(img, CAM)
    _no_jit(monkeypatch)
    ref_t, ref_e = track(img, CAM, guess), extract(img, CAM)
    for a, b in ((fast_t, ref_t), (fast_e, ref_e)):
        assert a.found and b.found
        assert np.abs(a.corners_px - b.corners_px).max() < 1e-4
        assert np.abs(a.corners_px - truth).max() < 0.1  # and both on the true corners


def test_batched_quad_geometry_equals_the_scalar_functions():
    # detect ranks thousands of Hough quadrilaterals at once with quad.poly_areas / convex_cw;
    # the scalar poly_area / is_convex_cw (doctested on a drawn square) are their references
    from sensiservo.vision.quad import convex_cw, is_convex_cw, poly_area, poly_areas

    rng = np.random.default_rng(3)
    Q = rng.uniform(0, 100, (3000, 4, 2))
    Q[:10] = Q[:10, [0, 0, 2, 3]]  # a repeated corner: a zero-length side
    assert np.allclose(poly_areas(Q), [poly_area(q) for q in Q], rtol=0, atol=1e-9)
    for angle in (0.0, 25.0):
        want = np.array([is_convex_cw(q, angle) for q in Q])
        assert want.any() and not want.all()  # both kinds occur
        assert np.array_equal(convex_cw(Q, angle), want)


def _thin_gap_row(x0: float, gap_px: float, levels=(170.0, 205.0, 130.0), width: int = 64) -> np.ndarray:
    """One image row, pixels (centres at 0, 1, ...) integrating exactly ``levels[0]`` left of
    ``x0``, ``levels[1]`` over the next ``gap_px`` and ``levels[2]`` beyond."""
    a, b, c = levels
    edges = np.arange(width + 1) - 0.5

    def cum(u):  # the integral of the pattern from -0.5 to u
        u = np.asarray(u, dtype=float)
        return a * (np.minimum(u, x0) + 0.5) + b * np.clip(u - x0, 0, gap_px) + c * np.maximum(u - x0 - gap_px, 0)

    return np.diff(cum(edges))


def test_thin_gap_contrast_equals_the_numpy_reference_and_the_rise():
    """``RefineParams.thin_gap_contrast`` on a dark side (165), a light gap 2-3 px wide (210)
    and darker clutter beyond (130), blurred (sigma 1 px): the kernel and its NumPy twin agree,
    every profile takes the side's own rising step (without the rule, where the blurred gap's
    local contrast falls short of 20 grey levels, some take the gap's far, falling step 2.4 px
    out), and its contrast is the rise to the gap's blurred peak, read off the image's pixels,
    never more."""
    rng = np.random.default_rng(11)
    sigma, (a, b, c) = 1.0, (165.0, 210.0, 130.0)
    took_far_step = 0
    for gap in (2.0, 2.5, 3.0):
        x0 = np.sort(30.0 + rng.uniform(0, 1, 12))
        img = np.stack([_thin_gap_row(x, gap, (a, b, c)) for x in x0]).astype(np.float32)
        img = cv2.GaussianBlur(np.repeat(img, 5, axis=0), (0, 0), sigma, sigmaY=1e-3)  # (across the rows: none)
        uv = np.column_stack([x0, 5 * np.arange(12) + 2.0])
        nv = np.tile([1.0, 0.0], (12, 1))  # outward: the dark side left, then the gap, then the clutter
        args = (img, uv, nv, 8.0, 4.0, 20.0, 3.0, "either")
        e, con, valid, (lo, hi), sgn = R._edge_offsets(*args, True)
        e0, con0, valid0, (lo0, hi0), sgn0 = R._edge_offsets_reference(*args, True)
        assert np.array_equal(valid, valid0) and np.array_equal(sgn, sgn0)
        assert np.abs(e - e0).max() < 1e-4 and np.abs(con - con0).max() < 1e-3
        took_far_step += int(np.sum(R._edge_offsets(*args, False)[4] < 0))
        rise = img[5 * np.arange(12) + 2].max(axis=1) - a  # the gap's blurred peak in each profile's row
        assert valid.all() and np.all(sgn > 0) and np.all(np.abs(e) < 1.0), (gap, e, sgn)
        # (the lobe ends where the derivative is 10 % of its peak, sampled every 0.5 px: up to a
        # fifth of the rise is left out at its ends)
        assert np.all(con <= rise + 0.5) and np.all(con >= 0.8 * rise), (gap, rise, con)
    assert took_far_step >= 3  # the rule is what makes the difference
