"""``sensiservo bench``: the speed figures of docs/performance.md (``sensiservo.eval.speed``),
with the references (ViSP, MVTB) from the repository's ``benchmarks/references.py`` when it is
there: they are not installed with the package."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import typer
from rich.console import Console
from rich.table import Table

from . import app


def load_references(folder: Path) -> ModuleType | None:
    """``folder/references.py`` (a source checkout's ``benchmarks/``) as a module, or None if absent.

    Loaded from its path on purpose: the references build C++ and import optional toolboxes,
    so they stay in the repository instead of the installed package."""
    path = Path(folder) / "references.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("sensiservo_bench_references", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@app.command()
def bench(
    as_json: bool = typer.Option(False, "--json", help="print only the contract JSON (docs/performance.md) to stdout"),
    quick: bool = typer.Option(False, "--quick", help="fewer repetitions (a smoke run; noisier figures)"),
    benchmarks: Path = typer.Option(Path("benchmarks"), "--benchmarks", help="the repository's benchmarks/ folder, for the ViSP and MVTB references (default: ./benchmarks)"),
) -> None:
    """Speed figures: control steps, batched engine, vision, rendering, closed loops, campaigns (docs/performance.md)."""
    from ..eval import speed  # the whole simulation stack: only for this command

    console = Console(stderr=True)
    refs = load_references(benchmarks)
    with console.status("benchmarking") as status:
        res = speed.measure(quick=quick, on_stage=lambda s: status.update(f"benchmarking: {s}"), references=refs)
    if as_json:
        sys.stdout.write(json.dumps({k: res[k] for k in speed.KEYS}) + "\n")
        return
    visp, mv = res["visp_ibvs_step_us"], res["mvtb_ibvs_step_us"]

    def vs(us: float, ref: float | None, what: str, tail: str = "", ratio: float | None = None) -> str:
        # a ratio only to a reference measured in this run: ViSP's, paired round by round
        if ref is None:
            return ""
        paired = f", median of {res['paired_rounds']} paired rounds" if ratio is not None else ""
        return f"{what} {ref:.1f} us here: {ratio if ratio is not None else ref / us:.2f}x its speed{paired}{tail}"

    visp_what = f"ViSP {res['visp_version']} IBVS" if visp is not None else ""
    mv_what = f"MVTB {res['mvtb_version']} control law" if mv is not None else ""
    t = Table(title=f"sensiservo bench (medians of one run; {res['machine']})")
    for c in ("figure", "value", "compared with"):
        t.add_column(c)
    join = lambda *parts: "; ".join(p for p in parts if p)  # noqa: E731
    rows = [
        ("proposed step", f"{res['proposed_step_us']:.1f} us", join(vs(res["proposed_step_us"], visp, visp_what, ratio=res.get("visp_ratio_proposed")), vs(res["proposed_step_us"], mv, mv_what), f"NumPy reference {res['proposed_step_us_reference']:.0f} us")),
        ("IBVS step (4 points)", f"{res['ibvs_step_us']:.1f} us", join(vs(res["ibvs_step_us"], visp, visp_what, ratio=res.get("visp_ratio_ibvs")), f"NumPy/SVD reference {res['ibvs_step_us_reference']:.0f} us")),
        ("batched proposed step, N = 10,000", f"{res['batched_scene_step_us']:.2f} us / scene", vs(res["batched_scene_step_us"], visp, visp_what, " (throughput; target 10x)", res.get("visp_ratio_batched"))),
        ("batched IBVS step, N = 10,000", f"{res['batched_ibvs_scene_step_us']:.2f} us / scene", vs(res["batched_ibvs_scene_step_us"], visp, visp_what, ratio=res.get("visp_ratio_batched_ibvs"))),
        *[(f"batched {name} step, N = 1,000", f"{res[key]:.2f} us / scene", f"{res[key] / res['batched_scene_step_us']:.0f}x the batched proposed step (OpenCV one call per scene)")
          for name, key in (("2.5-D VS", "batched_hybrid_scene_step_us"), ("PBVS", "batched_pbvs_scene_step_us")) if res.get(key) is not None],
        ("vision, closed loop (track)", f"{res['vision_frame_ms']:.1f} ms / frame", f"full-frame extract {res['vision_full_frame_ms']:.1f} ms; targets 8 ms and 25 ms (issue 14)"),
        ("render 1626x1238", f"{res['render_frame_ms']:.1f} ms / frame", ""),
        ("MuJoCo world step (render + physics)", f"{res['mujoco_step_ms']:.1f} ms / step", f"render {res['mujoco_render_ms']:.1f} ms, physics {res['mujoco_physics_ms']:.1f} ms (step mode, images)"),
        ("feature-level loop, one scene", f"{res['feature_sim_steps_per_s']:,.0f} steps/s", "target 5,000 (issue 27)"),
        ("feature-level loop, batched (2,000 scenes)", f"{res['batched_world_steps_per_s']:,.0f} steps/s", ""),
        ("campaign (defaults: arm, 3 methods, all cores; batched)", f"{res['campaign_trials_per_min']:,.0f} trials/min",
         f"per-trial engine {res['campaign_trial_engine_trials_per_min']:,.0f} in the same run ({res['campaign_batch_speedup']:.1f}x); targets 20,000 and 10x (issue 27)"),
        ("campaign --mover ideal --engine batch (proposed, ibvs; 1 process)", f"{res['campaign_batch_ideal_trials_per_min']:,.0f} trials/min", ""),
        ("sensiservo --help, new process", f"{res['cli_help_s']:.2f} s", "target 0.3 s (issue 22)"),
        ("sensiservo run --features-only --method proposed --no-report, new process", f"{res['cli_cold_start_s']:.2f} s", "target 1.5 s (issue 22)"),
    ]
    for r in rows:
        t.add_row(*r)
    Console().print(t)
    if visp is None:
        console.print(f"ViSP not measured: {res.get('visp_note')}")
