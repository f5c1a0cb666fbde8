"""The speed figures of docs/performance.md (``sensiservo bench``), measured in one process.

Every figure is a median over repeated timings after a warm-up (the machine may be shared:
compare ratios from one run). OpenCV runs on one thread, so the per-frame and per-step
figures are per core; the campaign figure uses every core, as ``sensiservo campaign`` does.

======================  =====================================================================
key                     what is timed
======================  =====================================================================
proposed_step_us        ``PartiallyDecoupledIBVS.step`` (4 lines, 4 points, 1 area; monitor,
                        limits, diagnostics), a perturbed view of the paper's rectangle
ibvs_step_us            ``ClassicalIBVS.step`` with 4 points (ViSP's 4-point IBVS)
batched_scene_step_us   the proposed step on N = 10,000 scenes at once, per scene
vision_frame_ms         feature extraction of one 1626x1238 frame in the closed loop (local
                        search around the prediction, ``vision.extract.track``)
render_frame_ms         rendering one 1626x1238 frame (homography, distortion, blur, noise)
feature_sim_steps_per_s the feature-level closed loop of one scene (``run_loop``: exact sensor
                        with 0.3 px noise, triangulation depth, ideal mover), servo steps per s
campaign_trials_per_min ``sensiservo campaign`` defaults (feature level, UP6 arm, the paper's
                        three methods, all cores: the batched engine), trials per minute;
                        ``campaign_trial_engine_trials_per_min`` the same on the per-trial
                        engine in the same run, ``campaign_batch_speedup`` their ratio (both
                        in :func:`measure`'s result and the table, not in the JSON contract)
mujoco_step_ms          one step of the paper's proposed run in the MuJoCo world (step mode,
                        images): MuJoCo's rendering of the 1626x1238 frame with the lens
                        distortion, blur and noise, plus the physics until the arm settles
                        (``mujoco_render_ms`` + ``mujoco_physics_ms``, medians over the steps)
visp_ibvs_step_us       ViSP's ``vpServo::computeControlLaw`` (4 points, current interaction
                        matrix), timed now by ``benchmarks/visp/visp_ibvs_bench.cpp`` built
                        against the installed ViSP (``benchmarks/references.py``, which
                        ``sensiservo bench`` loads from a source checkout); None without them
cli_cold_start_s        wall time of ``sensiservo run --features-only --method proposed
                        --no-report`` in a new process (:func:`cli_cold_start`)
======================  =====================================================================

The references (ViSP, MVTB) are measured in the same run, never taken from elsewhere: a ratio
is only as good as the two timings' sharing one machine and one moment. Their plumbing (a C++
harness built against ViSP, MVTB loaded if installed) lives in the repository's ``benchmarks/``,
not in the installed package: :func:`measure` takes it as ``references``.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import cv2
import numpy as np
from spatialmath import SE3

from ..control import (
    PBVS,
    HybridVS,
    ClassicalIBVS,
    DepthEstimate,
    PartiallyDecoupledIBVS,
    Thresholds,
    TriangulationDepthEstimator,
    kernels,
)
from ..control.batched import BatchedHybrid, BatchedPBVS
from ..features import FeatureSet
from ..sim import Envelope, ExactSensor, IdealMover, RectangleTarget, run_loop
from ..sim import campaign as cp
from ..sim.batch import run_batch
from ..sim.render import RenderSettings, render
from ..sim.experiment import run_method
from ..sim.scenario import Scenario, WorldCfg, paper_desired_pose
from ..vision import Camera
from ..vision.extract import extract, track

__all__ = ["KEYS", "measure", "machine", "law_steps", "batched_steps", "batched_scenes", "visp_scene", "vision_and_render", "feature_loops", "campaign_time", "campaign_rate", "cli_cold_start", "mujoco_steps", "block_time", "per_call", "law_calls", "batched_calls", "batched_pose_calls", "batched_pose_steps"]

KEYS = (
    "proposed_step_us",
    "ibvs_step_us",
    "batched_scene_step_us",
    "vision_frame_ms",
    "render_frame_ms",
    "feature_sim_steps_per_s",
    "campaign_trials_per_min",
    "mujoco_step_ms",
    "visp_ibvs_step_us",
    "cli_cold_start_s",
    "machine",
)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    import numba  # heavy (LLVM): only for its version string

    return f"{platform.system()} {platform.machine()}, {cpu}, {cores} cores, Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"


def block_time(fn: Callable[[], object], calls: int) -> float:
    """Mean time (s) of ``calls`` calls, no warm-up."""
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls


def per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` blocks of the mean time (s) of ``calls`` calls."""
    for _ in range(max(10, calls // 5)):
        fn()
    blocks = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        blocks.append((time.perf_counter() - t0) / calls)
    return float(np.median(blocks))


def _poses():
    """The paper's rectangle, its desired camera pose and a perturbed current one."""


    target = RectangleTarget()
    T_des = paper_desired_pose(target)
    return target, T_des, T_des * SE3.Trans(0.02, -0.01, -0.06) * SE3.RPY(0.04, -0.03, 0.08)


def _scene():

    target, T_des, T = _poses()
    sensor = ExactSensor()
    desired = sensor.observe(target, T_des).features
    current = sensor.observe(target, T).features
    z = target.corners_camera(T)[:, 2] * 1.05  # a 5 % depth error, as after estimation
    return target, T_des, current, desired, DepthEstimate(z, z.copy())


def visp_scene() -> np.ndarray:
    """The harness's input, ``(8, 3)``: the 4 current points of :func:`_scene` (normalized
    ``x, y`` and their true depth ``Z``), then the 4 desired ones."""

    target, T_des, T = _poses()
    rows = []
    for pose in (T, T_des):
        p = ExactSensor().observe(target, pose).features.points
        rows.append(np.column_stack([p, target.corners_camera(pose)[:, 2]]))
    return np.vstack(rows)


def law_calls() -> dict[str, tuple[Callable[[], object], int]]:
    """The single-scene steps to time: name -> (call, calls per block relative to 1)."""

    _, _, cur, des, dep = _scene()
    law, ibvs = PartiallyDecoupledIBVS(), ClassicalIBVS()
    law_ref, ibvs_ref = PartiallyDecoupledIBVS(), ClassicalIBVS()
    law_ref.engine = ibvs_ref.engine = "reference"
    pc, pd, pz = FeatureSet(points=cur.points), FeatureSet(points=des.points), DepthEstimate(dep.points)
    return {
        "proposed_step_us": (lambda: law.step(cur, des, dep), 1),
        "proposed_step_us_reference": (lambda: law_ref.step(cur, des, dep), 10),
        "ibvs_step_us": (lambda: ibvs.step(pc, pd, pz), 1),
        "ibvs_step_us_reference": (lambda: ibvs_ref.step(pc, pd, pz), 10),
    }


def law_steps(calls: int = 2000, repeats: int = 9) -> dict[str, float]:
    """Single-scene steps (us): the compiled default and the NumPy reference of both laws."""
    return {k: 1e6 * per_call(fn, max(200, calls // div), repeats) for k, (fn, div) in law_calls().items()}


def batched_scenes(n_scenes: int = 10_000) -> tuple:
    """The arguments of ``kernels.proposed_step_batch`` (before its outputs) for ``n_scenes``
    distinct scenes drawn from 256 views of the default envelope: ``P, L, Pd, Ld, Ldcs, Sd,
    Zp, Zl, areas, params``."""

    target, T_des, _, des, _ = _scene()
    rng = np.random.default_rng(0)
    sensor = ExactSensor()
    views = []
    while len(views) < 256:
        T = Envelope().sample(rng, target, T_des)[1]
        views.append((sensor.observe(target, T).features, target.corners_camera(T)[:, 2]))
    pick = rng.integers(0, len(views), n_scenes)
    P = np.stack([views[i][0].points for i in pick])
    L = np.stack([views[i][0].oriented_lines for i in pick])  # the form the law's kernel takes
    Zp = np.stack([views[i][1] for i in pick])
    Pd, Ld, Ldcs, Sd = (np.ascontiguousarray(np.repeat(a[None], n_scenes, 0)) for a in (des.points, des.oriented_lines, des.oriented_line_cs, des.area_values()))
    law = PartiallyDecoupledIBVS()
    return P, L, Pd, Ld, Ldcs, Sd, Zp, Zp.copy(), law.areas_array(des.areas), law.kernel_params()


def batched_calls(n_scenes: int = 10_000) -> dict[str, Callable[[], object]]:
    """The compiled batched laws on ``n_scenes`` distinct scenes: name -> one batch step."""

    args = batched_scenes(n_scenes)
    P, Pd, Zp = args[0], args[2], args[6]
    ibvs = ClassicalIBVS()
    out_p, sw = np.empty((n_scenes, kernels.PROPOSED.size)), np.empty((n_scenes, 1))
    out_i = np.empty((n_scenes, kernels.IBVS.size))
    return {
        "batched_scene_step_us": lambda: kernels.proposed_step_batch(*args, out_p, sw),
        "batched_ibvs_scene_step_us": lambda: kernels.ibvs_step_batch(P, Pd, Zp, *ibvs.kernel_params(), out_i),
    }


def batched_steps(n_scenes: int = 10_000, repeats: int = 7) -> dict[str, float]:
    """The compiled batched laws on ``n_scenes`` distinct scenes, us per scene-step."""
    return {k: 1e6 * per_call(fn, 1, repeats) / n_scenes for k, fn in batched_calls(n_scenes).items()}


def batched_pose_calls(n_scenes: int = 1_000) -> dict[str, Callable[[], object]]:
    """The pose-based laws' batched steps (``control.batched``: 2.5-D VS, PBVS) on the first
    ``n_scenes`` scenes of :func:`batched_scenes`: name -> one batch step. Their OpenCV calls
    stay one per scene, so a scene costs tens of us: 1,000 scenes time them well. After the
    first call (the warm-up) each scene holds its normal / desired pose, as in a run."""
    args = batched_scenes(n_scenes)
    P, Pd = args[0], args[2]
    target = _scene()[0]
    idx = np.arange(n_scenes)
    hyb = BatchedHybrid(HybridVS(desired_distance=0.48), n_scenes)
    pbvs = BatchedPBVS(PBVS(target.width, target.height), n_scenes)
    return {"batched_hybrid_scene_step_us": lambda: hyb.step(idx, P, Pd), "batched_pbvs_scene_step_us": lambda: pbvs.step(idx, P, Pd)}


def batched_pose_steps(n_scenes: int = 1_000, repeats: int = 5) -> dict[str, float]:
    """:func:`batched_pose_calls`, us per scene-step (median of ``repeats`` batch steps after a warm-up)."""
    return {k: 1e6 * per_call(fn, 1, repeats) / n_scenes for k, fn in batched_pose_calls(n_scenes).items()}


def vision_and_render(frames: int = 12) -> dict[str, float]:
    """ms per frame: render, full-frame extraction, closed-loop extraction (track); and their
    largest corner errors (px) against the true projection."""


    cam = Camera.Example()
    target, T_des, *_ = _scene()
    rng = np.random.default_rng(1)
    poses = [Envelope().sample(rng, target, T_des)[1] for _ in range(frames)]
    settings = RenderSettings()
    n_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        render(target, poses[0], cam, settings, rng)  # warm-up: the distortion maps
        t_r, t_f, t_t, e_f, e_t = [], [], [], [], []
        for T in poses:
            t0 = time.perf_counter()
            img = render(target, T, cam, settings, rng)
            t_r.append(time.perf_counter() - t0)
            P = target.corners_camera(T)
            uv = cam.project(P[:, :2] / P[:, 2:3])
            t0 = time.perf_counter()
            ex = extract(img, cam)
            t_f.append(time.perf_counter() - t0)
            guess = uv + rng.normal(0, 5, uv.shape)  # a prediction good to ~5 px, as in the loop
            t0 = time.perf_counter()
            tr = track(img, cam, guess)
            t_t.append(time.perf_counter() - t0)
            e_f.append(np.abs(ex.corners_px - uv).max() if ex.found else np.inf)
            e_t.append(np.abs(tr.corners_px - uv).max() if tr.found else np.inf)
    finally:
        cv2.setNumThreads(n_threads)
    return {
        "render_frame_ms": 1e3 * float(np.median(t_r)),
        "vision_full_frame_ms": 1e3 * float(np.median(t_f)),
        "vision_frame_ms": 1e3 * float(np.median(t_t)),
        "vision_full_frame_max_corner_err_px": float(max(e_f)),
        "vision_frame_max_corner_err_px": float(max(e_t)),
    }


def feature_loops(runs: int = 40, repeats: int = 3, batch_scenes: int = 2000) -> dict[str, float]:
    """Servo steps per second of the feature-level closed loop: one scene at a time
    (``run_loop``) and N scenes at once (``sim.batch.run_batch``), one core."""

    target, T_des, *_ = _scene()
    rng = np.random.default_rng(2)
    starts = [Envelope().sample(rng, target, T_des)[1] for _ in range(runs)]
    law = PartiallyDecoupledIBVS(thresholds=Thresholds.preset("tight"))

    def loops() -> int:
        n = 0
        for i, T0 in enumerate(starts):
            r = run_loop(law, target, T_des, T0, ExactSensor(noise_px=0.3, rng=np.random.default_rng(i)), IdealMover(), TriangulationDepthEstimator())
            n += r.steps + 1
        return n

    loops()
    ts, n = [], 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = loops()
        ts.append(time.perf_counter() - t0)
    many = [Envelope().sample(rng, target, T_des)[1] for _ in range(batch_scenes)]
    run_batch(law, target, T_des, many[:8], noise_px=0.3, seeds=range(8))
    tb, nb = [], 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        b = run_batch(law, target, T_des, many, noise_px=0.3, seeds=range(batch_scenes))
        tb.append(time.perf_counter() - t0)
        nb = int((b.steps + b.moved).sum())
    return {"feature_sim_steps_per_s": n / float(np.median(ts)), "batched_world_steps_per_s": nb / float(np.median(tb))}


def campaign_time(cfg, **execute_kw) -> tuple[float, int]:
    """Wall time (s) of one complete campaign ``cfg`` through ``campaign.execute`` into a
    temporary folder (pool start-up, trials and CSV writes; not the summary), and its failed rows."""

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "c"
        todo = cp.open_campaign(cfg, out)
        t0 = time.perf_counter()
        cp.execute(cfg, out, todo, **execute_kw)
        dt = time.perf_counter() - t0
        rows = cp.read_results(out / "results.csv", cfg.methods)
    if len(rows) != cfg.trials * len(cfg.methods):
        raise RuntimeError(f"campaign wrote {len(rows)} rows, expected {cfg.trials * len(cfg.methods)}")
    return dt, sum(1 for r in rows if r["status"] != "ok")


def campaign_rate(trials: int = 300, workers: int | None = None) -> dict[str, float]:
    """Trials per minute of ``sensiservo campaign`` defaults (feature level, the UP6 arm, the
    paper's three methods, every core: the batched engine), of the same campaign on the per-trial
    engine in the same run (``--engine trial``, a fifth of the trials) and their ratio, and of the
    batched engine with the ideal mover (proposed, ibvs, one process)."""

    workers = workers or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    warm = cp.CampaignConfig(trials=1)
    cp.run_trial(warm, cp.make_trial(warm, 0))  # imports, robot model, compiled kernels

    def rate(cfg, **kw) -> float:
        return 60.0 * cfg.trials / campaign_time(cfg, **kw)[0]

    n_batch = max(2 * workers, 20 * trials)  # a pool start-up (imports, ~2 s) amortised as in a real campaign
    batch = rate(cp.CampaignConfig(trials=n_batch), workers=workers, batch_size=max(1, n_batch // (2 * workers)))
    per_trial = rate(cp.CampaignConfig(trials=max(workers, trials // 5)), workers=workers, engine="trial")
    return {
        "campaign_trials_per_min": batch,
        "campaign_trial_engine_trials_per_min": per_trial,
        "campaign_batch_speedup": batch / per_trial,
        "campaign_batch_ideal_trials_per_min": rate(cp.CampaignConfig(trials=5 * trials, mover="ideal", methods=("proposed", "ibvs")), engine="batch"),
    }


def cli_cold_start(runs: int = 3) -> dict[str, float]:
    """Wall time (s) of ``sensiservo --help`` and of ``sensiservo run --features-only --method
    proposed --no-report`` in new processes (``python -m sensiservo.cli``), the median of ``runs``
    after one warm-up run (which fills the compiled-kernel cache, as any first use does)."""
    cmds = {
        "cli_help_s": ["--help"],
        "cli_cold_start_s": ["run", "--features-only", "--method", "proposed", "--no-report", "--quiet"],
    }
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for key, args in cmds.items():
            ts = []
            for k in range(runs + 1):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "sensiservo.cli", *args, *(["--out", str(Path(d) / f"o{k}")] if args[0] == "run" else [])], cwd=d, capture_output=True, check=True)
                ts.append(time.perf_counter() - t0)
            out[key] = float(np.median(ts[1:]))
    return out


def mujoco_steps(runs: int = 1) -> dict[str, float]:
    """Per-step wall times of the MuJoCo world: the paper's proposed method, step mode, images
    (``runs`` runs after a warm-up one that builds the world and its GL context; the world
    imports mujoco only when it is built)."""
    sc = Scenario(world=WorldCfg(kind="mujoco"))
    render, physics = [], []
    for i in range(runs + 1):  # the first run warms up (the world, its GL context)
        t = run_method("proposed", sc, features_only=False).timings
        if i:
            render += t["render_s"][1:]  # the desired view is captured before the run
            physics += t["physics_s"]
    r, p = float(np.median(render)), float(np.median(physics))
    return {"mujoco_render_ms": 1e3 * r, "mujoco_physics_ms": 1e3 * p, "mujoco_step_ms": 1e3 * (r + p)}


def measure(quick: bool = False, on_stage: Callable[[str], None] | None = None, references: ModuleType | None = None) -> dict:
    """Every figure: the contract keys (:data:`KEYS`) plus the extra ones the table shows.

    ``references``: the repository's ``benchmarks/references.py`` (ViSP and MVTB, measured in
    this run: the law steps are then paired round by round with ViSP's); None: our figures
    only, the references' keys None with ``visp_note`` saying why."""
    stage = on_stage or (lambda s: None)
    k = 0.25 if quick else 1.0
    res: dict = {}
    calls = int(1000 * k) or 100
    if references is not None:
        stage("law steps (single and batched) and ViSP's, in alternating rounds")
        res.update(references.paired_steps(rounds=5 if quick else 15, calls=calls))
    else:
        stage("law steps (single and batched)")
        res.update(law_steps(calls=calls))
        res.update(batched_steps())
        res.update(visp_ibvs_step_us=None, visp_version=None, visp_note="no benchmarks/ folder (ViSP's harness is in a source checkout: sensiservo bench --benchmarks DIR)")
    stage("batched pose-based laws (2.5-D VS, PBVS)")
    res.update(batched_pose_steps(n_scenes=max(200, int(1000 * k))))
    stage("rendering and vision")
    res.update(vision_and_render(frames=max(4, int(12 * k))))
    stage("feature-level closed loops")
    res.update(feature_loops(runs=max(8, int(40 * k)), batch_scenes=max(200, int(2000 * k))))
    stage("campaigns")
    res.update(campaign_rate(trials=max(40, int(300 * k))))
    stage("the MuJoCo world")
    res.update(mujoco_steps(runs=1 if quick else 3))
    stage("command-line start-up")
    res.update(cli_cold_start(runs=2 if quick else 3))
    stage("MVTB reference (optional)")
    m = (references.mvtb_reference() if references is not None else None) or {"mvtb_ibvs_step_us": None, "mvtb_ibvs_sim_step_us": None, "mvtb_version": None}
    res.update({key: m[key] for key in ("mvtb_ibvs_step_us", "mvtb_ibvs_sim_step_us", "mvtb_version")})
    res["machine"] = machine()
    return res
