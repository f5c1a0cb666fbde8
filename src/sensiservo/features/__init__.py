"""Features on the normalized image plane and their interaction matrices (paper §II).

Pure functions on numpy arrays; each cites its equation. Twist order is
``[vx, vy, vz, wx, wy, wz]`` in the camera frame (x right, y down, z forward).

>>> from sensiservo.features import point_L, line_L_rotation
>>> point_L([0.1, -0.2], [0.0, 0.1], [0.5, 0.6]).shape
(4, 6)
>>> line_L_rotation(0.3, 0.0).tolist()
[[0.0, 0.0, 0.0, -0.3, -0.0, -1.0]]
"""

from .distance import area_L, distance_L
from .featureset import RECTANGLE_AREAS, RECTANGLE_AREAS_ALL, FeatureError, FeatureSet
from .geometry import (
    circular_mean,
    directed_line_difference,
    directed_lines,
    foot_point,
    intersect,
    line_difference,
    line_through,
    neighbour_points,
    normalize_line,
    point_line_distance,
    wrap_angle,
)
from .line import (
    line_L,
    line_L_lambda,
    line_L_plane,
    line_L_rotation,
    line_lambda_theta,
    line_neighbour_depths,
)
from .point import point_L
from .space import line_depths, ray_line_depth

__all__ = [
    "FeatureSet",
    "FeatureError",
    "RECTANGLE_AREAS",
    "RECTANGLE_AREAS_ALL",
    "point_L",
    "line_L",
    "line_L_lambda",
    "line_L_rotation",
    "line_L_plane",
    "line_lambda_theta",
    "line_neighbour_depths",
    "distance_L",
    "area_L",
    "wrap_angle",
    "normalize_line",
    "line_through",
    "intersect",
    "line_difference",
    "directed_lines",
    "directed_line_difference",
    "circular_mean",
    "foot_point",
    "neighbour_points",
    "point_line_distance",
    "ray_line_depth",
    "line_depths",
]
