"""The PMSQ arm scene: cavity signs (paper eq. 5), spine coupling, the four-arm scene, gravity
sag and the pressure sensitivity used by the PI predictor.

Physics checks run on the "coarse" arm mesh (~3.2k unknowns, ~1.5 s per static solve); the
four-arm invariance check is exact algebra (rotated copies) and runs on "tiny".
"""

from __future__ import annotations

import numpy as np
import pytest

from softquad.arm.geometry import CAVITY_IDS, CAVITY_SIGNS, LEFT_CAVITIES, RIGHT_CAVITIES
from softquad.arm.scene import build_arm_scene
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig

#: Paper eq. 5, rows d_i = (ex, ey, ez) signs of the demand of cavity i (columns x, y, z).
A = np.array([[1, -1, -1], [1, 1, -1], [1, -1, 1], [1, 1, 1]])

P_SINGLE = 15e3  # Pa: one cavity alone (tip moves ~2.3 mm in y on coarse: well resolved)
P_LATERAL = 30e3  # Pa: cavities 2 and 4 (tip |dY| ~ 1 cm on coarse)


def _pressures(cavities, p):
    out = np.zeros(4)
    out[[c - 1 for c in cavities]] = p
    return out


@pytest.fixture(scope="module")
def coarse():
    """(FemArmPlant, gravity state, gravity tip displacement) of the tie-coupled coarse arm."""
    asim = build_arm_plant(ExperimentConfig(level="coarse"))
    g = asim.equilibrium(np.zeros(4), load_steps=2)
    return asim, g, asim.tip_displacements(g)[0]


@pytest.fixture(scope="module")
def single_cavity_tips(coarse):
    """Tip displacement change from the gravity state with each cavity alone at P_SINGLE."""
    asim, g, dg = coarse
    out = {}
    for c in CAVITY_IDS:
        s = asim.equilibrium(_pressures([c], P_SINGLE), initial=g)
        out[c] = asim.tip_displacements(s)[0] - dg
    return out


# ---------------------------------------------------------------------------------- 1. signs
def test_demand_matrix_matches_cavity_layout():
    # Cavity i sits at sign (y, z) = CAVITY_SIGNS[i] and drives the tip the opposite way.
    for i, (sy, sz) in CAVITY_SIGNS.items():
        assert tuple(A[i - 1, 1:]) == (-sy, -sz)
    assert set(LEFT_CAVITIES) == {i for i, (sy, _) in CAVITY_SIGNS.items() if sy < 0}
    assert set(RIGHT_CAVITIES) == {i for i, (sy, _) in CAVITY_SIGNS.items() if sy > 0}


@pytest.mark.parametrize("cavity", CAVITY_IDS)
def test_single_cavity_drives_tip_along_demand_row(single_cavity_tips, cavity):
    d = single_cavity_tips[cavity]
    sy, sz = A[cavity - 1, 1], A[cavity - 1, 2]
    assert np.sign(d[1]) == sy, f"cavity {cavity}: dy = {d[1]:.3e} m"
    assert np.sign(d[2]) == sz, f"cavity {cavity}: dz = {d[2]:.3e} m"
    # Clearly above noise: each component is > 0.1 mm for 15 kPa on coarse (measured ~2.3 mm
    # in y, ~0.65 mm in z).
    assert abs(d[1]) > 1e-4 and abs(d[2]) > 1e-4


def test_single_cavities_are_mirror_images(single_cavity_tips):
    # Cavities related by the y -> -y mirror (1<->2, 3<->4) give opposite dy and equal dz;
    # by the z -> -z mirror (1<->3, 2<->4) equal dy and opposite dz. The mirror is exact for the
    # geometry but not for the unstructured mesh; the measured asymmetry is <= 2 % in y and
    # <= 6 % in z (dz is 3.5x smaller and also carries the spine's gravity preload), so the
    # bounds are 5 % and 12 %.
    d = single_cavity_tips
    for a, b in ((1, 2), (3, 4)):
        assert d[a][1] == pytest.approx(-d[b][1], rel=0.05)
        assert d[a][2] == pytest.approx(d[b][2], rel=0.12)
    for a, b in ((1, 3), (2, 4)):
        assert d[a][1] == pytest.approx(d[b][1], rel=0.05)


def test_left_and_right_pairs_bend_opposite_ways_equally(coarse):
    asim, g, dg = coarse
    left = asim.tip_displacements(asim.equilibrium(_pressures(LEFT_CAVITIES, P_SINGLE), g))[0]
    right = asim.tip_displacements(asim.equilibrium(_pressures(RIGHT_CAVITIES, P_SINGLE), g))[0]
    dl, dr = left - dg, right - dg
    assert dl[1] > 1e-3 and dr[1] < -1e-3  # left pair (2, 4) -> +y, right pair (1, 3) -> -y
    # Equal magnitude by mirror symmetry of the geometry. The mesh is unstructured and not
    # mirror symmetric; its asymmetry shows in the gravity sag, which would have dy = 0 on a
    # symmetric mesh but has |dy| / |dz| ~ 3 %; the pairs differ by ~0.5 %, bound 3 %.
    assert abs(dl[1]) == pytest.approx(abs(dr[1]), rel=0.03)
    # The vertical parts of the two cavities of a pair cancel: |dz| << |dy|.
    assert abs(dl[2]) < 0.2 * abs(dl[1]) and abs(dr[2]) < 0.2 * abs(dr[1])


# --------------------------------------------------------------------------- 4. gravity sag
def test_gravity_sags_tip_down(coarse):
    _, _, dg = coarse
    assert dg[2] < -1e-4  # measured -2.06 mm on coarse
    # The spine is a vertical plate (stiff in z, compliant in y) and gravity is along -z, so the
    # lateral drift is mesh asymmetry only.
    assert abs(dg[1]) < 0.1 * abs(dg[2])
    assert abs(dg[0]) < 0.1 * abs(dg[2])


# ------------------------------------------------------------------ 2. coupled vs conforming
def test_tied_spine_matches_conforming_mesh_on_coarse(coarse):
    """Tie-coupled spine + actuator vs one conforming mesh of the same body.

    Both are different tet4 meshes of the same solid, so they differ by discretisation error
    only. On coarse the measured differences in |tip displacement| are 1.7 % (gravity) and
    4.1 % (cavities 2, 4 at 30 kPa); the bound is 5 %. The coarse mesh is far from
    mesh-converged (see docs/arm-geometry.md); the next test checks that the two converge
    toward each other under refinement.
    """
    asim, g, dg = coarse
    conf = build_arm_plant(ExperimentConfig(level="coarse", conforming=True))
    gc = conf.equilibrium(np.zeros(4), load_steps=2)
    dgc = conf.tip_displacements(gc)[0]
    assert np.linalg.norm(dgc) == pytest.approx(np.linalg.norm(dg), rel=0.05)
    p = _pressures(LEFT_CAVITIES, P_LATERAL)
    lat = asim.tip_displacements(asim.equilibrium(p, initial=g))[0]
    latc = conf.tip_displacements(conf.equilibrium(p, initial=gc))[0]
    assert np.linalg.norm(latc) == pytest.approx(np.linalg.norm(lat), rel=0.05)
    # Same direction, too: both bend toward +y and sag.
    assert latc[1] > 0 and lat[1] > 0 and latc[2] < 0 and lat[2] < 0
    cos = lat @ latc / (np.linalg.norm(lat) * np.linalg.norm(latc))
    assert cos > 0.999


def _tied_vs_conforming_gap(level):
    tips = []
    for conforming in (False, True):
        a = build_arm_plant(ExperimentConfig(level=level, conforming=conforming))
        g = a.equilibrium(np.zeros(4))
        lat = a.equilibrium(_pressures(LEFT_CAVITIES, P_LATERAL), initial=g)
        tips.append(a.tip_displacements(lat)[0])
    return np.linalg.norm(tips[0] - tips[1]) / np.linalg.norm(tips[1])


def test_tied_and_conforming_meshes_converge_toward_each_other():
    """Measured: 4.2 % apart on coarse, 1.2 % on medium (0.1 % at the paper level)."""
    coarse_gap, medium_gap = _tied_vs_conforming_gap("coarse"), _tied_vs_conforming_gap("medium")
    assert medium_gap < 0.5 * coarse_gap
    assert medium_gap < 0.02


@pytest.mark.slow
def test_tied_spine_matches_conforming_mesh_with_quadratic_tets():
    """The accuracy statement: with 10-node tets both discretisations are close to mesh
    convergence (measured on this geometry: coarse tet10 conforming 3.669 mm sag / 17.44 mm
    lateral, tied 3.667 / 17.43, medium tet10 conforming 3.694 / 17.84, against tet4 paper-level
    3.49-3.50 / 15.2), so the tie and the conforming mesh must agree to 1 %."""
    out = {}
    for conforming in (False, True):
        a = build_arm_plant(ExperimentConfig(level="coarse", conforming=conforming, order=2))
        g = a.equilibrium(np.zeros(4))
        lat = a.equilibrium(_pressures(LEFT_CAVITIES, P_LATERAL), initial=g)
        out[conforming] = (a.tip_displacements(g)[0], a.tip_displacements(lat)[0])
    for k in range(2):
        tied, conf = out[False][k], out[True][k]
        assert np.linalg.norm(tied - conf) < 0.01 * np.linalg.norm(conf)


# ---------------------------------------------------------------------------- 3. four arms
def test_four_arm_scene_layout():
    scene = build_arm_scene(level="tiny", n_arms=4)
    assert scene.n_arms == 4
    assert scene.tip_probes == ("arm1_tip", "arm2_tip", "arm3_tip", "arm4_tip")
    assert scene.cavity_names[2] == tuple(f"arm3_cavity_{i}" for i in CAVITY_IDS)
    tips = scene.tip_rest_positions()
    r = 0.025 + scene.meshes.tip_point[0]
    expected = r * np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    np.testing.assert_allclose(tips, expected, atol=1e-12)
    # to_arm_frame undoes the placement's rotation.
    for pl in scene.placements:
        v = np.array([0.1, 0.2, 0.3])
        np.testing.assert_allclose(pl.to_arm_frame(v @ pl.rotation().T), v, atol=1e-15)


def test_four_arms_are_rotated_copies_of_the_single_arm():
    """Each arm of the quadrotor is the single arm rotated about z; gravity is along z, so in its
    own frame every arm deforms exactly as the single arm (up to round-off from the rotation and
    the solver's convergence tolerance)."""
    p = np.array([6e3, 12e3, 3e3, 9e3])
    # float64 factors: Newton's last steps are then quadratic and end far below the tolerance,
    # so the arms agree at round-off; float32 chord steps (the default) stop just below it,
    # which leaves them 2e-8 apart (the tolerance is 1e-7 of the forces).
    one = build_arm_plant(ExperimentConfig(level="tiny", factor_precision="double"))
    four = build_arm_plant(ExperimentConfig(level="tiny", n_arms=4, factor_precision="double"))
    d1 = one.tip_displacements(one.equilibrium(p, load_steps=2))
    d4 = four.tip_displacements(four.equilibrium(p, load_steps=2))
    assert d1.shape == (1, 3) and d4.shape == (4, 3)
    scale = np.linalg.norm(d4[0])
    assert scale > 1e-5
    for k in range(1, 4):
        assert np.linalg.norm(d4[k] - d4[0]) <= 1e-9 * scale, f"arm {k + 1}"
    assert np.linalg.norm(d4[0] - d1[0]) <= 1e-8 * scale
    vols = four.cavity_volumes(four.equilibrium(p, load_steps=2))
    np.testing.assert_allclose(vols, np.tile(vols[0], (4, 1)), rtol=1e-9)


# -------------------------------------------------------------------- 5. pressure sensitivity
def test_tip_pressure_sensitivity_matches_finite_differences(coarse):
    """d tip / d P at a pressurised equilibrium vs central differences of static solves.

    Central FD with h = 1 kPa: truncation error ~ h^2 |d3u/dP3| / 6, and the tip responds to
    pressure nearly linearly at ~15 kPa (single-cavity response ~0.15 mm/kPa), so the error is
    far below the 2 % bound; the Newton tolerance contributes ~1e-10 m / 2 kPa, negligible
    against ~1e-7 m/Pa * 1 kPa. Columns are compared relative to their norm (the x component is
    small and mostly second-order).
    """
    asim, g, _ = coarse
    p0 = np.array([8e3, 14e3, 4e3, 10e3])
    s0 = asim.equilibrium(p0, initial=g)
    J = asim.tip_pressure_sensitivity(s0, p0)[0]
    assert J is not None and J.shape == (3, 4)
    h = 1e3
    for c in range(4):
        e = np.zeros(4)
        e[c] = h
        up = asim.tip_displacements(asim.equilibrium(p0 + e, initial=s0))[0]
        dn = asim.tip_displacements(asim.equilibrium(p0 - e, initial=s0))[0]
        fd = (up - dn) / (2 * h)
        err = np.linalg.norm(J[:, c] - fd) / np.linalg.norm(fd)
        assert err < 0.02, f"cavity {c + 1}: J = {J[:, c]}, FD = {fd}"
        # And the sign pattern of eq. 5 in (y, z).
        assert np.sign(J[1, c]) == A[c, 1] and np.sign(J[2, c]) == A[c, 2]
