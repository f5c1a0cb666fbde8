"""Render an image sequence of the target along a camera path, for `sensiservo track` (docs/vision.md).

    python scripts/render_sequence.py OUT_DIR [--frames 60] [--seed 0] [--clutter] [--mp4]

Writes ``OUT_DIR/png/frame0001.png ...`` (the default camera, 1626 x 1238 px, default render
settings), ``OUT_DIR/camera.toml`` (that camera), ``OUT_DIR/truth.json`` (each frame's true
corners A-D in pixels, ``camera.project`` of the 3-D corners) and with ``--mp4`` the same
frames as ``OUT_DIR/sequence.mp4`` (mp4v, 10 fps). The path starts 650 mm from the target,
ends 550 mm from it, swings 40 mm sideways and turns 20 deg about the optical axis (a few px
of image motion per frame at 60 frames). Then, e.g.:

    sensiservo track OUT_DIR/png --camera OUT_DIR/camera.toml
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
from spatialmath import SE3

from sensiservo.sim import RectangleTarget
from sensiservo.sim.render import RenderSettings, render
from sensiservo.vision import Camera


def pose(s: float) -> SE3:
    """The camera in the target frame at path parameter ``s`` in [0, 1]."""
    return SE3.Trans(0.04 * np.sin(2 * np.pi * s), 0.03 * s, -0.65 + 0.1 * s) * SE3.RPY(0.06 * s, -0.05 * s, np.radians(20) * s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--clutter", action="store_true", help="marks, dark squares and a shadow on the board")
    ap.add_argument("--mp4", action="store_true", help="also write sequence.mp4")
    a = ap.parse_args()
    cam, target = Camera.Example(), RectangleTarget()
    settings = RenderSettings(clutter=a.clutter, shadow=0.3 if a.clutter else 0.0)
    rng = np.random.default_rng(a.seed)
    (a.out / "png").mkdir(parents=True, exist_ok=True)
    cam.save(a.out / "camera.toml")
    video = cv2.VideoWriter(str(a.out / "sequence.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (cam.width, cam.height), True) if a.mp4 else None
    truth = {}
    for k in range(a.frames):
        T = pose(k / max(1, a.frames - 1))
        img = render(target, T, cam, settings, rng)
        name = f"frame{k + 1:04d}.png"
        cv2.imwrite(str(a.out / "png" / name), img)
        if video is not None:
            video.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
        truth[name] = cam.project(target.features(T).points).tolist()
    if video is not None:
        video.release()
    (a.out / "truth.json").write_text(json.dumps(truth) + "\n")
    print(f"{a.frames} frames in {a.out / 'png'}; camera {a.out / 'camera.toml'}")


if __name__ == "__main__":
    main()
