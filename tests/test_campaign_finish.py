"""The end of a campaign in columns (issue 27): the sorted ``results.csv``, ``summary.json`` and
``study.json`` against a reference computed here from plain ``csv`` parsing -- the file's rules
(only whole lines, every field typed, the first row of a trial and method, complete trials,
sorted), the statistics from their definitions (the Wilson score interval from its formula,
percentiles by numpy on the parsed values) -- on a real campaign's rows in a file made hard to
read: shuffled, duplicated, a field that does not parse, a missing field, an unknown method, a
quoted non-ASCII error, a lone carriage return, numbers written otherwise than ``repr`` writes
them, a torn last line. (The sorted file copies each kept line as it was written: for the lines
a campaign writes, the bytes the typed rows would be written as.)"""

import csv
import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sensiservo.cli.testing import invoke
from sensiservo.sim import campaign as cp
from sensiservo.sim.campaign import results, studies
from sensiservo.sim.campaign.rows import _TYPES
from sensiservo.sim.envelope import Envelope

FIELDS = tuple(_TYPES)  # the schema: the file's columns and their types
Z = 1.959963984540054


# -- the reference -----------------------------------------------------------------------------------
def ref_parse(line: str) -> dict | None:
    """A whole line as a typed row, or None if it is not one."""
    if not line.endswith("\n"):
        return None
    try:
        fields = next(csv.reader([line]))
    except csv.Error:
        return None
    if len(fields) != len(FIELDS):
        return None
    row = {}
    for k, v in zip(FIELDS, fields):
        kind = _TYPES[k]
        try:
            row[k] = v if kind is str else None if v == "" else (v == "True") if kind is bool else kind(v)
        except ValueError:
            return None
    return row if row["trial"] is not None else None


def ref_lines(path: Path) -> list[tuple[dict, str]]:
    """``(row, line)`` of every line that is a row, in file order (text-mode lines, as written)."""
    with path.open(newline="") as f:
        assert f.readline().rstrip("\n") == ",".join(FIELDS)
        return [(r, line) for line in f if (r := ref_parse(line)) is not None]


def ref_first(path: Path, methods, keep=lambda r: True) -> dict:
    first = {}
    for r, line in ref_lines(path):
        if r["method"] in methods and keep(r):
            first.setdefault((r["trial"], r["method"]), (r, line))
    return first


def ref_sorted(path: Path, methods) -> list[tuple[dict, str]]:
    """The complete trials' first rows, sorted by trial and method order."""
    first = ref_first(path, methods)
    trials = sorted({t for t, _ in first})
    return [first[(t, m)] for t in trials if all((t, mm) in first for mm in methods) for m in methods]


def ref_wilson(k: int, n: int) -> list[float]:
    if n == 0:
        return [0.0, 1.0]
    p = k / n
    centre = (k + Z * Z / 2) / (n + Z * Z)
    half = Z * math.sqrt(n) / (n + Z * Z) * math.sqrt(p * (1 - p) + Z * Z / (4 * n))
    return [max(0.0, centre - half), min(1.0, centre + half)]


def ref_method(rows: list[dict]) -> dict:
    n = len(rows)
    conv = [r for r in rows if r["converged"] is True]
    pct = lambda key, q: float(np.percentile([r[key] for r in conv], q)) if conv else None  # noqa: E731
    mon = [r["monitor_steps"] for r in rows if r["monitor_steps"] is not None]
    rate = lambda c: c / n if n else None  # noqa: E731
    return {
        "success_rate": rate(len(conv)), "success_ci95": ref_wilson(len(conv), n),
        "steps_median": pct("steps", 50), "steps_p90": pct("steps", 90),
        "final_pos_err_mm_median": pct("final_pos_err_mm", 50), "final_rot_err_deg_median": pct("final_rot_err_deg", 50),
        "fov_loss_rate": rate(sum(r["features_lost"] is True for r in rows)),
        "n": n, "converged": len(conv), "failed": sum(r["status"] != "ok" for r in rows),
        "final_pos_err_mm_p95": pct("final_pos_err_mm", 95), "final_rot_err_deg_p95": pct("final_rot_err_deg", 95),
        "monitor_rate": rate(sum(v > 0 for v in mon)), "monitor_steps_mean": sum(mon) / len(mon) if mon else None,
    }  # fmt: skip


def ref_summary(rows: list[dict], methods) -> dict:
    return {"trials": len({r["trial"] for r in rows}), "methods": {m: ref_method([r for r in rows if r["method"] == m]) for m in methods}}


def close(a, b, path="") -> None:
    """Equal, floats to 1e-12 (relative), key order included."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), (path, list(a), list(b))
        for k in a:
            close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)) and a == pytest.approx(b, rel=1e-12, abs=1e-12), (path, a, b)
    else:
        assert a == b and type(a) is type(b), (path, a, b)


# -- a campaign's file, made hard to read ------------------------------------------------------------
CFG = cp.CampaignConfig(trials=12, seed=3, mover="ideal", envelope=Envelope(lateral_mm=200.0, rotation_deg=90.0, margin_px=0.0)).validate()


@pytest.fixture(scope="module")
def campaign_lines(tmp_path_factory) -> list[str]:
    """The sorted lines (header first) of a real campaign: the paper's three methods, some runs
    that do not converge."""
    out = tmp_path_factory.mktemp("ref") / "c"
    cp.execute(CFG, out, cp.open_campaign(CFG, out), workers=1)
    lines = (out / cp.RESULTS_FILE).read_text().splitlines(keepends=True)
    rows = [ref_parse(line) for line in lines[1:]]
    assert len(rows) == 12 * 3 and any(not r["converged"] for r in rows) and any(r["converged"] for r in rows)
    return lines


def _with(line: str, **change) -> str:
    """A row's line with some fields changed, written as the campaign writes rows."""
    fields = next(csv.reader([line]))
    for k, v in change.items():
        fields[FIELDS.index(k)] = v
    return _write(fields)


def _write(fields) -> str:
    import io

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(fields)
    return buf.getvalue()


def hard_file(lines: list[str], seed: int = 0) -> str:
    header, body = lines[0], lines[1:]
    rng = np.random.default_rng(seed)
    body = [body[i] for i in rng.permutation(len(body))]
    by = {(ref_parse(x)["trial"], ref_parse(x)["method"]): x for x in body}
    extra = [
        _with(by[(0, "proposed")], method="xyz"),  # not a method of the campaign
        # trial 50: every method, one with a field that does not parse (in a column the summary does not read)
        _with(by[(1, "proposed")], trial="50"), _with(by[(1, "2.5d")], trial="50"), _with(by[(1, "ibvs")], trial="50", he_x_mm="1.5x"),
        # trial 51: one row without its last field
        _with(by[(1, "proposed")], trial="51"), _with(by[(1, "2.5d")], trial="51"), _with(by[(1, "ibvs")], trial="51")[: -1].rsplit(",", 1)[0] + "\n",
        # trial 53: numbers float() and int() read that repr and str do not write: rows (kept as written)
        _with(by[(1, "proposed")], trial="53", he_y_mm="1_0"), _with(by[(1, "2.5d")], trial="53", seed=" +7"), _with(by[(1, "ibvs")], trial="53", he_z_mm="1E3"),
        # trial 52: a lone carriage return before a row (a text-mode reading ends a line there)
        _with(by[(1, "proposed")], trial="52"), _with(by[(1, "2.5d")], trial="52"), "junk,\r" + _with(by[(1, "ibvs")], trial="52"),
    ]  # fmt: skip
    # trial 60: every method raised (the outcome empty), its error quoted and not ASCII
    outcome = [k for k in FIELDS[FIELDS.index("converged") : FIELDS.index("elapsed_s")]]
    for m in CFG.methods:
        extra.append(_with(by[(3, m)], trial="60", status="failed", error='RuntimeError: "quoted", café | ünïcode', **dict.fromkeys(outcome, "")))
    out = [x for x in body + extra]
    out = [out[i] for i in rng.permutation(len(out))]
    i = out.index(by[(4, "ibvs")])
    out.insert(i, _with(by[(4, "ibvs")], steps="777"))  # a duplicate before the row: this one counts
    i = out.index(by[(2, "proposed")])
    out.insert(i + 1 + rng.integers(len(out) - i), _with(by[(2, "proposed")], steps="999"))  # after it: ignored
    return header + "".join(out) + _with(by[(5, "ibvs")], trial="70")[:-7]  # a torn last line


@pytest.mark.parametrize("chunk", [None, 997])
def test_finish_equals_the_reference_on_a_hard_file(tmp_path, campaign_lines, monkeypatch, chunk):
    if chunk is not None:  # chunks end inside rows: what is carried over to the next one
        monkeypatch.setattr(results, "CHUNK_CHARS", chunk)
    out = tmp_path / "c"
    cp.open_campaign(CFG, out)
    path = out / cp.RESULTS_FILE
    path.write_text(hard_file(campaign_lines))
    ref = ref_sorted(path, CFG.methods)
    ref_rows = [r for r, _ in ref]
    trials = sorted({r["trial"] for r in ref_rows})
    assert trials == [*range(12), 52, 53, 60]  # 50, 51 incomplete, 70 torn; 52's row after the "\r" is whole
    assert next(r for r in ref_rows if (r["trial"], r["method"]) == (4, "ibvs"))["steps"] == 777
    assert next(r for r in ref_rows if (r["trial"], r["method"]) == (2, "proposed"))["steps"] != 999

    p = studies.plan(CFG, out)
    done = studies.finish(p)
    assert path.read_bytes() == (campaign_lines[0] + "".join(line for _, line in ref)).encode()
    close(json.loads((out / "summary.json").read_text()), ref_summary(ref_rows, CFG.methods))
    close(done.payload, ref_summary(ref_rows, CFG.methods))
    # the columns finish returns: the file's rows, and lines of the new file
    c = done.rows["campaign"]
    assert c.trial.tolist() == [r["trial"] for r in ref_rows] and [c.methods[k] for k in c.method] == [r["method"] for r in ref_rows]
    assert c.rows(np.arange(len(c))) == ref_rows == cp.read_results(path, CFG.methods)
    assert cp.read_results(path) == ref_rows  # every method found in the file (here: all are the campaign's)


def test_reading_the_hard_file_unsorted_and_any_method(tmp_path, campaign_lines):
    path = tmp_path / cp.RESULTS_FILE
    path.write_text(hard_file(campaign_lines, seed=1))
    # methods None: every method in the file, a trial's in the order their first rows appear
    first = {}
    for r, _ in ref_lines(path):
        first.setdefault(r["trial"], {}).setdefault(r["method"], r)
    assert cp.read_results(path) == [r for t in sorted(first) for r in first[t].values()]
    assert cp.read_results(path, ("ibvs", "proposed")) == [r for r, _ in ref_sorted(path, ("ibvs", "proposed"))]


@pytest.mark.parametrize("retry_failed", [False, True])
def test_resume_keeps_what_the_reference_keeps(tmp_path, campaign_lines, retry_failed):
    """``open_campaign --resume``: the first rows of complete trials below the trial count (with
    ``retry_failed``, none failed), in file order; the others are to run."""
    out = tmp_path / "c"
    cp.open_campaign(CFG, out)
    path = out / cp.RESULTS_FILE
    path.write_text(hard_file(campaign_lines, seed=2))
    cfg = replace(CFG, trials=61)
    first = ref_first(path, cfg.methods, keep=lambda r: 0 <= r["trial"] < cfg.trials)
    done = {t for t, _ in first if all((t, m) in first for m in cfg.methods) and not (retry_failed and any(first[(t, m)][0]["status"] != "ok" for m in cfg.methods))}
    kept = [line for (t, _), (_, line) in first.items() if t in done]  # (first: in file order)
    todo = cp.open_campaign(cfg, out, resume=True, retry_failed=retry_failed)
    assert todo == [i for i in range(cfg.trials) if i not in done]
    assert path.read_text() == campaign_lines[0] + "".join(kept)
    assert (60 in done) is not retry_failed


def test_rotation_study_equals_the_reference(tmp_path):
    out = tmp_path / "rot"
    args = ["campaign", "--study", "rotation", "--grid", "0,120:0,30:0,300", "--trials", "2", "--methods", "proposed,ibvs", "--engine", "batch", "--workers", "1", "--quiet", "--out", str(out)]
    r = invoke(*args)
    assert r.returncode == 0, r.stderr
    cfg = cp.load_config(out / "rotation")
    rows = [r for r, _ in ref_sorted(out / "rotation" / cp.RESULTS_FILE, cfg.methods)]
    assert len(rows) == 2 * 8 * 2
    close(json.loads((out / "rotation" / "summary.json").read_text()), ref_summary(rows, cfg.methods))
    doc = json.loads((out / "study.json").read_text())
    cells = []
    for i, (roll, tilt, retreat) in enumerate(cfg.grid.cells):  # trial i is in cell i mod n_cells
        R = [r for r in rows if r["trial"] % cfg.grid.n_cells == i]
        cells.append({"roll_deg": roll, "tilt_deg": tilt, "retreat_mm": retreat, "trials": len({r["trial"] for r in R}), "methods": {m: ref_method([r for r in R if r["method"] == m]) for m in cfg.methods}})
    close(doc["studies"]["rotation"]["cells"], cells)


def test_noise_study_levels_equal_the_reference(tmp_path):
    out = tmp_path / "noise"
    r = invoke("campaign", "--study", "noise", "--trials", "2", "--methods", "proposed", "--mover", "ideal", "--workers", "1", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "study.json").read_text())
    levels = doc["studies"]["noise"]["levels"]
    assert len(levels) == 6
    for lv in levels:
        rows = [r for r, _ in ref_sorted(out / "noise" / lv["label"] / cp.RESULTS_FILE, ("proposed",))]
        close(lv["summary"], ref_summary(rows, ("proposed",)))
    shutil.rmtree(out)


def test_the_compiled_check_accepts_only_what_float_and_int_read():
    """``results._plain_number`` (the fast check of the number columns not kept) may leave a
    field to ``float()``/``int()``, never accept one they refuse; it accepts what repr writes."""
    check = lambda text, is_float: results._plain_number(np.frombuffer((text + ",").encode(), np.uint8), 0, len(text.encode()), is_float)  # noqa: E731
    rng = np.random.default_rng(4)
    floats = [repr(float(v)) for v in np.concatenate([rng.normal(0, 1e3, 300), 10.0 ** rng.uniform(-320, 308, 300), [0.0, -0.0, np.inf, -np.inf, np.nan]])]
    ints = [str(int(v)) for v in rng.integers(-(2**63), 2**63 - 1, 100, dtype=np.int64)]
    assert all(check(t, True) for t in floats) and all(check(t, False) for t in ints)
    odd = ["1.", ".5", "1e", "1e+", "e5", "-", "1.5x", "1_0", " 1", "+1", "1E3", "in", "infx", "nana", "-nan", "--1", "1..5", "1e5.5", "١"]
    for text in floats + ints + odd:
        for is_float, kind in ((True, float), (False, int)):
            try:
                kind(text)
                parses = True
            except ValueError:
                parses = False
            assert parses or not check(text, is_float), (text, is_float)
