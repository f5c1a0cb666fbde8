"""The results folder: ``campaign.json`` (the configuration) and ``results.csv`` (one row per
trial x method, :data:`~.rows.CSV_FIELDS`), appended as trials finish, resumed after an
interruption, rewritten sorted when the campaign completes.

The file is read in chunks into arrays (:func:`_scan`), never a dict per row: what a resume
keeps (:func:`open_campaign`), the sorted file (:func:`finalize`) and the columns the summary
reads (:func:`read_columns`) follow one set of rules, so a 10^6-trial campaign resumes and
finishes in bounded memory (docs/campaigns.md, "The end of a campaign, in columns")."""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from dataclasses import replace as dc_replace
from pathlib import Path

import numpy as np

from ..._jit import JIT, jit
from .columns import STAT_FIELDS, Columns, column_dtype
from .config import CampaignConfig, CampaignError
from .rows import _TYPES, CSV_FIELDS, format_value

__all__ = ["CONFIG_FILE", "RESULTS_FILE", "read_results", "read_columns", "write_rows", "load_config", "open_campaign", "finalize"]

CONFIG_FILE, RESULTS_FILE = "campaign.json", "results.csv"


CHUNK_CHARS = 1 << 20  # characters read at a time (about 2,300 rows): the reading's extra memory


def _header(f, path: Path) -> int:
    """Read the header line of an open results file; its length in bytes. :class:`CampaignError`
    if it is not :data:`CSV_FIELDS`."""
    line = f.readline()
    if tuple(next(csv.reader([line]), ())) != CSV_FIELDS:
        raise CampaignError(f"{path} is not a sensiservo campaign results file (unexpected columns)")
    return len(line.encode(f.encoding))


def _chunks(f) -> Iterator[tuple[list[str | None], np.ndarray, str | None]]:
    """The rest of an open results file (text mode, ``newline=""``) in chunks of lines:
    ``(lines, bytes, plain)`` -- each line without its newline, or None for a piece of the file
    that a text-mode iteration reads as a line but that does not end in a newline (a lone
    ``"\r"`` ends one); each piece's length in bytes; ``plain``: the chunk's text if it has no
    quote and no ``"\r"``, else None. A last line without its newline (the tail of a write a
    SIGKILL cut short) is not a row, even if its fields happen to parse (a number cut in the last
    column still does), and is not returned."""
    carry = ""
    while block := f.read(CHUNK_CHARS):
        text = carry + block
        cut = text.rfind("\n") + 1
        text, carry = text[:cut], text[cut:]
        if not text:
            continue
        if "\r" in text:  # (never written: rows.error_text removes it) what iteration would do
            pieces = list(io.StringIO(text, newline=""))
            lines = [p[:-1] if p.endswith("\n") else None for p in pieces]
            yield lines, np.array([len(p.encode(f.encoding)) for p in pieces], np.int64), None
            continue
        lines = text[:-1].split("\n")
        if text.isascii():
            nbytes = np.fromiter(map(len, lines), np.int64, len(lines)) + 1
        else:
            nbytes = np.fromiter((len(line.encode(f.encoding)) for line in lines), np.int64, len(lines)) + 1
        yield lines, nbytes, (text if '"' not in text else None)


_NF = len(CSV_FIELDS)


def _split(lines: list[str | None], plain: str | None) -> tuple[np.ndarray, list[str]]:
    """``(shaped, flat)``: which lines have every field, and their fields one after the other
    (field ``j`` of the ``k``-th shaped line at ``k * _NF + j``). Each line is parsed on its own
    (no field holds a newline: rows.error_text removes them), so an unclosed quote cannot
    swallow the next rows."""
    if plain is not None:  # no quoting: a line's fields are its comma-separated parts
        counts = np.fromiter(map(str.count, lines, itertools.repeat(",")), np.int64, len(lines))
        shaped = counts == _NF - 1
        good = lines if shaped.all() else itertools.compress(lines, shaped)
        return shaped, ",".join(good).split(",")
    shaped, flat = np.zeros(len(lines), bool), []
    for i, line in enumerate(lines):
        if line is None:
            continue
        if '"' in line or "\r" in line:
            try:
                fields = next(csv.reader([line + "\n"]), [])
            except csv.Error:
                continue
        else:
            fields = line.split(",")
        if len(fields) == _NF:
            shaped[i] = True
            flat += fields
    return shaped, flat


_KIND = np.array([0 if _TYPES[k] in (str, bool) else 1 if _TYPES[k] is int else 2 for k in CSV_FIELDS], np.int8)


@jit
def _digits(buf, i, e):
    """The end of the run of ASCII digits at ``buf[i:e]``; -1 if there is none."""
    d = i
    while i < e and 48 <= buf[i] <= 57:
        i += 1
    return i if i > d else -1


@jit
def _plain_number(buf, p, e, is_float):
    """``buf[p:e]`` is empty or a number as ``repr``/``str`` write them (``-?D+``; a float also
    ``-?D+[.D+][e[+-]D+]``, ``inf``, ``-inf``, ``nan``): a subset of what ``int()``/``float()`` accept."""
    if p == e:
        return True
    i = p + 1 if buf[p] == 45 else p  # "-"
    if is_float and e - i == 3:
        if buf[i] == 105 and buf[i + 1] == 110 and buf[i + 2] == 102:  # "inf"
            return True
        if i == p and buf[i] == 110 and buf[i + 1] == 97 and buf[i + 2] == 110:  # "nan"
            return True
    i = _digits(buf, i, e)
    if i < 0 or not is_float:
        return i == e
    if i < e and buf[i] == 46:  # "."
        i = _digits(buf, i + 1, e)
        if i < 0:
            return False
    if i < e and buf[i] == 101:  # "e"
        i += 1
        if i < e and (buf[i] == 43 or buf[i] == 45):
            i += 1
        i = _digits(buf, i, e)
    return i == e


@jit
def _plain_lines(buf, kind, out):
    """Per line of ``buf`` (the bytes of a chunk without quotes, each line ending in ``"\n"``):
    True if it has ``len(kind)`` comma-separated fields and each number field (``kind`` 1: int,
    2: float) is :func:`_plain_number` -- a line that ``parse_row`` types, for sure. False: not
    known (the exact test decides)."""
    nf = len(kind)
    line, f, p, ok = 0, 0, 0, True
    for i in range(len(buf)):
        c = buf[i]
        if c != 44 and c != 10:
            continue
        if f < nf and kind[f] > 0 and ok:
            ok = _plain_number(buf, p, i, kind[f] == 2)
        p = i + 1
        if c == 44:
            f += 1
        else:
            out[line] = ok and f == nf - 1
            line += 1
            f, ok = 0, True


def _typed(kind: type, col: list[str], keep: bool):
    """``(values, present, bad)`` of a column's strings as :func:`~.rows.parse_row` types them
    (``""``: absent; ``bad``: does not parse); ``keep`` False: only ``bad``."""
    n = len(col)
    if kind is bool:  # (never bad: "True" or not)
        return np.fromiter(map("True".__eq__, col), bool, n), np.fromiter(map(bool, col), bool, n), None
    dt = np.int64 if kind is int else np.float64
    try:  # (numpy parses a str as int() / float() do)
        vals = np.array(col, dt)
        return (vals if keep else None), None, None
    except (ValueError, OverflowError):
        pass
    vals, present, bad = np.zeros(n, dt), np.ones(n, bool), np.zeros(n, bool)
    for i, v in enumerate(col):
        if v == "":
            present[i] = False
            continue
        try:
            vals[i] = kind(v)  # an int beyond int64 does not fit: not a row here
        except (ValueError, OverflowError):
            bad[i] = True
    return vals, present, bad


@dataclass
class _Scan:
    """Every line of a results file after its header, typed: ``valid`` (whole, every field
    typed), ``trial``, ``method`` (code into ``methods``, -1 if not one of them), the line's
    byte ``offset`` and ``length``, and the ``values``/``present`` of the columns asked for."""

    methods: tuple[str, ...]
    valid: np.ndarray
    trial: np.ndarray
    method: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    values: dict[str, np.ndarray]
    present: dict[str, np.ndarray]


def _scan(path: Path, methods: Iterable[str] | None, fields: Iterable[str]) -> _Scan:
    """Read ``path`` chunk by chunk (:data:`CHUNK_CHARS`) into a :class:`_Scan`: arrays of one
    entry per line, nothing per row beyond them. ``methods`` None: every method in the file,
    coded in the order of first appearance."""
    fields = [k for k in CSV_FIELDS if k in set(fields) and k not in ("trial", "method")]
    with path.open("rb") as fb:  # an upper bound of the lines, to fill arrays in place
        n = sum(b.count(b"\n") + b.count(b"\r") for b in iter(lambda: fb.read(1 << 24), b""))
    code = {m: i for i, m in enumerate(methods)} if methods is not None else {}
    grow = methods is None
    s = _Scan(
        tuple(code), np.zeros(n, bool), np.zeros(n, np.int64), np.full(n, -1, np.int16), np.zeros(n, np.int64), np.zeros(n, np.int64),
        {k: np.zeros(n, column_dtype(k)) for k in fields}, {k: np.ones(n, bool) for k in fields},
    )  # fmt: skip
    with path.open(newline="") as f:
        pos, off = 0, _header(f, path)
        for lines, nbytes, plain in _chunks(f):
            k = len(lines)
            s.offset[pos : pos + k] = off + np.cumsum(nbytes) - nbytes
            s.length[pos : pos + k] = nbytes
            off += int(nbytes.sum())
            shaped, flat = _split(lines, plain)
            at = pos + np.flatnonzero(shaped)
            bad = np.zeros(len(at), bool)
            # the columns only checked (not kept): only where the compiled test cannot tell
            unsure = None
            if JIT and plain is not None:
                known = np.zeros(k, bool)
                _plain_lines(np.frombuffer(plain.encode(f.encoding), np.uint8), _KIND, known)
                unsure = np.flatnonzero(~known[shaped])
            for j, name in enumerate(CSV_FIELDS):
                col, kind = flat[j::_NF], _TYPES[name]
                if name == "method":
                    if grow:
                        for m in dict.fromkeys(col):
                            code.setdefault(m, len(code))
                    s.method[at] = [code.get(m, -1) for m in col]
                elif name == "status" and name in s.values:
                    s.values[name][at] = np.fromiter(map("ok".__eq__, col), bool, len(col))
                elif kind is str:
                    if name in s.values:
                        s.values[name][at] = col
                elif kind is bool and name not in s.values:
                    continue  # (never bad)
                elif name not in s.values and name != "trial" and unsure is not None:
                    if len(unsure):
                        _, _, b = _typed(kind, [col[i] for i in unsure], False)
                        if b is not None:
                            bad[unsure] |= b
                else:
                    vals, present, b = _typed(kind, col, name in s.values or name == "trial")
                    if b is not None:
                        bad |= b
                    if name == "trial":
                        if present is not None:
                            bad |= ~present  # (a row without its trial index is no row)
                        s.trial[at] = vals
                    elif name in s.values:
                        s.values[name][at] = vals
                        if present is not None:
                            s.present[name][at] = present
            s.valid[at] = ~bad
            pos += k
    s.methods = tuple(code)
    cut = slice(0, pos)
    for a in ("valid", "trial", "method", "offset", "length"):
        setattr(s, a, getattr(s, a)[cut])
    s.values = {k: v[cut] for k, v in s.values.items()}
    s.present = {k: v[cut] for k, v in s.present.items()}
    return s


def _first_rows(s: _Scan, sel: np.ndarray) -> np.ndarray:
    """The lines ``sel`` (valid ones of known methods), each the first of its (trial, method) in
    the file, sorted by trial and method."""
    idx = np.flatnonzero(sel)
    o = np.lexsort((idx, s.method[idx], s.trial[idx]))  # by trial, method, then place in the file
    idx = idx[o]
    t, m = s.trial[idx], s.method[idx]
    first = np.ones(len(idx), bool)
    first[1:] = (t[1:] != t[:-1]) | (m[1:] != m[:-1])
    return idx[first]


def _per_trial(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of a sorted array of trial indices: the start of each trial's run and its length."""
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]]) if len(t) else np.zeros(0, np.int64)
    return starts, np.diff(np.r_[starts, len(t)])


def read_columns(path: Path, methods: Iterable[str] | None = None, fields: Iterable[str] = STAT_FIELDS) -> Columns:
    """The rows of ``results.csv`` as :class:`~.columns.Columns` (``fields``: the columns besides
    trial and method), complete trials only (every one of ``methods``), sorted by trial and
    method order; a torn last line (a killed writer), a line that does not parse and duplicates
    (after the first row of a trial and method) are dropped. ``methods`` None: every method, a
    trial's in the order their first rows appear. Bounded memory: the file is read in chunks, and
    what is kept is the arrays (no row is held as a dict)."""
    path = Path(path)
    methods = tuple(methods) if methods is not None else None
    if not path.exists():
        empty = np.zeros(0, np.int64)
        fields = [k for k in CSV_FIELDS if k in set(fields) and k not in ("trial", "method")]
        return Columns(methods or (), empty, np.zeros(0, np.int16), {k: np.zeros(0, column_dtype(k)) for k in fields}, {k: np.zeros(0, bool) for k in fields}, path, empty, empty)
    s = _scan(path, methods, fields)
    idx = _first_rows(s, s.valid & (s.method >= 0))
    t = s.trial[idx]
    if methods is not None:
        starts, counts = _per_trial(t)
        idx = idx[np.repeat(counts == len(methods), counts)]
    else:
        idx = idx[np.lexsort((idx, t))]
    cols = Columns(s.methods, s.trial[idx], s.method[idx], {}, {}, path, s.offset[idx], s.length[idx])
    for k in list(s.values):  # one column at a time: at most one extra column in memory
        cols.values[k] = s.values.pop(k)[idx]
        cols.present[k] = s.present.pop(k)[idx]
    return cols


def read_results(path: Path, methods: Iterable[str] | None = None) -> list[dict]:
    """Typed rows (:func:`~.rows.parse_row`) of ``results.csv``, as :func:`read_columns` selects
    and orders them; one dict per row: for small files and tests (a campaign's end reads
    :func:`read_columns`)."""
    cols = read_columns(path, methods, fields=())
    return cols.rows(np.arange(len(cols)))


def _header_bytes(encoding: str) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(CSV_FIELDS)
    return buf.getvalue().encode(encoding)


def _copy_lines(src: Path, offset: np.ndarray, length: np.ndarray, dst: Path) -> np.ndarray:
    """Write the header and the lines of ``src`` at ``offset`` (``length`` bytes each), in that
    order, to ``dst``; their offsets in ``dst``. Lines that follow each other in ``src`` are
    copied as one range (a file already in order is copied in blocks)."""
    with src.open(newline="") as f:
        enc = f.encoding
    header = _header_bytes(enc)
    with src.open("rb") as fin, dst.open("wb") as out:
        out.write(header)
        if len(offset):
            brk = np.flatnonzero(offset[1:] != offset[:-1] + length[:-1]) + 1
            starts = np.r_[0, brk]
            ends = np.r_[brk, len(offset)]
            begin, stop = offset[starts], offset[ends - 1] + length[ends - 1]
            fd = fin.fileno()
            for a, b in zip(begin.tolist(), stop.tolist()):
                while a < b:
                    piece = os.pread(fd, min(b - a, 1 << 24), a)
                    if not piece:
                        raise CampaignError(f"{src} changed while it was rewritten")
                    out.write(piece)
                    a += len(piece)
    return len(header) + np.cumsum(length) - length


def _keep_complete(path: Path, cfg: CampaignConfig, retry_failed: bool) -> np.ndarray:
    """Rewrite ``path`` (atomically) with only the whole, first-seen rows of trials below
    ``cfg.trials`` that have every method (``retry_failed``: and no failed row), in file order;
    return a boolean array, trial i done. The file is read in chunks (:func:`_scan`), so memory
    does not grow with it beyond a few tens of bytes per line (a 10^6-trial campaign resumes in
    bounded memory)."""
    done = np.zeros(cfg.trials, bool)
    keep = np.zeros(0, np.int64)
    s = None
    if path.exists():
        s = _scan(path, cfg.methods, ("status",))
        idx = _first_rows(s, s.valid & (s.method >= 0) & (s.trial >= 0) & (s.trial < cfg.trials))
        t = s.trial[idx]
        starts, counts = _per_trial(t)
        ok = counts == len(cfg.methods)
        if retry_failed:  # no failed row among a trial's (first-seen) rows
            ok &= np.logical_and.reduceat(s.values["status"][idx], starts) if len(idx) else ok
        done[t[starts[ok]]] = True
        keep = np.sort(idx[np.repeat(ok, counts)])  # in file order
    tmp = path.with_suffix(".csv.tmp")
    if s is None:
        _write_file(tmp, [])
    else:
        _copy_lines(path, s.offset[keep], s.length[keep], tmp)
    os.replace(tmp, path)
    return done


def write_rows(w, rows: Iterable[dict]) -> None:
    """Rows to a ``csv.writer``, every value as it round-trips."""
    w.writerows([format_value(r[k]) for k in CSV_FIELDS] for r in rows)


def _write_file(path: Path, rows: Iterable[dict]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(CSV_FIELDS)
        write_rows(w, rows)


def load_config(out: Path) -> CampaignConfig | None:
    p = Path(out) / CONFIG_FILE
    if not p.exists():
        return None
    try:
        return CampaignConfig.from_dict(json.loads(p.read_text()))
    except (ValueError, KeyError, TypeError) as e:
        raise CampaignError(f"{p}: not a readable campaign configuration: {e}") from None


def open_campaign(cfg: CampaignConfig, out: Path, resume: bool = False, retry_failed: bool = False) -> list[int]:
    """Prepare ``out`` for ``cfg``; return the indices of the trials still to run.

    New campaign: ``out`` must not hold one. ``resume``: ``out`` must hold the same campaign (the
    trial count may grow); its complete trials are kept (``retry_failed``: except those with a
    failed row), the rest run again."""
    cfg.validate()
    out = Path(out)
    stored = load_config(out)
    csv_path = out / RESULTS_FILE
    if resume:
        if stored is None:
            raise CampaignError(f"--resume: {out} holds no campaign ({CONFIG_FILE} missing)")
        if not cfg.same_campaign(stored):
            raise CampaignError(f"--resume: the options differ from the campaign in {out}; give only --trials (to extend it) or none")
        if cfg.trials < stored.trials:
            raise CampaignError(f"--resume: --trials {cfg.trials} is fewer than the campaign's {stored.trials}")
    elif stored is not None or csv_path.exists():
        raise CampaignError(f"{out} already holds a campaign; resume it with --resume or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / (CONFIG_FILE + ".tmp")
    tmp.write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    os.replace(tmp, out / CONFIG_FILE)
    # drops torn lines, duplicates and incomplete trials before appending
    done = _keep_complete(csv_path, cfg, retry_failed and resume)
    return np.flatnonzero(~done).tolist()



def finalize(cfg: CampaignConfig, out: Path) -> Columns:
    """Rewrite ``results.csv`` sorted (trial, method), complete trials only (:func:`read_columns`'
    rules), atomically (a temporary file, then ``os.replace``: a crash leaves the old file or
    the new one); return its :class:`~.columns.Columns` (offsets into the new file). Each kept
    line is copied as it was written; bounded memory (no row is held as a dict)."""
    path = Path(out) / RESULTS_FILE
    cols = read_columns(path, cfg.methods)
    tmp = path.with_suffix(".csv.tmp")
    if path.exists():
        new_offset = _copy_lines(path, cols.offset, cols.length, tmp)
    else:
        _write_file(tmp, [])
        new_offset = cols.offset
    os.replace(tmp, path)
    return dc_replace(cols, offset=new_offset)
