"""Ties between separately meshed bodies vs a single conforming mesh.

A cantilever 0.2 x 0.02 x 0.02 m under gravity, split at x = L/2 into two box meshes.
- "coincident": both halves use the same hex size, so the two halves together are exactly the
  single mesh (box_mesh's Kuhn split is translation invariant) and the interface nodes pair
  up: merged DOFs give the single-mesh answer to round-off.
- "embedded": the right half is refined 2x, and its interface nodes are slaves interpolated in
  the coarse left half. The Kuhn split of a 2x refined grid nests in the coarse one, so the
  slaves reproduce the coarse trace exactly and the tied space is conforming, with
      V_coarse  subset  V_tied  subset  V_fine   (single meshes, coarse / fine everywhere).
  For a linear problem the Ritz solution's compliance f.u grows with the space, so
      f.u(coarse) <= f.u(tied) <= f.u(fine)
  is the discretisation bound the tied answer must satisfy (not a tuned tolerance).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import beam_mesh, external_force_full, static_solve

from softquad.materials import LinearElastic
from softquad.mesh import to_tet10
from softquad.mesh.generate import box_mesh
from softquad.model.model import Body, Fixed, MaterialAssignment, Model, Tie
from softquad.system import System

L, B, H = 0.2, 0.02, 0.02
LAW = LinearElastic.from_youngs(1.0e6, 0.3)
RHO = 1000.0
GRAVITY = np.array([0.0, 0.0, -9.81])


def material():
    return (MaterialAssignment(LAW, RHO),)


def solve(model):
    system = System(model)
    state = static_solve(system)
    u = state.positions - system.rest_positions
    compliance = float(external_force_full(system) @ u.ravel())
    return system, u, compliance


def single(divisions, order):
    mesh = beam_mesh(L, B, H, divisions, order)
    model = Model(
        bodies=(Body("beam", mesh, material()),),
        fixed=(Fixed("beam", mesh.node_sets["x_min"]),),
        gravity=GRAVITY,
    )
    sim, u, c = solve(model)
    return float(-u[mesh.node_sets["x_max"], 2].mean()), c


def halves(left_div, right_div, order, kind):
    left = box_mesh((L / 2, B, H), left_div)
    right = box_mesh((L / 2, B, H), right_div, origin=(L / 2, 0.0, 0.0))
    if order == 2:
        left, right = to_tet10(left), to_tet10(right)
    model = Model(
        bodies=(Body("left", left, material()), Body("right", right, material())),
        fixed=(Fixed("left", left.node_sets["x_min"]),),
        ties=(Tie("right", right.node_sets["x_min"], "left", kind=kind),),
        gravity=GRAVITY,
    )
    sim, u, c = solve(model)
    off = sim.body_offsets["right"]
    return float(-u[off + right.node_sets["x_max"], 2].mean()), c, sim, u, left, right


@pytest.mark.parametrize("order", [1, 2], ids=["tet4", "tet10"])
def test_coincident_tie_equals_single_mesh(order):
    w_single, c_single = single((8, 2, 2), order)
    w_tied, c_tied, *_ = halves((4, 2, 2), (4, 2, 2), order, "coincident")
    print(f"coincident tie: tip sag relative difference {w_tied / w_single - 1:.2e}")
    assert abs(w_tied / w_single - 1.0) < 1e-10
    assert abs(c_tied / c_single - 1.0) < 1e-10


def tet_values(points, tets, values, query):
    """Brute-force interpolation of nodal values at query points (tet4 or straight tet10)."""
    out = np.empty((len(query), values.shape[1]))
    corners = points[tets[:, :4]]
    D = np.transpose(corners[:, 1:] - corners[:, :1], (0, 2, 1))
    for i, q in enumerate(query):
        lam = np.linalg.solve(D, (q - corners[:, 0])[..., None])[..., 0]
        bary = np.column_stack([1.0 - lam.sum(1), lam])
        t = int(np.argmax(bary.min(1)))
        assert bary[t].min() > -1e-10
        lb = bary[t]
        if tets.shape[1] == 4:
            N = lb
        else:
            edges = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]
            N = np.concatenate([lb * (2 * lb - 1), [4 * lb[a] * lb[b] for a, b in edges]])
        out[i] = N @ values[tets[t]]
    return out


@pytest.mark.parametrize("order", [1, 2], ids=["tet4", "tet10"])
def test_embedded_tie_between_coarse_and_fine(order):
    coarse = (8, 2, 2)
    fine = (16, 4, 4)
    w_c, c_c = single(coarse, order)
    w_f, c_f = single(fine, order)
    w_t, c_t, sim, u, left, right = halves((4, 2, 2), (8, 4, 4), order, "embedded")
    print(
        f"tet{4 if order == 1 else 10} sag: coarse {w_c:.6e}, tied {w_t:.6e}, fine {w_f:.6e}; "
        f"compliance coarse/tied/fine {c_c:.6e} {c_t:.6e} {c_f:.6e}"
    )
    # Nested conforming spaces: compliance bound (with round-off slack).
    assert c_c <= c_t * (1 + 1e-9)
    assert c_t <= c_f * (1 + 1e-9)
    assert c_c < c_t < c_f  # refining half the beam gains something, but not everything
    # The tip sag lies within the coarse-fine discretisation range (it converges with them).
    lo, hi = min(w_c, w_f), max(w_c, w_f)
    assert lo - 1e-3 * hi <= w_t <= hi + 1e-3 * hi
    # Dofmap: every slave node's displacement is the master interpolation, exactly.
    off = sim.body_offsets["right"]
    slaves = right.node_sets["x_min"]
    u_left = u[: left.n_nodes]
    expected = tet_values(left.points, left.tets, u_left, right.points[slaves])
    scale = np.abs(u).max()
    np.testing.assert_allclose(u[off + slaves], expected, rtol=0, atol=1e-12 * scale)


def test_restrict_is_the_transpose_product_bit_for_bit():
    """DofMap.restrict uses T^T made once (a CSR matrix) instead of a transposed view per call:
    on an embedded tie (slave rows with several weighted masters, so sums of several terms per
    reduced DOF) the reduced vectors are the view's bit for bit."""
    left = box_mesh((L / 2, B, H), (4, 2, 2))
    right = box_mesh((L / 2, B, H), (3, 2, 2), origin=(L / 2, 0.0, 0.0))
    model = Model(
        bodies=(Body("left", left, material()), Body("right", right, material())),
        fixed=(Fixed("left", left.node_sets["x_min"]),),
        ties=(Tie("right", right.node_sets["x_min"], "left", kind="embedded"),),
        gravity=GRAVITY,
    )
    dofmap = System(model).dofmap
    assert (np.diff(dofmap.T.indptr) > 1).any()  # slaves with several masters
    rng = np.random.default_rng(1)
    for _ in range(3):
        g = rng.standard_normal(dofmap.n_full) * 10.0 ** rng.integers(-8, 8, dofmap.n_full)
        assert np.array_equal(dofmap.restrict(g), dofmap.T.T @ g)
