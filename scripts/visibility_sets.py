"""Issue 23's held-out style sets, generated with our own seeds, and the tables of docs/control.md.

    python scripts/visibility_sets.py --set hard --seed 2301 --n 60 --mover ideal
    python scripts/visibility_sets.py --set wide --seed 2311 --n 2000 --mover ideal
    python scripts/visibility_sets.py --set normal --seed 2321 --n 200 --mover arm

Sets (feature level, 0.3 px noise, the default camera, triangulated depth, 60 steps at most):

- ``hard``: desired 480 mm (the paper's view), 30-90 deg about the optical axis (either sign),
  250-450 mm back, lateral +/-120 mm, tilt +/-20 deg (the rotation vector's x and y), the
  board >= 20 px inside the image at the start and after the paper's active step; the paper's thresholds
  (at the tight ones the 0.3 px noise floor, not the law, decides when a run ends).
- ``wide``: the campaign envelope ``--lateral-mm 250 --back-mm 0:800 --rotation-deg 40
  --margin-px 20`` (trial poses and noise seeds exactly as ``sensiservo campaign --seed S``
  draws them); the paper's thresholds (the campaign default).
- ``normal``: the campaign's default envelope (lateral 100 mm, 100-350 mm back, 15 deg, 50 px);
  tight thresholds.

Laws: ``proposed`` (default preset: directed lines, de-rotation, the field-of-view rule),
``proposed-nofov`` (the same without the field-of-view rule), ``proposed-paper`` (the paper's
preset), ``ibvs``, ``2.5d``, ``pbvs``. Each row: converged / n with the Wilson 95 % interval
(the campaign statistics' function), runs that lost a corner, ``input_error`` stops, median
steps of the converged runs (the active step not counted). Every law runs on the
batched engine with either mover (``sim.batch.run_batch``; the arm: ``sim.batch_movers.BatchArmMover``),
the same rows as ``run_loop`` (tests/test_batch.py, tests/test_batch_arm.py).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sensiservo.sim.campaign.stats import wilson_interval
from sensiservo.sim import campaign as cp
from sensiservo.sim import stops
from sensiservo.sim.batch import run_batch
from sensiservo.sim.batch_movers import BatchArmMover
from sensiservo.sim.campaign.trials import make_trial
from sensiservo.sim.envelope import Envelope
from sensiservo.sim.experiment import make_law
from sensiservo.sim.scenario import InitialCfg, Scenario
from sensiservo.sim.scene import offset_pose

VARIANTS = ("proposed", "proposed-nofov", "proposed-paper", "ibvs", "2.5d", "pbvs")
WIDE = Envelope(lateral_mm=250.0, back_mm=(0.0, 800.0), rotation_deg=40.0, margin_px=20.0)
NORMAL = Envelope()


def base_scenario(thresholds: str) -> Scenario:
    sc = Scenario()
    return sc.model_copy(update={"servo": sc.servo.model_copy(update={"thresholds": thresholds, "max_steps": 60})})


def hard_trials(seed: int, n: int) -> list[tuple[list[float], int]]:
    """``n`` (offset, noise seed) of the hard set."""
    sc = base_scenario("tight")
    rng = np.random.default_rng(seed)
    T_d, target, cam = sc.desired_pose(), sc.rectangle(), sc.true_camera()
    view = Envelope(margin_px=20.0)
    step = offset_pose(T_d, [0, 0, 0, 0, 0, 0]).inv() * offset_pose(T_d, [-20, -10, 0, 0, 0, 0])
    out = []
    while len(out) < n:
        rz = rng.choice([-1.0, 1.0]) * rng.uniform(30, 90)
        o = [*rng.uniform(-120, 120, 2), -rng.uniform(250, 450), *rng.uniform(-20, 20, 2), rz]
        T0 = offset_pose(T_d, o)
        if view.in_view(target, T0, cam) and view.in_view(target, T0 * step, cam):
            out.append(([float(v) for v in o], int(rng.integers(0, 2**62))))
    return out


def envelope_trials(env: Envelope, seed: int, n: int) -> list[tuple[list[float], int]]:
    """The campaign's trials ``0..n-1`` of ``seed`` (``sim.campaign.trials.make_trial``)."""
    cfg = cp.CampaignConfig(trials=n, seed=seed, mover="ideal", envelope=env).validate()
    return [(list(t.offset), t.seed) for t in (make_trial(cfg, i) for i in range(n))]


def variant_law(variant: str, sc: Scenario):
    if variant == "proposed-paper":
        return make_law("proposed", sc.model_copy(update={"servo": sc.servo.model_copy(update={"preset": "paper"})}))
    law = make_law("proposed" if variant.startswith("proposed") else variant, sc)
    if variant == "proposed-nofov":
        law.field_of_view = None
    return law


def run_set(trials, thresholds: str, variant: str, arm: bool):
    base = base_scenario(thresholds)
    scs = [base.model_copy(update={"initial": InitialCfg(offset_mm_deg=o), "seed": s}) for o, s in trials]
    # every law on sim.batch.run_batch: the same rows as run_loop (tests/test_batch_laws.py, tests/test_batch_arm.py)
    sc0 = scs[0]
    mover = BatchArmMover.for_scenario(sc0, len(scs), [sc.hand_eye_error() for sc in scs]) if arm else None
    b = run_batch(
        variant_law(variant, sc0), sc0.rectangle(), sc0.desired_pose(), [sc.initial_pose() for sc in scs], camera=sc0.true_camera(),
        noise_px=sc0.camera.pixel_noise_px, seeds=[s for _, s in trials], believed=[sc.believed_camera() for sc in scs], max_steps=sc0.servo.max_steps,
        hand_eye_error=[sc.hand_eye_error() for sc in scs], mover=mover,
    )  # fmt: skip
    return [(bool(b.converged[i]), int(b.steps[i]), b.reason[i]) for i in range(len(scs))]


def table_row(name: str, rows) -> str:
    n = len(rows)
    k = sum(r[0] for r in rows)
    lo, hi = wilson_interval(k, n)
    lost = sum(stops.kind_of(r[2]) == stops.FEATURES_LOST for r in rows)
    inp = sum(stops.kind_of(r[2]) == stops.INPUT_ERROR for r in rows)
    steps = [r[1] for r in rows if r[0]]
    med = f"{np.median(steps):g}" if steps else "-"
    others = sorted({r[2].split(":")[0] for r in rows if not r[0]} - {stops.FEATURES_LOST, stops.INPUT_ERROR})
    return f"| {name} | {k}/{n} ({100 * k / n:.1f} %) | {100 * lo:.1f}-{100 * hi:.1f} % | {lost} | {inp} | {med} | {', '.join(others) or '-'} |"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--set", choices=("hard", "wide", "normal"), required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--mover", choices=("ideal", "arm"), default="ideal")
    ap.add_argument("--laws", default=",".join(VARIANTS))
    a = ap.parse_args()
    if a.set == "hard":
        trials, th = hard_trials(a.seed, a.n), "paper"
    else:
        trials, th = envelope_trials(WIDE if a.set == "wide" else NORMAL, a.seed, a.n), "paper" if a.set == "wide" else "tight"
    print(f"set {a.set}, seed {a.seed}, {a.n} trials, {a.mover} mover, thresholds {th}")
    print("| law | converged | Wilson 95 % | lost a corner | input_error | median steps | other stops |")
    print("|---|---|---|---|---|---|---|")
    for v in a.laws.split(","):
        t0 = time.perf_counter()
        rows = run_set(trials, th, v, a.mover == "arm")
        print(table_row(v, rows) + f"  <!-- {time.perf_counter() - t0:.0f} s -->", flush=True)


if __name__ == "__main__":
    main()
