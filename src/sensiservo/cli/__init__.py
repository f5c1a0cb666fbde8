"""The ``sensiservo`` command: one module per group of commands (``run`` and ``suite``: the
servo experiments; ``features``, ``markers``, ``track``: vision on images and streams;
``campaign``; ``bench``; ``calibrate``: ``calibrate_cmd``; ``track``'s stream loop: ``track``). Shared here: the app,
the error exit and the camera-file option."""

from __future__ import annotations

from pathlib import Path

import typer

from .. import __version__
from .calibrate_cmd import app as calibrate_app
from .exits import err, read_camera  # noqa: F401  (the command modules take them from here)
from .exits import fail as _fail  # noqa: F401

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Image-based visual servoing (Xu et al. 2017) and baselines.")
app.add_typer(calibrate_app, name="calibrate")

MOVERS = ("arm", "ideal")


CAMERA_HELP = "camera file: TOML (width_px, height_px, fx, fy, cx, cy, distortion), OpenCV FileStorage .yaml/.xml or ROS camera_info .yaml; default: the built-in camera"


def _load_camera(path: Path | None):
    """The camera of ``--camera`` (None: ``Camera.Example()``); a bad file exits 2 naming the key."""
    # OpenCV and numba: loaded when the command runs, not for --help
    from ..vision import Camera

    return Camera.Example() if path is None else read_camera(path)


# the commands register themselves on ``app`` when imported
from . import run_cmd, vision_cmd, campaign_cmd, bench_cmd  # noqa: E402,F401,I001  (the help lists them in this order)


@app.command()
def version() -> None:
    """Print the version."""
    print(__version__)


def main() -> None:
    """The console script (and ``python -m sensiservo.cli``): :data:`app`, after one choice that
    must precede every import of the kernels.

    ``sensiservo run --features-only`` (the kinematic world) runs its kernels interpreted
    (``SENSISERVO_NO_JIT=1``; the laws take their NumPy path): numba's start-up, when the first
    compiled function is loaded from its cache, is 0.6-0.9 s a process, more than a single
    feature-level run costs interpreted (docs/performance.md, "Start-up"). Every other command,
    and this one with ``SENSISERVO_NO_JIT=0`` set, compiles. Tests drive :data:`app` in process
    and keep the compiled kernels."""
    import os
    import sys

    argv = sys.argv[1:]
    other_world = any(a == "--world" or a.startswith("--world=") for a in argv)
    if argv[:1] == ["run"] and "--features-only" in argv and not other_world and "SENSISERVO_NO_JIT" not in os.environ:
        os.environ["SENSISERVO_NO_JIT"] = "1"
    app(prog_name="sensiservo")
