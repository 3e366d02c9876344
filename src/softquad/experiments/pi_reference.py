"""The PI experiment's error against its controller-rate reference (issue 10, item 2).

The reference is a PI quadrant run with the full FEM advanced by converged implicit Euler at
every control step dt_c (pi_fem_dt_s = dt_c, so QuasiStaticArmPlant predicts nothing). A cheaper
scheme (the FEM every pi_fem_dt_s with the first-order tip prediction in between, or the ROM at
every control step) is compared with it over the common time range [t_a, t_b] of the two runs:
the reference's rows (one per control step) are interpolated linearly in time at the run's row
times t_k, and

    tip deviation          dev_k = |d_run(t_k) - d_ref(t_k)|                         (m)
    reference excursion    X_ref = max_j |d_ref(t_j) - d_ref(t_0)|  over its rows in [t_a, t_b]
    relative deviation     max_k dev_k / X_ref,  RMS_k dev_k / X_ref
    pressure deviation     max_k |P_i,run(t_k) - P_i,ref(t_k)| per cavity i (Pa), and / Pmax

with d the tip displacement from the undeformed tip (pi.csv's tip_d*_m). The scheme passes when
the maximum relative tip deviation is within the issue's bar (2 %). The outcome of each run (time
to the deadband, final error) is taken from its summary.json (pi_control.PISummary).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from softquad.errors import SceneError
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.pi_control import fem_substeps
from softquad.simulate.recorders import read_csv

__all__ = [
    "TIP_BAR",
    "PIComparison",
    "compare_pi",
    "comparison_section",
    "reference_config",
    "reference_scheme",
    "rows_note",
    "run_is_reference",
    "run_scheme",
]

#: The issue's bar: the cheaper scheme's tip within 2 % of the reference's excursion.
TIP_BAR = 0.02

_TIP = ("tip_dx_m", "tip_dy_m", "tip_dz_m")
_P = tuple(f"P{i}_pa" for i in range(1, 5))


@dataclass(frozen=True)
class PIComparison:
    """One PI run against its controller-rate reference (module docstring for the formulas)."""

    t_start_s: float  # common time range compared
    t_end_s: float
    rows: int  # run rows inside the common range
    tip_dev_max_m: float  # max_k |d_run - d_ref|
    time_of_tip_dev_max_s: float
    tip_dev_rms_m: float
    tip_excursion_m: float  # the reference's max |d_ref(t) - d_ref(t_0)|
    tip_dev_max_rel: float  # tip_dev_max_m / tip_excursion_m
    tip_dev_rms_rel: float
    pressure_dev_max_pa: tuple[float, ...]  # per cavity, max_k |P_run - P_ref|
    pressure_dev_max_rel: tuple[float, ...]  # the same / Pmax
    p_max_pa: float
    bar_rel: float  # pass when tip_dev_max_rel <= bar_rel
    passed: bool
    run_converged: bool | None  # None: no summary.json
    run_time_to_converge_s: float | None
    run_final_time_s: float
    run_final_error_norm_m: float | None  # e_k (eq. 7) of the last row
    run_final_position_error_m: float | None  # |p* - p| at the end
    ref_converged: bool | None
    ref_time_to_converge_s: float | None
    ref_final_time_s: float
    ref_final_error_norm_m: float | None
    ref_final_position_error_m: float | None

    def to_dict(self) -> dict:
        return asdict(self)


def _load(path: Path, what: str) -> dict[str, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"compare_pi: {what} {path} does not exist; give the pi.csv of a PI quadrant run")
    d = read_csv(path)
    missing = [c for c in ("time_s", *_TIP, *_P) if c not in d]
    if missing:
        raise SceneError(
            f"compare_pi: {what} {path} lacks the columns {missing}; it is not a PI run's pi.csv "
            "(softquad.experiments.pi_control.COLUMNS)"
        )
    t = d["time_s"]
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise SceneError(
            f"compare_pi: {what} {path} needs at least two rows with increasing time_s "
            f"(has {len(t)} rows); rerun the quadrant"
        )
    return d


def _summary(csv_path: Path, given: dict | None) -> dict:
    if given is not None:
        return given
    p = Path(csv_path).parent / "summary.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def compare_pi(
    run_csv: str | Path,
    reference_csv: str | Path,
    p_max_pa: float,
    *,
    run_summary: dict | None = None,
    reference_summary: dict | None = None,
    bar_rel: float = TIP_BAR,
) -> PIComparison:
    """Compare a PI run's pi.csv with the controller-rate reference's (module docstring).

    The summaries (time to the deadband, final error) default to the summary.json next to each
    CSV; without one those fields are None and the final time is the CSV's last row."""
    if not (np.isfinite(p_max_pa) and p_max_pa > 0):
        raise SceneError(f"compare_pi: p_max_pa = {p_max_pa!r} must be the positive Pmax in Pa")
    if not (np.isfinite(bar_rel) and bar_rel > 0):
        raise SceneError(f"compare_pi: bar_rel = {bar_rel!r} must be a positive fraction (0.02 = 2 %)")
    run, ref = _load(Path(run_csv), "run CSV"), _load(Path(reference_csv), "reference CSV")
    t_run, t_ref = run["time_s"], ref["time_s"]
    t_a, t_b = max(t_run[0], t_ref[0]), min(t_run[-1], t_ref[-1])
    # Row times are sums of control steps: allow their rounding at the range's ends.
    eps = 1e-9 * max(1.0, abs(t_b))
    k = (t_run >= t_a - eps) & (t_run <= t_b + eps)
    if t_b <= t_a or k.sum() < 1:
        raise SceneError(
            f"compare_pi: the runs share no time range (run {t_run[0]:g}-{t_run[-1]:g} s, reference "
            f"{t_ref[0]:g}-{t_ref[-1]:g} s); compare runs of the same quadrant from t = 0"
        )
    tk = np.clip(t_run[k], t_a, t_b)

    def at(d, cols, times):
        return np.column_stack([np.interp(times, d["time_s"], d[c]) for c in cols])

    d_run = np.column_stack([run[c][k] for c in _TIP])
    dev = np.linalg.norm(d_run - at(ref, _TIP, tk), axis=1)
    j = (t_ref >= t_a - eps) & (t_ref <= t_b + eps)
    ref_tip = np.column_stack([ref[c][j] for c in _TIP])
    d0 = at(ref, _TIP, np.array([t_a]))[0]
    excursion = float(np.linalg.norm(ref_tip - d0, axis=1).max())
    if not excursion > 0:
        raise SceneError(
            "compare_pi: the reference tip does not move over the common time range, so the "
            "relative deviation is undefined; run the quadrant longer (--pi-max-time)"
        )
    dP = np.abs(np.column_stack([run[c][k] for c in _P]) - at(ref, _P, tk)).max(axis=0)
    i_max = int(np.argmax(dev))
    rs, fs = _summary(Path(run_csv), run_summary), _summary(Path(reference_csv), reference_summary)
    rel_max = float(dev.max() / excursion)
    return PIComparison(
        t_start_s=float(t_a),
        t_end_s=float(t_b),
        rows=int(k.sum()),
        tip_dev_max_m=float(dev.max()),
        time_of_tip_dev_max_s=float(tk[i_max]),
        tip_dev_rms_m=float(np.sqrt(np.mean(dev**2))),
        tip_excursion_m=excursion,
        tip_dev_max_rel=rel_max,
        tip_dev_rms_rel=float(np.sqrt(np.mean(dev**2)) / excursion),
        pressure_dev_max_pa=tuple(float(v) for v in dP),
        pressure_dev_max_rel=tuple(float(v / p_max_pa) for v in dP),
        p_max_pa=float(p_max_pa),
        bar_rel=float(bar_rel),
        passed=rel_max <= bar_rel,
        run_converged=rs.get("converged"),
        run_time_to_converge_s=rs.get("time_to_converge_s"),
        run_final_time_s=float(rs.get("final_time_s", t_run[-1])),
        run_final_error_norm_m=rs.get("final_error_norm_m"),
        run_final_position_error_m=rs.get("final_position_error_m"),
        ref_converged=fs.get("converged"),
        ref_time_to_converge_s=fs.get("time_to_converge_s"),
        ref_final_time_s=float(fs.get("final_time_s", t_ref[-1])),
        ref_final_error_norm_m=fs.get("final_error_norm_m"),
        ref_final_position_error_m=fs.get("final_position_error_m"),
    )


def _outcome(converged, t_conv, t_final) -> str:
    if converged is None:
        return "(no summary)"
    return f"yes, at {t_conv:.1f} s" if converged else f"no (stopped at {t_final:.1f} s)"


def _mm(v) -> str:
    return "-" if v is None else f"{v * 1e3:.3f}"


def _pct(fraction: float) -> str:
    return f"{fraction * 100:.3g} %"


def _pa(v: float) -> str:
    return f"{v / 1e3:.2f} kPa" if v >= 1e3 else f"{v:.3g} Pa"


def comparison_section(info: dict) -> str:
    """The report's section "PI at the controller's rate: error of this run's scheme".

    `info` (results.json's "pi_reference"): quadrant, scheme (the run's PI scheme in words),
    reference_scheme, and either comparison (PIComparison.to_dict()) or run_is_reference (the
    run's own scheme is the FEM at every control step: it is its own reference)."""
    q = info["quadrant"]
    lines = ["## PI at the controller's rate: error of this run's scheme", ""]
    if info.get("run_is_reference"):
        lines += [
            f"This run's PI scheme is already the reference, {info['reference_scheme']}: no "
            f"separate reference run of {q} was made, and its deviation from the reference is 0 "
            "by construction.",
            "",
        ]
        return "\n".join(lines)
    c = info["comparison"]
    verdict = "within" if c["passed"] else "**outside**"
    run_outcome = _outcome(c["run_converged"], c["run_time_to_converge_s"], c["run_final_time_s"])
    ref_outcome = _outcome(c["ref_converged"], c["ref_time_to_converge_s"], c["ref_final_time_s"])
    lines += [
        f"Scheme of this run: {info['scheme']}. Reference: quadrant {q} with "
        f"{info['reference_scheme']} (`pi/{q}-reference/`, same arm, pressure scale and gains). "
        f"Compared over t = {c['t_start_s']:.2f}-{c['t_end_s']:.2f} s at the run's {c['rows']} "
        "rows (the reference interpolated in time); tip deviation |d_run - d_ref| relative to the "
        f"reference's largest tip excursion ({c['tip_excursion_m'] * 1e3:.3f} mm), pressures "
        f"relative to Pmax = {c['p_max_pa'] / 1e3:.1f} kPa.",
        "",
        "| quantity | this run's scheme | reference |",
        "|---|---|---|",
        f"| max tip deviation | {c['tip_dev_max_m'] * 1e3:.3g} mm = {_pct(c['tip_dev_max_rel'])} "
        f"(at t = {c['time_of_tip_dev_max_s']:.2f} s) | 0 |",
        f"| RMS tip deviation | {c['tip_dev_rms_m'] * 1e3:.3g} mm = {_pct(c['tip_dev_rms_rel'])} | 0 |",
        "| max pressure deviation P1..P4 | "
        + ", ".join(_pa(v) for v in c["pressure_dev_max_pa"])
        + " = "
        + ", ".join(_pct(v) for v in c["pressure_dev_max_rel"])
        + " of Pmax | 0 |",
        f"| reached the deadband | {run_outcome} | {ref_outcome} |",
        f"| final e_k (mm) | {_mm(c['run_final_error_norm_m'])} | {_mm(c['ref_final_error_norm_m'])} |",
        f"| final \\|p* - p\\| (mm) | {_mm(c['run_final_position_error_m'])} | "
        f"{_mm(c['ref_final_position_error_m'])} |",
        "",
        f"Verdict: the maximum tip deviation is {verdict} the issue's {c['bar_rel'] * 100:g} % bar "
        f"({_pct(c['tip_dev_max_rel'])}). Each run's final row is where its own stop test ended it "
        "(checked at its plant steps), so the final errors are at different times.",
        "",
    ]
    if info.get("rows_note"):
        lines += [info["rows_note"], ""]
    return "\n".join(lines)


# ------------------------------------------------------------------ the schemes
def run_is_reference(config: ExperimentConfig, control_dt_s: float) -> bool:
    """The run's own PI scheme is the reference: the full FEM advanced at every control step."""
    return config.plant == "fem" and fem_substeps(config.pi_fem_dt_s, control_dt_s) == 1


def reference_config(config: ExperimentConfig, control_dt_s: float) -> ExperimentConfig:
    """The reference run's configuration: the same arm, mesh and materials with the full FEM
    (plant "fem") advanced at every control step (pi_fem_dt_s = dt_c), the factorisation held
    across steps (hold_factor: ~25 ms per step on the coarse tet4 arm), a CSV row per step, no
    VTU, only the reference quadrant."""
    q = config.pi_reference
    if q is None:
        raise SceneError("reference_config: the config has no pi_reference quadrant; set --pi-reference Q")
    return replace(
        config,
        plant="fem",
        rom=None,
        hold_factor=True,
        pi_fem_dt_s=control_dt_s,
        write_vtu=False,
        output_every=1,
        quadrants=(q,),
        pi_reference=None,
    )


def reference_scheme(control_dt_s: float) -> str:
    return (
        f"the full FEM advanced by converged implicit Euler at every control step "
        f"(dt_c = {control_dt_s * 1e3:.2f} ms, nothing predicted)"
    )


def rows_note(config: ExperimentConfig, control_dt_s: float) -> str | None:
    """What the run's pi.csv rows show, when they are not the controller's every step."""
    if config.plant == "rom":
        n = config.output_every
        return None if n == 1 else f"The run's pi.csv has a row every {n} control steps (--output-every)."
    n = fem_substeps(config.pi_fem_dt_s, control_dt_s) * config.output_every
    return (
        f"The run's pi.csv has a row every {n} control steps, at its FEM steps, where its tip is the "
        "FEM's: the deviation above is the closed loop's drift there. The tip the controller sees in "
        "between (predicted, or held without the predictor) is not recorded; "
        "`benchmarks/pi_predictor_rows.py` reruns the scheme with a row at every control step "
        "(docs/calibration.md, PI at the controller's rate)."
    )


def run_scheme(config: ExperimentConfig, control_dt_s: float) -> str:
    """The run's PI scheme in words (pi_control.run_pi_quadrant)."""
    if config.plant == "rom":
        return f"the reduced-order model (ROM) at every control step (dt_c = {control_dt_s * 1e3:.2f} ms)"
    n = fem_substeps(config.pi_fem_dt_s, control_dt_s)
    if n == 1:
        return reference_scheme(control_dt_s)
    between = (
        "the first-order tip prediction p_FEM + J (P - P_FEM)"
        if config.pi_predictor
        else "the last FEM tip held (no prediction)"
    )
    return (
        f"the full FEM every {n * control_dt_s:.3f} s ({n} control steps of "
        f"{control_dt_s * 1e3:.2f} ms) with {between} in between"
    )
