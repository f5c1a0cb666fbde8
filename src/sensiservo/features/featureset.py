"""A set of image features of one view: points, lines and area sizes (paper §II, Fig. 4).

Identity is positional: point ``i`` and line ``j`` of a current set correspond to point
``i`` and line ``j`` of the desired set. A set built from tracked corners also knows each
line's *direction* (corner ``j`` -> ``j + 1``, ``directions``): line angles are then compared
over the full circle and point-to-line distances keep their sign when a line crosses the
image centre (``features.directed_lines``). For the paper's rectangle (Fig. 4), points are
A, B, C, D clockwise from the top-left and line ``j`` joins point ``j`` and ``j + 1``
(line 1 = AB, 2 = BC, 3 = CD, 4 = DA; Tables I-II). An area size is defined by
``(point, line_a, line_b)``: ``S = d(point, line_a) * d(point, line_b)`` (eqs. 13, 17), a
corner and its two opposite edges.

>>> import numpy as np
>>> corners = np.array([[-0.3188, -0.1846], [0.3608, -0.1958], [0.3689, 0.2189], [-0.3148, 0.2338]])
>>> fs = FeatureSet.from_corners(corners)
>>> np.degrees(fs.lines[:, 1]).round(2).tolist()      # Table I: -90.94, -1.12, 88.75, 179.45
[-90.94, -1.12, 88.75, 179.45]
>>> round(float(fs.area_values()[0]), 4)
0.2844
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from .geometry import area_distances, directed_line_difference, directed_lines, line_angle_cs, line_difference, polygon_lines_directions

__all__ = ["FeatureSet", "FeatureError", "RECTANGLE_AREAS"]

# Corner A with lines 2 (BC) and 3 (CD): the paper's single area feature (k = 1).
RECTANGLE_AREAS: tuple[tuple[int, int, int], ...] = ((0, 1, 2),)
# All four corners, each with its two opposite edges (k = 4).
RECTANGLE_AREAS_ALL: tuple[tuple[int, int, int], ...] = ((0, 1, 2), (1, 2, 3), (2, 3, 0), (3, 0, 1))


@dataclass(frozen=True)
class FeatureError:
    """Errors current - desired, per feature group (angles wrapped to (-pi, pi])."""

    points: np.ndarray  # (n, 2)
    line_theta: np.ndarray  # (m,)
    line_rho: np.ndarray  # (m,)
    areas: np.ndarray  # (k,)

    def max_abs(self) -> dict[str, float]:
        f = lambda a: float(np.max(np.abs(a))) if a.size else 0.0  # noqa: E731
        return {"point": f(self.points), "angle": f(self.line_theta), "rho": f(self.line_rho), "area": f(self.areas)}


def _check_areas(areas, n_points: int, n_lines: int) -> tuple[tuple[int, int, int], ...]:
    """``areas`` as a tuple of int triples ``(point, line_a, line_b)``, each index in range."""
    out = tuple(tuple(int(i) for i in a) for a in areas)
    for a in out:
        if len(a) != 3 or not (0 <= a[0] < n_points) or not all(0 <= j < n_lines for j in a[1:]):
            raise ValueError(f"FeatureSet: area {a} must be (point index, line index, line index) within range")
    return out


@dataclass(frozen=True)
class FeatureSet:
    """Points ``(n, 2)`` and lines ``(m, 2)`` as ``(rho, theta)`` on the normalized plane, plus area definitions.

    ``directions`` ``(m,)`` (optional, +1/-1): each line's direction as in
    :func:`~sensiservo.features.directed_lines`; None for lines known only as ``(rho, theta)``.
    """

    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    lines: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    areas: tuple[tuple[int, int, int], ...] = ()
    directions: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float).reshape(-1, 2)
        lns = np.asarray(self.lines, dtype=float).reshape(-1, 2)
        if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(lns))):
            raise ValueError("FeatureSet: features must be finite")
        if np.any(lns[:, 0] < 0):
            raise ValueError("FeatureSet: lines must have rho >= 0 (use features.normalize_line)")
        if self.directions is not None:
            dirs = np.asarray(self.directions, dtype=float).ravel()
            if dirs.shape != (len(lns),) or not np.all(np.abs(dirs) == 1.0):
                raise ValueError(f"FeatureSet: directions must be one +1/-1 per line ({len(lns)}), got {self.directions!r}")
            dirs.flags.writeable = False
            object.__setattr__(self, "directions", dirs)
        areas = _check_areas(self.areas, len(pts), len(lns))
        # read-only: a validated feature set stays valid (laws need not check it again)
        pts = pts.copy() if pts.base is not None or pts is self.points else pts
        lns = lns.copy() if lns.base is not None or lns is self.lines else lns
        pts.flags.writeable = False
        lns.flags.writeable = False
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "lines", lns)
        object.__setattr__(self, "areas", areas)

    @classmethod
    def from_corners(cls, corners: ArrayLike, areas: tuple[tuple[int, int, int], ...] = RECTANGLE_AREAS) -> "FeatureSet":
        """Points = the corners; line ``j`` through corners ``j`` and ``j+1`` (closed polygon),
        directed from corner ``j`` to ``j + 1``."""
        c = np.array(corners, dtype=float).reshape(-1, 2)  # a copy: it becomes read-only
        lines, directions = polygon_lines_directions(c)  # raises unless the corners are finite and distinct
        # valid by construction (finite, rho >= 0, directions +-1): skip __post_init__'s checks,
        # a third of a feature-level loop step (issue 27)
        fs = object.__new__(cls)
        for a in (c, lines, directions):
            a.flags.writeable = False
        for k, v in (("points", c), ("lines", lines), ("areas", _check_areas(areas, len(c), len(lines))), ("directions", directions)):
            object.__setattr__(fs, k, v)
        return fs

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_lines(self) -> int:
        return len(self.lines)

    @cached_property
    def oriented_lines(self) -> np.ndarray:
        """The lines in directed form ``(rho_s, theta_d)`` when their directions are known,
        else ``(rho, theta)`` as given. Distances (eq. 13) and the laws use this form: the
        interaction rows are the same in both, and distances keep their sign across the
        image centre."""
        if self.directions is None:
            return self.lines
        out = directed_lines(self.lines, self.directions)
        out.flags.writeable = False
        return out

    @cached_property
    def oriented_line_cs(self) -> np.ndarray:
        """``(m, 2)`` cosines and sines of the oriented lines' angles (computed once per set:
        the compiled law reads the desired set's every step)."""
        out = line_angle_cs(self.oriented_lines)
        out.flags.writeable = False
        return out

    @cached_property
    def _distances(self) -> tuple[np.ndarray, np.ndarray]:
        return area_distances(self.points, self.oriented_lines, self.areas)

    def distances(self) -> tuple[np.ndarray, np.ndarray]:
        """The two point-to-line distances ``(d1, d2)`` of each area (eq. 13), each ``(k,)``,
        signed by the lines' directions when known (so an area keeps its sign when the image
        centre leaves the quadrilateral; with ``rho >= 0`` lines the sign follows the centre).

        Computed once per (immutable) feature set: the law, its error and its area rows all need them.
        """
        return self._distances

    @cached_property
    def _area_values(self) -> np.ndarray:
        d1, d2 = self.distances()
        out = d1 * d2
        out.flags.writeable = False
        return out

    def area_values(self) -> np.ndarray:
        """Area sizes ``S = d1 d2`` (eq. 17), ``(k,)``; computed once per (immutable) set: the
        law reads the desired set's every step."""
        return self._area_values

    def check_matches(self, other: "FeatureSet") -> None:
        """Raise ``ValueError`` unless ``other`` has the same feature structure."""
        if (self.n_points, self.n_lines, self.areas) != (other.n_points, other.n_lines, other.areas):
            raise ValueError(
                "current and desired feature sets differ: "
                f"{self.n_points} vs {other.n_points} points, {self.n_lines} vs {other.n_lines} lines, "
                f"areas {self.areas} vs {other.areas}"
            )

    def error(self, desired: "FeatureSet", lines: str = "auto") -> FeatureError:
        """Current minus desired, group by group (eq. 22 needs the wrapped theta error).

        ``lines``: how line angles are compared.

        - ``"directed"``: over the full circle with the lines' directions
          (:func:`~sensiservo.features.directed_line_difference`: a rotation of 100 deg about
          the optical axis reads 100 deg, a half turn reads a half turn for every line). Both
          sets must know their directions.
        - ``"undirected"``: as image lines, modulo pi (``features.line_difference``; the
          paper's comparison): a line that crossed the image centre has theta flipped by pi
          under ``rho >= 0``, which is no rotation; a rotation beyond 90 deg reads as its
          supplement.
        - ``"auto"``: directed when both sets know their directions, else undirected.
        """
        self.check_matches(desired)
        if lines == "auto":
            lines = "directed" if self.directions is not None and desired.directions is not None else "undirected"
        if lines == "directed":
            if self.directions is None or desired.directions is None:
                raise ValueError("directed line comparison needs both feature sets' line directions (FeatureSet.from_corners, or directions=...)")
            drho, dtheta = directed_line_difference(self.oriented_lines, desired.oriented_lines)
        elif lines == "undirected":
            drho, dtheta = line_difference(self.oriented_lines, desired.oriented_lines)
        else:
            raise ValueError(f"lines must be 'directed', 'undirected' or 'auto', got {lines!r}")
        return FeatureError(
            points=self.points - desired.points,
            line_theta=dtheta,
            line_rho=drho,
            areas=self.area_values() - desired.area_values(),
        )
