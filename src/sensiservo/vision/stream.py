"""The target followed through an image stream (``sensiservo track``): full detection on the
first frame, then the fast local search frame to frame, full detection again after a loss.

Each frame's guess is the last frame's corners. (Moving them on by their last frame-to-frame
motion, a constant-velocity guess, held fewer frames of ViSP's hand-held ``mire-2``
sequence, 154 vs 160 of 501: the jitter of a hand-held camera is not a velocity.) The local search
(:func:`~sensiservo.vision.extract.track`, +/- 16 px) falls back to the full pipeline with
the previous features (so the identity and corner labels carry over); when that fails too the
frame is lost, and the next one is detected afresh, without ``previous``.

>>> from sensiservo.sim import RectangleTarget
>>> from sensiservo.sim.render import render, RenderSettings
>>> from spatialmath import SE3
>>> cam = Camera(600, 600, 319.5, 239.5, 640, 480)
>>> frames = [render(RectangleTarget(), SE3.Trans(0.002 * k, 0, -0.6), cam, RenderSettings(noise_gray=0)) for k in range(3)]
>>> [m for m, _ in StreamTracker(cam).run(frames)]
['detect', 'track', 'track']
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from .camera import Camera
from .extract import ExtractParams, Extraction, extract, track

__all__ = ["StreamTracker", "MODES"]

#: how a frame was measured: full detection (first frame or after a loss), local search,
#: full detection after the local search failed, or not at all (lost)
MODES = ("detect", "track", "redetect", "lost")


class StreamTracker:
    """Follows the target from frame to frame; :meth:`update` takes the next image and returns
    ``(mode, extraction)`` with ``mode`` one of :data:`MODES`."""

    def __init__(self, camera: Camera, params: ExtractParams | None = None):
        self.camera, self.params = camera, params
        self._last: Extraction | None = None  # the last frame's result, when found

    def guess(self) -> np.ndarray | None:
        """The predicted corners (A-D, px) for the next frame, or None (detect)."""
        return None if self._last is None else self._last.corners_px

    def update(self, image: np.ndarray) -> tuple[str, Extraction]:
        guess = self.guess()
        if guess is None:
            ex = extract(image, self.camera, params=self.params)
            mode = "detect" if ex.found else "lost"
        else:
            ex = track(image, self.camera, guess, previous=self._last.features, params=self.params, fallback=True)
            mode = ("redetect" if ex.fallback else "track") if ex.found else "lost"
        self._last = ex if ex.found else None
        return mode, ex

    def run(self, images: Iterable[np.ndarray]) -> Iterator[tuple[str, Extraction]]:
        for img in images:
            yield self.update(img)
