"""``report.html`` of ``sensiservo run``: the scenario, the table against the paper, and per
method its stop reason, camera images, animation and figures -- one offline page.

:func:`write_camera_outputs` writes the pictures (``desired_view.jpg``, ``<m>_camera_first.jpg``,
``<m>_camera_final.jpg``, ``<m>_camera.mp4`` and the frames in ``<m>_camera_frames/``); :func:`write_run_report` the page
that shows them with the figures ``report.figures`` wrote beside them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..sim.experiment import PAPER_RESULTS, MethodRun
from ..sim.scenario import Scenario
from ..sim.scene import PAPER_DESIRED_CORNERS, POSE_ERROR_KEYS
from . import page as pg
from .animation import write_animation
from .figures import draw_jobs, plot_comparison, run_figure_jobs
from .records import RunRecord, record_run, write_log_csv
from .run_views import annotated_frames, imwrite, write_desired_view, write_first_final

__all__ = ["stem", "write_camera_outputs", "write_run_report", "write_outputs"]


def stem(method: str) -> str:
    """The file-name stem of a method (as ``report.figures.plot_run`` names its figures)."""
    return method.replace(".", "")


def write_camera_outputs(out: Path, sc: Scenario, runs: list[MethodRun], recs: list[RunRecord], features_only: bool, seed: int, fps: float = 2.0) -> dict:
    """The camera pictures of every run in ``out``. Returns ``{"desired": path | None,
    method: {"first": path, "final": path, "animation": {kind: path}}}``."""
    out = Path(out)
    files: dict = {"desired": None}
    for run in runs:  # the desired view is the same for all: the first run that saw it
        files["desired"] = write_desired_view(run, sc, features_only, seed, out / "desired_view.jpg")
        if files["desired"] is not None:
            break
    for run, rec in zip(runs, recs):
        s = stem(run.method)
        ff = write_first_final(run, sc, features_only, out, s)
        frames = list(annotated_frames(run, sc, rec.rows, features_only))
        files[run.method] = {
            "first": ff[0] if ff else None,
            "final": ff[1] if ff else None,
            "animation": write_animation(frames, out / f"{s}_camera", fps) if frames else {},
        }
        for k, view in run.world_views.items():  # MuJoCo: the arm, camera and board, third person
            files[run.method][f"world_{k}"] = imwrite(out / f"{s}_world_{k}.jpg", view[..., ::-1])
    return files


def _scenario_section(sc: Scenario, summary: dict, features_only: bool, mover: str) -> str:
    mode = "feature level (exact projection + noise; the pictures are the projected target on a plain canvas)" if features_only else "rendered images through the vision pipeline"
    meta = [
        ["scenario", f"{sc.name}: {sc.description}"],
        ["seed", summary["seed"]],
        ["world", "the project's kinematic world" if sc.world.kind == "kinematic" else f"MuJoCo: {sc.world.model}, camera on {sc.world.camera_body_name()}, {sc.world.mode} mode"],
        ["sensing", mode],
        ["mover", {"arm": "the UP6 model (pose commands, eq. 36, IK)", "ideal": "ideal (the camera moves by exactly the command)"}.get(mover, mover)],
        ["desired", f"{sc.desired.distance_mm:g} mm from the target" + (f", pose {sc.desired.pose_mm_deg} (mm, deg)" if sc.desired.pose_mm_deg else " (fitted to the paper's Table II)")],
        ["initial offset", f"{list(sc.initial.offset_mm_deg)} (mm, deg; in the desired camera frame)"],
        ["target", f"{sc.target.width_mm:g} x {sc.target.height_mm:g} mm"],
        ["servo", f"lambda_w {sc.servo.lambda_w_tc}, lambda_v {sc.servo.lambda_v_tc}, thresholds {sc.servo.thresholds}, depth {sc.servo.depth}, preset {sc.servo.preset}, max {sc.servo.max_steps} steps"],
    ]
    f = sc.rectangle().features(sc.desired_pose())
    feats = [[f"point {n} (x, y)", f"{f.points[i, 0]:.4f}, {f.points[i, 1]:.4f}", f"{PAPER_DESIRED_CORNERS[i, 0]:.4f}, {PAPER_DESIRED_CORNERS[i, 1]:.4f}"] for i, n in enumerate("ABCD")]
    feats += [[f"line {j + 1} (rho, theta deg)", f"{f.lines[j, 0]:.4f}, {np.degrees(f.lines[j, 1]):.3f}", ""] for j in range(4)]
    feats.append(["area (corner A)", f"{f.area_values()[0]:.4f}", ""])
    return pg.section(
        "Scenario",
        '<table class="meta">' + "".join(f"<tr><th class='l'>{pg.esc(k)}</th><td class='l'>{pg.esc(v)}</td></tr>" for k, v in meta) + "</table>",
        pg.section("Desired features (normalized plane)", pg.table(["feature", "simulated (exact)", "paper, Table II"], feats), level=3),
    )


def _results_table(summary: dict) -> str:
    head = ["method", "source", "steps", "converged", *POSE_ERROR_KEYS, "min border px", "features lost", "stop reason"]
    rows, paper = [], set()
    for r in summary["results"]:
        e = r["final_error"]
        rows.append([r["method"], "sensiservo", r["steps"], "yes" if r["converged"] else "no", *(f"{e[k]:.2f}" for k in POSE_ERROR_KEYS),
                     f"{r['min_border_margin_px']:.0f}", "yes" if r["features_lost"] else "no", r["stop_reason"]])  # fmt: skip
        p = PAPER_RESULTS.get(r["method"])
        if p:
            paper.add(len(rows))
            rows.append(["", "paper", p["steps"], "yes", *(f"{v:.2f}" for v in p["final_error"]), "-", "no", "(the real experiment, §IV)"])
    return pg.table(
        head, rows, row_class=lambda i, r: "paper" if i in paper else None,
        cell_class=lambda i, j, v: ("ok" if v == "yes" else "bad") if j == 3 and i not in paper else None,
    )  # fmt: skip


def write_run_report(out: Path, sc: Scenario, summary: dict, files: dict, features_only: bool, mover: str) -> Path:
    """``out/report.html``; ``files``: what :func:`write_camera_outputs` returned (may be
    ``{}``: no pictures), the figures are expected beside it under ``report.figures``' names."""
    out = Path(out)
    r = lambda p: pg.rel(p, out)  # noqa: E731
    parts = [_scenario_section(sc, summary, features_only, mover)]
    if files.get("desired"):
        parts.append(pg.section("Desired view (Fig. 4)", pg.image(r(files["desired"]), "the desired image: points A-D, lines 1-4 (line j from corner j to j+1), the area feature's corner and its two distances", width=900)))
    mode = "feature level" if features_only else "rendered images"
    parts.append(pg.section(f"Results against the paper ({mode}, seed {summary['seed']})", _results_table(summary),
                            "<p>Errors: the end-effector's final pose w.r.t. its desired pose (mm, deg); steps count the active step, as the paper does.</p>"))  # fmt: skip
    for row in summary["results"]:
        m, s = row["method"], stem(row["method"])
        f = files.get(m, {})
        body = [f"<p>Stop reason: <code>{pg.esc(row['stop_reason'])}</code> after {row['steps']} steps.</p>"]
        pics = [pg.image(r(f[k]), cap) for k, cap in (("first", "first camera image: measured corners (disks), desired corners (squares)"),
                                                        ("final", "final camera image, with the corners' trails"),
                                                        ("world_first", "the world at the first pose (MuJoCo, third person)"),
                                                        ("world_final", "the world at the final pose (MuJoCo, third person)")) if f.get(k)]  # fmt: skip
        anim = f.get("animation") or {}
        if anim:
            links = {k.upper(): r(p) for k, p in anim.items() if k in ("mp4", "gif")}
            cap = "the camera view, one frame per pose (its twist and errors below it):"
            pics.append(pg.flipbook([r(p) for p in anim.get("frames", [])], cap, links, gif=r(anim["gif"]) if "gif" in anim else None))
        if pics:
            body.append(f'<div class="grid2">{"".join(pics)}</div>')
        figs = [(f"{s}_features.png", "image trajectories (Figs. 5a, 8, 11)"), (f"{s}_depths.png", "depths (Fig. 5b)"),
                (f"{s}_errors.png", "end-effector errors (Figs. 6, 9, 12)"), (f"{s}_trajectory.png", "trajectory (Figs. 7, 10, 13)")]  # fmt: skip
        body.append('<div class="grid4">' + "".join(pg.image(n, c) for n, c in figs if (out / n).exists()) + "</div>")
        parts.append(pg.section(m, *body, ident=f"method-{s}"))
    if (out / "comparison.png").exists():
        parts.append(pg.section("Comparison", pg.image("comparison.png", "all methods from the same initial pose")))
    parts.append(pg.section("Files", "<p>" + " ".join(f'<a href="{n}">{n}</a>' for n in ("log.csv", "summary.json") if (out / n).exists()) + "</p>"))
    return pg.write_page(out / "report.html", f"sensiservo run: {sc.name}", parts)


def write_outputs(out: Path, sc, runs, summary, features_only: bool = True, mover: str = "arm", report: bool = True) -> None:
    """What ``sensiservo run`` writes to ``out``: each method's figures, ``comparison.png``,
    ``log.csv``, ``summary.json`` and, with ``report``, the camera images, animations and ``report.html``."""
    out.mkdir(parents=True, exist_ok=True)
    recs = [record_run(r.method, r.result, sc.rectangle(), sc.true_camera(), r.T_desired, r.T_ec, r.T_bt) for r in runs]
    # the comparison first: the largest figure goes to the drawing child (draw_jobs)
    draw_jobs([lambda: plot_comparison(recs, out / "comparison.png"), *[job for rec in recs for job in run_figure_jobs(rec, out)]])
    write_log_csv(recs, out / "log.csv")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if report:
        files = write_camera_outputs(out, sc, runs, recs, features_only, summary["seed"])
        write_run_report(out, sc, summary, files, features_only, mover)
