"""The closed loop: sense -> estimate depth -> servo law -> execute, until done.

The paper's §IV-B procedure: an *active* first step (default (-20, -10, 0) mm, no rotation)
to initialise the depth estimates, then servo steps until the law reports convergence, the
features are lost, the robot refuses a command, the divergence guard stops the run, or
``max_steps`` is reached (the stop reasons: :mod:`~sensiservo.sim.stops`).

What senses and what moves are pluggable:

- a *sensor* turns the camera pose into features (:mod:`~sensiservo.sim.sensors`:
  :class:`~sensiservo.sim.sensors.ExactSensor`, exact projection plus optional pixel noise;
  :class:`~sensiservo.sim.image_sensor.ImageSensor` renders and runs the vision pipeline);
- a *mover* executes a camera step and reports the executed motion the depth estimator
  needs (:mod:`~sensiservo.sim.movers`: :class:`~sensiservo.sim.movers.IdealMover`, exactly
  the commanded increment; :class:`~sensiservo.sim.arm_mover.ArmMover` goes through eq. (36),
  inverse kinematics and joint limits).

Every view is checked by the prediction gate (:mod:`~sensiservo.sim.gate`) and every servo
step by the divergence guard (:mod:`~sensiservo.sim.guard`) before it is executed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from spatialmath import SE3

from ..control import DepthEstimator, ServoInputError, ServoLaw, StepResult, TriangulationDepthEstimator
from ..control.depth import matrix_update
from ..features import FeatureSet
from ..features.poses import pose_matrix
from ..robot.kinematics import se3_exp
from ..vision import Camera
from . import stops
from .active import AUTO, PAPER_ACTIVE_STEP_MM, resolve_active_step
from .gate import GATE, predict_points, rejected
from .guard import Guard, depth_median, feature_error
from .movers import IdealMover, MotionRefused, Mover, matrix_mover
from .scene import RectangleTarget, pose_error_mm_deg
from .sensors import ExactSensor, Observation, Sensor, matrix_observe

__all__ = ["LoopResult", "run_loop", "run_feature_loop", "refused_note", "PAPER_ACTIVE_STEP_MM"]


def refused_note(reason) -> str:
    """The step note of a step the mover refused and the law's fallback replaced."""
    return f"the mover refused the step ({reason}); the law's fallback step (classical IBVS) was executed"



@dataclass
class LoopResult:
    converged: bool
    steps: int  # servo steps executed (the active step not counted)
    reason: str  # a stop reason of sim.stops: "converged", "max_steps", "features_lost: ...", ...
    # true camera poses in the target frame, from the initial one, as 4 x 4 matrices (``poses``: as SE3)
    pose_matrices: list[np.ndarray] = field(default_factory=list)
    observations: list[Observation] = field(default_factory=list)
    results: list[StepResult] = field(default_factory=list)
    depth_reports: list = field(default_factory=list)
    depths: list = field(default_factory=list)  # the estimate used by each servo step
    mover_states: list[dict] = field(default_factory=list)  # per pose: what the mover reports (joints, end-effector pose)
    desired: FeatureSet | None = None
    _poses: list[SE3] = field(default_factory=list, init=False, repr=False, compare=False)

    @property
    def poses(self) -> list[SE3]:
        """The true camera poses (target frame) as ``SE3``, built on first use: the loop itself
        carries matrices (:mod:`sensiservo.features.poses`)."""
        if len(self._poses) != len(self.pose_matrices):
            self._poses = [SE3(A, check=False) for A in self.pose_matrices]
        return self._poses

    @property
    def features(self) -> list[FeatureSet]:
        return [o.features for o in self.observations if o.features is not None]

    @property
    def min_border_px(self) -> float:
        return min((o.min_border_px for o in self.observations), default=float("inf"))

    @property
    def features_lost(self) -> bool:
        return stops.kind_of(self.reason) == stops.FEATURES_LOST

    def final_error(self, T_desired: SE3) -> tuple[float, float]:
        """(translation error (m), rotation error (rad)) of the last pose w.r.t. ``T_desired``
        (the norms of :func:`~sensiservo.sim.scene.pose_error_mm_deg`)."""
        e = pose_error_mm_deg(T_desired, self.poses[-1])
        return 1e-3 * float(np.linalg.norm(e[:3])), float(np.radians(np.linalg.norm(e[3:])))


def run_loop(
    law: ServoLaw,
    target: RectangleTarget,
    T_desired: SE3,
    T_initial: SE3,
    sensor: Sensor,
    mover: Mover,
    estimator: DepthEstimator | None = None,
    max_steps: int = 100,
    active_step_mm=AUTO,
    desired: FeatureSet | None = None,
    on_step=None,
    gate: float | None = GATE,
    guard: Guard | None = Guard(),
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

    ``active_step_mm``: the first, active step (§IV-B) that initialises the depths: a 3-vector
    (mm, camera frame), None, or ``"auto"`` (default): the paper's (-20, -10, 0) mm unless the
    measured corners are too near the borders it moves them toward, then the opposite step,
    then a step back along the optical axis (:mod:`sensiservo.sim.active`).

    ``guard``: the divergence guard's thresholds (:class:`~sensiservo.sim.guard.Guard`: the
    workspace, the depth estimate, the feature error's growth), checked on every servo step
    before it is executed. None disables it.
    """
    law.reset()
    estimator = estimator or TriangulationDepthEstimator()
    # the hot path speaks 4 x 4 matrices; a sensor, mover or estimator of the SE3 protocols only is adapted
    observe, (start, move), update = matrix_observe(sensor), matrix_mover(mover), matrix_update(estimator)
    # the gate and the guard check the estimator's own depths: a ScaledDepthEstimator's factor
    # models an error in what the *law* is given, not in the sensing
    own = getattr(estimator, "inner", estimator)
    out = LoopResult(converged=False, steps=0, reason=stops.MAX_STEPS)
    T_d = pose_matrix(T_desired)
    if desired is None:
        obs_d = observe(target, T_d)
        if obs_d.features is None:
            out.reason = stops.at_desired_pose(obs_d.reason)
            return out
        desired = obs_d.features
    out.desired = desired
    if hasattr(sensor, "reset"):  # the desired capture is not the previous frame of the run
        sensor.reset()

    try:
        T = start(pose_matrix(T_initial))
    except MotionRefused as e:
        out.reason = stops.reason(stops.MOTION_REFUSED, e)
        return out
    out.pose_matrices.append(T)
    state = getattr(mover, "state", None)
    if state is not None:
        out.mover_states.append(state())
    watch = None if guard is None else guard.watch(np.array([max(np.linalg.norm(T[:3, 3]), np.linalg.norm(T_d[:3, 3]))]))
    scene = np.zeros(1, dtype=int)

    def sense(T: np.ndarray, hint=None) -> FeatureSet | None:
        obs = observe(target, T, hint)
        out.observations.append(obs)
        if obs.features is None:
            out.reason = stops.reason(stops.FEATURES_LOST, obs.reason)
        return obs.features

    f = sense(T)
    if f is None:
        return out
    first = out.observations[-1]
    active = resolve_active_step(active_step_mm, first.corners_px, first.image_size)
    motions = [] if active is None else [np.concatenate([active * 1e-3, np.zeros(3)])]  # the active step's twist
    for k in range(max_steps + len(motions)):
        if k >= len(motions):  # a servo step
            try:
                res = law.step(f, desired, estimator.estimate)
            except ServoInputError as e:
                out.reason = stops.reason(stops.INPUT_ERROR, e)
                return out
            out.results.append(res)
            out.depths.append(estimator.estimate)
            if on_step is not None:
                on_step(out.steps, res)
            if res.converged:
                out.converged, out.reason = True, stops.CONVERGED
                return out
            twist = res.twist
            step = se3_exp(twist[None])[0]  # SE3.Exp, compiled
            if watch is not None:
                z = own.estimate
                zmed = np.full(1, np.nan) if z is None else depth_median(z.points, z.lines_z0)[None]
                err = feature_error(f.points, desired.points)[None]
                (stop,) = watch.check(scene, err, zmed, np.array([np.linalg.norm(T[:3, :3] @ step[:3, 3] + T[:3, 3])]))
                if stop is not None:  # the step is not executed
                    out.reason = stop
                    return out
            out.steps += 1
        else:
            twist = motions[k]
            step = se3_exp(twist[None])[0]  # a pure translation
        try:
            T, executed = move(T, step, twist)
        except MotionRefused as e:  # a world's refusal may name its own kind (reach, collision, physics)
            alt = law.fallback_step(f, desired, estimator.estimate) if k >= len(motions) else None
            moved = None
            if alt is not None and not alt.converged:  # the law's fallback step, once (ServoLaw.fallback_step)
                try:
                    moved = move(T, se3_exp(alt.twist[None])[0], alt.twist)
                except MotionRefused:
                    pass
            if moved is None:
                out.reason = stops.reason(getattr(e, "kind", stops.MOTION_REFUSED), e)
                return out
            T, executed = moved
            res.diagnostics.notes.append(refused_note(e))
        out.pose_matrices.append(T)
        if state is not None:
            out.mover_states.append(state())
        z = own.estimate
        predicted, usable = None, False
        if z is not None and len(z.points) == f.n_points:
            predicted, usable = predict_points(f.points, z.points, executed[:3, :3], executed[:3, 3])
        f_new = sense(T, predicted if usable else None)
        if f_new is None:
            return out
        if gate is None or not usable:
            bad, dev = False, None
        else:
            bad, dev = rejected(f_new.points, f.points, z.points, executed[:3, :3], executed[:3, 3], usable, gate)
        if bad:
            out.observations[-1] = Observation(None, stops.gate_rejected(float(dev), gate), out.observations[-1].min_border_px)
            out.reason = stops.reason(stops.FEATURES_LOST, out.observations[-1].reason)
            return out
        out.depth_reports.append(update(f, f_new, executed))
        f = f_new
    return out


def run_feature_loop(
    law: ServoLaw,
    target: RectangleTarget,
    T_desired: SE3,
    T_initial: SE3,
    estimator: DepthEstimator | None = None,
    max_steps: int = 100,
    active_step_mm=AUTO,
    camera: Camera | None = None,
    noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
) -> LoopResult:
    """Feature-level loop: :class:`ExactSensor` (exact desired features) and :class:`IdealMover`."""
    sensor = ExactSensor(camera or Camera.Example(), noise_px, rng or np.random.default_rng(0))
    desired = ExactSensor(sensor.camera).observe(target, T_desired).features
    return run_loop(law, target, T_desired, T_initial, sensor, IdealMover(), estimator, max_steps, active_step_mm, desired=desired)
