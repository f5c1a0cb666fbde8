"""The camera as the loop's sensor: render the scene, run the visual-sensing pipeline on the image.

The image is rendered with the *true* camera; the controller extracts features with the camera
it *believes* (calibration errors of a scenario). The previous frame's features are passed to
the extractor for identity and its local search. A :class:`~sensiservo.sim.scene.MarkerTarget`
is measured by the marker detector instead (``vision.markers``, every frame on the full image):
the marker's printed corners are A-D whatever the rotation, no identity from the previous frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..features import FeatureSet
from ..vision import Camera
from ..vision.extract import ExtractParams, extract, track
from ..vision.markers import detect_markers
from .sensors import MatrixSensor, Observation, true_border_px
from .render import RenderSettings, render
from .scene import MarkerTarget, RectangleTarget

__all__ = ["ImageSensor"]


@dataclass
class ImageSensor(MatrixSensor):
    camera: Camera = field(default_factory=Camera.Example)
    settings: RenderSettings = field(default_factory=RenderSettings)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    believed: Camera | None = None
    params: ExtractParams | None = None
    keep_images: bool = False  # keep every rendered frame in ``images`` (memory: 2 MB each)
    images: list = field(default_factory=list)
    n_tracked: int = 0  # frames measured by the local search
    n_full: int = 0  # frames that needed the full-frame pipeline
    # identity reference for a first frame (no previous one): the smaller rotation from it
    # resolves the rectangle's half-turn ambiguity (vision.identity.label_shift)
    reference: FeatureSet | None = None
    _previous: FeatureSet | None = None

    def reset(self) -> None:
        """A new run. The loops reset the sensor right after capturing the desired view: its
        features become the identity reference of the run's first frame."""
        if self._previous is not None:
            self.reference = self._previous
        self._previous = None
        self.images.clear()

    def observe_matrix(self, target: RectangleTarget, T_tc: np.ndarray, hint: np.ndarray | None = None) -> Observation:
        """Render, then extract: a local search (:func:`~sensiservo.vision.extract.track`) around
        ``hint`` (predicted normalized points) or the previous corners, and the full-frame
        pipeline when there is neither or the local search fails."""
        border = true_border_px(target, T_tc, self.camera)
        if border == -np.inf:
            return Observation(None, "a corner is behind the camera", border)
        img = self._render(target, T_tc)
        if self.keep_images:
            self.images.append(img)
        cam = self.believed or self.camera
        if isinstance(target, MarkerTarget):
            return self._observe_marker(target, img, cam, border)
        guess = cam.project(hint) if hint is not None else (cam.project(self._previous.points) if self._previous is not None else None)
        if guess is not None:  # track falls back to the full pipeline itself, and says so
            ex = track(img, cam, guess, previous=self._previous, params=self.params, fallback=True, reference=self.reference)
            self.n_full += ex.fallback
            self.n_tracked += ex.found and not ex.fallback
        else:
            ex = extract(img, cam, previous=self._previous, params=self.params, reference=self.reference)
            self.n_full += 1
        if not ex.found:
            self._previous = None
            return Observation(None, ex.reason, border)
        self._previous = ex.features
        return Observation(ex.features, None, border, ex.corners_px, (self.camera.width, self.camera.height))

    def _render(self, target: RectangleTarget, T_tc: np.ndarray) -> np.ndarray:
        """The camera image seen from ``T_tc`` (the project's renderer; another world's sensor
        overrides this, the measurement stays the same)."""
        return render(target, T_tc, self.camera, self.settings, self.rng)

    def _observe_marker(self, target: MarkerTarget, img: np.ndarray, cam: Camera, border: float) -> Observation:
        self.n_full += 1
        found = [m for m in detect_markers(img, target.family, cam) if m.id == target.marker_id]
        if not found:
            return Observation(None, f"marker {target.family} id {target.marker_id} not found", border)
        uv = found[0].corners_px
        fs = FeatureSet.from_corners(cam.normalize(uv), areas=target.areas)
        return Observation(fs, None, border, uv, (self.camera.width, self.camera.height))
