"""The ``sensiservo`` command."""

from __future__ import annotations

import json
import sys
from datetime import datetime
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from . import __version__
from .calib.commands import app as calibrate_app

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Image-based visual servoing (Xu et al. 2017) and baselines.")
err = Console(stderr=True, soft_wrap=True)  # error messages must stay greppable, not wrapped
app.add_typer(calibrate_app, name="calibrate")


MOVERS = ("arm", "ideal")


def _fail(msg: str, code: int = 2):
    err.print(f"[bold red]error:[/] {msg}")
    raise typer.Exit(code=code)


@app.command()
def run(
    method: str = typer.Option("all", help="proposed | 2.5d | ibvs | pbvs | all (the paper's three) | a comma-separated list"),
    scenario: Path | None = typer.Option(None, help="scenario TOML file (default: the built-in paper scenario)"),
    seed: int | None = typer.Option(None, help="noise seed (default: the scenario's)"),
    out: Path | None = typer.Option(None, help="output folder (default ./sensiservo-out/<timestamp>/)"),
    features_only: bool = typer.Option(False, "--features-only", help="feature-level simulation: exact projection plus noise, no images"),
    mover: str = typer.Option("arm", help="arm: the UP6 model (pose commands, eq. 36, IK); ideal: the camera moves by exactly the command"),
    as_json: bool = typer.Option(False, "--json", help="print the summary JSON to stdout, nothing else"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress and no table"),
    report: bool = typer.Option(True, "--report/--no-report", help="also write the camera images, animations and report.html (docs/report.md)"),
) -> None:
    """Run the paper's experiment (§IV) in simulation: every method from the same initial pose."""
    from .sim.experiment import parse_methods, run_method, summary_row
    from .sim.scenario import load_scenario

    if mover not in MOVERS:
        _fail(f"unknown mover {mover!r}; choose from {', '.join(MOVERS)}")
    try:
        sc = load_scenario(scenario)
        if mover == "arm":
            sc.check_reach()  # before any run: an unreachable desired or initial pose exits 2
        methods = parse_methods(method)
    except ValueError as e:  # ScenarioError, or an unknown method
        _fail(str(e))
    seed = sc.seed if seed is None else seed
    out = out or Path("sensiservo-out") / datetime.now().strftime("%Y%m%d-%H%M%S")
    # a table of 12 columns needs more than the 80 columns rich assumes when not on a terminal
    console = Console(stderr=as_json, quiet=quiet, width=None if sys.stdout.isatty() else 160)
    show = not quiet

    if show and not as_json:
        _print_desired(console, sc)
    from .report.progress import progress_bar

    runs = []
    with progress_bar(quiet=quiet or as_json) as progress:
        for m in methods:
            task = progress.add_task(f"{m:>8}", total=sc.servo.max_steps)
            on_step = lambda k, r, t=task: progress.update(t, completed=k + 1)  # noqa: E731
            runs.append(run_method(m, sc, features_only=features_only, seed=seed, arm=mover == "arm", on_step=on_step, keep_images=report and not features_only))
            progress.update(task, completed=sc.servo.max_steps)
    summary = {"scenario": sc.name, "seed": int(seed), "results": [summary_row(r) for r in runs]}
    _write_outputs(out, sc, runs, summary, features_only=features_only, mover=mover, report=report)
    if as_json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
    elif show:
        _print_table(console, summary, features_only)
        console.print(f"figures, log.csv, summary.json{', camera images, animations and report.html' if report else ''} in [bold]{out}[/]")


def _print_desired(console: Console, sc) -> None:
    import numpy as np

    from .sim.scene import PAPER_DESIRED_CORNERS

    f = sc.rectangle().features(sc.desired_pose())
    t = Table(title="Desired features: simulated vs the paper's Tables I-II (normalized plane)")
    for c in ("feature", "simulated", "paper"):
        t.add_column(c, justify="right")
    paper_lines = [(0.1898, -90.94), (0.3646, -1.1153), (0.2269, 88.7526), (0.3170, 179.453)]
    for j, (r, th) in enumerate(paper_lines):
        t.add_row(f"line {j + 1} (rho, theta deg)", f"{f.lines[j, 0]:.4f}, {np.degrees(f.lines[j, 1]):.3f}", f"{r:.4f}, {th:.3f}")
    for i, n in enumerate("ABCD"):
        t.add_row(f"point {n} (x, y)", f"{f.points[i, 0]:.4f}, {f.points[i, 1]:.4f}", f"{PAPER_DESIRED_CORNERS[i, 0]:.4f}, {PAPER_DESIRED_CORNERS[i, 1]:.4f}")
    t.add_row("area (corner A)", f"{f.area_values()[0]:.4f}", "0.2013 (printed; 0.2840 from Table II)")
    console.print(t)


def _print_table(console: Console, summary: dict, features_only: bool) -> None:
    from .sim.experiment import PAPER_RESULTS
    from .sim.scene import POSE_ERROR_KEYS

    mode = "feature level" if features_only else "rendered images"
    t = Table(title=f"sensiservo run ({mode}, seed {summary['seed']}) vs the paper's experiment")
    for c in ("method", "source", "steps", "converged", "x mm", "y mm", "z mm", "rx deg", "ry deg", "rz deg", "min border px", "features lost"):
        t.add_column(c, justify="right")
    for r in summary["results"]:
        e = r["final_error"]
        t.add_row(
            r["method"], "sensiservo", str(r["steps"]), "yes" if r["converged"] else f"no ({r['stop_reason']})",
            *(f"{e[k]:.2f}" for k in POSE_ERROR_KEYS),
            f"{r['min_border_margin_px']:.0f}", "yes" if r["features_lost"] else "no",
        )
        p = PAPER_RESULTS.get(r["method"])
        if p:
            t.add_row("", "paper", str(p["steps"]), "yes", *(f"{v:.2f}" for v in p["final_error"]), "-", "no", style="dim")
    console.print(t)


def _write_outputs(out: Path, sc, runs, summary, features_only: bool = True, mover: str = "arm", report: bool = True) -> None:
    from .report import record_run, write_log_csv
    from .report.figures import plot_comparison, plot_run

    out.mkdir(parents=True, exist_ok=True)
    recs = [record_run(r.method, r.result, sc.rectangle(), sc.true_camera(), r.T_desired, r.T_ec, r.T_bt) for r in runs]
    for rec in recs:
        plot_run(rec, out)
    plot_comparison(recs, out / "comparison.png")
    write_log_csv(recs, out / "log.csv")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if report:
        from .report.run_report import write_camera_outputs, write_run_report

        files = write_camera_outputs(out, sc, runs, recs, features_only, summary["seed"])
        write_run_report(out, sc, summary, files, features_only, mover)


CAMERA_HELP = "camera file: TOML (width_px, height_px, fx, fy, cx, cy, distortion), OpenCV FileStorage .yaml/.xml or ROS camera_info .yaml; default: the built-in camera"


def _load_camera(path: Path | None):
    """The camera of ``--camera`` (None: ``Camera.Example()``); a bad file exits 2 naming the key."""
    from .vision import Camera
    from .vision.camera_files import CameraFileError

    if path is None:
        return Camera.Example()
    try:
        return Camera.load(path)
    except CameraFileError as e:
        _fail(f"--camera: {e}")


@app.command()
def features(
    image: Path = typer.Argument(..., help="image file (PNG, JPEG, PGM, ...)"),
    camera: Path | None = typer.Option(None, "--camera", help=CAMERA_HELP + "; for an image of another size, a nominal pinhole of that size"),
    as_json: bool = typer.Option(False, "--json", help="print exactly the JSON contract on stdout"),
    overlay: Path | None = typer.Option(None, "--overlay", help="write the image with the found lines and corners"),
    aspect: float | None = typer.Option(None, "--aspect", help="expected width/height of the rectangle (rejects other dark quadrilaterals)"),
) -> None:
    """Find the dark rectangle in an image file and print its features (sensiservo.vision.extract).

    corners_px come from the pixels alone; the normalized lines and area use --camera, or
    without it the built-in camera (1626 x 1238 images) or a nominal pinhole of the image's size
    (vision.nominal: 60 deg across, no distortion); stderr says which.
    """
    import math

    import cv2

    from .vision import Camera
    from .vision.extract import ExtractParams, draw_overlay, extract, to_json_dict
    from .vision.nominal import NOMINAL_HFOV_DEG, nominal_camera

    if aspect is not None and not (aspect > 0 and math.isfinite(aspect)):
        _fail(f"--aspect must be a positive number, got {aspect}")
    if not image.is_file():
        _fail(f"no such image file: {image}")
    img = cv2.imread(str(image), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        _fail(f"cannot read {image} as an image")
    if img.dtype != "uint8":  # 16-bit PNG/PGM: scale to 8 bits, the extractor works on uint8
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(1, int(img.max())))
    if img.ndim == 3 and img.shape[2] not in (1, 3, 4):
        _fail(f"{image}: {img.shape[2]} channels, expected grey, BGR or BGRA")
    h, w = img.shape[:2]
    if camera is not None:
        cam = _load_camera(camera)
        if (w, h) != (cam.width, cam.height):
            _fail(f"the image is {w}x{h} px but the camera in {camera} is {cam.width}x{cam.height}")
        err.print(f"camera: {camera}")
    elif (w, h) == (Camera.Example().width, Camera.Example().height):
        cam = Camera.Example()
        err.print("camera: the built-in camera (1626 x 1238, Camera.Example); give --camera for yours")
    else:
        cam = nominal_camera(w, h)
        err.print(f"camera: nominal pinhole {w} x {h}, {NOMINAL_HFOV_DEG:g} deg across, no distortion (lines and area indicative); give --camera for yours")
    ex = extract(img, cam, params=ExtractParams(aspect_ratio=aspect) if aspect else None)
    if overlay is not None:
        cv2.imwrite(str(overlay), draw_overlay(img, ex, cam))
    if as_json:
        sys.stdout.write(json.dumps(to_json_dict(ex)) + "\n")
        return
    console = Console()
    if not ex.found:
        console.print(f"[bold red]not found:[/] {ex.reason}")
        raise typer.Exit(code=1)
    t = Table(title=f"{image.name}: rectangle found")
    for c in ("feature", "pixel (u, v)", "normalized"):
        t.add_column(c, justify="right")
    for i, n in enumerate("ABCD"):
        t.add_row(f"point {n}", f"{ex.corners_px[i, 0]:.2f}, {ex.corners_px[i, 1]:.2f}", f"{ex.features.points[i, 0]:.5f}, {ex.features.points[i, 1]:.5f}")
    import numpy as np

    for j in range(4):
        t.add_row(f"line {j + 1} (rho, theta deg)", "", f"{ex.lines[j, 0]:.5f}, {np.degrees(ex.lines[j, 1]):.4f}")
    t.add_row("area (corner A)", "", f"{ex.area:.5f}")
    console.print(t)


@app.command()
def markers(
    image: Path = typer.Argument(..., help="image file (PNG, JPEG, PGM, ...)"),
    family: str = typer.Option("tag36h11", "--family", help="tag16h5 | tag25h9 | tag36h10 | tag36h11 | an ArUco dictionary (4x4_50 ... 7x7_1000, aruco_original, aruco_mip_36h12)"),
    camera: Path | None = typer.Option(None, "--camera", help=CAMERA_HELP.split("; default")[0] + ": the edge fit follows its distortion; default: no distortion, any image size"),
    as_json: bool = typer.Option(False, "--json", help='print exactly {"markers": [{"family", "id", "corners_px"}]} on stdout'),
) -> None:
    """Find the fiducial markers of a family in an image: id and sub-pixel corners (top-left, top-right, bottom-right, bottom-left as printed)."""
    import cv2

    from .vision.markers import MarkerError, detect_markers, dictionary, to_json_dict

    try:
        dictionary(family)
    except MarkerError as e:
        _fail(str(e))
    if not image.is_file():
        _fail(f"no such image file: {image}")
    img = cv2.imread(str(image), cv2.IMREAD_UNCHANGED)
    if img is None:
        _fail(f"cannot read {image} as an image")
    if img.dtype != "uint8":  # 16-bit PNG/PGM: scale to 8 bits, the detector works on uint8
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(1, int(img.max())))
    cam = None
    if camera is not None:
        cam = _load_camera(camera)
        if (img.shape[1], img.shape[0]) != (cam.width, cam.height):
            _fail(f"the image is {img.shape[1]}x{img.shape[0]} px but the camera is {cam.width}x{cam.height}")
    try:
        found = detect_markers(img, family, cam)
    except ValueError as e:  # an image layout the detector does not take (e.g. 2 channels)
        _fail(f"{image}: {e}")
    if as_json:
        sys.stdout.write(json.dumps(to_json_dict(found)) + "\n")
        return
    console = Console()
    if not found:
        console.print(f"[bold red]not found:[/] no {family} marker in {image.name}")
        raise typer.Exit(code=1)
    t = Table(title=f"{image.name}: {len(found)} {family} marker(s)")
    for c in ("id", "top-left (u, v)", "top-right", "bottom-right", "bottom-left"):
        t.add_column(c, justify="right")
    for m in found:
        t.add_row(str(m.id), *(f"{u:.2f}, {v:.2f}" for u, v in m.corners_px))
    console.print(t)


@app.command()
def track(
    source: str = typer.Argument(..., help="a folder of images (natural name order), a video file, an image, or a camera index (0, 1, ...)"),
    camera: Path | None = typer.Option(None, "--camera", help=CAMERA_HELP),
    jsonl: bool = typer.Option(False, "--jsonl", help='one JSON object per frame on stdout: {"frame", "found", "reason", "corners_px", "lines", "area"[, "twist"]}'),
    overlay: Path | None = typer.Option(None, "--overlay", help="write the annotated frames as an mp4v video (e.g. OUT.mp4)"),
    desired: Path | None = typer.Option(None, "--desired", help="desired view: a `sensiservo features --json` file or an image; adds each frame's open-loop servo twist (proposed law)"),
    depth_mm: float = typer.Option(480.0, "--depth-mm", help="constant depth of every feature for the twist (mm; the paper's desired distance)"),
    aspect: float | None = typer.Option(None, "--aspect", help="expected width/height of the rectangle (rejects other dark quadrilaterals)"),
    max_frames: int | None = typer.Option(None, "--max-frames", min=1, help="stop after this many frames (a camera streams until Ctrl-C)"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress and no summary"),
) -> None:
    """Follow the dark rectangle through an image stream: detect on the first frame, then the
    fast local search frame to frame, detection again after a loss (docs/vision.md)."""
    import os

    from .report.progress import progress_bar
    from .track_command import TrackInputError, load_desired, open_stream, track_stream
    from .vision.extract import ExtractParams

    if not (depth_mm > 0 and depth_mm < 1e6):
        _fail(f"--depth-mm must be a positive distance in mm, got {depth_mm}")
    cam = _load_camera(camera)
    params = ExtractParams(aspect_ratio=aspect) if aspect else None
    progress = progress_bar(quiet=quiet or jsonl, unit="frames")  # the one bar of every long command
    emit = (lambda rec: print(json.dumps(rec), flush=True)) if jsonl else None
    try:
        goal = load_desired(desired, cam, params) if desired is not None else None
        src = open_stream(source)
        if goal is not None and not quiet:
            err.print(f"twist: the proposed law (PartiallyDecoupledIBVS defaults), open loop, every depth {depth_mm:g} mm (--depth-mm); [vx, vy, vz] m and [wx, wy, wz] rad per step, camera frame")
        with progress:
            task = progress.add_task("track", total=src.count)
            stats = track_stream(src, cam, emit, overlay, goal, depth_mm, params, max_frames,
                                 on_frame=lambda s: progress.update(task, completed=s.frames, description=f"track: found {s.found}"))  # fmt: skip
    except TrackInputError as e:
        _fail(str(e))
    except KeyboardInterrupt:
        raise typer.Exit(code=130) from None
    except BrokenPipeError:  # `sensiservo track ... --jsonl | head`: the reader has gone
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (Python flushes stdout at exit)
        raise typer.Exit(code=0) from None
    if not (quiet or jsonl):
        _print_track_summary(src.description, stats, overlay)
    if stats.found == 0:
        raise typer.Exit(code=1)


def _print_track_summary(what: str, stats, overlay: Path | None) -> None:
    import numpy as np

    t = Table(title=f"sensiservo track: {what}")
    for c in ("frames", "found", "detect", "track", "redetect", "lost", "first lost", "longest run", "track ms (median, max)", "track cpu ms", "+ loop ms", "read wait ms"):
        t.add_column(c, justify="right")
    m = stats.modes
    tm = np.asarray(stats.track_ms or [0.0])
    loop = np.asarray(stats.frame_ms or [0.0]) - tm  # JSON, overlay, twist: the stream's own cost
    t.add_row(str(stats.frames), str(stats.found), str(m["detect"]), str(m["track"]), str(m["redetect"]), str(m["lost"]),
              "-" if stats.first_lost is None else str(stats.first_lost), str(stats.longest_run),
              f"{np.median(tm):.1f}, {tm.max():.1f}", f"{np.median(stats.track_cpu_ms or [0.0]):.1f}", f"{np.median(loop):.1f}",
              f"{np.median(stats.read_ms or [0.0]):.1f}")  # fmt: skip
    console = Console(width=None if sys.stdout.isatty() else 160)
    console.print(t)
    if overlay is not None:
        console.print(f"annotated video in [bold]{overlay}[/]")


@app.command()
def campaign(
    trials: int | None = typer.Option(None, help="number of trials, random initial poses (default 100; per level / grid cell in a study)"),
    methods: str | None = typer.Option(None, help="comma-separated list of proposed, 2.5d, ibvs, pbvs, or all (the paper's three; the default)"),
    seed: int | None = typer.Option(None, help="campaign seed; trial i's pose, errors and noise come from (seed, i) (default 0)"),
    features_only: bool | None = typer.Option(None, "--features-only/--images", help="feature-level simulation (default) or rendered images"),
    mover: str | None = typer.Option(None, help="arm: the UP6 with IK, as `sensiservo run` (default) | ideal: exact camera steps (the rotation study's default)"),
    noise_px: float | None = typer.Option(None, help="pixel noise sigma (px), feature level (default: the scenario's, 0.3)"),
    focal_pct: str | None = typer.Option(None, help="focal-length error (%) per trial, uniform: A (in [-A, A]) or LO:HI (default 0)"),
    pp_px: float | None = typer.Option(None, help="principal-point error (px), each axis uniform in [-A, A] (default 0)"),
    hand_eye_mm: float | None = typer.Option(None, help="hand-eye translation error (mm), each axis uniform in [-A, A] (default 0)"),
    hand_eye_deg: float | None = typer.Option(None, help="hand-eye rotation error (deg), each rotation-vector component in [-A, A] (default 0)"),
    lateral_mm: float | None = typer.Option(None, help="envelope: initial x, y offsets in [-A, A] mm (default 100)"),
    back_mm: str | None = typer.Option(None, help="envelope: LO:HI mm back from the desired pose along the optical axis (default 100:350)"),
    rotation_deg: float | None = typer.Option(None, help="envelope: each rotation-vector component in [-A, A] deg (default 15)"),
    margin_px: float | None = typer.Option(None, help="envelope: the whole target at least this far inside the image at the start (default 50)"),
    scenario: Path | None = typer.Option(None, help="base scenario TOML (its initial offset is replaced per trial)"),
    study: str | None = typer.Option(None, help="study preset: noise | calibration | depth (a campaign per level, in sub-folders) | rotation (a convergence-domain map)"),
    grid: str | None = typer.Option(None, help="rotation study: ROLLS:TILTS:RETREATS, comma-separated levels in deg, deg, mm (default 0,30,60,90,120,150,180:0,10,20,30:0,200,400)"),
    workers: int | None = typer.Option(None, help="local worker processes (default: all cores; 1 runs in this process)"),
    engine: str = typer.Option("trial", help="trial: one trial at a time | batch: units of --batch-size trials on the batched engine (feature level, ideal mover, proposed/ibvs; others run trial by trial); same rows"),
    batch_size: int = typer.Option(1000, help="trials per unit of the batch engine"),
    scheduler: str | None = typer.Option(None, help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (instead of local workers)"),
    connect_timeout: float = typer.Option(10.0, help="seconds to wait for the Dask scheduler to answer"),
    out: Path | None = typer.Option(None, help="output folder (default ./sensiservo-out/campaign-<timestamp>/)"),
    resume: bool = typer.Option(False, "--resume", help="continue the campaign in --out: run only the trials it has not recorded"),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="with --resume: also re-run the trials recorded as failed"),
    as_json: bool = typer.Option(False, "--json", help="print the summary JSON to stdout, nothing else"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress and no table"),
) -> None:
    """Monte Carlo campaign: random initial poses from an envelope, every method from each (docs/campaigns.md)."""
    import os

    from .report.progress import progress_bar
    from .sim import campaign as cp
    from .sim.campaign import studies

    given = {
        "trials": trials, "methods": methods, "seed": seed, "features_only": features_only, "mover": mover, "noise_px": noise_px,
        "focal_pct": focal_pct, "principal_point_px": pp_px, "hand_eye_mm": hand_eye_mm, "hand_eye_deg": hand_eye_deg,
        "lateral_mm": lateral_mm, "back_mm": back_mm, "rotation_deg": rotation_deg, "margin_px": margin_px, "scenario": scenario,
        "grid": grid,
    }  # fmt: skip
    given = {k: v for k, v in given.items() if v is not None}
    if not resume:  # (a resumed study has its defaults in its stored base)
        given = {**studies.STUDY_DEFAULTS.get(study, {}), **given}
    if retry_failed and not resume:
        _fail("--retry-failed needs --resume")
    if resume and out is None:
        _fail("--resume needs --out (the folder of the campaign to continue)")
    if workers is not None and workers < 1:
        _fail(f"--workers must be >= 1, got {workers}")
    if engine not in cp.ENGINES:
        _fail(f"--engine must be one of {', '.join(cp.ENGINES)}, got {engine!r}")
    n_workers = workers or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    out = out or Path("sensiservo-out") / datetime.now().strftime("campaign-%Y%m%d-%H%M%S")
    console = Console(stderr=as_json, quiet=quiet or as_json, width=None if sys.stdout.isatty() else 160)

    try:
        base = _campaign_config(given, studies.stored_base(out, study) if resume else None)
        plan = studies.plan(base, out, study)
        if scheduler:
            cp.check_scheduler(scheduler, connect_timeout)  # before anything is written
        todos = studies.open_plan(plan, resume=resume, retry_failed=retry_failed)
        with progress_bar(quiet=quiet or as_json, unit="trials", eta=True) as progress:
            task = progress.add_task(f"{study or 'campaign':>10}", total=sum(len(t) for t in todos))
            studies.run_plan(
                plan, todos, on_part=lambda part: progress.update(task, description=f"{part.name:>10}"),
                workers=n_workers, scheduler=scheduler, on_trial=lambda t, rows, pid: progress.advance(task),
                connect_timeout=connect_timeout, engine=engine, batch_size=batch_size,
            )  # fmt: skip
    except cp.CampaignError as e:
        _fail(str(e))
    except KeyboardInterrupt:
        err.print(f"[bold yellow]interrupted:[/] the finished trials are in {out}; continue with: sensiservo campaign {f'--study {study} ' if study else ''}--resume --out {out}")
        raise typer.Exit(code=130) from None

    from .report.campaign import print_summary

    payload, summaries = studies.finish(plan)
    from .report.batch_report import write_campaign_report

    write_campaign_report(plan, summaries)
    if as_json:
        sys.stdout.write(json.dumps(payload, indent=2) + "\n")
        return
    c0 = plan.parts[0].cfg
    mode = ("feature level" if c0.features_only else "rendered images") + f", {c0.mover} mover, seed {c0.seed}"
    for name, s in summaries.items():
        print_summary(console, s, f"sensiservo campaign{' ' + name if study else ''} ({mode}): {s['trials']} trials")
    failed = sum(m["failed"] for s in summaries.values() for m in s["methods"].values())
    if failed:
        console.print(f"[yellow]{failed} runs failed (raised); their errors are in the results.csv 'error' column[/]")
    figures = "study.json and the success-rate maps" if study == "rotation" else "study.json" if study else "figures"
    console.print(f"results.csv, summary.json, {figures}, report.html in [bold]{out}[/]")


def _range(text: str, name: str, symmetric: bool) -> tuple[float, float]:
    from .sim.campaign import CampaignError

    try:
        parts = [float(x) for x in text.split(":")]
    except ValueError:
        raise CampaignError(f"{name}: expected a number or LO:HI, got {text!r}") from None
    if len(parts) == 1 and symmetric:
        return -abs(parts[0]), abs(parts[0])
    if len(parts) != 2:
        raise CampaignError(f"{name}: expected {'A or ' if symmetric else ''}LO:HI, got {text!r}")
    if not parts[0] <= parts[1]:
        raise CampaignError(f"{name}: LO must be <= HI, got {text!r}")
    return parts[0], parts[1]


def _grid(text: str):
    """``ROLLS:TILTS:RETREATS``, each a comma-separated list of levels."""
    from .sim.campaign import CampaignError, DomainGrid

    try:
        axes = [tuple(float(x) for x in part.split(",")) for part in text.split(":")]
    except ValueError:
        axes = []
    if len(axes) != 3:
        raise CampaignError(f"--grid: expected ROLLS:TILTS:RETREATS (comma-separated numbers), got {text!r}")
    return DomainGrid(*axes)


def _campaign_config(given: dict, stored):
    """The campaign configuration from the options given (``stored``: the campaign being resumed,
    whose values the options not given keep; a given option must agree with it, except --trials)."""
    from dataclasses import replace

    from .sim.campaign import CampaignConfig, CampaignError
    from .sim.experiment import parse_methods
    from .sim.scenario import ScenarioError, load_scenario

    v = dict(given)
    if "methods" in v:
        try:
            v["methods"] = parse_methods(v["methods"])
        except ValueError as e:
            raise CampaignError(str(e)) from None
    if "focal_pct" in v:
        v["focal_pct"] = _range(v["focal_pct"], "--focal-pct", symmetric=True)
    if "grid" in v:
        v["grid"] = _grid(v["grid"])
    if "scenario" in v:
        try:
            v["scenario"] = load_scenario(v["scenario"], check_view=False)
        except ScenarioError as e:
            raise CampaignError(str(e)) from None
    env = {}
    for k in ("lateral_mm", "rotation_deg", "margin_px"):
        if k in v:
            env[k] = float(v.pop(k))
    if "back_mm" in v:
        env["back_mm"] = _range(v.pop("back_mm"), "--back-mm", symmetric=False)
    base = stored if stored is not None else CampaignConfig()
    cfg = replace(base, envelope=replace(base.envelope, **env), **v)
    if stored is not None:
        a, b = cfg.to_dict(), stored.to_dict()
        diff = [k for k in set(a) | set(b) if k != "trials" and a.get(k) != b.get(k)]
        if diff:
            raise CampaignError(f"--resume: {', '.join(sorted(diff))} differ from the stored campaign; give no options but --trials (to extend it)")
    return cfg


@app.command()
def bench(
    as_json: bool = typer.Option(False, "--json", help="print only the contract JSON (docs/performance.md) to stdout"),
    quick: bool = typer.Option(False, "--quick", help="fewer repetitions (a smoke run; noisier figures)"),
) -> None:
    """Speed figures: control steps, batched engine, vision, rendering, closed loops, campaigns (docs/performance.md)."""
    from . import bench as b

    console = Console(stderr=True)
    with console.status("benchmarking") as status:
        res = b.measure(quick=quick, on_stage=lambda s: status.update(f"benchmarking: {s}"))
    if as_json:
        sys.stdout.write(json.dumps({k: res[k] for k in b.KEYS}) + "\n")
        return
    visp, mv = res["visp_ibvs_step_us"], res["mvtb_ibvs_step_us"]

    def vs(us: float, ref: float | None, what: str, tail: str = "") -> str:  # a ratio only to a reference measured in this run
        return "" if ref is None else f"{what} {ref:.1f} us here: {ref / us:.2f}x its speed{tail}"

    visp_what = f"ViSP {res['visp_version']} IBVS" if visp is not None else ""
    mv_what = f"MVTB {res['mvtb_version']} control law" if mv is not None else ""
    t = Table(title=f"sensiservo bench (medians of one run; {res['machine']})")
    for c in ("figure", "value", "compared with"):
        t.add_column(c)
    join = lambda *parts: "; ".join(p for p in parts if p)  # noqa: E731
    rows = [
        ("proposed step", f"{res['proposed_step_us']:.1f} us", join(vs(res["proposed_step_us"], visp, visp_what), vs(res["proposed_step_us"], mv, mv_what), f"NumPy reference {res['proposed_step_us_reference']:.0f} us")),
        ("IBVS step (4 points)", f"{res['ibvs_step_us']:.1f} us", join(vs(res["ibvs_step_us"], visp, visp_what), f"NumPy/SVD reference {res['ibvs_step_us_reference']:.0f} us")),
        ("batched proposed step, N = 10,000", f"{res['batched_scene_step_us']:.2f} us / scene", vs(res["batched_scene_step_us"], visp, visp_what, " (throughput; target 10x)")),
        ("batched IBVS step, N = 10,000", f"{res['batched_ibvs_scene_step_us']:.2f} us / scene", vs(res["batched_ibvs_scene_step_us"], visp, visp_what)),
        ("vision, closed loop (track)", f"{res['vision_frame_ms']:.1f} ms / frame", f"full-frame extract {res['vision_full_frame_ms']:.1f} ms; target 15 ms"),
        ("render 1626x1238", f"{res['render_frame_ms']:.1f} ms / frame", ""),
        ("feature-level loop, one scene", f"{res['feature_sim_steps_per_s']:,.0f} steps/s", "target 2,000"),
        ("feature-level loop, batched (2,000 scenes)", f"{res['batched_world_steps_per_s']:,.0f} steps/s", ""),
        ("campaign (defaults: arm, 3 methods, all cores)", f"{res['campaign_trials_per_min']:,.0f} trials/min", "target 2,000 (issue 6)"),
        ("campaign --mover ideal --engine batch (proposed, ibvs; 1 process)", f"{res['campaign_batch_ideal_trials_per_min']:,.0f} trials/min", ""),
    ]
    for r in rows:
        t.add_row(*r)
    Console().print(t)
    if visp is None:
        console.print(f"ViSP not measured: {res.get('visp_note')}")


@app.command()
def suite(
    methods: str = typer.Option("all", help="comma-separated methods (proposed, 2.5d, ibvs, pbvs) or all"),
    mover: str = typer.Option("ideal", help="ideal (the law alone) or arm (the UP6 model)"),
    out: Path | None = typer.Option(None, help="folder for suite.json and the figure (default ./sensiservo-out/suite-<timestamp>/)"),
    max_steps: int = typer.Option(100, min=1, help="servo steps per case before max_steps"),
    as_json: bool = typer.Option(False, "--json", help='print {"cases": [...]} to stdout, nothing else'),
    quiet: bool = typer.Option(False, "--quiet", help="no progress and no table"),
) -> None:
    """The canonical benchmark suite: every method on the literature's hard cases (rotation
    about the optical axis up to 180 deg, retreat and approach, tilted views, a combined large
    motion, wrong depths), feature level, desired camera 800 mm from the board."""
    from .report.progress import progress_bar
    from .report.suite import plot_suite
    from .sim.experiment import METHODS, parse_methods
    from .sim.suite import SUITE_FIELDS, canonical_cases, run_suite

    try:
        ms = METHODS if methods == "all" else parse_methods(methods)
    except ValueError as e:
        _fail(str(e))
    if mover not in MOVERS:
        _fail(f"unknown mover {mover!r}; choose from {', '.join(MOVERS)}")
    cases = canonical_cases()
    with progress_bar(quiet=quiet or as_json) as progress:
        task = progress.add_task("suite", total=len(cases) * len(ms))
        rows = run_suite(ms, mover, cases, on_row=lambda r: progress.advance(task), max_steps=max_steps)
    rows = [{k: r[k] for k in SUITE_FIELDS} for r in rows]
    out = out or Path("sensiservo-out") / ("suite-" + datetime.now().strftime("%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    (out / "suite.json").write_text(json.dumps({"cases": rows}, indent=2) + "\n")
    plot_suite(rows, cases, out / "suite.png")
    from .report.batch_report import write_suite_report

    write_suite_report(out, rows, cases, mover, max_steps)
    if as_json:
        sys.stdout.write(json.dumps({"cases": rows}) + "\n")
        return
    if quiet:
        return
    t = Table(title=f"sensiservo suite ({mover} mover, feature level, desired 800 mm)")
    for c in ("case", "method", "converged", "steps", "max retreat mm", "min border px", "path mm", "stop reason"):
        t.add_column(c)
    for r in rows:
        t.add_row(r["name"], r["method"], "yes" if r["converged"] else "no", str(r["steps"]), f"{r['max_retreat_mm']:.0f}",
                  f"{r['min_border_margin_px']:.0f}", f"{r['path_length_mm']:.0f}", r["stop_reason"][:60])
    Console(width=None if sys.stdout.isatty() else 160).print(t)
    Console().print(f"suite.json, suite.png and report.html in [bold]{out}[/]")


@app.command()
def version() -> None:
    """Print the version."""
    print(__version__)


if __name__ == "__main__":  # pragma: no cover
    app()
