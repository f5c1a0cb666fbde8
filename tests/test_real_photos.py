"""The finder on what real photographs show: a side bordered by a thin light margin and then
dark clutter (checked against the drawn geometry), a dark background region of about the
target's size touching the border, and ViSP's real ``mire-2`` sequence against the independent
reference corners of tests/data/mire2_corners.json (scripts/mire2_reference.py)."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from sensiservo.eval.data import visp_images_root
from sensiservo.eval.metrics import cyclic_corner_error
from sensiservo.eval.mire2 import frame_class
from sensiservo.vision.detect import CutRegion
from sensiservo.vision.extract import extract
from sensiservo.vision.rejection import Check
from sensiservo.vision import identity
from sensiservo.vision.identity import IdentityParams, check_cut_off
from sensiservo.vision.quad import poly_area
from sensiservo.vision.nominal import nominal_camera
from sensiservo.vision.refine import PLAIN_EDGES, RefineParams, refine

MIRE2 = (visp_images_root() or Path("/nonexistent")) / "mire-2"  # eval.data: $SENSISERVO_VISP_IMAGES or dpkg -L
REF = Path(__file__).parent / "data" / "mire2_corners.json"


def _thin_margin_image(scale=8):
    """A dark square (grey 40) on a light ground (200) whose right side is followed by a 2.5 px
    light margin and then dark clutter (50): drawn at ``scale`` x and area-averaged, so the
    true corners are exact."""
    h, w = 240, 320
    big = np.full((h * scale, w * scale), 200, np.uint8)
    x0, y0, x1, y1 = 80.0, 60.0, 200.0, 180.0
    s = lambda v: int(round(v * scale))  # noqa: E731
    big[s(y0 - 30) : s(y1 + 30), s(x1 + 2.5) : s(x1 + 60)] = 50  # clutter beyond the margin
    big[s(y0) : s(y1), s(x0) : s(x1)] = 40
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    # pixel centres at integer coordinates: the edge at x1 lies at x1 - 0.5
    truth = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) - 0.5
    return img, truth


def test_local_contrast_supports_a_side_with_a_thin_light_margin():
    img, truth = _thin_margin_image()
    cam = nominal_camera(img.shape[1], img.shape[0])
    start = truth + np.array([[1.5, -1.0], [-1.0, 1.5], [1.0, 1.0], [-1.5, -1.0]])
    g = img.astype(np.float32)
    plain = refine(g, cam, start, RefineParams(**PLAIN_EDGES))  # contrast 4-8 px out: the dark clutter
    assert not plain.ok and "1" in plain.why, plain.why
    local = refine(g, cam, start, RefineParams(**{**PLAIN_EDGES, "local_contrast_px": 3.0}))
    assert local.ok, local.why
    err = np.linalg.norm(cam.project(local.corners_xy) - truth, axis=1)
    # the free sides are exact; the margin's falling step, 2.5 px out, pulls the derivative
    # centroid of the right side ~0.2 px inwards (measured 0.19 px)
    assert err[[0, 3]].max() < 0.01 and err[[1, 2]].max() < 0.3, err
    ex = extract(img, cam)  # the extractor's default measures contrast locally
    assert ex.found, ex.reason
    e = cyclic_corner_error(ex.corners_px, truth).max()
    assert e < 0.3


def test_cut_region_of_about_the_targets_size_is_not_taken_for_the_target():
    """A dark region touching the border counts as the target partly out of view only when it
    is about as dark (either way) and clearly (``partial_area_ratio``) larger."""
    p = IdentityParams()
    same_size = [CutRegion(area_px=1.05 * 20000, mean_gray=60.0)]
    assert check_cut_off(20000, 50.0, 150.0, same_size, p) is None
    larger = [CutRegion(area_px=1.6 * 20000, mean_gray=60.0)]
    why = check_cut_off(20000, 50.0, 150.0, larger, p)
    assert why.kind is Check.CUT_OFF and why.value == pytest.approx(1.6) and why.limit == p.partial_area_ratio
    assert "touches the image border" in why.message
    brighter = [CutRegion(area_px=3 * 20000, mean_gray=90.0)]  # 40 % of the contrast brighter
    assert check_cut_off(20000, 50.0, 150.0, brighter, p) is None
    darker = [CutRegion(area_px=3 * 20000, mean_gray=10.0)]  # 40 % of the contrast darker: a photograph's dark area
    assert check_cut_off(20000, 50.0, 150.0, darker, p) is None


def _box(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def test_cut_region_beyond_the_light_card_round_the_quadrilateral_is_not_the_target():
    """Drawn geometry: a light card (grey 200) on a dark background (30) reaching the left
    border; the quadrilateral (40) on the card. A dark region cut by the border on the card (a
    target cut off on the same surface) rejects the quadrilateral; the dark background beyond
    the card, as large and as dark, does not (it lies outside the card's hull: share 0), unless
    the surround rule is off or no image is given."""
    img = np.full((200, 300), 30.0, np.float32)
    img[10:190, 0:150] = 200.0  # the card
    img[60:120, 60:110] = 40.0  # the quadrilateral
    img[80:140, 0:40] = 40.0  # a target cut off by the left border, on the card
    quad = _box(60, 60, 109, 119)
    area = abs(poly_area(quad))
    on_card = CutRegion(area_px=40 * 60, mean_gray=40.0, outline_px=_box(0, 80, 39, 139))
    beyond = CutRegion(area_px=150 * 200 + 2 * 10 * 150, mean_gray=30.0, outline_px=np.array([[150.0, 0], [299, 0], [299, 199], [0, 199], [0, 190], [150, 190], [150, 10], [0, 10], [0, 0]]))
    p = IdentityParams(partial_area_ratio=0.5)  # the cut target here is smaller than the quadrilateral
    on, off = identity.surround_shares(img, quad, 40.0, 200.0, [on_card.outline_px, beyond.outline_px])
    assert on == pytest.approx(1.0) and off < 0.05
    why = check_cut_off(area, 40.0, 200.0, [on_card], p, img, quad)
    assert why is not None and why.kind is Check.CUT_OFF
    assert check_cut_off(area, 40.0, 200.0, [beyond], p, img, quad) is None
    assert check_cut_off(area, 40.0, 200.0, [beyond], p) is not None  # without the image: the rule as before
    off = IdentityParams(partial_area_ratio=0.5, cut_off_surround_share=None)
    assert check_cut_off(area, 40.0, 200.0, [beyond], off, img, quad) is not None
    for bad in (dict(cut_off_surround_share=0.0), dict(cut_off_surround_share=1.5), dict(surround_ring_px=(6.0, 2.0)), dict(surround_ring_px=(-1.0, 2.0))):
        with pytest.raises(ValueError):
            IdentityParams(**bad)


@pytest.mark.slow
@pytest.mark.skipif(not MIRE2.is_dir(), reason=f"{MIRE2} is missing (Debian package visp-images-data)")
def test_mire2_detection_rate_and_accuracy():
    """Every mire-2 frame with a reference, split as scripts/vision_real.py splits them
    (``frame_class``): the rates and accuracy it measures (docs/vision.md, "Real photographs:
    status"), against the issue's targets (isolated >= 95 % found; with dark clutter touching
    the sides >= 90 % within 3 px). The error of a frame is over the best of the 4 cyclic
    labellings (the square has no marked corner). ~80 s."""
    ref = json.loads(REF.read_text())["frames"]
    cam = nominal_camera(384, 288)
    n = {"isolated": 0, "clutter": 0}
    found, wrong = dict(n), dict(n)
    errs = []
    for key, c in sorted(ref.items()):
        if c is None:
            continue
        g = cv2.imread(str(MIRE2 / f"image.{key}.pgm"), cv2.IMREAD_GRAYSCALE)
        r = np.asarray(c)
        cls = frame_class(g, r)
        n[cls] += 1
        ex = extract(g, cam)
        if not ex.found:
            continue
        e = cyclic_corner_error(ex.corners_px, r)
        if e.max() > 3.0:
            wrong[cls] += 1
        else:
            found[cls] += 1
            errs.append(e)
    assert n == {"isolated": 82, "clutter": 415}, n
    # measured: isolated 82 of 82, 0 wrong; clutter 382 of 415 (92.0 %), 2 wrong (0170, 3.1 px
    # off; 0254, 12 px: its top side on the box's edge beyond a thin light margin); before the
    # defaults chosen on frames 1-250 (2026-12-21: gate_px 2, hidden_off_line) 380. Before the hidden-side and short-segment rules (2026-12-17
    # evening) 80 and 348 (84 %); on 2026-12-15 289 of the 497 frames in all
    assert found["isolated"] >= 0.95 * n["isolated"] and wrong["isolated"] == 0, (found, wrong)
    assert found["clutter"] >= 0.90 * n["clutter"] and wrong["clutter"] <= 3, (found, wrong)
    # measured median 0.90 px, p90 1.43 px: mostly this reference's own offset of ~1 px
    # (docs/vision.md); the ViSP edge reference and the synthetic photographs measure the
    # accuracy (below, and tests/test_composite.py)
    e = np.concatenate(errs)
    assert np.median(e) < 1.0 and np.percentile(e, 90) < 1.6, (np.median(e), np.percentile(e, 90))


VISP_REF = Path(__file__).parent / "data" / "mire2_visp_corners.json"


@pytest.mark.slow
@pytest.mark.skipif(not MIRE2.is_dir(), reason=f"{MIRE2} is missing (Debian package visp-images-data)")
@pytest.mark.skipif(not VISP_REF.is_file(), reason=f"{VISP_REF.name} is missing (scripts/mire2_visp_reference.py writes it)")
def test_mire2_isolated_accuracy_against_the_visp_edge_reference():
    """The isolated frames of every 10th mire-2 frame against ViSP's moving-edges reference
    (tests/data/mire2_visp_corners.json, committed: this test never builds ViSP); the frame
    classes are judged at the dot reference's corners, as scripts/vision_real.py does. The
    reference's own error on synthetic photographs is median 0.13 / p90 0.34 px
    (scripts/mire2_visp_reference.py --validate 200; docs/vision.md)."""
    me = json.loads(VISP_REF.read_text())["frames"]
    dots = json.loads(REF.read_text())["frames"]
    cam = nominal_camera(384, 288)
    keys = [k for k in sorted(me) if me[k] is not None and dots.get(k) is not None and int(k) % 10 == 0]
    iso, found, errs = 0, 0, []
    for key in keys:
        g = cv2.imread(str(MIRE2 / f"image.{key}.pgm"), cv2.IMREAD_GRAYSCALE)
        if frame_class(g, np.asarray(dots[key])) != "isolated":
            continue
        iso += 1
        ex = extract(g, cam)
        if not ex.found:
            continue
        r = np.asarray(me[key])
        e = cyclic_corner_error(ex.corners_px, r)
        assert e.max() < 3.0, (key, e)
        found += 1
        errs.append(e)
    assert iso == 6 and found >= 5, (iso, found)  # measured 6 of 6
    # measured median 0.301 px (p90 0.549): the bound leaves ~20 % for the finder's changes
    assert np.median(np.concatenate(errs)) <= 0.36, np.median(np.concatenate(errs))


@pytest.mark.skipif(not MIRE2.is_dir(), reason=f"{MIRE2} is missing (Debian package visp-images-data)")
@pytest.mark.skipif(not VISP_REF.is_file(), reason=f"{VISP_REF.name} is missing (scripts/mire2_visp_reference.py writes it)")
@pytest.mark.parametrize("key", ["0261", "0275", "0371", "0375", "0384", "0396"])
def test_mire2_isolated_frames_the_hough_search_misses(key):
    """Isolated frames (their sides clear) where Canny + probabilistic Hough give no segment
    for a clear side (the transform's walk along another line eats its edge pixels), so no
    candidate is the square: the LSD search (``DetectParams.fallback_segments``) finds it,
    within 1.5 px of ViSP's edge reference (measured 0.3-1.03 px). All six were not found
    until 2026-12-17 (nor were 0264, found since the bow test of that late evening, and 0372,
    with no ViSP reference)."""
    me = json.loads(VISP_REF.read_text())["frames"]
    g = cv2.imread(str(MIRE2 / f"image.{key}.pgm"), cv2.IMREAD_GRAYSCALE)
    ex = extract(g, nominal_camera(384, 288))
    assert ex.found, ex.reason
    e = cyclic_corner_error(ex.corners_px, me[key]).max()
    assert e < 1.5, e
