"""Recorders: what a run writes as it goes (one CSV writer and one ParaView writer for all runs).

CsvRecorder appends one flushed row per recorded step (columns and a row function given by the
experiment or scene). PvdRecorder writes a VTU per recorded step and keeps the PVD index valid.
On resume both drop what was written after the checkpoint's time, so the resumed files equal
the uninterrupted ones.

PvdRecorder(background=True) hands each file to one writer thread (BackgroundPvdWriter), so
that the next step computes while the file is compressed (zlib releases the GIL): a VTU of the
27.6k-tet block takes 21-28 ms to write, a quarter of its step (BENCHMARKS.md, session 9). The
files are the same bytes, in the same order. The loop calls sync() before each checkpoint and
on every exit (softquad.simulate.loop), so a checkpoint never precedes the files it covers.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from softquad.simulate.loop import LoopStatus, StepRecord

__all__ = ["BackgroundPvdWriter", "CsvRecorder", "PvdRecorder", "read_csv"]


def _fmt(v) -> str:
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return str(v)


def _same_time(a: float, b: float) -> bool:
    """Equal up to a 12-significant-digit rounding of either (a step's relative length is far
    larger: runs are limited to 1e6 steps, softquad.simulate.budget)."""
    return abs(a - b) <= 1e-11 * max(abs(a), abs(b))


class CsvRecorder:
    """rows(record) -> dict (one row) or list of dicts (several rows, e.g. one per probe)."""

    def __init__(
        self,
        path: str | Path,
        columns: Sequence[str],
        rows: Callable[[StepRecord], dict | list[dict]],
        every: int = 1,
        record_initial: bool = True,
        record_final: bool = False,
        time_column: str = "time_s",
    ):
        self.path = Path(path)
        self.columns = list(columns)
        self.rows = rows
        self.every = max(1, int(every))
        self.record_initial = record_initial
        self.record_final = record_final
        self.time_column = time_column
        self._file: TextIO | None = None
        self._writer: Any = None
        self._last_k: int | None = None

    def start(self, record: StepRecord, resumed: bool) -> None:
        kept = self._rows_until(record.time_s) if resumed else []
        file = self._file = self.path.open("w", newline="")
        self._writer = csv.writer(file)
        self._writer.writerow(self.columns)
        for r in kept:
            self._writer.writerow([r[c] for c in self.columns])
        file.flush()
        if kept and _same_time(float(kept[-1][self.time_column]), record.time_s):
            self._last_k = record.k  # the checkpoint's step is on file: finish() must not repeat it
        if not resumed and self.record_initial:
            self._write(record)

    def _rows_until(self, time_s: float) -> list[dict]:
        """The complete rows on file up to time_s (a resumed run's checkpoint). Times may be
        written with 12 significant digits (scene CSVs), hence the relative tolerance; a row cut
        by a kill (missing fields) is dropped."""
        if not self.path.exists():
            return []
        with self.path.open(newline="") as f:
            rows = list(csv.DictReader(f))
        kept = []
        for r in rows:
            if any(r.get(c) in (None, "") for c in self.columns):
                break
            try:
                t = float(r[self.time_column])
            except ValueError:
                break
            if t > time_s and not _same_time(t, time_s):
                break
            kept.append(r)
        return kept

    def _write(self, record: StepRecord) -> None:
        out = self.rows(record)
        for row in [out] if isinstance(out, dict) else out:
            self._writer.writerow([_fmt(row[c]) for c in self.columns])
        if self._file is not None:
            self._file.flush()
        self._last_k = record.k

    def record(self, record: StepRecord) -> None:
        if record.k % self.every == 0 or (record.last and self.record_final):
            self._write(record)

    def finish(self, record: StepRecord, status: LoopStatus) -> None:
        if self.record_final and self._last_k != record.k and record.k > 0:
            self._write(record)
        if self._file is not None:
            self._file.close()
            self._file = None


def _owned(value):
    """A copy of the arrays in a write call's arguments (the caller may reuse its buffers)."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, Mapping):
        return {k: _owned(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_owned(v) for v in value)
    return value


class BackgroundPvdWriter:
    """A softquad.viz.vtk_export.PvdWriter whose write / write_surface calls run, in order, on one
    worker thread. The arguments are copied when the call is queued. sync() waits for the queued
    files and raises the first error a write met; any other attribute (times, entries,
    truncate_after, ...) syncs first and is the wrapped writer's."""

    def __init__(self, writer):
        self._writer = writer
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="softquad-pvd")
        self._pending: list[Future] = []

    def write(self, *args, **kwargs) -> None:
        self._submit(self._writer.write, args, kwargs)

    def write_surface(self, *args, **kwargs) -> None:
        self._submit(self._writer.write_surface, args, kwargs)

    def _submit(self, fn, args, kwargs) -> None:
        self._raise_failed()
        self._pending.append(self._pool.submit(fn, *_owned(list(args)), **_owned(kwargs)))

    def _raise_failed(self) -> None:
        done = [f for f in self._pending if f.done()]
        self._pending = [f for f in self._pending if not f.done()]
        for f in done:
            f.result()  # re-raises a failed write here, in the loop's thread

    def sync(self) -> None:
        # The one worker runs the calls in order, so an empty call queued now finishes after
        # every write queued before it, those queued by a call that a signal interrupted
        # included. Interrupted here (Ctrl-C, SIGTERM), the next sync() waits again.
        self._pool.submit(lambda: None).result()
        self._raise_failed()

    def close(self) -> None:
        try:
            self.sync()
        finally:
            self._pool.shutdown(wait=True)

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        self.sync()
        return getattr(self._writer, name)


class PvdRecorder:
    """write(record, writer) puts one step into a softquad.viz.vtk_export.PvdWriter.
    background=True: the files are written by a worker thread (module docstring)."""

    def __init__(
        self,
        directory: str | Path,
        basename: str,
        write: Callable[[StepRecord, object], None],
        every: int = 1,
        record_initial: bool = True,
        record_final: bool = True,
        rest_points_m: np.ndarray | None = None,
        background: bool = False,
    ):
        self.directory = Path(directory)
        self.basename = basename
        self.write = write
        self.every = max(1, int(every))
        self.record_initial = record_initial
        self.record_final = record_final
        self.rest_points_m = rest_points_m
        self.background = background
        self.writer: Any = None

    def start(self, record: StepRecord, resumed: bool) -> None:
        from softquad.viz.vtk_export import PvdWriter

        kw: dict[str, Any] = {} if self.rest_points_m is None else {"rest_points_m": self.rest_points_m}
        self.writer = PvdWriter(self.directory, self.basename, resume=resumed, **kw)
        if resumed:
            self.writer.truncate_after(record.time_s)
        if self.background:
            self.writer = BackgroundPvdWriter(self.writer)
        if not resumed and self.record_initial:
            self.write(record, self.writer)

    def record(self, record: StepRecord) -> None:
        if record.k % self.every == 0:
            self.write(record, self.writer)

    def sync(self) -> None:
        """Wait for the files handed to the writer thread (background=True; else a no-op)."""
        if isinstance(self.writer, BackgroundPvdWriter):
            self.writer.sync()

    def finish(self, record: StepRecord, status: LoopStatus) -> None:
        times = self.writer.times
        if self.record_final and (len(times) == 0 or record.time_s > times[-1]):
            self.write(record, self.writer)  # always keep the final state
        if isinstance(self.writer, BackgroundPvdWriter):
            self.writer.close()
            self.writer = self.writer._writer


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a results CSV as arrays (numeric where possible)."""
    with Path(path).open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    out = {}
    for key in rows[0]:
        col = [r[key] for r in rows]
        try:
            out[key] = np.array([float(c) for c in col])
        except ValueError:
            out[key] = np.array(col)
    return out
