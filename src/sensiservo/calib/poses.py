"""Pose files: robot flange poses in the base frame (or pattern poses in the camera frame), one
view per row, as CSV. Two layouts, told apart by the header::

    # lines starting with '#' are comments; the 'image' column is optional
    image,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg
    view_00.png,700.0,550.2,310.4,-88.1,1.5,-2.0

    image,m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33
    view_00.png,1,0,0,700.0,0,0,1,550.2,0,-1,0,310.4,0,0,0,1

``x_mm .. z_mm``: the translation in mm; ``rx_deg .. rz_deg``: the rotation *vector* (axis times
angle) in degrees -- the project's ``mm_deg`` convention, not Euler angles; ``m00 .. m33``: the
4 x 4 homogeneous matrix row by row, its translation (m03, m13, m23) in mm. Without an
``image`` column the rows pair with the images of the folder sorted by name.

>>> import io
>>> rows = read_poses(io.StringIO("x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg\\n100,0,0,0,0,90\\n"))
>>> rows[0].name, rows[0].T.t.tolist(), round(float(rows[0].T.rpy('deg')[2]), 6)
(None, [0.1, 0.0, 0.0], 90.0)
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation
from spatialmath import SE3

from .errors import CalibrationError

__all__ = ["PoseFileError", "PoseRow", "read_poses", "write_poses", "MM_DEG_COLUMNS", "MATRIX_COLUMNS"]

MM_DEG_COLUMNS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
MATRIX_COLUMNS = tuple(f"m{i}{j}" for i in range(4) for j in range(4))
_ORTHO_TOL = 1e-4  # |R^T R - I| allowed in a matrix row (six printed decimals are enough)


class PoseFileError(CalibrationError):
    """A pose file that cannot be read; the message names the file, the line and the fix."""


class PoseRow(NamedTuple):
    name: str | None  # the image file name (None without an 'image' column)
    T: SE3  # SI units


def _pose_mm_deg(v: np.ndarray) -> SE3:
    return SE3.Rt(SE3.EulerVec(np.radians(v[3:])).R, v[:3] * 1e-3)


def _pose_matrix(v: np.ndarray, where: str) -> SE3:
    M = v.reshape(4, 4)
    if np.abs(M[3] - [0, 0, 0, 1]).max() > 1e-9:
        raise PoseFileError(f"{where}: the last matrix row (m30..m33) must be 0, 0, 0, 1; got {M[3].tolist()}")
    R = M[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > _ORTHO_TOL or np.linalg.det(R) <= 0:
        raise PoseFileError(f"{where}: m00..m22 is not a rotation matrix (|R^T R - I| = {err:.2g}, det = {np.linalg.det(R):.4f}); give at least 6 decimals")
    U, _, Vt = np.linalg.svd(R)  # the nearest rotation: printed decimals leave R slightly off
    return SE3.Rt(U @ Vt, M[:3, 3] * 1e-3)


def read_poses(source, min_rows: int = 1) -> list[PoseRow]:
    """Read and validate a pose CSV (a path or a text stream); :class:`PoseFileError` on a bad
    header, a non-numeric or non-finite value, a wrong column count, a matrix that is not a
    rigid transform, a repeated image name, or fewer than ``min_rows`` rows."""
    name = str(source) if isinstance(source, (str, Path)) else "poses"
    try:
        text = Path(source).read_text() if isinstance(source, (str, Path)) else source.read()
    except FileNotFoundError:
        raise PoseFileError(f"pose file not found: {name}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise PoseFileError(f"{name}: cannot read it as text ({e})") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise PoseFileError(f"{name}: no header and no rows; expected a header {','.join(('image',) + MM_DEG_COLUMNS)}")
    header = [h.strip().lower() for h in next(csv.reader([lines[0][1]]))]
    has_image = bool(header) and header[0] == "image"
    cols = tuple(header[1:] if has_image else header)
    if cols == MM_DEG_COLUMNS:
        make = lambda v, where: _pose_mm_deg(v)  # noqa: E731
    elif cols == MATRIX_COLUMNS:
        make = _pose_matrix
    else:
        raise PoseFileError(
            f"{name}, line {lines[0][0]}: unknown header {','.join(header)!r}; expected [image,]{','.join(MM_DEG_COLUMNS)} "
            f"(mm, rotation vector in degrees) or [image,]m00,...,m33 (a 4 x 4 matrix row by row, translation in mm)"
        )
    rows, seen = [], set()
    for lineno, ln in lines[1:]:
        where = f"{name}, line {lineno}"
        cells = [c.strip() for c in next(csv.reader([ln]))]
        if len(cells) != len(header):
            raise PoseFileError(f"{where}: {len(cells)} values, the header has {len(header)}")
        img = cells[0] if has_image else None
        if has_image:
            if not img:
                raise PoseFileError(f"{where}: empty image name")
            if img in seen:
                raise PoseFileError(f"{where}: image {img!r} appears twice")
            seen.add(img)
        try:
            v = np.array([float(c) for c in (cells[1:] if has_image else cells)], dtype=float)
        except ValueError:
            raise PoseFileError(f"{where}: a value is not a number: {ln.strip()!r}") from None
        if not np.all(np.isfinite(v)):
            raise PoseFileError(f"{where}: a value is not finite: {ln.strip()!r}")
        rows.append(PoseRow(img, make(v, where)))
    if len(rows) < min_rows:
        raise PoseFileError(f"{name}: {len(rows)} pose row(s); need at least {min_rows}")
    return rows


def write_poses(path, rows: list[PoseRow], comment: str = "") -> None:
    """Write ``rows`` in the ``mm_deg`` layout (with an ``image`` column when every row has a name)."""
    buf = io.StringIO()
    for ln in comment.splitlines():
        buf.write(f"# {ln}\n")
    named = all(r.name for r in rows)
    w = csv.writer(buf, lineterminator="\n")
    w.writerow((("image",) if named else ()) + MM_DEG_COLUMNS)
    for r in rows:
        v = np.concatenate([r.T.t * 1e3, np.degrees(Rotation.from_matrix(r.T.R).as_rotvec())])
        w.writerow(((r.name,) if named else ()) + tuple(f"{x:.6f}" for x in v))
    Path(path).write_text(buf.getvalue())
