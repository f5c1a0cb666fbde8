"""Fiducial markers: ArUco and AprilTag detection with sub-pixel corners (docs/vision.md#markers).

A marker is a square of ``n x n`` black and white cells inside a one-cell black border; its
corners in the printed order (top-left, top-right, bottom-right, bottom-left) fix its
orientation, which a plain rectangle cannot (it looks the same after a half turn).

Detection and decoding are OpenCV's (``cv2.aruco.ArucoDetector``). OpenCV's corners are not
sub-pixel accurate (docs/vision.md#markers measures them): with the default settings they sit
about half a pixel inside the marker. Here they only seed a line fit of the marker's four outer
edges (:func:`sensiservo.vision.refine.refine`: derivative-centroid edge points on profiles
across each edge, undistorted, a straight line per edge on the normalized plane, the corners
the intersections of adjacent lines), which is unbiased for any symmetric blur and follows the
lens distortion when the camera is given. Their corners then start :func:`_fit_pattern`, a
model image of the decoded pattern (every cell edge, blur, tone curve, lighting) fitted to
the pixels, which removes the lines' bias under blur and a tone curve and averages the noise
of small markers. Where the edge lines fail, the fit starts from OpenCV's corners and is the
evidence (contrast, residual); a decoded pattern that neither the edge lines nor the pattern
fit confirm is not a marker.

>>> import numpy as np, cv2
>>> img = np.full((240, 240), 255, np.uint8)
>>> img[40:200, 40:200] = cv2.aruco.generateImageMarker(dictionary("tag36h11"), 7, 160)
>>> [(m.family, m.id, m.corners_px.round(1).tolist()) for m in detect_markers(img, "tag36h11")]
[('tag36h11', 7, [[39.5, 39.5], [199.5, 39.5], [199.5, 199.5], [39.5, 199.5]])]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from .camera import Camera
from .gray import to_gray
from .quad import outward_normals
from .refine import PLAIN_EDGES, RefineParams, refine

__all__ = ["FAMILIES", "MarkerError", "Marker", "dictionary", "marker_count", "marker_cells", "detect_markers", "to_json_dict"]

# Family names (AprilTag's own names for its families, OpenCV's without the DICT_ prefix for ArUco's).
FAMILIES: dict[str, int] = {
    **{f"{n}x{n}_{k}": getattr(cv2.aruco, f"DICT_{n}X{n}_{k}") for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)},
    "aruco_original": cv2.aruco.DICT_ARUCO_ORIGINAL,
    "aruco_mip_36h12": cv2.aruco.DICT_ARUCO_MIP_36h12,
    "tag16h5": cv2.aruco.DICT_APRILTAG_16h5,
    "tag25h9": cv2.aruco.DICT_APRILTAG_25h9,
    "tag36h10": cv2.aruco.DICT_APRILTAG_36h10,
    "tag36h11": cv2.aruco.DICT_APRILTAG_36h11,
}


class MarkerError(ValueError):
    """A bad family name or marker id."""


@dataclass(frozen=True)
class Marker:
    """A detected marker: ``corners_px`` (4, 2) distorted pixels, top-left, top-right,
    bottom-right, bottom-left of the marker as printed (its outer black border)."""

    family: str
    id: int
    corners_px: np.ndarray


def _check_family(family: str) -> str:
    if family not in FAMILIES:
        raise MarkerError(f"unknown marker family {family!r}; choose from {', '.join(FAMILIES)}")
    return family


@lru_cache(maxsize=None)
def dictionary(family: str) -> cv2.aruco.Dictionary:
    """OpenCV's dictionary of ``family``; :class:`MarkerError` listing the families if unknown."""
    return cv2.aruco.getPredefinedDictionary(FAMILIES[_check_family(family)])


def marker_count(family: str) -> int:
    """Number of markers (ids 0 .. count-1) in ``family``."""
    return int(dictionary(family).bytesList.shape[0])


def marker_cells(family: str, marker_id: int) -> np.ndarray:
    """The marker's cells with its border, ``(n + 2, n + 2)`` bool, True = black, row 0 at the top.

    >>> c = marker_cells("4x4_50", 0)
    >>> c.shape, bool(c[0].all() and c[-1].all() and c[:, 0].all() and c[:, -1].all())   # 4 x 4 bits in a black border
    ((6, 6), True)
    """
    n = marker_count(family)
    if int(marker_id) != marker_id or not (0 <= marker_id < n):
        raise MarkerError(f"marker id {marker_id!r} is not in {family} (ids 0-{n - 1})")
    d = dictionary(family)
    side = d.markerSize + 2
    return cv2.aruco.generateImageMarker(d, int(marker_id), side, borderBits=1) < 128


@lru_cache(maxsize=None)
def _detector(family: str) -> cv2.aruco.ArucoDetector:
    p = cv2.aruco.DetectorParameters()
    # No OpenCV refinement: the edge-line and pattern fits below replace it (docs/vision.md#markers).
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    # A low-contrast blurred marker (a 25-40 grey-level step, blur 1-1.5 px) stays above the
    # adaptive threshold's offset of 4 (OpenCV's 7 loses its border), and windows from 3 px
    # (every 4 px up to 53) keep the small ones (docs/vision.md#markers: hard 72 % -> 92 % decoded).
    p.adaptiveThreshConstant = 4.0
    p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax, p.adaptiveThreshWinSizeStep = 3, 53, 4
    return cv2.aruco.ArucoDetector(dictionary(family), p)


def _refine_params(corners_px: np.ndarray, cells: int) -> RefineParams:
    """Profiles no longer than the border cell is wide: further in, the inner white cells would
    be taken for the edge's inside."""
    side = float(np.min(np.linalg.norm(corners_px - np.roll(corners_px, -1, axis=0), axis=1)))
    cell = side / cells
    W = float(np.clip(0.9 * cell, 2.0, 8.0))
    return RefineParams(profile_halfwidth_px=W, centroid_halfwidth_px=min(4.0, W / 2), corner_margin_px=min(12.0, cell), min_side_px=2.0 * cells, **PLAIN_EDGES)  # a plain step in its quiet zone


def _homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The 3 x 3 homography (``h33 = 1``) taking the 4 points ``src`` (4, 2) to ``dst`` (4, 2).

    >>> H = _homography(np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]]), np.array([[2.0, 1], [4, 1], [4, 3], [2, 3]]))
    >>> np.round(H, 12).tolist()
    [[2.0, 0.0, 2.0], [0.0, 2.0, 1.0], [0.0, 0.0, 1.0]]
    """
    A = np.zeros((8, 8))
    b = np.empty(8)
    for k, ((x, y), (u, v)) in enumerate(zip(np.asarray(src, float), np.asarray(dst, float))):
        A[2 * k] = (x, y, 1, 0, 0, 0, -u * x, -u * y)
        A[2 * k + 1] = (0, 0, 0, x, y, 1, -v * x, -v * y)
        b[2 * k], b[2 * k + 1] = u, v
    return np.append(np.linalg.solve(A, b), 1.0).reshape(3, 3)


def _apply_homography(H: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``H`` applied to the points ``(x, y)`` (arrays), element-wise (no BLAS call: on a
    loaded machine OpenBLAS's threads, woken for a (N, 3) product, cost more than the product)."""
    iz = 1.0 / (H[2, 0] * x + H[2, 1] * y + H[2, 2])
    return (H[0, 0] * x + H[0, 1] * y + H[0, 2]) * iz, (H[1, 0] * x + H[1, 1] * y + H[1, 2]) * iz


def _gram(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A^T A`` and ``A^T b`` by ``cv2.gemm`` (see :func:`_apply_homography` for why not NumPy's)."""
    return cv2.gemm(A, A, 1.0, None, 0.0, flags=cv2.GEMM_1_T), cv2.gemm(A, b[:, None], 1.0, None, 0.0, flags=cv2.GEMM_1_T).ravel()


@dataclass(frozen=True)
class PatternParams:
    """Tuning of :func:`_fit_pattern`."""

    outside_px: float = 3.0  # the fit's pixels reach this far outside the marker (at most half a cell: the quiet zone)
    max_sigma_px: float = 3.0  # the blur the model may take
    tone_degree: int = 2  # grey level = polynomial of this degree in the blurred white coverage (gamma)
    light_degree: int = 2  # ... whose coefficients are polynomials of this degree in (u, v) (gradient, vignetting)
    max_pixels: int = 12000  # a larger marker's plateau pixels are thinned to a lattice of about this many
    max_samples: int = 250000  # render samples (pixels x supersampling^2), at most
    max_iterations: int = 20
    step_tol_px: float = 0.005  # converged when no corner moves further in a step
    max_shift_cells: float = 1.0  # a corner moved further from its start (in cells): a wrong basin
    min_contrast_gray: float = 10.0  # fitted white - black level at the marker's centre, at least
    max_rms_ratio: float = 0.25  # residual rms / contrast, at most: the decoded pattern explains the image


@dataclass(frozen=True)
class PatternFit:
    """The result of :func:`_fit_pattern`: ``corners_xy`` (4, 2) on the normalized plane."""

    ok: bool
    why: str
    corners_xy: np.ndarray | None = None
    sigma_px: float = float("nan")  # the fitted blur
    contrast_gray: float = float("nan")
    rms_gray: float = float("nan")
    iterations: int = 0


def _fit_pattern(gray_f: np.ndarray, camera: Camera, corners_px: np.ndarray, cells: np.ndarray, p: PatternParams = PatternParams()) -> PatternFit:
    """The marker's corners from its whole pattern: a model image of the decoded marker fitted
    to ``gray_f`` by Levenberg-Marquardt from the corners ``corners_px`` (distorted px, printed
    order, within ~2 px).

    Why: the edge-line fit (:func:`sensiservo.vision.refine.refine`) uses only the outer edges,
    each profile only as far as the border cell is wide; under blur (1-1.5 px on a 5 px cell),
    a tone curve (gamma: the blurred step is no longer symmetric, its derivative centroid moves
    towards the dark or bright side, up to 0.6 px at the corners) and noise, its corners were
    the worst of docs/vision.md's synthetic photographs. The model has every edge of every cell:

    - the marker plane, in cells ``[0, n]^2`` (``cells``: True = black, border included), maps
      to the normalized image plane by the homography of the 4 corners (exact under perspective;
      the pixels are undistorted by ``camera``, so the lens is followed);
    - (the grid is the printed one: uniform cells. A marker image whose side is not a multiple
      of its cells has cells of unequal width, OpenCV rounding them to whole pixels; printed
      as it is, its corners come out up to ~0.9 of its pixels off: docs/vision.md#markers)
    - each pixel's white coverage ``C`` is the pattern (bilinear texels, edges on texel
      boundaries: a ramp symmetric about the true edge) averaged over supersamples of the pixel,
      then blurred by a Gaussian of fitted ``sigma`` (the optics);
    - the grey level is a polynomial in ``C`` (degree ``tone_degree``: the tone curve) whose
      coefficients are polynomials in the pixel position (``light_degree``: lighting gradient,
      vignetting); being linear, they are solved for at each step (variable projection).

    The unknowns are the 4 corners and ``sigma``; the Jacobian is by forward differences of the
    residual (each re-solving the grey levels: the Jacobian of the projected problem), and a
    step is taken only if it lowers the residual. ``ok`` False (with ``why``) when it does not converge, a
    corner moves more than ``max_shift_cells``, the fitted contrast is below
    ``min_contrast_gray`` or the residual above ``max_rms_ratio`` of it: the image is not this
    pattern there.
    """
    n = cells.shape[0]
    f = 0.5 * (camera.fx + camera.fy)
    c_px = np.asarray(corners_px, dtype=float).reshape(4, 2)
    side = float(np.min(np.linalg.norm(c_px - np.roll(c_px, -1, axis=0), axis=1)))
    cell_px = side / n
    out_px = min(p.outside_px, 0.5 * cell_px)
    halo = int(math.ceil(3 * p.max_sigma_px)) + 1  # rendered round the fitted pixels, for the blur
    h_img, w_img = gray_f.shape
    lo = np.maximum(np.floor(c_px.min(axis=0) - out_px - halo).astype(int), 0)
    hi = np.minimum(np.ceil(c_px.max(axis=0) + out_px + halo).astype(int) + 1, [w_img, h_img])
    w, h = (int(v) for v in hi - lo)
    S = int(np.clip(math.floor(math.sqrt(p.max_samples / (w * h))), 1, 4))  # supersampling per axis
    # the fitted pixels: within the marker grown by out_px (from the start; fixed, so the cost is smooth)
    U, V = np.meshgrid(np.arange(lo[0], hi[0], dtype=float), np.arange(lo[1], hi[1], dtype=float))
    centre = c_px.mean(axis=0)
    mask = np.ones((h, w), dtype=bool)
    for a, nrm in zip(c_px, outward_normals(c_px)):
        mask &= (U - a[0]) * nrm[0] + (V - a[1]) * nrm[1] <= out_px
    # the supersamples of the rendered window, undistorted once
    su = lo[0] + (np.arange(w * S) + 0.5) / S - 0.5
    sv = lo[1] + (np.arange(h * S) + 0.5) / S - 0.5
    SU, SV = np.meshgrid(su, sv)
    sxy = camera.normalize(np.column_stack([SU.ravel(), SV.ravel()]))
    sx, sy = sxy[:, 0].copy(), sxy[:, 1].copy()
    K = max(2, int(round(cell_px * S)))  # texels per cell: a texel ~ a supersample
    white = np.pad(~cells, 1, constant_values=True).astype(np.float32)  # one cell of quiet zone round it
    T = np.kron(white, np.ones((K, K), np.float32))
    square = np.array([[0.0, 0.0], [n, 0.0], [n, n], [0.0, n]])
    ks = 2 * halo + 1

    def render(q: np.ndarray, sigma: float) -> np.ndarray:
        """The blurred white coverage of the rendered window for corners ``q`` (normalized x f)."""
        X, Y = _apply_homography(_homography(q / f, square), sx, sy)
        mx = ((X + 1.0) * K - 0.5).astype(np.float32).reshape(h * S, w * S)
        my = ((Y + 1.0) * K - 0.5).astype(np.float32).reshape(h * S, w * S)
        C = cv2.remap(T, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if S > 1:
            C = C.reshape(h, S, w, S).mean(axis=(1, 3))
        return cv2.GaussianBlur(C, (ks, ks), sigma, borderType=cv2.BORDER_REPLICATE)

    q0 = camera.normalize(c_px) * f
    k = int(math.ceil(math.sqrt(mask.sum() / p.max_pixels)))
    if k > 1:
        # a large marker: its pixels on a plateau (no edge within ~3 px at the start) only
        # tell the grey levels: thinned to a lattice; those near an edge are all kept
        gy, gx = np.gradient(render(q0, 1.0))
        mask &= (np.hypot(gx, gy) > 0.01) | (((U.astype(int) + 3 * V.astype(int)) % (k * k)) == 0)
    npx = int(mask.sum())
    if npx < 50:
        return PatternFit(False, "too few pixels")
    obs = np.ascontiguousarray(gray_f[lo[1] : hi[1], lo[0] : hi[0]][mask], dtype=np.float64)
    du, dv = (U[mask] - centre[0]) / side, (V[mask] - centre[1]) / side
    light = [du**i * dv**j for d in range(p.light_degree + 1) for i, j in ((d - j, j) for j in range(d + 1))]
    nl = len(light)

    def tone(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual of the best grey levels for coverage ``C`` (fitted pixels), and their
        coefficients (``coef[e * nl + i]``: of ``C**e`` times the i-th lighting monomial)."""
        Cm = C[mask].astype(np.float64)
        B = np.column_stack([t * Cm**e for e in range(p.tone_degree + 1) for t in light])
        BtB, Bty = _gram(B, obs)
        coef = np.linalg.solve(BtB + 1e-9 * np.trace(BtB) / len(BtB) * np.eye(len(BtB)), Bty)
        return obs - cv2.gemm(B, coef[:, None], 1.0, None, 0.0).ravel(), coef

    theta = np.append(q0.ravel(), 1.0)  # corners (normalized x f: ~px) and sigma
    C = render(q0, theta[8])
    r, coef = tone(C)
    cost = float(np.sum(r * r))
    lam = 1e-3
    converged = False
    it = 0
    for it in range(1, p.max_iterations + 1):
        q = theta[:8].reshape(4, 2)
        # forward differences: each re-solves the grey levels, so the Jacobian is that of the
        # projected residual (variable projection; the lighting polynomial can mimic part of
        # an edge's move, which a Jacobian of the model alone would count as a move)
        J = np.zeros((npx, 9))
        hstep = 0.02
        for j in range(9):
            t2 = theta.copy()
            t2[j] += hstep
            J[:, j] = (r - tone(render(t2[:8].reshape(4, 2), t2[8]))[0]) / hstep  # d(model)/d(theta) = -d(r)/d(theta)
        JtJ, Jtr = _gram(J, r)
        while True:
            delta = np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), Jtr)
            t2 = theta + delta
            t2[8] = float(np.clip(t2[8], 0.05, p.max_sigma_px))
            C2 = render(t2[:8].reshape(4, 2), t2[8])
            r2, coef2 = tone(C2)
            cost2 = float(np.sum(r2 * r2))
            if cost2 <= cost:
                theta, r, coef, cost = t2, r2, coef2, cost2
                lam = max(lam / 10, 1e-7)
                break
            lam *= 10
            if lam > 1e4:
                break
        if lam > 1e4 or np.abs(delta[:8]).max() < p.step_tol_px:
            converged = True  # a step too small to matter, or none that lowers the cost: a minimum
            break
    corners_xy = theta[:8].reshape(4, 2) / f
    contrast = float(sum(coef[e * nl] for e in range(1, p.tone_degree + 1)))  # white - black at the centre
    rms = math.sqrt(cost / npx)
    res = PatternFit(True, "", corners_xy, float(theta[8]), contrast, rms, it)
    shift = float(np.max(np.linalg.norm(camera.project(corners_xy) - c_px, axis=1)))
    if not converged:
        return replace(res, ok=False, why="no convergence")
    if shift > p.max_shift_cells * cell_px:
        return replace(res, ok=False, why=f"a corner moved {shift:.1f} px")
    if not contrast >= p.min_contrast_gray:
        return replace(res, ok=False, why=f"contrast {contrast:.1f} < {p.min_contrast_gray}")
    if rms > p.max_rms_ratio * contrast:
        return replace(res, ok=False, why=f"residual {rms:.1f} > {p.max_rms_ratio} x contrast {contrast:.1f}")
    return res


# Below this fitted blur the edge lines' corners are kept: a sharp step stays where it is under
# any tone curve (the lines' bias needs blur), and the pattern model (texel ramps, a cost
# piecewise linear in the corners) has its weakest minimum there.
_SHARP_SIGMA_PX = 0.5


def detect_markers(image: np.ndarray, family: str = "tag36h11", camera: Camera | None = None) -> list[Marker]:
    """The markers of ``family`` in ``image`` (grey, BGR or BGRA uint8), sorted by id.

    ``camera``: its distortion is followed by the edge fit (edges are straight on the
    normalized plane, not in the image); None: a distortion-free camera of the image's size.
    """
    gray = to_gray(image)
    det = _detector(_check_family(family))
    cam = camera or Camera(1000.0, 1000.0, (gray.shape[1] - 1) / 2, (gray.shape[0] - 1) / 2, gray.shape[1], gray.shape[0])
    if (cam.width, cam.height) != (gray.shape[1], gray.shape[0]):
        raise ValueError(f"detect_markers: the image is {gray.shape[1]}x{gray.shape[0]} px but the camera is {cam.width}x{cam.height}")
    corners, ids, _ = det.detectMarkers(gray)
    if ids is None:
        return []
    gray_f = gray.astype(np.float32)
    cells = dictionary(family).markerSize + 2
    out = []
    for c, i in zip(corners, ids.ravel()):
        c0 = np.asarray(c, dtype=float).reshape(4, 2)
        r = refine(gray_f, cam, c0, _refine_params(c0, cells), ransac=True)
        # the pattern fit from the edge lines' corners, or where they failed (low contrast under
        # blur: too few profiles show the edge) from OpenCV's (up to ~1 cell off)
        fit = _fit_pattern(gray_f, cam, cam.project(r.corners_xy) if r.ok else c0, marker_cells(family, int(i)))
        if fit.ok and not (r.ok and fit.sigma_px < _SHARP_SIGMA_PX):
            out.append(Marker(family, int(i), cam.project(fit.corners_xy)))
        elif r.ok:
            out.append(Marker(family, int(i), cam.project(r.corners_xy)))
    return sorted(out, key=lambda m: m.id)


def to_json_dict(markers: list[Marker]) -> dict:
    """The ``sensiservo markers --json`` contract: ``{"markers": [{"family", "id", "corners_px"}]}``."""
    return {"markers": [{"family": m.family, "id": m.id, "corners_px": np.asarray(m.corners_px, float).round(3).tolist()} for m in markers]}
