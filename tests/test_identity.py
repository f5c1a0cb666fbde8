"""Corner identity from the target's geometry (vision.identity.label_shift) on rendered images of
the board turned about the optical axis, checked against the true projection of its labelled
corners (RectangleTarget.corners: A B C D with AB the 327.5 mm side), and in the closed loop.

The rule: AB is a long side (the labels up to a half turn); the previous frame keeps them; with
no previous frame the reference (desired) view picks the smaller rotation from it.
"""

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.control import PartiallyDecoupledIBVS
from sensiservo.sim import RectangleTarget, run_loop
from sensiservo.sim.image_sensor import ImageSensor
from sensiservo.sim.movers import IdealMover
from sensiservo.sim.render import RenderSettings, render
from sensiservo.vision import Camera
from sensiservo.vision.extract import extract, track

CAM = Camera.Example()
TARGET = RectangleTarget()
T_VIEW = SE3.Trans(0.01, -0.005, -0.8)  # 800 mm: every corner in view at any turn about the axis
SETTINGS = RenderSettings(noise_gray=1.0)


def truth_px(T):
    return CAM.project(TARGET.features(T).points)


def label_roll(ex, T):
    """The cyclic shift k with measured corner i = true corner i + k (None: no shift within 0.5 px)."""
    t = truth_px(T)
    for k in range(4):
        if np.abs(ex.corners_px - np.roll(t, -k, axis=0)).max() < 0.5:
            return k
    return None


REFERENCE = TARGET.features(T_VIEW)  # the desired view: the board upright


@pytest.mark.parametrize("deg", [-179.0, -135.0, -100.0, -89.0, -60.0, -46.0, -30.0, 0.0, 30.0, 46.0, 60.0, 89.0, 100.0, 135.0, 180.0])
def test_labels_from_the_long_side_and_the_reference_view(deg):
    """Turned by deg about the optical axis: with the upright reference the labels are the true
    ones up to 90 deg, and a half turn off beyond (the smaller rotation from the reference: a
    plain rectangle cannot tell more); AB is a long side at every angle, which the old rule
    ('A = top-left in the image') broke between 45 and 135 deg."""
    T = T_VIEW * SE3.Rz(np.radians(deg))
    img = render(TARGET, T, CAM, SETTINGS, np.random.default_rng(int(deg) + 400))
    ex = extract(img, CAM, reference=REFERENCE)
    assert ex.found, ex.reason
    assert label_roll(ex, T) == (0 if abs(deg) < 90 else 2), deg


def test_tracking_keeps_the_labels_all_the_way_round():
    """Turned in 15 deg steps over the whole circle, each frame with the previous one: the labels
    stay the true ones, through 90 and 180 deg (no reference needed)."""
    prev = None
    for k, deg in enumerate(np.arange(0.0, 361.0, 15.0)):
        T = T_VIEW * SE3.Rz(np.radians(deg))
        img = render(TARGET, T, CAM, SETTINGS, np.random.default_rng(k))
        ex = extract(img, CAM, previous=prev)
        assert ex.found, ex.reason
        assert label_roll(ex, T) == 0, deg
        prev = ex.features


def test_track_takes_the_labels_of_its_guess():
    """The local search labels its corners like the guessed ones, whatever the image rotation."""
    for deg in (70.0, 120.0, -150.0):
        T = T_VIEW * SE3.Rz(np.radians(deg))
        img = render(TARGET, T, CAM, SETTINGS, np.random.default_rng(3))
        guess = truth_px(T) + np.random.default_rng(4).normal(0, 2.0, (4, 2))
        ex = track(img, CAM, guess)
        assert ex.found, ex.reason
        assert label_roll(ex, T) == 0, deg


@pytest.mark.parametrize("deg", [-89.0, -60.0, 60.0, 89.0])
def test_image_loop_converges_turned_about_the_optical_axis(deg):
    """Image mode (ImageSensor renders and extracts every frame; the desired features come from
    its own desired image): the proposed law converges from the desired pose turned by up to
    +-89 deg about the optical axis. With 'A = top-left' past 45 deg the loop chased a
    mislabelled correspondence."""
    T_des = SE3.Trans(0, 0, -0.8)
    sensor = ImageSensor(CAM, SETTINGS, np.random.default_rng(7))
    res = run_loop(PartiallyDecoupledIBVS(), TARGET, T_des, T_des * SE3.Rz(np.radians(deg)), sensor, IdealMover(), max_steps=80)
    assert res.converged, res.reason
    t, r = res.final_error(T_des)
    assert t < 0.01 and np.degrees(r) < 1.0, (t, np.degrees(r))
