"""Compile a Model into the arrays and operators the solvers use (done once per model).

Bodies are concatenated into one global node numbering (body offsets), DOF = 3 node + component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from softquad.constraints.dofmap import DofMap, SlaveRelation, build_dofmap
from softquad.errors import SceneError
from softquad.fem.assembly import ReducedAssembler
from softquad.fem.kinematics import (
    ElementKinematics,
    deformation_gradients,
    element_dofs,
    element_hessians,
    element_kinematics,
    nodal_forces,
)
from softquad.fem.locate import interpolation_weights
from softquad.fem.mapping import BarycentricMapping
from softquad.fem.mass import element_mass_matrices
from softquad.fem.snh_kernel import snh_element_terms, use_fused_snh
from softquad.model.model import Model
from softquad.model.state import State
from softquad.physics.pressure import CavitySurface, cavity_surface, triangle_volumes


@dataclass(frozen=True)
class ElementBlock:
    name: str
    body: str
    kinematics: ElementKinematics
    law: object
    density: float


@dataclass(frozen=True)
class ProbeMap:
    names: tuple[str, ...]
    nodes: np.ndarray  # (k, nn) global
    weights: np.ndarray  # (k, nn)
    rest_points: np.ndarray  # (k, 3)

    def displacements(self, u: np.ndarray) -> np.ndarray:
        return np.einsum("kn,kni->ki", self.weights, u[self.nodes])


class System:
    """Compiled model: global arrays, constraint elimination, assembly pattern, loads."""

    def __init__(self, model: Model):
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
        self.blocks = self._element_blocks()
        self.dofmap, self.prescribed = self._constraints()
        self.cavities: tuple[CavitySurface, ...] = tuple(
            cavity_surface(
                c.name,
                self._global_surface(c.body, c.surface),
                self.rest_positions,
            )
            for c in model.cavities
        )
        blocks = {b.name: element_dofs(b.kinematics.nodes) for b in self.blocks}
        # All cavity walls as one batch (one kernel call and one scatter per evaluation);
        # each triangle is weighted by the pressure of its cavity. Per-cavity blocks only
        # where walls mix 3- and 6-node triangles (bodies of different element order).
        self._walls = None
        if self.cavities:
            c0 = self.cavities[0]
            tri = np.vstack([c.triangles for c in self.cavities])
            if len({c.triangles.shape[1] for c in self.cavities}) == 1:
                self._walls = CavitySurface("walls", tri, c0.N, c0.dxi, c0.deta, c0.w, 0.0)
                self._wall_cavity = np.repeat(
                    np.arange(len(self.cavities)), [len(c.triangles) for c in self.cavities]
                )
                self._rest_volumes = np.array([c.rest_volume for c in self.cavities])
                blocks["cavity_walls"] = element_dofs(tri)
            else:
                for c in self.cavities:
                    blocks["cavity:" + c.name] = element_dofs(c.triangles)
        self.assembler = ReducedAssembler(self.dofmap, blocks)
        self._mass()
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

    # ------------------------------------------------------------------ compile
    def _global_surface(self, body: str, surface: str) -> np.ndarray:
        mesh = self.model.body(body).mesh
        if surface not in mesh.surfaces:
            raise SceneError(
                f"body {body!r} has no surface named {surface!r}; "
                f"its surfaces: {sorted(mesh.surfaces) or 'none'}"
            )
        return mesh.surfaces[surface] + self.body_offsets[body]

    def _element_blocks(self) -> list[ElementBlock]:
        blocks = []
        for body in self.model.bodies:
            mesh = body.mesh
            assigned = np.full(mesh.n_tets, -1)
            for k, ma in enumerate(body.materials):
                if ma.region == "*":
                    sel = assigned < 0
                else:
                    sel = mesh.tet_regions == mesh.region_id(ma.region)
                    if np.any(assigned[sel] >= 0):
                        raise SceneError(f"region {ma.region!r} of body {body.name!r} has two materials")
                assigned[sel] = k
            if np.any(assigned < 0):
                names = {v: n for n, v in mesh.region_names.items()}
                missing = sorted({names.get(r, str(r)) for r in mesh.tet_regions[assigned < 0]})
                raise SceneError(
                    f"body {body.name!r}: regions {missing} have no material; add a [[material]] "
                    'for each region, or one with region = "*"'
                )
            for k, ma in enumerate(body.materials):
                ids = np.flatnonzero(assigned == k)
                if len(ids) == 0:
                    continue
                kin = element_kinematics(mesh.points, mesh.tets[ids], element_ids=ids)
                kin = ElementKinematics(
                    kin.nodes + self.body_offsets[body.name],
                    kin.grads,
                    kin.weights,
                    kin.shape_values,
                )
                blocks.append(
                    ElementBlock(f"{body.name}:{ma.region}:{k}", body.name, kin, ma.law, ma.density)
                )
        return blocks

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

    def _tie_relation(self, tie) -> SlaveRelation:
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
        for b in self.blocks:
            nodes = b.kinematics.nodes
            Me = element_mass_matrices(self.rest_positions, nodes, b.density, lumped=lumped)
            self.mass_data += self.assembler.matrix_data(b.name, Me)
            d = element_dofs(nodes)
            rows.append(np.repeat(d, d.shape[1], axis=1).ravel())
            cols.append(np.tile(d, (1, d.shape[1])).ravel())
            vals.append(Me.ravel())
        # Point masses (motors): diagonal, added to the full and reduced matrices alike.
        pm_dofs, pm_vals = [], []
        for pm in self.model.point_masses:
            g = np.asarray(pm.nodes, np.int64) + self.body_offsets[pm.body]
            d = (3 * g[:, None] + np.arange(3)).ravel()
            pm_dofs.append(d)
            pm_vals.append(np.full(len(d), pm.mass / len(g)))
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
        g = np.asarray(self.model.gravity, dtype=float)
        self.gravity_force = self.mass_full @ np.tile(g, self.n_nodes)  # consistent body force
        f = np.zeros(self.n_dofs)
        for pl in self.model.point_loads:
            gn = np.asarray(pl.nodes, np.int64) + self.body_offsets[pl.body]
            np.add.at(f.reshape(-1, 3), gn, np.asarray(pl.force, float) / len(gn))
        self.point_force = f

    def _reduce_matrix_to_pattern(self, A: sp.csr_matrix) -> np.ndarray:
        """T^T A T as values in the assembler's pattern (A must fit the pattern)."""
        T = self.dofmap.T
        R = (T.T @ A @ T).tocoo()
        n = self.assembler.n
        keys = self.assembler_keys()
        k = R.row.astype(np.int64) * n + R.col
        pos = np.searchsorted(keys, k)
        if np.any(pos >= len(keys)) or np.any(keys[np.minimum(pos, len(keys) - 1)] != k):
            raise SceneError("internal: a matrix does not fit the assembly pattern")
        out = np.zeros(self.assembler.nnz)
        np.add.at(out, pos, R.data)
        return out

    def assembler_keys(self) -> np.ndarray:
        a = self.assembler
        rows = np.repeat(np.arange(a.n), np.diff(a.indptr))
        return rows * a.n + a.indices

    def _probes(self) -> ProbeMap:
        names, nodes, weights, pts = [], [], [], []
        nn_max = max((b.mesh.nodes_per_tet for b in self.model.bodies), default=4)
        for p in self.model.probes:
            mesh = self.model.body(p.body).mesh
            n, w = interpolation_weights(mesh.points, mesh.tets, p.point, what=f"probe {p.name!r}")
            pad = nn_max - n.shape[1]
            nodes.append(np.pad(n[0] + self.body_offsets[p.body], (0, pad)))
            weights.append(np.pad(w[0], (0, pad)))
            names.append(p.name)
            pts.append(np.asarray(p.point, float))
        return ProbeMap(
            tuple(names),
            np.array(nodes, dtype=np.int64).reshape(-1, nn_max),
            np.array(weights).reshape(-1, nn_max),
            np.array(pts).reshape(-1, 3),
        )

    # ------------------------------------------------------------------ states
    def rest_state(self) -> State:
        return State(self.rest_positions.copy(), np.zeros_like(self.rest_positions), 0.0)

    def positions(self, u_red: np.ndarray, load_factor: float = 1.0) -> np.ndarray:
        u = self.dofmap.expand(u_red, load_factor * self.prescribed)
        return self.rest_positions + u.reshape(-1, 3)

    def reduced(self, positions: np.ndarray) -> np.ndarray:
        return self.dofmap.reduce_displacement((positions - self.rest_positions).ravel())

    # ------------------------------------------------------------------ physics
    def elastic(self, x: np.ndarray, order: int, project: bool = True):
        """Elastic energy (J); with order >= 1 the reduced gradient, order 2 Hessian data."""
        energy = 0.0
        grad = np.zeros(self.dofmap.n_reduced) if order >= 1 else None
        hess = np.zeros(self.assembler.nnz) if order >= 2 else None
        for b in self.blocks:
            if use_fused_snh(b.law, order, project):
                # Fused numba kernel: no 9x9 tangent is formed (softquad.fem.snh_kernel).
                e_el, g_el, h_el = snh_element_terms(x, b.kinematics, b.law.mu, b.law.lam, order)
                energy += float(e_el.sum())
                if order >= 1:
                    grad += self.assembler.vector(b.name, g_el)
                if order >= 2:
                    hess += self.assembler.matrix_data(b.name, h_el)
                continue
            F = deformation_gradients(x, b.kinematics)
            m, Q = F.shape[:2]
            Ff = F.reshape(-1, 3, 3)
            psi, P, C = b.law.terms(Ff, order, project)
            energy += float(np.sum(psi.reshape(m, Q) * b.kinematics.weights))
            if order >= 1:
                P = P.reshape(m, Q, 3, 3)
                grad += self.assembler.vector(b.name, nodal_forces(P, b.kinematics))
            if order >= 2:
                C = C.reshape(m, Q, 9, 9)
                hess += self.assembler.matrix_data(b.name, element_hessians(C, b.kinematics))
        return energy, grad, hess

    def min_jacobian(self, x: np.ndarray) -> tuple[float, str]:
        """Smallest det F over all integration points, and where it is (for blow-up errors)."""
        worst, where = np.inf, ""
        for b in self.blocks:
            J = np.linalg.det(deformation_gradients(x, b.kinematics))
            i = int(np.argmin(J))
            if J.flat[i] < worst:
                worst = float(J.flat[i])
                where = f"block {b.name}, element {i // J.shape[1]}"
        return worst, where

    def cavity_volumes(self, x: np.ndarray) -> np.ndarray:
        if self._walls is not None:
            per_tri = triangle_volumes(x, self._walls)
            return np.bincount(self._wall_cavity, per_tri, minlength=len(self.cavities))
        return np.array([c.volume(x) for c in self.cavities])

    def pressure(self, x: np.ndarray, pressures: np.ndarray, order: int):
        """Potential  -sum_c p_c (V_c - V0_c), its reduced gradient and Hessian data."""
        pressures = self.check_pressures(pressures)
        if self._walls is not None:
            return self._pressure_batched(x, pressures, order)
        energy = 0.0
        grad = np.zeros(self.dofmap.n_reduced) if order >= 1 else None
        hess = np.zeros(self.assembler.nnz) if order >= 2 else None
        for c, p in zip(self.cavities, pressures, strict=True):
            if p == 0.0:
                continue
            energy -= p * (c.volume(x) - c.rest_volume)
            if order >= 1:
                grad -= p * self.assembler.vector("cavity:" + c.name, c.gradient(x))
            if order >= 2:
                hess -= p * self.assembler.matrix_data("cavity:" + c.name, c.hessian(x))
        return energy, grad, hess

    def _pressure_batched(self, x: np.ndarray, pressures: np.ndarray, order: int):
        grad = np.zeros(self.dofmap.n_reduced) if order >= 1 else None
        hess = np.zeros(self.assembler.nnz) if order >= 2 else None
        if not np.any(pressures):
            return 0.0, grad, hess
        energy = -float(pressures @ (self.cavity_volumes(x) - self._rest_volumes))
        w = -pressures[self._wall_cavity]  # per triangle
        if order >= 1:
            g = self._walls.gradient(x) * w[:, None, None]
            grad = self.assembler.vector("cavity_walls", g)
        if order >= 2:
            H = self._walls.hessian(x) * w[:, None, None]
            hess = self.assembler.matrix_data("cavity_walls", H)
        return energy, grad, hess

    def cavity_volume_gradients(self, x: np.ndarray) -> np.ndarray:
        """Reduced dV_c/du of every cavity, (n_cavities, n_reduced): the load of a unit pressure."""
        if self._walls is None:
            return np.array([self.assembler.vector("cavity:" + c.name, c.gradient(x)) for c in self.cavities])
        g = self._walls.gradient(x)
        return np.array(
            [
                self.assembler.vector("cavity_walls", g * (self._wall_cavity == c)[:, None, None])
                for c in range(len(self.cavities))
            ]
        )

    def pressure_force_reduced(self, x: np.ndarray, pressures: np.ndarray) -> np.ndarray:
        """p H^T at x (reduced): SOFA's follower load, frozen at x."""
        return -self.pressure(x, pressures, 1)[1]

    def check_pressures(self, pressures) -> np.ndarray:
        p = np.asarray(pressures, dtype=float).reshape(-1)
        if len(p) == 0 and len(self.cavities) == 0:
            return p
        if p.shape != (len(self.cavities),):
            raise SceneError(
                f"expected {len(self.cavities)} cavity pressures (Pa), one per cavity "
                f"{[c.name for c in self.cavities]}, got {len(p)}"
            )
        if not np.all(np.isfinite(p)):
            raise SceneError(f"cavity pressures must be finite numbers (Pa), got {p.tolist()}")
        return p

    def external_force_full(self, load_factor: float = 1.0) -> np.ndarray:
        """Gravity (consistent) plus point loads, full DOF vector (N)."""
        return load_factor * (self.gravity_force + self.point_force)

    def mass_matrix(self) -> sp.csr_matrix:
        return self.assembler.csr(self.mass_data)

    def total_mass(self) -> float:
        ones = np.tile([1.0, 0.0, 0.0], self.n_nodes)
        return float(ones @ (self.mass_full @ ones))
