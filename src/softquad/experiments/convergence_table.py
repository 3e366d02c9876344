"""The discretisation study for the report: a convergence table over mesh levels and element
orders, each case compared with the next finer level of the same order (issue 10's bar: 2 %).

``measure_convergence(config, cases, path)`` solves the cases (experiments.convergence's static
check: gravity sag, then cavities 2 and 4 at LATERAL_PRESSURE_PA), resuming from ``path``;
``convergence_section(cases)`` returns the report's markdown section; ``convergence_rows`` the
same numbers as dicts (written by ``write_convergence_csv``).

Difference to the next finer level, for case a with finer case b of the same order:
max over the gravity and lateral tips of |tip_a - tip_b| / |tip_b| (convergence.relative_gap).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict
from pathlib import Path

from softquad.errors import SceneError
from softquad.experiments import convergence as conv
from softquad.experiments.config import ExperimentConfig
from softquad.files import write_json

__all__ = [
    "REPORT_CASES",
    "TOLERANCE",
    "convergence_rows",
    "convergence_section",
    "measure_convergence",
    "write_convergence_csv",
]

#: The issue's bar: a discretisation is converged when within 2 % of the next finer level.
TOLERANCE = 0.02
#: The report's table: coarse/medium/paper tet4 and coarse/medium tet10 (tie-coupled).
REPORT_CASES: tuple[tuple[str, int], ...] = (
    ("coarse", 1),
    ("medium", 1),
    ("paper", 1),
    ("coarse", 2),
    ("medium", 2),
)


def _element(order: int) -> str:
    return "tet4" if order == 1 else "tet10"


def _check_cases(cases: Iterable[tuple[str, int]]) -> list[tuple[str, int]]:
    out = []
    for level, order in cases:
        if level not in conv.LEVELS or order not in (1, 2):
            raise SceneError(
                f"convergence case ({level!r}, {order!r}): use a level of {list(conv.LEVELS)} "
                "and order 1 (tet4) or 2 (tet10)"
            )
        out.append((level, int(order)))
    return out


def measure_convergence(
    config: ExperimentConfig,
    cases: Sequence[tuple[str, int]] = REPORT_CASES,
    path: Path | str = "convergence.json",
    log: Callable[[str], None] = print,
) -> list[dict]:
    """Solve each (level, order) of `cases` for the arm of `config` (its materials, coupling,
    geometry), appending to `path` after each case so that a rerun continues; returns the
    cases (dicts of convergence.ConvergenceCase) in the order of `cases`."""
    wanted = _check_cases(cases)
    path = Path(path)
    done = json.loads(path.read_text()) if path.exists() else []
    have = {(c["level"], c["order"]): c for c in done}
    for level, order in wanted:
        if (level, order) in have:
            continue
        # through JSON, so that a fresh case equals the one a rerun reads back (lists, floats)
        case = json.loads(json.dumps(asdict(conv._solve(config, level, order))))
        have[(level, order)] = case
        done.append(case)
        write_json(path, done)
        log(
            f"  {level} {_element(order)}: {case['unknowns']} unknowns, sag "
            f"{case['gravity_tip_m'][2] * 1e3:.3f} mm, lateral {case['lateral_tip_m'][1] * 1e3:.2f} mm "
            f"({case['wall_s']:.0f} s)"
        )
    return [have[c] for c in wanted]


def _next_finer(case: dict, cases: Sequence[dict]) -> dict | None:
    """The case of the same order at the next finer level present in `cases`."""
    rank = conv.LEVELS.index(case["level"])
    finer = [c for c in cases if c["order"] == case["order"] and conv.LEVELS.index(c["level"]) > rank]
    return min(finer, key=lambda c: conv.LEVELS.index(c["level"])) if finer else None


def _find(cases: Sequence[dict], key: tuple[str, int]) -> dict:
    for c in cases:
        if (c["level"], c["order"]) == tuple(key):
            return c
    raise ValueError(f"convergence case {key} is not among the measured cases")


def convergence_rows(cases: Sequence[dict], reference: tuple[str, int] | None = None) -> list[dict]:
    """One row per case, in mm and %: level, element, unknowns, gravity_sag_mm (downward
    positive), lateral_tip_mm (tip y with cavities 2 and 4 at LATERAL_PRESSURE_PA), next_finer
    (its label or ''), diff_to_next_finer_pct (NaN without one) and converged (within TOLERANCE
    of the next finer level; None without one), diff_to_reference_pct (the same measure
    against the case `reference`, e.g. the finest measured; NaN without one), wall_s."""
    ref = _find(cases, reference) if reference is not None else None
    rows = []
    for c in cases:
        nxt = _next_finer(c, cases)
        gap = conv.relative_gap(c, nxt) if nxt is not None else math.nan
        rows.append(
            {
                "level": c["level"],
                "element": _element(c["order"]),
                "unknowns": int(c["unknowns"]),
                "gravity_sag_mm": -c["gravity_tip_m"][2] * 1e3,
                "lateral_tip_mm": c["lateral_tip_m"][1] * 1e3,
                "next_finer": "" if nxt is None else f"{nxt['level']} {_element(nxt['order'])}",
                "diff_to_next_finer_pct": 100.0 * gap,
                "converged": None if nxt is None else bool(gap <= TOLERANCE),
                "diff_to_reference_pct": (
                    math.nan if ref is None or ref is c else 100.0 * conv.relative_gap(c, ref)
                ),
                "wall_s": float(c["wall_s"]),
            }
        )
    return rows


def write_convergence_csv(
    cases: Sequence[dict], path: Path | str, reference: tuple[str, int] | None = None
) -> Path:
    """The rows of convergence_rows(cases, reference) as CSV (units in the column names)."""
    rows = convergence_rows(cases, reference)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["level"])
        w.writeheader()
        w.writerows(rows)
    return path


def _pct(v: float) -> str:
    return " - |" if math.isnan(v) else f" {v:.1f} |"


def convergence_section(
    cases: Sequence[dict],
    run: tuple[str, int] | None = None,
    heading: str = "##",
    reference: tuple[str, int] | None = None,
) -> str:
    """The report's markdown section: the table and which discretisations are within 2 % of
    the next finer level; `run` = (level, order) of the run's discretisation, marked and
    judged in a sentence; `reference` adds a column: the difference to that case (the finest)."""
    if not cases:
        raise ValueError("convergence_section: no cases; measure them with measure_convergence")
    rows = convergence_rows(cases, reference)
    p_kpa = conv.LATERAL_PRESSURE_PA / 1e3
    lines = [
        f"{heading} Discretisation (convergence)",
        "",
        "Static tip response of this arm: gravity alone, then cavities 2 and 4 at "
        f"{p_kpa:.0f} kPa. Difference = the larger of the gravity and lateral tip differences "
        "to the next finer level of the same element order, |tip - tip_finer| / |tip_finer|; "
        f"converged when at most {TOLERANCE * 100:.0f} %.",
        "",
        "| level | order | unknowns | gravity sag (mm) | lateral tip dy (mm) | next finer | "
        "difference (%) | within 2 % |"
        + (f" vs {reference[0]} {_element(reference[1])} (%) |" if reference else ""),
        "|---|---|---:|---:|---:|---|---:|---|" + ("---:|" if reference else ""),
    ]
    for r, c in zip(rows, cases, strict=True):
        mark = " (this run)" if run is not None and (c["level"], c["order"]) == tuple(run) else ""
        mark += " (stored)" if c.get("stored") else ""  # experiments.convergence_stored
        diff = "-" if math.isnan(r["diff_to_next_finer_pct"]) else f"{r['diff_to_next_finer_pct']:.1f}"
        ok = "-" if r["converged"] is None else ("yes" if r["converged"] else "no")
        lines.append(
            f"| {r['level']}{mark} | {r['element']} | {r['unknowns']:,} | {r['gravity_sag_mm']:.3f} | "
            f"{r['lateral_tip_mm']:.2f} | {r['next_finer'] or '-'} | {diff} | {ok} |"
            + (_pct(r["diff_to_reference_pct"]) if reference else "")
        )
    good = [f"{r['level']} {r['element']}" for r in rows if r["converged"]]
    lines += ["", "Within 2 % of the next finer level: " + (", ".join(good) if good else "none") + "."]
    if run is not None:
        mine = [r for r, c in zip(rows, cases, strict=True) if (c["level"], c["order"]) == tuple(run)]
        if not mine:
            lines.append(f"The run's discretisation ({run[0]} {_element(run[1])}) is not in the table.")
        elif (r := mine[0])["converged"] is None:
            lines.append(f"The run's discretisation ({r['level']} {r['element']}) has no finer level here.")
        else:
            verdict = "is" if r["converged"] else "is NOT"
            lines.append(
                f"The run's discretisation ({r['level']} {r['element']}) {verdict} within 2 % of "
                f"{r['next_finer']} ({r['diff_to_next_finer_pct']:.1f} %)."
            )
    return "\n".join(lines) + "\n"
