"""Fault injection: `softquad reproduce` killed with SIGKILL at several points and resumed gives
the files of a run that was never interrupted (issue 9, item 1).

One short tiny-mesh reproduce (periodic stage: 100 steps, checkpoints every 20; PI stage in Q1:
60 FEM steps of 1 s, checkpoints every 20) runs uninterrupted into A. The same command into B
is killed with SIGKILL as soon as a given point is reached (rows past a checkpoint of the
periodic stage, inside the PI stage before and after its checkpoints, while the figures are
written), each time resumed with `--resume B` and killed again at the next point; a last
`--resume B` runs to the end. Then every file of A has a twin in B with the same content,
timings aside: CSV, PVD, VTU and PNG bytes; JSON equal without wall times; NPZ arrays equal
(their zip headers carry a date); report.md equal without its wall-time column and timings.

About 1-2 minutes of CPU (seven process starts); marked slow.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import softquad

pytestmark = pytest.mark.slow

SRC = Path(softquad.__file__).resolve().parents[1]
CMD = [
    sys.executable,
    "-m",
    "softquad",
    "reproduce",
    "--level",
    "tiny",
    "--plant",
    "fem",
    "--order",
    "1",
    "-q",
    "--quadrants",
    "Q1",
    "--pressure-scale",
    "61617.9",
    "--periods",
    "0.5",  # 10 s at 0.1 s: 100 periodic steps (checkpoint every 20)
    "--pi-max-time",
    "60",  # 60 FEM steps of the quasi-static PI (checkpoint every 20)
]


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")


def _lines(path: Path) -> int:
    try:
        return path.read_text().count("\n")
    except FileNotFoundError:
        return 0


def _kill_points(B: Path):
    """(name, condition): SIGKILL as soon as the condition holds. periodic.csv has a header
    and the t = 0 row; pi.csv a header, t = 0 and one row per FEM step."""
    periodic, pi = B / "periodic" / "periodic.csv", B / "pi" / "Q1" / "pi.csv"
    return [
        ("periodic, after the first checkpoint", lambda: _lines(periodic) > 2 + 25),
        ("periodic, just after the fourth checkpoint", lambda: _lines(periodic) > 2 + 81),
        ("PI, before its first checkpoint", lambda: _lines(pi) > 2 + 8),
        ("PI, after its first checkpoint", lambda: _lines(pi) > 2 + 27),
        ("PI, after its second checkpoint", lambda: _lines(pi) > 2 + 45),
        ("while the figures are written", lambda: (B / "figures").is_dir()),
    ]


def _kill_when(args: list, condition, timeout_s: float = 300.0) -> None:
    proc = subprocess.Popen(args, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    try:
        while proc.poll() is None and not condition():
            assert time.monotonic() - t0 < timeout_s, "the run did not reach the kill point in time"
            time.sleep(0.01)
        assert proc.poll() is None, f"the run ended before the kill point: {proc.stderr.read().decode()}"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
        proc.stderr.close()


# ------------------------------------------------------------------------------ comparison
_VOLATILE = {"wall_s", "timings"}


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if k not in _VOLATILE}
    if isinstance(d, list):
        return [_strip(v) for v in d]
    return d


def _report_without_timings(text: str) -> str:
    text = text.split("\n## Timings")[0]
    # The PI table's last column is the wall time of the quadrant's run.
    return re.sub(r"^(\|.*\|) [0-9.]+ \|$", r"\1 - |", text, flags=re.M)


def _same(a: Path, b: Path) -> bool:
    if a.suffix == ".json":
        return _strip(json.loads(a.read_text())) == _strip(json.loads(b.read_text()))
    if a.suffix == ".npz":
        with np.load(a) as da, np.load(b) as db:
            return set(da.files) == set(db.files) and all(np.array_equal(da[k], db[k]) for k in da.files)
    if a.name == "report.md":
        return _report_without_timings(a.read_text()) == _report_without_timings(b.read_text())
    return a.read_bytes() == b.read_bytes()


def _files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def test_killed_and_resumed_reproduce_equals_an_uninterrupted_run(tmp_path):
    A, B = tmp_path / "A", tmp_path / "B"
    done = subprocess.run([*CMD, "--out", str(A)], env=_env(), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr

    for i, (_, condition) in enumerate(_kill_points(B)):
        _kill_when([*CMD, "--out", str(B)] if i == 0 else [*CMD, "--resume", str(B)], condition)
    done = subprocess.run([*CMD, "--resume", str(B)], env=_env(), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr

    files = _files(A)
    assert files == _files(B)
    assert any(p.suffix == ".vtu" for p in files) and any(p.suffix == ".png" for p in files)
    differing = [str(p) for p in files if not _same(A / p, B / p)]
    assert not differing, f"these files differ after the kills and resumes: {differing}"
    assert "| Q1 |" in (B / "report.md").read_text()


def test_sigterm_stops_reproduce_with_130_and_a_resume_hint(tmp_path):
    """SIGTERM (what a batch scheduler sends) is handled like Ctrl-C: exit 130, the command that
    continues the run, and the rows so far on disk."""
    C = tmp_path / "C"
    proc = subprocess.Popen(
        [*CMD, "--out", str(C)], env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    csv = C / "periodic" / "periodic.csv"
    t0 = time.monotonic()
    while proc.poll() is None and _lines(csv) < 2 + 5:
        assert time.monotonic() - t0 < 300, "no periodic rows in time"
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert f"softquad reproduce --resume {C}" in err.decode()
    assert _lines(csv) >= 2 + 5
