"""Where the trials run, same rows from each: serial in this process, a local process pool,
or a Dask cluster; :func:`execute` hands a backend the units of work and appends their rows
to ``results.csv`` as each finishes.

- serial, in this process (``workers=1``);
- a local process pool (``workers=K``; forkserver workers with OpenCV at one thread). A worker
  that dies (killed, segfault) breaks the pool: it is rebuilt, the trials that were in flight
  are re-run one at a time, and a trial that kills its worker twice when running alone is
  recorded as failed;
- a Dask distributed cluster (``scheduler="tcp://host:port"``); Dask re-runs the tasks of a
  dead worker itself, and a task it gives up on (``KilledWorker``) is recorded as failed.

Every backend is handed units of work (:class:`Unit`) -- the indices of one trial (the trial engine) or of a
:class:`~.trials.TrialBatch` (the batch engine) -- and the process that runs a unit draws its
trials (:func:`~.trials.make_trial` costs about as much as a batched trial: on the client it
would be the bottleneck of a large campaign). At most a fixed number of units is in flight
(2 per pool worker, 4 per Dask thread), so the client's memory does not grow with the campaign.
"""

from __future__ import annotations

import csv
import multiprocessing as mp
import os
import signal
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import cv2

from .config import CampaignConfig, CampaignError
from .engines import ENGINES, default_engine, run_unit
from .results import RESULTS_FILE, write_rows
from .rows import error_text, failed_rows
from .trials import Trial, TrialBatch, make_trial

__all__ = ["Runner", "OnTrial", "Unit", "execute", "check_scheduler", "MAX_SOLO_CRASHES"]

MAX_SOLO_CRASHES = 2  # a trial that kills its worker this many times when run alone is recorded as failed
Runner = Callable[[CampaignConfig, "Trial | TrialBatch"], list[dict]]  # run_unit, or a stand-in (tests)
_WORKER: tuple[CampaignConfig, Runner] | None = None


def _init_worker(cfg: CampaignConfig, runner: Runner) -> None:
    """Process-pool worker: one OpenCV thread, Ctrl-C handled by the parent only."""


    global _WORKER
    cv2.setNumThreads(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER = (cfg, runner)


@dataclass(frozen=True)
class Unit:
    """What a backend hands a process: the indices of one trial (``batched`` False) or of a
    :class:`~.trials.TrialBatch`. Small to send; the trials are drawn where the unit runs."""

    indices: tuple[int, ...]
    batched: bool

    @property
    def index(self) -> int:
        return self.indices[0]

    def trials(self, cfg: CampaignConfig) -> "Trial | TrialBatch":
        if self.batched:
            return TrialBatch(tuple(make_trial(cfg, i) for i in self.indices))
        (i,) = self.indices
        return make_trial(cfg, i)


def _work(cfg: CampaignConfig, u: Unit, runner: Runner) -> tuple["Trial | TrialBatch", list[dict], int]:
    """Run one unit: (its trials, their rows, this process's pid)."""
    t = u.trials(cfg)
    return t, runner(cfg, t), os.getpid()


def _pool_task(u: Unit) -> tuple["Trial | TrialBatch", list[dict], int]:
    cfg, runner = _WORKER
    return _work(cfg, u, runner)


def _dask_task(cfg: CampaignConfig, u: Unit, runner: Runner) -> tuple["Trial | TrialBatch", list[dict], int]:
    cv2.setNumThreads(1)  # per process, idempotent; Dask workers have no initializer of ours
    return _work(cfg, u, runner)


OnTrial = Callable[[Trial, list[dict], int], None]  # (trial, rows, pid of the process that ran it)


def _run_serial(cfg: CampaignConfig, units: Iterable[Unit], on_trial: OnTrial, runner: Runner) -> None:
    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for u in units:
            t = u.trials(cfg)
            try:
                rows = runner(cfg, t)
            except Exception as e:  # as the other backends do with a task that raises
                rows = failed_rows(cfg, t, error_text(e))
            on_trial(t, rows, os.getpid())
    finally:
        cv2.setNumThreads(n)


def _run_pool(cfg: CampaignConfig, units: Iterable[Unit], workers: int, on_trial: OnTrial, runner: Runner) -> None:
    ctx = mp.get_context("forkserver")  # no fork of a threaded parent (rich's refresh thread)
    ctx.set_forkserver_preload(["sensiservo.sim.campaign"])
    source = iter(units)
    solo: deque[Unit] = deque()  # suspects of a crash: run one at a time, so a crash is attributable
    crashes: dict[int, int] = {}
    exhausted = False
    while True:
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(cfg, runner))
        inflight: dict = {}
        broken: list[Unit] = []
        unsent: list[Unit] = []  # could not be submitted: the pool broke first (not their fault)
        try:
            while True:
                while True:  # top up: 2 per worker keeps every worker busy
                    if solo:
                        if inflight:
                            break
                        u = solo.popleft()
                    elif len(inflight) < 2 * workers and not exhausted:
                        u = next(source, None)
                        if u is None:
                            exhausted = True
                            break
                    else:
                        break
                    try:
                        inflight[pool.submit(_pool_task, u)] = u
                    except BrokenProcessPool:  # a worker died since the last wait: rebuild
                        unsent.append(u)
                        break
                if unsent:
                    broken += inflight.values()
                    break
                if not inflight:
                    return
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for f in done:
                    u = inflight.pop(f)
                    try:
                        t, rows, pid = f.result()
                    except BrokenProcessPool:
                        broken.append(u)
                        continue
                    except Exception as e:  # e.g. a result that cannot be unpickled
                        t = u.trials(cfg)
                        rows, pid = failed_rows(cfg, t, error_text(e)), -1
                    on_trial(t, rows, pid)
                if broken:
                    broken += inflight.values()
                    break
        finally:
            pool.shutdown(wait=not (broken or unsent), cancel_futures=True)
        solo.extendleft(reversed(unsent))  # re-run them first, without counting a crash against them
        alone = len(broken) == 1 and not unsent  # it was the only trial in flight: the crash is its own
        for u in sorted(broken, key=lambda u: u.index, reverse=True):
            if alone:
                crashes[u.index] = crashes.get(u.index, 0) + 1
                if crashes[u.index] >= MAX_SOLO_CRASHES:
                    t = u.trials(cfg)
                    on_trial(t, failed_rows(cfg, t, f"WorkerDied: the worker process died {crashes[u.index]} times running this {'unit' if u.batched else 'trial'} alone"), -1)
                    continue
            solo.appendleft(u)


def _connect(address: str, connect_timeout: float = 10.0, workers_timeout: float = 60.0):
    """A Dask client of the scheduler at ``address`` with at least one worker, or :class:`CampaignError`."""
    # Dask's distributed (~1 s): only for a cluster
    from distributed import Client
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    try:
        parse_host_port(parse_address(address)[1])
    except ValueError as e:
        raise CampaignError(f"--scheduler {address!r}: not a scheduler address like tcp://host:port ({e})") from None
    try:
        client = Client(address, timeout=f"{connect_timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise CampaignError(f"cannot connect to the Dask scheduler at {address}: {e}") from None
    try:
        client.wait_for_workers(1, timeout=workers_timeout)
    except TimeoutError:
        client.close()
        raise CampaignError(f"the Dask scheduler at {address} has no workers (waited {workers_timeout:g} s)") from None
    return client


def check_scheduler(address: str, connect_timeout: float = 10.0) -> int:
    """Connect to the scheduler (before anything is written); return its number of worker threads."""
    client = _connect(address, connect_timeout)
    try:
        return sum(client.nthreads().values())
    finally:
        client.close()


def _run_dask(cfg: CampaignConfig, units: Iterable[Unit], address: str, on_trial: OnTrial, runner: Runner, connect_timeout: float = 10.0) -> None:
    from distributed import as_completed  # Dask: only for a cluster

    client = _connect(address, connect_timeout)
    try:
        # a bounded window of futures (4 units per worker thread): the client never holds the
        # campaign, only what is in flight; each finished unit is written and released at once
        window = max(8, 4 * sum(client.nthreads().values()))
        source, pending = iter(units), {}
        ac = as_completed(loop=client.loop)  # (not the default client: we set none)

        def submit() -> None:
            u = next(source, None)
            if u is not None:
                f = client.submit(_dask_task, cfg, u, runner, pure=False)
                pending[f.key] = u
                ac.add(f)

        for _ in range(window):
            submit()
        for f in ac:
            u = pending.pop(f.key)
            try:
                t, rows, pid = f.result()
            except Exception as e:  # KilledWorker (a worker died on it too often), lost connection, ...
                t = u.trials(cfg)
                rows, pid = failed_rows(cfg, t, error_text(e)), -1
            f.release()
            del f  # (as_completed yields it; nothing else may keep the result alive)
            on_trial(t, rows, pid)
            submit()
    finally:
        client.close()


def _units(todo: list[int], size: int, batched: bool) -> Iterable[Unit]:
    if not batched:
        return (Unit((i,), False) for i in todo)
    return (Unit(tuple(todo[k : k + size]), True) for k in range(0, len(todo), size))


def execute(
    cfg: CampaignConfig,
    out: Path,
    todo: Iterable[int],
    workers: int = 1,
    scheduler: str | None = None,
    on_trial: OnTrial | None = None,
    runner: Runner | None = None,
    connect_timeout: float = 10.0,
    engine: str | None = None,
    batch_size: int = 1000,
) -> None:
    """Run the trials ``todo`` and append their rows to ``out/results.csv`` as each finishes.
    ``workers`` 1: in this process; K > 1: a local pool of K processes; ``scheduler``: a Dask
    cluster (``workers`` is then ignored). ``on_trial(trial, rows, pid)`` after each is
    recorded; ``runner(cfg, unit) -> rows``: what runs a unit of work (a module-level function,
    as it is pickled by reference; default :func:`run_unit`). ``connect_timeout`` (s): to reach
    the Dask scheduler.

    ``engine``: ``"trial"`` runs trial by trial; ``"batch"`` (the default at feature level,
    :func:`~.engines.default_engine`) hands the backend units of
    ``batch_size`` trials, whose batchable methods (:func:`~.engines.batchable`) run on the batched
    engine (``sim.batch``) -- same rows, many times faster; a unit is then written (and lost
    on a crash) as a whole. With local workers the units are made small enough to keep every
    worker busy."""
    if workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {workers}")
    engine = engine or default_engine(cfg)
    if engine not in ENGINES:
        raise CampaignError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if batch_size < 1:
        raise CampaignError(f"--batch-size must be >= 1, got {batch_size}")
    runner = runner or run_unit
    csv_path = Path(out) / RESULTS_FILE
    todo = [int(i) for i in todo]
    n_par = 1 if (workers == 1 and not scheduler) else 2 * workers if not scheduler else 8
    units = _units(todo, max(1, min(batch_size, -(-len(todo) // n_par))), engine == "batch")
    per_trial = len(cfg.methods)
    with csv_path.open("a", newline="") as f:
        w = csv.writer(f, lineterminator="\n")

        def record(t, rows: list[dict], pid: int) -> None:
            write_rows(w, rows)
            f.flush()  # one write per unit: a killed campaign loses at most the units in flight
            if on_trial is None:
                return
            if isinstance(t, TrialBatch):
                for i, u in enumerate(t.trials):
                    on_trial(u, rows[i * per_trial : (i + 1) * per_trial], pid)
            else:
                on_trial(t, rows, pid)

        if scheduler:
            _run_dask(cfg, units, scheduler, record, runner, connect_timeout)
        elif workers == 1:
            _run_serial(cfg, units, record, runner)
        else:
            _run_pool(cfg, units, workers, record, runner)

