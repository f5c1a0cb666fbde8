"""``report.html`` of ``sensiservo campaign`` and ``sensiservo suite``: the statistics, the
success-rate maps and step CDFs, and the failures with the file and command that rerun them.

A campaign's page is built from its files only (``results.csv`` of each part, the figures
beside it), like its summary, read as columns (``sim.campaign.results.read_columns``: bounded
memory at 10^6 trials). A failure is a run that did not converge (or raised); the first
:data:`MAX_LISTED` of each part are listed (with the count of all), the first
:data:`MAX_RERUN` failed trials of each part get their scenario written to
``failures/trial-<i>.toml`` (a suite's failed cases to ``failures/<case>.toml``), with the
``sensiservo run`` command that reruns them (:mod:`.rerun`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..sim.campaign import RESULTS_FILE
from ..sim.campaign.columns import as_columns
from ..sim.campaign.results import read_columns
from ..sim.campaign.trials import make_trial, trial_scenario
from . import page as pg
from .campaign import plot_steps_cdf
from .replay import run_command, write_scenario

__all__ = ["MAX_RERUN", "write_campaign_report", "write_suite_report"]

MAX_RERUN = 100  # scenario files per part: enough to look at, not one per trial of a bad study
MAX_LISTED = 1000  # failed runs listed per part (the page of a 10^6-trial study stays readable)


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def _num(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def _stats_table(summary: dict) -> str:
    head = ["method", "n", "success", "95 % CI", "steps median / p90", "pos err mm median / p95", "rot err deg median / p95", "FOV lost", "monitor", "failed (raised)"]
    rows = []
    for m, s in summary["methods"].items():
        lo, hi = s["success_ci95"]
        rows.append([
            m, s["n"], _pct(s["success_rate"]), f"{100 * lo:.1f}-{100 * hi:.1f} %", f"{_num(s['steps_median'], '.0f')} / {_num(s['steps_p90'], '.1f')}",
            f"{_num(s['final_pos_err_mm_median'], '.2f')} / {_num(s['final_pos_err_mm_p95'], '.2f')}",
            f"{_num(s['final_rot_err_deg_median'], '.3f')} / {_num(s['final_rot_err_deg_p95'], '.3f')}",
            _pct(s["fov_loss_rate"]), _pct(s["monitor_rate"]), s["failed"],
        ])  # fmt: skip
    return pg.table(head, rows)


def _campaign_failures(part, rows, base: Path) -> str:
    """The runs that did not converge: the first :data:`MAX_LISTED` listed (read back whole from
    the results file, only those), the count of all. ``rows``: ``Columns`` or typed row dicts."""
    c = as_columns(rows, part.cfg.methods)
    bad_at = np.flatnonzero(~c.truth("converged"))
    if not len(bad_at):
        return "<p>No failures: every run converged.</p>"
    cfg, files, out = part.cfg, {}, []
    for r in c.rows(bad_at[:MAX_LISTED]):
        i = r["trial"]
        if i not in files and len(files) < MAX_RERUN:
            files[i] = write_scenario(trial_scenario(cfg, make_trial(cfg, i)), part.out / "failures" / f"trial-{i:05d}.toml")
        f = files.get(i)
        offset = ", ".join(f"{r[k]:.1f}" for k in ("dx_mm", "dy_mm", "dz_mm", "drx_deg", "dry_deg", "drz_deg"))
        why = r["stop_reason"] if r["status"] == "ok" else f"raised: {r['error']}"
        cmd = pg.Raw(f'<a href="{pg.esc(pg.rel(f, base))}">{pg.esc(f.name)}</a>: <code>{pg.esc(run_command(r["method"], pg.rel(f, base), cfg.mover, cfg.features_only))}</code>') if f else "(not written: over the limit)"
        out.append([r["trial"], r["method"], r["seed"], offset, why, r["steps"] if r["steps"] is not None else "-", cmd])
    listed = f" The first {MAX_LISTED} are listed (all of them are in {RESULTS_FILE})." if len(bad_at) > MAX_LISTED else ""
    note = f"<p>{len(bad_at)} runs did not converge.{listed} Rerun one from the folder of this page (its scenario holds the trial's pose, errors and seed):</p>"
    return note + pg.table(["trial", "method", "seed", "offset (mm, deg)", "stop reason", "steps", "rerun"], out, left=7)


def write_campaign_report(plan, summaries: dict[str, dict], rows: dict | None = None) -> Path:
    """``plan.out/report.html`` of a finished campaign or study (``plan``:
    :func:`sensiservo.sim.campaign.studies.plan`; ``summaries``, ``rows``: what
    ``studies.finish`` returned -- the columns of each part's sorted results file, read from it
    again if not given)."""

    base = Path(plan.out)
    c0 = plan.parts[0].cfg
    title = f"sensiservo campaign{' --study ' + plan.study if plan.study else ''}"
    mode = ("feature level" if c0.features_only else "rendered images") + f", {c0.mover} mover, seed {c0.seed}, {plan.base.trials} trials" + (" per level / cell" if plan.study else "")
    parts = [pg.section("Configuration", f"<p>{pg.esc(mode)}; methods {', '.join(c0.methods)}.</p>",
                        pg.details("every setting (campaign.json / study.json)", f"<pre>{pg.esc(_json(plan.base.to_dict()))}</pre>"))]  # fmt: skip
    maps = sorted(base.glob("campaign_domain_*.png")) + sorted(base.glob("campaign_study_*.png"))
    if maps:
        parts.append(pg.section("Success-rate maps" if plan.study == "rotation" else "Success against the study's parameter",
                                '<div class="grid2">' + "".join(pg.image(pg.rel(p, base), p.stem) for p in maps) + "</div>"))  # fmt: skip
    for part in plan.parts:
        cols = rows[part.name] if rows is not None else read_columns(part.out / RESULTS_FILE, part.cfg.methods)
        cdf = part.out / "campaign_steps_cdf.png"
        if plan.study is not None:  # a plain campaign's figures are already there
            plot_steps_cdf(cols, part.cfg.methods, cdf, title=f"{part.name}: steps to convergence (CDF)")
        figs = [cdf] + [part.out / n for n in ("campaign_errors.png", "campaign_success_vs_offset.png")]
        body = [_stats_table(summaries[part.name]), '<div class="grid2">' + "".join(pg.image(pg.rel(p, base), p.stem) for p in figs if p.exists()) + "</div>"]
        body.append(pg.section("Failures", _campaign_failures(part, cols, base), level=3))
        body.append(f'<p><a href="{pg.esc(pg.rel(part.out / RESULTS_FILE, base))}">{RESULTS_FILE}</a> · <a href="{pg.esc(pg.rel(part.out / "summary.json", base))}">summary.json</a></p>')
        parts.append(pg.section(part.name if plan.study else "Results", *body))
    return pg.write_page(base / "report.html", title, parts)


def _json(d) -> str:

    return json.dumps(d, indent=2, default=str)


def write_suite_report(out: Path, rows: list[dict], cases, mover: str, max_steps: int) -> Path:
    """``out/report.html`` of ``sensiservo suite``: the success map (case x method), the
    suite's figure, the rows, and the failed cases with their scenario files."""
    out = Path(out)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    by = {(r["name"], r["method"]): r for r in rows}
    grid = []
    for c in cases:
        cells = [by.get((c.name, m)) for m in methods]
        grid.append([c.name, c.family, *(("-" if r is None else (f"yes ({r['steps']})" if r["converged"] else "no")) for r in cells)])
    n_ok = {m: sum(1 for r in rows if r["method"] == m and r["converged"]) for m in methods}
    n = {m: sum(1 for r in rows if r["method"] == m) for m in methods}
    parts = [
        pg.section("Configuration", f"<p>{len(cases)} canonical cases, {mover} mover, feature level, desired camera 800 mm from the board, at most {max_steps} steps.</p>"),
        pg.section(
            "Success map (steps to converge)",
            pg.table(["case", "family", *methods], grid + [["all cases", "", *(f"{n_ok[m]}/{n[m]}" for m in methods)]],
                     cell_class=lambda i, j, v: ("ok" if str(v).startswith("yes") else "bad" if v == "no" else None) if j >= 2 else None, left=2),
        ),  # fmt: skip
    ]
    if (out / "suite.png").exists():
        parts.append(pg.section("Figure", pg.image("suite.png", "steps against the rotation about the optical axis; the largest retreat")))
    cols = ["name", "method", "converged", "steps", "max_retreat_mm", "min_border_margin_px", "path_length_mm", "stop_reason"]
    fmt = lambda v: f"{v:.0f}" if isinstance(v, float) else ("yes" if v is True else "no" if v is False else v)  # noqa: E731
    parts.append(pg.section("Every run", pg.table(cols, [[fmt(r[k]) for k in cols] for r in rows], left=2)))
    bad = [r for r in rows if not r["converged"]]
    fails = []
    named = {c.name: c for c in cases}
    for r in bad:
        f = write_scenario(named[r["name"]].scenario(max_steps), out / "failures" / f"{r['name']}.toml")
        cmd = run_command(r["method"], pg.rel(f, out), mover, True)
        fails.append([r["name"], r["method"], r["stop_reason"], pg.Raw(f'<a href="{pg.esc(pg.rel(f, out))}">{pg.esc(f.name)}</a>: <code>{pg.esc(cmd)}</code>')])
    parts.append(pg.section("Failures", (f"<p>{len(bad)} runs did not converge; rerun one from the folder of this page:</p>" + pg.table(["case", "method", "stop reason", "rerun"], fails, left=4)) if bad else "<p>No failures.</p>"))
    parts.append(pg.section("Files", '<p><a href="suite.json">suite.json</a></p>'))
    return pg.write_page(out / "report.html", "sensiservo suite", parts)
