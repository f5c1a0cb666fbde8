"""The suite's figure: success and steps against the rotation about the optical axis, per method."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is assumed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .figures import METHOD_COLORS  # noqa: E402

__all__ = ["plot_suite"]


def plot_suite(rows: list[dict], cases, path: Path) -> Path:
    """Top: steps to convergence against the rotation angle of the ``rotation_z`` cases (a
    cross at the top where the method failed, with its stop reason's kind); bottom: the
    largest retreat (mm, log scale) of each run."""
    angle = {c.name: c.angle_deg for c in cases if c.family == "rotation_z"}
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    top = max([r["steps"] for r in rows if r["name"] in angle] + [1])
    for m in methods:
        rr = sorted((r for r in rows if r["method"] == m and r["name"] in angle), key=lambda r: angle[r["name"]])
        x = np.array([angle[r["name"]] for r in rr])
        ok = np.array([r["converged"] for r in rr])
        steps = np.array([r["steps"] for r in rr], float)
        col = METHOD_COLORS.get(m, "k")
        a1.plot(x[ok], steps[ok], "-o", color=col, label=m, ms=4)
        a1.plot(x[~ok], np.full((~ok).sum(), top * 1.08), "x", color=col, ms=9, mew=2)
        a2.semilogy(x, np.maximum([r["max_retreat_mm"] for r in rr], 0.1), "-o", color=col, ms=4, label=m)
    a1.axhline(top * 1.08, color="0.8", lw=0.8)
    a1.set_ylabel("steps to converge (x: failed)")
    a1.set_title("pure rotation about the optical axis, desired camera 800 mm from the board")
    a1.legend()
    a2.set_ylabel("largest retreat [mm] (0.1 = none)")
    a2.set_xlabel("rotation about the optical axis at the start [deg]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
