"""Pinhole camera with Brown lens distortion (the paper's 4-order model, §IV-A).

Pixel coordinates follow OpenCV: ``(u, v)``, u to the right, v down, the centre of the
top-left pixel at ``(0, 0)``. Normalized coordinates ``(x, y)`` are the undistorted
coordinates on the plane z = 1 of the camera frame (x right, y down, z forward).

Distortion (OpenCV's and Brown's): with ``r^2 = x^2 + y^2``,
``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)`` and
``y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y``, then
``u = fx x_d + cx``, ``v = fy y_d + cy``. Both directions are computed by OpenCV
(``cv2.projectPoints`` and ``cv2.undistortPoints`` iterated to convergence).

>>> cam = Camera.Example()
>>> uv = cam.project([[0.0, 0.0], [0.3, -0.2]])
>>> uv[0].tolist()
[812.5, 618.5]
>>> bool(abs(cam.normalize(uv) - [[0.0, 0.0], [0.3, -0.2]]).max() < 1e-9)
True
"""

from __future__ import annotations

import tomllib
from functools import cached_property
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Camera"]

# Iterate OpenCV's point undistortion to convergence: its default is a fixed 5 iterations,
# which leaves up to ~1e-7 px at the corners of the default camera; this reaches ~1e-12 px.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)


@dataclass(frozen=True)
class Camera:
    """Intrinsics ``fx, fy, cx, cy`` (px), image size (px) and distortion ``(k1, k2, p1, p2[, k3])``.

    Use :meth:`Example` for the default camera modelled on the paper's Daheng MER-200-14GX.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    pixel_size_m: float | None = None
    name: str = field(default="camera", compare=False)

    def __post_init__(self) -> None:
        for n in ("fx", "fy", "cx", "cy"):
            v = getattr(self, n)
            if not np.isfinite(v):
                raise ValueError(f"Camera.{n} must be finite, got {v!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"Camera focal lengths must be > 0 px, got fx={self.fx}, fy={self.fy}")
        if int(self.width) != self.width or int(self.height) != self.height or self.width <= 0 or self.height <= 0:
            raise ValueError(f"Camera image size must be positive integers, got {self.width}x{self.height}")
        d = tuple(float(k) for k in self.distortion)
        if len(d) not in (4, 5) or not all(np.isfinite(d)):
            raise ValueError(f"distortion must be 4 or 5 finite numbers (k1, k2, p1, p2[, k3]), got {self.distortion!r}")
        object.__setattr__(self, "distortion", d)

    @classmethod
    def Example(cls) -> "Camera":
        """A camera like the paper's Daheng MER-200-14GX with an 8 mm lens.

        1626 x 1238 px of 4.4 um; f = 8 mm gives fx = fy = 8e-3 / 4.4e-6 = 1818.18 px, so the
        half-width covers |x| <= 0.447 and the half-height |y| <= 0.340 on the normalized plane:
        the paper's desired corners (Table II, |x| <= 0.369, |y| <= 0.234) fill ~80 % of the
        width, as its Fig. 4 shows. Principal point at the image centre. The paper does not
        publish its distortion coefficients; these (mild barrel, ~-2.5 % at the corners and a
        small decentring term) are typical of an 8 mm C-mount lens.
        """
        f_px = 8e-3 / 4.4e-6
        return cls(
            fx=f_px,
            fy=f_px,
            cx=(1626 - 1) / 2,
            cy=(1238 - 1) / 2,
            width=1626,
            height=1238,
            distortion=(-0.10, 0.12, 4e-4, -3e-4, 0.0),
            pixel_size_m=4.4e-6,
            name="MER-200-14GX + 8 mm",
        )

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        """A camera from a mapping with keys ``width_px, height_px, fx, fy, cx, cy`` (px) and
        ``distortion = [k1, k2, p1, p2]`` or 5 values (the ``[camera]`` table of a scenario).

        A missing key takes the value of :meth:`Example` (note: also ``cx``/``cy``, whatever
        the image size). ``name`` and ``pixel_size_m`` are optional; ``pixel_noise_px`` (a
        scenario key) is ignored. A bad value or an unknown key raises ``ValueError`` naming it.

        >>> Camera.from_dict({"fx": 1000, "fy": 1000}).fx
        1000.0
        """
        if not isinstance(d, dict):
            raise ValueError(f"camera config must be a table/dict, got {type(d).__name__}")
        known = {"width_px", "height_px", "fx", "fy", "cx", "cy", "distortion", "name", "pixel_size_m", "pixel_noise_px"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"camera config: unknown key(s) {unknown}; expected some of {sorted(known)}")
        ex = cls.Example()

        def number(key: str, default: float) -> float:
            v = d.get(key, default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"camera config: '{key}' must be a finite number, got {v!r}")
            return float(v)

        def size(key: str, default: int) -> int:
            v = d.get(key, default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v != int(v) or v <= 0:
                raise ValueError(f"camera config: '{key}' must be a positive integer, got {v!r}")
            return int(v)

        width, height = size("width_px", ex.width), size("height_px", ex.height)
        fx, fy = number("fx", ex.fx), number("fy", ex.fy)
        for key, v in (("fx", fx), ("fy", fy)):
            if v <= 0:
                raise ValueError(f"camera config: '{key}' must be > 0 px, got {v!r}")
        cx, cy = number("cx", ex.cx), number("cy", ex.cy)
        dist = d.get("distortion", list(ex.distortion))
        if (
            not isinstance(dist, (list, tuple))
            or len(dist) not in (4, 5)
            or not all(isinstance(k, (int, float)) and not isinstance(k, bool) and np.isfinite(k) for k in dist)
        ):
            raise ValueError(f"camera config: 'distortion' must be 4 or 5 finite numbers [k1, k2, p1, p2(, k3)], got {dist!r}")
        pix = d.get("pixel_size_m", ex.pixel_size_m)
        if pix is not None and (isinstance(pix, bool) or not isinstance(pix, (int, float)) or not (np.isfinite(pix) and pix > 0)):
            raise ValueError(f"camera config: 'pixel_size_m' must be a positive number, got {pix!r}")
        name = d.get("name", "camera")
        if not isinstance(name, str):
            raise ValueError(f"camera config: 'name' must be a string, got {name!r}")
        return cls(fx, fy, cx, cy, width, height, tuple(float(k) for k in dist), None if pix is None else float(pix), name)

    @classmethod
    def from_toml(cls, path) -> "Camera":
        """A camera from a TOML file: the keys of :meth:`from_dict` at the top level or in a
        ``[camera]`` table (so a scenario file works too; its other tables are ignored)."""

        p = Path(path)
        try:
            with p.open("rb") as fh:
                doc = tomllib.load(fh)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{p}: not valid TOML ({e})") from e
        if "camera" in doc:
            if not isinstance(doc["camera"], dict):
                raise ValueError(f"{p}: 'camera' must be a table")
            doc = doc["camera"]
        try:
            return cls.from_dict(doc)
        except ValueError as e:
            raise ValueError(f"{p}: {e}") from e

    @classmethod
    def load(cls, path, format: str | None = None) -> "Camera":
        """A camera from a TOML, OpenCV FileStorage (YAML/XML) or ROS ``camera_info`` YAML file
        (``vision.camera_files.load_camera``; a bad file raises ``CameraFileError``, a ``ValueError``)."""
        from .camera_files import load_camera  # a cycle: camera_files builds Cameras

        return load_camera(path, format)

    def save(self, path, format: str | None = None):
        """Write this camera as TOML, OpenCV (``.xml``, or ``.yaml`` with ``format="opencv"``) or
        ROS ``camera_info`` (``.yaml``), by extension (``vision.camera_files.save_camera``)."""
        from .camera_files import save_camera  # a cycle: camera_files builds Cameras

        return save_camera(self, path, format)

    @cached_property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix (read-only: built once, every projection uses it)."""
        K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
        K.flags.writeable = False
        return K

    @cached_property
    def dist_coeffs(self) -> np.ndarray:
        d = np.asarray(self.distortion, dtype=float)
        d.flags.writeable = False
        return d

    def normalize(self, uv: ArrayLike) -> np.ndarray:
        """Pixel ``(N, 2)`` -> undistorted normalized ``(N, 2)`` (OpenCV ``undistortPoints``)."""
        uv = self._points("uv", uv)
        if len(uv) == 0:
            return uv
        xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist_coeffs, None, None, None, _UNDISTORT_CRITERIA)
        return xy.reshape(-1, 2)

    def project(self, xy: ArrayLike) -> np.ndarray:
        """Normalized ``(N, 2)`` -> distorted pixel ``(N, 2)`` (OpenCV ``projectPoints``)."""
        xy = self._points("xy", xy)
        if len(xy) == 0:
            return xy
        P = np.column_stack([xy, np.ones(len(xy))])
        uv, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), self.K, self.dist_coeffs)
        return uv.reshape(-1, 2)

    def project_3d(self, P: ArrayLike) -> np.ndarray:
        """Camera-frame points ``(N, 3)`` (z > 0) -> distorted pixel ``(N, 2)``."""
        P = np.atleast_2d(np.asarray(P, dtype=float))
        if P.shape[-1] != 3 or not np.all(np.isfinite(P)):
            raise ValueError("project_3d expects finite (N, 3) points")
        if np.any(P[:, 2] <= 0):
            raise ValueError("project_3d: points must lie in front of the camera (z > 0)")
        return self.project(P[:, :2] / P[:, 2:3])

    def in_image(self, uv: ArrayLike, margin: float = 0.0) -> np.ndarray:
        """Boolean mask of pixels inside the image with ``margin`` px to spare on every side."""
        uv = self._points("uv", uv)
        return (
            (uv[:, 0] >= -0.5 + margin)
            & (uv[:, 0] <= self.width - 0.5 - margin)
            & (uv[:, 1] >= -0.5 + margin)
            & (uv[:, 1] <= self.height - 0.5 - margin)
        )

    @staticmethod
    def _points(name: str, a: ArrayLike) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        a = a.reshape(-1, 2) if a.size else a.reshape(0, 2)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
        return a
