"""Compiled inner loops of the edge refinement (:mod:`.refine`): the analysis of the normal
intensity profiles, the robust line fit, and the camera's distortion model for many points.

Each function computes what its NumPy twin in :mod:`.refine` or :mod:`.camera` computes
(``profile_edges`` <-> ``refine._edge_offsets_reference``, ``robust_line`` <->
``refine._robust_line_reference``, ``distort`` / ``undistort`` <-> OpenCV's
``projectPoints`` / ``undistortPoints``), as scalar loops compiled by numba. The NumPy
versions spend their time in call overhead on arrays of a few hundred elements (a frame of
the closed loop makes ~12 profile analyses and line fits, each ~20 NumPy calls per Tukey
iteration); here one call does a side. They agree with the twins to rounding: the sums run
in a different order (float64 accumulators here, NumPy's pairwise float32 sums there), so an
edge position differs by ~1e-6 px (``tests/test_vision_kernels.py``).

Without numba (or with ``SENSISERVO_NO_JIT=1``) :data:`JIT` is False and the refinement uses
the NumPy twins (these loops as plain Python would be ~100x slower than NumPy).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["JIT", "profile_edges", "robust_line", "distort", "undistort"]

from .._jit import JIT
from .._jit import jit as _jit


@_jit
def profile_maps(uv, nv, t, X, Y, inside, w, h):  # pragma: no cover - compiled
    """The sample positions of the normal profiles, ``X[i] = uv[i, 0] + t * nv[i, 0]`` (and
    ``Y``; float32, as NumPy computes them), for ``cv2.remap``; ``inside``: profile ``i`` lies
    wholly in the ``w`` x ``h`` image (a profile is a segment: its extremes are its ends)."""
    n = uv.shape[0]
    m = t.shape[0]
    for i in range(n):
        u, v, nu, nvv = uv[i, 0], uv[i, 1], nv[i, 0], nv[i, 1]
        for j in range(m):
            X[i, j] = u + t[j] * nu
            Y[i, j] = v + t[j] * nvv
        xa, xb, ya, yb = X[i, 0], X[i, m - 1], Y[i, 0], Y[i, m - 1]
        inside[i] = min(xa, xb) >= 0 and min(ya, yb) >= 0 and max(xa, xb) <= w - 1 and max(ya, yb) <= h - 1


@_jit
def profile_edges(prof, inside, tm, dt, R, min_contrast, local_px, thin_gap, e_out, con_out, valid_out, lo_out, hi_out):  # pragma: no cover - compiled
    """Sub-pixel edge on every normal profile: row ``i`` of ``prof`` holds float32 grey levels
    sampled every ``dt`` px along the normal (``tm``: the positions of the mid points, where
    the derivative is taken); ``inside``: it lies wholly in the image.

    Per profile: the derivative's peak (at least ``R`` from the profile's ends), then the centroid of the derivative above 10 % of the
    peak within ``R`` px of the current estimate (4 times); the mean grey levels beyond ``R``
    px on either side (``lo_out`` inside, ``hi_out`` outside, 0 when none); the contrast
    (``hi - lo``, or with ``local_px > 0`` the brightest level 0.5..local_px px outside minus
    the mean 0.5..local_px px inside; 0 when undefined; with ``thin_gap`` and ``local_px > 0``
    at least the rise over the peak's lobe, the run of samples round the peak above 10 % of
    it, where a falling step of that size follows the lobe within ``local_px``: a thin light
    gap, blurred, cut short by something darker beyond; ``RefineParams.thin_gap_contrast``);
    ``valid_out``: ``inside``, both sides sampled, contrast >= ``min_contrast`` and a rising
    edge.
    The arithmetic of ``refine._analyse_profiles`` (float32 derivative and centroid) up to the
    order of the sums, which run in float64 here."""
    n, m = prof.shape
    md = m - 1
    d = np.empty(md, np.float32)
    pm = np.empty(md, np.float32)
    cum = np.empty(md + 1)  # cum[j] = sum of pm[:j]
    dt32 = np.float32(dt)
    R32 = np.float32(R)
    tenth = np.float32(0.1)
    half = np.float32(0.5)
    tm0 = np.float64(tm[0])
    # the peak is sought where its window fits in the profile (a stronger step further out,
    # e.g. dark clutter's far side, is no edge of this side's)
    t_lo, t_hi = tm[0] + R32, tm[md - 1] - R32
    for i in range(n):
        row = prof[i]
        k = 0
        dmax = np.float32(-np.inf)
        cum[0] = 0.0
        for j in range(md):
            dj = np.float32(row[j + 1] - row[j]) / dt32
            d[j] = dj
            pj = half * np.float32(row[j + 1] + row[j])
            pm[j] = pj
            cum[j + 1] = cum[j] + pj
            if dj > dmax and tm[j] >= t_lo and tm[j] <= t_hi:
                dmax = dj
                k = j
        thr = tenth * dmax
        e = tm[k]
        for _ in range(4):
            # the window |tm - e| <= R, widened by a sample each way, then tested exactly
            j0 = max(int(math.floor((np.float64(e) - R - tm0) / dt)) - 1, 0)
            j1 = min(int(math.ceil((np.float64(e) + R - tm0) / dt)) + 2, md)
            s = 0.0
            sw = 0.0
            for j in range(j0, j1):
                if abs(tm[j] - e) <= R32:
                    b = d[j] - thr
                    if b > 0:
                        s += b
                        sw += b * tm[j]
            if s > 0:
                e = np.float32(np.float32(sw) / np.float32(s))
        ef = np.float64(e)
        # tm rises: the samples below ef - R are a prefix, those above ef + R a suffix
        a = min(max(int(math.floor((ef - R - tm0) / dt)) - 1, 0), md)
        while a < md and np.float64(tm[a]) < ef - R:
            a += 1
        while a > 0 and np.float64(tm[a - 1]) >= ef - R:
            a -= 1
        b = min(max(int(math.ceil((ef + R - tm0) / dt)) + 1, 0), md)
        while b > 0 and np.float64(tm[b - 1]) > ef + R:
            b -= 1
        while b < md and np.float64(tm[b]) <= ef + R:
            b += 1
        n_lo, n_hi = a, md - b
        mean_lo = cum[a] / n_lo if n_lo > 0 else np.nan
        mean_hi = (cum[md] - cum[b]) / n_hi if n_hi > 0 else np.nan
        if local_px > 0:
            j0 = max(int(math.floor((ef - local_px - tm0) / dt)) - 1, 0)
            j1 = min(int(math.ceil((ef + local_px - tm0) / dt)) + 2, md)
            n_in = 0
            s_in = 0.0
            hi_lvl = -np.inf
            for j in range(j0, j1):
                rel = np.float64(tm[j]) - ef
                if rel >= 0.5 and rel <= local_px:
                    if pm[j] > hi_lvl:
                        hi_lvl = pm[j]
                elif rel <= -0.5 and rel >= -local_px:
                    n_in += 1
                    s_in += pm[j]
            con = hi_lvl - s_in / n_in if (n_in > 0 and hi_lvl > -np.inf) else np.nan
        else:
            con = mean_hi - mean_lo
        if thin_gap and local_px > 0:
            l0 = k
            while l0 > 0 and d[l0 - 1] > thr:
                l0 -= 1
            l1 = k + 1
            while l1 < md and d[l1] > thr:
                l1 += 1
            gap = False
            for j in range(l1, min(l1 + int(local_px / dt) + 1, md)):
                if d[j] < -thr:
                    gap = True
                    break
            rise = np.float64(row[l1]) - np.float64(row[l0])
            if gap and not (con >= rise):  # (also where ``con`` is undefined)
                con = rise
        e_out[i] = ef
        valid_out[i] = inside[i] and n_lo > 0 and n_hi > 0 and con >= min_contrast and dmax > 0
        con_out[i] = 0.0 if np.isnan(con) else con
        lo_out[i] = 0.0 if np.isnan(mean_lo) else mean_lo
        hi_out[i] = 0.0 if np.isnan(mean_hi) else mean_hi


@_jit
def _median_abs_pos(r, w):  # pragma: no cover - compiled
    """Median of ``|r|`` where ``w > 0`` (``refine._median`` of ``np.abs(r[w > 0])``)."""
    k = 0
    for i in range(r.shape[0]):
        if w[i] > 0:
            k += 1
    a = np.empty(k)
    k = 0
    for i in range(r.shape[0]):
        if w[i] > 0:
            a[k] = abs(r[i])
            k += 1
    if k == 0:
        return np.nan
    return np.median(a)


@_jit
def robust_line(pts, n0x, n0y, c0, f, hyp_i, hyp_j, gate, n_out, r_out, inl_out):  # pragma: no cover - compiled
    """Tukey-weighted total least squares line ``n . p = c`` through ``pts`` ((m, 2), the
    normalized plane), ``n`` oriented like ``(n0x, n0y)``: ``refine._robust_line_reference``
    in loops. The start: the best two-point hypothesis ``(pts[hyp_i[k]], pts[hyp_j[k]])``
    (most points within 1 px), or ``n0 . p = c0`` when there are none; then the points within
    ``gate`` px of it.

    Returns ``c`` (``n_out``: the normal, ``r_out``: residuals in px, ``inl_out``: the
    inliers), or NaN when fewer than 8 points carry weight (no line)."""
    m = pts.shape[0]
    nx, ny, c = n0x, n0y, c0
    if hyp_i.shape[0] > 0:
        best = -1
        for k in range(hyp_i.shape[0]):
            a, b = hyp_i[k], hyp_j[k]
            dx = pts[b, 0] - pts[a, 0]
            dy = pts[b, 1] - pts[a, 1]
            hx, hy = dy, -dx
            nrm = max(math.sqrt(hx * hx + hy * hy), 1e-15)
            hx /= nrm
            hy /= nrm
            hc = hx * pts[a, 0] + hy * pts[a, 1]
            score = 0
            for q in range(m):
                if abs(pts[q, 0] * hx + pts[q, 1] * hy - hc) * f < 1.0:
                    score += 1
            if score > best:
                best = score
                if hx * n0x + hy * n0y >= 0:
                    nx, ny, c = hx, hy, hc
                else:
                    nx, ny, c = -hx, -hy, -hc
    w = np.empty(m)
    sw = 0.0
    for q in range(m):
        r_out[q] = (pts[q, 0] * nx + pts[q, 1] * ny - c) * f
        w[q] = 1.0 if abs(r_out[q]) < gate else 0.0
        sw += w[q]
    if sw < 8:
        return np.nan
    scale = 0.05
    for _ in range(5):
        sw = 0.0
        sx = 0.0
        sy = 0.0
        for q in range(m):
            sw += w[q]
            sx += w[q] * pts[q, 0]
            sy += w[q] * pts[q, 1]
        mx, my = sx / sw, sy / sw
        sxx = 0.0
        syy = 0.0
        sxy = 0.0
        for q in range(m):
            dx, dy = pts[q, 0] - mx, pts[q, 1] - my
            sxx += w[q] * (dx * dx)
            syy += w[q] * (dy * dy)
            sxy += w[q] * (dx * dy)
        # normal = eigenvector of the smallest eigenvalue of [[sxx, sxy], [sxy, syy]]
        phi = 0.5 * math.atan2(2 * sxy, sxx - syy)
        nx, ny = -math.sin(phi), math.cos(phi)
        if nx * n0x + ny * n0y < 0:
            nx, ny = -nx, -ny
        c = nx * mx + ny * my
        for q in range(m):
            r_out[q] = (pts[q, 0] * nx + pts[q, 1] * ny - c) * f
        scale = max(1.4826 * _median_abs_pos(r_out, w), 0.05)
        sw = 0.0
        for q in range(m):
            u = r_out[q] / (4.685 * scale)
            w[q] = (1 - u * u) ** 2 if abs(u) < 1 else 0.0
            sw += w[q]
        if sw < 8:
            return np.nan
    gate = max(3 * scale, 0.3)
    for q in range(m):
        inl_out[q] = abs(r_out[q]) < gate
    n_out[0] = nx
    n_out[1] = ny
    return c


@_jit
def distort(xy, fx, fy, cx, cy, k1, k2, p1, p2, k3, out):  # pragma: no cover - compiled
    """Normalized ``xy`` (N, 2) -> distorted pixels ``out``: the Brown model of
    ``camera.Camera`` as OpenCV's ``projectPoints`` evaluates it."""
    for i in range(xy.shape[0]):
        x, y = xy[i, 0], xy[i, 1]
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        cdist = 1 + k1 * r2 + k2 * r4 + k3 * r6
        a1 = 2 * x * y
        a2 = r2 + 2 * x * x
        a3 = r2 + 2 * y * y
        xd = x * cdist + p1 * a1 + p2 * a2
        yd = y * cdist + p1 * a3 + p2 * a1
        out[i, 0] = xd * fx + cx
        out[i, 1] = yd * fy + cy


@_jit
def undistort(uv, fx, fy, cx, cy, k1, k2, p1, p2, k3, max_iter, eps_px, out):  # pragma: no cover - compiled
    """Distorted pixels ``uv`` (N, 2) -> normalized ``out``: OpenCV's ``undistortPoints``
    fixed-point iteration, stopped when the reprojection error is below ``eps_px`` or after
    ``max_iter`` steps (``camera._UNDISTORT_CRITERIA``)."""
    ifx, ify = 1.0 / fx, 1.0 / fy
    for i in range(uv.shape[0]):
        u, v = uv[i, 0], uv[i, 1]
        x0 = (u - cx) * ifx
        y0 = (v - cy) * ify
        x, y = x0, y0
        error = np.inf
        for _ in range(max_iter):
            if error < eps_px:
                break
            r2 = x * x + y * y
            icdist = 1.0 / (1 + ((k3 * r2 + k2) * r2 + k1) * r2)
            if icdist < 0:
                x, y = x0, y0
                break
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x = (x0 - dx) * icdist
            y = (y0 - dy) * icdist
            r2 = x * x + y * y
            r4 = r2 * r2
            r6 = r4 * r2
            cdist = 1 + k1 * r2 + k2 * r4 + k3 * r6
            xd = x * cdist + p1 * (2 * x * y) + p2 * (r2 + 2 * x * x)
            yd = y * cdist + p1 * (r2 + 2 * y * y) + p2 * (2 * x * y)
            error = math.sqrt((xd * fx + cx - u) ** 2 + (yd * fy + cy - v) ** 2)
        out[i, 0] = x
        out[i, 1] = y


@_jit
def side_profiles(ax, ay, bx, by, nx, ny, step, s, fx, fy, cx, cy, k1, k2, p1, p2, k3, uv_out, nv_out):  # pragma: no cover - compiled
    """Where the profiles of a side cross it and which way they run, in the distorted image:
    for each ``s``, the point ``p = a + s (b - a)`` of the side (normalized plane) as a pixel
    ``uv_out``, and the unit pixel direction ``nv_out`` from it to ``p + step * n`` (``n`` the
    side's outward normal, ``step`` about a pixel): ``refine``'s NumPy path, point for point."""
    tmp = np.empty((2, 2))
    px = np.empty((2, 2))
    for i in range(s.shape[0]):
        qx = ax + s[i] * (bx - ax)
        qy = ay + s[i] * (by - ay)
        tmp[0, 0], tmp[0, 1] = qx, qy
        tmp[1, 0], tmp[1, 1] = qx + nx * step, qy + ny * step
        distort(tmp, fx, fy, cx, cy, k1, k2, p1, p2, k3, px)
        dx, dy = px[1, 0] - px[0, 0], px[1, 1] - px[0, 1]
        nrm = math.sqrt(dx * dx + dy * dy)
        uv_out[i, 0], uv_out[i, 1] = px[0, 0], px[0, 1]
        nv_out[i, 0], nv_out[i, 1] = dx / nrm, dy / nrm


@_jit
def edge_points(uv, nv, e, valid, max_abs_e, fx, fy, cx, cy, k1, k2, p1, p2, k3, max_iter, eps_px, good_out, xy_out):  # pragma: no cover - compiled
    """The edge points of a side: ``good_out`` = ``valid`` and ``|e| <= max_abs_e``; for those,
    ``uv + e nv`` undistorted (:func:`undistort`) into the first rows of ``xy_out``. Returns
    their number."""
    k = 0
    one = np.empty((1, 2))
    res = np.empty((1, 2))
    for i in range(uv.shape[0]):
        g = valid[i] and abs(e[i]) <= max_abs_e
        good_out[i] = g
        if g:
            one[0, 0] = uv[i, 0] + e[i] * nv[i, 0]
            one[0, 1] = uv[i, 1] + e[i] * nv[i, 1]
            undistort(one, fx, fy, cx, cy, k1, k2, p1, p2, k3, max_iter, eps_px, res)
            xy_out[k, 0], xy_out[k, 1] = res[0, 0], res[0, 1]
            k += 1
    return k
