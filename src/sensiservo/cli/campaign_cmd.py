"""``sensiservo campaign``: Monte Carlo studies (the work is in ``sim.campaign``)."""

from __future__ import annotations

import json
import os
import sys
from dataclasses import replace
from datetime import datetime
from pathlib import Path

import typer
from rich.console import Console

from . import _fail, app, err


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
    world: str | None = typer.Option(None, help="kinematic | mujoco: the world of every trial (default: the scenario's [world] kind; docs/mujoco.md)"),
    study: str | None = typer.Option(None, help="study preset: noise | calibration | depth (a campaign per level, in sub-folders) | rotation (a convergence-domain map)"),
    grid: str | None = typer.Option(None, help="rotation study: ROLLS:TILTS:RETREATS, comma-separated levels in deg, deg, mm (default 0,30,60,90,120,150,180:0,10,20,30:0,200,400)"),
    workers: int | None = typer.Option(None, help="local worker processes (default: all cores; 1 runs in this process)"),
    engine: str | None = typer.Option(None, help="batch: units of --batch-size trials, the batchable methods (feature level, ideal mover, proposed/ibvs) on the batched engine, the others trial by trial inside the unit (the default at feature level) | trial: one trial per unit (the default with --images); same rows"),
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

    # matplotlib and the renderer: loaded when the command runs, not for --help
    from ..report.progress import progress_bar
    from ..sim import campaign as cp
    from ..sim.campaign import studies

    given = {
        "trials": trials, "methods": methods, "seed": seed, "features_only": features_only, "mover": mover, "noise_px": noise_px,
        "focal_pct": focal_pct, "principal_point_px": pp_px, "hand_eye_mm": hand_eye_mm, "hand_eye_deg": hand_eye_deg,
        "lateral_mm": lateral_mm, "back_mm": back_mm, "rotation_deg": rotation_deg, "margin_px": margin_px, "scenario": scenario,
        "grid": grid, "world": world,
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
    if engine is not None and engine not in cp.ENGINES:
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

    # matplotlib and the renderer: loaded when the command runs, not for --help
    from ..report.batch_report import (
        write_campaign_report,  # matplotlib: only once there is something to draw
    )
    from ..report.campaign import plot_plan, print_summary

    done = studies.finish(plan)
    payload, summaries = done.payload, done.summaries
    plot_plan(plan, done)
    write_campaign_report(plan, summaries, done.rows)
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
    # the simulation (numpy, numba, spatialmath): loaded when the command runs, not for --help
    from ..sim.campaign import CampaignError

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
    # the simulation (numpy, numba, spatialmath): loaded when the command runs, not for --help
    from ..sim.campaign import CampaignError, DomainGrid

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

    # the simulation (numpy, numba, spatialmath): loaded when the command runs, not for --help
    from ..sim.campaign import CampaignConfig, CampaignError
    from ..sim.experiment import parse_methods
    from ..sim.scenario import ScenarioError, load_scenario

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
    base = stored if stored is not None else CampaignConfig()
    if "world" in v:  # the base scenario (given or the default) in that world
        try:
            v["scenario"] = v.get("scenario", base.scenario).in_world(v.pop("world"))
        except ScenarioError as e:
            raise CampaignError(str(e)) from None
    env = {}
    for k in ("lateral_mm", "rotation_deg", "margin_px"):
        if k in v:
            env[k] = float(v.pop(k))
    if "back_mm" in v:
        env["back_mm"] = _range(v.pop("back_mm"), "--back-mm", symmetric=False)
    cfg = replace(base, envelope=replace(base.envelope, **env), **v)
    if stored is not None:
        a, b = cfg.to_dict(), stored.to_dict()
        diff = [k for k in set(a) | set(b) if k != "trials" and a.get(k) != b.get(k)]
        if diff:
            raise CampaignError(f"--resume: {', '.join(sorted(diff))} differ from the stored campaign; give no options but --trials (to extend it)")
    return cfg
