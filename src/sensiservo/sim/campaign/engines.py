"""The two engines a backend runs a unit of work on: trial by trial (:func:`run_trial`, any
method, mover and sensor) or batched (:func:`run_trial_batch`: the trials of a
:class:`~.trials.TrialBatch` at once on :func:`~sensiservo.sim.batch.run_batch`). Both give
the same rows, each built from a :class:`~sensiservo.sim.summary.RunSummary`."""

from __future__ import annotations

import time

from ..batch import BATCH_METHODS, run_batch
from ..batch_movers import BatchArmMover
from ..experiment import make_law, run_method
from ..summary import RunSummary
from .config import CampaignConfig
from .rows import base_row, error_text, summary_row
from .trials import Trial, TrialBatch, trial_scenario

__all__ = ["ENGINES", "default_engine", "run_trial", "run_trial_batch", "run_unit", "batchable"]

ENGINES = ("trial", "batch")


def default_engine(cfg: CampaignConfig) -> str:
    """``"batch"`` for a feature-level campaign (either mover: what is not batchable runs trial
    by trial inside the unit, the same rows), ``"trial"`` for rendered images (a unit of many
    image-level trials would only lose more work on a crash and report progress later)."""
    return "batch" if cfg.features_only else "trial"


def _method_row(t: Trial, m: str, sc, cfg: CampaignConfig) -> dict:
    t0 = time.perf_counter()
    row = base_row(t, m)
    if sc is not None:
        try:
            run = run_method(m, sc, features_only=cfg.features_only, seed=t.seed, arm=cfg.mover == "arm")
            row = summary_row(t, m, RunSummary.from_loop(run.result, run.T_desired, run.T_ec))
        except Exception as ex:  # recorded, never dropped; KeyboardInterrupt still stops
            row.update(status="failed", error=error_text(ex))
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def run_trial(cfg: CampaignConfig, t: Trial) -> list[dict]:
    """Every method of ``cfg`` from the trial's pose with the trial's seed: one row each. A method
    that raises gives a ``failed`` row with the error; the others still run."""
    sc = trial_scenario(cfg, t) if not t.error else None
    return [_method_row(t, m, sc, cfg) for m in cfg.methods]


def batchable(cfg: CampaignConfig, method: str) -> bool:
    """Whether ``method`` of ``cfg`` runs on :func:`~sensiservo.sim.batch.run_batch`: every law
    (:data:`~sensiservo.sim.batch.BATCH_METHODS`) at feature level with either mover of the
    kinematic world and the triangulation depth; others (rendered images, the MuJoCo world, the
    paper's depth) run trial by trial."""

    sc = cfg.scenario
    return cfg.features_only and cfg.mover in ("ideal", "arm") and sc.world.kind != "mujoco" and sc.servo.depth != "paper" and method in BATCH_METHODS


def run_trial_batch(cfg: CampaignConfig, unit: TrialBatch) -> list[dict]:
    """The rows of every trial of ``unit`` (trial order, then ``cfg.methods`` order), the same
    rows :func:`run_trial` gives (to rounding; ``tests/test_campaign.py``). Batchable methods run
    all trials at once; ``elapsed_s`` is then the batch's wall time divided among its trials."""

    trials = list(unit.trials)
    scs = {t.index: trial_scenario(cfg, t) for t in trials if not t.error}
    rows: dict[tuple[int, str], dict] = {}
    live = [t for t in trials if not t.error]
    for m in cfg.methods:
        if not (batchable(cfg, m) and live):
            continue
        t0 = time.perf_counter()
        sc0 = scs[live[0].index]
        mover = None
        try:
            he = [scs[t.index].hand_eye_error() for t in live]
            mover = BatchArmMover.for_scenario(sc0, len(live), he) if cfg.mover == "arm" else None
            res = run_batch(
                make_law(m, sc0), sc0.rectangle(), sc0.desired_pose(), [scs[t.index].initial_pose() for t in live],
                camera=sc0.true_camera(), noise_px=live[0].noise_px, seeds=[t.seed for t in live],
                believed=[scs[t.index].believed_camera() for t in live], hand_eye_error=he,
                depth_scale=sc0.servo.depth_scale, max_steps=sc0.servo.max_steps, mover=mover,
            )  # fmt: skip
            error = None
        except Exception as ex:
            res, error = None, error_text(ex)
        share = (time.perf_counter() - t0) / len(live)
        T_d = sc0.desired_pose()
        T_ec = mover.setup.T_ec if mover is not None else None  # the arm's error is the end-effector's, as run_trial's
        for i, t in enumerate(live):
            if res is None:
                row = base_row(t, m)
                row.update(status="failed", error=error)
            else:
                row = summary_row(t, m, RunSummary.from_batch(res, i, T_d, T_ec))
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
