"""The finder's models for what real photographs show, each on a drawn image whose true corners
are exact (drawn at 8x and area-averaged): a side whose outside turns darker than the target
along it (edge model "either"), a light strip between the target and dark clutter (the strip's
far edge is no side of the target), a grey card round the target on a white wall (a frame, not
the target), a dark background filling the image round the board (no cut-off target), and a
target whose sides are shorter than many lines of a textured background (the corner graph)."""

import cv2
import numpy as np
import pytest

from sensiservo.eval.metrics import cyclic_corner_error
from sensiservo.vision.extract import extract
from sensiservo.vision.identity import frames_around
from sensiservo.vision.nominal import nominal_camera
from sensiservo.vision.refine import PLAIN_EDGES, RefineParams, refine

W, H, S = 320, 240, 8


def _draw(polys_and_levels, background=200.0, blur=0.8, noise=1.0, seed=0):
    """Polygons (px, pixel centres at integer coordinates) filled in order on ``background``,
    drawn at S x and area-averaged; blur and noise after."""
    big = np.full((H * S, W * S), background, np.float32)
    for poly, level in polys_and_levels:
        pts = np.round((np.asarray(poly, float) + 0.5) * S - 0.5).astype(np.int32)
        cv2.fillPoly(big, [pts], float(level))
    img = cv2.resize(big, (W, H), interpolation=cv2.INTER_AREA)
    if blur:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    img = img + np.random.default_rng(seed).normal(0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _err(found, truth):
    return cyclic_corner_error(found, truth).max()


def _plain(**kw) -> RefineParams:
    """The plain edge model (``refine.PLAIN_EDGES``) with ``kw``: each test turns on the one
    rule it is about."""
    return RefineParams(**{**PLAIN_EDGES, **kw})


CAM = nominal_camera(W, H)
TARGET = _rect(90.0, 70.0, 222.0, 150.5)


def test_either_model_keeps_a_side_whose_outside_turns_darker():
    # the target (grey 100) on a light ground; beyond its right side the upper half is light
    # (200), the lower half dark (30): the edge rises outward there, then falls
    dark = np.array([[222.0, 110.0], [300.0, 110.0], [300.0, 200.0], [222.0, 200.0]])
    img = _draw([(TARGET, 100.0), (dark, 30.0)])
    g = img.astype(np.float32)
    start = TARGET + np.array([[1.0, -1.0], [-1.5, 1.0], [1.0, 1.5], [-1.0, -1.0]])
    rising = refine(g, CAM, start, _plain(local_contrast_px=3.0))
    either = refine(g, CAM, start, _plain(local_contrast_px=3.0, edge_model="either"))
    assert not rising.ok and ("1" in rising.why), rising.why  # half of the right side shows no rising edge
    assert either.ok, either.why
    assert either.support[1] > 0.9 and 0.3 < either.rising_share[1] < 0.7, (either.support, either.rising_share)
    assert np.all(either.rising_share[[0, 2, 3]] == 1.0)
    # (the drawing puts an edge up to 1/8 px off where two polygons meet: fillPoly's boundary)
    assert _err(CAM.project(either.corners_xy), TARGET) < 0.3


def test_a_light_strip_is_not_part_of_the_target():
    # the target (40) with a light strip (180, 14 px) above it and dark clutter (50) beyond:
    # the strip's far edge with the target's other 3 sides is also a dark-inside quadrilateral
    strip_far = 70.0 - 14.0
    clutter = _rect(60.0, 10.0, 260.0, strip_far)
    img = _draw([(clutter, 50.0), (_rect(80.0, strip_far, 235.0, 165.0), 180.0), (TARGET, 40.0)], background=170.0)
    merged = np.array([[90.0, strip_far], [222.0, strip_far], [222.0, 150.5], [90.0, 150.5]])
    r = refine(img.astype(np.float32), CAM, merged, _plain(local_contrast_px=3.0, edge_model="either", max_strip_share=0.15))
    assert not r.ok and "light strip" in r.why, r.why
    ex = extract(img, CAM)
    assert ex.found, ex.reason
    assert _err(ex.corners_px, TARGET) < 0.3


def test_a_grey_card_round_the_target_is_its_frame():
    card = _rect(60.0, 45.0, 255.0, 180.0)
    img = _draw([(card, 170.0), (TARGET, 120.0)], background=235.0)
    ex = extract(img, CAM)
    assert ex.found, ex.reason
    assert _err(ex.corners_px, TARGET) < 0.3  # not the card (it is darker than the wall too)
    # the rule itself: the outer one of two nested quadrilaterals, when the inner is darker
    assert frames_around([card, TARGET], [170.0, 120.0], [235.0, 170.0]) == {0}
    assert frames_around([card, TARGET], [170.0, 160.0], [235.0, 170.0]) == set()  # not clearly darker


def test_a_dark_background_round_the_board_is_no_cut_off_target():
    board = np.array([[40.0, 30.0], [290.0, 20.0], [300.0, 215.0], [30.0, 225.0]])
    img = _draw([(board, 210.0), (TARGET, 35.0)], background=25.0)  # darker than the target
    ex = extract(img, CAM)
    assert ex.found, ex.reason
    assert _err(ex.corners_px, TARGET) < 0.3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_short_sides_among_many_longer_lines_are_found(seed):
    # a small target (sides 62 and 38 px) among 60 longer light and dark bars (a textured
    # poster): its sides are far from the longest line groups
    rng = np.random.default_rng(seed)
    small = np.array([[140.0, 100.0], [202.0, 104.0], [199.5, 142.0], [137.5, 138.0]])
    card = np.array([[125.0, 85.0], [218.0, 90.0], [214.0, 157.0], [122.0, 152.0]])
    bars = []
    while len(bars) < 60:
        c = rng.uniform([0, 0], [W, H])
        if np.linalg.norm(c - small.mean(axis=0)) < 90:
            continue
        a = rng.uniform(0, np.pi)
        d = np.array([np.cos(a), np.sin(a)]) * rng.uniform(45, 110)
        n = np.array([-d[1], d[0]]) / np.linalg.norm(d) * rng.uniform(2, 5)
        bars.append((np.array([c - d - n, c + d - n, c + d + n, c - d + n]), float(rng.choice([20.0, 240.0]))))
    img = _draw([*bars, (card, 215.0), (small, 45.0)], background=130.0, seed=seed)
    ex = extract(img, CAM)
    assert ex.found, ex.reason
    assert _err(ex.corners_px, small) < 0.4


def test_a_large_image_is_searched_smaller_and_refined_at_full_resolution():
    # 1801 x 1001 px, searched 3x smaller (the last 1-2 rows/columns out of its 3 x 3 blocks)
    w, h, s = 1801, 1001, 4
    quad = np.array([[420.0, 260.0], [1390.0, 330.0], [1350.0, 790.0], [380.0, 700.0]])
    big = np.full((h * s, w * s), 215, np.uint8)
    cv2.fillPoly(big, [np.round((quad + 0.5) * s - 0.5).astype(np.int32)], 40)
    img = cv2.GaussianBlur(cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA), (0, 0), 1.0)
    cam = nominal_camera(w, h)
    ex = extract(img, cam)
    assert ex.found, ex.reason
    assert ex.diagnostics["detect_scale"] == 3  # ceil(1801 / 900): no full-resolution retry
    # fillPoly fills its boundary pixels: at 4x the right and bottom edges are drawn 1/4 px out
    assert _err(ex.corners_px, quad) < 0.4


def _disc(cx, cy, r, n=720):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def test_a_dark_disc_is_no_rectangle():
    # dark discs of a dot grid (the size of the target's short side) and no rectangle: their
    # tangent quadrilaterals (which the LSD search proposes) pass the line fit's residual
    # test; their edges bend (the bow test). A guard: the Hough-only finder found none either,
    # but with the LSD search and ``max_bow_px=None`` a disc's quadrilateral is taken
    img = _draw([(_disc(80, 80, 22), 30.0), (_disc(200, 90, 20), 30.0), (_disc(140, 170, 24), 30.0)])
    ex = extract(img, CAM)
    assert not ex.found, ex.corners_px
    # with the target among them, the target
    img = _draw([(_disc(50, 200, 22), 30.0), (_disc(275, 40, 20), 30.0), (TARGET, 40.0)])
    ex = extract(img, CAM)
    assert ex.found, ex.reason
    assert _err(ex.corners_px, TARGET) < 0.3


def test_a_skewed_dark_quadrilateral_is_no_rectangle():
    # a dark parallelogram whose corner angle in space is far from 90 deg, whatever the pose
    # (identity.rectangle_shape through the nominal camera) is not the target; the rectangle is
    skew = np.array([[40.0, 30.0], [130.0, 30.0], [170.0, 100.0], [80.0, 100.0]])
    img = _draw([(skew, 30.0)])
    ex = extract(img, CAM)
    assert not ex.found and "not a rectangle" in ex.reason, ex.reason
    img = _draw([(skew, 30.0), (_rect(180.0, 120.0, 300.0, 200.0), 30.0)])
    ex = extract(img, CAM)
    assert ex.found and _err(ex.corners_px, _rect(180.0, 120.0, 300.0, 200.0)) < 0.3, ex.reason


def test_rectangle_shape_recovers_a_rectangle_at_any_pose():
    # corners of a w x h rectangle projected through a pinhole at random poses (independent
    # geometry): 90 deg and w / h, whatever the tilt; a parallelogram's own angle
    from scipy.spatial.transform import Rotation

    from sensiservo.vision.identity import rectangle_shape

    rng = np.random.default_rng(3)
    for shape_deg in (90.0, 70.0):
        a = np.radians(shape_deg)
        w, h = 0.3275, 0.2
        P = np.array([[0, 0, 0], [w, 0, 0], [w + h * np.cos(a), h * np.sin(a), 0], [h * np.cos(a), h * np.sin(a), 0]]) - [0.16, 0.1, 0]
        for _ in range(20):
            R = Rotation.from_rotvec(rng.uniform(-1, 1, 3) * np.radians(55)).as_matrix()
            X = P @ R.T + [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.6, 1.5)]
            ang, asp = rectangle_shape(X[:, :2] / X[:, 2:])
            assert abs(min(ang, 180 - ang) - min(shape_deg, 180 - shape_deg)) < 1e-6, (shape_deg, ang)
            assert abs(asp - w / h) < 1e-6, asp


def test_a_side_partly_hidden_by_dark_clutter():
    # a dark blob (30) against the lower half of the target's (40) right side: no edge there,
    # dark on both sides. The side's edge is hidden, not elsewhere: with min_seen_support its
    # half in view holds it; without, the side is short of min_support
    clutter = np.array([[222.0, 110.0], [260.0, 104.0], [295.0, 130.0], [300.0, 180.0], [270.0, 205.0], [222.0, 200.0]])
    img = _draw([(TARGET, 40.0), (clutter, 30.0)])
    g = img.astype(np.float32)
    start = TARGET + np.array([[1.0, -1.0], [-1.5, 1.0], [1.0, 1.5], [-1.0, -1.0]])
    base = dict(local_contrast_px=3.0, edge_model="either")
    strict = refine(g, CAM, start, _plain(**base))
    seen = refine(g, CAM, start, _plain(**base, min_seen_support=0.3))
    assert not strict.ok and "support" in strict.why, strict.why
    assert seen.ok, seen.why
    assert seen.support[1] < 0.6 and seen.support[1] + seen.hidden[1] > 0.9, (seen.support, seen.hidden)
    assert _err(CAM.project(seen.corners_xy), TARGET) < 0.3
    ex = extract(img, CAM)  # the extractor's defaults (min_seen_support 0.4)
    assert ex.found, ex.reason
    assert ex.diagnostics["hidden_sides"] == 1
    assert _err(ex.corners_px, TARGET) < 0.3


def test_a_side_over_a_light_or_pale_surface_is_not_hidden():
    # (a) a quadrilateral round the target (grey 40, 90-170 px across) and the light ground
    # beyond it up to a dark region's edge (x 262): its top and bottom sides run on over light
    # ground, which is no hidden edge
    target = _rect(90.0, 70.0, 170.0, 150.5)
    g = _draw([(target, 40.0), (_rect(262.0, 0.0, 320.0, 240.0), 60.0)]).astype(np.float32)
    wider = _rect(90.0, 70.0, 262.0, 150.5)
    r = refine(g, CAM, wider, _plain(local_contrast_px=3.0, edge_model="either", min_seen_support=0.3, refine_iterations=1), ransac=False)
    assert not r.ok and "support" in r.why, r.why
    assert r.support[0] < 0.6 and r.support[2] < 0.6 and r.hidden[0] == 0.0 and r.hidden[2] == 0.0, (r.support, r.hidden)
    # (b) a pale target (170 on 200): clutter of its own level against its right side counts as
    # hidden only for a target clearly darker than its surround (2 x min_contrast_gray)
    clutter = np.array([[222.0, 102.0], [300.0, 102.0], [300.0, 200.0], [222.0, 200.0]])
    g = _draw([(TARGET, 170.0), (clutter, 170.0)]).astype(np.float32)
    r = refine(g, CAM, TARGET, _plain(local_contrast_px=3.0, edge_model="either", min_seen_support=0.3), ransac=False)
    assert not r.ok and "support" in r.why, r.why
    assert r.hidden[1] == 0.0


def test_the_bow_of_an_arc_not_of_a_few_stray_points():
    from sensiservo.vision.refine import _bow

    t = np.linspace(0.0, 100.0, 80)
    h = 50.0
    # an arc of 2 px sagitta (residuals from its chord line: parabola less its mean)
    arc = 2.0 * ((t - h) / h) ** 2
    arc -= np.polyval(np.polyfit(t, arc, 1), t)
    assert abs(_bow(t, arc) - 2.0) < 0.15
    # a straight edge with 4 stray points 2.5 px off near one end (clutter at a corner)
    d = np.random.default_rng(0).normal(0.0, 0.1, len(t))
    d[-4:] += 2.5
    d -= np.polyval(np.polyfit(t, d, 1), t)
    assert _bow(t, d) < 0.3


def test_two_short_pieces_of_one_side_make_one_line():
    # the two ends of a side seen in view (its middle hidden by clutter), 28 px each: their
    # ends 0.3 px off the line (the detector's own scatter) turn them 2.4 deg apart,
    # beyond the 2 deg tolerance, yet both lie on the side's line
    from sensiservo.vision.detect import DetectParams, _group_segments

    d = np.array([np.cos(np.radians(60.0)), np.sin(np.radians(60.0))])
    n = np.array([-d[1], d[0]])
    a0 = np.array([150.0, 40.0])
    p1 = np.concatenate([a0 - 0.3 * n, a0 + 28 * d + 0.3 * n])
    p2 = np.concatenate([a0 + 80 * d + 0.3 * n, a0 + 108 * d - 0.3 * n])
    segs = np.array([p1, p2])
    ang = lambda s: np.degrees(np.arctan2(s[3] - s[1], s[2] - s[0]))  # noqa: E731
    assert 2.2 < abs(ang(p1) - ang(p2)) < 2.6
    assert len(_group_segments(segs, CAM, DetectParams(group_angle_px=0.0))) == 2
    (g,) = _group_segments(segs, CAM, DetectParams())  # group_angle_px 0.5: + 1 deg at 28 px
    # the merged line is the side's (within 0.6 px over the whole side)
    ends = CAM.normalize(np.array([a0, a0 + 108 * d]))
    assert np.max(np.abs(ends @ g.n - g.c)) * CAM.fx < 0.6
