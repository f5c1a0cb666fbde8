"""Figures like the paper's Figs. 5-13, from a :class:`~sensiservo.report.records.RunRecord`."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is assumed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .records import RunRecord  # noqa: E402

__all__ = ["plot_run", "plot_comparison", "run_figure_jobs", "draw_jobs"]

POINT_NAMES = "ABCD"
COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
METHOD_COLORS = {"proposed": "tab:blue", "2.5d": "tab:green", "ibvs": "tab:red", "pbvs": "tab:purple"}


def _save(fig, path: Path, **margins: float) -> Path:
    # fixed margins (fractions of the figure), measured per figure: tight_layout renders every
    # text once more to measure it and took half of `sensiservo run`'s figure time (issue 22)
    fig.subplots_adjust(**margins)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_features(rec: RunRecord, path: Path) -> Path:
    """Image trajectories of points A-D (px), desired positions as filled markers (Figs. 5a, 8, 11)."""
    fig, ax = plt.subplots(figsize=(7, 5.4))
    uv = rec.corners_px  # (steps, 4, 2)
    for i in range(4):
        ax.plot(uv[:, i, 0], uv[:, i, 1], "-o", ms=3, color=COLORS[i], label=f"point {POINT_NAMES[i]}")
        ax.plot(*rec.desired_corners_px[i], "s", ms=10, color=COLORS[i], mec="k")
        ax.annotate(POINT_NAMES[i], rec.desired_corners_px[i], textcoords="offset points", xytext=(8, 8))
    ax.set_xlim(0, rec.image_size[0])
    ax.set_ylim(rec.image_size[1], 0)  # image y down
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.set_title(f"{rec.method}: feature points in the image (squares: desired)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path, left=0.11, right=0.97, bottom=0.2, top=0.93)


def plot_depths(rec: RunRecord, path: Path) -> Path:
    """Estimated depths per step, with the true depths dashed (Fig. 5b)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    if rec.est_depths.size:
        k = rec.servo_steps
        for i in range(4):
            ax.plot(k, 1e3 * rec.est_depths[:, i], "-o", ms=3, color=COLORS[i], label=f"point {POINT_NAMES[i]} (estimated)")
            ax.plot(k, 1e3 * rec.true_depths[:, i], "--", color=COLORS[i], alpha=0.6)
        ax.plot([], [], "k--", alpha=0.6, label="true")
        ax.legend(fontsize=8, ncol=2)
    else:
        ax.text(0.5, 0.5, f"{rec.method} does not estimate depths", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("servo step")
    ax.set_ylabel("depth [mm]")
    ax.set_title(f"{rec.method}: point depths")
    ax.grid(alpha=0.3)
    return _save(fig, path, left=0.11, right=0.97, bottom=0.12, top=0.92)


def plot_errors(rec: RunRecord, path: Path) -> Path:
    """End-effector position and orientation errors per step (Figs. 6, 9, 12)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    k = np.arange(len(rec.ee_error))
    for j, n in enumerate("xyz"):
        a.plot(k, rec.ee_error[:, j], "-o", ms=3, label=n)
        b.plot(k, rec.ee_error[:, 3 + j], "-o", ms=3, label=f"r{n}")
    a.set_ylabel("position error [mm]")
    b.set_ylabel("orientation error [deg]")
    for ax, t in ((a, "position"), (b, "orientation")):
        ax.set_xlabel("step (0 = initial, 1 = active step)")
        ax.axhline(0, color="k", lw=0.5)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_title(f"{rec.method}: end-effector {t} error")
    return _save(fig, path, left=0.07, right=0.98, bottom=0.13, top=0.92, wspace=0.22)


def plot_trajectory(rec: RunRecord, path: Path) -> Path:
    """End-effector trajectory in 3-D (Figs. 7, 10, 13)."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    p = 1e3 * rec.ee_positions
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "-o", ms=3, color=METHOD_COLORS.get(rec.method, "k"))
    ax.scatter(*p[0], color="k", s=40, label="start")
    ax.scatter(*(1e3 * rec.ee_desired), color="gold", edgecolor="k", s=80, marker="*", label="desired")
    # equal scale on the three axes: otherwise a 15 mm sideways step looks like a 200 mm jump
    allp = np.vstack([p, 1e3 * rec.ee_desired[None]])
    centre, half = (allp.min(axis=0) + allp.max(axis=0)) / 2, max(np.ptp(allp, axis=0).max() / 2 * 1.05, 10.0)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title(f"{rec.method}: end-effector trajectory ({rec.frame})")
    ax.legend(fontsize=8)
    return _save(fig, path, left=0.02, right=0.92, bottom=0.04, top=0.94)


def run_figure_jobs(rec: RunRecord, out: Path) -> list:
    """The figures of one run as zero-argument jobs (each draws and writes one file)."""
    out.mkdir(parents=True, exist_ok=True)
    m = rec.method.replace(".", "")
    return [
        lambda: plot_features(rec, out / f"{m}_features.png"),
        lambda: plot_depths(rec, out / f"{m}_depths.png"),
        lambda: plot_errors(rec, out / f"{m}_errors.png"),
        lambda: plot_trajectory(rec, out / f"{m}_trajectory.png"),
    ]


def plot_run(rec: RunRecord, out: Path) -> list[Path]:
    return [job() for job in run_figure_jobs(rec, out)]


def draw_jobs(jobs: list) -> None:
    """Run figure jobs, every second one in a forked child process when the machine has a second
    core: Agg draws one figure on one core, and the five figures of ``sensiservo run`` took ~0.9 s
    of its 1.8 s (issue 22). Serial without ``os.fork``, on one core, or when other threads run
    (a fork copies only the calling thread). A job that fails in the child raises here."""
    import os  # noqa: I001  (fork and threads: only here)
    import threading
    import traceback

    if len(jobs) < 2 or not hasattr(os, "fork") or (os.cpu_count() or 1) < 2 or threading.active_count() > 1:
        for job in jobs:
            job()
        return
    theirs, mine = jobs[0::2], jobs[1::2]
    pid = os.fork()
    if pid == 0:  # the child: its jobs, then out without running the parent's exit handlers
        code = 0
        try:
            for job in theirs:
                job()
        except BaseException:
            traceback.print_exc()
            code = 1
        finally:
            os._exit(code)
    try:
        for job in mine:
            job()
    finally:
        _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError("a figure failed in the drawing process (its traceback is on stderr)")


def plot_comparison(recs: list[RunRecord], path: Path) -> Path:
    """All methods: error norms per step and image trajectories."""
    fig, axes = plt.subplots(1, 2 + len(recs), figsize=(4.2 * (2 + len(recs)), 4))
    for rec in recs:
        c = METHOD_COLORS.get(rec.method, None)
        k = np.arange(len(rec.ee_error))
        axes[0].semilogy(k, np.maximum(np.linalg.norm(rec.ee_error[:, :3], axis=1), 1e-3), "-o", ms=3, color=c, label=rec.method)
        axes[1].semilogy(k, np.maximum(np.linalg.norm(rec.ee_error[:, 3:], axis=1), 1e-4), "-o", ms=3, color=c, label=rec.method)
    axes[0].set_ylabel("|position error| [mm]")
    axes[1].set_ylabel("|orientation error| [deg]")
    for ax in axes[:2]:
        ax.set_xlabel("step")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    for ax, rec in zip(axes[2:], recs):
        uv = rec.corners_px
        for i in range(4):
            ax.plot(uv[:, i, 0], uv[:, i, 1], "-", color=COLORS[i])
            ax.plot(*rec.desired_corners_px[i], "s", color=COLORS[i], mec="k")
        ax.set_xlim(0, rec.image_size[0])
        ax.set_ylim(rec.image_size[1], 0)
        ax.set_aspect("equal")
        ax.set_title(f"{rec.method}: image trajectories")
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
    fig.suptitle("Comparison of the methods from the same initial pose")
    n = 2 + len(recs)
    return _save(fig, path, left=0.2 / n, right=1 - 0.03 / n, bottom=0.12, top=0.86, wspace=0.35)
