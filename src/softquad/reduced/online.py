"""The online reduced model of a System: hyper-reduced potential, loads and outputs in a.

A ReducedModel binds a ReducedModelFile (basis, ECSW weights) to the System it was built for
(the model hash is checked) and precomputes everything a step needs:

  x_loc(a) = X_loc + c_loc + V_loc a        positions of the q sampled nodes only;
  Pi(a)    = sum_blocks sum_e xi_e W_e(x_loc) - sum_c p_c sum_{t in c} xi_t (V_t(x_loc) - V_t(X));
  g(a)     = V_loc^T f_loc,  f_loc = dPi/dx_loc  (fused numba kernels, softquad.reduced.kernels);
  H(a)     = sum_e xi_e B_e^T K_e B_e + pressure stiffness (softquad.reduced.tangent_kernels:
             the exact law tangents, reduced in the kernel, and the walls' cubic volume
             polynomials; needed only when the chord iteration refreshes its tangent);
  f_ext    = B (s g - a_frame),  B = V^T M (1 (x) I3)  (r x 3), the body force (loads.py);
  outputs  = tip displacement rows (3k x r) and tip-frame nodes (NodeGather): tip positions are
             linear in a, tip frames use the reconstructed nodes as the full model does; cavity
             volumes are exact cubic polynomials of a (softquad.reduced.wall_polynomial), equal to
             the sums over all reconstructed wall triangles (cavity_volumes) to round-off.
The elastic force is the exact gradient of the weighted energy, so an energy line search and
the modified-Newton factor of softquad.reduced.newton apply unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softquad.errors import ConvergenceError, SceneError
from softquad.fem.kinematics import ElementKinematics, element_dofs
from softquad.materials import Corotational, StableNeoHookean
from softquad.physics.elasticity import ElasticityTerm
from softquad.physics.pressure import CavitySurface, triangle_volumes
from softquad.reduced import kernels, reference
from softquad.reduced.hyper import NodeGather, SampledSet, full_basis
from softquad.reduced.model_file import ReducedModelFile
from softquad.reduced.system_hash import system_model_hash
from softquad.reduced.tangent_kernels import deformation_gradient_rows, elastic_tangent
from softquad.reduced.wall_polynomial import WallPolynomial
from softquad.system.probes import best_fit_rotations
from softquad.system.system import System

__all__ = ["ReducedModel"]

_NO_WALLS = (np.zeros((0, 3), np.int64), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1))


@dataclass(frozen=True)
class _Block:
    """Sampled elements of one elastic block, on local node numbers."""

    name: str
    kind: str  # "snh" | "corotational" | "generic"
    nodes: np.ndarray  # (s, nn) local node indices
    grads: np.ndarray  # (s, Q, nn, 3)
    weights_q: np.ndarray  # (s, Q) integration weights
    xi: np.ndarray  # (s,) ECSW weights
    mu: float
    lam: float
    term: ElasticityTerm  # the same elements as a term on local nodes (Hessians, generic laws)
    sampled: SampledSet  # sqrt(xi)-scaled basis rows, for the reduced Hessian


class ReducedModel:
    """Hyper-reduced potential, loads and outputs of `system` on the basis of `rom`."""

    def __init__(self, system: System, rom: ReducedModelFile, check_hash: bool = True):
        if check_hash:
            from softquad.reduced.fingerprint import check_model_hash

            check_model_hash(rom.model_hash, system_model_hash(system), where="the reduced model")
        if rom.n_reduced != system.dofmap.n_reduced:
            raise SceneError(
                f"the reduced model has {rom.n_reduced} unknowns but the system {system.dofmap.n_reduced}; "
                "it was built for another model (softquad rom build)"
            )
        self.system = system
        self.rom = rom
        self.r = rom.n_modes
        self.V = full_basis(system.dofmap.T, rom.basis)  # (3n, r)
        self.c = (system.positions(np.zeros(system.dofmap.n_reduced)) - system.rest_positions).ravel()
        self.reduced_mass = np.ascontiguousarray(rom.reduced_mass)
        self.exact_spine_tangent = True
        self._build_sampled()
        self._build_loads()
        self._build_outputs()

    # ------------------------------------------------------------------ set-up
    def _build_sampled(self) -> None:
        sys_, rom = self.system, self.rom
        terms = {t.name: t for t in sys_.elastic_terms}
        unknown = sorted(set(rom.element_weights) - set(terms))
        if unknown:
            raise SceneError(f"the reduced model samples blocks {unknown} that this system does not have")
        glob: list[np.ndarray] = []
        for name, ws in rom.element_weights.items():
            glob.append(terms[name].kinematics.nodes[ws.ids].ravel())
        ct = sys_.cavity_term
        walls = None if ct is None else ct.walls
        if rom.triangle_weights:
            if walls is None:
                raise SceneError("the reduced model samples cavity walls but the system has none")
            ws_t = rom.triangle_weights["cavity_walls"]
            glob.append(walls.triangles[ws_t.ids].ravel())
        nodes = np.unique(np.concatenate(glob)) if glob else np.zeros(0, np.int64)
        local = np.full(sys_.n_nodes, -1, dtype=np.int64)
        local[nodes] = np.arange(len(nodes))
        self.sampled_nodes = nodes
        dofs = (3 * nodes[:, None] + np.arange(3)).ravel()
        self.rows_loc = np.ascontiguousarray(self.V[dofs])  # (3q, r)
        self.base_loc = np.ascontiguousarray(sys_.rest_positions[nodes] + self.c[dofs].reshape(-1, 3))
        self.blocks: list[_Block] = []
        for name, ws in rom.element_weights.items():
            t = terms[name]
            kin = t.kinematics
            ids = ws.ids
            ln = np.ascontiguousarray(local[kin.nodes[ids]])
            sub = ElementKinematics(ln, kin.grads[ids], kin.weights[ids], kin.shape_values)
            law = t.law
            kind = (
                "snh"
                if type(law) is StableNeoHookean
                else "corotational"
                if type(law) is Corotational
                else "generic"
            )
            sub_term = ElasticityTerm(name, t.body, sub, law, t.density)
            sampled = SampledSet.build(name, np.arange(len(ids)), ws.weights, element_dofs(ln), self.rows_loc)
            self.blocks.append(
                _Block(
                    name,
                    kind,
                    ln,
                    np.ascontiguousarray(kin.grads[ids]),
                    np.ascontiguousarray(kin.weights[ids]),
                    np.asarray(ws.weights, float),
                    float(getattr(law, "mu", 0.0)),
                    float(getattr(law, "lam", 0.0)),
                    sub_term,
                    sampled,
                )
            )
        self._fuse_blocks()
        self.n_cavities = sys_.n_cavities
        self._walls = None
        self._wall_poly: WallPolynomial | None = None
        if rom.triangle_weights:
            assert ct is not None and walls is not None
            ids = rom.triangle_weights["cavity_walls"].ids
            xi = np.asarray(rom.triangle_weights["cavity_walls"].weights, float)
            tri = np.ascontiguousarray(local[walls.triangles[ids]])
            surf = CavitySurface("sampled walls", tri, walls.N, walls.dxi, walls.deta, walls.w, 0.0)
            rest = triangle_volumes(sys_.rest_positions[nodes], surf)  # V_t at rest (the V0 share)
            self._walls = (
                surf,
                xi,
                np.asarray(ct.wall_cavity[ids], np.int64),
                np.ascontiguousarray(rest),
                SampledSet.build("walls", np.arange(len(ids)), xi, element_dofs(tri), self.rows_loc),
            )
            quad = (walls.N, walls.dxi, walls.deta, walls.w)
            poly = (self.base_loc, self.rows_loc, tri, *quad, xi, self._walls[2], self.n_cavities)
            self._wall_poly = WallPolynomial.build(*poly)

    def _fuse_blocks(self) -> None:
        """All sampled elements of one law in one array set (per-element mu, lam; weights
        times xi), so that one kernel call evaluates everything (kernels.fused_potential)."""
        generic = [b.name for b in self.blocks if b.kind == "generic"]
        if generic:
            raise SceneError(
                f"the reduced model supports Stable Neo-Hookean and corotational blocks; {generic} use "
                "another law: use the full FEM plant for them"
            )
        nn = {b.nodes.shape[1] for b in self.blocks} or {4}
        Q = {b.weights_q.shape[1] for b in self.blocks} or {1}
        if len(nn) > 1 or len(Q) > 1:
            raise SceneError("the reduced model needs one element type (all tet4 or all tet10)")
        nn_, Q_ = nn.pop(), Q.pop()

        def fuse(kind: str):
            bs = [b for b in self.blocks if b.kind == kind]
            if not bs:
                return (
                    np.zeros((0, nn_), np.int64),
                    np.zeros((0, Q_, nn_, 3)),
                    np.zeros((0, Q_)),
                    np.zeros(0),
                    np.zeros(0),
                )
            return (
                np.ascontiguousarray(np.vstack([b.nodes for b in bs])),
                np.ascontiguousarray(np.concatenate([b.grads for b in bs])),
                np.ascontiguousarray(np.concatenate([b.weights_q * b.xi[:, None] for b in bs])),
                np.concatenate([np.full(len(b.xi), b.mu) for b in bs]),
                np.concatenate([np.full(len(b.xi), b.lam) for b in bs]),
            )

        self._snh = self._snh_nominal = fuse("snh")
        self._cor = self._cor_nominal = fuse("corotational")
        # dF/da of every sampled integration point in kernel order (Stable Neo-Hookean first) and
        # its transpose: the elastic tangent's Galerkin product is one GEMM (tangent_kernels).
        D = np.vstack([deformation_gradient_rows(self.rows_loc, f[0], f[1]) for f in (self._snh, self._cor)])
        self._tangent_rows = (D, np.ascontiguousarray(D.T))

    def set_stiffness_scales(self, snh: float = 1.0, corotational: float = 1.0) -> None:
        """Scale the moduli of every Stable Neo-Hookean block (the silicone) and every
        corotational block (the spine) by these factors: both energies are homogeneous of
        degree 1 in (mu, lam) (alpha = 1 + mu / (lam + mu) does not change), so this scales
        their element energies, forces and tangents exactly (domain randomisation). The basis
        and the weights stay those of the nominal model."""
        if not (snh > 0 and corotational > 0 and np.isfinite(snh) and np.isfinite(corotational)):
            raise SceneError(f"stiffness scales must be positive, got {snh!r}, {corotational!r}")
        for name, base, s in (("_snh", self._snh_nominal, snh), ("_cor", self._cor_nominal, corotational)):
            nodes, grads, W, mu, lam = base
            setattr(self, name, (nodes, grads, W, mu * s, lam * s))

    def _build_loads(self) -> None:
        sys_ = self.system
        n = sys_.n_nodes
        unit = np.zeros((3 * n, 3))
        for i in range(3):
            unit[i::3, i] = 1.0
        self.body_force = np.ascontiguousarray(self.V.T @ (sys_.mass_full @ unit))  # (r, 3), kg m
        self.gravity = np.asarray(sys_.model.gravity, float)
        self.rayleigh = (float(sys_.model.rayleigh_mass), float(sys_.model.rayleigh_stiffness))

    def _build_outputs(self) -> None:
        sys_ = self.system
        P = sys_.probes
        k = len(P.names)
        tip = np.zeros((k, 3, self.r))
        tip0 = np.zeros((k, 3))
        for j in range(k):
            for nd, w in zip(P.nodes[j], P.weights[j], strict=True):
                tip[j] += w * self.V[3 * nd : 3 * nd + 3]
                tip0[j] += w * self.c[3 * nd : 3 * nd + 3]
        self.tip_rows = np.ascontiguousarray(tip.reshape(3 * k, self.r))
        self.tip_constant = tip0  # (k, 3) prescribed part of the tip displacement
        self.frame_gather = NodeGather.build(P.frame_nodes.ravel(), sys_.rest_positions, self.V, self.c)
        fl = np.ascontiguousarray(np.searchsorted(self.frame_gather.nodes, P.frame_nodes))
        self._frame_local = fl  # (k, p)
        self._frame_rest = np.ascontiguousarray(P.frame_rest_offsets, dtype=float)
        ct = sys_.cavity_term
        self._volume = None
        self._volume_poly: WallPolynomial | None = None
        if ct is not None and ct.walls is not None:
            w = ct.walls
            g = NodeGather.build(w.triangles.ravel(), sys_.rest_positions, self.V, self.c)
            tri = np.ascontiguousarray(np.searchsorted(g.nodes, w.triangles))
            self._volume = (g, tri, w, np.asarray(ct.wall_cavity, np.int64))
            # All cavity volumes as cubic polynomials of a (wall_polynomial; weights one): the
            # outputs' volumes without reconstructing every wall node.
            quad = (w.N, w.dxi, w.deta, w.w)
            self._volume_poly = WallPolynomial.build(
                g.base, g.rows, tri, *quad, np.ones(len(tri)), self._volume[3], self.n_cavities
            )

    # ------------------------------------------------------------------ potential
    def sampled_positions(self, a: np.ndarray) -> np.ndarray:
        return self.base_loc + (self.rows_loc @ a).reshape(-1, 3)

    def kernel_arguments(self, pressures: np.ndarray) -> tuple:
        """The arrays of kernels.fused_potential after (a, order) under these cavity pressures
        (Pa): sampled nodes, both laws' element sets, the sampled wall triangles."""
        if self._walls is not None:
            surf, xi, cav, rest, _ = self._walls
            scale = -np.asarray(pressures, float)[cav] * xi
            tri, N, dxi, deta, qw = surf.triangles, surf.N, surf.dxi, surf.deta, surf.w
        else:
            tri, N, dxi, deta, qw = _NO_WALLS
            scale = rest = np.zeros(0)
        return (self.base_loc, self.rows_loc, *self._snh, *self._cor, tri, N, dxi, deta, qw, scale, rest)

    def potential(self, a: np.ndarray, order: int, pressures: np.ndarray):
        """(Pi, g (r,) | None, H (r, r) | None) at reduced coordinates a under cavity pressures
        (Pa). An inverted element gives an infinite energy, so that the line search backs off."""
        pot = self.kernel_arguments(pressures)
        E, g, ok = kernels.fused_potential(a, pot[0], pot[1], order, *pot[2:])  # type: ignore[call-arg]
        if not ok:
            return np.inf, np.full(self.r, np.nan), None
        H = self.tangent(a, pressures) if order >= 2 else None
        return E, (g if order >= 1 else None), H

    def tangent(self, a: np.ndarray, pressures: np.ndarray) -> np.ndarray:
        """Hyper-reduced Newton matrix (r, r): elastic tangents (tangent_kernels.elastic_tangent)
        plus the exact pressure stiffness."""
        H_el, H_p = self.tangent_parts(a, pressures)
        return H_el if H_p is None else H_el + H_p

    def tangent_parts(self, a: np.ndarray, pressures: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(elastic tangent, pressure stiffness or None) at a: the pressure stiffness
        -p d2V/dx2 is indefinite, and the plant drops it where it makes the Newton matrix
        indefinite (as the full solver's "projected_no_pressure" fallback does).

        The elastic tangent is exact for both laws (the spine's corotational tangent with its
        rotation-variant part: with the fixed-rotation stiffness, exact_spine_tangent = False,
        the chord iterations converge at a linear rate of about 0.3 once the spine rotates);
        both parts come from softquad.reduced.tangent_kernels."""
        a = np.ascontiguousarray(a, dtype=float)
        H = elastic_tangent(  # type: ignore[call-arg]
            a,
            self.base_loc,
            self.rows_loc,
            *self._snh,
            *self._cor,
            *self._tangent_rows,
            not self.exact_spine_tangent,
        )
        if self._wall_poly is None or not np.any(pressures):
            return H, None
        return H, self._wall_poly.stiffness(a, pressures)

    def reference_tangent_parts(self, a: np.ndarray, pressures: np.ndarray):
        """tangent_parts through the laws' NumPy code (softquad.reduced.reference)."""
        return reference.reference_tangent_parts(self, a, pressures)

    def reference_potential(self, a: np.ndarray, order: int, pressures: np.ndarray):
        """The same potential through the terms' own vectorised element code (exact element
        Hessians): the reference the fused kernels are tested against."""
        return reference.reference_potential(self, a, order, pressures)

    def elastic_tangent(self, a: np.ndarray) -> np.ndarray:
        """Reduced elastic tangent (PSD-projected elements), for stiffness-proportional damping."""
        x = self.sampled_positions(a)
        H = np.zeros((self.r, self.r))
        for b in self.blocks:
            _, _, h_el = b.term.element_values(x, 2, project=True)
            H += np.asarray(b.sampled.reduce(matrices=h_el)[2])
        return H

    def pressure_load(self, a: np.ndarray, pressures: np.ndarray) -> np.ndarray:
        """Reduced pressure load (r,) (minus the gradient of the pressure potential), N."""
        if self._walls is None or not np.any(pressures):
            return np.zeros(self.r)
        # The derivative of the sampled walls' cubic volume polynomials (wall_polynomial).
        assert self._wall_poly is not None
        return self._wall_poly.load(a, pressures)

    def external_force(self, acceleration: np.ndarray) -> np.ndarray:
        """Reduced load (r,) of a uniform body acceleration field (m/s^2), e.g. g - a_frame."""
        return self.body_force @ np.asarray(acceleration, float)

    # ------------------------------------------------------------------ outputs
    def tip_displacements(self, a: np.ndarray) -> np.ndarray:
        """(k, 3) probe displacements (model frame), m."""
        return (self.tip_rows @ a).reshape(-1, 3) + self.tip_constant

    def tip_velocities(self, v: np.ndarray) -> np.ndarray:
        return (self.tip_rows @ v).reshape(-1, 3)

    def tip_rotations(self, a: np.ndarray) -> np.ndarray:
        p = self.frame_gather.positions(a)[self._frame_local]
        return best_fit_rotations(self._frame_rest, p - p.mean(axis=1, keepdims=True))

    def cavity_volumes(self, a: np.ndarray) -> np.ndarray:
        if self._volume is None:
            return np.zeros(0)
        g, tri, w, cav = self._volume
        return kernels.triangle_volumes(g.positions(a), tri, w.N, w.dxi, w.deta, w.w, cav, self.n_cavities)

    def outputs(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tip displacements (k, 3), tip rotations (k, 3, 3), cavity volumes (c,)): volumes
        from their cubic polynomials in a (equal to cavity_volumes to round-off), rotations in
        one kernel call (kernels.tip_frames); rotations fall back to the SVD where the patch's
        cross-covariance is singular or reflected."""
        if self._volume_poly is None:
            return self.tip_displacements(a), self.tip_rotations(a), np.zeros(0)
        a = np.asarray(a, dtype=float)
        fg = self.frame_gather
        rot = kernels.tip_frames(a, fg.base, fg.rows, self._frame_local, self._frame_rest)
        if not np.all(np.isfinite(rot)):
            rot = self.tip_rotations(a)
        return self.tip_displacements(a), rot, self._volume_poly.volumes(a)

    def positions(self, a: np.ndarray) -> np.ndarray:
        """All nodal positions (n, 3) (the mesh reconstruction, for VTU output), m."""
        return self.system.rest_positions + (self.V @ a + self.c).reshape(-1, 3)

    def velocities(self, v: np.ndarray) -> np.ndarray:
        """All nodal velocities (n, 3) of reduced velocities v, m/s."""
        return (self.V @ v).reshape(-1, 3)

    def project(self, positions: np.ndarray) -> np.ndarray:
        """Reduced coordinates of a full state: the M-orthogonal projection a = Phi^T M u."""
        u = self.system.reduced(positions)
        return np.linalg.solve(self.reduced_mass, self.rom.basis.T @ (self.system.mass_reduced @ u))

    def project_velocity(self, velocities: np.ndarray) -> np.ndarray:
        v = self.system.reduced_velocity(velocities)
        return np.linalg.solve(self.reduced_mass, self.rom.basis.T @ (self.system.mass_reduced @ v))


def check_finite_state(a: np.ndarray, where: str) -> None:
    if not np.all(np.isfinite(a)):
        raise ConvergenceError(f"{where}: the reduced state is not finite")
