"""Parsers of the run sections of a scene: [solve], [controller], [[probe]], [[visual]].

This module and softquad.scene.sections are the one place where strings pick classes
(material laws, integrators, controllers).
"""

from __future__ import annotations

from pathlib import Path

from softquad.integrators import INTEGRATORS
from softquad.scene import fields as f
from softquad.scene.fields import fail, key_label
from softquad.scene.sections import body_of
from softquad.scene.spec import ControllerSpec, ProbeSpec, SolveSpec, VisualSpec

__all__ = [
    "CONTROLLER_KINDS",
    "MAX_TOLERANCE",
    "SOLVE_KINDS",
    "check_static_schedules",
    "controller",
    "probe",
    "solve",
    "visual",
]

SOLVE_KINDS = ("static", "dynamic")
_SOLVE_COMMON = ("kind", "rayleigh_mass", "rayleigh_stiffness", "lumped_mass", "tolerance")
_SOLVE_STATIC = ("load_steps",)
_SOLVE_DYNAMIC = ("dt", "duration", "integrator", "output_every", "hold_factor", "checkpoint_every")
#: The default steps between checkpoints of a dynamic scene (SolveSpec.checkpoint_every).
CHECKPOINT_EVERY = 20


def solve(doc: dict) -> SolveSpec:
    t = f.table(doc, "solve") or {}
    f.check_keys(t, _SOLVE_COMMON + _SOLVE_STATIC + _SOLVE_DYNAMIC, "solve")
    kind = f.choice(t, "kind", "solve", SOLVE_KINDS, "static")
    other = _SOLVE_DYNAMIC if kind == "static" else _SOLVE_STATIC
    for k in other:
        if k in t:
            other_kind = "dynamic" if kind == "static" else "static"
            raise fail(
                f"solve.{k}",
                f"applies only to kind = {other_kind!r}, but kind = {kind!r}",
                f"remove {k}, or set kind = {other_kind!r}",
            )
    common = dict(
        rayleigh_mass=f.nonnegative(t, "rayleigh_mass", "solve", "1/s", 0.0),
        rayleigh_stiffness=f.nonnegative(t, "rayleigh_stiffness", "solve", "s", 0.0),
        lumped_mass=f.boolean(t, "lumped_mass", "solve", False),
        tolerance=_tolerance(t),
    )
    if kind == "static":
        return SolveSpec(kind, load_steps=f.integer(t, "load_steps", "solve", 1, 1), **common)
    dt = f.positive(t, "dt", "solve", "s")
    duration = f.positive(t, "duration", "solve", "s")
    integrator = f.choice(t, "integrator", "solve", tuple(INTEGRATORS), "implicit_euler")
    every = f.integer(t, "output_every", "solve", 1, 1)
    if "hold_factor" in t and integrator != "implicit_euler":
        raise fail(
            "solve.hold_factor",
            f"applies only to integrator = 'implicit_euler', but integrator = {integrator!r} (one "
            "linear solve per step, nothing to hold)",
            "remove hold_factor, or set integrator = 'implicit_euler'",
        )
    return SolveSpec(
        kind,
        dt=dt,
        duration=duration,
        integrator=integrator,
        output_every=every,
        hold_factor=f.boolean(t, "hold_factor", "solve", True),
        checkpoint_every=f.integer(t, "checkpoint_every", "solve", 1, CHECKPOINT_EVERY),
        **common,
    )


#: The loosest Newton tolerance accepted: converged when |residual| <= tolerance * force scale,
#: and the force scale is at least the first residual, so a tolerance >= 1 accepts the
#: unsolved initial guess (zero iterations, zero displacement; issue 9). 1e-2 still leaves
#: 1 % of the load unbalanced; the default is 1e-8.
MAX_TOLERANCE = 1e-2


def _tolerance(t: dict) -> float:
    tol = f.positive(t, "tolerance", "solve", "(relative)", 1e-8)
    if tol > MAX_TOLERANCE:
        raise fail(
            "solve.tolerance",
            f"{tol:g} is too loose: Newton stops when |residual| <= tolerance x the force scale, so "
            f"with a tolerance above {MAX_TOLERANCE:g} the unsolved initial guess can pass as converged",
            f"give a relative tolerance <= {MAX_TOLERANCE:g} (default 1e-8; 1e-6 for quick runs)",
        )
    return tol


def check_static_schedules(pressures, solve: SolveSpec) -> None:
    """A static run's schedules are read at the load factor s in [0, 1] (pseudo-time): times
    outside it are never reached, and a schedule meant in seconds would be cut silently."""
    if solve.kind != "static":
        return
    for p in pressures:
        if p.times is None or (p.times[0] >= 0.0 and p.times[-1] <= 1.0):
            continue
        last = max(abs(p.times[0]), abs(p.times[-1]))
        scaled = [round(v / last, 12) for v in p.times]
        raise fail(
            key_label(f"{p.key}.times"),
            f"{list(p.times)} leaves [0, 1]: a static run's schedule is in load factor (0 unloaded, "
            f"1 at the last of solve.load_steps = {solve.load_steps}), so the values past 1 would "
            "never be applied",
            f"give the times as load factors (e.g. times = {scaled}), or run it in time with "
            f'[solve] kind = "dynamic", dt and duration = {p.times[-1]:g}',
        )


def probe(where: str, t: dict, body_names) -> ProbeSpec:
    f.check_keys(t, ("body", "name", "point", "frame_group"), where)
    name = f.string(t, "name", where)
    if any(c in name for c in ',"\n'):
        raise fail(
            key_label(f"{where}.name"),
            f'{name!r} contains , or " or a newline',
            "use letters, digits, _ and -",
        )
    return ProbeSpec(
        where,
        name,
        f.vector(t, "point", where, 3, "mesh unit"),
        body_of(t, where, body_names),
        f.string(t, "frame_group", where, None),
    )


def visual(where: str, t: dict, base: Path, body_names) -> VisualSpec:
    f.check_keys(t, ("body", "name", "file"), where)
    name = f.string(t, "name", where)
    file = (base / f.string(t, "file", where)).resolve()
    if not file.is_file():
        raise fail(
            key_label(f"{where}.file"),
            f"surface mesh file {file} does not exist",
            "give a path relative to the scene file (any triangle mesh meshio reads: .stl, .obj, .vtu, .msh)",
        )
    return VisualSpec(where, name, file, body_of(t, where, body_names))


#: [controller] kinds and their keys (SI). See softquad.scene.controllers for what they do.
CONTROLLER_KINDS = {
    "constant": ("pressures",),
    "periodic": ("amplitude", "offset", "frequency"),
    "pi": ("probe", "target", "kp", "ki", "deadband", "p_min", "p_max", "dt"),
}


def controller(doc: dict, probe_names: tuple[str, ...]) -> ControllerSpec | None:
    t = f.table(doc, "controller")
    if t is None:
        return None
    kind = f.choice(t, "kind", "controller", tuple(CONTROLLER_KINDS))
    f.check_keys(t, ("kind", *CONTROLLER_KINDS[kind]), "controller")
    w = "controller"
    if kind == "constant":
        return ControllerSpec(kind, {"pressures_pa": f.number_list(t, "pressures", w, "Pa")})
    if kind == "periodic":
        return ControllerSpec(
            kind,
            {
                "amplitude_pa": f.nonnegative(t, "amplitude", w, "Pa"),
                "offset_pa": f.number(t, "offset", w, f.Field("Pa")),
                "frequency_hz": f.nonnegative(t, "frequency", w, "Hz"),
            },
        )
    from softquad.paper import paper_parameters_si

    paper = paper_parameters_si()  # defaults: the paper's values (mm-kg-s scene, dt = 0.01 s)
    if not probe_names:
        raise fail(
            "controller.probe", "the PI controller needs a [[probe]] (the tip it steers)", "add a [[probe]]"
        )
    return ControllerSpec(
        kind,
        {
            "probe": f.choice(t, "probe", w, probe_names, probe_names[0]),
            "target_m": f.vector(t, "target", w, 3, "m (offset from the probe's rest position)"),
            "kp": f.nonnegative(t, "kp", w, "Pa/m", paper.kp_pa_per_m),
            "ki": f.nonnegative(t, "ki", w, "Pa/(m s)", paper.ki_pa_per_m_s),
            "deadband_m": f.nonnegative(t, "deadband", w, "m", paper.deadband_m),
            "p_min_pa": f.number(t, "p_min", w, f.Field("Pa", default=paper.p_min_pa)),
            "p_max_pa": f.number(t, "p_max", w, f.Field("Pa", default=paper.p_max_pa)),
            "dt_s": f.positive(t, "dt", w, "s", None),
        },
    )
