"""What the loop senses: a camera pose in, an :class:`Observation` of the target's features out.

The :class:`Sensor` protocol, the feature-level :class:`ExactSensor` (exact projection plus
optional pixel noise) and the true-corner geometry every sensor reports alongside (how close
the target came to the image border). The image sensor (render, then the vision pipeline) is
:class:`~sensiservo.sim.image_sensor.ImageSensor`.

>>> from spatialmath import SE3
>>> from sensiservo.sim.scene import RectangleTarget
>>> obs = ExactSensor().observe(RectangleTarget(), SE3.Trans(0, 0, -0.48))
>>> obs.reason is None, obs.features.n_points, round(obs.min_border_px, 1) > 0
(True, 4, True)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from spatialmath import SE3

from ..features import FeatureSet
from ..features.poses import pose_matrix
from ..vision import Camera
from .scene import RectangleTarget

__all__ = ["Observation", "Sensor", "MatrixSensor", "matrix_observe", "ExactSensor", "true_corners_px", "border_px", "true_border_px"]


@dataclass
class Observation:
    """What a sensor saw: features, or None with the reason they were lost."""

    features: FeatureSet | None
    reason: str | None = None
    min_border_px: float = float("inf")  # smallest distance of a true corner to the image border
    corners_px: np.ndarray | None = None  # the measured corners (px)
    image_size: tuple[int, int] | None = None  # (width, height) px of the frame they were measured in


class Sensor(Protocol):
    """Turns a camera pose into an :class:`Observation`. May define ``reset()`` (frame-to-frame
    state). ``hint``: the predicted normalized points (from depths and the executed motion),
    which an image sensor may use for a local search; a sensor may ignore it."""

    def observe(self, target: RectangleTarget, T_tc: SE3, hint: np.ndarray | None = None) -> Observation: ...


class MatrixSensor:
    """A sensor that measures from the camera pose as a 4 x 4 matrix (:meth:`observe_matrix`,
    what the loops call); :meth:`observe` is the :class:`Sensor` protocol on top of it."""

    def observe(self, target: RectangleTarget, T_tc: SE3 | np.ndarray, hint: np.ndarray | None = None) -> Observation:
        return self.observe_matrix(target, pose_matrix(T_tc), hint)

    def observe_matrix(self, target: RectangleTarget, T_tc: np.ndarray, hint: np.ndarray | None = None) -> Observation:
        raise NotImplementedError


def matrix_observe(sensor: Sensor):
    """``observe(target, T (4 x 4), hint)`` for the loops: a :class:`MatrixSensor`'s own
    :meth:`~MatrixSensor.observe_matrix`, unless a subclass redefines :meth:`observe` (then that,
    as for any other :class:`Sensor`, with the pose as an ``SE3``)."""
    if isinstance(sensor, MatrixSensor) and type(sensor).observe is MatrixSensor.observe:
        return sensor.observe_matrix
    return lambda target, T, hint=None: sensor.observe(target, SE3(T, check=False), hint) if hint is not None else sensor.observe(target, SE3(T, check=False))


def true_corners_px(target: RectangleTarget, T_tc: SE3 | np.ndarray, camera: Camera) -> tuple[np.ndarray | None, float]:
    """True corner pixels and their smallest distance (px) to the image border (< 0: outside;
    ``(None, -inf)`` when a corner is behind the camera)."""
    P = target.corners_camera(T_tc)
    if np.any(P[:, 2] <= 0):
        return None, -np.inf
    uv = camera.project(P[:, :2] / P[:, 2:3])
    return uv, float(border_px(uv, camera))


def border_px(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """Smallest distance (px) of the points ``uv (..., n, 2)`` to the image border, ``(...)``
    (< 0: a point is outside; pixel centres at integers, the border half a pixel out)."""
    u, v = uv[..., 0], uv[..., 1]
    return np.minimum.reduce([u.min(-1) + 0.5, camera.width - 0.5 - u.max(-1), v.min(-1) + 0.5, camera.height - 0.5 - v.max(-1)])


def true_border_px(target: RectangleTarget, T_tc: SE3 | np.ndarray, camera: Camera) -> float:
    """Smallest distance (px) of a true target corner to the image border (< 0: outside)."""
    return true_corners_px(target, T_tc, camera)[1]


@dataclass
class ExactSensor(MatrixSensor):
    """Exact projection of the corners, Gaussian pixel noise ``noise_px`` per coordinate, lines
    fitted through the (noisy) corners. A corner outside the image means features lost.

    ``believed``: the intrinsics the controller uses to normalize the pixels (calibration
    error studies); default: the true ``camera``.
    """

    camera: Camera = field(default_factory=Camera.Example)
    noise_px: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    believed: Camera | None = None

    def observe_matrix(self, target: RectangleTarget, T_tc: np.ndarray, hint: np.ndarray | None = None) -> Observation:
        uv, border = true_corners_px(target, T_tc, self.camera)
        if uv is None:
            return Observation(None, "a corner is behind the camera", border)
        if border < 0:
            return Observation(None, "a corner left the image", border)
        if self.noise_px > 0:
            uv = uv + self.rng.normal(0.0, self.noise_px, uv.shape)
        cam = self.believed or self.camera
        return Observation(FeatureSet.from_corners(cam.normalize(uv), areas=target.areas), None, border, uv, (self.camera.width, self.camera.height))
