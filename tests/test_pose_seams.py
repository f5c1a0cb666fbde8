"""The loop's seams speak 4 x 4 matrices (issue 27: no SE3 objects in the hot path) while a
sensor, mover or depth estimator written to the SE3 protocols still works, given SE3 poses:
a world written with spatialmath's algebra runs the same servo as the matrix world."""

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.control import PartiallyDecoupledIBVS, TriangulationDepthEstimator
from sensiservo.features.poses import pose_matrix, rigid_inverse
from sensiservo.sim import Envelope, RectangleTarget
from sensiservo.sim.loop import run_loop
from sensiservo.sim.movers import IdealMover
from sensiservo.sim.scenario import paper_desired_pose
from sensiservo.sim.sensors import ExactSensor, Observation

TARGET = RectangleTarget()
T_DES = paper_desired_pose(TARGET)


class SE3Mover:
    """The ideal mover of the Mover protocol, written with spatialmath (T <- T * E step E^-1)."""

    def __init__(self, E=None):
        self.E, self.calls = E, 0

    def start(self, T_tc):
        assert isinstance(T_tc, SE3)
        return T_tc

    def move(self, T_tc, step):
        assert isinstance(T_tc, SE3) and isinstance(step, SE3)
        self.calls += 1
        actual = step if self.E is None else self.E * step * self.E.inv()
        return T_tc * actual, step


class SE3Sensor:
    """The exact sensor of the Sensor protocol: spatialmath's inverse and projection."""

    def __init__(self, noise_px, seed):
        self.inner = ExactSensor(noise_px=noise_px, rng=np.random.default_rng(seed))

    def observe(self, target, T_tc, hint=None):
        assert isinstance(T_tc, SE3)
        P = (T_tc.inv() * target.corners().T).T  # the corners in the camera frame, by SE3 algebra
        np.testing.assert_allclose(P, target.corners_camera(T_tc.A), atol=1e-15)
        return self.inner.observe(target, T_tc, hint)


class SE3Estimator:
    """A depth estimator of the protocol (not this package's class): it is given SE3 motions."""

    def __init__(self):
        self.inner, self.motions = TriangulationDepthEstimator(), []

    @property
    def estimate(self):
        return self.inner.estimate

    def update(self, before, after, motion):
        assert isinstance(motion, SE3)
        self.motions.append(motion)
        return self.inner.update(before, after, motion)


@pytest.mark.parametrize("seed", [3, 11])
def test_an_se3_world_runs_the_same_servo(seed):
    rng = np.random.default_rng(seed)
    T0 = Envelope().sample(rng, TARGET, T_DES)[1]
    E = SE3.Trans(0.002, -0.001, 0.0) * SE3.Rx(0.004)  # a hand-eye error: the camera moves by E step E^-1
    law = PartiallyDecoupledIBVS()
    ours = run_loop(law, TARGET, T_DES, T0, ExactSensor(noise_px=0.3, rng=np.random.default_rng(seed)), IdealMover(E), TriangulationDepthEstimator())
    mover, est = SE3Mover(E), SE3Estimator()
    theirs = run_loop(law, TARGET, T_DES, T0, SE3Sensor(0.3, seed), mover, est)
    assert ours.converged and theirs.converged
    assert (ours.steps, ours.reason) == (theirs.steps, theirs.reason)
    assert mover.calls == len(est.motions) == len(theirs.poses) - 1
    assert len(ours.poses) == len(theirs.poses) and all(isinstance(T, SE3) for T in ours.poses)
    for a, b in zip(ours.poses, theirs.poses):
        np.testing.assert_allclose(a.A, b.A, atol=1e-12)
    # the matrices the loop carries are the SE3 poses it reports
    np.testing.assert_array_equal(ours.pose_matrices[-1], ours.poses[-1].A)


def test_a_redefined_observe_or_update_is_the_one_called():
    """A subclass of this package's sensor or estimator that redefines the SE3 method is called
    through it, not around it through the matrix method."""
    seen = []

    class Counting(ExactSensor):
        def observe(self, target, T_tc, hint=None):
            seen.append(type(T_tc))
            return super().observe(target, T_tc, hint)

    class Logging(TriangulationDepthEstimator):
        def update(self, before, after, motion):
            seen.append(type(motion))
            return super().update(before, after, motion)

    T0 = T_DES * SE3.Trans(0.03, -0.02, -0.1) * SE3.Rz(0.1)
    r = run_loop(PartiallyDecoupledIBVS(), TARGET, T_DES, T0, Counting(), IdealMover(), Logging(), desired=TARGET.features(T_DES))
    assert r.converged and len(seen) == len(r.observations) + len(r.depth_reports)
    assert set(seen) == {SE3}


def test_pose_matrix_takes_one_pose_and_nothing_else():
    T = SE3.Trans(0.1, 0.2, 0.3) * SE3.Ry(0.4)
    np.testing.assert_array_equal(pose_matrix(T), T.A)
    A = T.A.copy()
    assert pose_matrix(A) is A
    for bad in (np.eye(3), [np.eye(4)], SE3([SE3(), SE3.Tx(1)]), np.zeros(6)):
        with pytest.raises(TypeError):
            pose_matrix(bad)
    np.testing.assert_allclose(rigid_inverse(A), T.inv().A, atol=1e-15)
    np.testing.assert_allclose(rigid_inverse(np.stack([A, A]))[1], T.inv().A, atol=1e-15)


def test_an_observation_from_a_matrix_equals_one_from_the_se3():
    T = T_DES * SE3.Trans(0.02, 0.01, -0.05)
    a: Observation = ExactSensor().observe(TARGET, T)
    b: Observation = ExactSensor().observe(TARGET, T.A)
    np.testing.assert_array_equal(a.features.points, b.features.points)
    assert a.min_border_px == b.min_border_px
