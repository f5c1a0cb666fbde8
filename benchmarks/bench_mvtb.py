"""Reference timing: Peter Corke's Machine Vision Toolbox for Python (MVTB), classical IBVS step.

    python benchmarks/bench_mvtb.py [--json] [--repeats 7] [--calls 200]

Why: the project's issue anchors our control-step time to MVTB 2.4's IBVS, measured at
0.22-0.24 ms per step. The absolute number depends on the machine (this one is shared), so the
docs report our step time as a *ratio* to MVTB's, both measured in the same run. This file gives
the MVTB side; another benchmark can load it with ``importlib`` and call :func:`measure`.

What is measured (same camera and scene as ours: f = 8 mm, 4.4 um pixels, 1626 x 1238 px,
principal point at the image centre; the 4 corners of a 327.5 x 200 mm rectangle, desired pose
480 mm in front of it, a perturbed current pose):

* ``mvtb_ibvs_step_us`` -- one control-law evaluation with MVTB's own functions, exactly as its
  ``IBVS.step()`` does it: ``J = camera.visjac_p(uv, depth)`` for the 4 points (2N x 6),
  ``e = (uv - p*).flatten("F")``, ``v = -lambda * np.linalg.pinv(J) @ e``. Inputs (current pixel
  points and their depths) are precomputed, as a controller gets them from vision.
* ``mvtb_ibvs_sim_step_us`` -- ``IBVS.step()`` itself (``graphics=False``, exact depths): it also
  projects the world points, moves the simulated camera (``SE3.Delta``) and records history
  (including ``np.linalg.cond(J)``), so it is reported separately.

Timing: ``time.perf_counter`` around ``calls`` back-to-back calls, per-call mean; a warm-up first;
the median over ``repeats`` such blocks, in microseconds.

MVTB is *not* a dependency of the project. Install it for this benchmark only with
``pip install --no-deps machinevision-toolbox-python`` (its declared deps would pull other
OpenCV builds that conflict with opencv-python-headless; with --no-deps, the IBVS and camera code
imports with numpy, scipy, spatialmath-python, matplotlib and opencv-python-headless).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable

import numpy as np

INSTALL_HINT = "MVTB not installed: `pip install --no-deps machinevision-toolbox-python` to measure the reference IBVS step."

FOCAL_M, PIXEL_M, WIDTH_PX, HEIGHT_PX = 8e-3, 4.4e-6, 1626, 1238
TARGET_W_M, TARGET_H_M, DISTANCE_M = 0.3275, 0.200, 0.48
GAIN = 0.08  # MVTB's default IBVS lambda; the gain does not change the cost


def _per_call_us(fn: Callable[[], Any], repeats: int, calls: int, setup: Callable[[], Any] | None = None) -> float:
    """Median over ``repeats`` blocks of the mean time of ``calls`` calls to ``fn``, in us."""
    for _ in range(max(calls // 4, 20)):  # warm-up
        fn()
    blocks = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        blocks.append((time.perf_counter() - t0) / calls)
    return 1e6 * float(np.median(blocks))


def _mvtb_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("machinevision-toolbox-python")
    except Exception:
        import machinevisiontoolbox

        return getattr(machinevisiontoolbox, "__version__", None)


def measure(repeats: int = 7, calls: int = 200) -> dict | None:
    """Time MVTB's IBVS control law (and its simulated ``IBVS.step``); ``None`` if MVTB is missing."""
    try:
        from machinevisiontoolbox import IBVS, CentralCamera
        from spatialmath import SE3
    except ImportError:
        return None
    repeats, calls = max(int(repeats), 1), max(int(calls), 1)

    camera = CentralCamera(
        f=FOCAL_M, rho=PIXEL_M, imagesize=(WIDTH_PX, HEIGHT_PX),
        pp=((WIDTH_PX - 1) / 2, (HEIGHT_PX - 1) / 2), name="MER-200-14GX + 8 mm",
    )
    w, h = TARGET_W_M / 2, TARGET_H_M / 2
    P = np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]]).T  # (3, 4), target frame = world
    pose_d = SE3.Trans(0, 0, -DISTANCE_M)  # camera 480 mm in front of the target, looking along +z
    pose_0 = SE3.Trans(0.03, -0.02, -0.55) * SE3.RPY(0.05, -0.04, 0.10)  # perturbed current pose

    p_star = camera.project_point(P, pose=pose_d)  # (2, 4) desired pixels
    uv = camera.project_point(P, pose=pose_0)  # (2, 4) current pixels
    depth = (pose_0.inv() * P)[2, :]  # (4,) current depths

    def control_law() -> np.ndarray:
        J = camera.visjac_p(uv, depth)  # (8, 6)
        e = (uv - p_star).flatten(order="F")
        return -GAIN * np.linalg.pinv(J) @ e

    v = control_law()
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise RuntimeError(f"MVTB control law gave {v!r}")
    step_us = _per_call_us(control_law, repeats, calls)

    ibvs = IBVS(camera, P=P, pose_0=pose_0, pose_d=pose_d, lmbda=GAIN, graphics=False)
    t = [0]

    def sim_reset() -> None:  # back to pose_0, empty history: every block servos from the same start
        ibvs.init()
        t[0] = 0

    def sim_step() -> int:
        t[0] += 1
        return ibvs.step(t[0])

    sim_reset()
    sim_us = _per_call_us(sim_step, repeats, calls, setup=sim_reset)
    return {
        "mvtb_version": _mvtb_version(),
        "mvtb_ibvs_step_us": step_us,
        "mvtb_ibvs_sim_step_us": sim_us,
        "repeats": repeats,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print only a JSON object")
    ap.add_argument("--repeats", type=int, default=7, help="timed blocks (median over them), >= 7 advised")
    ap.add_argument("--calls", type=int, default=200, help="calls per timed block, >= 200 advised")
    a = ap.parse_args(argv)
    res = measure(a.repeats, a.calls)
    if res is None:
        print(INSTALL_HINT, file=sys.stderr if a.json else sys.stdout)
        res = {"mvtb_version": None, "mvtb_ibvs_step_us": None, "mvtb_ibvs_sim_step_us": None, "repeats": a.repeats}
        if a.json:
            print(json.dumps(res))
        return 0
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"MVTB {res['mvtb_version']}  IBVS, 4 points; median of {res['repeats']} x {a.calls} calls")
    print(f"{'what':<58} {'us/call':>9}")
    print(f"{'control law: visjac_p + pinv + gain  (mvtb_ibvs_step_us)':<58} {res['mvtb_ibvs_step_us']:>9.1f}")
    sim = res["mvtb_ibvs_sim_step_us"]
    print(f"{'IBVS.step(), simulated  (mvtb_ibvs_sim_step_us)':<58} {'-' if sim is None else f'{sim:.1f}':>9}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
