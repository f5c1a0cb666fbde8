"""The end of a campaign at scale: ``studies.finish`` (sort ``results.csv``, ``summary.json``),
the figures (``report.campaign.plot_plan``) and ``report.html`` (``write_campaign_report``),
timed and with the peak RSS, on a synthetic results file of N trials.

    PYTHONPATH=src python benchmarks/bench_finish.py make --trials 333334 --out DIR [--seed-trials 300]
    PYTHONPATH=src python benchmarks/bench_finish.py run --out DIR [--json]

``make``: runs a real small campaign (``--seed-trials`` trials, the paper's three methods,
feature level, the ideal mover, offsets of +/-200 mm and +/-90 deg, the batched engine, one
process) and writes ``DIR/source.csv``:
its rows repeated with new trial indices (trial ``i`` of copy ``c`` becomes ``c * S + i``) up to
``--trials`` trials, in blocks of 1,000 trials in a shuffled order (as units finish on a
cluster), plus a few duplicated rows and a torn last line (a SIGKILLed writer), and
``DIR/campaign.json`` with that trial count.

``run``: copies ``source.csv`` to ``DIR/work/results.csv`` (not timed), then in a fresh
process (``python -c``, the code on ``PYTHONPATH``) times ``finish`` + ``plot_plan`` +
``write_campaign_report`` (wall and CPU time) and reads that process's peak RSS
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``) and its RSS after the imports, before the
finish. The same script measures the code before and after a change: only ``PYTHONPATH`` differs.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

BLOCK = 1000  # trials per shuffled block (a unit of the batched engine)

CHILD = r"""
import inspect, json, resource, sys, time
from pathlib import Path
from sensiservo.sim.campaign import load_config, studies
from sensiservo.report.campaign import plot_plan
from sensiservo.report.batch_report import write_campaign_report
out = Path(sys.argv[1])
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
p = studies.plan(load_config(out), out, None)
t0, c0 = time.perf_counter(), time.process_time()
done = studies.finish(p)
t1 = time.perf_counter()
plot_plan(p, done)
t2 = time.perf_counter()
# as the command calls it (before the columnar end it took no rows and read the files again)
if "rows" in inspect.signature(write_campaign_report).parameters:
    write_campaign_report(p, done.summaries, done.rows)
else:
    write_campaign_report(p, done.summaries)
t3, c3 = time.perf_counter(), time.process_time()
print(json.dumps({"finish_s": t1 - t0, "plots_s": t2 - t1, "report_s": t3 - t2, "total_s": t3 - t0, "cpu_s": c3 - c0,
                  "rss_after_imports_mb": rss0, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def make(out: Path, trials: int, seed_trials: int) -> None:
    from sensiservo.sim import campaign as cp
    from sensiservo.sim.envelope import Envelope

    out.mkdir(parents=True, exist_ok=True)
    # a wider envelope than the default (where every run converges), so the failures listing has rows
    cfg = cp.CampaignConfig(trials=seed_trials, seed=5, mover="ideal", envelope=Envelope(lateral_mm=200.0, rotation_deg=90.0, margin_px=0.0)).validate()
    with tempfile.TemporaryDirectory() as d:
        seed_out = Path(d) / "seed"
        cp.execute(cfg, seed_out, cp.open_campaign(cfg, seed_out), workers=1, engine="batch")
        cp.finalize(cfg, seed_out)
        lines = (seed_out / cp.RESULTS_FILE).read_text().splitlines(keepends=True)
    header, body = lines[0], lines[1:]
    per = len(cfg.methods)
    tails = [line.split(",", 1)[1] for line in body]  # everything after the trial index
    rng = np.random.default_rng(0)
    blocks = rng.permutation(-(-trials // BLOCK))
    with (out / "source.csv").open("w", newline="") as f:
        f.write(header)
        for b in blocks:
            for i in range(b * BLOCK, min(trials, (b + 1) * BLOCK)):
                j = (i % seed_trials) * per
                f.writelines(f"{i},{t}" for t in tails[j : j + per])
        f.writelines(f"{i},{tails[0]}" for i in (3, 7, 11))  # duplicates: the first-seen rows count
        f.write(f"{trials - 1},{tails[0]}"[:-9])  # a torn last line
    (out / "campaign.json").write_text(json.dumps({**cfg.to_dict(), "trials": trials}, indent=2) + "\n")
    conv = cp.CSV_FIELDS.index("converged")
    n_bad = sum(1 for r in csv.reader(body) if r[conv] != "True")
    print(f"{out / 'source.csv'}: {trials} trials x {per} methods, {(out / 'source.csv').stat().st_size / 1e6:.0f} MB; seed campaign {seed_trials} trials, {n_bad} rows not converged")


def run(out: Path) -> dict:
    work = out / "work"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    shutil.copy(out / "campaign.json", work / "campaign.json")
    shutil.copy(out / "source.csv", work / "results.csv")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-c", CHILD, str(work)], capture_output=True, text=True, env=env)
    if r.returncode:
        raise RuntimeError(r.stderr[-3000:])
    res = json.loads(r.stdout.strip().splitlines()[-1])
    res["rows"] = sum(1 for _ in (work / "results.csv").open()) - 1
    res["load"] = os.getloadavg()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("make", "run"))
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--trials", type=int, default=333_334)
    ap.add_argument("--seed-trials", type=int, default=300)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.what == "make":
        make(a.out, a.trials, a.seed_trials)
        return
    res = run(a.out)
    if a.json:
        print(json.dumps(res))
        return
    print(f"{res['rows']} rows: finish {res['finish_s']:.1f} s, plots {res['plots_s']:.1f} s, report {res['report_s']:.1f} s, "
          f"total {res['total_s']:.1f} s wall ({res['cpu_s']:.1f} s CPU); peak RSS {res['peak_rss_mb']:.0f} MB "
          f"({res['rss_after_imports_mb']:.0f} MB after the imports); load {res['load'][0]:.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
