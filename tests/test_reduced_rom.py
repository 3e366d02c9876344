"""The reduced-order arm (stage B): training, build, online kernels, RomArmPlant.

A tiny-mesh reduced model is trained once (a few full FEM runs) and kept in pytest's cache,
keyed by the model hash and the settings, so later sessions reuse it.
Reference values are the full model's: the terms' own element code, the Galerkin projection of
the full gradient, full FEM trajectories on inputs that were not in the training set.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from softquad.arm.scene import build_arm_scene
from softquad.control.periodic import periodic_pressures
from softquad.errors import SceneError
from softquad.model.state import Control, FrameMotion, State
from softquad.plants.fem import FemArmPlant
from softquad.plants.rom import RomArmPlant
from softquad.reduced.arm_rom import SNAPSHOTS, cached_arm_rom
from softquad.reduced.build import BuildConfig
from softquad.reduced.model_file import WeightSet, load_reduced_model
from softquad.reduced.system_hash import system_model_hash
from softquad.reduced.training import TrainingConfig

TINY_TRAINING = TrainingConfig(
    static_levels=2,
    static_patterns=((2, 4), (1, 3), (1, 2, 3, 4)),
    n_sequences=2,
    sequence_s=1.0,
    dt_s=0.05,
    n_hub_sequences=1,
    workers=1,
)
TINY_BUILD = BuildConfig(pod_tolerance=1e-7, ecsw_tolerance=1e-3, wall_tolerance=1e-3)


def tiny_rom_dir(config) -> str:
    root = config.cache.mkdir("softquad_tiny_rom")
    return str(cached_arm_rom(root, "tiny", 1, training=TINY_TRAINING, build=TINY_BUILD, show_progress=False))


@pytest.fixture(autouse=True)
def _one_blas_thread():
    with threadpool_limits(1, user_api="blas"):
        yield


@pytest.fixture(scope="module")
def rom_dir(request):
    return tiny_rom_dir(request.config)


@pytest.fixture(scope="module")
def scene():
    return build_arm_scene(level="tiny")


@pytest.fixture(scope="module")
def plant(scene, rom_dir):
    return RomArmPlant(scene, rom_dir)


@pytest.fixture(scope="module")
def fem(scene):
    p = FemArmPlant(scene)
    return p, p.equilibrium(load_steps=2)


def test_model_file_holds_training_record_and_snapshots(rom_dir):
    rom = load_reduced_model(rom_dir)
    t = rom.training
    assert t["inputs"]["p_max_pa"] == TINY_TRAINING.p_max_pa and t["inputs"]["seed"] == 0
    assert [r["kind"] for r in t["runs"]] == [
        "gravity",
        "static",
        "static",
        "static",
        "sequence",
        "sequence",
        "hub",
    ]
    assert all(r["failure"] == "" for r in t["runs"])
    with np.load(f"{rom_dir}/{SNAPSHOTS}") as s:
        assert s["u"].shape == (t["snapshots"], rom.n_reduced)
        assert s["pressures_pa"].max() <= TINY_TRAINING.p_max_pa and s["pressures_pa"].min() >= 0
        hub = s["run"] == 6
        assert np.abs(s["acceleration_mps2"][hub]).max() > 0 and not np.any(s["acceleration_mps2"][~hub])
    assert rom.training["build"]["ecsw_relative_residual"] <= TINY_BUILD.ecsw_tolerance


def test_loading_against_another_model_names_what_differs(rom_dir):
    other = build_arm_scene(level="tiny", materials="physical")
    with pytest.raises(SceneError, match="materials"):
        RomArmPlant(other, rom_dir)
    moved = build_arm_scene(level="tiny", gravity=np.array([0.0, 0.0, -1.62]))
    with pytest.raises(SceneError, match="gravity"):
        RomArmPlant(moved, rom_dir)


def test_fused_kernels_equal_the_terms_element_code(plant):
    m = plant.model
    a = plant.equilibrium_reduced([0.0, 40e3, 0.0, 20e3])[0]
    p = np.array([10e3, 30e3, 0.0, 20e3])
    E, g, H = m.potential(a, 2, p)
    E2, g2, H2 = m.reference_potential(a, 2, p)
    assert pytest.approx(E2, rel=1e-12) == E
    np.testing.assert_allclose(g, g2, rtol=0, atol=1e-10 * np.abs(g2).max())
    # The tangent is exact for the silicone and SOFA's fixed-rotation stiffness for the spine;
    # at rest both are exact.
    H0, Hr0 = m.potential(np.zeros(m.r), 2, p)[2], m.reference_potential(np.zeros(m.r), 2, p)[2]
    np.testing.assert_allclose(H0, Hr0, rtol=0, atol=1e-10 * np.abs(Hr0).max())
    assert np.abs(H - H2).max() < 0.05 * np.abs(H2).max()
    # Energy and gradient agree to second order (central differences).
    d = np.random.default_rng(0).normal(size=m.r)
    d *= 1e-3 * np.linalg.norm(a) / np.linalg.norm(d)
    fd = (m.potential(a + d, 0, p)[0] - m.potential(a - d, 0, p)[0]) / 2
    assert fd == pytest.approx(g @ d, rel=1e-6)


def test_unit_weights_reproduce_the_galerkin_projection(scene, rom_dir):
    """With every element and triangle at weight 1, the reduced gradient is Phi^T g_full."""
    rom = load_reduced_model(rom_dir)
    sys_ = RomArmPlant(scene, rom).arm_system
    allw = {
        t.name: WeightSet(
            np.arange(len(t.kinematics.nodes)), np.ones(len(t.kinematics.nodes)), len(t.kinematics.nodes)
        )
        for t in sys_.elastic_terms
    }
    k = len(sys_.cavity_term.walls.triangles)
    full = dataclasses.replace(
        rom, element_weights=allw, triangle_weights={"cavity_walls": WeightSet(np.arange(k), np.ones(k), k)}
    )
    rp = RomArmPlant(scene, full, arm_system=sys_)
    m = rp.model
    p = np.array([20e3, 0.0, 35e3, 5e3])
    a = rp.equilibrium_reduced(p)[0]
    x = m.positions(a)
    terms = [*sys_.elastic_terms, sys_.cavity_term]
    g_full = sys_.evaluate_at(x, 1, control=Control(p), terms=terms).gradient
    g = m.potential(a, 1, p)[1]
    np.testing.assert_allclose(g, rom.basis.T @ g_full, rtol=0, atol=1e-9 * np.abs(g).max())
    np.testing.assert_allclose(m.cavity_volumes(a), sys_.cavity_volumes(x), rtol=1e-12)


def test_hub_acceleration_equal_to_gravity_cancels_the_load(plant):
    """Body load M (g - a): a hub accelerating at g (free fall) leaves the arm unloaded."""
    plant.reset()
    g = plant.model.gravity
    obs = plant.step(Control(np.zeros(4), frame=FrameMotion(linear_acceleration=g)), 0.05)
    np.testing.assert_allclose(obs.tip_displacements_m, 0.0, atol=1e-12)
    obs = plant.step(Control(np.zeros(4), frame=FrameMotion(linear_acceleration=np.zeros(3))), 0.05)
    assert obs.tip_displacements_m[0, 2] < -1e-5  # gravity acts again


def _errors(fem_obs, rom_obs):
    tf = np.array([o.tip_displacements_m[0] for o in fem_obs])
    tr = np.array([o.tip_displacements_m[0] for o in rom_obs])
    exc = np.linalg.norm(tf - tf[0], axis=1).max()
    err = np.linalg.norm(tf - tr, axis=1)
    vf = np.array([o.cavity_volumes_m3 for o in fem_obs])
    vr = np.array([o.cavity_volumes_m3 for o in rom_obs])
    return err.max() / exc, np.sqrt(np.mean(err**2)) / exc, np.abs(vr / vf - 1).max()


def test_rom_follows_the_full_fem_on_a_held_out_periodic_input(plant, fem):
    """A periodic signal (paper eq. 2-3 at 0.5 Hz, 35 +- 30 kPa) that is not in the training
    set: the issue's targets, tip error <= 2 % of the largest excursion, volumes <= 2 %."""
    fp, g = fem
    dt = 0.05
    ps = [periodic_pressures(k * dt, 30e3, 35e3, 0.5) for k in range(1, 31)]
    fp.reset(State(g.positions, np.zeros_like(g.velocities), 0.0))
    plant.reset(State(g.positions, np.zeros_like(g.velocities), 0.0))
    fo = [fp.step(Control(p), dt) for p in ps]
    ro = [plant.step(Control(p), dt) for p in ps]
    e_max, e_rms, e_vol = _errors(fo, ro)
    assert e_max <= 0.02 and e_rms <= 0.02 and e_vol <= 0.02
    np.testing.assert_allclose(ro[-1].tip_rotations, fo[-1].tip_rotations, atol=0.02)


def test_static_equilibrium_matches_the_full_fem(plant, fem):
    fp, g = fem
    p = np.array([0.0, 45e3, 0.0, 45e3])
    s = fp.equilibrium(p, initial=g)
    d_fem = fp.tip_displacements(s)[0] - fp.tip_displacements(g)[0]
    a = plant.equilibrium_reduced(p)
    d_rom = (
        plant.model.tip_displacements(a[0])[0]
        - plant.model.tip_displacements(plant.equilibrium_reduced()[0])[0]
    )
    assert np.linalg.norm(d_rom - d_fem) <= 0.02 * np.linalg.norm(d_fem)


def test_save_restore_gives_identical_branches(plant):
    plant.reset()
    for k in range(3):
        plant.step([0.0, 10e3 * k, 0.0, 5e3], 0.05)
    saved = plant.save_state()
    a = [plant.step([20e3, 0.0, 10e3, 0.0], 0.05).tip_positions_m for _ in range(3)]
    plant.restore_state(saved)
    b = [plant.step([20e3, 0.0, 10e3, 0.0], 0.05).tip_positions_m for _ in range(3)]
    np.testing.assert_array_equal(np.array(a), np.array(b))


def test_four_arms_feel_the_hub_acceleration_in_their_own_frames(plant, rom_dir):
    """Arm k sits at yaw k 90 deg, so a hub acceleration a (model frame) is R_k^T a in its frame:
    along x it is +x for arm 1, -y for arm 2, -x for arm 3, +y for arm 4."""
    quad = build_arm_scene(level="tiny", n_arms=4)
    p4 = RomArmPlant(quad, rom_dir)
    assert p4.n_inputs == 16
    assert system_model_hash(p4.arm_system).total == load_reduced_model(rom_dir).model_hash.total
    pressures = [0.0, 30e3, 0.0, 10e3]
    d4 = p4.step(Control(np.tile(pressures, 4), frame=FrameMotion(linear_acceleration=[3.0, 0.0, 0.0])), 0.05)
    for k, acc in enumerate(([3.0, 0, 0], [0, -3.0, 0], [-3.0, 0, 0], [0, 3.0, 0])):
        plant.reset()
        d1 = plant.step(Control(pressures, frame=FrameMotion(linear_acceleration=acc)), 0.05)
        np.testing.assert_allclose(d4.tip_positions_m[k], d1.tip_positions_m[0], rtol=0, atol=1e-12)
    x = p4.positions()
    assert x.shape == (p4.system.n_nodes, 3)
    # The reconstructed scene projects back onto the same reduced coordinates.
    a, _ = p4.reduced_from_state(p4.state)
    np.testing.assert_allclose(a, p4.a, rtol=0, atol=1e-9 * np.abs(p4.a).max())


def test_new_build_settings_reuse_the_cached_snapshots(request, rom_dir, monkeypatch):
    """Another POD/ECSW setting on the same training re-uses the cached model's snapshots (the
    FEM runs are deterministic), so a tolerance change costs seconds, not the training runs."""
    import softquad.reduced.arm_rom as arm_rom

    def no_training(*a, **k):
        raise AssertionError("the training runs were repeated")

    monkeypatch.setattr(arm_rom, "collect_snapshots", no_training)
    root = request.config.cache.mkdir("softquad_tiny_rom")
    other = BuildConfig(pod_tolerance=1e-5, ecsw_tolerance=2e-3, wall_tolerance=2e-3)
    again = cached_arm_rom(root, "tiny", 1, training=TINY_TRAINING, build=other, show_progress=False)
    assert again != rom_dir
    with np.load(rom_dir + "/" + SNAPSHOTS) as a, np.load(again / SNAPSHOTS) as b:
        np.testing.assert_array_equal(a["u"], b["u"])
        np.testing.assert_array_equal(a["pressures_pa"], b["pressures_pa"])
    first, second = load_reduced_model(rom_dir), load_reduced_model(again)
    assert second.pod_tolerance == 1e-5 and second.n_modes < first.n_modes
    assert second.training["runs"] == first.training["runs"]
