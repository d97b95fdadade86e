"""Writing a run folder's files atomically, in the schema's format (standard library only).

A reader never sees half a file: each file is written to a temporary name beside its
target, flushed to disk and renamed over it.  CSV cells are formatted by
``schema.float_text``, so the writer in the simulation and the synthetic runs of the
tests produce the same text for the same numbers.
"""
from __future__ import annotations

import csv
import io
import json
import os
import time

from . import schema


def atomic_write_bytes(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def npz_bytes(arrays: dict) -> bytes:
    """An npz archive (``numpy.load`` reads it) whose bytes depend on the arrays alone: numpy's own
    ``savez`` stamps each member with the time it was written, so two runs of one identity would differ.
    Members are deflated and dated 1980-01-01; numpy is imported here, the rest of the module needs none."""
    import zipfile
    import numpy as np
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def atomic_write_text(path: str, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def write_csv(path: str, header, rows) -> None:
    """``rows``: sequences in ``header`` order."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([schema.float_text(v) for v in r])
    atomic_write_text(path, buf.getvalue())


def write_table(folder: str, table: "schema.Table", params, rows) -> str:
    """Write ``rows`` (dicts by column name) as ``table`` for a run with ``params``; a row that lacks
    one of the table's columns or has one it does not declare is refused (ValueError), never a NaN column."""
    names = table.columns(params)
    path = os.path.join(folder, table.file)

    def cells(r):
        table.check_row(r, params)
        return schema.row_cells(r, names)
    write_csv(path, names, (cells(r) for r in rows))
    return path


def write_meta(folder: str, meta: dict) -> str:
    path = os.path.join(folder, schema.META)
    atomic_write_text(path, json.dumps(meta, indent=1, default=float))
    return path


def write_progress(folder: str, stretch_start: float, **fields) -> None:
    """``progress.json``: the wall clock now, ``stretch_start`` (when this process's stretch began: a resume
    passes the moment it read the checkpoint's record, the discharge loop its own start; the checkpoint's
    reload between the two is counted nowhere) and ``fields``."""
    atomic_write_text(os.path.join(folder, schema.PROGRESS),
                      json.dumps({"wall_clock": time.time(), "stretch_start": stretch_start, **fields}))


def wall_time_lost(progress: dict, checkpoint_wall_clock: float, recorded=(), reloaded: int = 0) -> float:
    """Wall time [s] lost past the checkpoint a resume starts from, to record on this resume.

    The dead process's own: its last progress write less the later of the checkpoint and its stretch's
    start (a resume writes ``progress.json`` at once, so a process that died before its first progress
    line leaves a record of nothing lost, not its predecessor's record again).  Plus what earlier resumes
    from this same checkpoint recorded: the run's resume list is reloaded with the checkpoint
    (``reloaded`` entries), so the entries of processes that resumed from it and died before writing
    another (``recorded``, the meta's list, past those) would go with them."""
    last = float(progress.get("wall_clock", checkpoint_wall_clock))
    start = float(progress.get("stretch_start", float("-inf")))
    dropped = sum(float(x.get("wall_time_lost_s") or 0.0) for x in list(recorded)[reloaded:])
    return max(0.0, last - max(checkpoint_wall_clock, start)) + dropped
