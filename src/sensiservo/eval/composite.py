"""Realistic test images with known corners: the target (or a fiducial marker) warped onto a
crop of a real photograph, with perspective, uneven lighting, blur, noise, gamma and JPEG
(issue 13; docs/vision.md#synthetic-photographs-simcompositepy).

    img = composite(3, "isolated")        # CompositeImage: gray (240, 320) uint8, corners_px (4, 2), params
    img = composite(3, "hard", target="marker", family="tag36h11")

**Pixel convention.** The centre of the pixel in row ``i``, column ``j`` is at ``(u, v) = (j,
i)``; the pixel covers ``[j - 0.5, j + 0.5] x [i - 0.5, i + 0.5]`` (OpenCV's, the project's).

**Exact rendering.** The scene is composed on a canvas ``supersample`` (S) times finer, whose
pixel centres ``U = S u + (S - 1) / 2`` area-average (``cv2.INTER_AREA``) exactly onto the
output pixels. The target is a template of texels whose edges lie on texel boundaries, warped
with bilinear interpolation (``cv2.warpPerspective``) at a magnification of at least
``_MIN_MAGNIFICATION`` canvas pixels per texel: a step between texels then becomes a ramp
symmetric about the true edge, and the box filter keeps it there. The truth ``corners_px`` is
the homography of the exact plane corners, so it agrees with the rendered edges to the
interpolation's 1/32-texel weights (measured in tests/test_composite.py: < 0.02 px). Everything
else (background, clutter, marks inside the target) needs no such fidelity.

**Conditions.**

- ``isolated``: the target on a light card whose margin is >= ``ISOLATED_CLEAR_PX`` in the
  image on every side; elsewhere a textured photograph, and dark regions (some cut by the image
  border) drawn under the card;
- ``clutter``: as isolated, and 1-3 of the target's sides have dark regions (as dark as the
  target or darker) drawn on the card 0-3 px from them outside, along 20-70 % of the side,
  parallel or at up to 25 deg (the target stays darker than its card elsewhere: a dark
  rectangle with dark clutter touching its sides);
- ``hard``: isolated, with low contrast, strong blur (1-1.5 px), more noise, JPEG 40-70 and a
  small target (shortest side 40-55 px).

Every target corner is >= ``BORDER_MARGIN_PX`` inside the image. The photographs are Debian's
``visp-images-data`` (never its ``cube`` or ``AprilTag`` folders: held out for acceptance).
"""

from __future__ import annotations

import math
import string
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from ..features.target import TARGET_HEIGHT_M, TARGET_WIDTH_M
from ..vision.markers import dictionary, marker_cells, marker_count
from ..vision.nominal import nominal_camera
from .data import DataMissing, visp_images, visp_images_root

__all__ = [
    "CONDITIONS",
    "DEVELOPMENT_SEEDS",
    "VALIDATION_SEEDS",
    "SPLITS",
    "TARGETS",
    "PHOTOS",
    "PhotosMissing",
    "CompositeImage",
    "composite",
    "photos_available",
    "target_corners_m",
]

# Crops of these (relative to ViSP's images, ``eval.data``; repeated = drawn more often): paintings, a group
# photograph, dot grids, real camera frames with large dark regions.
PHOTOS: tuple[str, ...] = (
    "Klimt/Klimt.pgm",
    "Klimt/Klimt.pgm",
    "Solvay/Solvay_conference_1927_Version2_1280x881.png",
    "Solvay/Solvay_conference_1927_Version2_1280x881.png",
    "calibration/grid36-01.pgm",
    "calibration/grid36-03.pgm",
    "line/image.0001.pgm",
    "line/image.0020.pgm",
    "ellipse-1/image.0001.pgm",
    "ellipse-1/image.0040.pgm",
)
CONDITIONS = ("isolated", "clutter", "hard")
# the finder's parameters are chosen on the development seeds and reported on the validation
# seeds, never tuned on (docs/vision.md, "Synthetic photographs")
DEVELOPMENT_SEEDS = range(0, 100)
VALIDATION_SEEDS = range(100, 200)
SPLITS = {"development": DEVELOPMENT_SEEDS, "validation": VALIDATION_SEEDS}
TARGETS = ("rectangle", "marker")
BORDER_MARGIN_PX = 6.0  # every target corner this far inside the image (the finder refuses < 5 px)
ISOLATED_CLEAR_PX = 6.0  # "isolated": the card's margin in the image, at least, on every side
MIN_SIDE_PX = 40.0  # the shortest projected side, at least
MAX_SIDE_FRAC = 0.6  # the longest projected side, at most this fraction of the image width
MAX_TILT_DEG = 60.0
MARKER_SIDE_M = 0.2
_MIN_MAGNIFICATION = 1.25  # canvas pixels per template texel, at least (the exact-edge condition)
_PAD = 2  # transparent texels around a template


class PhotosMissing(FileNotFoundError):
    """The background photographs (Debian package ``visp-images-data``) are not installed."""


@dataclass(frozen=True)
class CompositeImage:
    """One generated image and its truth.

    ``gray``: (H, W) uint8. ``corners_px``: (4, 2) float64, the exact image of the target's
    corners in target order (rectangle: A, B, C, D as ``sim.RectangleTarget``, A at the
    target's top-left, clockwise; marker: top-left, top-right, bottom-right, bottom-left as
    printed). ``homography``: (3, 3), target-plane metres (origin at the target's centre, x
    right, y down) to pixels. ``params``: everything drawn for it (photo, pose, levels,
    photometrics, clutter)."""

    gray: np.ndarray
    corners_px: np.ndarray
    homography: np.ndarray
    seed: int
    condition: str
    target: str
    params: dict[str, Any] = field(default_factory=dict)


def photos_available() -> bool:
    root = visp_images_root()
    return root is not None and all((root / p).is_file() for p in set(PHOTOS))


@lru_cache(maxsize=None)
def _photo(rel: str) -> np.ndarray:
    try:
        path = visp_images(rel)
    except DataMissing as e:
        raise PhotosMissing(f"background photograph {rel}: {e}") from None
    g = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if g is None:
        raise PhotosMissing(f"background photograph {path} is unreadable: apt-get install visp-images-data")
    g.setflags(write=False)
    return g


def target_corners_m(target: str) -> np.ndarray:
    """The target's corners on its plane (m), (4, 2), in target order.

    >>> target_corners_m("rectangle").tolist()[:2]
    [[-0.16375, -0.1], [0.16375, -0.1]]
    """
    w, h = (TARGET_WIDTH_M, TARGET_HEIGHT_M) if target == "rectangle" else (MARKER_SIDE_M, MARKER_SIDE_M)
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])


def _apply_h(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.c_[xy, np.ones(len(xy))] @ H.T
    return p[:, :2] / p[:, 2:]


def _jacobian_sv_min(H: np.ndarray, xy: np.ndarray) -> float:
    """Smallest singular value of the homography's Jacobian over the points ``xy``."""
    out = np.inf
    for x, y in xy:
        w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
        u = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w
        v = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w
        J = np.array([[H[0, 0] - u * H[2, 0], H[0, 1] - u * H[2, 1]], [H[1, 0] - v * H[2, 0], H[1, 1] - v * H[2, 1]]]) / w
        out = min(out, float(np.linalg.svd(J, compute_uv=False)[-1]))
    return out


def _sides(q: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)


def _gaps_px(inner: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """(4,): the smallest distance between each side of ``inner`` and the corresponding side
    of ``outer`` (their lines need not be parallel in the image: the minimum is at an end)."""
    gaps = np.zeros(4)
    for i in range(4):
        a, b = inner[i], inner[(i + 1) % 4]
        n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        gaps[i] = min(abs(float(n @ (outer[i] - a))), abs(float(n @ (outer[(i + 1) % 4] - a))))
    return gaps


def _card(corners_m: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The card's corners for margins ``m`` = (beyond AB, BC, CD, DA) on the plane (m)."""
    return corners_m + np.array([[-m[3], -m[0]], [m[1], -m[0]], [m[1], m[2]], [-m[3], m[2]]])


def _rotation(psi: float, tilt: float, axis: float) -> np.ndarray:
    """Target-to-camera rotation: a tilt about the in-plane ``axis`` direction, then ``psi`` about the optical axis."""
    R_tilt, _ = cv2.Rodrigues(np.array([math.cos(axis), math.sin(axis), 0.0]) * tilt)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ R_tilt


def _plane_homography(K: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    return K @ np.c_[R[:, 0], R[:, 1], t]


def _pose(rng: np.random.Generator, K: np.ndarray, size: tuple[int, int], corners_m: np.ndarray, side_range: tuple[float, float]):
    """A random target pose whose image satisfies the size and in-view rules: (the target centre in the camera frame, the angles)."""
    W, Hh = size
    Kinv = np.linalg.inv(K)
    m = BORDER_MARGIN_PX
    lo, hi = np.array([-0.5 + m, -0.5 + m]), np.array([W - 0.5 - m, Hh - 0.5 - m])

    def quad(R: np.ndarray, uv: np.ndarray, want: float) -> tuple[np.ndarray, np.ndarray]:
        ray = Kinv @ np.array([uv[0], uv[1], 1.0])
        Z = 1.0
        for _ in range(3):  # the shortest side ~ 1 / Z
            Z *= _sides(_apply_h(_plane_homography(K, R, ray * Z), corners_m)).min() / want
        return ray * Z, _apply_h(_plane_homography(K, R, ray * Z), corners_m)

    for _ in range(500):
        psi = rng.uniform(0, 2 * math.pi)
        tilt = rng.uniform(0, math.radians(MAX_TILT_DEG))
        axis = rng.uniform(0, 2 * math.pi)
        want = math.exp(rng.uniform(math.log(side_range[0]), math.log(side_range[1])))
        R = _rotation(psi, tilt, axis)
        centre = np.array([(W - 1) / 2, (Hh - 1) / 2])
        _, q = quad(R, centre, want)
        s = _sides(q)
        if s.max() > MAX_SIDE_FRAC * W or np.any(q.max(axis=0) - q.min(axis=0) > hi - lo):
            continue
        for _ in range(10):  # a position within the slack left by the target's extent
            uv = centre + rng.uniform(lo - q.min(axis=0), hi - q.max(axis=0))
            t, q2 = quad(R, uv, want)
            if q2.min() >= lo[0] and np.all(q2.max(axis=0) <= hi) and np.all(q2.min(axis=0) >= lo) and _sides(q2).min() >= MIN_SIDE_PX and _sides(q2).max() <= MAX_SIDE_FRAC * W:
                pose = {"psi_deg": math.degrees(psi), "tilt_deg": math.degrees(tilt), "tilt_axis_deg": math.degrees(axis), "distance_m": float(t[2])}
                return t, pose
    raise RuntimeError("composite: no pose satisfies the size and in-view rules (image too small?)")


def _background(rng: np.random.Generator, size: tuple[int, int], S: int) -> tuple[np.ndarray, dict]:
    """A crop (random position, scale, rotation) of a photograph, on the S x canvas, float32."""
    rel = PHOTOS[int(rng.integers(len(PHOTOS)))]
    photo = _photo(rel)
    W, H = size
    ang = rng.uniform(-math.pi, math.pi)
    c, s = abs(math.cos(ang)), abs(math.sin(ang))
    bw, bh = W * c + H * s, W * s + H * c  # the rotated crop's bounding box at scale 1
    fit = min(photo.shape[1] / bw, photo.shape[0] / bh)  # photo px per image px that just fits
    scale = fit * rng.uniform(0.3, 0.95)
    half = np.array([bw, bh]) * scale / 2
    centre = rng.uniform(half, np.array([photo.shape[1], photo.shape[0]]) - half)
    # canvas pixel U -> image u = (U - (S-1)/2) / S -> photo p = centre + scale R (u - c_img)
    ca, sa = math.cos(ang), math.sin(ang)
    sR = scale * np.array([[ca, -sa], [sa, ca]])
    c_img = np.array([(W - 1) / 2, (H - 1) / 2])
    M = np.c_[sR / S, centre - sR @ (c_img + (S - 1) / (2 * S))]
    bg = cv2.warpAffine(photo, M, (W * S, H * S), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT101)
    gain = rng.uniform(0.7, 1.1)
    return bg.astype(np.float32) * gain, {"photo": rel, "photo_scale": float(scale), "photo_angle_deg": math.degrees(ang), "photo_gain": float(gain)}


def _blob(rng: np.random.Generator, centre: np.ndarray, radius: float, n: int = 48) -> np.ndarray:
    th = np.linspace(0, 2 * math.pi, n, endpoint=False)
    r = np.ones(n)
    for k in (2, 3, 5):
        r += rng.uniform(-0.25, 0.25) * np.cos(k * th + rng.uniform(0, 2 * math.pi))
    r *= radius / r.max()
    return centre + np.c_[r * np.cos(th), r * np.sin(th)]


def _fill(img: np.ndarray, poly: np.ndarray, value: float) -> None:
    cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32)], float(value), lineType=cv2.LINE_AA, shift=4)


def _distractors(rng: np.random.Generator, big: np.ndarray, S: int, size: tuple[int, int], target_px: float) -> list[dict]:
    """0-3 dark regions anywhere (half of them cut by the image border): ellipses, blobs, quadrilaterals."""
    W, H = size
    out = []
    for _ in range(int(rng.integers(0, 4))):
        kind = ("ellipse", "blob", "quad")[int(rng.integers(3))]
        r = target_px * rng.uniform(0.2, 0.8)
        c = rng.uniform([0, 0], [W - 1, H - 1])
        if rng.random() < 0.5:  # cut by the border: its centre on the left, right, top or bottom edge
            side = int(rng.integers(4))
            c[side // 2] = (0.0, W - 1.0, 0.0, H - 1.0)[side]
        level = rng.uniform(5, 80)
        if kind == "ellipse":
            ax = (r * rng.uniform(0.4, 1.0), r)
            poly = cv2.ellipse2Poly((0, 0), (1000, 1000), int(rng.integers(180)), 0, 360, 10).astype(float) / 1000 * np.array(ax) + c
        elif kind == "blob":
            poly = _blob(rng, c, r)
        else:
            th = rng.uniform(0, 2 * math.pi) + np.array([0, 1, 2, 3]) * math.pi / 2 + rng.uniform(-0.3, 0.3, 4)
            poly = c + r * rng.uniform(0.6, 1.2, 4)[:, None] * np.c_[np.cos(th), np.sin(th)]
        _fill(big, poly * S + (S - 1) / 2, level)
        out.append({"kind": kind, "centre": c.round(1).tolist(), "radius_px": float(r), "level": float(level)})
    return out


def _rect_marks(rng: np.random.Generator, shape: tuple[int, int], x0: float, y0: float, wt: int, ht: int, kinds: tuple[str, ...]) -> np.ndarray:
    """The coverage (0-1, float32, anti-aliased) of light marks inside the rectangle's texels
    ``[x0, x0 + wt) x [y0, y0 + ht)``, kept 15 % of the short side from its edges: mire-like
    dots, text, a blob "logo"."""
    mask = np.zeros(shape, np.uint8)
    m = 0.15 * ht
    lo, hi = np.array([x0 + m, y0 + m]), np.array([x0 + wt - m, y0 + ht - m])
    fx = lambda xy: (int(round(xy[0] * 16)), int(round(xy[1] * 16)))  # noqa: E731  (4 fractional bits)
    if "dots" in kinds:
        r = ht * rng.uniform(0.05, 0.08)
        for c in ((lo[0] + r, lo[1] + r), (hi[0] - r, lo[1] + r), (hi[0] - r, hi[1] - r), (lo[0] + r, hi[1] - r)):
            cv2.circle(mask, fx(c), int(round(r * 16)), 255, -1, cv2.LINE_AA, 4)
        if rng.random() < 0.6:
            cv2.circle(mask, fx((lo + hi) / 2), int(round(2 * r * 16)), 255, -1, cv2.LINE_AA, 4)
    if "text" in kinds:
        txt = "".join(rng.choice(list(string.ascii_uppercase + string.digits), int(rng.integers(3, 8))))
        (tw, th), _ = cv2.getTextSize(txt, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 2)
        sc = min(0.8 * (hi[0] - lo[0]) / tw, 0.3 * (hi[1] - lo[1]) / th)
        org = (lo[0] + rng.uniform(0, (hi[0] - lo[0]) - tw * sc), lo[1] + th * sc + rng.uniform(0, (hi[1] - lo[1]) - th * sc * 1.3))
        cv2.putText(mask, txt, (int(org[0]), int(org[1])), cv2.FONT_HERSHEY_SIMPLEX, sc, 255, max(1, int(round(2 * sc))), cv2.LINE_AA)
    if "logo" in kinds:
        r = 0.25 * (hi[1] - lo[1])
        poly = _blob(rng, rng.uniform(lo + r, hi - r), r)
        cv2.fillPoly(mask, [np.round(poly * 16).astype(np.int32)], 255, cv2.LINE_AA, shift=4)
    return mask.astype(np.float32) / 255.0


def _template(rng, target: str, texel0: float, margin_m: np.ndarray, levels: dict, marks: tuple[str, ...], marker: dict | None):
    """The target's template: premultiplied grey ``T * A``, alpha ``A`` (float32), and the
    affine map template texel -> target plane (m). The card (if the margins ``margin_m``, beyond
    AB, BC, CD, DA, are > 0) surrounds
    the target; edges lie on texel boundaries."""
    corners = target_corners_m(target)
    w, h = corners[2] - corners[0]
    if target == "marker":
        cells = marker_cells(marker["family"], marker["id"])
        n = cells.shape[0]
        c = max(1, math.ceil(w / n / texel0))
        wt = ht = c * n
    else:
        wt, ht = max(2, math.ceil(w / texel0)), max(2, math.ceil(h / texel0))
    tx, ty = w / wt, h / ht
    mt = [math.ceil(m / (ty if i % 2 == 0 else tx)) if m > 0 else 0 for i, m in enumerate(margin_m)]  # texels
    shape = (ht + mt[0] + mt[2] + 2 * _PAD, wt + mt[1] + mt[3] + 2 * _PAD)
    A = np.zeros(shape, np.float32)
    T = np.zeros(shape, np.float32)
    r0, c0 = _PAD + mt[0], _PAD + mt[3]
    if any(mt):
        A[_PAD : shape[0] - _PAD, _PAD : shape[1] - _PAD] = 1.0
        T[A > 0] = levels["card"]
    A[r0 : r0 + ht, c0 : c0 + wt] = 1.0
    if target == "marker":
        T[r0 : r0 + ht, c0 : c0 + wt] = np.where(np.kron(cells, np.ones((c, c), bool)), levels["target"], levels["card"])
    else:
        T[r0 : r0 + ht, c0 : c0 + wt] = levels["target"]
        if marks:
            cover = _rect_marks(rng, shape, c0, r0, wt, ht, marks)
            T += cover * (levels["marks"] - T)
    # texel (column, row) centre -> plane: the rectangle's first texel spans [-w/2, -w/2 + tx]
    aff = np.array([[tx, 0, -w / 2 - (c0 - 0.5) * tx], [0, ty, -h / 2 - (r0 - 0.5) * ty], [0, 0, 1.0]])
    return T * A, A, aff


def _warp_into(big: np.ndarray, TA: np.ndarray, A: np.ndarray, H_big: np.ndarray) -> None:
    """Composite the premultiplied template over ``big`` (in place) through ``H_big`` (texel -> canvas)."""
    h, w = A.shape
    q = _apply_h(H_big, np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]]))
    x0, y0 = np.maximum(np.floor(q.min(axis=0)).astype(int) - 1, 0)
    x1 = min(int(np.ceil(q[:, 0].max())) + 2, big.shape[1])
    y1 = min(int(np.ceil(q[:, 1].max())) + 2, big.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    Hr = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1.0]]) @ H_big
    a = cv2.warpPerspective(A, Hr, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    ta = cv2.warpPerspective(TA, Hr, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    roi = big[y0:y1, x0:x1]
    roi *= 1.0 - a
    roi += ta


def _clutter(rng: np.random.Generator, big: np.ndarray, S: int, q: np.ndarray, target_level: float) -> list[dict]:
    """Dark regions 0-3 px outside 1-3 of the target's sides (never over the target: each lies
    in the outer half-plane of its side)."""
    out = []
    centre = q.mean(axis=0)
    for side in rng.permutation(4)[: int(rng.integers(1, 4))]:
        a, b = q[side], q[(side + 1) % 4]
        L = float(np.linalg.norm(b - a))
        e = (b - a) / L
        n = np.array([-e[1], e[0]])
        if n @ (a - centre) < 0:
            n = -n
        gap = rng.uniform(0.0, 3.0)
        frac = rng.uniform(0.2, 0.7)
        t0 = rng.uniform(-0.3, 1.0 - frac + 0.3)
        t1 = t0 + frac
        over = min(t1, 1.0) - max(t0, 0.0)
        if over > 0.7:  # at most 70 % of the side covered
            t1 -= over - 0.7
        depth = rng.uniform(4.0, 30.0)
        p0, p1 = a + t0 * L * e + gap * n, a + t1 * L * e + gap * n
        angle = math.radians(rng.uniform(0, 25)) if rng.random() < 0.3 else 0.0
        if angle and rng.random() < 0.5:
            p0 = p0 + math.tan(angle) * (t1 - t0) * L * n
        elif angle:
            p1 = p1 + math.tan(angle) * (t1 - t0) * L * n
        d0, d1 = depth * rng.uniform(0.6, 1.4, 2)
        poly = np.array([p0, p1, p1 + d1 * n + rng.uniform(-0.3, 0.3) * depth * e, p0 + d0 * n + rng.uniform(-0.3, 0.3) * depth * e])
        level = target_level * rng.uniform(0.3, 1.0)
        # no anti-aliasing: a pixel of the canvas is dark iff its centre is inside (never over the target)
        cv2.fillPoly(big, [np.round((poly * S + (S - 1) / 2) * 16).astype(np.int32)], float(level), lineType=cv2.LINE_8, shift=4)
        out.append({"side": int(side), "gap_px": float(gap), "from": float(t0), "to": float(t1), "angle_deg": math.degrees(angle), "level": float(level)})
    return out


def _photometrics(rng: np.random.Generator, img: np.ndarray, p: dict) -> np.ndarray:
    """Lighting gain (gradient x vignetting), optics blur, sensor noise, gamma, uint8, JPEG."""
    H, W = img.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    cu, cv_ = (W - 1) / 2, (H - 1) / 2
    d = (u - cu) * math.cos(math.radians(p["gradient_angle_deg"])) + (v - cv_) * math.sin(math.radians(p["gradient_angle_deg"]))
    gain = 1.0 + p["gradient"] * d / (2 * np.abs(d).max())
    gain *= 1.0 - p["vignetting"] * ((u - cu) ** 2 + (v - cv_) ** 2) / (cu**2 + cv_**2)
    img = img * gain
    if p["blur_px"] > 0.05:
        img = cv2.GaussianBlur(img, (0, 0), p["blur_px"])
    if p["noise_gray"] > 0 or p["shot_noise"] > 0:
        std = np.sqrt(p["noise_gray"] ** 2 + p["shot_noise"] * np.maximum(img, 0))
        img = img + rng.standard_normal(img.shape).astype(np.float32) * std
    img = 255.0 * np.clip(img / 255.0, 0, 1) ** (1.0 / p["gamma"])
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if p["jpeg_quality"]:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(p["jpeg_quality"])])
        out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    return out


_CLEAN = {"gradient": 0.0, "vignetting": 0.0, "blur_px": 0.0, "noise_gray": 0.0, "shot_noise": 0.0, "gamma": 1.0, "jpeg_quality": 0}


def composite(
    seed: int,
    condition: str = "isolated",
    size: tuple[int, int] = (320, 240),
    target: str = "rectangle",
    *,
    supersample: int = 4,
    family: str = "tag36h11",
    clean: bool = False,
    overrides: Mapping[str, Any] | None = None,
) -> CompositeImage:
    """The image of ``seed`` in ``condition`` (see the module docstring), ``size`` = (W, H).

    ``target``: ``"rectangle"`` (the 327.5 x 200 mm target, with optional light marks inside)
    or ``"marker"`` (a ``family`` marker, ids 0-49, in a one-to-three-cell white quiet zone;
    not in ``clutter``). ``clean``: no lighting gradient, vignetting, blur, noise, gamma or
    JPEG (the geometry tests). ``overrides``: values replacing drawn parameters by name
    (``tilt_deg``, ``marks``, ``blur_px``, ...: the keys of ``params``; they do not change the
    other draws). Raises ``ValueError`` on a bad argument, :class:`PhotosMissing` (naming
    ``apt-get install visp-images-data``) without the photographs."""
    if condition not in CONDITIONS:
        raise ValueError(f"composite: unknown condition {condition!r}; choose from {', '.join(CONDITIONS)}")
    if target not in TARGETS:
        raise ValueError(f"composite: unknown target {target!r}; choose from {', '.join(TARGETS)}")
    if target == "marker" and condition == "clutter":
        raise ValueError("composite: a marker needs its white quiet zone; no 'clutter' condition for markers")
    W, H = (int(size[0]), int(size[1]))
    if (W, H) != tuple(size) or W < 120 or H < 90:
        raise ValueError(f"composite: size must be two integers, at least 120 x 90 px (got {size!r})")
    if int(supersample) != supersample or not (1 <= supersample <= 16):
        raise ValueError(f"composite: supersample must be an integer 1-16 (got {supersample!r})")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"composite: seed must be a non-negative integer (got {seed!r})")
    if target == "marker":
        dictionary(family)  # MarkerError (a ValueError) for an unknown family
    S = int(supersample)
    rng = np.random.default_rng([int(seed), CONDITIONS.index(condition), TARGETS.index(target)])
    ov = dict(overrides or {})

    # -- everything drawn, in a fixed order (an override replaces a value, never a draw) --
    hard = condition == "hard"
    p: dict[str, Any] = {}
    low = hard or rng.random() < 0.25
    p["low_contrast"] = bool(low)
    if low:  # the target light, not the card dark: a grey card would be a dark quadrilateral round it
        p["card_level"] = rng.uniform(150, 220)
        p["target_level"] = p["card_level"] - rng.uniform(25, 40 if hard else 50)
    else:
        p["card_level"] = rng.uniform(170, 235)
        p["target_level"] = rng.uniform(15, 70)
    p["marks_level"] = p["target_level"] + rng.uniform(0.5, 1.0) * (p["card_level"] - p["target_level"])
    kinds = tuple(k for k in ("dots", "text", "logo") if rng.random() < 0.3)
    p["marks"] = kinds if target == "rectangle" else ()
    # the target is dark on its card in every condition (a bare target on an arbitrary crop
    # may be the brightest thing there: no "dark rectangle" to find); clutter is drawn on the
    # card, touching the target's sides
    p["card_margin_px"] = float(rng.uniform(ISOLATED_CLEAR_PX, 30.0))
    p["gradient"] = rng.uniform(0.2, 0.6) if hard else rng.uniform(0.0, 0.5)
    p["gradient_angle_deg"] = rng.uniform(0, 360)
    p["vignetting"] = rng.uniform(0.0, 0.4)
    p["blur_px"] = rng.uniform(1.0, 1.5) if hard else rng.uniform(0.0, 1.5)
    p["noise_gray"] = rng.uniform(2.0, 4.0) if hard else rng.uniform(0.5, 3.0)
    p["shot_noise"] = rng.uniform(0.0, 0.03)
    p["gamma"] = rng.uniform(0.7, 1.5)
    p["jpeg_quality"] = int(rng.integers(40, 71)) if hard else int(rng.integers(40, 96))
    if target == "marker":
        p["family"], p["marker_id"] = family, int(rng.integers(min(50, marker_count(family))))
    if clean:
        p.update(_CLEAN)
    for k, v in ov.items():
        if k not in p and k not in ("tilt_deg", "psi_deg", "tilt_axis_deg"):
            raise ValueError(f"composite: unknown override {k!r}; choose from {', '.join(sorted(p))}, tilt_deg, psi_deg, tilt_axis_deg")
        p[k] = v

    # -- geometry: pose, then the card margin on the plane --
    K = nominal_camera(W, H).K
    corners_m = target_corners_m(target)
    side_range = (MIN_SIDE_PX, 55.0) if hard else (MIN_SIDE_PX, MAX_SIDE_FRAC * min(W, H))
    t, pose = _pose(rng, K, (W, H), corners_m, side_range)
    pose.update({k: float(v) for k, v in ov.items() if k in pose})
    Hpx = _plane_homography(K, _rotation(*(math.radians(pose[k]) for k in ("psi_deg", "tilt_deg", "tilt_axis_deg"))), t)
    p.update(pose)
    q = _apply_h(Hpx, corners_m)
    if q.min() < -0.5 + BORDER_MARGIN_PX or q[:, 0].max() > W - 0.5 - BORDER_MARGIN_PX or q[:, 1].max() > H - 0.5 - BORDER_MARGIN_PX:
        raise ValueError("composite: the overridden pose puts the target out of view")
    margin_m = np.zeros(4)  # beyond AB, BC, CD, DA on the plane: each side's own, so a steep view keeps the card in front
    if p["card_margin_px"] > 0:
        want = float(p["card_margin_px"])
        margin_m[:] = want / _jacobian_sv_min(Hpx, corners_m)
        if target == "marker":  # a quiet zone of 1-3 cells, and the isolated clearance
            margin_m[:] = MARKER_SIDE_M / marker_cells(family, p["marker_id"]).shape[0] * rng.uniform(1.0, 3.0)
            want = ISOLATED_CLEAR_PX
        for _ in range(20):  # grow each until its narrowest part in the image is >= want px
            gaps = _gaps_px(q, _apply_h(Hpx, _card(corners_m, margin_m)))
            if np.all(gaps >= want - 1e-6):
                break
            margin_m = np.where(gaps < want, margin_m * want / np.maximum(gaps, 1e-3) * 1.02, margin_m)
        card = _card(corners_m, margin_m)
        p["card_margin_px"] = float(_gaps_px(q, _apply_h(Hpx, card)).min())
        if np.any((np.c_[card, np.ones(4)] @ Hpx.T)[:, 2] <= 0):
            raise ValueError("composite: the card reaches behind the camera (an overridden pose?)")
    card = _card(corners_m, margin_m)

    # -- the canvas: photograph, dark regions under the card, card + target, clutter --
    up = np.array([[S, 0, (S - 1) / 2], [0, S, (S - 1) / 2], [0, 0, 1.0]])
    big, bgp = _background(rng, (W, H), S)
    p.update(bgp)
    p["distractors"] = _distractors(rng, big, S, (W, H), float(_sides(q).max()))
    texel0 = _MIN_MAGNIFICATION / _jacobian_sv_min(up @ Hpx, card)
    levels = {"card": p["card_level"], "target": p["target_level"], "marks": p["marks_level"]}
    marker = {"family": family, "id": p["marker_id"]} if target == "marker" else None
    TA, A, aff = _template(rng, target, texel0, margin_m, levels, tuple(p["marks"]), marker)
    _warp_into(big, TA, A, up @ Hpx @ aff)
    p["clutter"] = _clutter(rng, big, S, q, p["target_level"]) if condition == "clutter" else []
    small = cv2.resize(big, (W, H), interpolation=cv2.INTER_AREA) if S > 1 else big
    gray = _photometrics(rng, small, p)
    gray.setflags(write=False)
    return CompositeImage(gray=gray, corners_px=q, homography=Hpx, seed=int(seed), condition=condition, target=target, params=p)
