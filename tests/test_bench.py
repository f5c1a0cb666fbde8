"""The ViSP reference of `sensiservo bench` (benchmarks/references.py, loaded as the command loads it): the harness
benchmarks/visp/visp_ibvs_bench.cpp builds against the installed ViSP, times a positive finite
step, and computes ViSP's own IBVS velocity, which must equal our NumPy/SVD IBVS on the same
scene (another implementation of the same law). Without ViSP the figure is None and no ratio is
printed. No test here checks a speed."""

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from sensiservo.cli import app, bench_cmd
from sensiservo.control import ClassicalIBVS, DepthEstimate
from sensiservo.eval import speed
from sensiservo.eval.visp import visp_binary, visp_installed
from sensiservo.features import FeatureSet

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
refs = bench_cmd.load_references(BENCHMARKS)


@pytest.mark.skipif(not visp_installed(), reason="ViSP not found by pkg-config (apt-get install libvisp-dev pkg-config g++)")
def test_visp_harness_builds_times_and_agrees_with_our_ibvs():
    exe, version = visp_binary(refs.HARNESS)
    assert exe is not None and exe.exists(), version
    assert version == subprocess.run(["pkg-config", "--modversion", "visp"], capture_output=True, text=True).stdout.strip()
    assert visp_binary(refs.HARNESS)[0] == exe  # cached: the same binary, not rebuilt
    r = refs.visp_reference(calls=200, repeats=3)
    us = r["visp_ibvs_step_us"]
    assert isinstance(us, float) and 0 < us < math.inf
    assert r["visp_version"] == version
    # ViSP's v = -lambda L^+ (s - s*), L at the current points and true depths: our reference
    # IBVS with both gains 0.5 and no limits is the same law (one step = one cycle's motion)
    xyz = speed.visp_scene()
    law = ClassicalIBVS(gain_rotation=0.5, gain_translation=0.5, limits=None)
    law.engine = "reference"
    ours = law.step(FeatureSet(points=xyz[:4, :2]), FeatureSet(points=xyz[4:, :2]), DepthEstimate(xyz[:4, 2]))
    assert not ours.converged
    np.testing.assert_allclose(r["visp_velocity"], ours.twist, rtol=1e-9, atol=1e-12)


@pytest.mark.skipif(not visp_installed(), reason="ViSP not found by pkg-config (apt-get install libvisp-dev pkg-config g++)")
def test_long_lived_visp_harness_serves_blocks_of_the_same_task():
    """The --serve mode (the paired rounds of `sensiservo bench`): one process, many timed blocks,
    the same task as the one-shot mode (its velocity, our NumPy/SVD IBVS's); a bad request ends it
    with an error, not a number."""
    exe, version = visp_binary(refs.HARNESS)
    xyz = speed.visp_scene()
    with refs.ViSPHarness(exe, xyz) as h:
        assert h.version == version
        times = [h.block(n) for n in (50, 50, 200)]
        assert all(isinstance(t, float) and 0 < t < math.inf for t in times)
        np.testing.assert_allclose(h.velocity, refs.visp_reference(calls=20, repeats=1)["visp_velocity"], rtol=0, atol=0)
        with pytest.raises(RuntimeError, match="CALLS >= 1"):
            h.block(0)
    law = ClassicalIBVS(gain_rotation=0.5, gain_translation=0.5, limits=None)
    law.engine = "reference"
    ours = law.step(FeatureSet(points=xyz[:4, :2]), FeatureSet(points=xyz[4:, :2]), DepthEstimate(xyz[:4, 2]))
    np.testing.assert_allclose(h.velocity, ours.twist, rtol=1e-9, atol=1e-12)
    r = refs.paired_steps(rounds=2, calls=50, n_scenes=200, warmup=1)
    assert r["visp_version"] == version and r["paired_rounds"] == 2 and r["paired_warmup_blocks"] == 1
    for name in ("proposed", "ibvs", "batched", "batched_ibvs"):
        assert 0 < r[f"visp_ratio_{name}"] < math.inf


def test_without_visp_the_figure_is_none_with_a_reason(tmp_path):
    r = refs.visp_reference(harness=tmp_path / "visp_ibvs_bench.cpp")  # no harness source
    assert r["visp_ibvs_step_us"] is None and "visp_ibvs_bench.cpp" in r["visp_note"]
    assert bench_cmd.load_references(tmp_path) is None  # an installed wheel, run away from a checkout


FAKE = {
    "proposed_step_us": 5.0, "proposed_step_us_reference": 200.0, "ibvs_step_us": 6.0, "ibvs_step_us_reference": 100.0,
    "batched_scene_step_us": 0.5, "batched_ibvs_scene_step_us": 2.0, "batched_hybrid_scene_step_us": 30.0, "batched_pbvs_scene_step_us": 40.0, "vision_frame_ms": 14.0, "vision_full_frame_ms": 40.0,
    "render_frame_ms": 45.0, "feature_sim_steps_per_s": 3000.0, "batched_world_steps_per_s": 70000.0, "campaign_trials_per_min": 40000.0, "campaign_trial_engine_trials_per_min": 4000.0, "campaign_batch_speedup": 10.0,
    "mujoco_step_ms": 160.0, "mujoco_render_ms": 150.0, "mujoco_physics_ms": 10.0,
    "campaign_batch_ideal_trials_per_min": 40000.0, "mvtb_ibvs_step_us": None, "mvtb_version": None, "machine": "test machine, 2 cores", "cli_help_s": 0.2, "cli_cold_start_s": 1.0,
}


@pytest.mark.parametrize("visp", [None, 10.0])
def test_bench_table_gives_ratios_only_to_a_measured_visp(monkeypatch, visp):
    res = {**FAKE, "visp_ibvs_step_us": visp, "visp_version": "3.5.0" if visp else None, "visp_note": "ViSP not found by pkg-config"}
    monkeypatch.setattr(speed, "measure", lambda quick=False, on_stage=None, references=None: res)
    monkeypatch.setenv("COLUMNS", "400")  # one line per row: the texts are matched whole
    out = CliRunner().invoke(app, ["bench"])
    assert out.exit_code == 0, out.output
    assert "60x the batched proposed step" in out.output and "80x the batched proposed step" in out.output  # 30 / 0.5, 40 / 0.5
    if visp is None:
        assert "its speed" not in out.output and "ViSP not measured: ViSP not found by pkg-config" in out.output
    else:
        assert "ViSP 3.5.0 IBVS 10.0 us here: 2.00x its speed" in out.output  # 10 / 5
        assert "20.00x its speed (throughput; target 10x)" in out.output  # 10 / 0.5
