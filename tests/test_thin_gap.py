"""A side bordered by a thin light gap and then dark clutter (issue 25, the light-margin set):
the refinement against drawn geometry, the light-strip test's reach against a ray march, and
development seeds of the light-margin split (scripts/vision_light_margin.py) that the finder
missed before 2026-12-24.

The drawn images are made here (a supersampled polygon fill, then blur and noise), not by
``eval.composite``: their truth is the polygon drawn."""

import dataclasses

import cv2
import numpy as np
import pytest

from sensiservo.eval.composite import composite, photos_available
from sensiservo.eval.metrics import cyclic_corner_error, evaluate_finder, light_margin_clutter
from sensiservo.vision.extract import ExtractParams, extract
from sensiservo.vision.nominal import nominal_camera
from sensiservo.vision import refine as refine_module
from sensiservo.vision.identity import IdentityParams, check_darkness
from sensiservo.vision.quad import outward_normals
from sensiservo.vision.refine import RefineParams, _gap_points, _inner_reach, _parallel_gap_fit, check_strip, refine
from sensiservo.vision.rejection import Check

CAM = nominal_camera(320, 240)
QUAD = np.array([[80.0, 60.0], [240.0, 70.0], [235.0, 180.0], [75.0, 170.0]])  # clockwise (y down)
_S = 8  # supersampling of the drawn images


def _fill(big: np.ndarray, poly: np.ndarray, level: float) -> None:
    # pixel i of the image is the mean of supersampled pixels S i .. S i + S - 1: centre (S - 1) / 2
    cv2.fillPoly(big, [np.round((poly * _S + (_S - 1) / 2) * 16).astype(np.int32)], float(level), lineType=cv2.LINE_8, shift=4)


def _outward(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    t = (b - a) / np.linalg.norm(b - a)
    return np.array([t[1], -t[0]])  # outward of a clockwise quadrilateral, y down


def _drawn(gap_px: float | None, blur_px: float, contrast: float = 30.0, cover=(0.2, 0.8), seed: int = 0, sides=(1,)) -> np.ndarray:
    """A pale target (``contrast`` grey below a 200 card) and, ``gap_px`` beyond each of its
    ``sides`` (1: BC) along ``cover`` of it, a dark bar (grey 60, 10 px wide); blurred by
    ``blur_px``, noise 1 grey."""
    big = np.full((240 * _S, 320 * _S), 200.0, np.float32)
    _fill(big, QUAD, 200.0 - contrast)
    for j in sides if gap_px is not None else ():
        b, c = QUAD[j], QUAD[(j + 1) % 4]
        n = _outward(b, c)
        p0, p1 = b + cover[0] * (c - b), b + cover[1] * (c - b)
        _fill(big, np.array([p0 + gap_px * n, p1 + gap_px * n, p1 + (gap_px + 10) * n, p0 + (gap_px + 10) * n]), 60.0)
    g = cv2.resize(big, (320, 240), interpolation=cv2.INTER_AREA)
    g = cv2.GaussianBlur(g, (0, 0), blur_px) + np.random.default_rng(seed).normal(0.0, 1.0, g.shape)
    return np.clip(np.round(g), 0, 255).astype(np.float32)


@pytest.mark.parametrize("gap_px", [2.0, 2.5, 3.0])
@pytest.mark.parametrize("blur_px", [0.8, 1.2])
def test_the_far_step_of_a_thin_gap_supports_the_side_and_stays_off_its_line(gap_px, blur_px):
    """Dark clutter 2-3 px beyond 60 % of a pale target's side: the profiles there take the
    gap's far (falling) step. With ``gap_support_px`` they count towards the side's support,
    and the line stays on the target's own edge (the corners within 0.3 px of the drawn ones);
    without it the side fails its support."""
    g = _drawn(gap_px, blur_px)
    full = ExtractParams().preset("full")
    r = refine(g, CAM, QUAD, full, ransac=False)
    assert r.ok, r.why
    assert np.abs(CAM.project(r.corners_xy) - QUAD).max() < 0.3
    bare = refine(g, CAM, QUAD, dataclasses.replace(full, gap_support_px=None, parallel_gap_fit=False), ransac=False)
    assert not bare.ok and bare.support[1] < full.min_support


@pytest.mark.parametrize(("gap_px", "blur_px"), [(2.0, 0.8), (2.0, 1.2), (2.5, 0.8), (2.5, 1.2), (3.0, 1.2)])
def test_a_side_mostly_cluttered_is_fitted_as_two_parallel_lines(gap_px, blur_px):
    """Clutter along 65 % of side BC (from 30 % of it to 95 %), so that under a quarter of its
    profiles show the target's own rise, and the refinement starts from the gap's far step (as
    a coarse pass does): with ``parallel_gap_fit`` the side's line moves onto the target's edge
    (corners within 0.3 px of the drawn ones); without it, it stays on the far step, 2-3 px out,
    and the quadrilateral is accepted there."""
    g = _drawn(gap_px, blur_px, cover=(0.3, 0.95))
    start = QUAD.copy()
    n = _outward(QUAD[1], QUAD[2])
    start[1:3] += (gap_px + 0.5) * n
    full = ExtractParams().preset("full")
    r = refine(g, CAM, start, full, ransac=False)
    assert r.ok, r.why
    assert np.abs(CAM.project(r.corners_xy) - QUAD).max() < 0.3
    far = refine(g, CAM, start, dataclasses.replace(full, parallel_gap_fit=False), ransac=False)
    assert far.ok and np.abs(CAM.project(far.corners_xy) - QUAD).max() > gap_px - 0.2


def test_parallel_gap_fit_recovers_two_parallel_lines():
    """Points on two parallel lines 2.7 px apart (normalized plane, f = 400 px), 12 rising on
    the inner one, 40 falling on the outer, noise 0.1 px and two outliers: the inner line is
    recovered (normal within 1e-3 rad, offset within 0.1 px); a falling group at 20 deg to it,
    or 7 px out, is no thin gap (None)."""
    f = 400.0
    rng = np.random.default_rng(3)
    th = np.radians(20.0)
    n_true = np.array([np.cos(th), np.sin(th)])
    t_dir = np.array([-n_true[1], n_true[0]])
    c_true = 0.1

    def line(m, offset_px, along, direction=t_dir, normal=n_true):
        s = rng.uniform(*along, m)
        return (c_true + offset_px / f) * normal + s[:, None] * direction + rng.normal(0, 0.1 / f, (m, 1)) * normal

    rising = line(12, 0.0, (-0.2, -0.1))
    falling = line(40, 2.7, (-0.1, 0.2))
    falling[:2] += 5.0 / f * n_true  # outliers
    pts = np.concatenate([rising, falling])
    rise = np.r_[np.ones(12, bool), np.zeros(40, bool)]
    start = (n_true, c_true + 2.0 / f, np.ones(52, bool), np.zeros(52))  # a start on the far line, roughly
    p = RefineParams()
    n1, c1, inl, res = _parallel_gap_fit(pts, rise, start, f, p)
    assert abs(np.arctan2(n1[1], n1[0]) - th) < 1e-3
    assert abs(c1 - c_true) * f < 0.1
    assert inl[:12].all() and not inl[14:].any()
    tilted = np.array([np.cos(th + 0.35), np.sin(th + 0.35)])
    skew = np.concatenate([rising, line(40, 2.7, (-0.1, 0.2), direction=np.array([-tilted[1], tilted[0]]))])
    assert _parallel_gap_fit(skew, rise, start, f, p) is None
    wide = np.concatenate([rising, line(40, 7.0, (-0.1, 0.2))])
    assert _parallel_gap_fit(wide, rise, (n_true, c_true + 6.0 / f, None, None), f, p) is None


def test_no_gap_support_without_a_gap():
    """The same target with nothing beyond its sides: no falling step anywhere, so no profile
    counts as a gap's (the supports are those of the plain model)."""
    g = _drawn(None, 1.0)
    full = ExtractParams().preset("full")
    r = refine(g, CAM, QUAD, full, ransac=False)
    bare = refine(g, CAM, QUAD, dataclasses.replace(full, gap_support_px=None, parallel_gap_fit=False), ransac=False)
    assert r.ok and bare.ok
    np.testing.assert_array_equal(r.support, bare.support)


def test_gap_points_are_one_parallel_gap_of_falling_steps():
    p = RefineParams()
    sgn = np.array([1, 1, -1, -1, -1, -1, 1, -1], np.float32)
    inl = np.array([True, True, False, False, False, False, True, True])
    res = np.array([0.1, -0.2, 2.6, 2.9, 2.4, 4.9, 3.0, 0.2])
    # the rising point at 3 px (index 6) is no far step; the falling inlier (7) is the line's;
    # 4.9 px (5) is within (1.5, 5) but 2.3 px from the gap's median offset 2.75
    np.testing.assert_array_equal(_gap_points(sgn, inl, res, p), [False, False, True, True, True, False, False, False])
    assert not _gap_points(sgn, inl, res, dataclasses.replace(p, gap_support_px=None, parallel_gap_fit=False)).any()
    assert not _gap_points(sgn, inl, res, dataclasses.replace(p, edge_model="rising")).any()


def test_inner_reach_against_a_ray_march():
    """``_inner_reach``: the distance from points of a side along its inward normal to the
    quadrilateral's boundary, against stepping along the ray with cv2.pointPolygonTest."""
    wedge = np.array([[20.0, 20.0], [300.0, 60.0], [300.0, 90.0], [20.0, 200.0]])  # a steep wedge, clockwise
    poly = wedge.astype(np.float32).reshape(-1, 1, 2)
    for j in range(4):
        a, b = wedge[j], wedge[(j + 1) % 4]
        nin = -_outward(a, b)
        pts = a + np.linspace(0.1, 0.9, 9)[:, None] * (b - a)
        got = _inner_reach(wedge, -outward_normals(wedge), j, pts)
        for p, d in zip(pts, got):
            steps = np.arange(0.01, 400.0, 0.01)
            inside = [cv2.pointPolygonTest(poly, (float(x), float(y)), False) >= 0 for x, y in p + steps[:, None] * nin]
            march = steps[np.argmin(inside)] if not all(inside) else np.inf
            assert d == pytest.approx(march, abs=0.02)


@pytest.mark.parametrize("gap_px", [3.0, 5.0, 8.0])
def test_the_strip_test_looks_only_inside_the_quadrilateral(gap_px):
    """A wedge-shaped pale target whose far side CD converges on its long sides, a dark bar
    ``gap_px`` beyond CD: the light-strip test (``check_strip``) looks 45 % of the extent
    inside each side, but only as far as the quadrilateral reaches at each profile, so the bar
    beyond the far side (dark, then the light card, then the target) is no strip's inner
    edge. (Without the reach, the profiles near C and D cross CD and 21-25 % of a side shows
    the bar's edge, 100-160 px "inside": rejected.)"""
    wedge = np.array([[40.0, 40.0], [280.0, 40.0], [280.0, 70.0], [40.0, 200.0]])
    big = np.full((240 * _S, 320 * _S), 200.0, np.float32)
    _fill(big, wedge, 170.0)
    c, d = wedge[2], wedge[3]
    n = _outward(c, d)
    _fill(big, np.array([c + gap_px * n, d + gap_px * n, d + (gap_px + 10) * n, c + (gap_px + 10) * n]), 60.0)
    g = cv2.GaussianBlur(cv2.resize(big, (320, 240), interpolation=cv2.INTER_AREA), (0, 0), 1.0)
    assert check_strip(g, wedge, ExtractParams().preset("full"), 170.0, 200.0) is None


@pytest.mark.parametrize("gap_px", [2.5, 3.0])
def test_the_local_outside_level_is_the_card_not_the_clutter(gap_px):
    """Dark clutter (grey 60) 2.5-3 px beyond 70 % of three sides of a pale target (170 on a 200
    card): the mean 4-8 px outside is the clutter's, so by it the target is "not dark inside";
    the level just beyond the rising steps (``RefineParams.local_outside_level``, the second
    look's) is near the card's, within 10 grey of the drawn 200, and the target passes the darkness check."""
    g = _drawn(gap_px, 0.8, cover=(0.15, 0.85), sides=(0, 1, 2))
    # (the pale floor off: its weaker steps in the gap take the level 11 grey lower, 189 at 2.5 px)
    second = ExtractParams(thin_gap_pale_contrast_gray=None).preset_params("thin_gap").preset("full")
    assert second.local_outside_level
    r = refine(g, CAM, QUAD, second, ransac=False)
    assert r.ok, r.why
    assert abs(r.outside_gray - 200.0) < 10.0 and abs(r.inside_gray - 170.0) < 2.0  # (the blurred gap short of the card)
    assert check_darkness(r.inside_gray, r.outside_gray, IdentityParams()) is None
    mean = refine(g, CAM, QUAD, dataclasses.replace(second, local_outside_level=False), ransac=False)
    assert mean.outside_gray < 100.0
    assert check_darkness(mean.inside_gray, mean.outside_gray, IdentityParams()).kind is Check.DARKNESS


@pytest.mark.parametrize("strip_px", [6.5, 7.5])
def test_a_light_strip_6_to_8_px_wide_is_seen(strip_px, monkeypatch):
    """The target (170) on a card (200) whose margin beyond side CD is ``strip_px`` wide, then a
    darker ground (120): the quadrilateral that takes the margin in (its side CD on the card's
    edge) is the far side of a light strip (``check_strip``), the target itself is not. With
    the strip test's profiles starting 4 px inside the side, as until 2026-12-24, such a
    strip was unseen."""
    c, d = QUAD[2], QUAD[3]
    n = _outward(c, d)
    big = np.full((240 * _S, 320 * _S), 200.0, np.float32)
    beyond = np.array([c + strip_px * n, d + strip_px * n, d + 60 * n, c + 60 * n])
    _fill(big, beyond + (d - c) * np.array([[-0.5], [0.5], [0.5], [-0.5]]), 120.0)  # the ground, wider than the side
    _fill(big, QUAD, 170.0)
    g = cv2.GaussianBlur(cv2.resize(big, (320, 240), interpolation=cv2.INTER_AREA), (0, 0), 1.0)
    wide = QUAD.copy()
    wide[2], wide[3] = c + strip_px * n, d + strip_px * n
    full = ExtractParams().preset("full")
    why = check_strip(g, wide, full, 170.0, 200.0)
    assert why is not None and why.kind is Check.STRIP
    assert check_strip(g, QUAD, full, 170.0, 200.0) is None
    monkeypatch.setattr(refine_module, "_STRIP_START_PX", 4.0)
    assert check_strip(g, wide, full, 170.0, 200.0) is None


needs_photos = pytest.mark.skipif(not photos_available(), reason="ViSP's photographs are missing: apt-get install visp-images-data (or set SENSISERVO_VISP_IMAGES)")


@needs_photos
@pytest.mark.parametrize("seed", [899, 2885, 3309])
def test_light_margin_development_seeds_found_with_the_gap_support(seed):
    """Development seeds of the light-margin split whose target the finder missed before
    2026-12-24 (a cluttered side short of support): now within 2 px of the composite's true
    projection; without the gap support and the parallel fit not found (nor the second look's
    pale floor, which finds them too since the second session of 2026-12-24)."""
    img = composite(seed, "clutter")
    assert light_margin_clutter(img)
    ex = extract(img.gray, CAM)
    assert ex.found and cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0, ex.reason
    assert not extract(img.gray, CAM, params=ExtractParams(gap_support_px=None, parallel_gap_fit=False, thin_gap_pale_contrast_gray=None)).found


@needs_photos
@pytest.mark.parametrize("seed", [629, 3038, 3659, 3978])
def test_light_margin_development_seeds_within_2_px_with_the_parallel_fit(seed):
    """Development seeds whose cluttered side the finder put on the gap's far step (2.5-3.9 px
    off): with the two parallel lines within 2 px (0.2-0.4 px), without them (and without the
    second look's pale floor, which brings 629 within 1.3 px too) beyond 2 px."""
    img = composite(seed, "clutter")
    ex = extract(img.gray, CAM)
    assert ex.found and cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0, ex.reason
    old = extract(img.gray, CAM, params=ExtractParams(parallel_gap_fit=False, thin_gap_pale_contrast_gray=None))
    assert old.found and cyclic_corner_error(old.corners_px, img.corners_px).max() > 2.0


@needs_photos
@pytest.mark.parametrize("seed", [612, 2183, 3176])
def test_the_second_look_takes_the_outside_level_beyond_the_edges(seed):
    """Development seeds whose pale or cluttered target was "not dark inside" by the mean
    4-8 px outside (clutter past the gap on several sides; the best-ranked candidates then
    failed the light-strip test, "inconsistent"): the second look with the local outside level
    (``PassParams.thin_gap_local_outside``) finds the target within 2 px; without it not."""
    img = composite(seed, "clutter")
    assert light_margin_clutter(img)
    ex = extract(img.gray, CAM)
    assert ex.found and ex.diagnostics.get("thin_gap_retry"), ex.reason
    assert cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0
    assert not extract(img.gray, CAM, params=ExtractParams(thin_gap_local_outside=False)).found


@needs_photos
@pytest.mark.parametrize("seed", [2227, 3302])
def test_a_narrow_light_strip_is_not_taken_into_the_target(seed, monkeypatch):
    """Development seeds where the quadrilateral took in the card's margin beyond one side
    (7.8-9.8 px off) while the light-strip test's profiles started 4 px inside its sides: now
    the target within 2 px."""
    img = composite(seed, "clutter")
    ex = extract(img.gray, CAM)
    assert ex.found and cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0, ex.reason
    monkeypatch.setattr(refine_module, "_STRIP_START_PX", 4.0)
    old = extract(img.gray, CAM)
    assert old.found and cyclic_corner_error(old.corners_px, img.corners_px).max() > 3.0


@pytest.mark.parametrize("bad", [dict(gap_support_px=(5.0, 1.5)), dict(gap_support_px=(0.0, 3.0)), dict(gap_spread_px=0.0), dict(gap_support_px=None)])
def test_bad_gap_parameters_are_refused(bad):
    """A gap range that is empty or starts at 0, no spread, or the parallel fit without a gap
    range to judge it by: a ValueError naming the field, not a silent no-op."""
    with pytest.raises(ValueError, match="gap_s"):
        RefineParams(**bad)


@pytest.mark.slow
@needs_photos
def test_light_margin_floor_on_development_seeds_2000_2999():
    """The light-margin images of development seeds 2000-2999 (161: every side bordered by the
    light card, dark clutter 2-3 px beyond 1-3 of them), against the composites' true
    corners: at least 96 % within 2 px and at most 2 beyond 3 px (measured 2026-12-24: 157
    within 2 px, 1 wrong; the finder of 2026-12-21, 151 and 1). A floor, not the issue's
    validation figure (docs/vision.md, "The thin gap's far step and two parallel lines")."""
    seeds = [s for s in range(2000, 3000) if _light_margin(s)]
    assert len(seeds) == 161
    st = evaluate_finder("clutter", seeds)
    within = sum(float(e.max()) <= 2.0 for e in st.errors)
    assert within >= 0.96 * len(seeds) and st.wrong <= 2, (within, st.wrong)


def _light_margin(seed: int) -> bool:
    try:
        return light_margin_clutter(composite(seed, "clutter"))
    except ValueError:  # a card reaching behind the camera: no composite
        return False


@pytest.mark.parametrize(("contrast", "blur_px"), [(18.0, 1.2), (20.0, 1.5), (22.0, 1.5)])
def test_the_second_look_finds_a_pale_target_with_the_lower_contrast_floor(contrast, blur_px):
    """Drawn geometry: a target 18-22 grey below its card, blurred 1.2-1.5 px, noise 1 grey.
    Its profiles' local contrast is below the first look's 20 grey: the second look with
    ``PassParams.thin_gap_pale_contrast_gray`` (14) finds it within 0.3 px of the polygon drawn;
    without it, it is not found. 16 grey is below what the detection sees (not found either
    way)."""
    g = _drawn(None, blur_px, contrast=contrast).astype(np.uint8)
    ex = extract(g, CAM)
    assert ex.found and cyclic_corner_error(ex.corners_px, QUAD).max() < 0.3, ex.reason
    assert not extract(g, CAM, params=ExtractParams(thin_gap_pale_contrast_gray=None)).found
    assert not extract(_drawn(None, blur_px, contrast=16.0).astype(np.uint8), CAM).found


@needs_photos
@pytest.mark.parametrize("seed", [737, 5967, 6241, 9946])
def test_light_margin_development_seeds_of_pale_targets_found_in_the_second_look(seed):
    """Light-margin development seeds (of 0-13999, the second session of 2026-12-24) whose pale
    target (25-30 grey before the photometrics) had a side short of support at the 20 grey
    floor: the second look with the 14 grey floor finds it within 2 px; without it, not."""
    img = composite(seed, "clutter")
    assert light_margin_clutter(img)
    ex = extract(img.gray, CAM)
    assert ex.found and cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0, ex.reason
    assert not extract(img.gray, CAM, params=ExtractParams(thin_gap_pale_contrast_gray=None)).found


def test_the_pale_floor_holds_for_pale_targets_only():
    """``RefineParams.pale_min_contrast_gray`` applies to a candidate whose contrast from its
    starting corners (``refine.rough_contrast``) is below ``pale_contrast_gray``: drawn, a target
    20 grey below its card (blur 1.5 px) is refined with the pale floor (14) and fails at the
    first look's 20; counted as not pale (``pale_contrast_gray`` 10 < 20) it fails again."""
    g = _drawn(None, 1.5, contrast=20.0)
    assert abs(refine_module.rough_contrast(g, QUAD) - 20.0) < 2.0
    assert not refine(g, CAM, QUAD, RefineParams()).ok
    assert refine(g, CAM, QUAD, RefineParams(pale_min_contrast_gray=14.0)).ok
    assert not refine(g, CAM, QUAD, RefineParams(pale_min_contrast_gray=14.0, pale_contrast_gray=10.0)).ok


@pytest.mark.parametrize("bad", [dict(thin_gap_pale_contrast_gray=0.0), dict(thin_gap_pale_contrast_gray=-5.0), dict(pale_min_contrast_gray=25.0), dict(pale_min_contrast_gray=0.0), dict(pale_contrast_gray=0.0)])
def test_a_bad_pale_contrast_floor_raises(bad):
    with pytest.raises(ValueError, match="pale"):
        ExtractParams(**bad)
