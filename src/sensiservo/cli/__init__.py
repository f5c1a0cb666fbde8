"""The ``sensiservo`` command: one module per group of commands (``run`` and ``suite``: the
servo experiments; ``features``, ``markers``, ``track``: vision on images and streams;
``campaign``; ``bench``; ``calibrate``: ``sensiservo.calib.commands``). Shared here: the app,
the error exit and the camera-file option."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

from .. import __version__
from ..calib.commands import app as calibrate_app

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Image-based visual servoing (Xu et al. 2017) and baselines.")
err = Console(stderr=True, soft_wrap=True)  # error messages must stay greppable, not wrapped
app.add_typer(calibrate_app, name="calibrate")

MOVERS = ("arm", "ideal")


def _fail(msg: str, code: int = 2):
    # escaped: a message quoting a TOML section ("[target]") must not be read as rich markup
    err.print(f"[bold red]error:[/] {escape(msg)}")
    raise typer.Exit(code=code)


CAMERA_HELP = "camera file: TOML (width_px, height_px, fx, fy, cx, cy, distortion), OpenCV FileStorage .yaml/.xml or ROS camera_info .yaml; default: the built-in camera"


def _load_camera(path: Path | None):
    """The camera of ``--camera`` (None: ``Camera.Example()``); a bad file exits 2 naming the key."""
    from ..vision import Camera
    from ..vision.camera_files import CameraFileError

    if path is None:
        return Camera.Example()
    try:
        return Camera.load(path)
    except CameraFileError as e:
        _fail(f"--camera: {e}")


# the commands register themselves on ``app`` when imported
from . import run_cmd, vision_cmd, campaign_cmd, bench_cmd  # noqa: E402,F401,I001  (the help lists them in this order)


@app.command()
def version() -> None:
    """Print the version."""
    print(__version__)
