"""What a campaign is (not how it is executed): :class:`CampaignConfig`, its checks and its
``campaign.json`` form."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from ..envelope import Envelope
from ..experiment import PAPER_METHODS, check_methods
from ..scenario import InitialCfg, Scenario, ScenarioError
from .grid import DomainGrid

__all__ = ["CampaignError", "CampaignConfig"]


class CampaignError(ValueError):
    """A campaign that cannot run as asked (bad option, folder in use, scheduler unreachable). Exit code 2."""


@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign is (not how it is executed). Ranges are drawn uniformly per trial:
    ``focal_pct`` in ``[lo, hi]`` (%), each principal-point coordinate in ``+/-principal_point_px``,
    each hand-eye translation component in ``+/-hand_eye_mm`` and rotation-vector component in
    ``+/-hand_eye_deg``. ``noise_px`` None: the scenario's ``camera.pixel_noise_px`` (feature level
    only; rendered images get the scenario's ``[render]`` noise). ``mover``: "arm" (the UP6, as
    ``sensiservo run``) or "ideal" (exact camera steps, ~5x faster). ``grid``: initial poses from
    the cells of a convergence-domain grid (the rotation study) instead of the ``envelope``."""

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
    grid: DomainGrid | None = None

    def validate(self) -> "CampaignConfig":
        def bad(msg):
            raise CampaignError(msg)

        if not 1 <= self.trials <= 10_000_000:
            bad(f"--trials must be between 1 and 10000000, got {self.trials}")
        if not self.methods:
            bad("no methods given")
        try:
            check_methods(self.methods)
        except ValueError as e:
            bad(str(e))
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
        if self.grid is not None:
            try:
                self.grid.check(self.scenario.desired_pose())
            except ValueError as ex:
                bad(f"--grid: {ex}")
        return self

    # -- campaign.json ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("trials", "seed", "features_only", "mover", "noise_px", "principal_point_px", "hand_eye_mm", "hand_eye_deg")}
        d["methods"] = list(self.methods)
        d["focal_pct"] = list(self.focal_pct)
        d["envelope"] = {**asdict(self.envelope), "back_mm": list(self.envelope.back_mm)}
        d["scenario"] = self.scenario.model_dump(mode="json")
        if self.grid is not None:  # (absent otherwise: the files of envelope campaigns are unchanged)
            d["grid"] = self.grid.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CampaignConfig":
        env = dict(d["envelope"])
        env["back_mm"] = tuple(env["back_mm"])
        return cls(
            trials=int(d["trials"]), methods=tuple(d["methods"]), seed=int(d["seed"]), features_only=bool(d["features_only"]),
            mover=d["mover"], noise_px=d["noise_px"], focal_pct=tuple(d["focal_pct"]), principal_point_px=float(d["principal_point_px"]),
            hand_eye_mm=float(d["hand_eye_mm"]), hand_eye_deg=float(d["hand_eye_deg"]), envelope=Envelope(**env),
            scenario=Scenario.model_validate(d["scenario"]), grid=DomainGrid.from_dict(d["grid"]) if d.get("grid") else None,
        )  # fmt: skip

    def same_campaign(self, other: "CampaignConfig") -> bool:
        """Same trials (up to the count: trial i does not depend on how many there are)."""
        a, b = self.to_dict(), other.to_dict()
        a.pop("trials"), b.pop("trials")
        return a == b
