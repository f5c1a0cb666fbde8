"""The closed loop's local search (vision.extract.track) against the true projection of the
3-D corners on rendered images, and its fallback to the full pipeline."""

import numpy as np
from spatialmath import SE3

from sensiservo.sim import Envelope, RectangleTarget
from sensiservo.sim.render import RenderSettings, render
from sensiservo.vision import Camera
from sensiservo.vision.extract import ExtractParams, TrackParams, extract, track

CAM = Camera.Example()
TARGET = RectangleTarget()
T_DES = SE3.Trans(0, 0, -0.48)


def frames(n, seed, settings=RenderSettings()):
    """``n`` rendered envelope poses with the true corner pixels (A-D) and a prediction of them:
    the corners seen from a camera 2 mm / 0.3 deg away (the previous frame moved by a slightly
    wrong motion), plus 1 px of noise."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        T = Envelope().sample(rng, TARGET, T_DES, CAM)[1]
        truth = CAM.project(TARGET.features(T).points)
        dT = SE3.Trans(rng.normal(0, 0.002, 3)) * SE3.RPY(rng.normal(0, np.radians(0.3), 3))
        guess = CAM.project(TARGET.features(dT * T).points) + rng.normal(0, 1.0, (4, 2))
        out.append((render(TARGET, T, CAM, settings, rng), truth, guess))
    return out


def test_track_matches_the_true_projection():
    offsets, errs = [], []
    for img, truth, guess in frames(20, seed=11):
        ex = track(img, CAM, guess)
        assert ex.found, ex.reason
        assert ex.diagnostics["source"] == "track" and not ex.fallback
        offsets.append(np.linalg.norm(guess - truth, axis=1).max())
        errs.append(np.linalg.norm(ex.corners_px - truth, axis=1))  # labels A-D included
    errs = np.concatenate(errs)
    assert np.median(offsets) > 2.0  # the predictions are really off by pixels
    # default render settings (blur 0.8 px, noise 2 grey levels): extract measures a median
    # of ~0.005 px and a max of a few hundredths (docs/vision.md)
    assert errs.max() < 0.1, errs.max()
    assert np.median(errs) < 0.02, np.median(errs)


def test_track_is_as_accurate_as_extract_with_noise_and_blur():
    """Blur 2 px and noise 8 grey levels: track's single fine pass vs extract's two passes, both
    against the truth."""
    e_track, e_full = [], []
    for img, truth, guess in frames(10, seed=12, settings=RenderSettings(blur_px=2.0, noise_gray=8.0)):
        tr, ex = track(img, CAM, guess), extract(img, CAM)
        assert tr.found and ex.found, (tr.reason, ex.reason)
        e_track.append(np.linalg.norm(tr.corners_px - truth, axis=1))
        e_full.append(np.linalg.norm(ex.corners_px - truth, axis=1))
    e_track, e_full = np.concatenate(e_track), np.concatenate(e_full)
    assert e_track.max() < 0.25, e_track.max()
    assert np.median(e_track) < 1.5 * np.median(e_full) + 0.005, (np.median(e_track), np.median(e_full))


def test_a_far_off_prediction_is_lost_and_falls_back_to_extract():
    img, truth, _ = frames(1, seed=13)[0]
    far = truth + np.array([45.0, -35.0])  # beyond search_px (16 px) of every side
    lost = track(img, CAM, far)
    assert not lost.found and lost.reason.startswith("lost:"), lost.reason
    assert not lost.fallback and lost.corners_px is None
    back = track(img, CAM, far, fallback=True)
    assert back.found and back.fallback
    assert back.diagnostics["track_failure"] == lost.reason
    assert back.diagnostics["source"] in ("hough", "contour")  # the full pipeline's candidate
    assert np.linalg.norm(back.corners_px - truth, axis=1).max() < 0.1
    # a wider search reaches the edges again: no fallback
    wide = track(img, CAM, far, params=ExtractParams(track=TrackParams(search_px=64.0)), fallback=True)
    assert wide.found and not wide.fallback, wide.reason
    assert np.linalg.norm(wide.corners_px - truth, axis=1).max() < 0.1


def test_fallbacks_are_counted_only_where_the_prediction_fails():
    """A sequence as in the loop: every third prediction is far off (a wrongly executed
    motion), the rest are good. The fallback marks exactly the far-off frames."""
    bad = {1, 4, 7}
    results = []
    for k, (img, truth, guess) in enumerate(frames(9, seed=14)):
        if k in bad:
            guess = guess + np.array([0.0, 60.0])
        if k == 7:
            guess = np.full((4, 2), np.nan)  # no usable prediction at all
        ex = track(img, CAM, guess, fallback=True)
        assert ex.found, ex.reason
        assert np.linalg.norm(ex.corners_px - truth, axis=1).max() < 0.1
        results.append(ex)
    assert {k for k, ex in enumerate(results) if ex.fallback} == bad
    assert sum(ex.fallback for ex in results) == len(bad)
    assert all(ex.diagnostics["source"] == "track" for k, ex in enumerate(results) if k not in bad)

