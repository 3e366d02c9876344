"""Figures in the style of the paper's Figs. 5-7 and report.md with a paper-vs-softquad table."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softquad import viz as plots  # figures and renders, re-exported by softquad.viz
from softquad.experiments.convergence_table import convergence_section
from softquad.paper import PAPER, PAPER_MAX_DX_M, PAPER_MAX_DY_M, QUADRANT_TARGETS_M
from softquad.simulate.recorders import read_csv
from softquad.viz.vtk_export import read_pvd


def _fig_periodic(out: Path, fig: Path) -> dict:
    d = read_csv(out / "periodic" / "periodic.csv")
    t = d["time_s"]
    disp = np.column_stack([d["tip_dx_m"], d["tip_dy_m"], d["tip_dz_m"]])
    P = np.column_stack([d[f"P{i}_pa"] for i in range(1, 5)])
    V = np.column_stack([d[f"V{i}_m3"] for i in range(1, 5)])
    names = {}
    names["fig5"] = "periodic_tip_displacement.png"
    plots.plot_tip_displacement(
        t,
        disp,
        fig / names["fig5"],
        title="Tip displacement under periodic differential pressure (paper Fig. 5)",
        paper_reference={"X": PAPER_MAX_DX_M, "Y": PAPER_MAX_DY_M},
    )
    names["pressures"] = "periodic_pressures.png"
    plots.plot_pressures(t, P, fig / names["pressures"], title="Cavity pressures (eq. 2-3)")
    names["volumes"] = "periodic_cavity_volumes.png"
    plots.plot_cavity_volumes(t, V, fig / names["volumes"], title="Cavity volumes")
    return names


def _fig_pi(out: Path, fig: Path, quadrants, deadband_m: float) -> dict:
    res = []
    for q in quadrants:
        d = read_csv(out / "pi" / q / "pi.csv")
        tip = np.column_stack([d["tip_dx_m"], d["tip_dy_m"], d["tip_dz_m"]])
        res.append(
            {
                "label": f"{q} target {tuple(round(v * 100, 2) for v in QUADRANT_TARGETS_M[q])} cm",
                "time_s": d["time_s"][1:],
                "error_m": d["error_norm_m"][1:],
                "pressures_pa": np.column_stack([d[f"P{i}_pa"] for i in range(1, 5)]),
                "tip_m": tip,
                "target_m": np.array(QUADRANT_TARGETS_M[q]),
            }
        )
    for r in res:
        r["time_p"] = r["time_s"]
    names = {"fig7": "pi_error.png", "fig6": "pi_pressures.png", "traj": "pi_trajectories.png"}
    plots.plot_error(
        res,
        deadband_m,
        fig / names["fig7"],
        title="Scalar error e(t) of the PI controller (paper Fig. 7)",
    )
    pres = [
        dict(
            label=r["label"],
            time_s=np.concatenate([[0.0], r["time_s"]]),
            pressures_pa=r["pressures_pa"],
        )
        for r in res
    ]
    plots.plot_pressures_quadrants(
        pres, fig / names["fig6"], title="Cavity pressures in the quadrant experiments (Fig. 6)"
    )
    plots.plot_tip_trajectories(
        res,
        fig / names["traj"],
        rest_position_m=np.zeros(3),
        title="Tip trajectories (y-z, relative to the undeformed tip)",
    )
    return names


def _render(out: Path, fig: Path, asim, time_s: float | None, name: str, title: str) -> str | None:
    import meshio

    pvd = out / "periodic" / "vtu" / "periodic.pvd"
    if not pvd.exists():
        return None
    entries = read_pvd(pvd)
    times = np.array([e[0] for e in entries])
    i = int(np.argmin(np.abs(times - (time_s if time_s is not None else times[-1]))))
    m = meshio.read(pvd.parent / entries[i][1])
    pts = m.points
    tris = plots.boundary_triangles(asim.output_mesh.tets[:, :4], asim.system.rest_positions)
    plots.render_arm_views(
        pts,
        tris,
        fig / name,
        scalars="displacement",
        rest_points_m=asim.system.rest_positions,
        title=f"{title} (t = {times[i]:.2f} s)",
    )
    return name


def _pi_findings(pis: dict, si, stall_s: float) -> list[str]:
    """A few sentences on the PI outcome, generated from the numbers (no canned verdicts)."""
    conv = [q for q, s in pis.items() if s["converged"]]
    out = ["### PI outcome", ""]
    if conv:
        out.append(f"- reached the deadband: {', '.join(conv)}")
    for q, s in pis.items():
        if s["converged"]:
            continue
        e = np.array(s["final_error_vector_m"]) * 1e3
        sat = [i + 1 for i, p in enumerate(s["final_pressures_pa"]) if p >= si.p_max_pa * 0.999]
        axis = "xyz"[int(np.argmax(np.abs(e)))]
        out.append(
            f"- {q}: not converged; final error (x, y, z) = ({e[0]:+.2f}, {e[1]:+.2f}, "
            f"{e[2]:+.2f}) mm, largest along {axis}"
            + (f"; cavities {sat} at Pmax = {si.p_max_pa / 1e3:.1f} kPa" if sat else "")
            + f" (stopped: a cavity at Pmax and e_k improved by less than 1 % over the last "
            f"{stall_s:g} s; part of u keeps going to the clipped cavity, eq. 10-12)."
            if sat
            else f"- {q}: not converged within the time limit; final error (x, y, z) = "
            f"({e[0]:+.2f}, {e[1]:+.2f}, {e[2]:+.2f}) mm."
        )
    out += [
        "",
        "The x component of the error is the tip's foreshortening as the arm bends: eq. 5 asks "
        "all four cavities for it (common-mode elongation), so it keeps every demand above the "
        f"deadband (delta = {si.deadband_m * 1e3:.3f} mm) even when y and z are on target.",
        "",
    ]
    return out


def _plant_section(plant: dict) -> list[str]:
    """The reduced-order plant of a ROM run and its measured error against the full FEM."""
    out = [
        "## Plant: reduced-order model",
        "",
        f"This run used the **reduced-order arm** (`--plant rom`, docs/reduced.md), not the full "
        f"FEM: {plant['summary']}. Model hash {plant['model_hash'][:16]}; trained on pressures up "
        f"to {(plant.get('training_p_max_pa') or float('nan')) / 1e3:.1f} kPa. Its numbers below "
        "carry the ROM's error against the full FEM:",
        "",
    ]
    doc = plant.get("documented_accuracy")
    if doc:
        model = plant.get("documented_accuracy_model", "the default coarse order-1 ROM")
        out += [
            f"Measured for this model ({model}) against the full FEM on the same mesh and dt, on "
            "inputs held out of its training (docs/reduced.md): tip error in % of the largest tip "
            "excursion, volume error max |V_rom / V_fem - 1|.",
            "",
            "| case | excursion | tip error max | tip error RMS | volume error max |",
            "|---|---|---|---|---|",
        ]
        out += [
            f"| {r['case']} | {r['excursion_m'] * 1e3:.1f} mm | {r['tip_error_max_pct']:.2f} % | "
            f"{r['tip_error_rms_pct']:.2f} % | "
            + ("-" if r["volume_error_max_pct"] is None else f"{r['volume_error_max_pct']:.2f} %")
            + " |"
            for r in doc
        ]
        out.append("")
    else:
        out += [
            "This is not one of the default coarse ROMs (order 1 or 2), whose dynamic error "
            "docs/reduced.md measured; only the static check below applies to it.",
            "",
        ]
    check = plant.get("check")
    if check:
        out += [
            "Measured in this run: static equilibria of one arm, ROM against the full FEM, each "
            "from its own gravity equilibrium (tip error in % of the FEM tip displacement from "
            f"the undeformed tip; {check['wall_s']:.1f} s):",
            "",
            "| case | P1..P4 (kPa) | FEM tip (mm) | ROM tip (mm) | tip error | volume error max |",
            "|---|---|---|---|---|---|",
        ]
        for r in check["cases"]:
            p = ", ".join(f"{v / 1e3:.1f}" for v in r["pressures_pa"])
            if "fem_failed" in r:
                out.append(f"| {r['case']} | {p} | FEM failed | | | |")
                continue
            ft = ", ".join(f"{v * 1e3:+.2f}" for v in r["fem_tip_m"])
            rt = ", ".join(f"{v * 1e3:+.2f}" for v in r["rom_tip_m"])
            out.append(
                f"| {r['case']} | {p} | ({ft}) | ({rt}) | {r['tip_error_m'] * 1e3:.3f} mm = "
                f"{r['tip_error_pct']:.2f} % | {r['volume_error_max_pct']:.2f} % |"
            )
        out += ["", f"Summary: {check['summary']}.", ""]
    else:
        out += ["The static check against the full FEM was not run in this run (--no-rom-check).", ""]
    return out


def _cm(v: float) -> str:
    return f"{v * 100:.2f} cm"


def write_report(out: Path, results: dict, asim, si) -> None:
    out = Path(out)
    fig = out / "figures"
    fig.mkdir(exist_ok=True)
    cfg = results["config"]
    figs = {}
    lines = ["# softquad reproduction of the PMSQ paper", ""]
    lines += [
        f"Mesh level `{cfg['level']}`, materials `{cfg['materials']}`, "
        f"{'tet10' if cfg['order'] == 2 else 'tet4'}, {cfg['n_arms']} arm(s), "
        f"{'conforming mesh' if cfg['conforming'] else 'spine tied to actuator'}; "
        f"{results.get('n_unknowns') or asim.system.dofmap.n_reduced} unknowns. "
        f"Machine: {results['machine']}.",
        "",
        "All numbers are SI with their units. The paper's pressures and gains are SOFA scene "
        "values (see *Units*).",
        "",
    ]
    plant = results.get("plant") or {"kind": "fem"}
    rom = plant["kind"] == "rom"
    if rom:
        lines += _plant_section(plant)
    per = results.get("periodic")
    pis = results.get("pi", {})
    if per:
        figs.update(_fig_periodic(out, fig))
        r = _render(
            out,
            fig,
            asim,
            per["time_of_max_dy_s"],
            "arm_max_dy.png",
            "Arm at the largest lateral excursion",
        )
        if r:
            figs["arm"] = r
    if pis:
        figs.update(_fig_pi(out, fig, list(pis), si.deadband_m))

    counts = results["counts"]
    sag = np.array(results["gravity_tip_displacement_m"])
    lines += [
        "## Paper vs softquad",
        "",
        "| quantity | paper | softquad | kind |",
        "|---|---|---|---|",
    ]
    lines.append(f"| actuator tets | {PAPER.n_actuator_tets} | {counts['actuator_tets']} | mesh |")
    lines.append(f"| spine tets | {PAPER.n_spine_tets} | {counts['spine_tets']} | mesh |")
    lines.append(
        f"| cavity wall triangles | {PAPER.n_cavity_triangles} | {counts['cavity_triangles']} | mesh |"
    )
    lines.append(
        f"| pressure scale (Pa per scene value) | not given (1e5 if dt = 0.01 s) | "
        f"{results['pa_per_value']:.4g} | {'calibrated' if results['calibration'] else 'given'} |"
    )
    lines.append(
        f"| gravity deflection of the unactuated tip | 'towards Q3 and Q4' (no number) | "
        f"dz = {sag[2] * 1e3:.3f} mm, dy = {sag[1] * 1e3:.3f} mm | prediction |"
    )
    if per:
        lines.append(
            f"| periodic: cavity pressure range | [0, 1.3] scene values | "
            f"[{per['pressure_min_pa'] / 1e3:.1f}, {per['pressure_max_pa'] / 1e3:.1f}] kPa | input |"
        )
        lines.append(
            f"| periodic: max tip \\|dY\\| | 5 cm | {_cm(per['max_abs_dy_m'])} | "
            f"{'fit (calibration)' if results['calibration'] else 'prediction'} |"
        )
        lines.append(f"| periodic: max tip \\|dX\\| | 1.8 cm | {_cm(per['max_abs_dx_m'])} | prediction |")
        lines.append(f"| periodic: max tip \\|dZ\\| | not given | {_cm(per['max_abs_dz_m'])} | prediction |")
    for q, s in pis.items():
        P = np.array(s["max_pressures_pa"]) / si.pa_per_value
        if s["converged"]:
            conv = f"yes, e_k = 0 from t = {s['time_to_converge_s']:.1f} s"
        elif s["stopped_unreachable"]:
            conv = (
                f"no: a cavity saturated at Pmax and e_k stopped improving "
                f"(stopped at {s['final_time_s']:.0f} s)"
            )
        else:
            conv = f"no (within {s['final_time_s']:.0f} s)"
        lines.append(
            f"| PI {q}: error reaches the deadband in finite time | yes (all quadrants) | "
            f"{conv}; final p*-p = ("
            + ", ".join(f"{v * 1e3:+.2f}" for v in s["final_error_vector_m"])
            + ") mm | prediction |"
        )
        paper_p = {
            "Q1": "P1: 0 -> 0.8 value, others minimal (but by eq. 5 P1 drives -y-z, our Q4)",
            "Q3": "(c) two cavities, net increase ~0.2 value",
            "Q4": "(d) two cavities, net increase ~0.2 value",
        }.get(q, "not given")
        lines.append(
            f"| PI {q}: peak cavity pressures (P1..P4) | {paper_p} | "
            + ", ".join(f"{v:.3f}" for v in P)
            + " values = "
            + ", ".join(f"{v / 1e3:.1f}" for v in s["max_pressures_pa"])
            + " kPa | prediction |"
        )
    lines.append("")
    if pis:
        lines += _pi_findings(pis, si, cfg.get("pi_stall_s", 0.0))
    if results["calibration"]:
        c = results["calibration"]
        lines += [
            "## Calibration",
            "",
            "The paper gives no arm dimensions, so one parameter is fitted: the pressure scale "
            "(Pa per SOFA scene pressure value). Condition: quasi-static tip |dY| = "
            f"{cfg['calibration_target_m'] * 100:.2f} cm at the periodic signal's extreme "
            "(cavities 2 and 4 at P0 + A = 1.3 values, 1 and 3 at 0), under gravity.",
            "",
            f"- calibrated: 1 scene value = **{c['pa_per_value'] / 1e3:.3f} kPa**, i.e. the "
            f"paper's Pmax = 1.3 is {1.3 * c['pa_per_value'] / 1e3:.1f} kPa; in a mm-kg-s "
            f"SoftRobots scene this is a SOFA time step of {c['equivalent_sofa_dt_s'] * 1e3:.2f} ms "
            "(the nominal reading, dt = 10 ms, gives 100 kPa per value)",
            f"- |dY| reached: {c['dy_m'] * 100:.3f} cm after {c['static_solves']} static solves",
            "",
        ]
    if results.get("convergence"):
        lines += [convergence_section(results["convergence"], run=(cfg["level"], cfg["order"])), ""]
        if results.get("convergence_note"):
            lines += [results["convergence_note"], ""]
    lines += [
        "## Units",
        "",
        "The paper's parameters as used here (converted with the pressure scale above):",
        "",
        si.describe(),
        "",
    ]
    if pis:
        anyq = next(iter(pis.values()))
        stepping = (
            "the reduced-order arm advanced by converged implicit Euler at every control step "
            "(no prediction in between). Targets relative "
            if rom
            else "the arm advanced by converged implicit Euler every "
            f"{anyq['fem_dt_s']:.3f} s under the latest pressures; in between the controller sees "
            "the tip predicted from the quasi-static pressure sensitivity. Targets relative "
        )
        lines += [
            "## PI experiment set-up",
            "",
            f"Controller eq. 4-12 every {anyq['control_dt_s'] * 1e3:.2f} ms (the scene step "
            "implied by the pressure scale); " + stepping + ""
            "to the undeformed tip; Q_i is the quadrant where cavity i sits "
            "(Q1 +y+z, Q2 -y+z, Q3 +y-z, Q4 -y-z). Converged = every demand inside the deadband "
            f"(delta = {si.deadband_m * 1e3:.3f} mm) for {cfg['pi_hold_s']} s.",
            "",
            "| quadrant | target (cm) | converged | time to converge (s) | final e_k (mm) | "
            "final p*-p (x, y, z) (mm) | final P1..P4 (kPa) | "
            + ("ROM steps" if rom else "FEM steps")
            + " | wall (s) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for q, s in pis.items():
            tc = f"{s['time_to_converge_s']:.1f}" if s["converged"] else "-"
            lines.append(
                f"| {q} | {tuple(round(v * 100, 2) for v in s['target_m'])} | "
                f"{'yes' if s['converged'] else 'no'} | {tc} | "
                f"{s['final_error_norm_m'] * 1e3:.3f} | "
                + ", ".join(f"{v * 1e3:+.2f}" for v in s["final_error_vector_m"])
                + " | "
                + ", ".join(f"{v / 1e3:.2f}" for v in s["final_pressures_pa"])
                + f" | {s['fem_steps']} | {s['wall_s']:.1f} |"
            )
        lines.append("")
    if results.get("pi_reference"):
        from softquad.experiments.pi_reference import comparison_section

        lines += [comparison_section(results["pi_reference"])]
    if cfg.get("write_vtu", True):
        from softquad.experiments.report_media import write_animations

        movies = write_animations(out, fig, list(pis))
        if movies:
            lines += ["## Animations", ""]
            for key, name in movies.items():
                label = "periodic experiment" if key == "periodic" else f"PI quadrant {key[3:]}"
                lines.append(f"- [{label}](figures/{name})")
            lines.append("")
    if figs:
        lines += ["## Figures", ""]
        for key, title in [
            ("fig5", "Tip displacement, periodic (Fig. 5)"),
            ("pressures", "Cavity pressures, periodic"),
            ("volumes", "Cavity volumes, periodic"),
            ("arm", "Deformed arm at the largest |dY|"),
            ("fig7", "PI scalar error e(t) (Fig. 7)"),
            ("fig6", "PI cavity pressures per quadrant (Fig. 6 a-d)"),
            ("traj", "PI tip trajectories"),
        ]:
            if key in figs:
                lines += [f"### {title}", "", f"![{title}](figures/{figs[key]})", ""]
    lines += [
        "## Files",
        "",
        "- `config.json`: the configuration; `results.json`: every number above",
        "- `periodic/periodic.csv`, `pi/Q*/pi.csv`: time series (SI units in the column names)",
        *(
            [
                f"- `pi/{results['pi_reference']['quadrant']}-reference/`: the controller-rate "
                "reference (pi.csv, summary.json) and comparison.json"
            ]
            if results.get("pi_reference") and not results["pi_reference"].get("run_is_reference")
            else []
        ),
        "- `periodic/vtu/periodic.pvd`, `pi/Q*/vtu/pi.pvd`: deformed arm for ParaView "
        "(point data displacement_m, cavity_wall_pressure_pa; cell data region)",
        "",
        "## Timings",
        "",
    ]
    for k, v in results.get("timings", {}).items():
        lines.append(f"- {k}: {v:.1f} s")
    (out / "report.md").write_text("\n".join(lines) + "\n")
