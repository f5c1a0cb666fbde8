"""One servo run as plain arrays: what the figures and the CSV log read."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from spatialmath import SE3

from ..sim.loop import LoopResult
from ..sim.scene import POSE_ERROR_KEYS, RectangleTarget, pose_error_mm_deg
from ..vision import Camera

__all__ = ["RunRecord", "record_run", "write_log_csv", "pose_error_mm_deg"]


@dataclass
class RunRecord:
    method: str
    frame: str  # frame of ee_positions: "robot base" or "target"
    image_size: tuple[int, int]
    corners_px: np.ndarray  # (K, 4, 2) per observation
    desired_corners_px: np.ndarray  # (4, 2)
    servo_steps: np.ndarray  # indices of servo steps that had a depth estimate
    est_depths: np.ndarray  # (S, 4) estimated point depths used by each servo step
    true_depths: np.ndarray  # (S, 4)
    ee_error: np.ndarray  # (K, 6) mm / deg per pose
    ee_positions: np.ndarray  # (K, 3) m
    ee_desired: np.ndarray  # (3,)
    rows: list[dict] = field(default_factory=list)  # the per-step log


def record_run(
    method: str,
    res: LoopResult,
    target: RectangleTarget,
    camera: Camera,
    T_desired: SE3,
    T_ec: SE3 | None = None,
    T_bt: SE3 | None = None,
) -> RunRecord:
    """Turn a :class:`LoopResult` into arrays. ``T_ec``: camera in the end-effector frame (for
    end-effector errors; identity = the camera itself); ``T_bt``: target in the robot base
    (positions in the base frame; None = the target frame)."""
    T_ec = T_ec if T_ec is not None else SE3()
    to_frame = T_bt if T_bt is not None else SE3()
    ee = [to_frame * T * T_ec.inv() for T in res.poses]
    ee_des = to_frame * T_desired * T_ec.inv()
    obs = [o for o in res.observations if o.features is not None]

    def px(T):
        P = target.corners_camera(T)
        return camera.project(P[:, :2] / np.maximum(P[:, 2:3], 1e-9))

    corners = np.array([o.corners_px if o.corners_px is not None else camera.project(o.features.points) for o in obs]) if obs else np.zeros((0, 4, 2))
    n_servo = len(res.results)
    est = np.array([d.points for d in res.depths]) if res.depths and res.depths[0] is not None else np.zeros((0, 4))
    # the servo step k runs at pose index k + 1 (pose 0 = initial, pose 1 = after the active step)
    true = np.array([target.corners_camera(res.poses[min(k + 1, len(res.poses) - 1)])[:, 2] for k in range(len(est))]) if len(est) else np.zeros((0, 4))
    errs = np.array([pose_error_mm_deg(ee_des, T) for T in ee])

    rows = []
    for k, T in enumerate(res.poses):
        row = {"method": method, "pose_index": k, "phase": "initial" if k == 0 else ("active" if k == 1 else "servo")}
        row.update({f"cam_{n}": v for n, v in zip(POSE_ERROR_KEYS, pose_error_mm_deg(SE3(), T))})
        row.update({f"ee_err_{n}": v for n, v in zip(POSE_ERROR_KEYS, errs[k])})
        if k < len(res.mover_states):
            for key, val in res.mover_states[k].items():
                if key == "q":
                    row.update({f"q{j + 1}_deg": np.degrees(v) for j, v in enumerate(val)})
        if k < len(res.observations):
            o = res.observations[k]
            row["min_border_px"] = o.min_border_px
            row["features_lost"] = o.features is None
            if o.features is not None:
                if o.corners_px is not None:  # the measured corners, where the camera images draw them
                    row.update({f"{POINT}_{c}_px": o.corners_px[i, j] for i, POINT in enumerate("ABCD") for j, c in enumerate("uv")})
                f = o.features
                row.update({f"{POINT}_{c}": f.points[i, j] for i, POINT in enumerate("ABCD") for j, c in enumerate("xy")})
                row.update({f"line{j + 1}_rho": f.lines[j, 0] for j in range(f.n_lines)})
                row.update({f"line{j + 1}_theta_deg": np.degrees(f.lines[j, 1]) for j in range(f.n_lines)})
                row["area"] = float(f.area_values()[0]) if f.areas else np.nan
        s = k - 1  # servo step taken from this pose
        if 0 <= s < n_servo:
            r = res.results[s]
            d = res.depths[s]
            row.update({f"z_{P}_mm": 1e3 * d.points[i] for i, P in enumerate("ABCD")} if d is not None else {})
            if d is not None and len(d.lines_z0):
                row.update({f"z0_line{j + 1}_mm": 1e3 * d.lines_z0[j] for j in range(len(d.lines_z0))})
            row.update({f"twist_{n}": v for n, v in zip(("vx", "vy", "vz", "wx", "wy", "wz"), r.twist)})
            for part in ("v_cap", "v_caw", "w"):
                if part in r.diagnostics.parts:
                    row.update({f"{part}_{a}": v for a, v in zip("xyz", r.diagnostics.parts[part])})
            row["gain_rotation"] = r.diagnostics.gain_rotation
            row["monitor"] = " | ".join(r.diagnostics.monitor)
            row["limited"] = r.diagnostics.limited
            row["limit_scale"] = r.diagnostics.limit_scale
            row.update({f"err_{g}": v for g, v in r.diagnostics.errors.items()})
            row["converged"] = r.converged
        rows.append(row)

    return RunRecord(
        method=method,
        frame="robot base" if T_bt is not None else "target",
        image_size=(camera.width, camera.height),
        corners_px=corners,
        desired_corners_px=px(T_desired),
        servo_steps=np.arange(len(est)),
        est_depths=est,
        true_depths=true,
        ee_error=errs,
        ee_positions=np.array([T.t for T in ee]),
        ee_desired=ee_des.t,
        rows=rows,
    )


def write_log_csv(records: list[RunRecord], path: Path) -> Path:
    """One row per pose per method; columns are the union over all rows (blank where absent)."""
    rows = [r for rec in records for r in rec.rows]
    cols: list[str] = []
    for r in rows:
        cols.extend(c for c in r if c not in cols)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    return path
