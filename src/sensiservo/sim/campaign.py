"""Monte Carlo campaigns: many random initial poses, every method from each, nothing lost.

A *trial* is ``(index, seed, initial offset, calibration errors, pixel noise)``. Everything about
trial ``i`` comes from ``SeedSequence(campaign seed, spawn_key=(i,))`` -- three independent
child streams for the pose (rejection-sampled from the :class:`~sensiservo.sim.envelope.Envelope`),
the calibration errors, and the noise seed every method of the trial runs with -- so a trial is
the same whichever worker runs it, in whatever order, and changing an error range (a robustness
study) keeps the poses and noise (common random numbers).

Execution backends, same rows from each:

- serial, in this process (``workers=1``);
- a local process pool (``workers=K``; forkserver workers with OpenCV at one thread). A worker
  that dies (killed, segfault) breaks the pool: it is rebuilt, the trials that were in flight
  are re-run one at a time, and a trial that kills its worker twice when running alone is
  recorded as failed;
- a Dask distributed cluster (``scheduler="tcp://host:port"``); Dask re-runs the tasks of a
  dead worker itself, and a task it gives up on (``KilledWorker``) is recorded as failed.

Results: ``results.csv`` in the output folder, one row per trial x method (columns
:data:`CSV_FIELDS`), appended (and flushed) as each trial finishes; ``campaign.json`` holds the
configuration. A campaign that was interrupted is resumed from the folder: only the trials
without a complete set of rows run again. A method that raises is recorded as ``failed`` with
its error and the campaign goes on. When the campaign completes the CSV is rewritten sorted by
trial and method, so the same campaign gives the same file on any backend (except the
``elapsed_s`` column, wall time).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .envelope import Envelope
from .experiment import METHODS, PAPER_METHODS, run_method, summary_row
from .scenario import ErrorsCfg, InitialCfg, Scenario, ScenarioError

__all__ = [
    "CSV_FIELDS",
    "CampaignConfig",
    "CampaignError",
    "Trial",
    "make_trial",
    "trial_scenario",
    "run_trial",
    "run_trial_batch",
    "run_unit",
    "TrialBatch",
    "batchable",
    "ENGINES",
    "failed_rows",
    "open_campaign",
    "execute",
    "finalize",
    "read_results",
    "load_config",
    "check_scheduler",
    "STUDIES",
    "study_configs",
]

CONFIG_FILE, RESULTS_FILE = "campaign.json", "results.csv"
ERR_KEYS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
CSV_FIELDS = (
    "trial", "seed", "method", "status", "error",
    "dx_mm", "dy_mm", "dz_mm", "drx_deg", "dry_deg", "drz_deg", "offset_pos_mm", "offset_rot_deg",
    "noise_px", "focal_pct", "pp_u_px", "pp_v_px",
    "he_x_mm", "he_y_mm", "he_z_mm", "he_rx_deg", "he_ry_deg", "he_rz_deg",
    "converged", "steps", "stop_reason",
    *(f"err_{k}" for k in ERR_KEYS), "final_pos_err_mm", "final_rot_err_deg",
    "min_border_px", "features_lost", "monitor_steps", "elapsed_s",
)  # fmt: skip
_INT = {"trial", "seed", "steps", "monitor_steps"}
_BOOL = {"converged", "features_lost"}
_STR = {"method", "status", "error", "stop_reason"}
MAX_SOLO_CRASHES = 2  # a trial that kills its worker this many times when run alone is recorded as failed


class CampaignError(ValueError):
    """A campaign that cannot run as asked (bad option, folder in use, scheduler unreachable). Exit code 2."""


@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign is (not how it is executed). Ranges are drawn uniformly per trial:
    ``focal_pct`` in ``[lo, hi]`` (%), each principal-point coordinate in ``+/-principal_point_px``,
    each hand-eye translation component in ``+/-hand_eye_mm`` and rotation-vector component in
    ``+/-hand_eye_deg``. ``noise_px`` None: the scenario's ``camera.pixel_noise_px`` (feature level
    only; rendered images get the scenario's ``[render]`` noise). ``mover``: "arm" (the UP6, as
    ``sensiservo run``) or "ideal" (exact camera steps, ~5x faster)."""

    trials: int = 100
    methods: tuple[str, ...] = PAPER_METHODS
    seed: int = 0
    features_only: bool = True
    mover: str = "arm"
    noise_px: float | None = None
    focal_pct: tuple[float, float] = (0.0, 0.0)
    principal_point_px: float = 0.0
    hand_eye_mm: float = 0.0
    hand_eye_deg: float = 0.0
    envelope: Envelope = field(default_factory=Envelope)
    scenario: Scenario = field(default_factory=Scenario)

    def validate(self) -> "CampaignConfig":
        def bad(msg):
            raise CampaignError(msg)

        if not 1 <= self.trials <= 10_000_000:
            bad(f"--trials must be between 1 and 10000000, got {self.trials}")
        if not self.methods:
            bad("no methods given")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            bad(f"unknown method {', '.join(unknown)}; choose from {', '.join(METHODS)} or all")
        if len(set(self.methods)) != len(self.methods):
            bad(f"a method is listed twice: {', '.join(self.methods)}")
        if not 0 <= self.seed < 2**63:
            bad(f"--seed must be in [0, 2^63), got {self.seed}")
        if self.mover not in ("arm", "ideal"):
            bad(f"--mover must be arm or ideal, got {self.mover!r}")
        if self.noise_px is not None and not (math.isfinite(self.noise_px) and 0 <= self.noise_px <= 20):
            bad(f"--noise-px must be in [0, 20], got {self.noise_px}")
        lo, hi = self.focal_pct
        if not (-50 <= lo <= hi <= 50):
            bad(f"--focal-pct range must satisfy -50 <= lo <= hi <= 50, got {lo}:{hi}")
        for name, v, top in (("--pp-px", self.principal_point_px, 1000), ("--hand-eye-mm", self.hand_eye_mm, 1000), ("--hand-eye-deg", self.hand_eye_deg, 45)):
            if not (math.isfinite(v) and 0 <= v <= top):
                bad(f"{name} must be in [0, {top}], got {v}")
        e = self.envelope
        if not (e.lateral_mm >= 0 and 0 <= e.back_mm[0] <= e.back_mm[1] and 0 <= e.rotation_deg <= 90 and e.margin_px >= 0):
            bad(f"invalid envelope {e}")
        try:  # the desired view must be whole (the initial offset is replaced per trial)
            self.scenario.model_copy(update={"initial": InitialCfg(offset_mm_deg=[0.0] * 6)}).check_views()
        except ScenarioError as ex:
            bad(f"scenario {self.scenario.name}: {ex}")
        return self

    # -- campaign.json ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("trials", "seed", "features_only", "mover", "noise_px", "principal_point_px", "hand_eye_mm", "hand_eye_deg")}
        d["methods"] = list(self.methods)
        d["focal_pct"] = list(self.focal_pct)
        d["envelope"] = {**asdict(self.envelope), "back_mm": list(self.envelope.back_mm)}
        d["scenario"] = self.scenario.model_dump(mode="json")
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CampaignConfig":
        env = dict(d["envelope"])
        env["back_mm"] = tuple(env["back_mm"])
        return cls(
            trials=int(d["trials"]), methods=tuple(d["methods"]), seed=int(d["seed"]), features_only=bool(d["features_only"]),
            mover=d["mover"], noise_px=d["noise_px"], focal_pct=tuple(d["focal_pct"]), principal_point_px=float(d["principal_point_px"]),
            hand_eye_mm=float(d["hand_eye_mm"]), hand_eye_deg=float(d["hand_eye_deg"]), envelope=Envelope(**env),
            scenario=Scenario.model_validate(d["scenario"]),
        )  # fmt: skip

    def same_campaign(self, other: "CampaignConfig") -> bool:
        """Same trials (up to the count: trial i does not depend on how many there are)."""
        a, b = self.to_dict(), other.to_dict()
        a.pop("trials"), b.pop("trials")
        return a == b


# -- trials ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Trial:
    index: int
    seed: int  # the noise seed every method of the trial runs with
    offset: tuple[float, ...]  # initial camera pose in the desired camera frame, mm / deg
    noise_px: float
    focal_pct: float
    principal_point_px: tuple[float, float]
    hand_eye_mm: tuple[float, float, float]
    hand_eye_deg: tuple[float, float, float]
    error: str = ""  # non-empty: the trial could not be drawn (all its methods are recorded failed)


def make_trial(cfg: CampaignConfig, index: int) -> Trial:
    """Trial ``index`` of the campaign: a function of ``(cfg.seed, index)`` and the ranges only."""
    pose_ss, err_ss, noise_ss = np.random.SeedSequence(cfg.seed, spawn_key=(index,)).spawn(3)
    seed = int(noise_ss.generate_state(1, np.uint64)[0] >> np.uint64(1))  # 63 bits: fits the scenario's seed field
    erng = np.random.default_rng(err_ss)  # always the same draws in the same order, whatever the ranges
    focal = float(erng.uniform(*cfg.focal_pct))
    pp = tuple(float(v) for v in erng.uniform(-cfg.principal_point_px, cfg.principal_point_px, 2))
    he_mm = tuple(float(v) for v in erng.uniform(-cfg.hand_eye_mm, cfg.hand_eye_mm, 3))
    he_deg = tuple(float(v) for v in erng.uniform(-cfg.hand_eye_deg, cfg.hand_eye_deg, 3))
    noise = float(cfg.scenario.camera.pixel_noise_px if cfg.noise_px is None else cfg.noise_px)
    sc, error = cfg.scenario, ""
    try:
        offset, _ = cfg.envelope.sample(np.random.default_rng(pose_ss), sc.rectangle(), sc.desired_pose(), sc.true_camera())
        offset = tuple(float(v) for v in offset)
    except RuntimeError as e:
        offset, error = (math.nan,) * 6, f"envelope: {e}"
    return Trial(index, seed, offset, noise, focal, pp, he_mm, he_deg, error)


def trial_scenario(cfg: CampaignConfig, t: Trial) -> Scenario:
    sc = cfg.scenario
    errors = ErrorsCfg(focal_pct=t.focal_pct, principal_point_px=list(t.principal_point_px), hand_eye_mm=list(t.hand_eye_mm), hand_eye_deg=list(t.hand_eye_deg))
    return sc.model_copy(
        update={
            "initial": InitialCfg(offset_mm_deg=list(t.offset)),
            "camera": sc.camera.model_copy(update={"pixel_noise_px": t.noise_px}),
            "errors": errors,
            "seed": t.seed,
        }
    )


def _base_row(t: Trial, method: str) -> dict:
    o = np.asarray(t.offset, float)
    row = dict.fromkeys(CSV_FIELDS, "")
    row.update(trial=t.index, seed=t.seed, method=method, status="failed", error=t.error)
    row.update(zip(("dx_mm", "dy_mm", "dz_mm", "drx_deg", "dry_deg", "drz_deg"), (float(v) for v in o)))
    row.update(offset_pos_mm=float(np.linalg.norm(o[:3])), offset_rot_deg=float(np.linalg.norm(o[3:])))
    row.update(noise_px=t.noise_px, focal_pct=t.focal_pct, pp_u_px=t.principal_point_px[0], pp_v_px=t.principal_point_px[1])
    row.update(zip(("he_x_mm", "he_y_mm", "he_z_mm"), t.hand_eye_mm))
    row.update(zip(("he_rx_deg", "he_ry_deg", "he_rz_deg"), t.hand_eye_deg))
    return row


def _error_text(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}".replace("\r", " ").replace("\n", " | ")[:500]


def failed_rows(cfg: CampaignConfig, t, error: str) -> list[dict]:
    if isinstance(t, TrialBatch):
        return [r for u in t.trials for r in failed_rows(cfg, u, error)]
    rows = [_base_row(t, m) for m in cfg.methods]
    for r in rows:
        r["error"] = error
    return rows


def _method_row(t: Trial, m: str, sc: Scenario | None, cfg: CampaignConfig) -> dict:
    row, t0 = _base_row(t, m), time.perf_counter()
    if sc is not None:
        try:
            run = run_method(m, sc, features_only=cfg.features_only, seed=t.seed, arm=cfg.mover == "arm")
            s = summary_row(run)
            _fill_row(row, s["converged"], s["steps"], s["stop_reason"], s["final_error"], s["min_border_margin_px"], s["features_lost"], sum(1 for r in run.result.results if r.diagnostics.monitor))
        except Exception as ex:  # recorded, never dropped; KeyboardInterrupt still stops
            row.update(status="failed", error=_error_text(ex))
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def _fill_row(row: dict, converged: bool, steps: int, reason: str, e: dict, min_border: float, lost: bool, monitor_steps: int) -> None:
    row.update(status="ok", converged=bool(converged), steps=int(steps), stop_reason=reason)
    row.update({f"err_{k}": e[k] for k in ERR_KEYS})
    row["final_pos_err_mm"] = math.sqrt(sum(e[k] ** 2 for k in ERR_KEYS[:3]))
    row["final_rot_err_deg"] = math.sqrt(sum(e[k] ** 2 for k in ERR_KEYS[3:]))
    row.update(min_border_px=float(min_border), features_lost=bool(lost), monitor_steps=int(monitor_steps))


def run_trial(cfg: CampaignConfig, t: Trial) -> list[dict]:
    """Every method of ``cfg`` from the trial's pose with the trial's seed: one row each. A method
    that raises gives a ``failed`` row with the error; the others still run."""
    sc = trial_scenario(cfg, t) if not t.error else None
    return [_method_row(t, m, sc, cfg) for m in cfg.methods]


# -- the batched engine -------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialBatch:
    """Trials run together by the batched engine (one unit of work for a backend)."""

    trials: tuple[Trial, ...]

    @property
    def index(self) -> int:
        return self.trials[0].index


def batchable(cfg: CampaignConfig, method: str) -> bool:
    """Whether ``method`` of ``cfg`` runs on :func:`~sensiservo.sim.batch.run_batch` (feature
    level, ideal mover, triangulation depth, a law with a compiled kernel); others run trial by trial."""
    from .batch import BATCH_METHODS

    return cfg.features_only and cfg.mover == "ideal" and cfg.scenario.servo.depth != "paper" and method in BATCH_METHODS


def run_trial_batch(cfg: CampaignConfig, unit: TrialBatch) -> list[dict]:
    """The rows of every trial of ``unit`` (trial order, then ``cfg.methods`` order), the same
    rows :func:`run_trial` gives (to rounding; ``tests/test_campaign.py``). Batchable methods run
    all trials at once; ``elapsed_s`` is then the batch's wall time divided among its trials."""
    from spatialmath import SE3

    from .batch import run_batch
    from .experiment import make_law
    from .scene import pose_error_mm_deg

    trials = list(unit.trials)
    scs = {t.index: trial_scenario(cfg, t) for t in trials if not t.error}
    rows: dict[tuple[int, str], dict] = {}
    live = [t for t in trials if not t.error]
    for m in cfg.methods:
        if not (batchable(cfg, m) and live):
            continue
        t0 = time.perf_counter()
        sc0 = scs[live[0].index]
        try:
            res = run_batch(
                make_law(m, sc0), sc0.rectangle(), sc0.desired_pose(), [scs[t.index].initial_pose() for t in live],
                camera=sc0.true_camera(), noise_px=live[0].noise_px, seeds=[t.seed for t in live],
                believed=[scs[t.index].believed_camera() for t in live], hand_eye_error=[scs[t.index].hand_eye_error() for t in live],
                depth_scale=sc0.servo.depth_scale, max_steps=sc0.servo.max_steps,
            )  # fmt: skip
            error = None
        except Exception as ex:
            res, error = None, _error_text(ex)
        share = (time.perf_counter() - t0) / len(live)
        T_d = sc0.desired_pose()
        for i, t in enumerate(live):
            row = _base_row(t, m)
            if res is None:
                row.update(status="failed", error=error)
            else:
                e = dict(zip(ERR_KEYS, (float(v) for v in pose_error_mm_deg(T_d, SE3(res.poses[i], check=False)))))
                _fill_row(row, res.converged[i], res.steps[i] + int(res.moved[i]), res.reason[i], e, res.min_border_px[i], res.features_lost[i], res.monitor_steps[i])
            row["elapsed_s"] = share
            rows[(t.index, m)] = row
    out = []
    for t in trials:
        sc = scs.get(t.index)
        out += [rows.get((t.index, m)) or _method_row(t, m, sc, cfg) for m in cfg.methods]
    return out


def run_unit(cfg: CampaignConfig, unit) -> list[dict]:
    """A backend's unit of work: a :class:`Trial` (the per-trial engine) or a :class:`TrialBatch`."""
    return run_trial_batch(cfg, unit) if isinstance(unit, TrialBatch) else run_trial(cfg, unit)


# -- workers ---------------------------------------------------------------------------------
Runner = Callable[[CampaignConfig, "Trial | TrialBatch"], list[dict]]  # run_unit, or a stand-in (tests)
_WORKER: tuple[CampaignConfig, Runner] | None = None


def _init_worker(cfg: CampaignConfig, runner: Runner) -> None:
    """Process-pool worker: one OpenCV thread, Ctrl-C handled by the parent only."""
    import signal

    import cv2

    global _WORKER
    cv2.setNumThreads(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER = (cfg, runner)


def _pool_task(t: Trial) -> tuple[list[dict], int]:
    cfg, runner = _WORKER
    return runner(cfg, t), os.getpid()


def _dask_task(cfg: CampaignConfig, t: Trial, runner: Runner) -> tuple[list[dict], int]:
    import cv2

    cv2.setNumThreads(1)  # per process, idempotent; Dask workers have no initializer of ours
    return runner(cfg, t), os.getpid()


OnTrial = Callable[[Trial, list[dict], int], None]  # (trial, rows, pid of the process that ran it)


def _run_serial(cfg: CampaignConfig, trials: Iterable[Trial], on_trial: OnTrial, runner: Runner) -> None:
    import cv2

    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for t in trials:
            try:
                rows = runner(cfg, t)
            except Exception as e:  # as the other backends do with a task that raises
                rows = failed_rows(cfg, t, _error_text(e))
            on_trial(t, rows, os.getpid())
    finally:
        cv2.setNumThreads(n)


def _run_pool(cfg: CampaignConfig, trials: Iterable[Trial], workers: int, on_trial: OnTrial, runner: Runner) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("forkserver")  # no fork of a threaded parent (rich's refresh thread)
    ctx.set_forkserver_preload(["sensiservo.sim.campaign"])
    source = iter(trials)
    solo: deque[Trial] = deque()  # suspects of a crash: run one at a time, so a crash is attributable
    crashes: dict[int, int] = {}
    exhausted = False
    while True:
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(cfg, runner))
        inflight: dict = {}
        broken: list[Trial] = []
        unsent: list[Trial] = []  # could not be submitted: the pool broke first (not their fault)
        try:
            while True:
                while True:  # top up: 2 per worker keeps every worker busy
                    if solo:
                        if inflight:
                            break
                        t = solo.popleft()
                    elif len(inflight) < 2 * workers and not exhausted:
                        t = next(source, None)
                        if t is None:
                            exhausted = True
                            break
                    else:
                        break
                    try:
                        inflight[pool.submit(_pool_task, t)] = t
                    except BrokenProcessPool:  # a worker died since the last wait: rebuild
                        unsent.append(t)
                        break
                if unsent:
                    broken += inflight.values()
                    break
                if not inflight:
                    return
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for f in done:
                    t = inflight.pop(f)
                    try:
                        rows, pid = f.result()
                    except BrokenProcessPool:
                        broken.append(t)
                        continue
                    except Exception as e:  # e.g. a result that cannot be unpickled
                        rows, pid = failed_rows(cfg, t, _error_text(e)), -1
                    on_trial(t, rows, pid)
                if broken:
                    broken += inflight.values()
                    break
        finally:
            pool.shutdown(wait=not (broken or unsent), cancel_futures=True)
        solo.extendleft(reversed(unsent))  # re-run them first, without counting a crash against them
        alone = len(broken) == 1 and not unsent  # it was the only trial in flight: the crash is its own
        for t in sorted(broken, key=lambda t: t.index, reverse=True):
            if alone:
                crashes[t.index] = crashes.get(t.index, 0) + 1
                if crashes[t.index] >= MAX_SOLO_CRASHES:
                    on_trial(t, failed_rows(cfg, t, f"WorkerDied: the worker process died {crashes[t.index]} times running this trial alone"), -1)
                    continue
            solo.appendleft(t)


def _connect(address: str, connect_timeout: float = 10.0, workers_timeout: float = 60.0):
    """A Dask client of the scheduler at ``address`` with at least one worker, or :class:`CampaignError`."""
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


def _run_dask(cfg: CampaignConfig, trials: Iterable[Trial], address: str, on_trial: OnTrial, runner: Runner, connect_timeout: float = 10.0) -> None:
    from distributed import as_completed

    client = _connect(address, connect_timeout)
    try:
        window = max(8, 4 * sum(client.nthreads().values()))
        source, pending = iter(trials), {}
        ac = as_completed(loop=client.loop)  # (not the default client: we set none)

        def submit() -> None:
            t = next(source, None)
            if t is not None:
                f = client.submit(_dask_task, cfg, t, runner, pure=False)
                pending[f.key] = t
                ac.add(f)

        for _ in range(window):
            submit()
        for f in ac:
            t = pending.pop(f.key)
            try:
                rows, pid = f.result()
            except Exception as e:  # KilledWorker (a worker died on it too often), lost connection, ...
                rows, pid = failed_rows(cfg, t, _error_text(e)), -1
            f.release()
            on_trial(t, rows, pid)
            submit()
    finally:
        client.close()


# -- the results file --------------------------------------------------------------------------
def _parse(row: dict) -> dict:
    out = {}
    for k in CSV_FIELDS:
        v = row[k]
        if k in _STR:
            out[k] = v
        elif v == "":
            out[k] = None
        elif k in _BOOL:
            out[k] = v == "True"
        elif k in _INT:
            out[k] = int(v)
        else:
            out[k] = float(v)
    return out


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
                rows.append(_parse(r))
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


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return str(v)


def _write_rows(path: Path, rows: Iterable[dict], mode: str) -> None:
    with path.open(mode, newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        if mode == "w":
            w.writerow(CSV_FIELDS)
        w.writerows([_fmt(r[k]) for k in CSV_FIELDS] for r in rows)


def _rewrite(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    _write_rows(tmp, rows, "w")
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


ENGINES = ("trial", "batch")


def _chunks(trials: Iterable[Trial], size: int) -> Iterable[TrialBatch]:
    buf: list[Trial] = []
    for t in trials:
        buf.append(t)
        if len(buf) == size:
            yield TrialBatch(tuple(buf))
            buf = []
    if buf:
        yield TrialBatch(tuple(buf))


def execute(
    cfg: CampaignConfig,
    out: Path,
    todo: Iterable[int],
    workers: int = 1,
    scheduler: str | None = None,
    on_trial: OnTrial | None = None,
    runner: Runner | None = None,
    connect_timeout: float = 10.0,
    engine: str = "trial",
    batch_size: int = 1000,
) -> None:
    """Run the trials ``todo`` and append their rows to ``out/results.csv`` as each finishes.
    ``workers`` 1: in this process; K > 1: a local pool of K processes; ``scheduler``: a Dask
    cluster (``workers`` is then ignored). ``on_trial(trial, rows, pid)`` after each is
    recorded; ``runner(cfg, unit) -> rows``: what runs a unit of work (a module-level function,
    as it is pickled by reference; default :func:`run_unit`). ``connect_timeout`` (s): to reach
    the Dask scheduler.

    ``engine``: ``"trial"`` runs trial by trial; ``"batch"`` hands the backend units of
    ``batch_size`` trials, whose batchable methods (:func:`batchable`) run on the batched
    engine (``sim.batch``) -- same rows, many times faster; a unit is then written (and lost
    on a crash) as a whole. With local workers the units are made small enough to keep every
    worker busy."""
    if workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {workers}")
    if engine not in ENGINES:
        raise CampaignError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if batch_size < 1:
        raise CampaignError(f"--batch-size must be >= 1, got {batch_size}")
    runner = runner or run_unit
    csv_path = Path(out) / RESULTS_FILE
    todo = list(todo)
    trials: Iterable = (make_trial(cfg, i) for i in todo)
    if engine == "batch":
        n_par = 1 if (workers == 1 and not scheduler) else 2 * workers if not scheduler else 8
        trials = _chunks(trials, max(1, min(batch_size, -(-len(todo) // n_par))))
    per_trial = len(cfg.methods)
    with csv_path.open("a", newline="") as f:
        w = csv.writer(f, lineterminator="\n")

        def record(t, rows: list[dict], pid: int) -> None:
            w.writerows([_fmt(r[k]) for k in CSV_FIELDS] for r in rows)
            f.flush()  # one write per unit: a killed campaign loses at most the units in flight
            if on_trial is None:
                return
            if isinstance(t, TrialBatch):
                for i, u in enumerate(t.trials):
                    on_trial(u, rows[i * per_trial : (i + 1) * per_trial], pid)
            else:
                on_trial(t, rows, pid)

        if scheduler:
            _run_dask(cfg, trials, scheduler, record, runner, connect_timeout)
        elif workers == 1:
            _run_serial(cfg, trials, record, runner)
        else:
            _run_pool(cfg, trials, workers, record, runner)


def finalize(cfg: CampaignConfig, out: Path) -> list[dict]:
    """Rewrite ``results.csv`` sorted (trial, method) and return its rows."""
    rows = read_results(Path(out) / RESULTS_FILE, cfg.methods)
    _rewrite(Path(out) / RESULTS_FILE, rows)
    return rows


# -- robustness studies --------------------------------------------------------------------------
# name -> (parameter label, [(level label, level value, changes to the campaign config)])
STUDIES: dict[str, tuple[str, list[tuple[str, float, dict]]]] = {
    "noise": ("pixel noise sigma (px)", [(f"noise_{v:g}px", v, {"noise_px": v}) for v in (0.0, 0.25, 0.5, 1.0, 1.5, 2.0)]),
    "focal": ("focal-length error (%)", [(f"focal_{v:+g}pct", v, {"focal_pct": (v, v)}) for v in (-10.0, -5.0, -2.0, 0.0, 2.0, 5.0, 10.0)]),
    "principal-point": ("principal-point error, each axis in +/-A (px)", [(f"pp_{v:g}px", v, {"principal_point_px": v}) for v in (0.0, 5.0, 10.0, 20.0, 40.0)]),
    "hand-eye": (
        "hand-eye error, each axis in +/-A mm and +/-0.4A deg",
        [(f"handeye_{v:g}mm", v, {"hand_eye_mm": v, "hand_eye_deg": 0.4 * v}) for v in (0.0, 1.0, 2.5, 5.0)],
    ),
    # a persistent error factor on every depth the controller uses (the initial one included)
    "depth": ("depth-estimate error factor (x true)", [(f"depth_x{v:g}", v, {"depth_scale": v}) for v in (0.5, 0.7, 1.0, 1.4, 2.0)]),
}
STUDY_GROUPS = {"noise": ("noise",), "calibration": ("focal", "principal-point", "hand-eye"), "depth": ("depth",)}


def _level(cfg: CampaignConfig, chg: dict) -> CampaignConfig:
    """The campaign of one study level: config fields, or (depth_scale) the scenario's servo section."""
    chg = dict(chg)
    if "depth_scale" in chg:
        sc = cfg.scenario
        chg["scenario"] = sc.model_copy(update={"servo": sc.servo.model_copy(update={"depth_scale": chg.pop("depth_scale")})})
    return replace(cfg, **chg).validate()


def study_configs(study: str, cfg: CampaignConfig) -> list[tuple[str, str, list[tuple[str, float, CampaignConfig]]]]:
    """The sub-campaigns of a study preset: ``[(sub-study, parameter label, [(level label, value, config)])]``."""
    if study not in STUDY_GROUPS:
        raise CampaignError(f"unknown study {study!r}; choose from {', '.join(STUDY_GROUPS)}")
    out = []
    for name in STUDY_GROUPS[study]:
        label, levels = STUDIES[name]
        out.append((name, label, [(lab, v, _level(cfg, chg)) for lab, v, chg in levels]))
    return out
