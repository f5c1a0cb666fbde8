"""The rows of a results file as typed columns (numpy arrays): what the summary, the domain map,
the figures and the report read, in about 90 bytes a row (86 MB for 10^6 rows), not a dict per
row (about 4 KB).

:class:`Columns` holds ``trial`` and ``method`` (a code into ``methods``) of every row and the
columns :data:`STAT_FIELDS` (those the statistics and figures use), each as values and a
``present`` mask (False where the file's field is empty: the outcome of a run that raised).
``results.read_columns`` reads them from ``results.csv`` in bounded chunks; for code that holds
typed row dicts (:func:`~.rows.parse_row`), :meth:`Columns.from_rows` gives the same columns,
so the statistics have one code path.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .rows import _TYPES, CSV_FIELDS, parse_row

__all__ = ["STAT_FIELDS", "Columns", "as_columns", "column_dtype", "read_lines"]

# what stats.method_stats, studies.domain_cells and report.campaign's figures read
STAT_FIELDS = ("status", "converged", "steps", "final_pos_err_mm", "final_rot_err_deg", "features_lost", "monitor_steps", "offset_pos_mm", "offset_rot_deg")


def column_dtype(name: str) -> np.dtype:
    """The array type of a typed column: int64, float64, bool; a string column's values are
    held as they are (object), except ``status``, held as ``status == "ok"``."""
    kind = _TYPES[name]
    if name == "status":
        return np.dtype(bool)
    return np.dtype({int: np.int64, float: np.float64, bool: bool, str: object}[kind])


@dataclass(frozen=True)
class Columns:
    """Rows as columns (see the module). ``offset``/``length``: each row's line in ``path`` (bytes),
    to read back whole rows (:meth:`rows`); None for columns built from dicts."""

    methods: tuple[str, ...]
    trial: np.ndarray  # int64
    method: np.ndarray  # int16, index into methods
    values: dict[str, np.ndarray]
    present: dict[str, np.ndarray]
    path: Path | None = None
    offset: np.ndarray | None = None
    length: np.ndarray | None = None
    _rows: list[dict] | None = field(default=None, repr=False)  # from_rows: the dicts themselves

    def __len__(self) -> int:
        return len(self.trial)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]

    def truth(self, name: str) -> np.ndarray:
        """A boolean column as a row dict's truth value: False where it is empty (None)."""
        return self.values[name] & self.present[name]

    def take(self, sel) -> "Columns":
        """The rows ``sel`` (a boolean mask or indices), in that order."""
        cut = lambda a: None if a is None else a[sel]  # noqa: E731
        rows = None if self._rows is None else [self._rows[i] for i in np.arange(len(self))[sel]]
        return Columns(self.methods, self.trial[sel], self.method[sel], {k: v[sel] for k, v in self.values.items()},
                       {k: v[sel] for k, v in self.present.items()}, self.path, cut(self.offset), cut(self.length), rows)  # fmt: skip

    def of_method(self, m: str) -> "Columns":
        """The rows of method ``m`` (none if it is not one of :attr:`methods`)."""
        return self.take(self.method == self.methods.index(m) if m in self.methods else np.zeros(len(self), bool))

    def n_trials(self) -> int:
        """Distinct trial indices among the rows."""
        return len(np.unique(self.trial))

    def rows(self, idx: Sequence[int] | np.ndarray) -> list[dict]:
        """The whole typed rows (:func:`~.rows.parse_row`) at positions ``idx``, read from the file
        line by line (only those: a bounded selection such as the failures' first rows)."""
        if self._rows is not None:
            return [self._rows[int(i)] for i in idx]
        idx = np.asarray(idx, np.int64)
        return read_lines(self.path, self.offset[idx], self.length[idx])

    @classmethod
    def from_rows(cls, rows: list[dict], methods: Iterable[str] | None = None, fields: Sequence[str] = STAT_FIELDS) -> "Columns":
        """The columns of typed row dicts (``methods``: the codes' order; default, first seen)."""
        methods = tuple(methods) if methods is not None else tuple(dict.fromkeys(r["method"] for r in rows))
        code = {m: i for i, m in enumerate(methods)}
        values, present = {}, {}
        for k in fields:
            col = [r[k] for r in rows]
            present[k] = np.array([v is not None for v in col], bool)
            dt = column_dtype(k)
            if k == "status":
                values[k] = np.array([v == "ok" for v in col], bool)
            elif dt == object:
                values[k] = np.array(["" if v is None else v for v in col], object)
            else:
                fill = {np.dtype(np.int64): 0, np.dtype(np.float64): np.nan, np.dtype(bool): False}[dt]
                values[k] = np.array([fill if v is None else v for v in col], dt)
        trial = np.array([r["trial"] for r in rows], np.int64)
        method = np.array([code.get(r["method"], -1) for r in rows], np.int16)
        return cls(methods, trial, method, values, present, _rows=list(rows))


def read_lines(path: Path, offset: np.ndarray, length: np.ndarray) -> list[dict]:
    """The typed rows of the lines at byte ``offset`` (``length`` bytes each) of ``path``, lines
    that the reading of the file found whole and typed (``results.read_columns``)."""
    out = []
    with Path(path).open("rb") as f:
        enc = _encoding(path)
        for o, n in zip(offset.tolist(), length.tolist()):
            f.seek(o)
            (fields,) = csv.reader([f.read(n).decode(enc)])
            out.append(parse_row(dict(zip(CSV_FIELDS, fields))))
    return out


def _encoding(path: Path) -> str:
    """The codec a text-mode ``open`` of ``path`` uses (the writers open it so)."""
    with Path(path).open(newline="") as f:
        return f.encoding


def as_columns(rows, methods=None) -> Columns:
    """``rows`` as :class:`Columns` (they may already be)."""
    return rows if isinstance(rows, Columns) else Columns.from_rows(list(rows), methods)
