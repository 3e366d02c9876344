"""System: a Model compiled once into what the solvers need. It computes no physics.

It numbers the nodes of all bodies (body offsets; DOF = 3 node + component), eliminates the
constraints (u_full = T u_red + T_p u_presc; softquad.constraints), builds the sparsity pattern
of the reduced Newton matrix and the scatter of every term's element blocks into it
(softquad.fem.assembly), the mass, and the output maps (probes, tip frames, mapped surfaces).
The physics is the list of terms (softquad.physics) it holds and evaluates through one
Accumulator (softquad.system.evaluation).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from softquad.constraints.dofmap import DofMap, SlaveRelation, build_dofmap
from softquad.errors import SceneError
from softquad.fem.assembly import ReducedAssembler
from softquad.fem.kinematics import element_dofs
from softquad.fem.locate import interpolation_weights
from softquad.fem.mapping import BarycentricMapping
from softquad.fem.mass import element_mass_matrices
from softquad.model.model import Model, Tie
from softquad.model.state import Control, State
from softquad.physics import build as physics
from softquad.physics.term import Term, TermInputs
from softquad.system.evaluation import Evaluation
from softquad.system.probes import ProbeMap

__all__ = ["System"]


class System:
    """Compiled model: numbering, constraint elimination, pattern, mass, terms, output maps."""

    def __init__(self, model: Model, extra_terms: Sequence[Term] = ()):
        self.model = model
        self.body_offsets: dict[str, int] = {}
        pts = []
        off = 0
        for b in model.bodies:
            if b.name in self.body_offsets:
                raise SceneError(f"two bodies are named {b.name!r}; body names must be unique")
            self.body_offsets[b.name] = off
            pts.append(b.mesh.points)
            off += b.mesh.n_nodes
        self.rest_positions = np.vstack(pts)
        self.n_nodes = off
        self.n_dofs = 3 * off
        self.elastic_terms = physics.elasticity_terms(model, self.body_offsets)
        self.cavity_term = physics.cavity_pressure_term(model, self._global_surface, self.rest_positions)
        self.dofmap, self.prescribed = self._constraints()
        blocks: dict[str, np.ndarray] = {}
        for t in (*self.elastic_terms, self.cavity_term, *extra_terms):
            if t is not None:
                blocks.update(t.blocks())
        self.assembler = ReducedAssembler(self.dofmap, blocks)
        self._mass()
        loads = (
            physics.body_force_term(model, self.mass_full, self.rest_positions),
            physics.point_load_term(model, self.body_offsets, self.rest_positions),
        )
        self.terms: tuple[Term, ...] = tuple(
            t for t in (*self.elastic_terms, self.cavity_term, *loads, *extra_terms) if t is not None
        )
        self.probes = self._probes()
        self.mappings: dict[str, BarycentricMapping] = {
            ms.name: BarycentricMapping.build(
                self.model.body(ms.body).mesh.points,
                self.model.body(ms.body).mesh.tets,
                np.asarray(ms.points, float),
                ms.triangles,
                node_offset=self.body_offsets[ms.body],
                n_nodes=self.n_nodes,
            )
            for ms in self.model.mapped_surfaces
        }
        self._solvers: dict[str, object] = {}

    # ------------------------------------------------------------------ compile
    def _global_surface(self, body: str, surface: str) -> np.ndarray:
        mesh = self.model.body(body).mesh
        if surface not in mesh.surfaces:
            raise SceneError(
                f"body {body!r} has no surface named {surface!r}; "
                f"its surfaces: {sorted(mesh.surfaces) or 'none'}"
            )
        return mesh.surfaces[surface] + self.body_offsets[body]

    def _constraints(self) -> tuple[DofMap, np.ndarray]:
        fixed_dofs, presc = [], np.zeros(self.n_dofs)
        for fx in self.model.fixed:
            nodes = np.asarray(fx.nodes, dtype=np.int64)
            n_body = self.model.body(fx.body).mesh.n_nodes
            if len(nodes) == 0:
                raise SceneError(f"a fixed constraint on body {fx.body!r} selects no nodes")
            if nodes.min() < 0 or nodes.max() >= n_body:
                raise SceneError(f"fixed node indices out of range for body {fx.body!r}")
            g = nodes + self.body_offsets[fx.body]
            comps = np.asarray(fx.components, dtype=np.int64)
            dofs = (3 * g[:, None] + comps[None, :]).ravel()
            fixed_dofs.append(dofs)
            if fx.displacement is not None:
                d = np.broadcast_to(np.asarray(fx.displacement, float), (len(g), 3))
                presc[dofs] = d[:, comps].ravel()
        relations = [self._tie_relation(t) for t in self.model.ties]
        fd = np.concatenate(fixed_dofs) if fixed_dofs else np.zeros(0, np.int64)
        return build_dofmap(self.n_nodes, fd, relations), presc

    def _tie_relation(self, tie: Tie) -> SlaveRelation:
        slave_mesh = self.model.body(tie.slave_body).mesh
        master_mesh = self.model.body(tie.master_body).mesh
        s_nodes = np.asarray(tie.slave_nodes, dtype=np.int64)
        q = slave_mesh.points[s_nodes]
        mo = self.body_offsets[tie.master_body]
        if tie.kind == "coincident":
            from scipy.spatial import cKDTree

            d, idx = cKDTree(master_mesh.points).query(q)
            bad = np.flatnonzero(d > tie.tolerance)
            if len(bad):
                raise SceneError(
                    f"tie {tie.slave_body!r}->{tie.master_body!r}: {len(bad)} slave node(s) have "
                    f"no master node within {tie.tolerance:g} m (e.g. at {q[bad[0]].tolist()}, "
                    f"nearest {d[bad[0]]:.3g} m); use kind = 'embedded' for non-matching meshes"
                )
            masters, weights = idx[:, None] + mo, np.ones((len(q), 1))
        else:
            nodes, weights = interpolation_weights(master_mesh.points, master_mesh.tets, q, what="tied node")
            masters = nodes + mo
        return SlaveRelation(s_nodes + self.body_offsets[tie.slave_body], masters, weights)

    def _mass(self) -> None:
        lumped = self.model.lumped_mass
        rows, cols, vals = [], [], []
        self.mass_data = np.zeros(self.assembler.nnz)
        for t in self.elastic_terms:
            nodes = t.kinematics.nodes
            Me = element_mass_matrices(self.rest_positions, nodes, t.density, lumped=lumped)
            self.mass_data += self.assembler.matrix_data(t.name, Me)
            d = element_dofs(nodes)
            rows.append(np.repeat(d, d.shape[1], axis=1).ravel())
            cols.append(np.tile(d, (1, d.shape[1])).ravel())
            vals.append(Me.ravel())
        # Point masses (motors): diagonal, added to the full and reduced matrices alike.
        pm_dofs, pm_vals = [], []
        for pm in self.model.point_masses:
            g = np.asarray(pm.nodes, np.int64) + self.body_offsets[pm.body]
            pm_dofs.append((3 * g[:, None] + np.arange(3)).ravel())
            pm_vals.append(np.full(3 * len(g), pm.mass / len(g)))
        if pm_dofs:
            d = np.concatenate(pm_dofs)
            v = np.concatenate(pm_vals)
            rows.append(d)
            cols.append(d)
            vals.append(v)
            P = sp.csr_matrix((v, (d, d)), shape=(self.n_dofs, self.n_dofs))
            self.mass_data += self._reduce_matrix_to_pattern(P)
        self.mass_full = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(self.n_dofs, self.n_dofs),
        )
        # The reduced mass for mat-vecs, without the pattern's zeros: a mass matrix couples x
        # with x only, so 2/3 of the pattern's entries are exact zeros (the tie condenses each
        # component alike). The products keep their bits (the same non-zeros, summed in the
        # same order) and cost a third: paper arm 0.89 -> 0.28 ms per mat-vec (ad hoc).
        self.mass_reduced = self.assembler.csr(self.mass_data).copy()
        self.mass_reduced.eliminate_zeros()

    def _reduce_matrix_to_pattern(self, A: sp.csr_matrix) -> np.ndarray:
        """T^T A T as values in the assembler's pattern (A must fit the pattern)."""
        T = self.dofmap.T
        R = (T.T @ A @ T).tocoo()
        a = self.assembler
        rows = np.repeat(np.arange(a.n), np.diff(a.indptr))
        keys = rows * a.n + a.indices
        k = R.row.astype(np.int64) * a.n + R.col
        pos = np.searchsorted(keys, k)
        if np.any(pos >= len(keys)) or np.any(keys[np.minimum(pos, len(keys) - 1)] != k):
            raise SceneError("internal: a matrix does not fit the assembly pattern")
        out = np.zeros(a.nnz)
        np.add.at(out, pos, R.data)
        return out

    def _probes(self) -> ProbeMap:
        names, nodes, weights, pts, frames = [], [], [], [], []
        nn_max = max((b.mesh.nodes_per_tet for b in self.model.bodies), default=4)
        for p in self.model.probes:
            mesh = self.model.body(p.body).mesh
            n, w = interpolation_weights(mesh.points, mesh.tets, p.point, what=f"probe {p.name!r}")
            off = self.body_offsets[p.body]
            pad = nn_max - n.shape[1]
            nodes.append(np.pad(n[0] + off, (0, pad)))
            weights.append(np.pad(w[0], (0, pad)))
            names.append(p.name)
            pts.append(np.asarray(p.point, float))
            fn = n[0] if p.frame_nodes is None else np.asarray(p.frame_nodes, np.int64) + off
            frames.append(fn)
        k = len(names)
        p_max = max((len(f) for f in frames), default=1)
        # Patches of unequal size are padded by repeating their own nodes (a weighted fit).
        frame_nodes = np.array([np.resize(f, p_max) for f in frames], dtype=np.int64).reshape(k, p_max)
        rest = self.rest_positions[frame_nodes]
        return ProbeMap(
            tuple(names),
            np.array(nodes, dtype=np.int64).reshape(-1, nn_max),
            np.array(weights).reshape(-1, nn_max),
            np.array(pts).reshape(-1, 3),
            frame_nodes,
            rest - rest.mean(axis=1, keepdims=True),
        )

    # ------------------------------------------------------------------ states
    def rest_state(self) -> State:
        return State(self.rest_positions.copy(), np.zeros_like(self.rest_positions), 0.0)

    def positions(self, u_red: np.ndarray, prescribed_scale: float = 1.0) -> np.ndarray:
        """Nodal positions (n, 3) of reduced unknowns; prescribed displacements times the scale."""
        u = self.dofmap.expand(u_red, prescribed_scale * self.prescribed)
        return self.rest_positions + u.reshape(-1, 3)

    def reduced(self, positions: np.ndarray) -> np.ndarray:
        return self.dofmap.reduce_displacement((positions - self.rest_positions).ravel())

    def reduced_velocity(self, velocities: np.ndarray) -> np.ndarray:
        return self.dofmap.reduce_displacement(np.asarray(velocities).ravel())

    # ------------------------------------------------------------------ evaluation
    def evaluate(
        self,
        inputs: TermInputs,
        order: int,
        mode: str = "exact",
        extra_terms: Sequence[Term] = (),
        terms: Sequence[Term] | None = None,
    ) -> Evaluation:
        """Sum the terms (the model's, or `terms`) plus `extra_terms` at `inputs`."""
        out = Evaluation(self.assembler, self.dofmap, order)
        for t in (*(self.terms if terms is None else terms), *extra_terms):
            t.evaluate(inputs, order, mode, out)
            out.conservative &= t.conservative
        return out

    def evaluate_at(
        self,
        positions: np.ndarray,
        order: int,
        mode: str = "exact",
        control: Control | None = None,
        terms: Sequence[Term] | None = None,
    ) -> Evaluation:
        """Evaluate at given nodal positions (statics: no inertia), e.g. for tests and outputs."""
        control = control or Control(np.zeros(self.n_cavities))
        inputs = TermInputs(positions, self.reduced(positions), self.checked_control(control))
        return self.evaluate(inputs, order, mode, terms=terms)

    # ------------------------------------------------------------------ inputs
    @property
    def cavities(self):
        return () if self.cavity_term is None else self.cavity_term.cavities

    @property
    def n_cavities(self) -> int:
        return len(self.cavities)

    @property
    def cavity_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cavities)

    def check_pressures(self, pressures) -> np.ndarray:
        p = np.asarray(pressures, dtype=float).reshape(-1)
        if len(p) == 0 and self.n_cavities == 0:
            return p
        if p.shape != (self.n_cavities,):
            raise SceneError(
                f"expected {self.n_cavities} cavity pressures (Pa), one per cavity "
                f"{list(self.cavity_names)}, got {len(p)}"
            )
        if not np.all(np.isfinite(p)):
            raise SceneError(f"cavity pressures must be finite numbers (Pa), got {p.tolist()}")
        return p

    def checked_control(self, control: Control) -> Control:
        p = self.check_pressures(control.cavity_pressures)
        return control if p is control.cavity_pressures else control.with_pressures(p)

    # ------------------------------------------------------------------ outputs
    def cavity_volumes(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(0) if self.cavity_term is None else self.cavity_term.volumes(x)

    def cavity_volume_gradients(self, x: np.ndarray) -> np.ndarray:
        """Reduced dV_c/du of every cavity, (n_cavities, n_reduced): the load of a unit pressure."""
        if self.cavity_term is None:
            return np.zeros((0, self.dofmap.n_reduced))
        return np.array([self.assembler.vector(b, g) for b, g in self.cavity_term.volume_gradient_blocks(x)])

    def min_jacobian(self, x: np.ndarray) -> tuple[float, str]:
        """Smallest det F over all integration points, and where it is (for blow-up errors)."""
        worst, where = np.inf, ""
        for t in self.elastic_terms:
            j, e = t.min_jacobian(x)
            if j < worst:
                worst, where = j, f"block {t.name}, element {e}"
        return worst, where

    def total_mass(self) -> float:
        ones = np.tile([1.0, 0.0, 0.0], self.n_nodes)
        return float(ones @ (self.mass_full @ ones))

    def mass_matrix(self) -> sp.csr_matrix:
        return self.mass_reduced

    @property
    def length_scale(self) -> float:
        X = self.rest_positions
        return float(np.linalg.norm(X.max(axis=0) - X.min(axis=0))) or 1.0

    @property
    def node_rotations(self):
        """The one-rings of the reduced nodes (system.node_rotations), built on first use;
        None where the reduced unknowns are not whole nodes."""
        if not hasattr(self, "_node_rotations"):
            from softquad.system.node_rotations import NodeRotations

            conn = [b.mesh.tets + self.body_offsets[b.name] for b in self.model.bodies]
            self._node_rotations = NodeRotations.build(self.dofmap.free_dofs, conn, self.n_nodes)
        return self._node_rotations

    def linear_solver(self, backend: str | None = None, symmetric: bool = True, precision: str = "double"):
        """The sparse direct solver of this pattern (cached: its symbolic analysis is reused):
        SPD (PARDISO or SciPy), or a general LU for unsymmetric Newton matrices. precision
        "single" (SPD only): a float32 factorisation (solvers.linear.PRECISIONS)."""
        from softquad._threads import configure_threads
        from softquad.solvers.linear import default_backend, make_linear_solver

        name = (backend or default_backend()) if symmetric else "general-lu"
        key = name if precision == "double" or not symmetric else f"{name}-{precision}"
        if key not in self._solvers:
            configure_threads(self.dofmap.n_reduced)
            if symmetric:
                self._solvers[key] = make_linear_solver(self.assembler, name, precision)
            else:
                from softquad.solvers.general_lu import GeneralLU

                a = self.assembler
                self._solvers[key] = GeneralLU(a.indptr, a.indices, a.n)
        return self._solvers[key]
