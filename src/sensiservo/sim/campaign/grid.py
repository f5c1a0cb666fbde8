"""Initial poses on a convergence-domain grid: rotation about the optical axis x tilt x retreat.

A cell ``(roll, tilt, retreat)`` puts the initial camera on a sphere about the *pivot* -- the
point where the desired camera's optical axis meets the board -- looking at the pivot:
tilted by ``tilt`` away from the desired optical axis (toward an azimuth drawn per trial),
``retreat`` farther from the pivot than the desired camera, then rolled by ``roll`` about its
own optical axis. In the desired camera frame::

    T = Trans(0, 0, s) * Rot(axis (cos a, sin a, 0), tilt) * Trans(0, 0, -(s + retreat)) * Rz(roll)

with ``s`` the desired camera's distance to the pivot. The board stays centred in the image,
so what a cell measures is the law's convergence from that rotation and distance, not whether
the target happens to stay in view.

Trial ``i`` belongs to cell ``i mod n_cells`` (cells in :attr:`DomainGrid.cells` order), so a
cell's trials do not depend on the trial count and a campaign extended with ``--resume
--trials`` adds trials to every cell in turn.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from spatialmath import SE3

__all__ = ["DomainGrid", "pivot_distance"]

MIN_DISTANCE_MM = 50.0  # the initial camera at least this far from the pivot


def pivot_distance(T_desired: SE3) -> float:
    """Distance (m) from the desired camera to the board plane (z = 0) along its optical axis;
    ``ValueError`` if the camera does not look at the plane."""
    n_z, c_z = float(T_desired.R[2, 2]), float(T_desired.t[2])
    s = -c_z / n_z if n_z > 1e-9 else -1.0
    if not s > 0:
        raise ValueError("the desired camera's optical axis does not meet the board in front of it")
    return s


@dataclass(frozen=True)
class DomainGrid:
    """The levels of each axis: ``roll_deg`` (about the optical axis), ``tilt_deg`` (of the
    optical axis, about the pivot), ``retreat_mm`` (farther from the pivot than the desired camera)."""

    roll_deg: tuple[float, ...] = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0)
    tilt_deg: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0)
    retreat_mm: tuple[float, ...] = (0.0, 200.0, 400.0)

    AXES = ("roll_deg", "tilt_deg", "retreat_mm")

    @property
    def cells(self) -> list[tuple[float, float, float]]:
        """Every ``(roll_deg, tilt_deg, retreat_mm)``, roll varying fastest, then tilt."""
        return [(r, t, d) for d, t, r in itertools.product(self.retreat_mm, self.tilt_deg, self.roll_deg)]

    @property
    def n_cells(self) -> int:
        return len(self.roll_deg) * len(self.tilt_deg) * len(self.retreat_mm)

    def cell_index(self, trial):
        """The index in :attr:`cells` of trial ``trial`` (an int, or an array of them)."""
        return trial % self.n_cells

    def cell(self, trial: int) -> tuple[float, float, float]:
        """The cell of trial ``trial``."""
        return self.cells[self.cell_index(trial)]

    def offset(self, trial: int, rng: np.random.Generator, T_desired: SE3) -> tuple[float, ...]:
        """The initial offset ``[dx, dy, dz (mm), rx, ry, rz (deg)]`` (camera pose in the desired
        camera frame, rotation vector) of trial ``trial``; ``rng`` draws the tilt's azimuth."""
        roll, tilt, retreat = self.cell(trial)
        azimuth = math.radians(rng.uniform(0.0, 360.0))
        s = pivot_distance(T_desired)
        tilt_axis = np.array([math.cos(azimuth), math.sin(azimuth), 0.0]) * math.radians(tilt)
        T = SE3.Trans(0, 0, s) * SE3.EulerVec(tilt_axis) * SE3.Trans(0, 0, -(s + retreat * 1e-3)) * SE3.Rz(math.radians(roll))
        rotvec = np.degrees(Rotation.from_matrix(T.R).as_rotvec())  # (robust at 180 deg)
        return tuple(float(v) for v in np.concatenate([1e3 * T.t, rotvec]))

    def check(self, T_desired: SE3) -> None:
        """``ValueError`` unless every level is usable with this desired pose."""
        for name in self.AXES:
            v = getattr(self, name)
            if not v or not all(math.isfinite(x) for x in v) or len(set(v)) != len(v):
                raise ValueError(f"{name}: need distinct finite levels, got {list(v)}")
        if not all(-360 <= r <= 360 for r in self.roll_deg):
            raise ValueError(f"roll levels must be in [-360, 360] deg, got {list(self.roll_deg)}")
        if not all(0 <= t <= 80 for t in self.tilt_deg):
            raise ValueError(f"tilt levels must be in [0, 80] deg, got {list(self.tilt_deg)}")
        s_mm = 1e3 * pivot_distance(T_desired)
        if min(self.retreat_mm) < MIN_DISTANCE_MM - s_mm:
            raise ValueError(f"retreat levels must be >= {MIN_DISTANCE_MM - s_mm:g} mm (the camera {MIN_DISTANCE_MM:g} mm from the board), got {list(self.retreat_mm)}")

    def to_dict(self) -> dict:
        return {k: list(getattr(self, k)) for k in self.AXES}

    @classmethod
    def from_dict(cls, d: dict) -> "DomainGrid":
        return cls(**{k: tuple(float(x) for x in d[k]) for k in cls.AXES})
