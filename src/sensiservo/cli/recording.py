"""The ``--record`` and ``--rerun`` options of ``run`` and ``track`` (``sensiservo.io``):
open the recorders before the work starts (a missing Rerun SDK or an unwritable path exits 2
at once), write the step records, close."""

from __future__ import annotations

from pathlib import Path

from . import _fail

RECORD_HELP = "write a ROS 2 bag (rosbag2, MCAP storage): FILE.mcap, or a new folder (docs/recordings.md)"
RERUN_HELP = "write a Rerun recording FILE.rrd (needs pip install 'sensiservo[rerun]')"


def open_recorders(record: Path | None, rerun: Path | None, timed: bool = False) -> list:
    """The recorders the options ask for (bag first, then Rerun)."""
    if record is None and rerun is None:
        return []  # io.record imports rosbags and scipy (~0.5 s): not for a run that records nothing
    from ..io.record import BagRecorder, RecordError  # rosbags: only when a recording is asked for

    out = []
    if record is not None:
        if record.suffix.lower() == ".rrd":
            _fail(f"--record {record}: that is a Rerun file name; --record writes a ROS 2 bag (FILE.mcap), --rerun FILE.rrd a Rerun recording")
        try:
            out.append(BagRecorder(record))
        except RecordError as e:
            _fail(f"--record: {e}")
    if rerun is not None:
        from ..io.rerun_log import RerunRecorder  # the optional Rerun SDK: only for --rerun

        try:
            out.append(RerunRecorder(rerun, timed=timed))
        except RecordError as e:
            for r in out:
                r.abort()
            _fail(f"--rerun: {e}")
    return out


def finish(recorders: list, ok: bool = True) -> None:
    """Close the recorders (``ok`` False: abort them, a partial bag is removed)."""
    from ..io.record import RecordError  # rosbags: only when a recording is asked for

    try:
        for r in recorders:
            r.close() if ok else r.abort()
    except RecordError as e:
        _fail(str(e))
