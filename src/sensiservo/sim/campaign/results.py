"""The results folder: ``campaign.json`` (the configuration) and ``results.csv`` (one row per
trial x method, :data:`~.rows.CSV_FIELDS`), appended as trials finish, resumed after an
interruption, rewritten sorted when the campaign completes."""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from .config import CampaignConfig, CampaignError
from .rows import CSV_FIELDS, format_value, parse_row

__all__ = ["CONFIG_FILE", "RESULTS_FILE", "read_results", "write_rows", "load_config", "open_campaign", "finalize"]

CONFIG_FILE, RESULTS_FILE = "campaign.json", "results.csv"


def _lines(f) -> Iterator[str]:
    """The rows' lines of an open results file, each as written: a last line without its newline
    (the tail of a write a SIGKILL cut short) is not a row, even if its fields happen to parse
    (a number cut in the last column still does)."""
    for line in f:
        if line.endswith("\n"):
            yield line


def _records(path: Path) -> Iterator[tuple[dict | None, str]]:
    """``(typed row or None if it does not parse, raw line)`` for every whole line of ``path``
    after its header; :class:`CampaignError` if the header is not :data:`CSV_FIELDS`."""
    with path.open(newline="") as f:
        if tuple(next(csv.reader([f.readline()]), ())) != CSV_FIELDS:
            raise CampaignError(f"{path} is not a sensiservo campaign results file (unexpected columns)")
        current = [""]

        def source() -> Iterator[str]:
            for line in _lines(f):
                current[0] = line
                yield line

        # one line per row: no field holds a newline (rows.error_text removes them), and only
        # whole lines are read, so an unclosed quote cannot swallow the next rows
        for fields in csv.reader(source()):
            row = None
            if len(fields) == len(CSV_FIELDS):
                try:
                    row = parse_row(dict(zip(CSV_FIELDS, fields)))
                except ValueError:
                    pass
            yield row, current[0]


def read_results(path: Path, methods: Iterable[str] | None = None) -> list[dict]:
    """Typed rows of ``results.csv``, complete trials only (every one of ``methods``), sorted by
    trial and method order; a torn last line (a killed writer) and duplicates are dropped."""
    path = Path(path)
    if not path.exists():
        return []
    rows = [r for r, _ in _records(path) if r is not None]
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


def _keep_complete(path: Path, cfg: CampaignConfig, retry_failed: bool) -> np.ndarray:
    """Rewrite ``path`` (atomically) with only the whole, first-seen rows of trials below
    ``cfg.trials`` that have every method (``retry_failed``: and no failed row); return a boolean
    array, trial i done. Streams the file twice, raw lines, so memory does not grow with it
    beyond a few bytes per trial (a 10^6-trial campaign resumes in bounded memory)."""
    order = {m: i for i, m in enumerate(cfg.methods)}
    full = (1 << len(order)) - 1
    have = np.zeros(cfg.trials, np.uint16)  # bit k: a row of method k seen
    bad = np.zeros(cfg.trials, bool)
    keep = bytearray()  # per whole line: 1 if it is the first row of its (trial, method)
    if path.exists():
        for r, _ in _records(path):
            k = order.get(r["method"], -1) if r is not None else -1
            if k < 0 or not 0 <= r["trial"] < cfg.trials or have[r["trial"]] >> k & 1:
                keep.append(0)
                continue
            have[r["trial"]] |= 1 << k
            bad[r["trial"]] |= r["status"] != "ok"
            keep.append(1)
    done = have == full
    if retry_failed:
        done &= ~bad
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as out:
        csv.writer(out, lineterminator="\n").writerow(CSV_FIELDS)
        if keep:
            for (r, line), k in zip(_records(path), keep):
                if k and done[r["trial"]]:
                    out.write(line)
    os.replace(tmp, path)
    return done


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
    elif stored is not None or csv_path.exists():
        raise CampaignError(f"{out} already holds a campaign; resume it with --resume or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / (CONFIG_FILE + ".tmp")
    tmp.write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    os.replace(tmp, out / CONFIG_FILE)
    # drops torn lines, duplicates and incomplete trials before appending
    done = _keep_complete(csv_path, cfg, retry_failed and resume)
    return np.flatnonzero(~done).tolist()



def finalize(cfg: CampaignConfig, out: Path) -> list[dict]:
    """Rewrite ``results.csv`` sorted (trial, method) and return its rows."""
    rows = read_results(Path(out) / RESULTS_FILE, cfg.methods)
    _rewrite(Path(out) / RESULTS_FILE, rows)
    return rows

