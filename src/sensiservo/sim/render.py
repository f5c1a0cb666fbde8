"""Synthetic camera images of the planar scene: a dark rectangle centred on a whiteboard.

The scene lies in the target plane z = 0 (target frame: x right, y down, z into the board):
a ``board_size_m`` bright board with the target's dark rectangle at its centre; beyond the
board a darker uniform background. An image is rendered *exactly* for the pinhole + Brown
distortion camera by a single projective resampling per pixel:

1. for every (distorted) output pixel its undistorted normalized coordinates ``(x, y)``
   (``camera.normalize`` of the pixel grid; computed once per camera and cached);
2. the homography of the plane, ``(x, y, 1) ~ H (X, Y, 1)`` with ``H = [r1 r2 t]`` from the
   pose, inverted: ``(X, Y)`` is where the pixel's ray meets the board;
3. the board texture is sampled there (``cv2.remap``, bilinear).

Steps 2-3 are the same as ``cv2.warpPerspective`` into the undistorted image followed by a
distortion ``cv2.remap`` with the maps of step 1, composed into one resampling (one bilinear
interpolation instead of two, and no intermediate canvas that would have to cover the
barrel-distorted field of view).

Anti-aliasing: the texture is built per frame at ``supersample`` texels per image pixel (at
the rectangle's centre) and its values are the *exact* box-filter coverage of the board and
of the rectangle, computed analytically (both are axis-aligned in the texture, so the
coverage of a texel is a product of two 1-D overlaps). The box is the size of one image
pixel seen on the plane (across each edge), so sampling the texture at a pixel centre
returns what that pixel integrates: an edge that moves by 0.1 px changes the pixel values,
there are no pixel-quantised edges or corners. A :class:`~sensiservo.sim.scene.MarkerTarget`
is painted cell by cell with the same exact coverage (``texture.paint_grid``). Clutter marks
(``clutter``) are drawn into the texture with OpenCV's anti-aliased primitives (they do not
need sub-pixel fidelity).

After the resampling: illumination gain (a linear multiplicative gradient across the image,
an optional soft shadow band on the board), optical blur (Gaussian, sigma in px), sensor
noise (Gaussian, grey levels, from the caller's ``numpy.random.Generator``), quantisation to
uint8.

>>> import numpy as np
>>> from spatialmath import SE3
>>> from sensiservo.sim.scene import RectangleTarget
>>> from sensiservo.vision import Camera
>>> cam = Camera.Example()
>>> img = render(RectangleTarget(), SE3.Trans(0, 0, -0.48), cam, RenderSettings(noise_gray=0), np.random.default_rng(0))
>>> img.shape, img.dtype.name, int(img[619, 813]) < 60, int(img[50, 50]) > 180
((1238, 1626), 'uint8', True, True)
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from spatialmath import SE3

from ..features.poses import pose_matrix, rigid_inverse
from ..vision import Camera
from .clutter import clutter_layout, draw_clutter, shadow_factor
from .scene import MarkerTarget, RectangleTarget
from .texture import Texture, paint_grid

__all__ = ["RenderSettings", "render", "pixel_footprint_m"]

# Largest texture (texels) built per frame; beyond it the texture gets coarser.
_MAX_TEXELS = 40_000_000
_MAX_TEX_SIDE = 16_000  # cv2.remap's fixed-point source coordinates must stay well inside int16


@dataclass(frozen=True)
class RenderSettings:
    """Rendering options. Grey levels are 0-255 (before the illumination gain).

    - ``blur_px``: optics blur, Gaussian sigma (px); 0 = none (the pixel's own box remains).
    - ``noise_gray``: sensor noise, Gaussian sigma (grey levels); 0 = none.
    - ``gradient``: linear multiplicative illumination gradient: the gain goes from
      ``1 - gradient/2`` to ``1 + gradient/2`` across the image along ``gradient_angle_deg``
      (0 = to the right, 90 = down).
    - ``rect_gray``, ``board_gray``, ``background_gray``: the dark rectangle, the board, and
      whatever lies beyond the board.
    - ``board_size_m``: the board (width, height), centred on the rectangle.
    - ``clutter``: dark dots, pen strokes, text, small dark squares on the board, and lighter
      marks inside the rectangle, laid out from ``clutter_seed`` (fixed on the board, so they
      move with it from frame to frame); kept ``clutter_margin_m`` away from the rectangle's
      edges.
    - ``shadow``: depth (0-1) of a soft shadow band across the board (0 = none), placed from
      ``clutter_seed``.
    - ``supersample``: texels per image pixel of the per-frame texture (>= 1).
    """

    blur_px: float = 0.8
    noise_gray: float = 2.0
    gradient: float = 0.15
    gradient_angle_deg: float = 30.0
    rect_gray: float = 40.0
    board_gray: float = 215.0
    background_gray: float = 90.0
    board_size_m: tuple[float, float] = (1.2, 0.9)
    clutter: bool = False
    clutter_seed: int = 0
    clutter_margin_m: float = 0.006
    shadow: float = 0.0
    supersample: int = 2

    def __post_init__(self) -> None:
        for n in ("blur_px", "noise_gray", "rect_gray", "board_gray", "background_gray", "clutter_margin_m"):
            v = float(getattr(self, n))
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"RenderSettings.{n} must be finite and >= 0, got {getattr(self, n)!r}")
        for n in ("rect_gray", "board_gray", "background_gray"):
            if getattr(self, n) > 255:
                raise ValueError(f"RenderSettings.{n} must be <= 255, got {getattr(self, n)!r}")
        if not (0 <= self.gradient < 2):
            raise ValueError(f"RenderSettings.gradient must lie in [0, 2), got {self.gradient!r}")
        if not (0 <= self.shadow < 1):
            raise ValueError(f"RenderSettings.shadow must lie in [0, 1), got {self.shadow!r}")
        bw, bh = (float(v) for v in self.board_size_m)
        if not (np.isfinite(bw) and np.isfinite(bh) and bw > 0 and bh > 0):
            raise ValueError(f"RenderSettings.board_size_m must be two positive sizes, got {self.board_size_m!r}")
        object.__setattr__(self, "board_size_m", (bw, bh))
        if int(self.supersample) != self.supersample or not (1 <= self.supersample <= 8):
            raise ValueError(f"RenderSettings.supersample must be an integer 1-8, got {self.supersample!r}")


# ---------------------------------------------------------------------------------------------
# Per-camera caches: the undistorted normalized coordinates of every pixel, the gain map.
# ---------------------------------------------------------------------------------------------

_GRIDS: OrderedDict[Camera, tuple[np.ndarray, np.ndarray]] = OrderedDict()


def _pixel_grid(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """``(xy, ring)``: (H, W, 2) float32 undistorted normalized coordinates of every pixel
    centre, and (N, 2) float64 those of the image border pixels (for the visible region)."""
    hit = _GRIDS.get(camera)
    if hit is not None:
        _GRIDS.move_to_end(camera)
        return hit
    w, h = camera.width, camera.height
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    xy = camera.normalize(np.column_stack([u.ravel(), v.ravel()])).reshape(h, w, 2)
    ring = np.concatenate([xy[0, :], xy[-1, :], xy[:, 0], xy[:, -1]])
    hit = (np.ascontiguousarray(xy, dtype=np.float32), ring)
    _GRIDS[camera] = hit
    while len(_GRIDS) > 3:
        _GRIDS.popitem(last=False)
    return hit


@lru_cache(maxsize=8)
def _gain_map(width: int, height: int, gradient: float, angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    extent = abs((width - 1) * c) + abs((height - 1) * s)
    u = (np.arange(width) - (width - 1) / 2) * c
    v = (np.arange(height) - (height - 1) / 2) * s
    g = 1.0 + gradient * (v[:, None] + u[None, :]) / max(extent, 1.0)
    g = g.astype(np.float32)
    g.setflags(write=False)
    return g


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


def _plane_homography(T_tc: SE3 | np.ndarray) -> np.ndarray:
    """``H`` with ``(x, y, 1) ~ H (X, Y, 1)``: target plane (m) -> normalized image plane."""
    T_ct = rigid_inverse(pose_matrix(T_tc))
    return np.column_stack([T_ct[:3, 0], T_ct[:3, 1], T_ct[:3, 3]])


def pixel_footprint_m(T_tc: SE3 | np.ndarray, camera: Camera, point=(0.0, 0.0)) -> tuple[float, float]:
    """``(b_X, b_Y)``: the length (m) along the target's X and Y axes that one image pixel
    spans *across* an edge of constant X (resp. Y) at the plane point ``point`` (distortion
    ignored). Used for the anti-aliasing filter and the texture resolution."""
    H = _plane_homography(T_tc)
    p = np.array([point[0], point[1], 1.0])
    q = H @ p
    if q[2] <= 0:
        raise ValueError("pixel_footprint_m: the point is behind the camera")
    xy = q[:2] / q[2]
    J = (H[:2, :2] - np.outer(xy, H[2, :2])) / q[2]  # d(x, y) / d(X, Y)
    Jpx = np.diag([camera.fx, camera.fy]) @ J  # d(u, v) / d(X, Y)
    Ji = np.linalg.inv(Jpx)  # d(X, Y) / d(u, v): row 0 is grad X, row 1 grad Y (m per px)
    return float(np.linalg.norm(Ji[0])), float(np.linalg.norm(Ji[1]))


# ---------------------------------------------------------------------------------------------
# The renderer
# ---------------------------------------------------------------------------------------------


def render(
    target: RectangleTarget,
    T_tc: SE3 | np.ndarray,
    camera: Camera,
    settings: RenderSettings | None = None,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Render the camera image (uint8, ``camera.height x camera.width``) seen from ``T_tc``
    (the camera frame in the target frame: an ``SE3`` or its 4 x 4 matrix).

    Parts of the scene outside the field of view are simply not in the image. Raises
    ``ValueError`` when a corner of the target is behind the camera (z <= 0) or the board does
    not contain the rectangle. ``rng`` draws the sensor noise (required when
    ``settings.noise_gray > 0``).
    """
    settings = settings or RenderSettings()
    try:
        T_tc = pose_matrix(T_tc)
    except TypeError as e:
        raise TypeError(f"render: T_tc: {e}") from None
    P = target.corners_camera(T_tc)
    if np.any(P[:, 2] <= 0):
        raise ValueError("render: a target corner is behind the camera (z <= 0)")
    bw, bh = settings.board_size_m
    if bw <= target.width or bh <= target.height:
        raise ValueError(f"render: the board {bw} x {bh} m must be larger than the rectangle {target.width} x {target.height} m")
    if settings.noise_gray > 0 and rng is None:
        raise ValueError("render: noise_gray > 0 needs a numpy Generator (rng)")

    xy, ring = _pixel_grid(camera)
    H = _plane_homography(T_tc)
    G = np.linalg.inv(H)  # normalized image -> plane (homogeneous)

    # anti-aliasing box (one pixel across each edge) and texel size, at the rectangle's centre
    bX, bY = pixel_footprint_m(T_tc, camera)
    tau = min(bX, bY) / settings.supersample

    # the part of the plane the image sees (bounded by the board, plus a margin)
    m = 3 * max(bX, bY) + 2 * tau
    lo = np.array([-bw / 2 - m, -bh / 2 - m])
    hi = -lo
    q = np.column_stack([ring, np.ones(len(ring))]) @ G.T
    horizon = bool(np.any(q[:, 2] <= 1e-9))
    if not horizon:
        XY = q[:, :2] / q[:, 2:3]
        lo = np.maximum(lo, XY.min(axis=0) - m)
        hi = np.minimum(hi, XY.max(axis=0) + m)
    bg = settings.background_gray
    if np.any(hi <= lo):  # the board is not in view
        img = np.full((camera.height, camera.width), bg, dtype=np.float32)
    else:
        n = np.ceil((hi - lo) / tau).astype(int) + 1
        scale = max(1.0, float(np.max(n)) / _MAX_TEX_SIDE, np.sqrt(float(n[0]) * float(n[1]) / _MAX_TEXELS))
        if scale > 1.0:
            tau *= scale
            n = np.ceil((hi - lo) / tau).astype(int) + 1
        bX, bY = max(bX, tau), max(bY, tau)
        tex = Texture(lo[0], lo[1], tau, int(n[0]), int(n[1]), bg)
        tex.paint_box(-bw / 2, bw / 2, -bh / 2, bh / 2, settings.board_gray, bg, bX, bY)
        w2, h2 = target.width / 2, target.height / 2
        marker = isinstance(target, MarkerTarget)
        if marker:  # its cells at rect_gray / board_gray, the same exact coverage as the rectangle's
            paint_grid(tex, target.cells(), w2, settings.rect_gray, settings.board_gray, bX, bY)
        else:
            tex.paint_box(-w2, w2, -h2, h2, settings.rect_gray, settings.board_gray, bX, bY)
        band = None
        if settings.clutter or settings.shadow > 0:
            items, band = clutter_layout(
                int(settings.clutter_seed), (bw, bh), (target.width, target.height), float(settings.clutter_margin_m), float(settings.rect_gray), not marker
            )
            if settings.clutter:
                draw_clutter(tex, items)

        A = np.array([[1 / tau, 0, -lo[0] / tau], [0, 1 / tau, -lo[1] / tau], [0, 0, 1]])
        M = A @ G  # normalized image -> texel coordinates
        maps = cv2.perspectiveTransform(xy, M)
        if horizon:  # rays that meet the plane behind the camera see the background
            w = xy[..., 0] * np.float32(G[2, 0]) + xy[..., 1] * np.float32(G[2, 1]) + np.float32(G[2, 2])
            maps[w <= 0] = -1e4
        img = cv2.remap(tex.img, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=int(round(bg)))
        img = img.astype(np.float32)
        if settings.shadow > 0:
            img *= shadow_factor(maps, tex, band, settings.shadow)

    if settings.gradient > 0:
        img *= _gain_map(camera.width, camera.height, float(settings.gradient), float(settings.gradient_angle_deg))
    if settings.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), settings.blur_px, borderType=cv2.BORDER_REPLICATE)
    if settings.noise_gray > 0:
        noise = rng.standard_normal(img.shape, dtype=np.float32)
        noise *= np.float32(settings.noise_gray)
        img += noise
    np.clip(img, 0.0, 255.0, out=img)
    img += 0.5
    return img.astype(np.uint8)
