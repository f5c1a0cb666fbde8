"""Campaign results, drawn: the summary table and the plots of what the campaign returns (its
rows, summaries and domain cells; the statistics are ``sim.campaign.stats``')."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.table import Table

from ..sim.campaign.columns import as_columns
from ..sim.campaign.stats import wilson_interval
from ..sim.campaign.studies import ROTATION, STUDIES, STUDY_GROUPS, Finished, Plan
from .figures import METHOD_COLORS

__all__ = ["print_summary", "plot_steps_cdf", "plot_campaign", "plot_study", "plot_domain", "plot_plan"]

def _f(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def print_summary(console, summary: dict, title: str) -> None:

    t = Table(title=title)
    for c in ("method", "n", "success", "95% CI", "steps med / p90", "pos err mm med / p95", "rot err deg med / p95", "FOV lost", "monitor", "failed"):
        t.add_column(c, justify="right")
    for m, s in summary["methods"].items():
        lo, hi = s["success_ci95"]
        t.add_row(
            m, str(s["n"]), _f(None if s["success_rate"] is None else 100 * s["success_rate"], ".1f") + " %", f"{100 * lo:.1f}-{100 * hi:.1f} %",
            f"{_f(s['steps_median'], '.0f')} / {_f(s['steps_p90'], '.1f')}",
            f"{_f(s['final_pos_err_mm_median'], '.2f')} / {_f(s['final_pos_err_mm_p95'], '.2f')}",
            f"{_f(s['final_rot_err_deg_median'], '.3f')} / {_f(s['final_rot_err_deg_p95'], '.3f')}",
            _f(None if s["fov_loss_rate"] is None else 100 * s["fov_loss_rate"], ".1f") + " %",
            _f(None if s["monitor_rate"] is None else 100 * s["monitor_rate"], ".1f") + " %",
            str(s["failed"]),
        )  # fmt: skip
    console.print(t)


# -- plots ---------------------------------------------------------------------------------------
def _plt():
    # matplotlib (~0.3 s): only when a figure is drawn, not for print_summary
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after use("Agg"): no display here

    return plt


def _color(m: str):

    return METHOD_COLORS.get(m)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def plot_steps_cdf(rows, methods, path: Path, title: str = "Steps to convergence (CDF over all trials)") -> Path:
    """Per method, the fraction of its trials converged within k steps (failures never arrive).
    ``rows``: ``sim.campaign.columns.Columns`` (what ``read_columns`` reads) or typed row dicts."""
    plt, c = _plt(), as_columns(rows, methods)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for m in methods:
        R = c.of_method(m)
        # steps are integers: the curve's corners are its distinct values (a few hundred points
        # for any number of trials: the same steps as one point per run)
        steps, count = np.unique(R["steps"][R.truth("converged")], return_counts=True)
        k = int(count.sum())
        if len(R) and k:
            ax.step(np.concatenate([[0], steps]), np.concatenate([[0], np.cumsum(count)]) / len(R), where="post", color=_color(m), label=f"{m} ({k}/{len(R)})")
    ax.set_xlabel("steps to converge (active step included)")
    ax.set_ylabel("fraction of trials converged")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    return _save(fig, Path(path))


def plot_campaign(rows, methods, out: Path, prefix: str = "campaign_") -> list[Path]:
    """``campaign_steps_cdf.png``, ``campaign_errors.png``, ``campaign_success_vs_offset.png`` in
    ``out``. ``rows``: ``sim.campaign.columns.Columns`` or typed row dicts."""
    plt, out, c = _plt(), Path(out), as_columns(rows, methods)
    is_m = {m: c.method == (c.methods.index(m) if m in c.methods else -1) for m in methods}  # (masks, not copies: 10^6 rows)
    conv = c.truth("converged")
    paths = []

    paths.append(plot_steps_cdf(c, methods, out / f"{prefix}steps_cdf.png"))

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in ((axs[0], "final_pos_err_mm", "final position error (mm)"), (axs[1], "final_rot_err_deg", "final orientation error (deg)")):
        vals = {m: c[key][conv & sel] for m, sel in is_m.items()}
        allv = np.concatenate([v for v in vals.values() if len(v)] or [np.zeros(1)])
        bins = np.linspace(0, max(float(np.percentile(allv, 99)), 1e-9), 30)
        for m, v in vals.items():
            if len(v):
                ax.hist(np.clip(v, 0, bins[-1]), bins=bins, histtype="step", lw=1.5, color=_color(m), label=m)
        ax.set_xlabel(label + " (converged runs; last bin: >= p99)")
        ax.set_ylabel("runs")
        ax.legend()
    paths.append(_save(fig, out / f"{prefix}errors.png"))

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    nb = int(min(6, max(1, c.n_trials() // 10)))
    for ax, key, label in ((axs[0], "offset_pos_mm", "initial offset, translation (mm)"), (axs[1], "offset_rot_deg", "initial offset, rotation angle (deg)")):
        x_all = c[key][c.present[key] & np.isfinite(c[key])]
        edges = np.unique(np.percentile(x_all, np.linspace(0, 100, nb + 1))) if len(x_all) else np.array([0.0, 1.0])
        for j, (m, mine) in enumerate(is_m.items()):
            x, ok = c[key][mine], conv[mine]
            known = c.present[key][mine]
            xs, ys, lo, hi = [], [], [], []
            for a, b in zip(edges[:-1], edges[1:]):
                sel = known & (a <= x) & (x <= b)
                n = int(sel.sum())
                if not n:
                    continue
                k = int((sel & ok).sum())
                w = wilson_interval(k, n)
                xs.append(0.5 * (a + b) + (j - (len(is_m) - 1) / 2) * 0.015 * (edges[-1] - edges[0]))
                ys.append(k / n)
                lo.append(max(0.0, k / n - w[0]))  # (rounding can make these -1e-17)
                hi.append(max(0.0, w[1] - k / n))
            if xs:
                ax.errorbar(xs, ys, yerr=[lo, hi], fmt="-o", ms=4, capsize=3, color=_color(m), label=m)
        ax.set_xlabel(label + " (equal-count bins)")
        ax.set_ylabel("success rate (95% Wilson CI)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend()
    paths.append(_save(fig, out / f"{prefix}success_vs_offset.png"))
    return paths


def plot_study(levels: list[tuple[float, dict]], xlabel: str, path: Path, title: str = "") -> Path:
    """Success rate (with 95 % Wilson intervals) and the median final position and orientation
    errors of the converged runs vs the study parameter, one curve per method.
    ``levels``: ``[(value, summary), ...]``."""
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))
    methods = list(levels[0][1]["methods"]) if levels else []
    x = np.array([v for v, _ in levels], float)
    dx = 0.012 * (x.max() - x.min()) if len(x) > 1 else 0.0  # side by side, not on top of each other
    nan = lambda v: np.nan if v is None else v  # noqa: E731
    for j, m in enumerate(methods):
        s = [summ["methods"][m] for _, summ in levels]
        xj = x + (j - (len(methods) - 1) / 2) * dx
        y = np.array([nan(d["success_rate"]) for d in s])
        lo = np.array([d["success_ci95"][0] for d in s])
        hi = np.array([d["success_ci95"][1] for d in s])
        axs[0].errorbar(xj, y, yerr=[np.maximum(0, y - lo), np.maximum(0, hi - y)], fmt="-o", ms=4, capsize=3, color=_color(m), label=m)
        for ax, key in ((axs[1], "final_pos_err_mm"), (axs[2], "final_rot_err_deg")):
            ax.plot(xj, [nan(d[f"{key}_median"]) for d in s], "-o", ms=4, color=_color(m), label=f"{m} median")
            ax.plot(xj, [nan(d.get(f"{key}_p95")) for d in s], "--", lw=1, color=_color(m), label=f"{m} p95")
    axs[0].set_ylabel("success rate (95% Wilson CI)")
    axs[0].set_ylim(-0.02, 1.02)
    axs[1].set_ylabel("final position error (mm), converged runs")
    axs[2].set_ylabel("final orientation error (deg), converged runs")
    for ax in axs:
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0 if ax is not axs[0] else -0.02)
    axs[0].legend()
    axs[1].legend(fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    return _save(fig, Path(path))


def plot_domain(cells: list[dict], method: str, path: Path, title: str = "") -> Path:
    """A convergence-domain map: ``method``'s success rate per cell, rotation about the optical
    axis across, tilt up, one panel per retreat level; each cell labelled with its rate and
    count. ``cells``: the rotation study's cells (``sim.campaign.studies.domain_cells``)."""
    plt = _plt()
    rolls, tilts, retreats = (sorted({c[k] for c in cells}) for k in ("roll_deg", "tilt_deg", "retreat_mm"))
    size = (1.6 + (0.6 + 0.75 * len(rolls)) * len(retreats), 1.8 + 0.55 * len(tilts))
    fig, axs = plt.subplots(1, len(retreats), figsize=size, squeeze=False, sharey=True, layout="constrained")  # (constrained: room for the colour bar)
    for ax, d in zip(axs[0], retreats):
        rate = np.full((len(tilts), len(rolls)), np.nan)
        for c in cells:
            s = c["methods"][method]
            if c["retreat_mm"] == d and s["n"]:
                i, j = tilts.index(c["tilt_deg"]), rolls.index(c["roll_deg"])
                rate[i, j] = s["success_rate"]
                ax.text(j, i, f"{100 * s['success_rate']:.0f}%\n{s['converged']}/{s['n']}", ha="center", va="center", fontsize=7)
        im = ax.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
        ax.set_xticks(range(len(rolls)), [f"{v:g}" for v in rolls])
        ax.set_yticks(range(len(tilts)), [f"{v:g}" for v in tilts])
        ax.set_xlabel("rotation about the optical axis (deg)")
        ax.set_title(f"retreat {d:g} mm")
    axs[0, 0].set_ylabel("tilt (deg)")
    fig.colorbar(im, ax=axs[0].tolist(), label="success rate")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_plan(p: Plan, done: Finished) -> None:
    """The figures of a finished plan (:func:`sensiservo.sim.campaign.studies.finish`): a
    campaign's plots in its folder, a rotation study's success-rate map per method, a sweep's
    curve per sub-study."""
    if p.study is None:
        (part,) = p.parts
        plot_campaign(done.rows[part.name], part.cfg.methods, part.out)
    elif p.study == ROTATION:
        (part,) = p.parts
        for m in part.cfg.methods:
            plot_domain(done.cells[part.name], m, p.out / f"campaign_domain_{m}.png", title=f"{m}: success rate ({p.base.trials} trials per cell)")
    else:
        for name in STUDY_GROUPS[p.study]:
            lv = done.payload["studies"][name]["levels"]
            plot_study([(x["value"], x["summary"]) for x in lv], STUDIES[name][0], p.out / f"campaign_study_{name}.png", title=f"{name} ({p.base.trials} trials per level)")
