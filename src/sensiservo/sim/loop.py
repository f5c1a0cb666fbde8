"""The closed loop: sense -> estimate depth -> servo law -> execute, until done.

The paper's §IV-B procedure: an *active* first step (default (-20, -10, 0) mm, no rotation)
to initialise the depth estimates, then servo steps until the law reports convergence, the
features are lost, the robot refuses a command, or ``max_steps`` is reached.

What senses and what moves are pluggable:

- a *sensor* turns the camera pose into features (:class:`ExactSensor`: exact projection
  plus optional pixel noise; an image sensor renders and runs the vision pipeline);
- a *mover* executes a camera step and reports the executed motion the depth estimator
  needs (:class:`IdealMover`: exactly the commanded increment; a robot mover goes through
  eq. (36), inverse kinematics and joint limits).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from spatialmath import SE3

from ..control import DepthEstimator, ServoInputError, ServoLaw, StepResult, TriangulationDepthEstimator
from ..features import FeatureSet
from ..vision import Camera
from .scene import RectangleTarget

__all__ = [
    "Observation",
    "Sensor",
    "Mover",
    "ExactSensor",
    "IdealMover",
    "MotionRefused",
    "LoopResult",
    "run_loop",
    "run_feature_loop",
    "PAPER_ACTIVE_STEP_MM",
]

PAPER_ACTIVE_STEP_MM = (-20.0, -10.0, 0.0)


@dataclass
class Observation:
    """What a sensor saw: features, or None with the reason they were lost."""

    features: FeatureSet | None
    reason: str | None = None
    min_border_px: float = float("inf")  # smallest distance of a true corner to the image border
    corners_px: np.ndarray | None = None


class Sensor(Protocol):
    """Turns a camera pose into an :class:`Observation`. May define ``reset()`` (frame-to-frame
    state). ``hint``: the predicted normalized points (from depths and the executed motion),
    which an image sensor may use for a local search; a sensor may ignore it."""

    def observe(self, target: RectangleTarget, T_tc: SE3, hint: np.ndarray | None = None) -> Observation: ...


class MotionRefused(RuntimeError):
    """The mover (robot) refused a command: unreachable, joint limits, ... The run stops safely."""


class Mover(Protocol):
    """Executes camera steps. May also define ``state() -> dict`` (logged after every move)."""

    def start(self, T_tc: SE3) -> SE3:
        """Put the camera at (or as near as the mover can to) ``T_tc``; return the actual pose."""

    def move(self, T_tc: SE3, step: SE3) -> tuple[SE3, SE3]:
        """Execute camera motion ``step`` (new camera frame in the old one) from ``T_tc``.
        Return ``(new pose, executed motion as measured)``; raise :class:`MotionRefused`."""


def true_corners_px(target: RectangleTarget, T_tc: SE3, camera: Camera) -> tuple[np.ndarray | None, float]:
    """True corner pixels and their smallest distance (px) to the image border (< 0: outside;
    ``(None, -inf)`` when a corner is behind the camera)."""
    P = target.corners_camera(T_tc)
    if np.any(P[:, 2] <= 0):
        return None, -np.inf
    uv = camera.project(P[:, :2] / P[:, 2:3])
    return uv, float(border_px(uv, camera))


def border_px(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """Smallest distance (px) of the points ``uv (..., n, 2)`` to the image border, ``(...)``
    (< 0: a point is outside; pixel centres at integers, the border half a pixel out)."""
    u, v = uv[..., 0], uv[..., 1]
    return np.minimum.reduce([u.min(-1) + 0.5, camera.width - 0.5 - u.max(-1), v.min(-1) + 0.5, camera.height - 0.5 - v.max(-1)])


def true_border_px(target: RectangleTarget, T_tc: SE3, camera: Camera) -> float:
    """Smallest distance (px) of a true target corner to the image border (< 0: outside)."""
    return true_corners_px(target, T_tc, camera)[1]


@dataclass
class ExactSensor:
    """Exact projection of the corners, Gaussian pixel noise ``noise_px`` per coordinate, lines
    fitted through the (noisy) corners. A corner outside the image means features lost.

    ``believed``: the intrinsics the controller uses to normalize the pixels (calibration
    error studies); default: the true ``camera``.
    """

    camera: Camera = field(default_factory=Camera.Example)
    noise_px: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    believed: Camera | None = None

    def observe(self, target: RectangleTarget, T_tc: SE3, hint: np.ndarray | None = None) -> Observation:
        uv, border = true_corners_px(target, T_tc, self.camera)
        if uv is None:
            return Observation(None, "a corner is behind the camera", border)
        if border < 0:
            return Observation(None, "a corner left the image", border)
        if self.noise_px > 0:
            uv = uv + self.rng.normal(0.0, self.noise_px, uv.shape)
        cam = self.believed or self.camera
        return Observation(FeatureSet.from_corners(cam.normalize(uv), areas=target.areas), None, border, uv)


class IdealMover:
    """Moves the camera by exactly the commanded increment (``T <- T * step``).

    ``hand_eye_error`` ``E``: the controller believes the camera sits at ``T_ec E`` on the
    end-effector. It converts ``step`` to an end-effector motion with that belief (eq. 36),
    so the camera really moves by ``E step E^-1``, while the motion it reports (from the
    end-effector poses, through the same belief) is ``step``.
    """

    def __init__(self, hand_eye_error: SE3 | None = None):
        self.E = hand_eye_error

    def start(self, T_tc: SE3) -> SE3:
        return T_tc

    def move(self, T_tc: SE3, step: SE3) -> tuple[SE3, SE3]:
        actual = step if self.E is None else self.E * step * self.E.inv()
        return T_tc * actual, step


@dataclass
class LoopResult:
    converged: bool
    steps: int  # servo steps executed (the active step not counted)
    reason: str  # "converged", "max_steps", "features_lost: ...", "input_error: ...", "motion_refused: ..."
    poses: list[SE3] = field(default_factory=list)  # true camera poses in the target frame, from the initial one
    observations: list[Observation] = field(default_factory=list)
    results: list[StepResult] = field(default_factory=list)
    depth_reports: list = field(default_factory=list)
    depths: list = field(default_factory=list)  # the estimate used by each servo step
    mover_states: list[dict] = field(default_factory=list)  # per pose: what the mover reports (joints, end-effector pose)
    desired: FeatureSet | None = None

    @property
    def features(self) -> list[FeatureSet]:
        return [o.features for o in self.observations if o.features is not None]

    @property
    def min_border_px(self) -> float:
        return min((o.min_border_px for o in self.observations), default=float("inf"))

    @property
    def features_lost(self) -> bool:
        return self.reason.startswith("features_lost")

    def final_error(self, T_desired: SE3) -> tuple[float, float]:
        """(translation error (m), rotation error (rad)) of the last pose w.r.t. ``T_desired``."""
        E = T_desired.inv() * self.poses[-1]
        return float(np.linalg.norm(E.t)), float(np.linalg.norm(E.angvec()[0]))


def predict_points(before: FeatureSet, depth, motion: SE3) -> np.ndarray | None:
    """Where the points of ``before`` should appear after the executed ``motion``, from their
    estimated depths: ``x' = project(R^T (z m - t))``. None without (usable) depths."""
    if depth is None or len(depth.points) != before.n_points or not np.all(np.isfinite(depth.points)):
        return None
    xy, ok = moved_points(before.points, depth.points, motion.R, motion.t)
    return xy if ok else None


def moved_points(points: np.ndarray, z: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Image points ``(..., n, 2)`` at depths ``z (..., n)`` seen again after the camera moved by
    ``(R, t)`` (``(..., 3, 3)``, ``(..., 3)``: new frame in the old): ``project(R^T (z m - t))``.
    Returns ``(points, in front)``, the second ``(...)`` bool (all points ahead of the camera)."""
    P = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1) * z[..., None]
    Q = np.einsum("...ci,...ij->...cj", P - t[..., None, :], R)  # coordinates in the new camera frame: R^T (P - t)
    front = np.all(Q[..., 2] > 0, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return Q[..., :2] / Q[..., 2:3], front


def run_loop(
    law: ServoLaw,
    target: RectangleTarget,
    T_desired: SE3,
    T_initial: SE3,
    sensor: Sensor,
    mover: Mover,
    estimator: DepthEstimator | None = None,
    max_steps: int = 100,
    active_step_mm=PAPER_ACTIVE_STEP_MM,
    desired: FeatureSet | None = None,
    on_step=None,
    gate: float | None = 0.05,
) -> LoopResult:
    """Run one servo from ``T_initial`` toward ``T_desired`` (camera poses in the target frame).

    The desired features are what ``sensor`` sees from ``T_desired`` (as the paper captured
    its desired image), unless given. ``on_step(k, result)`` is called after every step (for
    progress bars).

    ``gate`` (normalized units; 0.05 is ~90 px for the default camera): after every executed
    step the points are predicted from the previous ones, their estimated depths and the
    executed motion; a measured point farther than ``gate`` from its prediction means the
    sensor is not seeing the same target (half of it hidden, a wrong quadrilateral picked) and
    the run stops as features lost, before any command is computed from it. None disables it.
    """
    law.reset()
    estimator = estimator or TriangulationDepthEstimator()
    out = LoopResult(converged=False, steps=0, reason="max_steps")
    if desired is None:
        obs_d = sensor.observe(target, T_desired)
        if obs_d.features is None:
            out.reason = f"features_lost: at the desired pose: {obs_d.reason}"
            return out
        desired = obs_d.features
    out.desired = desired
    if hasattr(sensor, "reset"):  # the desired capture is not the previous frame of the run
        sensor.reset()

    try:
        T = mover.start(T_initial)
    except MotionRefused as e:
        out.reason = f"motion_refused: {e}"
        return out
    out.poses.append(T)
    state = getattr(mover, "state", None)
    if state is not None:
        out.mover_states.append(state())

    def sense(T: SE3, hint=None) -> FeatureSet | None:
        obs = sensor.observe(target, T, hint) if hint is not None else sensor.observe(target, T)
        out.observations.append(obs)
        if obs.features is None:
            out.reason = f"features_lost: {obs.reason}"
        return obs.features

    f = sense(T)
    if f is None:
        return out
    motions = [SE3.Trans(np.asarray(active_step_mm, float) * 1e-3)] if active_step_mm is not None else []
    for k in range(max_steps + len(motions)):
        if k >= len(motions):  # a servo step
            try:
                res = law.step(f, desired, estimator.estimate)
            except ServoInputError as e:
                out.reason = f"input_error: {e}"
                return out
            out.results.append(res)
            out.depths.append(estimator.estimate)
            if on_step is not None:
                on_step(out.steps, res)
            if res.converged:
                out.converged, out.reason = True, "converged"
                return out
            step = SE3.Exp(res.twist)
            out.steps += 1
        else:
            step = motions[k]
        try:
            T, executed = mover.move(T, step)
        except MotionRefused as e:
            out.reason = f"motion_refused: {e}"
            return out
        out.poses.append(T)
        if state is not None:
            out.mover_states.append(state())
        # the gate checks the sensing with the estimator's own depths: a ScaledDepthEstimator's
        # factor models an error in what the *law* is given, not in the sensing
        predicted = predict_points(f, getattr(estimator, "inner", estimator).estimate, executed)
        f_new = sense(T, predicted)
        if f_new is None:
            return out
        dev = None if (gate is None or predicted is None) else float(np.max(np.linalg.norm(f_new.points - predicted, axis=1)))
        if dev is not None and dev > gate:
            out.observations[-1] = Observation(None, f"inconsistent with the executed motion (a point is {dev:.3f} from its prediction > gate {gate})", out.observations[-1].min_border_px)
            out.reason = f"features_lost: {out.observations[-1].reason}"
            return out
        out.depth_reports.append(estimator.update(f, f_new, executed))
        f = f_new
    return out


def run_feature_loop(
    law: ServoLaw,
    target: RectangleTarget,
    T_desired: SE3,
    T_initial: SE3,
    estimator: DepthEstimator | None = None,
    max_steps: int = 100,
    active_step_mm=PAPER_ACTIVE_STEP_MM,
    camera: Camera | None = None,
    noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
) -> LoopResult:
    """Feature-level loop: :class:`ExactSensor` (exact desired features) and :class:`IdealMover`."""
    sensor = ExactSensor(camera or Camera.Example(), noise_px, rng or np.random.default_rng(0))
    desired = ExactSensor(sensor.camera).observe(target, T_desired).features
    return run_loop(law, target, T_desired, T_initial, sensor, IdealMover(), estimator, max_steps, active_step_mm, desired=desired)
