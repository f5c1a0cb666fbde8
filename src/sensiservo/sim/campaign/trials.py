"""Trials: everything about trial ``i`` comes from ``SeedSequence(campaign seed, spawn_key=(i,))``.

Three independent child streams: the pose (rejection-sampled from the
:class:`~sensiservo.sim.envelope.Envelope`, or a cell of the :class:`~.grid.DomainGrid`), the
calibration errors, and the noise seed every method of the trial runs with. So a trial is the
same whichever worker runs it, in whatever order, and changing an error range (a robustness
study) keeps the poses and noise (common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scenario import ErrorsCfg, InitialCfg, Scenario
from .config import CampaignConfig

__all__ = ["Trial", "TrialBatch", "make_trial", "trial_scenario"]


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


@dataclass(frozen=True)
class TrialBatch:
    """Trials run together by the batched engine (one unit of work for a backend)."""

    trials: tuple[Trial, ...]

    @property
    def index(self) -> int:
        return self.trials[0].index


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
    prng = np.random.default_rng(pose_ss)
    if cfg.grid is not None:
        offset = cfg.grid.offset(index, prng, sc.desired_pose())
    else:
        try:
            offset, _ = cfg.envelope.sample(prng, sc.rectangle(), sc.desired_pose(), sc.true_camera())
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
