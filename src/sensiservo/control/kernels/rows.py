"""The feature formulas of the compiled steps, one scalar helper each, each naming its NumPy
twin (docs/control.md has the table and the test that holds each pair equal)."""

from __future__ import annotations

import math

from .jit import _jit
from .linalg import _wrap


@_jit
def _point_rows(x, y, iz, r):
    """Both rows of eq. (1) for the point ``(x, y)`` at inverse depth ``iz`` into ``r (2, 6)``.
    NumPy twin: ``features.point.point_rows``."""
    r[0, 0] = -iz
    r[0, 1] = 0.0
    r[0, 2] = x * iz
    r[0, 3] = x * y
    r[0, 4] = -(1.0 + x * x)
    r[0, 5] = y
    r[1, 0] = 0.0
    r[1, 1] = -iz
    r[1, 2] = y * iz
    r[1, 3] = 1.0 + y * y
    r[1, 4] = -x * y
    r[1, 5] = -x


@_jit
def _point_rotation_rates(x, y, w0, w1, w2):
    """``L_xw w`` for one point, eq. (23) (columns 4-6 of eq. 1). NumPy twin:
    ``control.proposed.L_xw`` (from ``features.point.point_rows``)."""
    return x * y * w0 - (1.0 + x * x) * w1 + y * w2, (1.0 + y * y) * w0 - x * y * w1 - x * w2


@_jit
def _xv_transpose(x, y, iz, ex, ey):
    """``L_xv^T [ex, ey]`` for one point, eq. (25) (rows ``[-iz, 0, x iz]``, ``[0, -iz, y iz]``).
    NumPy twin: ``control.proposed.L_xv``."""
    return -iz * ex, -iz * ey, iz * (x * ex + y * ey)


@_jit
def _lw_row(rho, c, s):
    """The first two entries of a row of eq. (19), ``[-rho cos, -rho sin, -1]``, from the line's
    ``rho`` and the cosine and sine of its angle (computed once per step: the area rows need
    them too). NumPy twin: ``control.proposed.L_lw``."""
    return -rho * c, -rho * s


@_jit
def _line_error(rho, theta, rho_d, theta_d, undirected, mu):
    """``(drho, dtheta)`` of a line against its desired value. ``undirected``: compared as
    image lines, modulo pi (NumPy twin: ``features.line_difference``); else directed lines,
    the angle error taken nearest ``mu``, the circular mean of all the lines' wrapped errors
    (NumPy twin: ``features.directed_line_difference``; :func:`_angle_mean` gives ``mu``)."""
    dth = _wrap(theta - theta_d)
    if undirected:
        if abs(dth) > 0.5 * math.pi:
            return rho + rho_d, _wrap(dth - math.pi)
        return rho - rho_d, dth
    return rho - rho_d, mu + _wrap(dth - mu)


@_jit
def _angle_error_cs(c, s, dc, ds):
    """``(sin, cos)`` of a line's directed angle error ``theta - theta*`` from the cosines and
    sines of both angles (the difference formulas: no trigonometric call). A term of
    :func:`_angle_mean`."""
    return s * dc - c * ds, c * dc + s * ds


@_jit
def _circular_mean(ss, cc, m):
    """The circular mean of ``m`` angles whose sines and cosines sum to ``ss``, ``cc``; 0 when
    they cancel. The end of :func:`_angle_mean`."""
    if math.sqrt(ss * ss + cc * cc) > 1e-12 * m:
        return math.atan2(ss, cc)
    return 0.0


@_jit
def _angle_mean(cs, dcs):
    """Circular mean of the directed angle errors of lines with angle cosines and sines ``cs``
    against desired ones ``dcs`` (``(m, 2)`` each): the error's sine and cosine come from the
    difference formulas, so no trigonometric call is made per line. NumPy twin:
    ``features.circular_mean`` of ``wrap(theta - theta*)``. (The compiled step sums the same
    terms inline, while it computes ``cs``.)"""
    ss = 0.0
    cc = 0.0
    for j in range(cs.shape[0]):
        es, ec = _angle_error_cs(cs[j, 0], cs[j, 1], dcs[j, 0], dcs[j, 1])
        ss += es
        cc += ec
    return _circular_mean(ss, cc, cs.shape[0])


@_jit
def _distance_row(x, y, iz, rho, c, s, iz0):
    """The distance ``d`` (eq. 13) of ``(x, y)`` (inverse depth ``iz``) to the line ``(rho,
    theta)`` (``c, s`` its cosine and sine, ``iz0`` its foot point's inverse depth) and the
    first five entries of its row, eq. (16) with the vz sign corrected and ``lambda_theta = 0``
    (the wz entry is exactly 0). NumPy twin: ``features.distance.distance_rows``."""
    kk = x * s - y * c
    aa = iz - iz0
    d = rho - x * c - y * s
    r2 = rho * iz0 - (x * c + y * s) * iz
    r3 = (1.0 + rho * rho) * s - x * y * c - (1.0 + y * y) * s - rho * c * kk
    r4 = -(1.0 + rho * rho) * c + (1.0 + x * x) * c + x * y * s - rho * s * kk
    return d, aa * c, aa * s, r2, r3, r4
