"""The results folder: ``campaign.json`` (the configuration) and ``results.csv`` (one row per
trial x method, :data:`~.rows.CSV_FIELDS`), appended as trials finish, resumed after an
interruption, rewritten sorted when the campaign completes."""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable
from pathlib import Path

from .config import CampaignConfig, CampaignError
from .rows import CSV_FIELDS, format_value, parse_row

__all__ = ["CONFIG_FILE", "RESULTS_FILE", "read_results", "write_rows", "load_config", "open_campaign", "finalize"]

CONFIG_FILE, RESULTS_FILE = "campaign.json", "results.csv"


def read_results(path: Path, methods: Iterable[str] | None = None) -> list[dict]:
    """Typed rows of ``results.csv``, complete trials only (every one of ``methods``), sorted by
    trial and method order; a torn last line (a killed writer) and duplicates are dropped."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != CSV_FIELDS:
            raise CampaignError(f"{path} is not a sensiservo campaign results file (unexpected columns)")
        rows = []
        for r in reader:
            if None in r or any(v is None for v in r.values()):
                continue  # wrong number of fields: a torn line
            try:
                rows.append(parse_row(r))
            except ValueError:
                continue
    order = {m: i for i, m in enumerate(methods)} if methods is not None else None
    by_trial: dict[int, dict[str, dict]] = {}
    for r in rows:
        if order is None or r["method"] in order:
            by_trial.setdefault(r["trial"], {}).setdefault(r["method"], r)
    out = []
    for i in sorted(by_trial):
        got = by_trial[i]
        if order is not None and len(got) != len(order):
            continue
        out += sorted(got.values(), key=lambda r: order[r["method"]]) if order else list(got.values())
    return out




def write_rows(w, rows: Iterable[dict]) -> None:
    """Rows to a ``csv.writer``, every value as it round-trips."""
    w.writerows([format_value(r[k]) for k in CSV_FIELDS] for r in rows)


def _write_file(path: Path, rows: Iterable[dict]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(CSV_FIELDS)
        write_rows(w, rows)


def _rewrite(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    _write_file(tmp, rows)
    os.replace(tmp, path)


def load_config(out: Path) -> CampaignConfig | None:
    p = Path(out) / CONFIG_FILE
    if not p.exists():
        return None
    try:
        return CampaignConfig.from_dict(json.loads(p.read_text()))
    except (ValueError, KeyError, TypeError) as e:
        raise CampaignError(f"{p}: not a readable campaign configuration: {e}") from None


def open_campaign(cfg: CampaignConfig, out: Path, resume: bool = False, retry_failed: bool = False) -> list[int]:
    """Prepare ``out`` for ``cfg``; return the indices of the trials still to run.

    New campaign: ``out`` must not hold one. ``resume``: ``out`` must hold the same campaign (the
    trial count may grow); its complete trials are kept (``retry_failed``: except those with a
    failed row), the rest run again."""
    cfg.validate()
    out = Path(out)
    stored = load_config(out)
    csv_path = out / RESULTS_FILE
    if resume:
        if stored is None:
            raise CampaignError(f"--resume: {out} holds no campaign ({CONFIG_FILE} missing)")
        if not cfg.same_campaign(stored):
            raise CampaignError(f"--resume: the options differ from the campaign in {out}; give only --trials (to extend it) or none")
        if cfg.trials < stored.trials:
            raise CampaignError(f"--resume: --trials {cfg.trials} is fewer than the campaign's {stored.trials}")
        rows = read_results(csv_path, cfg.methods)
        if retry_failed:
            bad = {r["trial"] for r in rows if r["status"] != "ok"}
            rows = [r for r in rows if r["trial"] not in bad]
        rows = [r for r in rows if r["trial"] < cfg.trials]
    else:
        if stored is not None or csv_path.exists():
            raise CampaignError(f"{out} already holds a campaign; resume it with --resume or choose another --out")
        rows = []
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / (CONFIG_FILE + ".tmp")
    tmp.write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    os.replace(tmp, out / CONFIG_FILE)
    _rewrite(csv_path, rows)  # drops torn lines and incomplete trials before appending
    done = {r["trial"] for r in rows}
    return [i for i in range(cfg.trials) if i not in done]



def finalize(cfg: CampaignConfig, out: Path) -> list[dict]:
    """Rewrite ``results.csv`` sorted (trial, method) and return its rows."""
    rows = read_results(Path(out) / RESULTS_FILE, cfg.methods)
    _rewrite(Path(out) / RESULTS_FILE, rows)
    return rows

