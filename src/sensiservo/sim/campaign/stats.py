"""Campaign statistics: per-method statistics (with Wilson intervals) of the rows of
``results.csv`` as columns (:func:`~.results.read_columns`), so the summary of a campaign is a function of
its file only. ``report.campaign`` prints and plots what these return.

Definitions (per method, over its ``n`` recorded trials, failed ones included):

- ``success_rate`` = converged / n, ``success_ci95`` its 95 % Wilson score interval;
- ``steps_*``, ``final_*_err_*``: over the converged runs only (None if there are none); steps
  count the active step; the final error is of the end-effector (arm mover) or the camera
  (ideal mover) w.r.t. its desired pose, position as the norm of the translation (mm),
  orientation as the rotation angle (deg);
- ``fov_loss_rate``: runs that stopped because the features left the view (or the prediction
  gate rejected them) / n; ``monitor_rate``: runs with at least one monitor intervention / n;
- ``failed``: runs that raised (recorded with their error, not successes).
"""

from __future__ import annotations

import math

import numpy as np

from .columns import as_columns

__all__ = ["Z95", "wilson_interval", "method_stats", "summarize"]

Z95 = 1.959963984540054  # the 0.975 quantile of the standard normal


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for ``k`` successes in ``n`` trials (Wilson 1927; Newcombe 1998,
    method 3). ``n = 0``: ``(0, 1)``.

    >>> [round(v, 4) for v in wilson_interval(81, 263)]  # Newcombe (1998), Table I, example (i)
    [0.2553, 0.3662]
    """
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p, z2 = k / n, z * z
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _pct(values, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def method_stats(rows) -> dict:
    """The statistics of one method's rows (the definitions above): :class:`~.columns.Columns`
    or typed row dicts."""
    c = as_columns(rows)
    n = len(c)
    conv = c.truth("converged")
    k = int(conv.sum())
    steps, pos, rot = c["steps"][conv], c["final_pos_err_mm"][conv], c["final_rot_err_deg"][conv]
    mon = c["monitor_steps"][c.present["monitor_steps"]]
    lo, hi = wilson_interval(k, n)
    rate = (lambda x: int(x) / n) if n else (lambda x: None)
    return {
        "success_rate": rate(k),
        "success_ci95": [lo, hi],
        "steps_median": _pct(steps, 50),
        "steps_p90": _pct(steps, 90),
        "final_pos_err_mm_median": _pct(pos, 50),
        "final_rot_err_deg_median": _pct(rot, 50),
        "fov_loss_rate": rate(c.truth("features_lost").sum()),
        # additions to the contract
        "n": n,
        "converged": k,
        "failed": int((~c["status"]).sum()),
        "final_pos_err_mm_p95": _pct(pos, 95),
        "final_rot_err_deg_p95": _pct(rot, 95),
        "monitor_rate": rate((mon > 0).sum()),
        "monitor_steps_mean": float(np.mean(mon)) if len(mon) else None,
    }


def summarize(rows, methods) -> dict:
    """The JSON contract ``{"trials": N, "methods": {name: {...}}}`` of :class:`~.columns.Columns`
    or typed row dicts."""
    c = as_columns(rows, methods)
    return {"trials": c.n_trials(), "methods": {m: method_stats(c.of_method(m)) for m in methods}}
