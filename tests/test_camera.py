"""Camera model: OpenCV round trip over the whole image, and the distortion formula."""

import numpy as np
import pytest

from sensiservo.vision import Camera


def test_default_camera_fits_paper_desired_image():
    cam = Camera.Example()
    assert (cam.width, cam.height) == (1626, 1238)
    assert cam.fx == pytest.approx(8e-3 / 4.4e-6)
    corners = np.array([[-0.3188, -0.1846], [0.3608, -0.1958], [0.3689, 0.2189], [-0.3148, 0.2338]])  # Table II
    assert cam.in_image(cam.project(corners), margin=50).all()


def test_round_trip_over_whole_image_is_sub_nanopixel():
    cam = Camera.Example()
    u, v = np.meshgrid(np.arange(0, cam.width, 7.0), np.arange(0, cam.height, 7.0))
    uv = np.column_stack([u.ravel(), v.ravel()])
    err = np.linalg.norm(cam.project(cam.normalize(uv)) - uv, axis=1)
    assert err.max() < 1e-9, err.max()


def test_projection_matches_brown_formula(rng):
    """Independent: the Brown/OpenCV distortion polynomial written out."""
    cam = Camera(1500.0, 1510.0, 800.0, 600.0, 1600, 1200, (-0.2, 0.05, 1e-3, -2e-3, 0.01))
    k1, k2, p1, p2, k3 = cam.distortion
    x, y = rng.uniform(-0.5, 0.5, (2, 300))
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    np.testing.assert_allclose(cam.project(np.column_stack([x, y])), np.column_stack([1500 * xd + 800, 1510 * yd + 600]), atol=1e-9)


def test_project_3d_is_pinhole():
    cam = Camera(1000.0, 1000.0, 500.0, 400.0, 1000, 800)
    np.testing.assert_allclose(cam.project_3d([[0.1, -0.05, 0.5]]), [[700.0, 300.0]])
    with pytest.raises(ValueError):
        cam.project_3d([[0.1, 0.1, -0.5]])


@pytest.mark.parametrize(
    "kw",
    [dict(fx=-1.0), dict(width=0), dict(distortion=(0.1, 0.2)), dict(cx=np.nan), dict(distortion=(0, 0, 0, np.inf))],
)
def test_bad_camera_parameters_are_rejected(kw):
    base = dict(fx=1000.0, fy=1000.0, cx=500.0, cy=400.0, width=1000, height=800)
    base.update(kw)
    with pytest.raises(ValueError):
        Camera(**base)


def test_normalize_rejects_nonfinite():
    with pytest.raises(ValueError):
        Camera.Example().normalize([[np.nan, 1.0]])
