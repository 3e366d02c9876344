"""Per-phase time of implicit steps (used by bench_step.py --profile).

Wraps, for the duration of a `with PhaseTimer(plant) as t:` block, the Newton objective (split
by derivative order: 0 = energy only, 1 = + gradient, 2 = + Hessian, and by whether the line
search asked for it), the linear solver's factor and solve, and the PCG mat-vecs. Times are
exclusive (a solve inside PCG counts as a solve, not as PCG), wall clock, summed over the block.
"""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Any


class PhaseTimer:
    def __init__(self, plant: Any):
        self.plant = plant
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[str] = []
        self._children: list[float] = []
        self._undo: list = []

    def _timed(self, name_of, fn):
        def wrapper(*args, **kwargs):
            name = name_of(*args, **kwargs)
            self._stack.append(name)
            self._children.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                self._stack.pop()
                self.seconds[name] += dt - self._children.pop()
                self.calls[name] += 1
                if self._children:
                    self._children[-1] += dt

        return wrapper

    def _patch(self, owner, attr, name_of):
        old = getattr(owner, attr)
        setattr(owner, attr, self._timed(name_of, old))
        self._undo.append((owner, attr, old))

    def __enter__(self) -> PhaseTimer:
        import softquad.integrators.base as base
        import softquad.solvers.krylov as krylov
        import softquad.solvers.newton as newton

        system = self.plant.system
        solver = self.plant.integrator.solver(system)
        in_ls = lambda: "line search (own)" in self._stack  # noqa: E731
        self._patch(solver, "factor", lambda *a, **k: "factorisation")
        self._patch(solver, "solve", lambda *a, **k: "solve")
        self._patch(newton, "line_search", lambda *a, **k: "line search (own)")
        timer = self

        old_minimize = base.minimize

        def minimize(objective, *args, **kwargs):
            def name(u, order, mode):
                return f"evaluation order {order}" + (" (line search)" if in_ls() else "")

            return old_minimize(timer._timed(name, objective), *args, **kwargs)

        base.minimize = minimize
        self._undo.append((base, "minimize", old_minimize))
        old_cg = krylov.preconditioned_cg

        def cg(matvec, precondition, *args, **kwargs):
            return old_cg(timer._timed(lambda *a: "PCG mat-vec", matvec), precondition, *args, **kwargs)

        krylov.preconditioned_cg = cg
        self._undo.append((krylov, "preconditioned_cg", old_cg))
        return self

    def __exit__(self, *exc) -> None:
        for owner, attr, old in reversed(self._undo):
            setattr(owner, attr, old)
        solver = self.plant.integrator.solver(self.plant.system)
        for attr in ("factor", "solve"):
            vars(solver).pop(attr, None)

    def table(self, steps: int, total_s: float) -> dict[str, dict[str, float]]:
        """{phase: {"ms_per_step", "calls_per_step"}} including "other" (the rest of total_s)."""
        out = {
            k: {"ms_per_step": 1e3 * v / steps, "calls_per_step": self.calls[k] / steps}
            for k, v in sorted(self.seconds.items())
        }
        known = sum(self.seconds.values())
        out["other"] = {"ms_per_step": 1e3 * (total_s - known) / steps, "calls_per_step": 0.0}
        out["total"] = {"ms_per_step": 1e3 * total_s / steps, "calls_per_step": 0.0}
        return out
