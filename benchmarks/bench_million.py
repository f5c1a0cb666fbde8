"""A 10^6-trial campaign on a local Dask cluster: throughput, memory, and a resume after SIGKILL.

    PYTHONPATH=src python benchmarks/bench_million.py [--trials 1000000] [--out DIR]
        [--kill-after S] [--workers 2] [--batch-size 1000] [--interval 1] [--json]

Starts a ``distributed.LocalCluster`` in this process (``--workers`` worker processes, one
thread each), then runs ``sensiservo campaign`` as a subprocess -- the Dask *client* -- on it:
feature level, the ideal mover, the proposed law, the batch engine (the cheapest complete
trial). While it runs, this process samples the client's RSS and the workers' RSS every
``--interval`` s and the size of ``results.csv``. ``--kill-after S``: the client's whole process
group gets SIGKILL after S seconds (no clean-up of any kind), and the campaign is continued with
``sensiservo campaign --resume --out DIR --scheduler ...``. At the end ``results.csv`` is read
back line by line (bounded memory) and checked: every line whole, every trial index in
``[0, N)`` exactly once per method, none missing.

Printed (and written to ``DIR/bench_million.json`` with the samples): wall time of each phase,
trials/min of the run phase (the rows recorded while the file grew, over that time), the peak
RSS of the client during the run phase and overall (the overall peak includes the end of the
campaign: the whole file read as columns, sorted, summarised, drawn), the workers' peak RSS,
and the check.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

METHODS = ("proposed",)


def rss_mb(pid: int) -> float | None:
    """Resident set size of a process (MB), None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


class Sampler(threading.Thread):
    """RSS of the client and the workers, and the results file's size, every ``interval`` s."""

    def __init__(self, client_pid: int, worker_pids: list[int], csv_path: Path, interval: float, phase: str, t0: float):
        super().__init__(daemon=True)
        self.args = client_pid, worker_pids, csv_path, interval
        self.phase, self.t0, self.samples, self.stop = phase, t0, [], threading.Event()

    def run(self) -> None:
        pid, workers, path, dt = self.args
        while not self.stop.is_set():
            try:
                size = path.stat().st_size
            except FileNotFoundError:
                size = 0
            self.samples.append({"t_s": round(time.monotonic() - self.t0, 2), "phase": self.phase, "client_rss_mb": rss_mb(pid), "workers_rss_mb": [rss_mb(w) for w in workers], "csv_bytes": size})
            self.stop.wait(dt)


def run_client(cmd: list[str], csv_path: Path, worker_pids: list[int], interval: float, phase: str, t0: float, kill_after: float | None) -> tuple[int, float, list[dict]]:
    """Run the campaign command, sampled; SIGKILL its process group after ``kill_after`` s."""
    start = time.monotonic()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    s = Sampler(p.pid, worker_pids, csv_path, interval, phase, t0)
    s.start()
    try:
        if kill_after is not None:
            try:
                p.wait(timeout=kill_after)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        _, err = p.communicate()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        s.stop.set()
        s.join()
    if p.returncode not in (0, -signal.SIGKILL):
        raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}:\n{err[-3000:]}")
    return p.returncode, time.monotonic() - start, s.samples


def check_results(path: Path, n: int, methods: tuple[str, ...]) -> dict:
    """Every line whole and every trial exactly once per method (counts in an (n, methods) array)."""
    counts = np.zeros((n, len(methods)), np.int64)
    order = {m: k for k, m in enumerate(methods)}
    torn = out_of_range = 0
    with path.open(newline="") as f:
        header = next(csv.reader([f.readline()]))
        i_trial, i_method = header.index("trial"), header.index("method")
        for line in f:
            if not line.endswith("\n"):
                torn += 1
                continue
            fields = next(csv.reader([line]))
            t, k = int(fields[i_trial]), order[fields[i_method]]
            if 0 <= t < n:
                counts[t, k] += 1
            else:
                out_of_range += 1
    return {
        "rows": int(counts.sum()), "missing": int((counts == 0).sum()), "duplicated": int((counts > 1).sum()),
        "torn_lines": torn, "out_of_range": out_of_range, "ok": bool((counts == 1).all() and not torn and not out_of_range),
    }  # fmt: skip


def phase_stats(samples: list[dict]) -> dict:
    """The run phase: from the first sample to the last one where ``results.csv`` grew; its RSS
    peak leaves that last sample out (the summary of the whole file may have started by then)."""
    grew = [k for k in range(1, len(samples)) if samples[k]["csv_bytes"] > samples[k - 1]["csv_bytes"]]
    end = grew[-1] if grew else len(samples) - 1
    run = samples[: end + 1]
    peak = lambda ss, key: max((s[key] for s in ss if s[key] is not None), default=None)  # noqa: E731
    wpeak = max((w for s in samples for w in s["workers_rss_mb"] if w is not None), default=None)
    return {"run_s": run[-1]["t_s"] - run[0]["t_s"], "client_rss_peak_run_mb": peak(run[:-1] or run, "client_rss_mb"), "client_rss_peak_mb": peak(samples, "client_rss_mb"), "workers_rss_peak_mb": wpeak}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=1_000_000)
    ap.add_argument("--out", type=Path, default=Path("sensiservo-out/million"))
    ap.add_argument("--kill-after", type=float, default=None, help="SIGKILL the client after this many seconds, then --resume")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batch-size", type=int, default=1000)
    ap.add_argument("--interval", type=float, default=1.0, help="seconds between RSS samples")
    ap.add_argument("--json", action="store_true", help="print only the JSON")
    a = ap.parse_args()
    if a.out.exists():
        sys.exit(f"{a.out} exists: choose a new --out (the check needs a fresh campaign)")

    from distributed import Client, LocalCluster  # Dask: this script's reason to exist

    cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    try:
        with Client(cluster) as c:
            worker_pids = list(c.run(os.getpid).values())
        base = [sys.executable, "-m", "sensiservo.cli", "campaign", "--scheduler", cluster.scheduler_address, "--out", str(a.out), "--quiet", "--json"]
        first = [*base, "--trials", str(a.trials), "--methods", ",".join(METHODS), "--mover", "ideal", "--features-only", "--engine", "batch", "--batch-size", str(a.batch_size)]
        csv_path = a.out / "results.csv"
        t0 = time.monotonic()
        phases = []
        rc, wall, samples = run_client(first, csv_path, worker_pids, a.interval, "first", t0, a.kill_after)
        phases.append({"phase": "first", "returncode": rc, "wall_s": wall, "samples": samples})
        if rc == -signal.SIGKILL:
            killed = check_results(csv_path, a.trials, METHODS)  # what the killed run left (a torn last line is expected)
            phases[-1]["left"] = killed
            rc, wall, samples = run_client([*base, "--resume", "--batch-size", str(a.batch_size)], csv_path, worker_pids, a.interval, "resume", t0, None)
            phases.append({"phase": "resume", "returncode": rc, "wall_s": wall, "samples": samples})
    finally:
        cluster.close()
    check = check_results(csv_path, a.trials, METHODS)
    left = phases[0].get("left", {}).get("rows")
    for ph in phases:
        ph.update(phase_stats(ph["samples"]))
        rows = {"first": a.trials * len(METHODS) if left is None else left, "resume": a.trials * len(METHODS) - (left or 0)}[ph["phase"]]
        ph["trials"] = rows // len(METHODS)
        ph["trials_per_min"] = 60 * ph["trials"] / ph["run_s"] if ph["run_s"] > 0 else None
    doc = {
        "trials": a.trials, "methods": list(METHODS), "workers": a.workers, "batch_size": a.batch_size, "kill_after_s": a.kill_after,
        "load_average_end": os.getloadavg(), "check": check,
        "phases": [{k: v for k, v in ph.items() if k != "samples"} for ph in phases],
    }  # fmt: skip
    (a.out / "bench_million.json").write_text(json.dumps({**doc, "samples": [s for ph in phases for s in ph["samples"]]}, indent=1) + "\n")
    print(json.dumps(doc, indent=2))
    if not check["ok"]:
        sys.exit(1)


if __name__ == "__main__":
    main()
