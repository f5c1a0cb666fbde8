"""Online depth estimation of points and lines (paper §III-B) from executed camera motion.

The camera's executed motion over one step is given as an ``SE3`` ``motion``: the pose of the
camera frame *after* the step expressed in the frame *before* it (``X_before = motion *
X_after``), as a robot reports it.

Two estimators share one interface (:meth:`DepthEstimator.update`):

- :class:`DifferentialDepthEstimator` -- the paper's: eq. (30) for points, eq. (31) for the
  foot point of each line, and the companion of (31) for each line's ``lambda_theta``, with
  rates taken as (feature change) / T_c and the motion's twist (``SE3.log``) as velocity x T_c.
  ``point_formula="eq30"`` is (30) verbatim (mean of the two single-axis inversions, 0/0
  when ``x vz = vx``); the default ``"lsq"`` is the least-squares combination of both axes
  ``Z = |a|^2 / (a . b)`` (docs/errata.md#eq-30), which never divides by a vanishing single axis.
- :class:`TriangulationDepthEstimator` -- ours: multi-view least-squares triangulation of
  each point (rays) and each 3-D line (interpretation planes) over a window of recent views
  with their executed motions. It is exact for noise-free features and any motion size (the
  differential formulas are first-order in the step), and the window averages noise.

Both keep the last good estimate of a feature whose update is uninformative (the executed
translation is too small, the feature's parallax is too small) or invalid (non-finite, not
positive, outside ``depth_range``), and say so in the returned :class:`DepthReport`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from spatialmath import SE3

from ..features import FeatureSet, line_depths, line_difference
from ..features.point import point_rows
from ..features.poses import pose_matrix
from ..features.space import cross
from . import kernels
from .errors import ServoInputError

__all__ = [
    "DepthEstimate",
    "DepthReport",
    "DepthEstimator",
    "DifferentialDepthEstimator",
    "TriangulationDepthEstimator",
    "ScaledDepthEstimator",
    "matrix_update",
    "point_depth_eq30",
    "point_depth_lsq",
    "line_depth_eq31",
    "line_lambda_theta_rate",
]


@dataclass(frozen=True)
class DepthEstimate:
    """Depths (m) of the points ``(n,)`` and of the lines' foot points ``(m,)``, and optionally
    each line's ``lambda_theta`` ``(m,)`` (1/m; see ``features.line_L_lambda``)."""

    points: np.ndarray
    lines_z0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lines_lt: np.ndarray | None = None

    @classmethod
    def constant(cls, features: FeatureSet, z: float) -> "DepthEstimate":
        """Every depth = ``z`` and ``lambda_theta = 0``: a rough prior (fronto-parallel target at z)."""
        return cls(np.full(features.n_points, float(z)), np.full(features.n_lines, float(z)), np.zeros(features.n_lines))

    def check(self, features: FeatureSet) -> None:
        """Raise :class:`ServoInputError` unless sizes match the features and depths are finite and > 0."""
        if len(self.points) != features.n_points or len(self.lines_z0) not in (0, features.n_lines):
            raise ServoInputError(
                f"depth estimate has {len(self.points)} point / {len(self.lines_z0)} line depths for "
                f"{features.n_points} points / {features.n_lines} lines"
            )
        if not (np.all(self.points > 0) and np.all(self.lines_z0 > 0) and np.isfinite(self.points.sum() + self.lines_z0.sum())):
            # (NaN compares False with > 0, so unestimated depths land here too)
            for name, z in (("point", self.points), ("line foot-point", self.lines_z0)):
                if np.any(~np.isfinite(z) | (z <= 0)):
                    raise ServoInputError(f"{name} depths must be finite and > 0 (not yet estimated?): {z}")
        if self.lines_lt is not None and not np.all(np.isfinite(self.lines_lt)):
            raise ServoInputError(f"lambda_theta must be finite: {self.lines_lt}")


@dataclass
class DepthReport:
    """What an update did: which features got a new estimate and why the others did not."""

    updated_points: np.ndarray  # bool (n,)
    updated_lines: np.ndarray  # bool (m,)
    updated_lt: np.ndarray  # bool (m,)
    notes: list[str] = field(default_factory=list)


# ---- the paper's formulas (pure functions; rates are per step, i.e. already x T_c) ---------


def _rot_point(x, y, w):
    """Rotational part of the point rates, eq. (1) columns 4-6 (= L_xw w, eq. 23)."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    r = point_rows(x.ravel(), y.ravel(), 0.0)[:, :, 3:] @ np.asarray(w, float)
    return r[:, 0].reshape(x.shape), r[:, 1].reshape(x.shape)


def point_depth_eq30(x, y, dx, dy, v, w) -> np.ndarray:
    """Eq. (30) as printed: the mean of the x- and y-axis inversions of eq. (1).

    ``Z = 1/2 (x vz - vx)/(dx - rot_x) + 1/2 (y vz - vy)/(dy - rot_y)``; non-finite where a
    single axis carries no translational motion (e.g. pure y translation makes the x term 0/0).
    """
    rx, ry = _rot_point(x, y, w)
    with np.errstate(divide="ignore", invalid="ignore"):
        return 0.5 * (x * v[2] - v[0]) / (dx - rx) + 0.5 * (y * v[2] - v[1]) / (dy - ry)


def point_depth_lsq(x, y, dx, dy, v, w) -> np.ndarray:
    """Least-squares inversion of eq. (1) over both axes: ``Z = |a|^2 / (a . b)`` with
    ``a = (x vz - vx, y vz - vy)`` and ``b`` the measured rates minus their rotational part."""
    rx, ry = _rot_point(x, y, w)
    ax, ay = x * v[2] - v[0], y * v[2] - v[1]
    bx, by = dx - rx, dy - ry
    with np.errstate(divide="ignore", invalid="ignore"):
        return (ax * ax + ay * ay) / (ax * bx + ay * by)


def line_depth_eq31(rho, theta, drho, v, w) -> np.ndarray:
    """Eq. (31): foot-point depth from the rho row of (11),
    ``z0 = (rho vz - c vx - s vy) / (drho - (1+rho^2) s wx + (1+rho^2) c wy)``."""
    c, s = np.cos(theta), np.sin(theta)
    q = 1 + rho * rho
    with np.errstate(divide="ignore", invalid="ignore"):
        return (rho * v[2] - c * v[0] - s * v[1]) / (drho - q * s * w[0] + q * c * w[1])


def line_lambda_theta_rate(rho, theta, dtheta, v, w) -> np.ndarray:
    """Companion of eq. (31) from the theta row of corrected (11) (docs/errata.md#eq-31):
    ``lt = (dtheta + rho c wx + rho s wy + wz) / (c vx + s vy - rho vz)``."""
    c, s = np.cos(theta), np.sin(theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (dtheta + rho * c * w[0] + rho * s * w[1] + w[2]) / (c * v[0] + s * v[1] - rho * v[2])


# ---- estimators --------------------------------------------------------------------------


class DepthEstimator(ABC):
    """Holds the current depth estimate; :meth:`update` refines it after each executed step.

    ``prior``: a :class:`DepthEstimate` to start from (features never estimated keep it), or
    None (such features stay NaN and a law given them raises ``ServoInputError``).
    ``min_translation``: executed translations shorter than this (m) are not informative
    enough; every estimate is kept. ``depth_range``: estimates outside it are rejected.
    """

    def __init__(self, prior: DepthEstimate | None = None, min_translation: float = 2e-3, depth_range=(0.02, 20.0)):
        self.estimate = prior
        self.min_translation = float(min_translation)
        self.depth_range = depth_range

    def accept(self, z: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """The acceptance rule of a new depth estimate: ``ok`` (enough parallax) and finite
        inside ``depth_range``. One rule for every estimator and for ``sim.batch``."""
        lo, hi = self.depth_range
        return ok & np.isfinite(z) & (z > lo) & (z < hi)

    def _merge(self, features: FeatureSet, zp, okp, z0, okl, lt, oklt, report: DepthReport) -> DepthEstimate:
        old = self.estimate
        n, m = features.n_points, features.n_lines
        if old is None:
            old = DepthEstimate(np.full(n, np.nan), np.full(m, np.nan), np.full(m, np.nan))
        old_lt = old.lines_lt if old.lines_lt is not None else np.full(m, np.nan)
        okp, okl = self.accept(zp, okp), self.accept(z0, okl)
        oklt = oklt & np.isfinite(lt)
        z0, okl, lt, oklt = self.lines_from_points(features, zp, okp, z0, okl, lt, oklt, report.notes)
        report.updated_points, report.updated_lines, report.updated_lt = okp, okl, oklt
        for name, ok in (("point", okp), ("line z0", okl), ("line lambda_theta", oklt)):
            if not ok.all():
                report.notes.append(f"kept last {name} estimate for index {np.flatnonzero(~ok).tolist()}")
        zp, z0, lt = self.fill_missing(features, np.where(okp, zp, old.points), np.where(okl, z0, old.lines_z0), np.where(oklt, lt, old_lt), report.notes)
        self.estimate = DepthEstimate(zp, z0, lt)
        return self.estimate

    def fill_missing(self, features: FeatureSet, zp, z0, lt, notes: list[str]):
        """The merged estimate with every feature that has never had an estimate of its own
        (NaN) given one, each with a note saying where it came from; ``(zp, z0, lt)``.

        Why: a feature can lack parallax in the only motion seen so far. The axial active step
        (``sim.active``) has its epipole at the principal point, so a corner within ~150 px of
        the image centre at ~1 m, and the edges through it (small ``rho``: interpretation planes
        nearly containing the motion), move by less than ``min_parallax`` (seen: 2,000-trial
        wide envelope, seed 7, trial 0: corner 1 moved 3 px). A valid view must not stop the
        servo, so, in this order:

        1. a line through two estimated points: the 3-D line through them
           (:meth:`lines_from_points`);
        2. what is still missing: the nominal depth, the median of this view's estimated point
           and foot-point depths (``lambda_theta = 0``: fronto-parallel), as
           :meth:`DepthEstimate.constant` would.

        (A point without parallax cannot take its depth from a line through it: every line
        through the epipole has its interpretation planes through the baseline, no parallax
        either.)
        A later update with parallax replaces these as it replaces any estimate. With no estimate
        at all (no informative motion yet) nothing is filled: the law then refuses to step.
        """
        if np.isfinite(zp).all() and np.isfinite(z0).all() and np.isfinite(lt).all():
            return zp, z0, lt
        if not (np.isfinite(zp).any() or np.isfinite(z0).any()):
            return zp, z0, lt
        zp, z0, lt = zp.copy(), z0.copy(), lt.copy()
        if not (np.isfinite(z0).all() and np.isfinite(lt).all()):
            okp = np.isfinite(zp)
            z0, _, lt, _ = self.lines_from_points(features, zp, okp, z0, np.isfinite(z0), lt, np.isfinite(lt), notes)
        known = np.concatenate([zp[np.isfinite(zp)], z0[np.isfinite(z0)]])
        nominal = float(np.median(known))
        for name, z in (("point", zp), ("line", z0)):
            bad = np.flatnonzero(~np.isfinite(z))
            if len(bad):
                z[bad] = nominal
                notes.append(f"{name} {bad.tolist()}: never estimated; nominal depth {nominal:.4g} m (median of the estimated)")
        bad = np.flatnonzero(~np.isfinite(lt))
        if len(bad):
            lt[bad] = 0.0
            notes.append(f"line {bad.tolist()}: never estimated; lambda_theta 0 (fronto-parallel)")
        return zp, z0, lt

    def lines_from_points(self, features: FeatureSet, zp, okp, z0, okl, lt, oklt, notes: list[str]):
        """A line that got no estimate of its own this step (e.g. an edge parallel to the
        motion: no parallax in its interpretation planes) but passes through two points that
        did is the 3-D line through those two points: its ``z0`` and ``lambda_theta`` follow
        exactly (for a rectangle, every edge joins two corners)."""
        if okl.all() and oklt.all():
            return z0, okl, lt, oklt
        z0, lt, okl, oklt = z0.copy(), lt.copy(), okl.copy(), oklt.copy()
        rho, theta = features.lines.T
        c, s = np.cos(theta), np.sin(theta)
        x, y = features.points.T
        on = np.abs(x[None, :] * c[:, None] + y[None, :] * s[:, None] - rho[:, None]) < 1e-9  # (m, n): point on line
        for j in np.flatnonzero(~(okl & oklt)):
            idx = np.flatnonzero(on[j] & okp)
            if len(idx) < 2:
                continue
            a, b = idx[0], idx[-1]
            Pa = zp[a] * np.array([x[a], y[a], 1.0])
            Pb = zp[b] * np.array([x[b], y[b], 1.0])
            (za,), (la,) = line_depths(features.lines[j : j + 1], Pa[None], ((Pb - Pa) / np.linalg.norm(Pb - Pa))[None])
            if not (self.accept(np.array([za]), np.array([True]))[0] and np.isfinite(la)):
                continue
            if not okl[j]:
                z0[j], okl[j] = za, True
            if not oklt[j]:
                lt[j], oklt[j] = la, True
            notes.append(f"line {j}: depth from its points {a} and {b} (no parallax of its own)")
        return z0, okl, lt, oklt

    def update(self, before: FeatureSet, after: FeatureSet, motion: SE3 | np.ndarray) -> DepthReport:
        """Refine the estimate from the features before and after an executed ``motion``
        (pose of the camera after the step in the frame before it: an ``SE3`` or its 4 x 4
        matrix, as the loops give it)."""
        try:
            before.check_matches(after)
        except ValueError as e:
            raise ServoInputError(str(e)) from None
        return self._observe(before, after, pose_matrix(motion))

    def _uninformative(self, features: FeatureSet, baseline: float) -> DepthReport:
        n, m = features.n_points, features.n_lines
        msg = f"baseline {1e3 * baseline:.2f} mm < {1e3 * self.min_translation:.2f} mm: kept every estimate"
        return DepthReport(np.zeros(n, bool), np.zeros(m, bool), np.zeros(m, bool), [msg])

    @abstractmethod
    def _observe(self, before: FeatureSet, after: FeatureSet, motion: np.ndarray) -> DepthReport:
        """The update from ``motion``, the executed motion's 4 x 4 matrix."""


class DifferentialDepthEstimator(DepthEstimator):
    """The paper's estimator, eqs. (30)-(31) (+ lambda_theta), from one step.

    Features' coordinates in the formulas are those *after* the step (the depths are wanted
    there); the rates are the differences over the step. The error is first order in the
    step size (see ``docs/depth.md``). ``min_parallax``: a feature whose translational image
    change is below this (normalized units) keeps its estimate.
    """

    def __init__(self, prior=None, point_formula: str = "lsq", min_parallax: float = 1e-3, **kw):
        super().__init__(prior, **kw)
        if point_formula not in ("lsq", "eq30"):
            raise ValueError("point_formula must be 'lsq' or 'eq30'")
        self.point_formula = point_formula
        self.min_parallax = float(min_parallax)

    def _observe(self, before, after, motion):
        baseline = float(np.linalg.norm(motion[:3, 3]))
        if baseline < self.min_translation:
            return self._uninformative(after, baseline)
        tw = SE3(motion, check=False).log(twist=True)  # constant body twist over the step (rates x T_c)
        v, w = tw[:3], tw[3:]
        x, y = after.points.T
        dx, dy = (after.points - before.points).T
        f = point_depth_lsq if self.point_formula == "lsq" else point_depth_eq30
        zp = f(x, y, dx, dy, v, w)
        rx, ry = _rot_point(x, y, w)
        okp = np.hypot(dx - rx, dy - ry) > self.min_parallax
        rho, theta = after.lines.T
        drho, dth = line_difference(after.lines, before.lines)  # a line may cross the image centre
        z0 = line_depth_eq31(rho, theta, drho, v, w)
        c, s = np.cos(theta), np.sin(theta)
        q = 1 + rho * rho
        okl = np.abs(drho - q * s * w[0] + q * c * w[1]) > self.min_parallax
        lt = line_lambda_theta_rate(rho, theta, dth, v, w)
        oklt = np.abs(c * v[0] + s * v[1] - rho * v[2]) > self.min_translation
        report = DepthReport(None, None, None)
        self._merge(after, zp, okp, z0, okl, lt, oklt, report)
        return report


class TriangulationDepthEstimator(DepthEstimator):
    """Least-squares triangulation over the current view and up to ``window`` previous views.

    Points: the 3-D point closest (in squared perpendicular distance) to every view's ray.
    Lines: the 3-D line closest to every view's interpretation plane (direction = least
    singular vector of the stacked plane normals; a point on it from the rank-2 least-squares
    solution). From the line in the current frame come ``z0`` (depth where it meets the ray of
    the foot point) and ``lambda_theta`` (slope of 1/Z along the image line). A feature whose
    rays (planes) are closer than ``min_parallax`` rad in angle keeps its estimate.
    """

    def __init__(self, prior=None, window: int = 4, min_parallax: float = 2e-3, **kw):
        super().__init__(prior, **kw)
        if window < 1:
            raise ValueError("window must be >= 1")
        self.window = int(window)
        self.min_parallax = float(min_parallax)
        # The window as stacked arrays (one numpy call per step, whatever the window size):
        # for each earlier view, its pose in the current frame (R (W, 3, 3), t (W, 3)), its unit
        # point rays (W, n, 3) and unit interpretation-plane normals (W, m, 3), in its own frame;
        # the first ``_count`` entries are in use, oldest first.
        self._R = self._t = self._rays = self._normals = None
        self._count = 0

    #: ``"auto"``: the compiled update (``kernels.triangulation_update``) when numba is
    #: installed; ``"kernel"``: it even as plain Python; ``"reference"``: the NumPy/SVD code.
    #: Same estimates to rounding (``tests/test_depth.py``).
    engine: str = "auto"

    def _window(self, n: int, m: int) -> None:
        if self._rays is None or self._rays.shape[1:] != (n, 3) or self._normals.shape[1:] != (m, 3):
            W = self.window
            self._R, self._t = np.zeros((W, 3, 3)), np.zeros((W, 3))
            self._rays, self._normals = np.zeros((W, n, 3)), np.zeros((W, m, 3))
            self._count = 0

    @staticmethod
    def _unit_rays(f: FeatureSet) -> np.ndarray:
        m = np.column_stack([f.points, np.ones(f.n_points)])
        return m / np.sqrt(np.einsum("ij,ij->i", m, m))[:, None]

    @staticmethod
    def _unit_normals(f: FeatureSet) -> np.ndarray:
        """Normals of the interpretation planes ``c X + s Y - rho Z = 0`` (through the optical centre)."""
        rho, theta = f.lines.T
        n = np.column_stack([np.cos(theta), np.sin(theta), -rho])
        return n / np.sqrt(np.einsum("ij,ij->i", n, n))[:, None]

    def _observe(self, before, after, motion):
        self._window(after.n_points, after.n_lines)
        Rm, tm = motion[:3, :3], motion[:3, 3]
        if kernels.use_kernel(self.engine):
            n, m = after.n_points, after.n_lines
            zp, okp, z0, lt, okl = np.empty(n), np.empty(n, bool), np.empty(m), np.empty(m), np.empty(m, bool)
            self._count, status, baseline = kernels.triangulation_update(
                self._R, self._t, self._rays, self._normals, self._count, before.points, before.lines, after.points, after.lines,
                np.ascontiguousarray(Rm), np.ascontiguousarray(tm), self.min_translation, self.min_parallax, zp, okp, z0, lt, okl,
            )  # fmt: skip
            if status == kernels.T_UNINFORMATIVE:
                return self._uninformative(after, baseline)
        else:
            baseline = self._slide(before, Rm, tm)
            if baseline < self.min_translation:
                return self._uninformative(after, baseline)
            zp, okp = self._points(after)
            z0, lt, okl = self._lines(after)
        report = DepthReport(None, None, None)
        self._merge(after, zp, okp, z0, okl, lt, okl.copy(), report)
        return report

    def _slide(self, before: FeatureSet, Rm: np.ndarray, tm: np.ndarray) -> float:
        """Re-express the window in the new frame (``T_v <- motion^-1 T_v``), add the previous
        view, return the longest baseline."""
        c = self._count
        self._R[:c] = np.einsum("ji,vjk->vik", Rm, self._R[:c])
        self._t[:c] = (self._t[:c] - tm) @ Rm
        # A view joins the window only if it adds baseline: near convergence the camera barely
        # moves, and the older, well-separated views are what keeps the depth observable.
        if c == 0 or np.linalg.norm(tm) >= self.min_translation:
            if c == self.window:  # drop the oldest
                for a in (self._R, self._t, self._rays, self._normals):
                    a[:-1] = a[1:].copy()
                c -= 1
            self._R[c], self._t[c] = Rm.T, -tm @ Rm
            self._rays[c], self._normals[c] = self._unit_rays(before), self._unit_normals(before)
            self._count = c = c + 1
        return float(np.sqrt(np.einsum("vi,vi->v", self._t[:c], self._t[:c])).max())

    def _points(self, cur: FeatureSet):
        """The point closest to every view's ray: ``sum_v (I - d d^T) X = sum_v (I - d d^T) c_v``."""
        c = self._count
        d0 = self._unit_rays(cur)  # current view: centre at the origin
        D = np.einsum("vij,vnj->vni", self._R[:c], self._rays[:c])  # earlier rays in the current frame
        D = np.concatenate([d0[None], D])  # (V + 1, n, 3)
        P = np.eye(3) - D[..., :, None] * D[..., None, :]  # projectors orthogonal to each ray
        A = P.sum(axis=0)
        b = np.einsum("vnij,vj->ni", P[1:], self._t[:c])
        X = np.linalg.solve(A, b[..., None])[..., 0]
        parallax = np.sqrt(np.einsum("vni,vni->vn", c := cross(d0[None], D[1:]), c)).max(axis=0)
        return X[:, 2], parallax > self.min_parallax

    def _lines(self, cur: FeatureSet):
        """The line closest to every view's interpretation plane ``n . X = n . c_v``."""
        m, c = cur.n_lines, self._count
        Nv = np.einsum("vij,vmj->vmi", self._R[:c], self._normals[:c])  # earlier normals in the current frame
        N = np.concatenate([self._unit_normals(cur)[None], Nv]).transpose(1, 0, 2)  # (m, V + 1, 3)
        d = np.concatenate([np.zeros((1, m)), np.einsum("vmi,vi->vm", Nv, self._t[:c])]).T  # (m, V + 1)
        U, s, Vt = np.linalg.svd(N, full_matrices=False)  # (m, V+1, k), (m, k), (m, k, 3), k = min(V+1, 3)
        # line direction: orthogonal to every normal (with two views, the cross of the two rows)
        u = Vt[:, 2, :] if Vt.shape[1] == 3 else cross(Vt[:, 0, :], Vt[:, 1, :])
        # point on the line: least squares N X = d restricted to the two well-determined directions
        with np.errstate(divide="ignore", invalid="ignore"):  # coincident planes: caught by `ok` below
            Ub = np.einsum("mvk,mv->mk", U[:, :, :2], d) / s[:, :2]
        X = np.einsum("mk,mkj->mj", Ub, Vt[:, :2, :])
        z0, lt = line_depths(cur.lines, X, u)
        ok = s[:, 1] > self.min_parallax  # the planes must not all coincide
        return z0, lt, ok


class ScaledDepthEstimator:
    """Wraps an estimator so that every depth the servo law gets is ``scale`` times its estimate
    (``lambda_theta``, a slope of 1/Z, is divided by it): a systematic depth error for robustness
    studies, from the first servo step on. ``update`` goes to the wrapped estimator unchanged, and
    the loop's prediction gate uses the wrapped estimator's own depths (``inner``)."""

    def __init__(self, inner: DepthEstimator, scale: float):
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError("ScaledDepthEstimator: scale must be finite and > 0")
        self.inner, self.scale = inner, float(scale)

    @property
    def estimate(self) -> DepthEstimate | None:
        e = self.inner.estimate
        if e is None:
            return None
        k = self.scale
        return DepthEstimate(e.points * k, e.lines_z0 * k, None if e.lines_lt is None else e.lines_lt / k)

    def update(self, before: FeatureSet, after: FeatureSet, motion: SE3 | np.ndarray) -> DepthReport:
        return matrix_update(self.inner)(before, after, pose_matrix(motion))


def matrix_update(estimator):
    """``update(before, after, motion (4 x 4))`` for the loops: this module's estimators take
    the matrix; one whose ``update`` is redefined elsewhere is given an ``SE3``, as the
    :class:`DepthEstimator` protocol has always given it."""
    if type(estimator).update in (DepthEstimator.update, ScaledDepthEstimator.update):
        return estimator.update
    return lambda before, after, motion: estimator.update(before, after, SE3(motion, check=False))
