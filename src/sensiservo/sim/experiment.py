"""The paper's experiment (§IV) for any scenario: every method from the same initial pose, with
the same noise seed, the paper's gains, limits and thresholds, then a summary.

This is what ``sensiservo run`` executes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from spatialmath import SE3

from ..control import (
    PBVS,
    ClassicalIBVS,
    DifferentialDepthEstimator,
    HybridVS,
    PartiallyDecoupledIBVS,
    ScaledDepthEstimator,
    ServoLaw,
    StepLimits,
    TriangulationDepthEstimator,
)
from ..control.visibility import FieldOfView
from .gate import GATE
from .loop import LoopResult, run_loop
from .movers import IdealMover
from .sensors import ExactSensor
from .scenario import Scenario
from .summary import RunSummary

__all__ = ["METHODS", "PAPER_METHODS", "PAPER_RESULTS", "check_methods", "parse_methods", "make_law", "MethodRun", "run_method", "summary_row"]

METHODS = ("proposed", "2.5d", "ibvs", "pbvs")
PAPER_METHODS = ("proposed", "2.5d", "ibvs")

# §IV-B and §IV-C: steps and final end-effector errors (mm, deg) of the real experiment.
PAPER_RESULTS = {
    "proposed": {"steps": 13, "final_error": (-2.53, 2.63, -1.67, 0.26, -0.04, 0.20)},
    "2.5d": {"steps": 16, "final_error": (3.81, 5.41, 5.35, 0.76, -0.30, 0.77)},
    "ibvs": {"steps": 16, "final_error": (-14.95, 8.49, 11.44, 1.20, -1.05, -1.64)},
}


def check_methods(methods) -> tuple[str, ...]:
    """``methods`` as a tuple; ``ValueError`` naming any that is not one of :data:`METHODS`."""
    methods = tuple(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"unknown method {', '.join(bad)}; choose from {', '.join(METHODS)} or all")
    return methods


def parse_methods(text: str) -> tuple[str, ...]:
    """A comma-separated list of methods, or ``all`` (the paper's three), checked.

    >>> parse_methods("ibvs, proposed"), parse_methods("all")
    (('ibvs', 'proposed'), ('proposed', '2.5d', 'ibvs'))
    """
    if text.strip() == "all":
        return PAPER_METHODS
    return check_methods(m.strip() for m in text.split(",") if m.strip())


def make_law(method: str, sc: Scenario) -> ServoLaw:
    """The law of ``method`` with the scenario's gains and thresholds."""
    check_methods((method,))
    kw = dict(gain_rotation=sc.servo.lambda_w_tc, gain_translation=sc.servo.lambda_v_tc, thresholds=sc.thresholds())
    if sc.servo.preset == "paper":  # §IV-B/C: every method's steps clipped per axis
        kw["limits"] = StepLimits(rule="per_axis")
    if method == "proposed":
        if sc.servo.preset == "default":  # the field-of-view rule: the controller's camera, the loop's gate
            kw["field_of_view"] = FieldOfView(sc.believed_camera(), GATE)
        return PartiallyDecoupledIBVS.preset(sc.servo.preset, **kw)
    if method == "ibvs":
        return ClassicalIBVS(**kw)
    if method == "2.5d":
        return HybridVS(desired_distance=sc.desired.distance_mm * 1e-3, **kw)
    tgt = sc.rectangle()  # a marker's side, not the rectangle fields
    return PBVS(target_width=tgt.width, target_height=tgt.height, **kw)


def make_estimator(sc: Scenario):
    est = DifferentialDepthEstimator() if sc.servo.depth == "paper" else TriangulationDepthEstimator()
    return est if sc.servo.depth_scale == 1.0 else ScaledDepthEstimator(est, sc.servo.depth_scale)


@dataclass
class MethodRun:
    method: str
    result: LoopResult
    T_desired: SE3
    T_ec: SE3 = field(default_factory=SE3)  # camera in the end-effector frame (identity: no arm)
    T_bt: SE3 | None = None  # target in the robot base (None: no arm)
    images: list = field(default_factory=list)  # the rendered frames (``keep_images``), one per rendered view
    desired_image: object = None  # the rendered desired view, when the world's sensor kept it (MuJoCo)
    world_views: dict = field(default_factory=dict)  # third-person RGB views of the world, "first" / "final" (MuJoCo, ``keep_images``)
    timings: dict = field(default_factory=dict)  # MuJoCo: wall times (s) of each rendering ("render_s") and each move's physics ("physics_s")


def run_method(
    method: str, sc: Scenario, features_only: bool = True, seed: int | None = None, on_step=None, arm: bool = True, keep_images: bool = False,
    compiled_arm: bool = True,
) -> MethodRun:
    """One method on the scenario. The noise generator is seeded with ``seed`` (default the
    scenario's), the same for every method, so all see the same noise sequence. ``arm``: move
    the camera with the UP6 (pose commands, eq. 36, IK); False: the ideal mover.
    ``keep_images`` (image mode): keep the rendered frames in ``MethodRun.images`` (the report's
    camera views; 2 MB a frame at the default camera). A scenario with ``[world] kind = "mujoco"``
    runs in MuJoCo (:mod:`sensiservo.sim.mujoco`: its sensor and its arm; ``arm`` is ignored); in
    its velocity mode a step is a frame and the budget ``max_steps`` seconds (``max_steps x rate_hz`` frames).
    ``compiled_arm``: the arm on the closed-form IK (default); False: the reference arm on
    roboticstoolbox's LM (:class:`~sensiservo.robot.PoseCommandArm`, the tests' oracle)."""
    seed = sc.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    target, cam, believed = sc.rectangle(), sc.true_camera(), sc.believed_camera()
    if sc.world.kind == "mujoco":  # the world's own sensor and mover (its arm, always)
        from .mujoco import world_devices  # mujoco: heavy, only for this world

        sensor, mover, world = world_devices(sc, rng, features_only, keep_images)
        mover.keep_view = keep_images  # a third-person view at the first pose, for the report
        T_ec, T_bt = world.T_fc, world.T_wt
    elif features_only:
        sensor = ExactSensor(cam, sc.camera.pixel_noise_px, rng, believed)
    else:
        from .image_sensor import ImageSensor  # the renderer and the finder: only for image runs

        sensor = ImageSensor(cam, sc.render.settings(), rng, believed, keep_images=keep_images)
    if sc.world.kind == "mujoco":
        pass
    elif arm:
        from .arm_mover import ArmMover  # the arm's setup solves IK: only with the arm

        mover = ArmMover.for_scenario(sc, rng, compiled=compiled_arm)
        T_ec, T_bt = mover.setup.T_ec, mover.setup.T_base_target
    else:
        mover, T_ec, T_bt = IdealMover(sc.hand_eye_error()), SE3(), None
    res = run_loop(
        make_law(method, sc),
        target,
        sc.desired_pose(),
        sc.initial_pose(),
        sensor,
        mover,
        make_estimator(sc),
        max_steps=sc.servo.max_steps if sc.world.kind != "mujoco" or sc.world.mode == "step" else int(np.ceil(sc.servo.max_steps * sc.world.rate_hz)),
        on_step=on_step,
    )
    run = MethodRun(method, res, sc.desired_pose(), T_ec, T_bt, list(getattr(sensor, "images", ())), getattr(sensor, "desired_image", None))
    if sc.world.kind == "mujoco":
        run.timings = {"render_s": list(getattr(sensor, "render_s", ())), "physics_s": list(mover.physics_s)}
    if sc.world.kind == "mujoco" and keep_images:
        run.world_views = {"first": mover.first_view, "final": world.render_view()} if mover.first_view is not None else {}
    return run


def summary_row(run: MethodRun) -> dict:
    """The contract row of ``summary.json`` for one method (``steps`` counts the active step, as the paper does)."""
    s = RunSummary.from_loop(run.result, run.T_desired, run.T_ec)
    return {
        "method": run.method,
        "converged": s.converged,
        "steps": s.steps,
        "final_error": s.error_dict(),
        "min_border_margin_px": s.min_border_px,
        "features_lost": s.features_lost,
        "stop_reason": s.stop_reason,
    }
