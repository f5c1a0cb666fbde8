"""Why the finder turned a quadrilateral down: the typed result of its named acceptance checks
(``refine.check_*``, ``identity.check_*``, ``extract.check_in_view``; docs/vision.md, "The
finder's policy").

Every check returns ``None`` (it passes) or a :class:`Rejection`: the check's :class:`Check`,
the measured ``value`` and the ``limit`` it broke, and the message the finder reports (its
``reason`` and ``Refined.why`` are that message, unchanged).

>>> r = Rejection(Check.RESIDUAL, 1.8, 1.5, "edge residual rms [0.4, 1.8, 0.3, 0.5] px > 1.5")
>>> r.kind is Check.RESIDUAL, r.value > r.limit, str(r)
(True, True, 'edge residual rms [0.4, 1.8, 0.3, 0.5] px > 1.5')
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["Check", "Rejection"]


class Check(str, enum.Enum):
    """The finder's acceptance checks, by the property each one tests."""

    PARALLEL = "parallel"  # two adjacent edge lines do not meet
    CONVEXITY = "convexity"  # the corners make no convex quadrilateral with corner angles >= the least
    SIDE_LENGTH = "side_length"  # a side shorter than the least (or too short for profiles)
    EDGE_POINTS = "edge_points"  # too few profiles of a side show the edge
    LINE_FIT = "line_fit"  # a side's points fit no line
    SUPPORT = "support"  # a side's share of profiles on the line below the least
    CONTRAST = "contrast"  # a side's median contrast below the least
    RESIDUAL = "residual"  # a side's residual rms above the most
    BOW = "bow"  # a side bends (an arc, not a straight edge)
    STRIP = "strip"  # a side is the far edge of a light strip round the target
    SKEW = "skew"  # no rectangle in space: corner angle too far from 90 deg
    ASPECT = "aspect"  # a rectangle of the wrong proportions (the optional shape prior)
    DARKNESS = "darkness"  # not darker inside the edges than outside by the least
    DARK_SHARE = "dark_share"  # too small a share of the inside is dark
    BORDER = "border"  # a corner outside the image or within the border margin
    CUT_OFF = "cut_off"  # a larger, as dark region cut by the image border: the target partly out of view


@dataclass(frozen=True)
class Rejection:
    """A failed acceptance check: ``kind``, the measured ``value`` against its ``limit`` (in
    the check's unit: px, grey levels, deg, a share; ``nan`` when the check measures no single
    number), and ``message``, the finder's reason text (``str(rejection)``)."""

    kind: Check
    value: float
    limit: float
    message: str

    def __str__(self) -> str:
        return self.message
