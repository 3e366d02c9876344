"""`softquad reproduce` refuses an unbounded run before it starts (issue 9, item 5): a periodic
time step of 1e-9 s over the paper's 20 s period is 2e10 FEM steps. Refused with exit 2 and
the fix, before the run folder is made; --force is the way past the limit."""

from __future__ import annotations

from softquad.cli import main
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.reproduce import run_estimate


def test_unbounded_reproduce_is_refused_before_its_folder_exists(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        ["reproduce", "--level", "tiny", "--plant", "fem", "--order", "1", "-q"]
        + ["--periodic-dt", "1e-9", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2, err
    assert "run too large" in err and "--force" in err and "--periodic-dt" in err
    assert not out.exists()


def test_estimate_of_the_default_stages():
    cfg = ExperimentConfig(level="tiny", quadrants=("Q1", "Q2"))
    est = run_estimate(cfg, build_arm_plant(cfg), ("periodic", "pi"))
    # periodic: 1 period of 20 s at 0.1 s; PI: 600 s at 1 s per FEM step, two quadrants.
    assert est.n_steps == 200 + 2 * 600
    assert est.vtu_files == (200 // 5 + 1) + 2 * (600 // 5 + 2)
    assert est.output_bytes < 1e9
