"""The closed loop in the rendered world: images -> extraction -> depth -> law -> UP6 pose commands."""

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.control import PartiallyDecoupledIBVS, ServoLaw, Thresholds, TriangulationDepthEstimator
from sensiservo.robot import PoseNoise
from sensiservo.sim import Envelope, RectangleTarget, run_loop
from sensiservo.sim.arm_mover import ArmMover
from sensiservo.sim.image_sensor import ImageSensor
from sensiservo.sim.sensors import Observation
from sensiservo.sim.render import RenderSettings, render
from sensiservo.vision import Camera
from sensiservo.vision.extract import extract

TARGET = RectangleTarget()
T_DES = SE3.Trans(0, 0, -0.48)
CAM = Camera.Example()


@pytest.fixture(scope="module")
def starts():
    rng = np.random.default_rng(44)
    return [Envelope(margin_px=80).sample(rng, TARGET, T_DES)[1] for _ in range(4)]


def test_image_loop_converges_with_the_arm(starts):
    """4 initial poses, rendered images with blur and noise, the UP6 with repeatability noise."""
    for i, T0 in enumerate(starts):
        rng = np.random.default_rng(i)
        sensor = ImageSensor(CAM, RenderSettings(), rng)
        res = run_loop(PartiallyDecoupledIBVS(), TARGET, T_DES, T0, sensor, ArmMover(noise=PoseNoise.up6(), rng=rng), TriangulationDepthEstimator(), max_steps=30)
        assert res.converged, res.reason
        t, r = res.final_error(T_DES)
        # paper thresholds (0.02 normalized ~ 9.6 mm laterally, 0.5 deg): the final error is well inside
        assert t < 0.015 and np.degrees(r) < 1.0, (t, np.degrees(r))
        assert res.min_border_px > 0 and not res.features_lost
        assert len(res.mover_states) == len(res.poses)  # joints logged at every pose


class CountingLaw(ServoLaw):
    """Wraps a law and counts the commands it produced (to show none follows a loss)."""

    def __init__(self, inner):
        super().__init__(thresholds=inner.thresholds)
        self.inner, self.calls = inner, 0
        self.needs_lines, self.uses_depth = inner.needs_lines, inner.uses_depth

    def step(self, current, desired, depth=None):
        self.calls += 1
        return self.inner.step(current, desired, depth)

    def _command(self, *a):  # pragma: no cover - step is delegated
        raise NotImplementedError

    def is_converged(self, *a):  # pragma: no cover
        raise NotImplementedError


class OccludingSensor(ImageSensor):
    """From observation ``start`` on, a grey sheet hides the right half of the target."""

    def __init__(self, start, **kw):
        super().__init__(**kw)
        self.start, self.n = start, 0

    def observe(self, target, T_tc, hint=None):
        self.n += 1
        img = render(target, T_tc, self.camera, self.settings, self.rng)
        if self.n > self.start:
            P = target.corners_camera(T_tc)
            uv = self.camera.project(P[:, :2] / P[:, 2:3])
            u_mid = int(np.mean(uv[:, 0]))
            v0, v1 = int(uv[:, 1].min()) - 40, int(uv[:, 1].max()) + 40
            img = img.copy()
            img[max(v0, 0) : v1, u_mid : int(uv[:, 0].max()) + 40] = 215
        ex = extract(img, self.camera, previous=self._previous)
        self._previous = ex.features if ex.found else None
        return Observation(ex.features, ex.reason, 100.0, ex.corners_px)


def test_half_hidden_target_is_features_lost_and_stops_motion(starts):
    # observations: 1 = desired capture, 2 = initial, 3 = after the active step, 4 = after servo step 1
    sensor = OccludingSensor(start=4, camera=CAM, rng=np.random.default_rng(3))
    law = CountingLaw(PartiallyDecoupledIBVS())
    mover = ArmMover()
    res = run_loop(law, TARGET, T_DES, starts[0], sensor, mover, TriangulationDepthEstimator(), max_steps=30)
    assert res.features_lost and "features_lost" in res.reason
    assert res.observations[-1].features is None and res.observations[-1].reason
    # the loss was seen after servo step 2: exactly 2 commands, and the arm executed exactly the
    # positioning at the start, the active step and those 2 (no motion after the loss). The
    # remaining left half is itself a dark rectangle: the extractor accepts it, the loop's
    # prediction gate (points vs their prediction from depths and executed motion) rejects it.
    assert law.calls == 2 and res.steps == 2
    assert mover.arm.n_commands == 4
    assert "inconsistent with the executed motion" in res.reason


def test_tight_thresholds_on_images_reach_sub_mm(starts):
    sensor = ImageSensor(CAM, RenderSettings(noise_gray=1.0), np.random.default_rng(9))
    res = run_loop(PartiallyDecoupledIBVS(thresholds=Thresholds.preset("tight")), TARGET, T_DES, starts[1], sensor, ArmMover(), TriangulationDepthEstimator(), max_steps=40)
    assert res.converged, res.reason
    t, r = res.final_error(T_DES)
    assert t < 1.5e-3 and np.degrees(r) < 0.1, (t, np.degrees(r))
