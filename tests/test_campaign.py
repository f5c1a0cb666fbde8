"""Monte Carlo campaigns (issue 6): reproducible trials, equal results on every backend (serial,
local pool, a real Dask cluster), nothing lost (failing methods, killed workers, Ctrl-C and a
killed campaign resumed), the summary contract and its Wilson intervals."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest
from spatialmath import SE3

from sensiservo.cli.testing import invoke
from sensiservo.sim import campaign as cp
from sensiservo.sim.campaign import engines
from sensiservo.sim.campaign.stats import summarize, wilson_interval
from sensiservo.sim.scenario import Scenario
from sensiservo.sim.scene import POSE_ERROR_KEYS

CONTRACT = {"success_rate", "success_ci95", "steps_median", "steps_p90", "final_pos_err_mm_median", "final_rot_err_deg_median", "fov_loss_rate"}


def cli(*args, timeout=120):
    return invoke(*args)  # in process (timeout: for the signature of the console-script form)


def run_api(cfg, out, **kw):
    """Run a campaign, finalize it; its rows as typed dicts."""
    cp.execute(cfg, out, cp.open_campaign(cfg, out), **kw)
    cp.finalize(cfg, out)
    return cp.read_results(Path(out) / "results.csv", cfg.methods)


def det(rows):
    """The rows without the wall-time column (the only one that may differ between runs)."""
    return [{k: v for k, v in r.items() if k != "elapsed_s"} for r in rows]


def csv_rows(out, methods=("proposed", "2.5d", "ibvs")):
    return det(cp.read_results(Path(out) / "results.csv", methods))


def recorded_trials(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1) // 3
    except FileNotFoundError:
        return 0


# -- statistics ------------------------------------------------------------------------------------
def test_wilson_interval_published_values_and_scipy():
    # Newcombe (1998), Statistics in Medicine 17:857, Table I, method 3 (score, no continuity correction)
    for (k, n), (lo, hi) in {(81, 263): (0.2553, 0.3662), (15, 148): (0.0624, 0.1605), (0, 20): (0.0, 0.1611), (1, 29): (0.0061, 0.1718)}.items():
        got = wilson_interval(k, n)
        assert abs(got[0] - lo) < 5e-5 and abs(got[1] - hi) < 5e-5, (k, n, got)
    for n in (1, 2, 7, 30, 100, 1000):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
            assert np.allclose(wilson_interval(k, n), (ref.low, ref.high), atol=1e-12), (k, n)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


# -- trials ----------------------------------------------------------------------------------------
def test_trial_depends_only_on_seed_and_index():
    cfg = cp.CampaignConfig(trials=50, seed=11, focal_pct=(-5.0, 5.0), principal_point_px=8.0, hand_eye_mm=3.0, hand_eye_deg=1.0)
    t = cp.make_trial(cfg, 7)
    assert t == cp.make_trial(replace(cfg, trials=8), 7)  # not the count, not the order
    assert t.seed != cp.make_trial(cfg, 8).seed and t.offset != cp.make_trial(cfg, 8).offset
    assert t.seed != cp.make_trial(replace(cfg, seed=12), 7).seed
    # common random numbers: other error ranges, same pose and noise seed
    u = cp.make_trial(replace(cfg, focal_pct=(0.0, 0.0), hand_eye_mm=0.0), 7)
    assert (u.offset, u.seed, u.principal_point_px) == (t.offset, t.seed, t.principal_point_px)
    assert u.focal_pct == 0.0 and u.hand_eye_mm == (0.0, 0.0, 0.0)

    sc, env = cfg.scenario, cfg.envelope
    cam, tgt = sc.true_camera(), sc.rectangle()
    for i in range(30):
        t = cp.make_trial(cfg, i)
        o = np.asarray(t.offset)
        assert np.all(np.abs(o[:2]) <= 100) and -350 <= o[2] <= -100 and np.all(np.abs(o[3:]) <= 15)
        assert -5 <= t.focal_pct <= 5 and max(map(abs, t.principal_point_px)) <= 8 and max(map(abs, t.hand_eye_mm)) <= 3
        # the whole target in view with the margin, computed here from the pose
        sc_i = cp.trial_scenario(cfg, t)
        P = tgt.corners_camera(sc_i.initial_pose())
        uv = cam.project(P[:, :2] / P[:, 2:3])
        assert np.all(P[:, 2] > 0) and uv.min() >= env.margin_px and np.all(uv.max(axis=0) <= np.array([cam.width, cam.height]) - env.margin_px)


def test_a_recorded_row_reproduces_its_run(tmp_path):
    """The seed and the initial pose in the CSV are enough to rerun a trial with run_method
    (exactly for the trial engine's row, to the engines' rounding for the default batch engine's)."""
    from sensiservo.sim.experiment import run_method, summary_row

    cfg = cp.CampaignConfig(trials=2, seed=5, methods=("proposed", "ibvs"), focal_pct=(-3.0, 3.0), hand_eye_mm=2.0)
    for engine in ("trial", "batch"):
        rows = run_api(cfg, tmp_path / engine, engine=engine)
        r = next(r for r in rows if r["trial"] == 1 and r["method"] == "ibvs")
        sc = Scenario.model_validate(
            {
                "initial": {"offset_mm_deg": [r[k] for k in ("dx_mm", "dy_mm", "dz_mm", "drx_deg", "dry_deg", "drz_deg")]},
                "errors": {"focal_pct": r["focal_pct"], "principal_point_px": [r["pp_u_px"], r["pp_v_px"]], "hand_eye_mm": [r["he_x_mm"], r["he_y_mm"], r["he_z_mm"]], "hand_eye_deg": [r["he_rx_deg"], r["he_ry_deg"], r["he_rz_deg"]]},
            }
        )
        s = summary_row(run_method("ibvs", sc, seed=r["seed"]))
        assert (s["converged"], s["steps"], s["stop_reason"]) == (r["converged"], r["steps"], r["stop_reason"]), engine
        ours = [s["final_error"][k] for k in POSE_ERROR_KEYS]
        recorded = [r[f"err_{k}"] for k in POSE_ERROR_KEYS]
        assert ours == recorded if engine == "trial" else ours == pytest.approx(recorded, rel=1e-9, abs=1e-9), engine


# -- backends --------------------------------------------------------------------------------------
def test_local_pool_equals_serial(tmp_path):
    cfg = cp.CampaignConfig(trials=8, seed=3, noise_px=0.5, focal_pct=(-4.0, 4.0), principal_point_px=5.0, hand_eye_mm=2.0, hand_eye_deg=0.5)
    serial = run_api(cfg, tmp_path / "serial", workers=1)
    pool = run_api(cfg, tmp_path / "pool", workers=2)
    assert len(serial) == 8 * 3 and all(r["status"] == "ok" for r in serial)
    assert det(pool) == det(serial)
    assert summarize(pool, cfg.methods) == summarize(serial, cfg.methods)


@pytest.fixture
def dask_cluster(tmp_path):
    """A real cluster: ``dask scheduler`` and ``dask worker`` subprocesses on 127.0.0.1, always terminated."""
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        deadline = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", "--scheduler-file", str(sched_file), "--nworkers", "2", "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1", "--local-directory", str(tmp_path / "dask-worker")],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
            )
        )  # fmt: skip
        yield address
    finally:
        for p in reversed(procs):
            try:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
            except ProcessLookupError:
                pass


@pytest.mark.slow
def test_dask_cluster_equals_local_pool(tmp_path, dask_cluster):
    opts = ["--trials", "24", "--seed", "9", "--mover", "ideal", "--noise-px", "0.5", "--focal-pct", "3", "--json"]
    local = cli("campaign", *opts, "--workers", "2", "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    dask = cli("campaign", *opts, "--scheduler", dask_cluster, "--out", str(tmp_path / "dask"))
    assert dask.returncode == 0, dask.stderr
    s = json.loads(dask.stdout)  # stdout is exactly the JSON
    assert s == json.loads(local.stdout) == json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert set(s) == {"trials", "methods"} and s["trials"] == 24 and list(s["methods"]) == ["proposed", "2.5d", "ibvs"]
    for m in s["methods"].values():
        assert CONTRACT <= set(m) and len(m["success_ci95"]) == 2
    assert csv_rows(tmp_path / "dask") == csv_rows(tmp_path / "local")
    assert len(csv_rows(tmp_path / "dask")) == 24 * 3
    for png in ("campaign_steps_cdf.png", "campaign_errors.png", "campaign_success_vs_offset.png"):
        assert (tmp_path / "dask" / png).stat().st_size > 1000


# -- nothing lost ----------------------------------------------------------------------------------
def test_a_method_that_raises_is_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    cfg = cp.CampaignConfig(trials=6, seed=1, mover="ideal")
    bad_seed = cp.make_trial(cfg, 2).seed
    real = engines.run_method

    def flaky(method, sc, **kw):
        if method == "ibvs" and sc.seed == bad_seed:
            raise RuntimeError("injected failure\nsecond line")
        return real(method, sc, **kw)

    monkeypatch.setattr(engines, "run_method", flaky)
    rows = run_api(cfg, tmp_path / "c", engine="trial")  # the per-trial engine's recording (run_method)
    assert len(rows) == 6 * 3
    bad = [r for r in rows if r["status"] != "ok"]
    assert [(r["trial"], r["method"]) for r in bad] == [(2, "ibvs")]
    assert bad[0]["error"] == "RuntimeError: injected failure | second line" and bad[0]["converged"] is None
    s = summarize(rows, cfg.methods)["methods"]["ibvs"]
    k = sum(1 for r in rows if r["method"] == "ibvs" and r["converged"])
    assert s["failed"] == 1 and s["n"] == 6 and k <= 5 and s["success_rate"] == k / 6
    assert s["success_ci95"] == list(wilson_interval(k, 6))


def die_on_trial_3(cfg, t):
    """A trial that kills the process running it (a segfault, the OOM killer)."""
    if t.index == 3:
        os._exit(17)
    return cp.run_trial(cfg, t)


@pytest.mark.slow
def test_killed_workers_lose_nothing(tmp_path):
    cfg = cp.CampaignConfig(trials=20, seed=4, mover="ideal")
    ref = det(run_api(cfg, tmp_path / "ref", workers=1, engine="trial"))  # the engine of the runs below

    # a worker killed from outside (os.kill) mid-campaign: the pool is rebuilt, the trials in flight re-run
    killed, pids_after = [], set()

    def kill_once(t, rows, pid):
        if killed:
            pids_after.add(pid)
        elif pid > 0:
            killed.append(pid)
            os.kill(pid, signal.SIGKILL)

    # (the per-trial engine: one trial per unit, so a crash is a trial's)
    assert det(run_api(cfg, tmp_path / "kill", workers=2, on_trial=kill_once, engine="trial")) == ref
    assert killed and pids_after and killed[0] not in pids_after  # the other trials ran on new workers

    # a trial that kills its worker every time: recorded as failed, the rest complete
    rows = det(run_api(cfg, tmp_path / "poison", workers=2, runner=die_on_trial_3, engine="trial"))
    assert [r for r in rows if r["trial"] != 3] == [r for r in ref if r["trial"] != 3]
    dead = [r for r in rows if r["trial"] == 3]
    assert len(dead) == 3 and all(r["status"] == "failed" and r["error"].startswith("WorkerDied") for r in dead)
    assert dead[0]["seed"] == ref[9]["seed"] and dead[0]["dx_mm"] == ref[9]["dx_mm"]  # the pose is still recorded


INTERRUPTED = ["--trials", "30", "--seed", "21", "--workers", "2"]


@pytest.fixture(scope="module")
def interrupted_reference(tmp_path_factory):
    cfg = cp.CampaignConfig(trials=30, seed=21)
    return det(run_api(cfg, tmp_path_factory.mktemp("ref") / "c"))


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "kill-9"])
def test_interrupted_campaign_resumes(tmp_path, interrupted_reference, sig):
    out = tmp_path / "c"
    p = subprocess.Popen([sys.executable, "-m", "sensiservo.cli", "campaign", *INTERRUPTED, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while recorded_trials(out / "results.csv") < 4 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        os.killpg(p.pid, sig)  # Ctrl-C goes to the whole foreground group, as here
        _, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    if sig == signal.SIGINT:
        assert p.returncode == 130, stderr
        assert "--resume --out" in stderr
    else:
        assert p.returncode == -signal.SIGKILL
    done = len({r["trial"] for r in cp.read_results(out / "results.csv", ("proposed", "2.5d", "ibvs"))})
    assert 4 <= done < 30
    r = cli("campaign", "--resume", "--out", str(out), "--workers", "2", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["trials"] == 30
    assert csv_rows(out) == interrupted_reference


# -- options ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, needle",
    [
        (["--trials", "0"], "--trials must be between 1"),
        (["--methods", "proposed,foo"], "unknown method foo"),
        (["--focal-pct", "3:1"], "LO must be <= HI"),
        (["--noise-px", "-1"], "--noise-px must be in"),
        (["--workers", "0"], "--workers must be >= 1"),
        (["--study", "colour"], "unknown study"),
        (["--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "0.5"], "cannot connect to the Dask scheduler"),
        (["--scheduler", "nowhere"], "not a scheduler address"),
        (["--resume"], "holds no campaign"),
    ],
)
def test_bad_options_exit_2_and_write_nothing(tmp_path, args, needle):
    from typer.testing import CliRunner

    from sensiservo.cli import app

    r = CliRunner().invoke(app, ["campaign", "--trials", "2", *args, "--out", str(tmp_path / "o")] if "--trials" not in args else ["campaign", *args, "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert needle in r.output
    assert not (tmp_path / "o").exists()


def test_resume_checks_the_options_and_extends(tmp_path):
    from typer.testing import CliRunner

    from sensiservo.cli import app

    out = str(tmp_path / "c")
    base = ["campaign", "--mover", "ideal", "--workers", "1", "--quiet", "--out", out]
    assert CliRunner().invoke(app, [*base, "--trials", "3"]).exit_code == 0
    again = CliRunner().invoke(app, [*base, "--trials", "3"])
    assert again.exit_code == 2 and "already holds a campaign" in again.output
    other = CliRunner().invoke(app, [*base, "--resume", "--seed", "5"])
    assert other.exit_code == 2 and "seed" in other.output
    assert CliRunner().invoke(app, [*base, "--resume", "--trials", "5"]).exit_code == 0
    cfg = cp.load_config(Path(out))
    assert cfg.trials == 5 and cfg.mover == "ideal"
    assert csv_rows(out) == det(run_api(cfg, tmp_path / "ref"))


def test_study_levels_share_poses_and_noise(tmp_path):
    cfg = cp.CampaignConfig(trials=3, mover="ideal")
    (name, label, levels), = cp.study_configs("noise", cfg)
    assert name == "noise" and [v for _, v, _ in levels] == [0.0, 0.25, 0.5, 1.0, 1.5, 2.0]
    trials = [[cp.make_trial(c, i) for i in range(3)] for _, _, c in levels]
    assert all([(t.offset, t.seed) for t in ts] == [(t.offset, t.seed) for t in trials[0]] for ts in trials)
    assert [ts[0].noise_px for ts in trials] == [0.0, 0.25, 0.5, 1.0, 1.5, 2.0]
    subs = cp.study_configs("calibration", cfg)
    assert [s[0] for s in subs] == ["focal", "principal-point", "hand-eye"]
    assert all(math.isfinite(v) for _, _, lv in subs for _, v, _ in lv)


def test_study_command_writes_levels_and_plot(tmp_path):
    from typer.testing import CliRunner

    from sensiservo.cli import app

    out = tmp_path / "s"
    r = CliRunner().invoke(app, ["campaign", "--study", "noise", "--trials", "2", "--mover", "ideal", "--workers", "1", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "study.json").read_text())
    levels = doc["studies"]["noise"]["levels"]
    assert [lv["value"] for lv in levels] == [0.0, 0.25, 0.5, 1.0, 1.5, 2.0]
    assert all(lv["summary"]["trials"] == 2 and CONTRACT <= set(lv["summary"]["methods"]["proposed"]) for lv in levels)
    assert (out / "campaign_study_noise.png").stat().st_size > 1000
    assert cp.load_config(out / "noise" / "noise_1px").noise_px == 1.0


def test_image_mode_trial(tmp_path):
    cfg = cp.CampaignConfig(trials=1, seed=2, methods=("proposed",), features_only=False)
    (row,) = run_api(cfg, tmp_path / "c")
    assert row["status"] == "ok" and row["converged"], row


def test_a_trial_that_cannot_be_drawn_is_recorded_failed(tmp_path):
    from sensiservo.sim.envelope import Envelope

    cfg = cp.CampaignConfig(trials=1, mover="ideal", envelope=Envelope(margin_px=2000))  # no pose has such a margin
    rows = run_api(cfg, tmp_path / "c")
    assert len(rows) == 3 and all(r["status"] == "failed" and r["error"].startswith("envelope: no initial pose") for r in rows)
    assert summarize(rows, cfg.methods)["methods"]["ibvs"]["success_rate"] == 0.0


def test_depth_study_levels_share_trials_and_bias_only_depth_users():
    """The depth study changes only the depth factor: same trials; PBVS (which uses no depth)
    gives the same run at every level, IBVS does not."""
    from sensiservo.sim.experiment import run_method, summary_row

    base = cp.CampaignConfig(trials=3, seed=5, mover="ideal")
    (name, _label, levels), = cp.study_configs("depth", base)
    assert name == "depth" and [v for _, v, _ in levels] == [0.5, 0.7, 1.0, 1.4, 2.0]
    trials = [[cp.make_trial(c, i) for i in range(3)] for _, _, c in levels]
    assert all(t == trials[0] for t in trials)
    t = trials[0][0]
    lo, hi = (cp.trial_scenario(levels[k][2], t) for k in (0, 4))
    assert (lo.servo.depth_scale, hi.servo.depth_scale) == (0.5, 2.0)
    p = [summary_row(run_method("pbvs", s, seed=t.seed, arm=False)) for s in (lo, hi)]
    i = [summary_row(run_method("ibvs", s, seed=t.seed, arm=False)) for s in (lo, hi)]
    assert p[0] == p[1]
    assert i[0] != i[1]


# -- the batched engine ------------------------------------------------------------------------------
def _same_rows(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert set(x) == set(y)
        for k in x:
            if isinstance(x[k], float) and isinstance(y[k], float) and k != "elapsed_s":
                assert x[k] == pytest.approx(y[k], abs=1e-9, nan_ok=True), (x["trial"], x["method"], k)
            elif k != "elapsed_s":
                assert x[k] == y[k], (x["trial"], x["method"], k, x[k], y[k])


@pytest.mark.parametrize("workers", [1, 2])
def test_batch_engine_gives_the_trial_engines_rows(tmp_path, workers):
    """Noise, calibration and hand-eye errors, a depth error factor, every method batched
    (2.5d too: tests/test_batch_laws.py has the four laws on three envelopes) and units of 7
    trials: the same rows."""
    sc = Scenario().model_copy(update={"servo": Scenario().servo.model_copy(update={"depth_scale": 1.1})})
    cfg = cp.CampaignConfig(
        trials=20, seed=5, mover="ideal", noise_px=0.4, focal_pct=(-3.0, 3.0), principal_point_px=5.0,
        hand_eye_mm=2.0, hand_eye_deg=0.5, scenario=sc,
    ).validate()  # fmt: skip
    assert all(cp.batchable(cfg, m) for m in ("proposed", "ibvs", "2.5d", "pbvs"))
    assert cp.batchable(replace(cfg, mover="arm"), "2.5d")  # the compiled arm (tests/test_batch_arm.py)
    mj = sc.model_copy(update={"world": sc.world.model_copy(update={"kind": "mujoco"})})
    assert not cp.batchable(replace(cfg, scenario=mj), "proposed") and not cp.batchable(replace(cfg, features_only=False), "2.5d")
    ref = run_api(cfg, tmp_path / "trial")
    got = run_api(cfg, tmp_path / "batch", engine="batch", batch_size=7, workers=workers)
    _same_rows(ref, got)
    assert sum(r["status"] == "ok" for r in got) == len(got) and sum(r["converged"] for r in got) > 30


def test_batch_engine_options_checked(tmp_path):
    cfg = cp.CampaignConfig(trials=2, mover="ideal").validate()
    with pytest.raises(cp.CampaignError, match="--engine"):
        run_api(cfg, tmp_path / "a", engine="gpu")
    with pytest.raises(cp.CampaignError, match="--batch-size"):
        run_api(cfg, tmp_path / "b", engine="batch", batch_size=0)


# -- the rotation study ------------------------------------------------------------------------------
def decode_cell(row, pivot_mm=800.0):
    """(roll, tilt, retreat) of a row's initial offset, from geometry alone: the camera looks at the
    pivot (the board centre, on the desired optical axis); tilt is the angle between the optical
    axes, retreat the extra distance to the pivot, roll the twist about the optical axis left
    after the shortest rotation carrying the desired axis onto the initial one."""
    o = np.array([row[k] for k in ("dx_mm", "dy_mm", "dz_mm", "drx_deg", "dry_deg", "drz_deg")])
    R = SE3.EulerVec(np.radians(o[3:])).R
    c, z = o[:3], R[:, 2]
    to_pivot = np.array([0.0, 0.0, pivot_mm]) - c
    assert np.allclose(np.cross(z, to_pivot), 0, atol=1e-6) and z @ to_pivot > 0  # it looks at the pivot
    tilt = math.degrees(math.acos(np.clip(z[2], -1, 1)))
    axis = np.cross([0.0, 0.0, 1.0], z)
    swing = SE3.AngleAxis(math.radians(tilt), axis / np.linalg.norm(axis)).R if np.linalg.norm(axis) > 1e-12 else np.eye(3)
    twist = swing.T @ R
    assert abs(twist[2, 2] - 1) < 1e-9  # a rotation about z only
    roll = math.degrees(math.atan2(twist[1, 0], twist[0, 0])) % 360
    return roll, tilt, np.linalg.norm(to_pivot) - pivot_mm


def nearest_cell(decoded, grid):
    roll, tilt, retreat = decoded
    cell = tuple(min(levels, key=lambda v: abs(v - x) if name != "roll" else abs((v - x + 180) % 360 - 180)) for name, levels, x in (("roll", grid.roll_deg, roll), ("tilt", grid.tilt_deg, tilt), ("retreat", grid.retreat_mm, retreat)))
    assert abs((cell[0] - roll + 180) % 360 - 180) < 1e-6 and abs(cell[1] - tilt) < 1e-6 and abs(cell[2] - retreat) < 1e-6, (decoded, cell)
    return cell


def test_rotation_grid_poses_are_their_cells_and_see_the_whole_board():
    from sensiservo.sim.campaign import studies

    cfg = studies.rotation_config(cp.CampaignConfig(trials=2))
    grid, sc = cfg.grid, cfg.scenario
    assert cfg.trials == 2 * grid.n_cells == 2 * 7 * 4 * 3
    T_d = sc.desired_pose()
    assert np.allclose(T_d.A, SE3.Trans(0, 0, -0.8).A)  # 800 mm in front of the board's centre, fronto-parallel
    cam, tgt = sc.true_camera(), sc.rectangle()
    seen = {}
    for i in range(cfg.trials):
        t = cp.make_trial(cfg, i)
        o = dict(zip(("dx_mm", "dy_mm", "dz_mm", "drx_deg", "dry_deg", "drz_deg"), t.offset))
        seen.setdefault(nearest_cell(decode_cell(o), grid), []).append(i)
        P = tgt.corners_camera(cp.trial_scenario(cfg, t).initial_pose())
        uv = cam.project(P[:, :2] / P[:, 2:3])
        assert cam.in_image(uv, 50).all(), (i, grid.cell(i))  # the board in view, 50 px inside, in every cell
    assert set(seen) == set(grid.cells) and all(len(v) == 2 for v in seen.values())
    assert cp.make_trial(cfg, 5) == cp.make_trial(replace(cfg, trials=cfg.trials * 3), 5)  # extending keeps the trials


def test_rotation_study_map_matches_its_rows(tmp_path):
    from typer.testing import CliRunner

    from sensiservo.cli import app

    out = tmp_path / "rot"
    args = ["campaign", "--study", "rotation", "--grid", "0,90,180:0,25:0,300", "--methods", "proposed,ibvs", "--engine", "batch", "--workers", "1", "--quiet", "--out", str(out)]
    assert CliRunner().invoke(app, [*args, "--trials", "1"]).exit_code == 0
    r = CliRunner().invoke(app, [*args, "--trials", "3", "--resume"])  # extended: 3 trials per cell
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "study.json").read_text())
    cfg = cp.load_config(out / "rotation")
    assert cfg.mover == "ideal" and cfg.trials == 3 * 12 and doc["studies"]["rotation"]["trials_per_cell"] == 3
    rows = cp.read_results(out / "rotation" / "results.csv", cfg.methods)
    assert len(rows) == 36 * 2 and all(r["status"] == "ok" for r in rows)
    by_cell: dict = {}
    for row in rows:
        by_cell.setdefault((nearest_cell(decode_cell(row), cfg.grid), row["method"]), []).append(row["converged"])
    cells = doc["studies"]["rotation"]["cells"]
    assert len(cells) == 12
    for c in cells:
        key = (c["roll_deg"], c["tilt_deg"], c["retreat_mm"])
        assert c["trials"] == 3
        for m in cfg.methods:
            got = by_cell[(key, m)]
            s = c["methods"][m]
            assert (s["n"], s["converged"], s["success_rate"]) == (3, sum(got), sum(got) / 3), (key, m)
    assert json.loads((out / "rotation" / "summary.json").read_text()) == summarize(rows, cfg.methods)
    assert all((out / f"campaign_domain_{m}.png").stat().st_size > 1000 for m in cfg.methods)
    # the trivial cell (no rotation, no tilt, no retreat: the desired pose itself) converges
    assert all(by_cell[((0.0, 0.0, 0.0), m)] == [True] * 3 for m in cfg.methods)


def test_grid_needs_the_rotation_study(tmp_path):
    from typer.testing import CliRunner

    from sensiservo.cli import app

    for args, needle in ((["--grid", "0,90:0:0"], "--study rotation"), (["--study", "rotation", "--grid", "0:0:-900"], "retreat levels"), (["--study", "rotation", "--grid", "0,x:0:0"], "ROLLS:TILTS:RETREATS")):
        r = CliRunner().invoke(app, ["campaign", "--trials", "1", *args, "--out", str(tmp_path / "o")])
        assert r.exit_code == 2 and needle in r.output, r.output
        assert not (tmp_path / "o").exists()


# -- crash-safe results and a killed campaign at scale (issue 27) ------------------------------------
def test_a_torn_last_line_is_no_row_and_is_not_duplicated_on_resume(tmp_path):
    """A SIGKILL can cut the last write anywhere, even inside the last column (elapsed_s), where
    the line still has every field and parses: only lines ending in a newline are rows."""
    cfg = cp.CampaignConfig(trials=4, seed=8, methods=("proposed", "ibvs"), mover="ideal").validate()
    ref = run_api(cfg, tmp_path / "ref")
    whole = (tmp_path / "ref" / "results.csv").read_text().splitlines(keepends=True)  # header, then (trial, method) sorted
    assert len(whole) == 1 + 4 * 2 and whole[7].startswith("3,") and ",proposed," in whole[7]
    out = tmp_path / "c"
    assert cp.open_campaign(cfg, out) == [0, 1, 2, 3]
    cut = whole[7][: whole[7].rindex(",") + 4]  # trial 3's proposed row, cut 3 characters into elapsed_s
    assert cut.count(",") == len(cp.CSV_FIELDS) - 1 and float(cut.rsplit(",", 1)[1]) >= 0  # every field, and it parses
    kept = "".join(whole[:7])
    path = out / "results.csv"
    path.write_text(kept + whole[8] + cut)  # trial 3: its ibvs row whole, its proposed row torn
    assert det(cp.read_results(path, cfg.methods)) == det(ref[:6])  # trial 3 is not complete
    path.write_text(kept + whole[1][:-6])  # a torn copy of a recorded row
    assert det(cp.read_results(path, cfg.methods)) == det(ref[:6])
    path.write_text(kept + whole[8] + cut)
    todo = cp.open_campaign(cfg, out, resume=True)
    assert todo == [3] and path.read_text() == kept  # the torn tail and the incomplete trial dropped
    cp.execute(cfg, out, todo)
    cp.finalize(cfg, out)
    got = cp.read_results(path, cfg.methods)
    assert det(got) == det(ref) and [r["trial"] for r in got] == [0, 0, 1, 1, 2, 2, 3, 3]


KILL_N = 2000
KILL_ARGS = ["--trials", str(KILL_N), "--seed", "27", "--methods", "proposed", "--mover", "ideal", "--batch-size", "100"]


@pytest.fixture(scope="module")
def kill_reference(tmp_path_factory):
    """The uninterrupted campaign (serial, one unit per 1,000 trials)."""
    cfg = cp.CampaignConfig(trials=KILL_N, seed=27, methods=("proposed",), mover="ideal")
    return run_api(cfg, tmp_path_factory.mktemp("killref") / "c")


@pytest.fixture
def local_cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        yield c.scheduler_address


def whole_rows_per_trial(path: Path) -> np.ndarray:
    """How many whole lines each trial index has (the raw file, not the reader under test)."""
    counts = np.zeros(KILL_N, int)
    for line in path.read_text().splitlines(keepends=True)[1:]:
        if line.endswith("\n"):
            counts[int(line.split(",", 1)[0])] += 1
    return counts


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["pool", "dask"])
def test_a_killed_large_campaign_resumes_with_nothing_lost_or_duplicated(tmp_path, kill_reference, backend, request):
    """2,000 trials on the default (batch) engine in units of 100, the client SIGKILLed mid-run
    (its whole process group: no clean-up), resumed with --resume: every trial exactly once, the
    rows of the uninterrupted campaign."""
    where = ["--workers", "2"] if backend == "pool" else ["--scheduler", request.getfixturevalue("local_cluster")]
    out = tmp_path / "c"
    p = subprocess.Popen([sys.executable, "-m", "sensiservo.cli", "campaign", *KILL_ARGS, *where, "--quiet", "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while (not (out / "results.csv").exists() or len((out / "results.csv").read_bytes().splitlines()) < 301) and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        os.killpg(p.pid, signal.SIGKILL)
        _, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == -signal.SIGKILL, stderr
    left = whole_rows_per_trial(out / "results.csv")
    assert left.max() == 1 and 300 <= left.sum() < KILL_N  # killed mid-run
    r = cli("campaign", "--resume", "--out", str(out), *where, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["trials"] == KILL_N
    assert (whole_rows_per_trial(out / "results.csv") == 1).all()
    _same_rows(cp.read_results(out / "results.csv", ("proposed",)), kill_reference)
