"""Feature extraction from images (vision.extract) against the true projection of the 3-D
corners (``camera.project`` of ``RectangleTarget.features``), on rendered images."""

import json

import cv2
import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.features import FeatureSet
from sensiservo.features.geometry import line_difference
from sensiservo.sim import Envelope, RectangleTarget, offset_pose
from sensiservo.sim.render import RenderSettings, render
from sensiservo.vision import Camera
from sensiservo.vision.detect import detect
from sensiservo.vision.extract import (
    ExtractParams,
    Extraction,
    IdentityParams,
    RefineParams,
    draw_overlay,
    extract,
    to_json_dict,
)
from sensiservo.vision.nominal import nominal_camera

CAM = Camera.Example()
TARGET = RectangleTarget()
T_DES = SE3.Trans(0, 0, -0.48)


def envelope_poses(n, seed):
    rng = np.random.default_rng(seed)
    return [Envelope().sample(rng, TARGET, T_DES, CAM)[1] for _ in range(n)]


def errors(ex: Extraction, T):
    """Corner errors (px) and line-angle errors (deg) against the truth, identity included."""
    fs = TARGET.features(T)
    e_px = np.linalg.norm(ex.corners_px - CAM.project(fs.points), axis=1)
    _, dth = line_difference(ex.lines, fs.lines)
    return e_px, np.degrees(np.abs(dth))


def test_clean_renders_from_envelope_poses():
    rng = np.random.default_rng(1)
    e_all, a_all, area_rel = [], [], []
    for T in envelope_poses(20, seed=2017):
        img = render(TARGET, T, CAM, RenderSettings(noise_gray=0.0), rng)
        ex = extract(img, CAM)
        assert ex.found, ex.reason
        e, a = errors(ex, T)
        e_all.append(e)
        a_all.append(a)
        area_rel.append(ex.area / TARGET.features(T).area_values()[0] - 1)
        # the FeatureSet follows the paper's identity: line j through corners j, j+1
        assert np.allclose(ex.features.lines, FeatureSet.from_corners(ex.features.points).lines)
        assert np.allclose(ex.corners_px, CAM.project(ex.features.points))
    e_all, a_all = np.concatenate(e_all), np.concatenate(a_all)
    assert e_all.max() < 0.3, e_all.max()
    assert a_all.max() < 0.02, a_all.max()
    assert np.abs(area_rel).max() < 1e-3


def test_blur_and_noise():
    rng = np.random.default_rng(2)
    e_all = []
    for T in envelope_poses(20, seed=99):
        img = render(TARGET, T, CAM, RenderSettings(blur_px=1.0, noise_gray=3.0), rng)
        ex = extract(img, CAM)
        assert ex.found, ex.reason
        e_all.append(errors(ex, T)[0])
    assert np.concatenate(e_all).max() < 0.5


def test_heavy_blur_and_noise_still_subpixel():
    rng = np.random.default_rng(3)
    for T in envelope_poses(4, seed=5):
        ex = extract(render(TARGET, T, CAM, RenderSettings(blur_px=2.0, noise_gray=8.0), rng), CAM)
        assert ex.found, ex.reason
        assert errors(ex, T)[0].max() < 0.5


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cluttered_render_found_with_the_right_identity(seed):
    rng = np.random.default_rng(10 + seed)
    (T,) = envelope_poses(1, seed=300 + seed)
    s = RenderSettings(clutter=True, clutter_seed=seed, shadow=0.35, noise_gray=2.0)
    img = render(TARGET, T, CAM, s, rng)
    ex = extract(img, CAM)
    assert ex.found, ex.reason
    e, a = errors(ex, T)
    assert e.max() < 0.5 and a.max() < 0.05
    # smaller dark squares of the clutter are candidates too, and were not chosen
    assert ex.diagnostics["n_verified"] >= 1


def test_clutter_touching_the_edges():
    rng = np.random.default_rng(4)
    (T,) = envelope_poses(1, seed=41)
    img = render(TARGET, T, CAM, RenderSettings(clutter=True, clutter_seed=7, clutter_margin_m=0.0, shadow=0.3), rng)
    ex = extract(img, CAM)
    assert ex.found, ex.reason
    assert errors(ex, T)[0].max() < 0.5


def _corner_u(tx):
    P = TARGET.corners_camera(SE3.Trans(tx, 0, -0.6))
    return CAM.project(P[:, :2] / P[:, 2:3])[1, 0]  # corner B


def test_partly_out_of_view():
    rng = np.random.default_rng(5)
    # two corners outside the image
    T = offset_pose(T_DES, [80, 0, 0, 0, 0, 0])
    ex = extract(render(TARGET, T, CAM, RenderSettings(), rng), CAM)
    assert not ex.found and ex.reason.startswith("partly_out_of_view")
    assert ex.features is None and ex.corners_px is None and ex.lines is None and ex.area is None
    # one corner (B) outside: rotated view; two corners outside: tilted view
    for offset, n_out in (([0, 20, 0, 0, 0, 35], 1), ([0, 0, 0, 20, 0, 0], 2)):
        T = offset_pose(T_DES, offset)
        P = TARGET.corners_camera(T)
        assert (~CAM.in_image(CAM.project(P[:, :2] / P[:, 2:3]))).sum() == n_out
        ex = extract(render(TARGET, T, CAM, RenderSettings(), rng), CAM)
        assert not ex.found and ex.reason.startswith("partly_out_of_view"), ex.reason
    # corner B inside the image but 2 px from its right border (margin 5 px)
    lo, hi = -0.2, 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _corner_u(mid) > CAM.width - 0.5 - 2.0 else (lo, mid)
    T = SE3.Trans(hi, 0, -0.6)
    assert CAM.width - 0.5 - _corner_u(hi) == pytest.approx(2.0, abs=0.01)
    ex = extract(render(TARGET, T, CAM, RenderSettings(), rng), CAM)
    assert not ex.found and ex.reason.startswith("partly_out_of_view"), ex.reason
    # ... and found when it is 15 px inside
    T = SE3.Trans(hi + 13 * 0.6 / CAM.fx, 0, -0.6)
    ex = extract(render(TARGET, T, CAM, RenderSettings(), rng), CAM)
    assert ex.found and errors(ex, T)[0].max() < 0.3


@pytest.mark.parametrize("seed", [0, 3])
def test_cut_target_is_not_replaced_by_a_smaller_dark_square(seed):
    """The target is cut by the image border while a dark square sticker of the clutter is
    fully in view: found=False (partly out of view), not the sticker's features."""
    T = offset_pose(T_DES, [200, 0, -200, 0, 0, 0])
    P = TARGET.corners_camera(T)
    truth = CAM.project(P[:, :2] / P[:, 2:3])
    assert not CAM.in_image(truth).all()
    img = render(TARGET, T, CAM, RenderSettings(clutter=True, clutter_seed=seed), np.random.default_rng(seed))
    ex = extract(img, CAM)
    assert not ex.found and ex.reason.startswith("partly_out_of_view"), ex.reason
    assert ex.diagnostics["n_verified"] >= 1  # the sticker was a valid quadrilateral
    # without the check the sticker would be returned; the optional aspect prior rejects it too
    sticker = extract(img, CAM, params=ExtractParams(partial_dark_frac=None))
    assert sticker.found and abs(sticker.area) < 0.1 * abs(TARGET.features(T).area_values()[0])
    prior = ExtractParams(partial_dark_frac=None, aspect_ratio=TARGET.width / TARGET.height)
    assert not extract(img, CAM, params=prior).found


def test_board_edge_and_background_in_view():
    T = offset_pose(T_DES, [100, 100, -350, 15, -15, 10])
    img = render(TARGET, T, CAM, RenderSettings(), np.random.default_rng(8))
    assert (img < 110).mean() > 0.15  # a large darker background region touches the border
    ex = extract(img, CAM, params=ExtractParams(aspect_ratio=TARGET.width / TARGET.height))
    assert ex.found, ex.reason
    assert errors(ex, T)[0].max() < 0.3
    assert extract(img, CAM).found


def test_blank_and_noise_images_are_not_found():
    rng = np.random.default_rng(6)
    images = [
        np.zeros((CAM.height, CAM.width), np.uint8),
        np.full((CAM.height, CAM.width), 200, np.uint8),
        rng.integers(0, 256, (CAM.height, CAM.width), dtype=np.uint8),
        cv2.GaussianBlur(rng.integers(0, 256, (CAM.height, CAM.width), dtype=np.uint8), (0, 0), 3.0),
    ]
    for img in images:
        ex = extract(img, CAM)
        assert not ex.found and ex.reason.startswith("not_found"), ex.reason
        assert ex.features is None and ex.corners_px is None
        d = to_json_dict(ex)
        assert d == {"found": False, "reason": ex.reason, "corners_px": None, "lines": None, "area": None}


def test_bgr_and_png_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    (T,) = envelope_poses(1, seed=8)
    gray = render(TARGET, T, CAM, RenderSettings(), rng)
    bgr = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    bgr[..., 2] = np.clip(bgr[..., 2].astype(int) + 10, 0, 255)  # a colour cast
    path = tmp_path / "frame.png"
    assert cv2.imwrite(str(path), bgr)
    back = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert back.shape == (CAM.height, CAM.width, 3)
    for img in (bgr, back, cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA)):
        ex = extract(img, CAM)
        assert ex.found, ex.reason
        assert errors(ex, T)[0].max() < 0.3


def test_to_json_dict_exact_keys():
    (T,) = envelope_poses(1, seed=9)
    ex = extract(render(TARGET, T, CAM, RenderSettings(noise_gray=0)), CAM)
    d = to_json_dict(ex)
    assert list(d) == ["found", "reason", "corners_px", "lines", "area"]
    assert d["found"] is True and d["reason"] is None
    assert len(d["corners_px"]) == 4 and all(len(c) == 2 and all(type(v) is float for v in c) for c in d["corners_px"])
    assert len(d["lines"]) == 4 and all(set(x) == {"rho", "theta"} for x in d["lines"])
    assert type(d["area"]) is float
    assert d["area"] == pytest.approx(TARGET.features(T).area_values()[0], rel=1e-3)
    fs = TARGET.features(T)
    for got, (rho, theta) in zip(d["lines"], fs.lines):
        assert got["rho"] == pytest.approx(rho, abs=1e-4) and got["theta"] == pytest.approx(theta, abs=1e-4)
    json.dumps(d)


def test_previous_keeps_the_identity_through_45_degrees():
    """About the optical axis past 45 deg, 'A = top-left' would pick another physical corner;
    matching to the previous frame keeps A on the same corner, and so does the long-side rule
    without it (AB is the long side; tests/test_identity.py covers the full circle)."""
    prev = None
    for rz in np.arange(38.0, 56.0, 3.0):
        T = offset_pose(T_DES, [0, 0, -300, 0, 0, rz])
        img = render(TARGET, T, CAM, RenderSettings(noise_gray=0))
        ex = extract(img, CAM, previous=prev)
        assert ex.found, ex.reason
        assert errors(ex, T)[0].max() < 0.3, rz
        prev = ex.features
    fresh = extract(img, CAM)  # at 53 deg without history: AB is the long side, A nearest the top-left of the two ends
    truth = CAM.project(TARGET.features(T).points)
    assert np.abs(fresh.corners_px - truth).max() < 0.3


def test_previous_far_away_is_lost():
    (T,) = envelope_poses(1, seed=12)
    img = render(TARGET, T, CAM, RenderSettings(noise_gray=0))
    far = FeatureSet.from_corners(np.array([[0.2, 0.1], [0.4, 0.1], [0.4, 0.25], [0.2, 0.25]]))
    ex = extract(img, CAM, previous=far)
    assert not ex.found and ex.reason.startswith("lost")


def test_draw_overlay_and_bad_inputs():
    (T,) = envelope_poses(1, seed=13)
    img = render(TARGET, T, CAM, RenderSettings(noise_gray=0))
    ex = extract(img, CAM)
    out = draw_overlay(img, ex, CAM)
    assert out.shape == (CAM.height, CAM.width, 3) and out.dtype == np.uint8
    c = np.round(ex.corners_px[0]).astype(int)
    assert out[c[1] - 8 : c[1] + 9, c[0] - 8 : c[0] + 9, 2].max() == 255  # a red circle at A
    assert draw_overlay(img, extract(np.zeros_like(img), CAM)).shape == out.shape
    with pytest.raises(ValueError, match="camera"):
        extract(img[:-2], CAM)
    with pytest.raises(ValueError, match="uint8"):
        extract(img.astype(np.float32), CAM)
    with pytest.raises(ValueError):
        ExtractParams(centroid_halfwidth_px=10, profile_halfwidth_px=8)
    with pytest.raises(TypeError, match="canny_hi"):
        ExtractParams(canny_hi=10)


def test_params_reach_their_stage():
    """A parameter given by name or in its stage object changes that stage: no edge of the
    rendered rectangle (grey 40 on 215) has a contrast of 250 grey levels."""
    img = render(TARGET, T_DES, CAM, RenderSettings(), np.random.default_rng(12))
    assert extract(img, CAM).found
    for p in (ExtractParams(min_contrast_gray=250), ExtractParams(refine=RefineParams(min_contrast_gray=250))):
        ex = extract(img, CAM, params=p)
        assert not ex.found and ex.reason.startswith("not_found"), ex.reason
    # a shape prior that the target (1.64) cannot meet
    for p in (ExtractParams(aspect_ratio=1.0), ExtractParams(identity=IdentityParams(aspect_ratio=1.0))):
        ex = extract(img, CAM, params=p)
        assert not ex.found and "aspect ratio 1.64" in ex.reason, ex.reason


def test_camera_from_dict_and_toml(tmp_path):
    assert Camera.from_dict({}) == Camera.Example()
    cam = Camera.from_dict({"fx": 1000, "fy": 1001.5, "distortion": [0.1, 0.0, 0.0, 0.0, 0.01]})
    assert (cam.fx, cam.fy, cam.cx, cam.width) == (1000.0, 1001.5, Camera.Example().cx, 1626)
    assert cam.distortion == (0.1, 0.0, 0.0, 0.0, 0.01)
    for bad, key in [
        ({"fx": -1.0}, "fx"),
        ({"fy": "x"}, "fy"),
        ({"cx": float("nan")}, "cx"),
        ({"width_px": 640.5}, "width_px"),
        ({"height_px": 0}, "height_px"),
        ({"distortion": [0.1, 0.2]}, "distortion"),
        ({"fx_px": 900}, "fx_px"),
    ]:
        with pytest.raises(ValueError, match=key):
            Camera.from_dict(bad)
    p = tmp_path / "cam.toml"
    p.write_text("[camera]\nwidth_px = 640\nheight_px = 480\nfx = 600.0\nfy = 600\ncx = 319.5\ncy = 239.5\ndistortion = [-0.1, 0.05, 0, 0]\npixel_noise_px = 0.3\n[target]\nwidth_mm = 300\n")
    cam = Camera.from_toml(p)
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (640, 480, 600.0, 600.0, 319.5, 239.5)
    assert cam.distortion == (-0.1, 0.05, 0.0, 0.0)
    q = tmp_path / "flat.toml"
    q.write_text('fx = 1500\ndistortion = [0, 0, 0, "a"]\n')
    with pytest.raises(ValueError, match="distortion"):
        Camera.from_toml(q)


def test_cut_regions_are_convex_only_where_a_quadrilateral_is_cut_by_the_border():
    """``CutRegion.convex`` against the drawn geometry: a dark quadrilateral reaching past the
    image border is convex in view (two convex figures intersect in one); a dark background
    beyond a light disc that bulges into it is not (and so is no cut-off target,
    ``IdentityParams.cut_off_convex``)."""
    cam = nominal_camera(320, 240)
    quad = np.full((240, 320), 200, np.uint8)
    cv2.fillPoly(quad, [np.array([[200, 60], [360, 90], [340, 200], [180, 170]], np.int32)], 30)
    disc = np.full((240, 320), 200, np.uint8)
    disc[:, 200:] = 30
    cv2.circle(disc, (100, 120), 110, 200, -1)  # bulging 10 px into it (a deeper bite fails the solidity)
    for img, convex in ((quad, True), (disc, False)):
        img = cv2.GaussianBlur(img, (0, 0), 1.0)
        cut = detect(img, cam, ExtractParams().detect).cut_regions
        assert cut, "the dark region at the border is a cut region"
        assert all(q.convex is convex for q in cut), [(q.area_px, q.convex) for q in cut]
