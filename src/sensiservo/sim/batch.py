"""The feature-level closed loop for N scenes at once: the batched engine of campaigns.

:func:`run_batch` runs what :func:`~sensiservo.sim.loop.run_loop` runs with an
:class:`~sensiservo.sim.sensors.ExactSensor`, an :class:`~sensiservo.sim.movers.IdealMover`
and a :class:`~sensiservo.control.TriangulationDepthEstimator` -- the active step, the servo
steps, the prediction gate and the divergence guard (the same functions: :mod:`.gate`,
:mod:`.guard`), every stop reason (:mod:`.stops`) -- for N scenes in arrays of shape
``(N, ...)``, and gives each scene the same result as the single-scene loop (to rounding;
tested on whole trajectories and on campaign rows). Each scene may have its own initial pose, noise stream
(its own seeded generator, drawn in the single loop's order), believed intrinsics and
hand-eye error, so a campaign's trials map one-to-one onto scenes.

Where the time goes is batched: one OpenCV call projects every scene's corners, the servo
laws run as one compiled loop over scenes (:mod:`~sensiservo.control.kernels`), the depth
estimator's compiled update (``kernels.triangulation_update``, the single estimator's default)
loops over scenes. Scenes that stop drop
out of the arrays. A scene whose step the kernel hands back (ill-conditioned matrix, bad
depth) takes the reference law for that step, as a single step would.

Supported: every law (:data:`BATCH_METHODS`) -- ``proposed`` and ``ibvs`` through their
compiled kernels, ``2.5d`` and ``pbvs`` through :mod:`~sensiservo.control.batched` (OpenCV per
scene, the rest batched, each scene with its own law state) -- and the triangulation depth
estimator (optionally scaled, as :class:`ScaledDepthEstimator`). Anything else raises
``ValueError`` and campaigns run those trials one by one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from spatialmath import SE3

from ..control import ClassicalIBVS, DepthEstimate, PartiallyDecoupledIBVS, ServoInputError, ServoLaw, TriangulationDepthEstimator, kernels
from ..control.batched import batched_law
from ..control.visibility import keep_in_view
from ..features import FeatureSet
from ..robot.kinematics import se3_exp
from ..features.geometry import area_distances, directed_lines, line_angle_cs, polygon_line_directions, polygon_lines
from ..vision import Camera
from . import stops
from .gate import GATE, predict_points, rejected
from .guard import Guard, depth_median, feature_error
from .active import AUTO, resolve_active_step
from .scene import RectangleTarget
from .batch_movers import BatchIdealMover
from .sensors import border_px

__all__ = ["BATCH_METHODS", "BatchResult", "run_batch", "se3_exp", "se3_matrices"]

BATCH_METHODS = ("proposed", "ibvs", "2.5d", "pbvs")


def se3_matrices(poses) -> np.ndarray:
    """``(N, 4, 4)`` homogeneous matrices of a list of ``SE3`` (or one multi-valued ``SE3``)."""
    return np.stack([np.asarray(T.A, dtype=float) for T in poses])


@dataclass
class BatchResult:
    """Per scene: what :class:`~sensiservo.sim.loop.LoopResult` would say, as arrays."""

    converged: np.ndarray  # (N,) bool
    steps: np.ndarray  # (N,) servo steps executed (the active step not counted)
    reason: list[str]  # (N,) stop reasons (sim.stops), the single loop's wording
    poses: np.ndarray  # (N, 4, 4) final true camera poses in the target frame
    min_border_px: np.ndarray  # (N,)
    monitor_steps: np.ndarray  # (N,) steps on which the monitor reduced the rotation gain
    moved: np.ndarray  # (N,) bool: at least one motion executed (the active step)
    started: np.ndarray | None = None  # (N,) bool: the mover put the camera at its initial pose (None: all)
    twists: list[np.ndarray] = field(default_factory=list)  # per scene, (steps, 6), if recorded

    def __post_init__(self) -> None:
        if self.started is None:
            self.started = np.ones(len(self.converged), bool)

    @property
    def features_lost(self) -> np.ndarray:
        return np.array([stops.kind_of(r) == stops.FEATURES_LOST for r in self.reason])


class _Scenes:
    """Per-scene sensing and estimator state, indexed by scene number."""

    def __init__(self, n_scenes: int, n: int, m: int, window: int):
        self.window = window
        self.count = np.zeros(n_scenes, dtype=int)  # views in the triangulation window
        self.R = np.zeros((n_scenes, window, 3, 3))
        self.t = np.zeros((n_scenes, window, 3))
        self.rays = np.zeros((n_scenes, window, n, 3))
        self.normals = np.zeros((n_scenes, window, m, 3))
        self.zp = np.full((n_scenes, n), np.nan)
        self.z0 = np.full((n_scenes, m), np.nan)
        self.lt = np.full((n_scenes, m), np.nan)


class _BatchTriangulation:
    """:class:`TriangulationDepthEstimator` over the active scenes: the compiled update
    (``kernels.triangulation_update``, the single estimator's default) looped over scenes, then
    the estimator's acceptance rules vectorized."""

    def __init__(self, proto: TriangulationDepthEstimator, st: _Scenes):
        self.proto, self.st = proto, st

    def update(self, idx: np.ndarray, Pb, Lb, Pa, La, motion: np.ndarray, areas) -> None:
        st, est = self.st, self.proto
        k, n, m = len(idx), Pa.shape[1], La.shape[1]
        zp, okp, z0, lt, okl = np.empty((k, n)), np.empty((k, n), bool), np.empty((k, m)), np.empty((k, m)), np.empty((k, m), bool)
        status = np.empty(k, np.int64)
        kernels.triangulation_update_batch(
            st.R, st.t, st.rays, st.normals, st.count, idx.astype(np.int64), Pb, Lb, Pa, La,
            np.ascontiguousarray(motion[:, :3, :3]), np.ascontiguousarray(motion[:, :3, 3]),
            est.min_translation, est.min_parallax, zp, okp, z0, lt, okl, status,
        )  # fmt: skip
        inf = status == kernels.T_INFORMATIVE  # the others keep every estimate
        if inf.any():
            self._merge(idx[inf], Pa[inf], La[inf], areas, zp[inf], okp[inf], z0[inf], okl[inf], lt[inf])

    def _merge(self, sc, P, L, areas, zp, okp, z0, okl, lt):
        st, est = self.st, self.proto
        okp, okl = est.accept(zp, okp), est.accept(z0, okl)  # the estimator's own acceptance rule
        oklt = okl.copy() & np.isfinite(lt)
        for i in np.flatnonzero(~(okl & oklt).all(axis=1)):  # rare: an edge without parallax
            fs = FeatureSet(points=P[i], lines=L[i], areas=areas)
            z0[i], okl[i], lt[i], oklt[i] = est.lines_from_points(fs, zp[i], okp[i], z0[i], okl[i], lt[i], oklt[i], [])
        st.zp[sc] = np.where(okp, zp, st.zp[sc])
        st.z0[sc] = np.where(okl, z0, st.z0[sc])
        st.lt[sc] = np.where(oklt, lt, st.lt[sc])
        missing = ~(np.isfinite(st.zp[sc]).all(1) & np.isfinite(st.z0[sc]).all(1) & np.isfinite(st.lt[sc]).all(1))
        for i in np.flatnonzero(missing):  # rare: a feature never estimated (the estimator's fallback)
            s = sc[i]
            fs = FeatureSet(points=P[i], lines=L[i], areas=areas)
            st.zp[s], st.z0[s], st.lt[s] = est.fill_missing(fs, st.zp[s], st.z0[s], st.lt[s], [])


class _BatchSensor:
    """:class:`ExactSensor` for many scenes: true projection, per-scene noise, per-scene
    believed intrinsics (scenes with the same intrinsics are normalized in one call)."""

    def __init__(self, target: RectangleTarget, camera: Camera, noise_px: float, rngs, believed):
        self.target, self.camera, self.noise_px, self.rngs = target, camera, float(noise_px), rngs
        # scenes with the same believed intrinsics are normalized in one OpenCV call
        keys = [None if b is None else (b.fx, b.fy, b.cx, b.cy, tuple(b.distortion)) for b in believed]
        ids: dict = {}
        self.group = np.array([ids.setdefault(k, len(ids)) for k in keys], dtype=int)
        first = {g: s for s, g in reversed(list(enumerate(self.group)))}
        self.group_camera = [believed[first[g]] or camera for g in range(len(ids))]
        self.X = target.corners()

    def observe(self, T: np.ndarray, idx: np.ndarray):
        """Features of scenes ``idx`` at camera poses ``T (k, 4, 4)``: points, lines ``(k, 4, 2)``,
        border margins ``(k,)`` and the loss reason per scene (None: seen)."""
        cam = self.camera
        R, t = T[:, :3, :3], T[:, :3, 3]
        P = np.matmul(self.X[None] - t[:, None, :], R)  # R^T (X - t) per corner, as RectangleTarget.corners_camera
        behind = np.any(P[..., 2] <= 0, axis=1)
        k = len(idx)
        n = self.X.shape[0]
        uv = np.full((k, n, 2), np.nan)
        front = ~behind
        if front.any():
            Pf = P[front]
            uv[front] = cam.project((Pf[..., :2] / Pf[..., 2:3]).reshape(-1, 2)).reshape(-1, n, 2)
        with np.errstate(invalid="ignore"):
            border = border_px(uv, cam)
        border[behind] = -np.inf
        reason = [None] * k
        for i in np.flatnonzero(behind):
            reason[i] = "a corner is behind the camera"
        for i in np.flatnonzero(~behind & (border < 0)):
            reason[i] = "a corner left the image"
        seen = np.array([r is None for r in reason])
        if self.noise_px > 0:
            for i in np.flatnonzero(seen):  # each scene's own stream, in the single loop's order
                uv[i] = uv[i] + self.rngs[idx[i]].normal(0.0, self.noise_px, (n, 2))
        self.uv = uv  # the measured corners (px) of this call, for the active step's choice
        xy = np.full_like(uv, np.nan)
        rows = np.flatnonzero(seen)
        g = self.group[idx[rows]]
        for gid in np.unique(g):
            r = rows[g == gid]
            xy[r] = self.group_camera[gid].normalize(uv[r].reshape(-1, 2)).reshape(-1, n, 2)
        lines = np.full_like(xy, np.nan)
        if seen.any():
            lines[seen] = polygon_lines(xy[seen])
        return xy, lines, border, reason


def _law_inputs(law: ServoLaw):
    if isinstance(law, PartiallyDecoupledIBVS):
        if law.use_lambda_theta:
            raise ValueError("run_batch: the proposed law with use_lambda_theta has no compiled kernel")
        return "proposed"
    if isinstance(law, ClassicalIBVS):
        return "ibvs"
    if batched_law(law, 0) is not None:  # the pose-based laws (control.batched)
        return law.name
    raise ValueError(f"run_batch: no batched kernel for the {law.name!r} law; batched methods: {', '.join(BATCH_METHODS)}")


def run_batch(
    law: ServoLaw,
    target: RectangleTarget,
    T_desired: SE3,
    T_initial: list[SE3] | np.ndarray,
    camera: Camera | None = None,
    noise_px: float = 0.0,
    seeds: list[int] | None = None,
    believed: list[Camera | None] | None = None,
    hand_eye_error: list[SE3 | None] | None = None,
    estimator: TriangulationDepthEstimator | None = None,
    depth_scale: float = 1.0,
    max_steps: int = 100,
    active_step_mm=AUTO,
    gate: float | None = GATE,
    guard: Guard | None = Guard(),
    record: bool = False,
    mover=None,
) -> BatchResult:
    """Run ``law`` from each initial pose in ``T_initial`` (list of SE3 or ``(N, 4, 4)``) toward
    ``T_desired``, as ``run_loop(law, target, T_desired, T_initial[i], ExactSensor(camera,
    noise_px, default_rng(seeds[i]), believed[i]), IdealMover(hand_eye_error[i]), estimator)``
    with ``ScaledDepthEstimator(estimator, depth_scale)`` when the scale is not 1.

    The desired features are observed from ``T_desired`` by each scene's sensor (so with noise
    they use the scene's first draws, as in ``sensiservo run``). ``estimator``: a fresh
    :class:`TriangulationDepthEstimator` whose settings are used (default settings if None).
    ``gate`` and ``guard``: as in ``run_loop``. ``record``: keep every scene's twists
    (``BatchResult.twists``). ``mover``: a batched mover of :mod:`.batch_movers` for the N
    scenes (default: :class:`~.batch_movers.BatchIdealMover` of ``hand_eye_error``;
    :class:`~.batch_movers.BatchArmMover`: the UP6, as ``ArmMover``).
    """
    kind = _law_inputs(law)
    law.reset()
    camera = camera or Camera.Example()
    T = se3_matrices(T_initial) if not isinstance(T_initial, np.ndarray) else np.array(T_initial, dtype=float)
    N = len(T)
    seeds = [0] * N if seeds is None else list(seeds)
    believed = [None] * N if believed is None else list(believed)
    he = [None] * N if hand_eye_error is None else list(hand_eye_error)
    if not (len(seeds) == len(believed) == len(he) == N):
        raise ValueError("run_batch: seeds, believed and hand_eye_error need one entry per initial pose")
    proto = estimator or TriangulationDepthEstimator()
    if not isinstance(proto, TriangulationDepthEstimator) or proto.estimate is not None:
        raise ValueError("run_batch: estimator must be a fresh TriangulationDepthEstimator")
    if not (np.isfinite(depth_scale) and depth_scale > 0):
        raise ValueError("run_batch: depth_scale must be finite and > 0")
    mover = mover if mover is not None else BatchIdealMover(he)
    # one generator per scene, shared by its sensor and its arm as run_method shares one (~50 us each: only when drawn)
    rngs = [np.random.default_rng(s) for s in seeds] if noise_px > 0 or mover.needs_rng else None
    sensor = _BatchSensor(target, camera, noise_px, rngs, believed)

    out = BatchResult(
        converged=np.zeros(N, bool), steps=np.zeros(N, int), reason=[stops.MAX_STEPS] * N, poses=T.copy(),
        min_border_px=np.full(N, np.inf), monitor_steps=np.zeros(N, int), moved=np.zeros(N, bool),
        twists=[[] for _ in range(N)] if record else [],
    )
    all_idx = np.arange(N)
    # desired features: each scene's sensor at the desired pose (its noise stream's first draws)
    Pd, Ld, _, rd = sensor.observe(np.repeat(np.asarray(T_desired.A, float)[None], N, 0), all_idx)
    alive = np.ones(N, bool)
    for i, r in enumerate(rd):
        if r is not None:
            out.reason[i], alive[i] = stops.at_desired_pose(r), False
    idx = all_idx[alive]
    if len(idx):  # the mover puts each camera at its initial pose (the arm: as near as it can)
        T[idx], refused = mover.start(idx, T[idx], rngs)
        for i, r in enumerate(refused):
            if r is not None:
                out.reason[idx[i]], alive[idx[i]] = stops.reason(stops.MOTION_REFUSED, r), False
                out.started[idx[i]] = False
    out.poses = T
    d_ref = np.maximum(np.sqrt((T[:, :3, 3] ** 2).sum(-1)), np.linalg.norm(T_desired.t))
    watch = None if guard is None else guard.watch(d_ref)
    areas = target.areas
    # each scene's desired view in the oriented form the law uses, computed once for the run
    Dd = polygon_line_directions(Pd, Ld)  # lines run corner j -> j+1
    Ldo = directed_lines(Ld, Dd)
    Ldcs = line_angle_cs(Ldo)  # FeatureSet.oriented_line_cs of each scene
    d1, d2 = area_distances(Pd, Ldo, areas)
    Sd = d1 * d2  # FeatureSet.area_values of each scene's desired view
    desired = (Pd, Ld, Dd, Ldo, Ldcs, Sd)

    def sense(idx, Tk):
        xy, lines, border, reason = sensor.observe(Tk, idx)
        out.min_border_px[idx] = np.minimum(out.min_border_px[idx], border)
        ok = np.ones(len(idx), bool)
        for i, r in enumerate(reason):
            if r is not None:
                out.reason[idx[i]], ok[i] = stops.reason(stops.FEATURES_LOST, r), False
        return xy, lines, ok

    idx = all_idx[alive]
    P, L, ok = sense(idx, T[idx])
    size = (sensor.camera.width, sensor.camera.height)
    # each scene's active step from its own first measured corners, as run_loop chooses it
    steps_mm = [resolve_active_step(active_step_mm, sensor.uv[i], size) for i in np.flatnonzero(ok)]
    idx, P, L = idx[ok], P[ok], L[ok]
    n = target.corners().shape[0]
    st = _Scenes(N, n, n, proto.window)  # a closed polygon: as many lines as corners
    tri = _BatchTriangulation(proto, st)
    ar = PartiallyDecoupledIBVS.areas_array(areas)
    # the field-of-view rule with each scene's believed camera (as make_law gives each trial's law)
    fov = None
    if kind == "proposed" and law.field_of_view is not None:
        fov = ([law.field_of_view.with_camera(c) for c in sensor.group_camera], sensor.group)
    prm = law.kernel_params() if kind in ("proposed", "ibvs") else batched_law(law, N)  # the pose-based laws: their per-scene state
    active = None if active_step_mm is None else np.array(steps_mm).reshape(-1, 3) * 1e-3  # rows follow idx
    n_motions = 0 if active is None else 1
    for k in range(max_steps + n_motions):
        if len(idx) == 0:
            break
        if k >= n_motions:  # a servo step for every live scene
            Zp, Zl = st.zp[idx] * depth_scale, st.z0[idx] * depth_scale
            twist, keep = _servo(law, kind, prm, ar, areas, P, L, [a[idx] for a in desired], Zp, Zl, st.lt[idx] / depth_scale, idx, out, fov)
            idx, P, L, twist = idx[keep], P[keep], L[keep], twist[keep]
            if record:
                for i, s in enumerate(idx):
                    out.twists[s].append(twist[i])
            step = se3_exp(twist)
            if watch is not None and len(idx):  # the divergence guard, before the step is executed
                dist = np.sqrt(((T[idx] @ step)[:, :3, 3] ** 2).sum(-1))
                stop = watch.check(idx, feature_error(P, Pd[idx]), depth_median(st.zp[idx], st.z0[idx]), dist)
                go = np.array([r is None for r in stop], bool)
                for i in np.flatnonzero(~go):
                    out.reason[idx[i]] = stop[i]
                idx, P, L, step, twist = idx[go], P[go], L[go], step[go], twist[go]
            out.steps[idx] += 1
        else:
            step = np.repeat(np.eye(4)[None], len(idx), 0)
            step[:, :3, 3] = active  # the first motion: idx is still every scene seen at the start
            twist = np.concatenate([active, np.zeros_like(active)], axis=1)
        if len(idx) == 0:
            break
        # the mover: the new true poses and the motion it reports (what the estimator and the gate get)
        T_new, step, refused = mover.move(idx, T[idx], step, twist)
        go = np.array([r is None for r in refused], bool)
        if k >= n_motions:  # a refused servo step: the law's fallback step, once (run_loop's rule)
            _fallback(law, mover, idx, np.flatnonzero(~go), T, P, L, desired, st.zp[idx] * depth_scale, st.z0[idx] * depth_scale, areas, T_new, step, go)
        for i in np.flatnonzero(~go):
            out.reason[idx[i]] = stops.reason(stops.MOTION_REFUSED, refused[i])
        T[idx[go]] = T_new[go]
        idx, P, L, step = idx[go], P[go], L[go], step[go]
        if len(idx) == 0:
            break
        out.moved[idx] = True
        # the prediction gate, with the estimator's own (unscaled) depths
        predicted, usable = predict_points(P, st.zp[idx], step[:, :3, :3], step[:, :3, 3])
        P_new, L_new, ok = sense(idx, T[idx])
        if gate is not None:
            bad, dev = rejected(P_new, P, st.zp[idx], step[:, :3, :3], step[:, :3, 3], usable, gate)
            bad &= ok
            for i in np.flatnonzero(bad):
                out.reason[idx[i]] = stops.reason(stops.FEATURES_LOST, stops.gate_rejected(dev[i], gate))
            ok &= ~bad
        idx, P, L, P_new, L_new, step = idx[ok], P[ok], L[ok], P_new[ok], L_new[ok], step[ok]
        if len(idx):
            tri.update(idx, P, L, P_new, L_new, step, areas)
        P, L = P_new, L_new
    out.poses = T
    if record:
        out.twists = [np.array(t).reshape(-1, 6) for t in out.twists]
    return out


def _ibvs_twists(ibvs, P, Pd, Zp, Zl, L, Ld, D, Dd, areas):
    """Classical IBVS's twists ``(k, 6)`` and convergence flags ``(k,)`` for ``k`` scenes, as
    ``ibvs.step`` gives them one by one: the compiled kernel, the reference step where the
    kernel hands over, NaN where IBVS refuses the input."""
    res = np.empty((len(P), kernels.IBVS.size))
    kernels.ibvs_step_batch(P, Pd, Zp, *ibvs._params(), res)
    r = kernels.IBVS.view(res)
    tw, conv = r.twist.copy(), r.converged != 0
    for i in np.flatnonzero(r.status != kernels.STATUS_OK):
        cur = FeatureSet(points=P[i], lines=L[i], areas=areas, directions=D[i])
        des = FeatureSet(points=Pd[i], lines=Ld[i], areas=areas, directions=Dd[i])
        try:
            ref = ibvs.reference_step(cur, des, DepthEstimate(Zp[i], Zl[i]))
            tw[i], conv[i] = ref.twist, ref.converged
        except ServoInputError:
            tw[i] = np.nan
    return tw, conv


def _keep_in_view(law, fov, P, Pd, Zp, Zl, twist, idx, areas, D, Dd, L, Ld):
    """The proposed law's field-of-view rule (``control.visibility``) for scenes ``idx``, each
    with its own believed camera (``fov = (FieldOfViews, group per scene)``), as
    ``PartiallyDecoupledIBVS.step`` applies it: the IBVS twists of the scenes that need them
    (:func:`_ibvs_twists`; NaN: the law's own twist)."""
    ibvs = law.ibvs()

    def ibvs_twists(rows):
        return _ibvs_twists(ibvs, P[rows], Pd[rows], Zp[rows], Zl[rows], L[rows], Ld[rows], D[rows], Dd[rows], areas)[0]

    fovs, group = fov
    return keep_in_view(fovs, group[idx], P, Zp, Pd, twist, ibvs_twists)[0]


def _fallback(law, mover, idx, rows, T, P, L, desired, Zp, Zl, areas, T_new, step, go):
    """``ServoLaw.fallback_step`` for the scenes ``idx[rows]`` whose step the mover refused, as
    ``run_loop`` takes it: the proposed law's IBVS step (not when IBVS reads converged or
    refuses the input), tried once; where the mover takes it, ``T_new``, ``step`` and ``go``
    are updated in place."""
    if not getattr(law, "refusal_fallback", False) or not len(rows):
        return
    Pd, Ld, Dd = (a[idx[rows]] for a in desired[:3])
    Pr, Lr = P[rows], L[rows]
    tw, conv = _ibvs_twists(law.ibvs(), Pr, Pd, Zp[rows], Zl[rows], Lr, Ld, polygon_line_directions(Pr, Lr), Dd, areas)
    ok = np.all(np.isfinite(tw), axis=1) & ~conv
    r2 = rows[ok]
    if not len(r2):
        return
    T2, step2, refused = mover.move(idx[r2], T[idx[r2]], se3_exp(tw[ok]), tw[ok])
    taken = np.array([r is None for r in refused], bool)
    T_new[r2[taken]], step[r2[taken]], go[r2[taken]] = T2[taken], step2[taken], True


def _servo(law, kind, prm, ar, areas, P, L, desired, Zp, Zl, Zlt, idx, out, fov=None):
    """One law step for every live scene (``desired``: the live scenes' ``(Pd, Ld, Dd, Ldo,
    Ldcs, Sd)``; ``fov``: the scenes' fields of view for the proposed law's rule, ``(list of
    FieldOfView, group index per scene)``); returns (twists (k, 6), keep mask)."""
    k = len(idx)
    Pd, Ld, Dd, Ldo, Ldcs, Sd = desired
    D = polygon_line_directions(P, L)  # lines run corner j -> j+1
    if kind == "proposed":
        res = np.empty((k, kernels.PROPOSED.size))
        sw = np.empty((k, len(areas)))
        kernels.proposed_step_batch(P, directed_lines(L, D), Pd, Ldo, Ldcs, Sd, Zp, Zl, ar, prm, res, sw)
        r = kernels.PROPOSED.view(res)
        monitor = r.gain < law.gain_rotation
    elif kind == "ibvs":
        res = np.empty((k, kernels.IBVS.size))
        kernels.ibvs_step_batch(P, Pd, Zp, *prm, res)
        r = kernels.IBVS.view(res)
        monitor = np.zeros(k, bool)
    if kind in ("proposed", "ibvs"):
        status, conv, twist = r.status, r.converged.copy(), r.twist.copy()
        reference = lambda s, cur, des, dep: law.reference_step(cur, des, dep)  # noqa: E731
    else:  # the pose-based laws (control.batched: OpenCV scene by scene, the rest at once)
        twist, conv, ok = prm.step(idx, P, Pd)
        status, conv, monitor = np.where(ok, kernels.STATUS_OK, kernels.STATUS_ILL), conv.astype(float), np.zeros(k, bool)
        reference = prm.reference  # the law's reference step with the scene's own state
    keep = np.ones(k, bool)
    for i in np.flatnonzero(status != kernels.STATUS_OK):  # the reference path, as a single step
        s = idx[i]
        cur = FeatureSet(points=P[i], lines=L[i], areas=areas, directions=D[i])
        des = FeatureSet(points=Pd[i], lines=Ld[i], areas=areas, directions=Dd[i])
        try:
            r = reference(s, cur, des, DepthEstimate(Zp[i], Zl[i], Zlt[i]))
        except ServoInputError as e:
            out.reason[s], keep[i] = stops.reason(stops.INPUT_ERROR, e), False
            continue
        twist[i], conv[i] = r.twist, r.converged
        monitor[i] = bool(r.diagnostics.monitor)
    out.monitor_steps[idx] += monitor & keep
    live = keep & (conv == 0)
    if kind == "proposed" and law.field_of_view is not None and live.any():
        twist = twist.copy()
        r = np.flatnonzero(live)
        twist[r] = _keep_in_view(law, fov, P[r], Pd[r], Zp[r], Zl[r], twist[r], idx[r], areas, D[r], Dd[r], L[r], Ld[r])
    done = keep & (conv != 0)
    for i in np.flatnonzero(done):
        out.converged[idx[i]], out.reason[idx[i]] = True, stops.CONVERGED
    return twist, keep & ~done
