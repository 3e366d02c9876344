"""Results written as the run goes: CSV rows flushed per step, state checkpoints, resume."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from softquad.model.state import State


class CsvRecorder:
    """Appends rows to a CSV file and flushes each one, so an interrupted run keeps them."""

    def __init__(self, path: Path, columns: list[str], resume_after_time: float | None = None):
        self.path = Path(path)
        self.columns = columns
        rows = []
        if resume_after_time is not None and self.path.exists():
            with self.path.open(newline="") as f:
                reader = csv.DictReader(f)
                rows = [r for r in reader if float(r["time_s"]) <= resume_after_time + 1e-9]
        self._file = self.path.open("w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(columns)
        for r in rows:
            self._writer.writerow([r[c] for c in columns])
        self._file.flush()

    def write(self, values: dict) -> None:
        self._writer.writerow([_fmt(values[c]) for c in self.columns])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def read_csv(path: Path) -> dict[str, np.ndarray]:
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


def save_checkpoint(path: Path, state: State, extra: dict) -> None:
    """Atomically write the mechanical state and any JSON-able controller state."""
    path = Path(path)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        positions=state.positions,
        velocities=state.velocities,
        time=state.time,
        extra=json.dumps(extra),
    )
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> tuple[State, dict] | None:
    path = Path(path)
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as d:
        state = State(d["positions"].copy(), d["velocities"].copy(), float(d["time"]))
        extra = json.loads(str(d["extra"]))
    return state, extra
