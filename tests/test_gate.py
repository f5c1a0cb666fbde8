"""The prediction gate against geometry: after a known camera motion a point of the same target
lies on the image of its viewing ray; the gate accepts what a depth within its factor explains
and rejects a point off its ray or along it beyond any plausible depth."""

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.sim.gate import DEPTH_FACTOR, predict_points, rejected


def project(P):
    return P[:, :2] / P[:, 2:3]


@pytest.fixture
def scene():
    rng = np.random.default_rng(5)
    P0 = np.column_stack([rng.uniform(-0.2, 0.2, (4, 2)), rng.uniform(0.6, 1.0, 4)])  # camera frame, before
    M = SE3.Trans(0.05, -0.02, 0.15) * SE3.RPY(0.05, -0.08, 0.1)  # the camera after, in the frame before
    P1 = (M.inv() * P0.T).T  # spatialmath's algebra, not the gate's
    return P0, M, P1


def gate_of(P0, z_est, M, measured, gate, factor=DEPTH_FACTOR):
    pts = project(P0)
    _, usable = predict_points(pts, z_est, M.R, M.t)
    return rejected(measured, pts, z_est, M.R, M.t, usable, gate, factor)


@pytest.mark.parametrize("factor", [0.55, 0.8, 1.0, 1.3, 1.9])
def test_a_depth_error_within_the_factor_is_not_a_rejection(scene, factor):
    P0, M, P1 = scene
    bad, dev = gate_of(P0, P0[:, 2] * factor, M, project(P1), gate=1e-3)  # a gate of ~2 px
    assert not bad and dev < 1e-9
    if factor != 1.0:  # the one-point prediction of that depth is itself off by more than the gate
        bad, dev = gate_of(P0, P0[:, 2] * factor, M, project(P1), gate=1e-3, factor=1.0)
        pred, _ = predict_points(project(P0), P0[:, 2] * factor, M.R, M.t)
        assert bad and dev == pytest.approx(np.linalg.norm(project(P1) - pred, axis=1).max(), rel=1e-12)


def test_a_point_off_its_ray_is_rejected_by_its_distance(scene):
    P0, M, P1 = scene
    meas = project(P1)
    ray = project((M.inv() * (P0 * 1.7).T).T)[1] - project((M.inv() * (P0 / 1.7).T).T)[1]  # point 1's epipolar direction
    normal = np.array([-ray[1], ray[0]]) / np.linalg.norm(ray)
    meas[1] += 0.02 * normal  # a wrong target: 0.02 across the epipolar line
    bad, dev = gate_of(P0, P0[:, 2], M, meas, gate=0.01)
    assert bad and dev == pytest.approx(0.02, abs=1e-9)


def test_a_point_along_its_ray_beyond_any_plausible_depth_is_rejected(scene):
    P0, M, P1 = scene
    far = P0.copy()
    far[2] *= 3 * DEPTH_FACTOR  # what point 2 would look like were it 6x deeper
    meas = project(P1)
    meas[2] = project((M.inv() * far.T).T)[2]
    ends = project((M.inv() * (P0 * DEPTH_FACTOR).T).T)[2]  # the far end of the span
    bad, dev = gate_of(P0, P0[:, 2], M, meas, gate=1e-3)
    assert bad and dev == pytest.approx(np.linalg.norm(meas[2] - ends), rel=1e-9)


def test_an_end_behind_the_camera_shortens_the_span(scene):
    """A step forward past half the nearest depth: that point's near end is behind the camera, so
    its segment runs from the estimated depth's prediction to the far end; a measured point
    beyond that prediction toward where the near end would be is measured from the prediction."""
    P0, _, _ = scene
    M = SE3.Trans(0.0, 0.0, 0.5)  # forward past half the nearest depth (0.6-1.0 m / 2)
    pts = project(P0)
    z = P0[:, 2]
    pred, usable = predict_points(pts, z, M.R, M.t)
    assert usable
    i = int(np.argmin(z))
    assert z[i] / DEPTH_FACTOR <= 0.5  # its near end is behind the camera after the step
    far = project((M.inv() * (P0 * DEPTH_FACTOR).T).T)
    meas = pred.copy()
    meas[i] = pred[i] + 0.3 * (pred[i] - far[i])  # beyond the prediction, away from the far end
    bad, dev = rejected(meas, pts, z, M.R, M.t, usable, gate=1e-3)
    assert bad and dev == pytest.approx(0.3 * np.linalg.norm(pred[i] - far[i]), rel=1e-9)
    meas[i] = pred[i] + 0.5 * (far[i] - pred[i])  # between the prediction and the far end
    assert not rejected(meas, pts, z, M.R, M.t, usable, gate=1e-3)[0]


def test_scenes_and_no_depth(scene):
    """Leading scene axes are kept; a scene without a depth (NaN) has a NaN deviation, and is
    not rejected (its prediction is unusable)."""
    P0, M, P1 = scene
    pts, meas = project(P0), project(P1)
    z = np.stack([P0[:, 2], P0[:, 2]])
    z[1, 2] = np.nan
    stack = lambda a: np.stack([a, a])  # noqa: E731
    _, usable = predict_points(stack(pts), z, stack(M.R), stack(M.t))
    bad, dev = rejected(stack(meas), stack(pts), z, stack(M.R), stack(M.t), usable, gate=1e-3)
    assert usable.tolist() == [True, False] and bad.tolist() == [False, False]
    assert dev[0] < 1e-12 and np.isnan(dev[1])


@pytest.mark.parametrize("index", [8668, 92648])
def test_the_campaign_trials_a_depth_error_stopped_now_converge(index):
    """Trials of the default 10^5-trial campaign (arm, paper thresholds) that the one-point gate
    stopped after the first servo step (docs/control.md: 8668, an axial active step left corner
    B's depth 22 % short; 92648 stopped the proposed law and 2.5-D VS): both engines now
    converge, with every law."""
    from sensiservo.sim import campaign as cp
    from sensiservo.sim.campaign import engines
    from sensiservo.sim.campaign.trials import TrialBatch

    cfg = cp.CampaignConfig(trials=100_000).validate()
    trial = cp.make_trial(cfg, index)
    for rows in (engines.run_trial(cfg, trial), engines.run_trial_batch(cfg, TrialBatch((trial,)))):
        assert {r["method"]: r["stop_reason"] for r in rows} == dict.fromkeys(cfg.methods, "converged")
