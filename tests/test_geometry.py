"""Plane-geometry helpers against direct constructions."""

import numpy as np
import pytest

from sensiservo.features import foot_point, intersect, line_through, neighbour_points, point_line_distance, wrap_angle


def test_wrap_angle_range_and_equivalence(rng):
    a = rng.uniform(-20, 20, 1000)
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert wrap_angle(-np.pi) == np.pi
    assert wrap_angle(np.radians(179.453) - np.radians(-179.0)) == pytest.approx(np.radians(-1.547))


def test_line_through_contains_both_points_and_is_normalised(rng):
    p, q = rng.uniform(-1, 1, (2, 500, 2))
    rho, theta = line_through(p, q)
    assert np.all(rho >= 0) and np.all(theta > -np.pi) and np.all(theta <= np.pi)
    for pt in (p, q):
        np.testing.assert_allclose(point_line_distance(pt[:, 0], pt[:, 1], rho, theta), 0, atol=1e-12)


def test_line_through_rejects_coincident_points():
    with pytest.raises(ValueError):
        line_through([0.1, 0.2], [0.1, 0.2])


def test_intersect_inverts_line_through(rng):
    a, b, c = rng.uniform(-1, 1, (3, 200, 2))
    X = intersect(np.stack(line_through(a, b), -1), np.stack(line_through(a, c), -1))
    np.testing.assert_allclose(X, a, atol=1e-9)
    with pytest.raises(ValueError):
        intersect((0.2, 0.3), (0.5, 0.3))


def test_paper_tables_are_consistent():
    """Table II corners lie on Table I lines (docs/errata.md#tables-units): line1 AB, line2 BC, line3 CD, line4 DA."""
    rho = np.array([0.1898, 0.3646, 0.2269, 0.3170])
    theta = np.radians([-90.94, -1.1153, 88.7526, 179.453])
    pts = np.array([[-0.3188, -0.1846], [0.3608, -0.1958], [0.3689, 0.2189], [-0.3148, 0.2338]])
    for j in range(4):
        for i in (j, (j + 1) % 4):
            assert abs(point_line_distance(*pts[i], rho[j], theta[j])) < 1e-3
    X = intersect(np.stack([rho, theta], -1), np.stack([np.roll(rho, 1), np.roll(theta, 1)], -1))
    np.testing.assert_allclose(X, pts, atol=1e-4)  # corner i = line i  x  line i-1


def test_foot_and_neighbour_points_geometry(rng):
    rho, theta = rng.uniform(0.05, 0.6, 100), rng.uniform(-np.pi, np.pi, 100)
    f = foot_point(rho, theta)
    np.testing.assert_allclose(np.hypot(*f.T), rho)
    for dth in (0.01, 0.3):
        p1, p2 = neighbour_points(rho, theta, dth)
        for p, sign in ((p1, 1), (p2, -1)):
            np.testing.assert_allclose(point_line_distance(p[:, 0], p[:, 1], rho, theta), 0, atol=1e-12)
            np.testing.assert_allclose(np.angle(np.exp(1j * (np.arctan2(p[:, 1], p[:, 0]) - theta))), sign * dth)
    with pytest.raises(ValueError):
        neighbour_points(0.2, 0.0, 0.0)
