"""The finder's named acceptance checks and their typed rejections (vision.rejection), against
geometry: figures built in space and projected, a corner placed a known distance from the
border, an arc of known sagitta; and the named presets of ExtractParams."""

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.sim import RectangleTarget
from sensiservo.sim.render import RenderSettings, render
from sensiservo.vision import Camera
from sensiservo.vision.extract import DETECT_PRESETS, PRESETS, ExtractParams, extract
from sensiservo.vision.identity import IdentityParams, check_in_view, check_shape
from sensiservo.vision.refine import RefineParams, check_bow, check_residual
from sensiservo.vision.rejection import Check, Rejection

CAM = Camera.Example()
TARGET = RectangleTarget()


def _view(corners_3d: np.ndarray, T: SE3) -> np.ndarray:
    """Normalized-plane image of plane figure corners (target frame, metres) seen from ``T``."""
    P = np.asarray(T.A[:3, :3] @ corners_3d.T + T.A[:3, 3:4]).T
    return P[:, :2] / P[:, 2:3]


def _tilted(deg_x: float, deg_y: float) -> SE3:
    return SE3.Trans(0.02, -0.01, 0.7) * SE3.Rx(np.radians(deg_x)) * SE3.Ry(np.radians(deg_y))


def test_a_square_in_space_fails_the_aspect_prior_by_its_true_ratio():
    # a 0.2 m square, tilted 35 deg: its image is far from square, but in space it is 1:1
    sq = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
    xy = _view(sq, _tilted(35.0, 10.0))
    want = 0.3275 / 0.2
    r = check_shape(xy, IdentityParams(aspect_ratio=want))
    assert isinstance(r, Rejection) and r.kind is Check.ASPECT
    assert r.value == pytest.approx(abs(1.0 / want - 1.0), abs=1e-9)  # the square's 1 against 1.64
    assert r.limit == 0.2 and str(r) == "aspect ratio 1.00 as a rectangle, expected 1.64"
    # the target's own proportions pass, at the same tilt
    rect = np.array([[-0.16375, -0.1, 0.0], [0.16375, -0.1, 0.0], [0.16375, 0.1, 0.0], [-0.16375, 0.1, 0.0]])
    assert check_shape(_view(rect, _tilted(35.0, 10.0)), IdentityParams(aspect_ratio=want)) is None


def test_a_parallelogram_in_space_is_rejected_by_its_true_skew():
    # a rhombus-like parallelogram with a 62 deg corner angle in its plane: 28 deg from a right angle
    a = np.radians(62.0)
    e1, e2 = np.array([0.25, 0.0, 0.0]), 0.15 * np.array([np.cos(a), np.sin(a), 0.0])
    P = np.array([np.zeros(3), e1, e1 + e2, e2]) - 0.5 * (e1 + e2)
    xy = _view(P, _tilted(-25.0, 20.0))
    r = check_shape(xy, IdentityParams())
    assert r.kind is Check.SKEW and r.limit == 15.0
    assert r.value == pytest.approx(28.0, abs=1e-6)
    assert check_shape(xy, IdentityParams(max_skew_deg=30.0)) is None


def test_check_in_view_measures_the_distance_to_the_border():
    uv = np.array([[100.0, 80.0], [CAM.width - 0.5 - 3.25, 80.0], [300.0, 200.0], [100.0, 200.0]])
    r = check_in_view(uv, CAM, IdentityParams())
    assert r.kind is Check.BORDER and r.value == pytest.approx(3.25) and r.limit == 5.0
    assert f"({uv[1, 0]:.1f}, 80.0)" in r.message
    assert check_in_view(uv, CAM, IdentityParams(border_margin_px=3.0)) is None
    outside = uv.copy()
    outside[0] = [-4.5, 80.0]  # 4 px beyond the left border
    assert check_in_view(outside, CAM, IdentityParams()).value == pytest.approx(-4.0)


def test_an_arc_is_rejected_by_its_bow():
    # edge points on a circle arc of radius 300 px over 120 px: sagitta 300 - sqrt(300^2 - 60^2)
    t = np.linspace(-60.0, 60.0, 96)
    rad = 300.0
    d = rad - np.sqrt(rad**2 - t**2)
    d = d - d.mean() - t * (t @ (d - d.mean())) / (t @ t)  # the line fit's residuals
    uv = np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 120.0], [0.0, 120.0]])
    arcs = [(t, d), (t, np.zeros_like(t)), (t, np.zeros_like(t)), (t, np.zeros_like(t))]
    r = check_bow(arcs, uv, RefineParams())
    sagitta = rad - np.sqrt(rad**2 - 60.0**2)
    assert r.kind is Check.BOW and r.message.startswith("edge 0 is curved")
    # the parabola through the arc's medians: the sagitta within 10 %
    assert r.value == pytest.approx(sagitta, rel=0.1)
    assert r.limit == pytest.approx(0.5 + 0.015 * 120.0)
    assert check_bow(arcs, uv, RefineParams(max_bow_px=None)) is None
    straight = [(t, np.zeros_like(t))] * 4
    assert check_bow(straight, uv, RefineParams()) is None


def test_check_residual_reports_the_worst_side():
    r = check_residual(np.array([0.4, 1.8, 0.3, 0.5]), RefineParams())
    assert r.kind is Check.RESIDUAL and r.value == 1.8 and r.limit == 1.5
    assert r.message == "edge residual rms [0.4, 1.8, 0.3, 0.5] px > 1.5"


def test_extract_reports_the_border_rejection_of_a_corner_2_px_from_the_border():
    # corner B 2 px from the right border (the margin is 5 px): the candidates with that corner
    # are turned down before any refinement, with a border rejection (of a candidate's
    # approximate corners: in the image, within the margin)
    def corner_b(tx):
        P = TARGET.corners_camera(SE3.Trans(tx, 0, -0.6))
        return CAM.project(P[:, :2] / P[:, 2:3])[1, 0]

    lo, hi = -0.2, 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if corner_b(mid) > CAM.width - 0.5 - 2.0 else (lo, mid)
    img = render(TARGET, SE3.Trans(hi, 0, -0.6), CAM, RenderSettings(), np.random.default_rng(5))
    ex = extract(img, CAM)
    assert not ex.found and ex.reason.startswith("partly_out_of_view"), ex.reason
    assert ex.rejection is not None and ex.rejection.kind is Check.BORDER
    assert 0.0 <= ex.rejection.value < ex.rejection.limit == 5.0
    assert ex.rejection.message == "corner near or beyond the border"


def test_the_named_presets():
    p = ExtractParams()
    assert PRESETS == ("full", "coarse", "tracking") and DETECT_PRESETS == ("full_resolution", "fallback")
    # the coarse profiles reach the edges from a search 3 x reduced: 4 px + 4 px a step
    assert p.preset("coarse", scale=3).profile_halfwidth_px == 16.0
    assert p.preset("coarse").profile_halfwidth_px == p.refine.profile_halfwidth_px
    assert p.preset("full").refine_iterations == 1 and p.preset("full").max_strip_share == p.refine.max_strip_share
    tr = p.preset("tracking")
    assert tr.max_strip_share is None and tr.max_bow_px is None and tr.min_support == p.refine.min_support
    assert p.detect_preset("full_resolution").max_detect_px is None
    assert p.detect_preset("fallback").segments == "lsd"
    with pytest.raises(ValueError, match="unknown preset 'fine'"):
        p.preset("fine")
    with pytest.raises(ValueError, match="no 'fallback'"):
        ExtractParams(fallback_segments=None).detect_preset("fallback")
    with pytest.raises(TypeError, match="unknown parameter"):
        ExtractParams(coarse_stepp_px=3.0)
    assert ExtractParams(coarse_step_px=3.0).preset("coarse").sample_step_px == 3.0
