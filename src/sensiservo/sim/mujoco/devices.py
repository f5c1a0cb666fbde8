"""The MuJoCo world behind the loop's seams: a :class:`MujocoMover` and a sensor.

- :class:`MujocoMover`, ``mode = "step"``: each camera step becomes a target pose of
  ``camera_body`` (eq. 36 through the believed hand-eye), joints by :meth:`MujocoWorld.ik`,
  executed by the position servos until the arm settles (:meth:`MujocoWorld.drive`); the
  executed motion is the one MuJoCo measured. ``mode = "velocity"``: at every frame
  (``rate_hz``) the law's twist, read as a velocity (m/s, rad/s: the gains are per second), is
  turned into joint velocities through the camera Jacobian (damped least squares, the joint
  speed limits, no motion toward a joint limit inside the margin), integrated into the position
  targets while the physics runs one frame period; ``latency_frames`` frames pass between a
  capture and its command. The loop's first move, the active step (§IV-B), is a displacement,
  not a velocity: it is made whole, at the velocity that makes it in one second
  (``rate_hz`` frames), before the first servo frame.
- :class:`MujocoImageSensor`: MuJoCo renders the camera's pinhole image, the scenario's lens
  distortion is applied by ``cv2.remap`` (so the pipeline's undistortion is exercised), then
  the ``[render]`` blur and noise; the project's vision pipeline measures it
  (:class:`~sensiservo.sim.image_sensor.ImageSensor`).
- :class:`MujocoExactSensor` (``--features-only``): the exact projection of the target corners
  from the camera pose MuJoCo reports, plus the scenario's pixel noise.

Both sensors, asked for a view from a pose the arm is not at (the desired view, captured
before the run), first put the arm there (:meth:`MujocoWorld.reach`, a kinematic placement).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
from spatialmath import SE3

from ..image_sensor import ImageSensor
from ...features.poses import rigid_inverse
from ..movers import MatrixMover, MotionRefused
from ..scene import RectangleTarget
from ..sensors import ExactSensor, Observation
from .world import (
    MujocoWorld,
    WorldError,
    WorldMotionRefused,
    _rotvec,
    builtin_model_path,
)

__all__ = ["MujocoMover", "MujocoImageSensor", "MujocoExactSensor", "world_devices", "world_for_scenario", "check_world_reach"]


def _ensure_at(world: MujocoWorld, T_tc: np.ndarray) -> None:
    """Put the arm where the camera is at ``T_tc`` (4 x 4) unless it is there already (1 um / 1 urad)."""
    E = rigid_inverse(world.camera_pose().A) @ T_tc
    if np.linalg.norm(E[:3, 3]) <= 1e-6 and np.linalg.norm(_rotvec(E[:3, :3])) <= 1e-6:
        return
    world.place(world.reach(SE3(T_tc, check=False), world.q))


def _unreachable(world: MujocoWorld, T_tc: np.ndarray) -> Observation | None:
    """None once the arm has put the camera at ``T_tc``; else the lost view that says why (both
    sensors observe from the camera pose MuJoCo then reports)."""
    try:
        _ensure_at(world, T_tc)
    except WorldError as e:
        return Observation(None, f"the arm cannot put the camera there: {e}", -np.inf)
    return None


@dataclass
class MujocoExactSensor(ExactSensor):
    """:class:`~sensiservo.sim.sensors.ExactSensor` on the camera pose MuJoCo reports."""

    world: MujocoWorld | None = None

    def observe_matrix(self, target: RectangleTarget, T_tc: np.ndarray, hint: np.ndarray | None = None) -> Observation:
        return _unreachable(self.world, T_tc) or super().observe_matrix(target, self.world.camera_pose().A, hint)


@dataclass
class MujocoImageSensor(ImageSensor):
    """:class:`~sensiservo.sim.image_sensor.ImageSensor` on MuJoCo's rendering (module docstring)."""

    world: MujocoWorld | None = None
    render_s: list = field(default_factory=list)  # wall time of each rendering (s)
    desired_image: np.ndarray | None = None  # the desired view (``keep_images``): kept when the run resets the sensor

    def reset(self) -> None:
        if self.keep_images and self.images:
            self.desired_image = self.images[0]
        super().reset()

    def observe_matrix(self, target: RectangleTarget, T_tc: np.ndarray, hint: np.ndarray | None = None) -> Observation:
        return _unreachable(self.world, T_tc) or super().observe_matrix(target, self.world.camera_pose().A, hint)

    def _render(self, target: RectangleTarget, T_tc: np.ndarray) -> np.ndarray:
        _ensure_at(self.world, T_tc)
        t0 = time.perf_counter()
        img = distorted_gray(self.world, self.camera)
        s = self.settings
        if s.blur_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), s.blur_px, borderType=cv2.BORDER_REPLICATE)
        if s.noise_gray > 0:
            img += self.rng.standard_normal(img.shape, dtype=np.float32) * np.float32(s.noise_gray)
        np.clip(img, 0.0, 255.0, out=img)
        img += 0.5
        self.render_s.append(time.perf_counter() - t0)
        return img.astype(np.uint8)


@lru_cache(maxsize=4)
def _distortion_maps(camera, pinhole) -> tuple[np.ndarray, np.ndarray]:
    """For every pixel of the (distorted) ``camera`` image, where it lies in the pinhole image."""
    from ..render import _pixel_grid  # the renderer's cached undistorted pixel grid

    xy, _ = _pixel_grid(camera)
    mx = (xy[..., 0] * np.float32(pinhole.fx) + np.float32(pinhole.cx)).astype(np.float32)
    my = (xy[..., 1] * np.float32(pinhole.fy) + np.float32(pinhole.cy)).astype(np.float32)
    return mx, my


def distorted_gray(world: MujocoWorld, camera) -> np.ndarray:
    """MuJoCo's image of the camera, grey (float32, 0-255), with ``camera``'s lens distortion."""
    rgb = world.render_rgb()
    gray = cv2.cvtColor(rgb.astype(np.float32), cv2.COLOR_RGB2GRAY)
    ph = world.pinhole
    if not any(camera.distortion):
        return np.ascontiguousarray(gray)
    mx, my = _distortion_maps(camera, ph)
    return cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


class MujocoMover(MatrixMover):
    """Moves the camera with the MuJoCo arm (module docstring). ``T_desired``: the arm first
    stands at the IK solution of the desired pose from its home posture (as the paper taught
    the desired view), then at the initial pose's, reached from there. ``hand_eye_error`` ``E``:
    the controller believes the camera is at ``T_fc E`` on ``camera_body``."""

    def __init__(
        self,
        world: MujocoWorld,
        T_desired: SE3,
        mode: str = "step",
        rate_hz: float = 30.0,
        latency_frames: int = 0,
        hand_eye_error: SE3 | None = None,
        joint_speed_limit=None,
        limit_margin: float = np.radians(2.0),
    ):
        if mode not in ("step", "velocity"):
            raise ValueError(f"mode must be 'step' or 'velocity', got {mode!r}")
        self.world, self.T_desired, self.mode = world, T_desired, mode
        self.rate_hz, self.latency_frames = float(rate_hz), int(latency_frames)
        self.T_fb = world.T_fc * hand_eye_error if hand_eye_error is not None else world.T_fc
        v = world.joint_speed_limits() if joint_speed_limit is None else joint_speed_limit
        self.joint_speed_limit = np.broadcast_to(np.asarray(v, float), (world.n,)).copy()
        self.limit_margin = float(limit_margin)
        self._queue: deque = deque()
        self._q_target: np.ndarray | None = None  # the position targets being integrated (velocity mode)
        self.max_joint_speed = 0.0  # largest commanded joint speed as a fraction of its limit (velocity mode)
        self.frames = 0  # frame periods simulated (velocity mode)
        self._active_pending = True  # the next move is the loop's active step (velocity mode: made whole)
        self.settle_s: list[float] = []  # simulated settling time per step (step mode)
        self.physics_s: list[float] = []  # wall time of the physics per move
        self.keep_view = False  # render a third-person view at the first pose (``first_view``)
        self.first_view: np.ndarray | None = None

    def start_matrix(self, T_tc: np.ndarray) -> np.ndarray:
        w = self.world
        w.reset()
        try:
            q_d = w.reach(self.T_desired, w.q_home)
            w.place(q_d)
            q_i = w.reach(SE3(T_tc, check=False), q_d)
        except WorldError as e:
            raise MotionRefused(str(e)) from None
        w.place(q_i)
        w.drive(q_i)
        self.first_view = w.render_view() if self.keep_view else None
        self._queue = deque(np.zeros(6) for _ in range(self.latency_frames))
        self.max_joint_speed, self._q_target = 0.0, None
        self._active_pending = True  # the loop's first move is the active step
        self.frames = 0
        return w.camera_pose().A

    def move_matrix(self, T_tc: np.ndarray, step: np.ndarray, twist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        w = self.world
        F0 = w.body_pose()
        t0 = time.perf_counter()
        try:
            if self.mode == "step":
                self._step(F0, step)
            else:  # the twist the loop commanded (the step's logarithm when not given)
                tw = twist if twist is not None else SE3(step, check=False).log(twist=True)
                if self._active_pending:  # the active step: a displacement, made in one second
                    for _ in range(max(1, int(round(self.rate_hz)))):
                        self._frame(tw, delay=False)
                else:
                    self._frame(tw)
            self._active_pending = False
        finally:
            self.physics_s.append(time.perf_counter() - t0)
        F1 = w.body_pose()
        Tb = self.T_fb.A
        executed = rigid_inverse(F0 @ Tb) @ F1 @ Tb
        return w.camera_pose().A, executed

    def _step(self, F0: np.ndarray, step: np.ndarray) -> None:
        w = self.world
        goal = F0 @ (self.T_fb * SE3(step, check=False) * self.T_fb.inv()).A
        try:
            q = w.ik(goal, w.q)
        except WorldError as e:
            raise WorldMotionRefused("reach", str(e)) from None
        self.settle_s.append(w.drive(q))

    def _frame(self, twist: np.ndarray, delay: bool = True) -> None:
        """One frame period with the camera velocity ``twist`` (camera frame, m/s and rad/s),
        or (``delay``) the one commanded ``latency_frames`` frames ago. The twist is of the
        believed camera frame; the arm's camera Jacobian is taken at the true one (the hand-eye
        error is the controller's)."""
        w = self.world
        self.frames += 1
        if delay:
            self._queue.append(np.asarray(twist, float))
            twist = self._queue.popleft()
        tw = np.asarray(twist, float)
        J = w.camera_jacobian()
        if self.T_fb is not w.T_fc:  # twist of the believed camera frame -> the true one
            tw = (w.T_fc.inv() * self.T_fb).Ad() @ tw
        qd = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), tw)
        q = w.q
        toward = ((q - w.lo < self.limit_margin) & (qd < 0)) | ((w.hi - q < self.limit_margin) & (qd > 0))
        qd[toward] = 0.0
        over = np.max(np.abs(qd) / self.joint_speed_limit)
        if over > 1:
            qd /= over  # the same direction, slower: every joint within its speed limit
        self.max_joint_speed = max(self.max_joint_speed, float(np.max(np.abs(qd) / self.joint_speed_limit)))
        dt = 1.0 / self.rate_hz
        m = w.model
        n = max(1, int(round(dt / m.opt.timestep)))
        q_t = self._q_target if self._q_target is not None else q
        for _ in range(n):
            q_t = np.clip(q_t + qd * m.opt.timestep, w.lo, w.hi)
            w._hold(q_t)
            w.step_physics(1)
        self._q_target = q_t

    def state(self) -> dict:
        w = self.world
        return {"q": w.q, "T_be": w.body_pose()}


# -- building the world of a scenario ---------------------------------------------------------------
def _pose(p) -> SE3:
    p = np.asarray(p, float)
    return SE3.Rt(SE3.EulerVec(np.radians(p[3:])).R, p[:3] * 1e-3)


def _model_path(model: str):
    return builtin_model_path(model.split(":", 1)[1]) if model.startswith("builtin:") else model


@lru_cache(maxsize=2)
def _world(model: str, camera_body: str, camera, T_fc: tuple, T_wt: tuple, target, board_size, board_gray, rect_gray) -> MujocoWorld:
    """One world per process and configuration (compiling the model and its renderer's GL
    context are built once; every run resets it)."""
    return MujocoWorld(_model_path(model), camera_body, camera, _pose(T_fc), _pose(T_wt), target, board_size, board_gray, rect_gray)


def world_for_scenario(sc) -> MujocoWorld:
    """The (cached) :class:`MujocoWorld` of a scenario's ``[world]``, ``[camera]``, ``[robot]``,
    ``[target]`` and ``[render]`` sections, reset to its home posture."""
    # roboticstoolbox (~2 s to import): only for the default hand-eye pose
    from ...robot import DEFAULT_T_EC

    r, wc, rs = sc.robot, sc.world, sc.render.settings()
    if sc.render.clutter:
        raise WorldError("[render] clutter is drawn by the project's renderer only; the MuJoCo world's board has none (set clutter = false)")
    he = r.hand_eye_pose_mm_deg
    if he is None:
        he = [*(DEFAULT_T_EC.t * 1e3), *np.degrees(DEFAULT_T_EC.log(twist=True)[3:])]
    key = lambda v: tuple(float(x) for x in v)  # noqa: E731
    w = _world(wc.model, wc.camera_body_name(), sc.true_camera(), key(he), key(r.board_pose_mm_deg), sc.rectangle(), rs.board_size_m, rs.board_gray, rs.rect_gray)
    w.reset()
    return w


def world_devices(sc, rng: np.random.Generator, features_only: bool = True, keep_images: bool = False):
    """``(sensor, mover, world)`` of a scenario in the MuJoCo world."""
    w = world_for_scenario(sc)
    cam, believed = sc.true_camera(), sc.believed_camera()
    if features_only:
        sensor = MujocoExactSensor(cam, sc.camera.pixel_noise_px, rng, believed, world=w)
    else:
        sensor = MujocoImageSensor(cam, sc.render.settings(), rng, believed, keep_images=keep_images, world=w)
    wc = sc.world
    mover = MujocoMover(w, sc.desired_pose(), wc.mode, wc.rate_hz, wc.latency_frames, sc.hand_eye_error())
    return sensor, mover, w


def check_world_reach(sc) -> None:
    """Raise :class:`WorldError` unless the MuJoCo arm reaches the desired pose from its home
    posture and the initial pose from there (what :meth:`MujocoMover.start` does)."""
    w = world_for_scenario(sc)
    q = w.q_home
    for what, T in (("desired", sc.desired_pose()), ("initial", sc.initial_pose())):
        try:
            q = w.reach(T, q)
        except WorldError as e:
            raise WorldError(f"{what} pose: the {w.path.stem} arm cannot reach it: {e}") from None
