"""The batched feature-level world (sim.batch) against the single-scene loop, scene by scene."""

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.control import PBVS, ClassicalIBVS, HybridVS, PartiallyDecoupledIBVS, ScaledDepthEstimator, ServoLaw, TriangulationDepthEstimator
from sensiservo.sim import Guard, RectangleTarget, offset_pose
from sensiservo.sim.envelope import Envelope
from sensiservo.sim.batch import run_batch, se3_exp
from sensiservo.sim.loop import run_loop
from sensiservo.sim.movers import IdealMover
from sensiservo.sim.sensors import ExactSensor
from sensiservo.sim.scenario import paper_desired_pose
from sensiservo.vision import Camera

TARGET = RectangleTarget()
T_DES = paper_desired_pose(TARGET)


def test_se3_exp_is_spatialmath_exp(rng):
    tw = rng.normal(0, 0.2, (300, 6))
    tw[:50, 3:] = 0.0  # pure translations
    tw[50:60] = 0.0  # zero twists
    tw[60:70, 3:] *= 1e-17  # rotations below spatialmath's zero tolerance
    T = se3_exp(tw)
    for i, t in enumerate(tw):
        np.testing.assert_allclose(T[i], SE3.Exp(t).A, atol=5e-16, rtol=0)


def scenes(rng, n):
    """Initial poses from the campaign envelope (target in view at the start and after the active step)."""
    return [Envelope().sample(rng, TARGET, T_DES)[1] for _ in range(n)]


def single(law, T0, noise, seed, believed=None, he=None, scale=1.0, T_des=T_DES, **kw):
    est = TriangulationDepthEstimator()
    sensor = ExactSensor(Camera.Example(), noise, np.random.default_rng(seed), believed)
    return run_loop(law, TARGET, T_des, T0, sensor, IdealMover(he), est if scale == 1.0 else ScaledDepthEstimator(est, scale), **kw)


def compare(law, T0s, noise=0.0, believed=None, he=None, scale=1.0, tol=1e-12, T_des=T_DES, **kw):
    """``run_batch`` and ``run_loop`` scene by scene; ``kw`` (``gate``, ``guard``, ``max_steps``) go to both."""
    n = len(T0s)
    seeds = list(range(100, 100 + n))
    b = run_batch(law, TARGET, T_des, T0s, noise_px=noise, seeds=seeds, believed=believed, hand_eye_error=he, depth_scale=scale, record=True, **kw)
    for i, T0 in enumerate(T0s):
        r = single(law, T0, noise, seeds[i], None if believed is None else believed[i], None if he is None else he[i], scale, T_des, **kw)
        assert b.reason[i] == r.reason and b.steps[i] == r.steps and b.converged[i] == r.converged, i
        tw = np.array([s.twist for s in r.results if not s.converged]).reshape(-1, 6)
        assert b.twists[i].shape == tw.shape
        np.testing.assert_allclose(b.twists[i], tw, atol=tol, rtol=0)
        np.testing.assert_allclose(b.poses[i], r.poses[-1].A, atol=tol, rtol=0)
        assert b.min_border_px[i] == pytest.approx(r.min_border_px, abs=1e-8)
        assert b.monitor_steps[i] == sum(1 for s in r.results if s.diagnostics.monitor)
        assert b.moved[i] == (len(r.poses) > 1)
    return b


@pytest.mark.slow
@pytest.mark.parametrize("law", [PartiallyDecoupledIBVS(), ClassicalIBVS()], ids=["proposed", "ibvs"])
def test_batch_equals_single_loop_noise_free(rng, law):
    b = compare(law, scenes(rng, 24))
    assert b.converged.sum() >= 12  # most converge; the others stop for a stated reason


def test_batch_equals_single_loop_with_noise_calibration_hand_eye_and_depth_scale(rng):
    n = 16
    T0s = scenes(rng, n)
    c = Camera.Example()
    believed = [Camera(c.fx * (1 + rng.uniform(-0.03, 0.03)), c.fy * 1.0, c.cx + rng.uniform(-5, 5), c.cy, c.width, c.height, c.distortion, c.pixel_size_m) for _ in range(n)]
    believed[:4] = [None] * 4  # a mix: the true camera for some scenes
    he = [SE3.Rt(SE3.EulerVec(np.radians(rng.uniform(-1, 1, 3))).R, rng.uniform(-3e-3, 3e-3, 3)) for _ in range(n)]
    he[0] = None
    compare(PartiallyDecoupledIBVS(), T0s, noise=0.5, believed=believed, he=he, scale=1.15)
    compare(ClassicalIBVS(), T0s, noise=0.5, believed=believed, he=he, scale=0.9)
    # the pose-based laws (control.batched): no depth used, their own state per scene; 2.5-D
    # VS's decomposition near its double solution turns rounding into ~1e-12 of a twist
    compare(HybridVS(desired_distance=0.48), T0s, noise=0.5, believed=believed, he=he, tol=1e-10)
    compare(PBVS(TARGET.width, TARGET.height), T0s, noise=0.5, believed=believed, he=he)


def test_batch_stop_reasons(rng):
    """Initial poses that lose the target at once, a monitor-limited law and a step cap."""
    far = [offset_pose(T_DES, (400, 0, 0, 0, 0, 0)), offset_pose(T_DES, (0, 0, -300, 40, 0, 0))]
    law = PartiallyDecoupledIBVS(monitor_limit=0.003)
    b = compare(law, far + scenes(rng, 4))
    assert b.reason[0].startswith("features_lost") and not b.moved[0]
    assert b.monitor_steps[2:].sum() > 0
    b = run_batch(PartiallyDecoupledIBVS(), TARGET, T_DES, scenes(rng, 3), max_steps=2)
    assert list(b.steps) == [2, 2, 2] and b.reason == ["max_steps"] * 3


class _OtherLaw(ServoLaw):
    """A law the batched engine does not know (only its type matters: run_batch refuses it first)."""

    name = "other"

    def _command(self, current, desired, depth, err, diag):
        raise AssertionError("never stepped")

    def is_converged(self, err, diag):
        raise AssertionError("never stepped")


def test_batch_rejects_what_it_cannot_run(rng):
    T0s = scenes(rng, 2)
    with pytest.raises(ValueError, match="no batched kernel for the 'other' law"):
        run_batch(_OtherLaw(), TARGET, T_DES, T0s)
    with pytest.raises(ValueError, match="use_lambda_theta"):
        run_batch(PartiallyDecoupledIBVS(use_lambda_theta=True), TARGET, T_DES, T0s)
    with pytest.raises(ValueError, match="one entry per initial pose"):
        run_batch(PartiallyDecoupledIBVS(), TARGET, T_DES, T0s, seeds=[1])
    with pytest.raises(ValueError, match="fresh TriangulationDepthEstimator"):
        from sensiservo.control import DifferentialDepthEstimator

        run_batch(PartiallyDecoupledIBVS(), TARGET, T_DES, T0s, estimator=DifferentialDepthEstimator())


def test_batch_guard_stops_the_same_scenes_at_the_same_step(rng):
    """The divergence guard (sim.guard) in both engines: classical IBVS retreating from 150-180
    deg about the optical axis (the workspace rule; with it off, the depth rule at a low
    threshold), and gains past the stability limit near the goal (the feature-error rule)."""
    T8 = SE3.Trans(0, 0, -0.8)  # 800 mm from the board: room to move with the target in view
    turned = [offset_pose(T8, (rng.uniform(-5, 5), rng.uniform(-5, 5), 0, 0, 0, a)) for a in np.linspace(150, 180, 6)]
    b = compare(ClassicalIBVS(), turned, T_des=T8, tol=1e-9)  # (ill-conditioned near 180 deg: 1e-12 is too tight)
    assert all(r.startswith("workspace") for r in b.reason), b.reason
    assert np.all(np.linalg.norm(b.poses[:, :3, 3], axis=1) <= 3 * 0.8)
    b = compare(ClassicalIBVS(), turned, T_des=T8, tol=1e-9, guard=Guard(workspace_factor=None, depth_factor=1.5))
    assert all(r.startswith("depth") for r in b.reason) and b.steps.min() > 0, b.reason
    near = [offset_pose(T8, np.concatenate([rng.uniform(-10, 10, 3), rng.uniform(-1, 1, 3)])) for _ in range(10)]
    for law in (ClassicalIBVS(2.2, 2.2, limits=None), PartiallyDecoupledIBVS(2.2, 2.2, limits=None)):
        b = compare(law, near, T_des=T8, tol=1e-9)
        assert sum(r.startswith("diverging") for r in b.reason) >= 5, b.reason
