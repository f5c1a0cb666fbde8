"""Plane geometry of points and lines on the normalized image plane (z = 1).

A line is ``(rho, theta)`` with ``x cos(theta) + y sin(theta) = rho`` (paper eq. 2),
normalised so that ``rho >= 0`` and ``theta`` lies in ``(-pi, pi]``.

>>> import numpy as np
>>> rho, theta = line_through([-0.3, -0.2], [0.3, -0.2])   # a horizontal edge above the centre
>>> round(float(rho), 6), round(float(np.degrees(theta)), 6)
(0.2, -90.0)
>>> intersect((0.2, -np.pi / 2), (0.3, 0.0)).round(6).tolist()
[0.3, -0.2]
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .._jit import jit

__all__ = [
    "wrap_angle",
    "normalize_line",
    "line_through",
    "polygon_lines_directions",
    "intersect",
    "foot_point",
    "neighbour_points",
    "point_line_distance",
    "line_difference",
    "polygon_lines",
    "polygon_line_directions",
    "directed_lines",
    "directed_line_difference",
    "circular_mean",
    "line_angle_cs",
    "area_distances",
]


def wrap_angle(a: ArrayLike) -> np.ndarray:
    """Wrap angles (rad) to ``(-pi, pi]``.

    Used for every angle *error* (eq. 22 needs ``theta - theta*`` wrapped: the paper's
    line 4 sits at 179.45 deg, so a raw difference can be ~2 pi).

    >>> float(wrap_angle(3 * np.pi / 2)), float(wrap_angle(-np.pi))
    (-1.5707963267948966, 3.141592653589793)
    """
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi  # in [-pi, pi)
    return np.where(w == -np.pi, np.pi, w)


def normalize_line(rho: ArrayLike, theta: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Return the same line with ``rho >= 0`` and ``theta`` in ``(-pi, pi]``.

    ``(rho, theta)`` and ``(-rho, theta + pi)`` describe the same line (eq. 2).
    """
    rho = np.asarray(rho, dtype=float)
    theta = np.asarray(theta, dtype=float)
    neg = rho < 0
    return np.abs(rho), wrap_angle(np.where(neg, theta + np.pi, theta))


def line_through(p: ArrayLike, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The line ``(rho, theta)`` through two image points ``p`` and ``q`` (each ``(..., 2)``).

    The normal is perpendicular to ``q - p``; the result is normalised (``rho >= 0``).
    For a line through the origin (rho = 0) theta is defined up to pi; we return the
    normal direction obtained by rotating ``q - p`` by -90 degrees.

    Raises ``ValueError`` when the two points coincide.
    """
    p, q = np.broadcast_arrays(np.asarray(p, dtype=float), np.asarray(q, dtype=float))
    shape = p.shape[:-1]
    out = np.empty((int(np.prod(shape)), 2))
    # compiled: the sensor makes the four lines of every view (~50 us a view in NumPy)
    if not _lines_through(np.ascontiguousarray(p.reshape(-1, 2)), np.ascontiguousarray(q.reshape(-1, 2)), out, np.empty(len(out))):
        raise ValueError("line_through: the two points must be distinct and finite")
    out = out.reshape(shape + (2,))
    return out[..., 0], out[..., 1]


@jit
def _lines_through(P, Q, out, dirs):
    """:func:`line_through` pair by pair into ``out (K, 2)``, and into ``dirs (K,)`` +1, or -1
    where the normal was turned to make ``rho >= 0`` (:func:`polygon_line_directions`); False if
    a pair is not two distinct finite points."""
    for k in range(P.shape[0]):
        nx, ny = Q[k, 1] - P[k, 1], -(Q[k, 0] - P[k, 0])  # q - p turned by -90 deg
        norm = math.hypot(nx, ny)
        if norm == 0 or not math.isfinite(norm):
            return False
        nx, ny = nx / norm, ny / norm
        rho = P[k, 0] * nx + P[k, 1] * ny
        dirs[k] = 1.0
        if rho < 0:  # the normal pointing away from the origin: rho >= 0
            nx, ny = -nx, -ny
            dirs[k] = -1.0
        theta = math.atan2(ny, nx)
        out[k, 0] = abs(rho)
        out[k, 1] = math.pi if theta == -math.pi else theta  # (-pi, pi]: atan2(-0.0, -1) is -pi
    return True


def intersect(line1: ArrayLike, line2: ArrayLike) -> np.ndarray:
    """Intersection point ``(x, y)`` of two lines given as ``(rho, theta)`` (``(..., 2)``).

    Solves ``[c1 s1; c2 s2] [x y]^T = [rho1 rho2]^T``. Raises ``ValueError`` for parallel
    lines (no unique intersection).
    """
    l1 = np.asarray(line1, dtype=float)
    l2 = np.asarray(line2, dtype=float)
    r1, t1 = l1[..., 0], l1[..., 1]
    r2, t2 = l2[..., 0], l2[..., 1]
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    det = c1 * s2 - s1 * c2  # = sin(t2 - t1)
    if np.any(np.abs(det) < 1e-12):
        raise ValueError("intersect: lines are parallel (|sin(theta2 - theta1)| < 1e-12)")
    x = (r1 * s2 - r2 * s1) / det
    y = (c1 * r2 - c2 * r1) / det
    return np.stack([x, y], axis=-1)


def foot_point(rho: ArrayLike, theta: ArrayLike) -> np.ndarray:
    """Foot of the perpendicular from the origin to the line: ``P_1c0 = rho (cos, sin)`` (Fig. 1, eq. 3)."""
    rho = np.asarray(rho, dtype=float)
    theta = np.asarray(theta, dtype=float)
    return np.stack([rho * np.cos(theta), rho * np.sin(theta)], axis=-1)


def neighbour_points(rho: ArrayLike, theta: ArrayLike, dtheta: float) -> tuple[np.ndarray, np.ndarray]:
    """The two line points ``P_1c1``, ``P_1c2`` seen at polar angles ``theta +/- dtheta`` (eq. 5).

    Both lie on the line at polar radius ``rho1 = rho2 = rho / cos(dtheta)`` (eq. 6), i.e.
    at arc length ``+/- rho tan(dtheta)`` from the foot point. Requires ``0 < dtheta < pi/2``.
    """
    if not (0.0 < dtheta < np.pi / 2):
        raise ValueError(f"dtheta must lie in (0, pi/2), got {dtheta!r}")
    rho = np.asarray(rho, dtype=float)
    theta = np.asarray(theta, dtype=float)
    r1 = rho / np.cos(dtheta)
    p1 = np.stack([r1 * np.cos(theta + dtheta), r1 * np.sin(theta + dtheta)], axis=-1)
    p2 = np.stack([r1 * np.cos(theta - dtheta), r1 * np.sin(theta - dtheta)], axis=-1)
    return p1, p2


def point_line_distance(x: ArrayLike, y: ArrayLike, rho: ArrayLike, theta: ArrayLike) -> np.ndarray:
    """Signed distance ``d = rho - x cos(theta) - y sin(theta)`` (eq. 13).

    Positive when the point lies on the same side of the line as the image origin.
    """
    x, y, rho, theta = (np.asarray(a, dtype=float) for a in (x, y, rho, theta))
    return rho - x * np.cos(theta) - y * np.sin(theta)


def line_difference(lines: ArrayLike, reference: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``(drho, dtheta)`` of ``lines`` relative to ``reference`` (both ``(..., 2)``), comparing
    image lines as undirected: ``dtheta`` in ``(-pi/2, pi/2]``.

    With ``rho >= 0``, a line that crosses the image centre has its theta flipped by pi (its
    normal turns round). The same line is ``(-rho, theta + pi)``, so when the raw angle
    difference exceeds pi/2, ``reference`` is taken in that form: ``drho = rho + rho_ref`` and
    ``dtheta = wrap(theta - theta_ref - pi)``. The interaction matrices are invariant under
    this change of representation.

    >>> d = line_difference([0.002, 1.5585], [0.0116, -1.5832])   # crossed the centre
    >>> [round(float(a), 4) for a in d]
    [0.0136, 0.0001]
    """
    l = np.asarray(lines, dtype=float)
    r = np.asarray(reference, dtype=float)
    dth = wrap_angle(l[..., 1] - r[..., 1])
    flip = np.abs(dth) > np.pi / 2
    drho = np.where(flip, l[..., 0] + r[..., 0], l[..., 0] - r[..., 0])
    dth = np.where(flip, wrap_angle(dth - np.pi), dth)
    return drho, dth


def directed_lines(lines: ArrayLike, directions: ArrayLike) -> np.ndarray:
    """Lines ``(..., m, 2)`` (``rho >= 0``) in their *directed* form ``(rho_s, theta_d)``.

    A tracked line runs from corner ``j`` to corner ``j + 1``; its directed normal is that
    direction turned by -90 deg, ``n_d = (d_y, -d_x) / |d|``, and ``theta_d`` its angle in
    ``(-pi, pi]``. ``directions`` ``(..., m)`` is +1 where ``n_d`` is the ``rho >= 0`` normal
    and -1 where it is the opposite one; then the same line is ``(-rho, theta + pi)``, so
    ``rho_s`` is signed. Unlike ``(rho, theta)``, the directed form is continuous when the
    line crosses the image centre, and ``theta_d`` turns through the full circle with the
    camera. The interaction rows of eq. (11) are the same in both forms (docs/equations.md).

    >>> directed_lines([[0.2, np.pi / 2]], [-1]).round(6).tolist()
    [[-0.2, -1.570796]]
    """
    l = np.asarray(lines, dtype=float)
    sgn = np.asarray(directions, dtype=float)
    return np.stack([sgn * l[..., 0], np.where(sgn > 0, l[..., 1], wrap_angle(l[..., 1] + np.pi))], axis=-1)


def polygon_line_directions(corners: ArrayLike, lines: ArrayLike) -> np.ndarray:
    """The ``directions`` (+1/-1, see :func:`directed_lines`) of a closed polygon's lines
    ``(..., n, 2)`` (line ``j`` through corners ``j`` and ``j + 1``, ``rho >= 0``)."""
    c = np.asarray(corners, dtype=float)
    d = np.roll(c, -1, axis=-2) - c
    l = np.asarray(lines, dtype=float)
    # n_rho . n_d with n_d = (d_y, -d_x): the two normals are parallel, so this is +-|d|
    dot = np.cos(l[..., 1]) * d[..., 1] - np.sin(l[..., 1]) * d[..., 0]
    return np.where(dot >= 0, 1.0, -1.0)


def line_angle_cs(lines: ArrayLike) -> np.ndarray:
    """``(..., m, 2)``: ``cos(theta), sin(theta)`` of lines ``(..., m, 2)`` (what the compiled law
    reads of the desired lines, computed once per desired view rather than every step)."""
    t = np.asarray(lines, dtype=float)[..., 1]
    return np.stack([np.cos(t), np.sin(t)], axis=-1)


def circular_mean(angles: ArrayLike, axis: int = -1) -> np.ndarray:
    """Mean direction of angles (rad), ``atan2(sum sin, sum cos)``; 0 where they cancel.

    >>> float(np.degrees(circular_mean(np.radians([179.0, -179.0])))).__round__(6)
    180.0
    """
    a = np.asarray(angles, dtype=float)
    s, c = np.sin(a).sum(axis), np.cos(a).sum(axis)
    return np.where(np.hypot(s, c) > 1e-12 * a.shape[axis], np.arctan2(s, c), 0.0)


def directed_line_difference(lines: ArrayLike, reference: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``(drho, dtheta)`` of directed lines ``(..., m, 2)`` against directed ``reference``.

    ``drho = rho_s - rho_s*``; ``dtheta`` is each line's angle error taken nearest the
    circular mean of all the lines' wrapped errors: ``mu + wrap(wrap(theta_d - theta_d*) -
    mu)``. One rotation of the camera about its axis turns every line by the same angle, so
    the errors agree; near a half turn, wrapping to ``(-pi, pi]`` alone would split them
    between about +pi and -pi (noise decides), and the orientation law (22) would read two
    opposite rotations that cancel. Taken about the mean they all read the same half turn.
    The result can exceed pi in magnitude by the lines' spread about the mean.

    >>> d = directed_line_difference([[0.1, np.radians(-179.0)], [0.2, np.radians(179.0)]], [[0.1, 0.0], [0.2, 0.0]])
    >>> np.degrees(d[1]).round(6).tolist()
    [181.0, 179.0]
    """
    l = np.asarray(lines, dtype=float)
    r = np.asarray(reference, dtype=float)
    dth = wrap_angle(l[..., 1] - r[..., 1])
    mu = circular_mean(dth)
    return l[..., 0] - r[..., 0], np.expand_dims(mu, -1) + wrap_angle(dth - np.expand_dims(mu, -1))


def polygon_lines(corners: ArrayLike) -> np.ndarray:
    """Lines ``(rho, theta)`` of a closed polygon: line ``j`` through corners ``j`` and ``j + 1``.

    ``corners (..., n, 2)`` gives ``(..., n, 2)``, so N polygons are done in one call.
    """
    return polygon_lines_directions(corners)[0]


def polygon_lines_directions(corners: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """:func:`polygon_lines` and their :func:`polygon_line_directions` in one compiled pass:
    ``(..., n, 2)`` lines and ``(..., n)`` directions (+1 where the directed normal of corner
    ``j -> j + 1`` is the ``rho >= 0`` one, -1 where :func:`line_through` turned it)."""
    c = np.asarray(corners, dtype=float)
    nxt = np.roll(c, -1, axis=-2)
    out = np.empty(c.shape)
    dirs = np.empty(c.shape[:-1])
    if not _lines_through(np.ascontiguousarray(c.reshape(-1, 2)), np.ascontiguousarray(nxt.reshape(-1, 2)), out.reshape(-1, 2), dirs.reshape(-1)):
        raise ValueError("line_through: the two points must be distinct and finite")
    return out, dirs


def area_distances(points: np.ndarray, lines: np.ndarray, areas) -> tuple[np.ndarray, np.ndarray]:
    """The two distances ``(d1, d2)`` (eq. 13) of each area ``(point, line_a, line_b)`` (eq. 17),
    for ``points (..., n, 2)`` and ``lines (..., m, 2)``; each result ``(..., k)``."""
    a = np.asarray(areas, dtype=int).reshape(-1, 3)
    p, l1, l2 = points[..., a[:, 0], :], lines[..., a[:, 1], :], lines[..., a[:, 2], :]
    d1 = point_line_distance(p[..., 0], p[..., 1], l1[..., 0], l1[..., 1])
    d2 = point_line_distance(p[..., 0], p[..., 1], l2[..., 0], l2[..., 1])
    return d1, d2
