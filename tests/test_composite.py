"""The synthetic photographs of ``eval.composite`` against independent geometry (the exact pixel
coverage of the true quadrilateral, computed here by polygon clipping), and the rectangle
finder and the marker detector on a few hundred of them (``eval.metrics``, the
evaluation of scripts/vision_synthetic.py). Skipped without Debian's visp-images-data (the
photographs); .ci/run installs it."""

import cv2
import numpy as np
import pytest

from sensiservo.eval import composite as C
from sensiservo.eval.composite import (
    BORDER_MARGIN_PX,
    ISOLATED_CLEAR_PX,
    MAX_SIDE_FRAC,
    MIN_SIDE_PX,
    PhotosMissing,
    composite,
    photos_available,
)
from sensiservo.eval.metrics import (
    LIGHT_MARGIN_PX,
    cyclic_corner_error,
    light_margin_clutter,
    evaluate_finder,
    evaluate_markers,
    false_markers,
)
from sensiservo.vision.detect import DetectParams, detect
from sensiservo.vision.extract import ExtractParams, extract
from sensiservo.vision.markers import MarkerError
from sensiservo.vision.nominal import nominal_camera
from sensiservo.vision.rejection import Check

needs_photos = pytest.mark.skipif(not photos_available(), reason="ViSP's photographs are missing: apt-get install visp-images-data (or set SENSISERVO_VISP_IMAGES)")

# a clean, high-contrast target: integer grey levels, no marks, no photometric effects
CLEAN = {"marks": (), "card_level": 220.0, "target_level": 30.0}


# -- independent geometry: exact coverage of a pixel square by a half-plane --------------------


def _square_area_inside(u: float, v: float, n: np.ndarray, c: float) -> float:
    """Area of the pixel square centred at (u, v) where n . x <= c (Sutherland-Hodgman, one edge)."""
    sq = [(u - 0.5, v - 0.5), (u + 0.5, v - 0.5), (u + 0.5, v + 0.5), (u - 0.5, v + 0.5)]
    out = []
    for i in range(4):
        p, q = np.array(sq[i]), np.array(sq[(i + 1) % 4])
        dp, dq = n @ p - c, n @ q - c
        if dp <= 0:
            out.append(p)
        if dp * dq < 0:
            out.append(p + (q - p) * dp / (dp - dq))
    if len(out) < 3:
        return 0.0
    x, y = np.array(out).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _side_offsets(img, corners: np.ndarray, dark: float, light: float) -> np.ndarray:
    """For each side: the mean excess darkness of the pixels within 2 px of it (6 px clear of
    its corners) over their exact coverage by the true quadrilateral = how far (px) the
    rendered edge lies outside the true one."""
    gray = img.astype(float)
    darkness = (light - gray) / (light - dark)
    H, W = gray.shape
    out = []
    cen = corners.mean(axis=0)
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        L = np.linalg.norm(b - a)
        e = (b - a) / L
        n = np.array([-e[1], e[0]])
        if n @ (cen - a) > 0:
            n = -n  # outward
        c = float(n @ a)
        lo, hi = 6.0, L - 6.0
        v, u = np.mgrid[0:H, 0:W]
        p = np.c_[u.ravel(), v.ravel()].astype(float)
        sel = (np.abs(p @ n - c) <= 2.0) & ((p - a) @ e >= lo) & ((p - a) @ e <= hi)
        total = sum(darkness[int(y), int(x)] - _square_area_inside(x, y, n, c) for x, y in p[sel])
        out.append(total / (hi - lo))
    return np.array(out)


@needs_photos
@pytest.mark.parametrize("supersample", [2, 4, 8])
def test_the_truth_corners_are_the_rendered_edges(supersample):
    """Every side of the rendered target lies where the exact coverage of the true corners'
    quadrilateral puts it, to < 0.01 px (perspective up to 60 deg, any rotation, 40 px up)."""
    worst = 0.0
    for seed in range(6):
        for target in ("rectangle", "marker"):
            img = composite(seed, "isolated", target=target, supersample=supersample, clean=True, overrides=CLEAN)
            off = _side_offsets(img.gray, img.corners_px, 30.0, 220.0)
            worst = max(worst, float(np.abs(off).max()))
    assert worst < 0.01, worst  # measured 0.0006-0.002 px; truth moved by 0.05 px: >= 0.036 px


@needs_photos
def test_the_dark_area_is_the_area_of_the_true_quadrilateral():
    for seed in range(10):
        img = composite(seed, "hard", clean=True, overrides=CLEAN)
        q = img.corners_px
        area = 0.5 * abs(np.dot(q[:, 0], np.roll(q[:, 1], -1)) - np.dot(q[:, 1], np.roll(q[:, 0], -1)))
        v, u = np.mgrid[0 : img.gray.shape[0], 0 : img.gray.shape[1]]
        inside = _signed_distance(q, np.c_[u.ravel(), v.ravel()]).reshape(u.shape) <= 3.0  # the card is >= 6 px wide
        dark = (220.0 - img.gray[inside].astype(float)) / 190.0
        assert abs(dark.sum() / area - 1) < 1e-3, (seed, dark.sum(), area)


def _signed_distance(q: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance outside the convex quadrilateral ``q`` (negative inside: minus the distance to the nearest side)."""
    cen = q.mean(axis=0)
    d = []
    for i in range(4):
        a, b = q[i], q[(i + 1) % 4]
        n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        if n @ (cen - a) > 0:
            n = -n
        d.append((pts - a) @ n)
    return np.max(d, axis=0)


@needs_photos
def test_isolated_surroundings_are_clear_and_clutter_touches_but_never_covers_the_target():
    for seed in range(8):
        iso = composite(seed, "isolated", clean=True, overrides=CLEAN)
        v, u = np.mgrid[0:240, 0:320]
        d = _signed_distance(iso.corners_px, np.c_[u.ravel(), v.ravel()]).reshape(u.shape)
        ring = (d >= 1.5) & (d <= ISOLATED_CLEAR_PX - 1.0)
        assert np.all(np.abs(iso.gray[ring].astype(int) - 220) <= 1), seed  # only the card round it
        assert np.all(iso.gray[d <= -1.5] == 30), seed  # the target itself, uniform

        clu = composite(seed, "clutter", clean=True, overrides=CLEAN)
        q = clu.corners_px
        d = _signed_distance(q, np.c_[u.ravel(), v.ravel()]).reshape(u.shape)
        assert np.all(clu.gray[d <= -1.5] == 30), seed  # nothing drawn over the target
        assert clu.params["clutter"], seed
        for item in clu.params["clutter"]:  # dark just outside its side, along the middle of its stretch
            i = item["side"]
            a, b = q[i], q[(i + 1) % 4]
            n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
            if n @ (q.mean(axis=0) - a) > 0:
                n = -n
            t = np.clip((item["from"] + item["to"]) / 2, 0.1, 0.9)
            if item["angle_deg"] == 0 and min(item["to"], 1) - max(item["from"], 0) > 0.2:
                p = a + t * (b - a) + (item["gap_px"] + 1.5) * n
                assert clu.gray[int(round(p[1])), int(round(p[0]))] <= item["level"] + 3, (seed, item)
            assert item["gap_px"] <= 3.0 and item["level"] <= 30.0


def test_the_light_margin_set_has_a_light_band_round_every_side():
    """``light_margin_clutter`` (scripts/vision_light_margin.py's set) against the image: where
    it holds, every pixel about 1 px outside the target is the card's (the band is light all
    round); where a clutter region lies within half a pixel of a side, that ring has dark pixels."""
    v, u = np.mgrid[0:240, 0:320]
    kept = touching = 0
    for seed in range(60):
        # face-on (a steep view magnifies the far side's texels: its edge ramp reaches ~1 px out)
        try:
            img = composite(seed, "clutter", clean=True, overrides={**CLEAN, "tilt_deg": 0.0})
        except ValueError:  # face-on, this seed's target leaves the view
            continue
        d = _signed_distance(img.corners_px, np.c_[u.ravel(), v.ravel()]).reshape(u.shape)
        ring = (d >= 0.75) & (d <= LIGHT_MARGIN_PX - 0.75)  # pixels wholly between the side and 2 px out
        # (the largest side distance is the distance to the quadrilateral except beyond a
        # corner, where the corner is nearer: the exact distance there)
        poly = img.corners_px.astype(np.float32).reshape(-1, 1, 2)
        iy, ix = np.nonzero(ring)
        exact = np.array([-cv2.pointPolygonTest(poly, (float(x), float(y)), True) for x, y in zip(ix, iy)])
        ring[iy[exact > LIGHT_MARGIN_PX - 0.75], ix[exact > LIGHT_MARGIN_PX - 0.75]] = False
        if light_margin_clutter(img):
            kept += 1
            # the card (220; a level or two less within a pixel of the target's edge ramp), never
            # the clutter (<= 30)
            assert img.gray[ring].min() >= 215, (seed, img.gray[ring].min())
        elif min(c["gap_px"] for c in img.params["clutter"]) < 0.25:
            touching += 1
            assert np.any(img.gray[ring] <= 100), seed
    assert kept >= 5 and touching >= 3, (kept, touching)


@needs_photos
@pytest.mark.parametrize("condition", ["isolated", "clutter", "hard"])
def test_the_target_is_in_view_and_of_the_promised_size(condition):
    for seed in range(20):
        img = composite(seed, condition)
        q = img.corners_px
        assert q.min() >= -0.5 + BORDER_MARGIN_PX and q[:, 0].max() <= 319.5 - BORDER_MARGIN_PX and q[:, 1].max() <= 239.5 - BORDER_MARGIN_PX
        sides = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
        assert sides.min() >= MIN_SIDE_PX and sides.max() <= MAX_SIDE_FRAC * 320
        assert img.params["tilt_deg"] <= 60.0
        if condition == "hard":
            assert sides.min() <= 60.0 and img.params["blur_px"] >= 1.0 and img.params["low_contrast"]
        # clockwise in the image (y down), AB the long side of the rectangle
        d1, d2 = q[1] - q[0], q[2] - q[1]
        assert d1[0] * d2[1] - d1[1] * d2[0] > 0
        h = np.c_[C.target_corners_m("rectangle"), np.ones(4)] @ img.homography.T
        assert np.allclose(h[:, :2] / h[:, 2:], q)


@needs_photos
def test_deterministic_per_seed_and_different_across_seeds_and_conditions():
    a, b = composite(7, "clutter"), composite(7, "clutter")
    assert np.array_equal(a.gray, b.gray) and np.array_equal(a.corners_px, b.corners_px)
    assert not np.array_equal(a.gray, composite(8, "clutter").gray)
    assert not np.allclose(composite(7, "isolated").corners_px, a.corners_px)
    m = composite(7, "isolated", target="marker")
    assert m.params["family"] == "tag36h11" and 0 <= m.params["marker_id"] < 50
    assert a.gray.dtype == np.uint8 and a.gray.shape == (240, 320) and not a.gray.flags.writeable


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="condition"):
        composite(0, "foggy")
    with pytest.raises(ValueError, match="target"):
        composite(0, target="circle")
    with pytest.raises(ValueError, match="quiet zone"):
        composite(0, "clutter", target="marker")
    with pytest.raises(ValueError, match="size"):
        composite(0, size=(60, 40))
    with pytest.raises(ValueError, match="seed"):
        composite(-1)
    with pytest.raises(ValueError, match="supersample"):
        composite(0, supersample=2.5)
    with pytest.raises(MarkerError, match="unknown marker family"):
        composite(0, target="marker", family="tag99h9")


@needs_photos
def test_bad_overrides_raise():
    with pytest.raises(ValueError, match="unknown override"):
        composite(0, overrides={"fog": 1.0})
    with pytest.raises(ValueError, match="out of view|behind the camera"):
        composite(0, overrides={"tilt_deg": 89.0})


def test_missing_photographs_name_the_package(monkeypatch, tmp_path):
    monkeypatch.setenv("SENSISERVO_VISP_IMAGES", str(tmp_path))  # eval.data looks there first
    C._photo.cache_clear()
    try:
        assert not photos_available()
        with pytest.raises(PhotosMissing, match="apt-get install visp-images-data"):
            composite(0)
    finally:
        C._photo.cache_clear()


def test_cyclic_corner_error_takes_the_best_labelling():
    t = np.array([[0.0, 0], [10, 0], [10, 5], [0, 5]])
    assert np.allclose(cyclic_corner_error(np.roll(t, 1, axis=0) + [0.3, 0], t), 0.3)


# -- the finder and the marker detector --------------------------------------------------------
# Floors: what the current finder meets, with a small margin (measured with these seeds, see
# docs/vision.md#synthetic-photographs-simcompositepy). The targets (13) are:
#   isolated: >= 95 % found, median corner error <= 0.5 px;
#   clutter touching the sides: >= 90 % found within 3 px;
#   markers: median <= 0.3 px, max <= 0.6 px, no false markers.
# Raise these floors to those targets as the finder improves.


@pytest.fixture(scope="module")
def finder_isolated():
    return evaluate_finder("isolated", range(80))


@pytest.fixture(scope="module")
def finder_clutter():
    return evaluate_finder("clutter", range(60))


@pytest.mark.slow
@needs_photos
def test_finder_on_isolated_targets(finder_isolated):
    st = finder_isolated
    med, _, mx = st.error_percentiles()
    assert st.rate >= FLOOR["isolated_rate"], (st.outcomes, st.rate_by_side())  # issue target: >= 0.95
    assert st.wrong <= FLOOR["isolated_wrong"], st.seeds["wrong"]
    assert med <= 0.5, med  # the target
    assert mx <= FLOOR["isolated_max_px"], mx
    big = [(n, f) for b, n, f in st.rate_by_side((80,))][0]
    assert big[1] >= FLOOR["isolated_rate_80px"] * big[0], st.rate_by_side()


@pytest.mark.slow
@needs_photos
def test_finder_with_dark_clutter_touching_the_sides(finder_clutter):
    st = finder_clutter
    assert st.rate >= FLOOR["clutter_rate"], (st.outcomes, st.rate_by_side())  # issue target: >= 0.90 within 3 px
    assert st.wrong <= FLOOR["clutter_wrong"], st.seeds["wrong"]


@pytest.mark.slow
@needs_photos
def test_finder_on_hard_images():
    st = evaluate_finder("hard", range(30))
    assert st.rate >= FLOOR["hard_rate"], st.outcomes
    assert st.wrong <= FLOOR["hard_wrong"], st.seeds["wrong"]


@pytest.mark.slow
@needs_photos
@pytest.mark.parametrize("condition, n", [("isolated", 60), ("hard", 30)])
def test_markers(condition, n):
    st = evaluate_markers(condition, range(n))
    med, _, mx = st.error_percentiles()
    assert st.wrong == 0, st.seeds["wrong"]  # the target: no false markers
    assert st.rate >= FLOOR[f"markers_{condition}_rate"], (st.outcomes, st.rate_by_side())
    assert med <= FLOOR[f"markers_{condition}_median_px"], med  # issue target: <= 0.3 px
    assert mx <= FLOOR[f"markers_{condition}_max_px"], mx  # issue target: <= 0.6 px


@needs_photos
def test_no_markers_on_images_without_one():
    for cond in ("isolated", "clutter", "hard"):  # hard: the detector's lowered threshold offset sees the most there
        st = false_markers(cond, range(30))
        assert st.wrong == 0, st.seeds["wrong"]


FLOOR = {  # measured on these seeds (finder of 2026-12-17, evening: isolated 76/80 found, 0 wrong, median 0.098, max 0.69 px, >= 80 px 15/18; clutter 51/60, 1 wrong; hard 22/30, 0 wrong; that morning: 71/80 with 1 wrong, 44/60 with 3 wrong, 14/30 with 1 wrong; markers before the pattern fit of 2026-12-17: isolated 56/60, median 0.089, max 0.619 px; hard 10/30, median 0.225, max 0.597 px; with it: isolated 59/60, median 0.019, max 0.232 px; hard 26/30, median 0.118, max 0.563 px)
    "isolated_rate": 0.92,  # issue target 0.95
    "isolated_wrong": 1,
    "isolated_max_px": 0.8,
    "isolated_rate_80px": 0.75,
    "clutter_rate": 0.8,  # issue target 0.90
    "clutter_wrong": 2,
    "hard_rate": 0.65,  # no target in the issue (all sides < 56 px, low contrast, blur, JPEG)
    "hard_wrong": 1,
    "markers_isolated_rate": 0.95,
    "markers_isolated_median_px": 0.05,  # issue target 0.3
    "markers_isolated_max_px": 0.4,  # issue target 0.6
    "markers_hard_rate": 0.75,
    "markers_hard_median_px": 0.2,  # issue target 0.3
    "markers_hard_max_px": 0.6,  # = the issue's target (the edge lines' 0.597 on these seeds met it too)
}


@needs_photos
@pytest.mark.parametrize("seed", [304, 328])
def test_thin_gap_contrast_finds_a_pale_target_with_clutter_2_to_3_px_beyond(seed):
    """Light-margin development seeds (scripts/vision_light_margin.py: dark clutter 2-3 px
    beyond 1-3 sides) whose target the finder missed (its side's blurred gap short of the local
    contrast, or the light-strip test taking the gap for a strip): the second look with
    ``RefineParams.thin_gap_contrast`` finds it, the corners within 2 px of the composite's
    true projection; without the second look it is not found. (Seeds 573 and 672, here until
    2026-12-24, are now found by the first look: the gap's far step counts towards the side's
    support, tests/test_thin_gap.py.)"""
    img = composite(seed, "clutter")
    assert light_margin_clutter(img) and max(c["gap_px"] for c in img.params["clutter"]) <= 3.0
    cam = nominal_camera(320, 240)
    ex = extract(img.gray, cam)
    assert ex.found and ex.diagnostics.get("thin_gap_retry"), ex.reason
    assert cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0
    assert not extract(img.gray, cam, params=ExtractParams(thin_gap_retry=False)).found


@needs_photos
@pytest.mark.parametrize("seed", [718])
def test_a_target_in_view_that_fails_a_check_is_not_reported_out_of_view(seed):
    """A light-margin development seed whose target, wholly in view (every corner
    ``BORDER_MARGIN_PX`` inside, by construction, checked here against the image size), fails
    its bow check while other dark regions, smaller than it, touch the border: the finder says
    ``not_found`` with the target's failed check, not ``partly_out_of_view``. (The first look's
    outcome: since 2026-12-24 the second look, with the outside level just beyond the edges,
    returns a quadrilateral 3.6 px off, a wrong one, docs/vision.md.)"""
    img = composite(seed, "clutter")
    c = img.corners_px
    assert np.all(c >= BORDER_MARGIN_PX) and np.all(c <= np.array([320, 240]) - 1 - BORDER_MARGIN_PX)
    ex = extract(img.gray, nominal_camera(320, 240), params=ExtractParams(thin_gap_retry=False))
    assert not ex.found and ex.reason.startswith("not_found"), ex.reason
    assert ex.rejection is not None and ex.rejection.kind is Check.BOW, ex.rejection


@needs_photos
def test_full_resolution_regions_separate_the_target_from_clutter_2_to_3_px_beyond():
    """Light-margin development seed 276: a dark target whose corner comes within 2.6 px of a
    dark bar. At half resolution the blur fills the gap and the target's dark region takes the
    bar in; at full resolution (``DetectParams.full_resolution_regions``, the second look's,
    ``PassParams.thin_gap_full_regions``) its region is nearer the true corners, and the
    finder returns them within 2 px of the composite's true projection (without them: not found)."""
    img = composite(276, "clutter")
    assert light_margin_clutter(img) and max(c["gap_px"] for c in img.params["clutter"]) <= 3.0
    cam = nominal_camera(320, 240)

    def nearest_region(full: bool) -> float:
        found = detect(img.gray, cam, DetectParams(full_resolution_regions=full))
        return min(cyclic_corner_error(c.corners_px, img.corners_px).max() for c in found.candidates if c.source == "contour")

    assert nearest_region(True) < nearest_region(False)
    ex = extract(img.gray, cam)
    assert ex.found and ex.diagnostics.get("thin_gap_retry"), ex.reason
    assert cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0
    # without them the target is not found (since 2026-12-24 another quadrilateral is, far off)
    other = extract(img.gray, cam, params=ExtractParams(thin_gap_full_regions=False))
    assert not (other.found and cyclic_corner_error(other.corners_px, img.corners_px).max() <= 2.0)


@needs_photos
def test_a_dark_background_round_a_light_disc_is_no_cut_off_target():
    """Light-margin development seed 211: the target is wholly in view (its corners
    ``BORDER_MARGIN_PX`` inside) and a dark background, larger and as dark, touches the border
    round a light disc: its outline is not convex, so it cannot be a quadrilateral cut by the
    image border (``CutRegion.convex``). The finder returns the target within 2 px; with the
    rule of any region (``IdentityParams.cut_off_convex=False``) it refused the frame as
    partly out of view (and the surround rule is off here: the disc's background lies beyond
    the card too)."""
    _found_in_view_and_cut_off_without(211, ExtractParams(cut_off_convex=False, cut_off_surround_share=None))


def _found_in_view_and_cut_off_without(seed: int, without: ExtractParams) -> None:
    """The light-margin composite ``seed``'s target is wholly in view (corners
    ``BORDER_MARGIN_PX`` inside), found within 2 px, and refused as cut off (``CUT_OFF``) with
    the parameters ``without``."""
    img = composite(seed, "clutter")
    c = img.corners_px
    assert light_margin_clutter(img)
    assert np.all(c >= BORDER_MARGIN_PX) and np.all(c <= np.array([320, 240]) - 1 - BORDER_MARGIN_PX)
    cam = nominal_camera(320, 240)
    ex = extract(img.gray, cam)
    assert ex.found, ex.reason
    assert cyclic_corner_error(ex.corners_px, img.corners_px).max() <= 2.0
    before = extract(img.gray, cam, params=without)
    assert not before.found and before.rejection is not None and before.rejection.kind is Check.CUT_OFF, before.reason


@needs_photos
@pytest.mark.parametrize("seed", [864, 4030])
def test_a_dark_background_beyond_the_card_is_no_cut_off_target(seed):
    """Light-margin development seeds 864 and 4030: the target, wholly in view, lies on a
    light card, and beyond the card a dark background, larger, as dark and convex, touches the
    border. It lies outside the hull of the card round the target
    (``identity.surround_shares``), so it is no target cut off: the finder returns the target
    within 2 px. Without the surround rule it refused the frame as partly out of view."""
    _found_in_view_and_cut_off_without(seed, ExtractParams(cut_off_surround_share=None))
