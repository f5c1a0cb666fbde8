"""Studies, and the plan of what ``sensiservo campaign`` runs.

A *robustness study* (noise, calibration, depth) is a complete campaign per level of one
parameter, in ``OUT/<sub-study>/<level>/``; every level has the same trials (same poses and
noise seeds: common random numbers), only the parameter changes. The *rotation study* is one
campaign over a convergence-domain grid (:class:`~.grid.DomainGrid`: rotation about the optical
axis x tilt x retreat), in ``OUT/rotation/``, summarised per cell into a success-rate map.

:func:`plan` says which campaigns a command runs (one, or a study's), :func:`open_plan` opens
(or resumes) them, :func:`run_plan` runs them, :func:`finish` writes every ``summary.json``,
the study's ``study.json`` and the figures.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from ..scenario import DesiredCfg
from .backends import execute
from .columns import Columns, as_columns
from .config import CampaignConfig, CampaignError
from .grid import DomainGrid
from .results import CONFIG_FILE, finalize, load_config, open_campaign
from .stats import method_stats, summarize

__all__ = ["STUDIES", "STUDY_GROUPS", "STUDY_DEFAULTS", "ROTATION_DESIRED_MM", "study_configs", "rotation_config", "domain_cells", "Part", "Plan", "plan", "stored_base", "open_plan", "run_plan", "Finished", "finish", "ROTATION"]

# name -> (parameter label, [(level label, level value, changes to the campaign config)])
STUDIES: dict[str, tuple[str, list[tuple[str, float, dict]]]] = {
    "noise": ("pixel noise sigma (px)", [(f"noise_{v:g}px", v, {"noise_px": v}) for v in (0.0, 0.25, 0.5, 1.0, 1.5, 2.0)]),
    "focal": ("focal-length error (%)", [(f"focal_{v:+g}pct", v, {"focal_pct": (v, v)}) for v in (-10.0, -5.0, -2.0, 0.0, 2.0, 5.0, 10.0)]),
    "principal-point": ("principal-point error, each axis in +/-A (px)", [(f"pp_{v:g}px", v, {"principal_point_px": v}) for v in (0.0, 5.0, 10.0, 20.0, 40.0)]),
    "hand-eye": (
        "hand-eye error, each axis in +/-A mm and +/-0.4A deg",
        [(f"handeye_{v:g}mm", v, {"hand_eye_mm": v, "hand_eye_deg": 0.4 * v}) for v in (0.0, 1.0, 2.5, 5.0)],
    ),
    # a persistent error factor on every depth the controller uses (the initial one included)
    "depth": ("depth-estimate error factor (x true)", [(f"depth_x{v:g}", v, {"depth_scale": v}) for v in (0.5, 0.7, 1.0, 1.4, 2.0)]),
}
STUDY_GROUPS = {"noise": ("noise",), "calibration": ("focal", "principal-point", "hand-eye"), "depth": ("depth",), "rotation": ("rotation",)}
ROTATION = "rotation"
ROTATION_LABEL = "rotation about the optical axis (deg) x tilt (deg) x retreat (mm)"
# The rotation study's desired view: fronto-parallel, the board's centre on the optical axis, far
# enough that the 327.5 x 200 mm board (its circumscribed circle, 436 px in radius) stays in the
# 1626 x 1238 px image at any rotation about the axis.
ROTATION_DESIRED_MM = 800.0
# A study's values for the options not given. The rotation study maps the laws' domain: the arm's
# reach and joint limits would add their own failures (far and rolled poses), so the ideal mover.
STUDY_DEFAULTS: dict[str, dict] = {ROTATION: {"mover": "ideal"}}


def _level(cfg: CampaignConfig, chg: dict) -> CampaignConfig:
    """The campaign of one study level: config fields, or (depth_scale) the scenario's servo section."""
    chg = dict(chg)
    if "depth_scale" in chg:
        sc = cfg.scenario
        chg["scenario"] = sc.model_copy(update={"servo": sc.servo.model_copy(update={"depth_scale": chg.pop("depth_scale")})})
    return replace(cfg, **chg).validate()


def study_configs(study: str, cfg: CampaignConfig) -> list[tuple[str, str, list[tuple[str, float, CampaignConfig]]]]:
    """The sub-campaigns of a robustness study preset: ``[(sub-study, parameter label, [(level label, value, config)])]``."""
    if study not in STUDY_GROUPS or study == ROTATION:
        raise CampaignError(f"unknown study {study!r}; choose from {', '.join(STUDY_GROUPS)}")
    out = []
    for name in STUDY_GROUPS[study]:
        label, levels = STUDIES[name]
        out.append((name, label, [(lab, v, _level(cfg, chg)) for lab, v, chg in levels]))
    return out


def rotation_config(base: CampaignConfig) -> CampaignConfig:
    """The rotation study's campaign: ``base.trials`` trials per cell of ``base.grid`` (default
    :class:`~.grid.DomainGrid`), from the base scenario -- with the desired camera
    :data:`ROTATION_DESIRED_MM` in front of the board's centre, fronto-parallel, unless the
    scenario sets its own ``[desired]``."""
    grid = base.grid or DomainGrid()
    sc = base.scenario
    if sc.desired == DesiredCfg():
        d = ROTATION_DESIRED_MM
        sc = sc.model_copy(update={"desired": DesiredCfg(distance_mm=d, pose_mm_deg=[0.0, 0.0, -d, 0.0, 0.0, 0.0])})
    return replace(base, trials=base.trials * grid.n_cells, grid=grid, scenario=sc).validate()


def domain_cells(rows, cfg: CampaignConfig) -> list[dict]:
    """The success-rate map of a grid campaign: per cell (in ``cfg.grid.cells`` order) its
    levels, its number of trials and each method's statistics (:func:`~.stats.method_stats`)
    over the cell's rows. ``rows``: :class:`~.columns.Columns` or typed row dicts."""
    c = as_columns(rows, cfg.methods)
    cell = cfg.grid.cell_index(c.trial)
    out = []
    for i, levels in enumerate(cfg.grid.cells):
        R = c.take(cell == i)
        out.append({**dict(zip(DomainGrid.AXES, levels)), "trials": R.n_trials(), "methods": {m: method_stats(R.of_method(m)) for m in cfg.methods}})
    return out


# -- the plan of a command -----------------------------------------------------------------------
@dataclass(frozen=True)
class Part:
    """One campaign of a plan: the campaign itself, or a study's level (or grid) in its sub-folder."""

    name: str  # "campaign", "<sub-study>/<level>", "rotation"
    cfg: CampaignConfig
    out: Path
    study: str | None = None  # the sub-study it belongs to
    label: str = ""  # the level's label
    value: float | None = None  # the level's parameter value


@dataclass(frozen=True)
class Plan:
    study: str | None
    base: CampaignConfig
    out: Path
    parts: tuple[Part, ...]


def plan(base: CampaignConfig, out: Path, study: str | None = None) -> Plan:
    """The campaigns to run: ``base`` in ``out``, or every campaign of ``study`` in sub-folders."""
    out = Path(out)
    if study is not None and study not in STUDY_GROUPS:
        raise CampaignError(f"unknown study {study!r}; choose from {', '.join(STUDY_GROUPS)}")
    if base.grid is not None and study != ROTATION:
        raise CampaignError("--grid is the rotation study's: give --study rotation")
    if study is None:
        parts = (Part("campaign", base.validate(), out),)
    elif study == ROTATION:
        parts = (Part(ROTATION, rotation_config(base), out / ROTATION, ROTATION),)
    else:
        parts = tuple(Part(f"{name}/{lab}", c, out / name / lab, name, lab, v) for name, _, levels in study_configs(study, base) for lab, v, c in levels)
    return Plan(study, base, out, parts)


def stored_base(out: Path, study: str | None) -> CampaignConfig:
    """The base configuration stored in ``out`` (for ``--resume``): its ``campaign.json``, or a
    study's ``study.json``."""
    out = Path(out)
    if study is None:
        cfg = load_config(out)
        if cfg is None:
            raise CampaignError(f"--resume: {out} holds no campaign ({CONFIG_FILE} missing)")
        return cfg
    p = out / "study.json"
    if not p.exists():
        raise CampaignError(f"--resume: {out} holds no study (study.json missing)")
    try:
        return CampaignConfig.from_dict(json.loads(p.read_text())["base"])
    except (ValueError, KeyError, TypeError) as e:
        raise CampaignError(f"{p}: not a readable study: {e}") from None


def open_plan(p: Plan, resume: bool = False, retry_failed: bool = False) -> list[list[int]]:
    """Open (or resume) every campaign of the plan; the trials each still has to run."""
    todos = [open_campaign(part.cfg, part.out, resume=resume and (part.out / CONFIG_FILE).exists(), retry_failed=retry_failed) for part in p.parts]
    if p.study:  # what --resume reads back
        _write_json(p.out / "study.json", {"study": p.study, "base": p.base.to_dict()})
    return todos


def run_plan(p: Plan, todos: list[list[int]], on_part: Callable[[Part], None] | None = None, **execute_kw) -> None:
    """Run what :func:`open_plan` left to run, campaign by campaign (``on_part`` before each);
    ``execute_kw``: :func:`~.backends.execute`'s options (workers, scheduler, on_trial, engine, ...)."""
    for part, todo in zip(p.parts, todos):
        if todo:
            if on_part is not None:
                on_part(part)
            execute(part.cfg, part.out, todo, **execute_kw)


@dataclass(frozen=True)
class Finished:
    """What :func:`finish` returns: ``payload`` (what ``--json`` prints), the ``summaries``,
    sorted ``rows`` (as :class:`~.columns.Columns`) and (rotation study) domain ``cells`` of each
    part by name; what ``report.campaign.plot_plan`` draws."""

    payload: dict
    summaries: dict[str, dict]
    rows: dict[str, Columns]
    cells: dict[str, list[dict]]


def finish(p: Plan) -> Finished:
    """Sort every results file, write each campaign's ``summary.json`` and a study's
    ``study.json``; the figures are the report's (``report.campaign.plot_plan``)."""
    summaries, cells, rows = {}, {}, {}
    for part in p.parts:
        rows[part.name] = finalize(part.cfg, part.out)
        summaries[part.name] = summarize(rows[part.name], part.cfg.methods)
        _write_json(part.out / "summary.json", summaries[part.name])
        if part.study == ROTATION:
            cells[part.name] = domain_cells(rows[part.name], part.cfg)
    if p.study is None:
        return Finished(summaries["campaign"], summaries, rows, cells)
    doc = {"study": p.study, "base": p.base.to_dict(), "studies": {}}
    if p.study == ROTATION:
        (part,) = p.parts
        doc["studies"][ROTATION] = {
            "parameter": ROTATION_LABEL, "grid": part.cfg.grid.to_dict(), "trials_per_cell": p.base.trials,
            "desired_pose_mm_deg": part.cfg.scenario.desired.pose_mm_deg, "cells": cells[part.name],
        }  # fmt: skip
    else:
        for name in STUDY_GROUPS[p.study]:
            lv = [{"label": part.label, "value": part.value, "summary": summaries[part.name]} for part in p.parts if part.study == name]
            doc["studies"][name] = {"parameter": STUDIES[name][0], "levels": lv}
    _write_json(p.out / "study.json", doc)
    return Finished(doc, summaries, rows, cells)


def _write_json(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(doc, indent=2) + "\n")
