"""The results file's schema: one row per trial x method, columns :data:`CSV_FIELDS`.

A row is the trial (its index, seed, initial offset and drawn errors), then the outcome -- the
columns of :class:`~sensiservo.sim.summary.RunSummary`, empty for a failed run -- then the
wall time. Every row is built here, the outcome only from a ``RunSummary``.
"""

from __future__ import annotations

import numpy as np

from ..summary import RunSummary
from .config import CampaignConfig
from .trials import Trial, TrialBatch

__all__ = ["CSV_FIELDS", "base_row", "summary_row", "failed_rows", "error_text", "parse_row", "format_value"]

_OFFSET = ("dx_mm", "dy_mm", "dz_mm", "drx_deg", "dry_deg", "drz_deg")
_TRIAL = {
    "trial": int, "seed": int, "method": str, "status": str, "error": str,
    **dict.fromkeys(_OFFSET, float), "offset_pos_mm": float, "offset_rot_deg": float,
    "noise_px": float, "focal_pct": float, "pp_u_px": float, "pp_v_px": float,
    **dict.fromkeys(("he_x_mm", "he_y_mm", "he_z_mm", "he_rx_deg", "he_ry_deg", "he_rz_deg"), float),
}  # fmt: skip
_TYPES = {**_TRIAL, **RunSummary.columns(), "elapsed_s": float}
CSV_FIELDS = tuple(_TYPES)


def base_row(t: Trial, method: str) -> dict:
    """The trial's columns, the outcome empty and ``status`` failed (until a summary fills it)."""
    o = np.asarray(t.offset, float)
    row = dict.fromkeys(CSV_FIELDS, "")
    row.update(trial=t.index, seed=t.seed, method=method, status="failed", error=t.error)
    row.update(zip(_OFFSET, (float(v) for v in o)))
    row.update(offset_pos_mm=float(np.linalg.norm(o[:3])), offset_rot_deg=float(np.linalg.norm(o[3:])))
    row.update(noise_px=t.noise_px, focal_pct=t.focal_pct, pp_u_px=t.principal_point_px[0], pp_v_px=t.principal_point_px[1])
    row.update(zip(("he_x_mm", "he_y_mm", "he_z_mm"), t.hand_eye_mm))
    row.update(zip(("he_rx_deg", "he_ry_deg", "he_rz_deg"), t.hand_eye_deg))
    return row


def summary_row(t: Trial, method: str, s: RunSummary) -> dict:
    """The row of a run that completed."""
    row = base_row(t, method)
    row.update(status="ok", **s.row())
    return row


def error_text(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}".replace("\r", " ").replace("\n", " | ")[:500]


def failed_rows(cfg: CampaignConfig, t: Trial | TrialBatch, error: str) -> list[dict]:
    """Rows of every method of a trial (or of every trial of a batch) that could not run."""
    if isinstance(t, TrialBatch):
        return [r for u in t.trials for r in failed_rows(cfg, u, error)]
    rows = [base_row(t, m) for m in cfg.methods]
    for r in rows:
        r["error"] = error
    return rows


def parse_row(row: dict) -> dict:
    """A row of strings as read from the file, typed; ``ValueError`` if a value does not parse."""
    out = {}
    for k in CSV_FIELDS:
        v, kind = row[k], _TYPES[k]
        if kind is str:
            out[k] = v
        elif v == "":
            out[k] = None
        elif kind is bool:
            out[k] = v == "True"
        else:
            out[k] = kind(v)
    return out


def format_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return str(v)
