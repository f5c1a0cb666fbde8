"""The divergence guard (sim.guard) in the single-scene loop: runs that diverge for a reason the
test controls (a law that only retreats, gains past the stability limit, an estimator whose
depths run away) stop with the guard's reason at the step its rule predicts from the unguarded
run; a converging run is left alone. ``tests/test_batch.py`` checks that ``run_batch`` stops
the same scenes at the same step."""

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.control import ClassicalIBVS, DepthEstimate, PartiallyDecoupledIBVS, ServoLaw, Thresholds, TriangulationDepthEstimator
from sensiservo.sim import Envelope, ExactSensor, Guard, IdealMover, RectangleTarget, offset_pose, run_loop
from sensiservo.sim.stops import CONVERGED, DEPTH, DIVERGING, KINDS, MAX_STEPS, WORKSPACE, kind_of

TARGET = RectangleTarget()
T_DES = SE3.Trans(0, 0, -0.8)  # 800 mm in front of the 327.5 x 200 mm board: room to move in view
D_REF = 0.8  # the larger of the initial and desired distances from the target centre (both 0.8 m here)


class Retreat(ServoLaw):
    """Commands the same 50 mm step back along the optical axis, forever."""

    name = "retreat"
    uses_depth = False

    def _command(self, current, desired, depth, err, diag):
        return np.array([0.0, 0.0, -0.05, 0.0, 0.0, 0.0])

    def is_converged(self, err, diag):
        return False


def run(law, T0=T_DES, guard=Guard(), estimator=None, **kw):
    return run_loop(law, TARGET, T_DES, T0, ExactSensor(), IdealMover(), estimator or TriangulationDepthEstimator(), guard=guard, **kw)


def errors(res):
    """RMS image-point error of the view each servo step was computed from (the first view is
    the one before the active step)."""
    return [float(np.sqrt(np.mean(np.sum((f.points - res.desired.points) ** 2, axis=1)))) for f in res.features[1:]]


def first_divergence(e, n=5, ratio=2.0):
    """The first servo step at which the error rose ``n`` times in a row to above its first
    value and ``ratio`` x its best (the rule of the guard's docstring), or None."""
    rises, best = 0, np.inf
    for k, ek in enumerate(e):
        rises = rises + 1 if k > 0 and ek > e[k - 1] else 0
        best = min(best, ek)
        if rises >= n and ek > e[0] and ek > ratio * best:
            return k
    return None


def test_workspace_stops_a_retreat_before_the_camera_is_commanded_out():
    bound = 3.0 * D_REF
    res = run(Retreat(limits=None), guard=Guard(diverge_steps=None, depth_factor=None))
    assert kind_of(res.reason) == WORKSPACE, res.reason
    # geometry: after the active step (-20, -10, 0) mm the camera is at (-0.02, -0.01, -0.8) m in
    # the target frame (its axes are the target's) and each step adds 50 mm back along -z
    z = -0.8 - 0.05 * np.arange(200)
    inside = np.sqrt(0.02**2 + 0.01**2 + z**2) <= bound
    assert res.steps == np.argmin(inside) - 1  # z[n]: after n steps; every step that stays inside, none beyond
    assert max(np.linalg.norm(T.t) for T in res.poses) <= bound
    refused = res.poses[-1] * SE3.Exp(res.results[-1].twist)
    assert np.linalg.norm(refused.t) > bound  # the step that was not executed would have left
    free = run(Retreat(limits=None), guard=None, max_steps=60)  # the same law, unguarded
    assert free.reason == MAX_STEPS and np.linalg.norm(free.poses[-1].t) > 3.5


def test_diverging_stops_a_retreat_whose_error_grows_every_step():
    """Retreating shrinks the target's image away from the desired one: the error grows on
    every step, so the feature rule fires first, 5 steps after the first servo step."""
    free = run(Retreat(limits=None), guard=None, max_steps=30)
    k = first_divergence(errors(free))
    assert k == 5
    res = run(Retreat(limits=None))
    assert kind_of(res.reason) == DIVERGING and res.steps == k, res.reason


@pytest.mark.parametrize("law", [ClassicalIBVS, PartiallyDecoupledIBVS], ids=["ibvs", "proposed"])
def test_diverging_stops_gains_past_the_stability_limit(law):
    """A per-step gain of 2.2 (stable: < 2) multiplies the error by ~|1 - 2.2| per step."""
    T0 = offset_pose(T_DES, (8, -5, 10, 0.5, -0.3, 0.8))
    free = run(law(2.2, 2.2, limits=None), T0, guard=None)
    k = first_divergence(errors(free))
    assert k is not None and k < free.steps  # the unguarded run goes on diverging after step k
    res = run(law(2.2, 2.2, limits=None), T0)
    assert kind_of(res.reason) == DIVERGING and res.steps == k, res.reason
    assert run(law(), T0).converged  # the same start with the paper's gains


class Runaway(TriangulationDepthEstimator):
    """Triangulation whose estimate is 2^k times too deep after its k-th update: a drifting depth scale."""

    updates = 0

    def update(self, before, after, motion):
        report = super().update(before, after, motion)
        self.updates += 1
        e, k = self.estimate, 2.0**self.updates
        self.estimate = DepthEstimate(e.points * k, e.lines_z0 * k, e.lines_lt / k)
        return report


def test_depth_stops_a_runaway_estimate():
    T0 = offset_pose(T_DES, (40, 20, -150, 5, -3, 8))
    law = ClassicalIBVS(thresholds=Thresholds.preset("tight"))  # the paper's thresholds stop it in 1 step
    res = run(law, T0, estimator=Runaway(), gate=None)
    assert kind_of(res.reason) == DEPTH, res.reason
    d_ref = max(np.linalg.norm(T0.t), D_REF)
    med = [np.median(np.concatenate([z.points, z.lines_z0])) for z in res.depths]
    assert med[-1] > 10 * d_ref and all(m <= 10 * d_ref for m in med[:-1])
    assert res.steps == len(res.depths) - 1  # the step computed from the runaway estimate is not executed
    free = run(law, T0, estimator=Runaway(), gate=None, guard=Guard(depth_factor=None))
    assert kind_of(free.reason) not in (DEPTH, CONVERGED) and len(free.depths) > len(res.depths)


def test_guard_leaves_converging_runs_alone():
    """Noisy runs that hover at the noise floor (thresholds below it) until max_steps, and the
    paper's thresholds from the envelope: the guard changes nothing."""
    rng = np.random.default_rng(11)
    T_des = SE3.Trans(0, 0, -0.48)
    poses = [Envelope().sample(rng, TARGET, T_des)[1] for _ in range(6)]
    for i, T0 in enumerate(poses):
        for law in (ClassicalIBVS(thresholds=Thresholds.preset("tight")), PartiallyDecoupledIBVS(thresholds=Thresholds.preset("tight")), PartiallyDecoupledIBVS()):
            got = [run_loop(law, TARGET, T_des, T0, ExactSensor(noise_px=1.5, rng=np.random.default_rng(i)), IdealMover(), max_steps=60, guard=g) for g in (Guard(), None)]
            assert (got[0].reason, got[0].steps) == (got[1].reason, got[1].steps)
            assert got[0].converged or got[0].reason == MAX_STEPS


def test_guard_thresholds_are_checked():
    for bad in (dict(diverge_steps=0), dict(diverge_ratio=0.5), dict(workspace_factor=0.0), dict(depth_factor=float("nan"))):
        with pytest.raises(ValueError):
            Guard(**bad)
    assert {WORKSPACE, DEPTH, DIVERGING} <= set(KINDS)
