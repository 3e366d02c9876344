"""The PMSQ arm plant of the experiments, and how its deformed mesh is written for ParaView."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from softquad.arm.scene import build_arm_scene
from softquad.experiments.config import ExperimentConfig
from softquad.integrators import ImplicitEuler
from softquad.plants.fem import FemArmPlant
from softquad.solvers.newton import HOLD_ACROSS_STEPS, NewtonOptions
from softquad.system.system import System

if TYPE_CHECKING:
    from softquad.plants.rom import RomArmPlant

__all__ = ["ArmOutput", "OutputMesh", "build_arm_plant", "full_unknowns", "is_rom", "rom_folder"]


def rom_folder(config: ExperimentConfig, show_progress: bool = True) -> Path:
    """The reduced model folder of a ROM run: config.rom, else the cached default ROM of the
    configured mesh (built on first use, with a progress bar; softquad.reduced.arm_rom)."""
    if config.rom is not None:
        return Path(config.rom)
    from softquad.reduced.arm_rom import default_rom

    return default_rom(config.level, config.order, config.materials, show_progress=show_progress)


def build_arm_plant(config: ExperimentConfig, show_progress: bool = True) -> FemArmPlant | RomArmPlant:
    """The plant of the configured arm(s): mesh level, order, materials, 1 or 4 arms; the full
    FEM (config.plant "fem") or the reduced model (RomArmPlant, "rom"). A ROM built for another
    full model (mesh, materials, geometry, damping) is refused by its loader with a SceneError
    that names the differing part."""
    scene = build_arm_scene(
        level=config.level,
        materials=config.materials,
        n_arms=config.n_arms,
        conforming=config.conforming,
        order=config.order,
        rayleigh_mass=config.rayleigh_mass,
        rayleigh_stiffness=config.rayleigh_stiffness,
    )
    if config.plant == "rom":
        from softquad.plants.rom import RomArmPlant

        return RomArmPlant(scene, rom_folder(config, show_progress))
    policy: dict[str, Any] = {
        **(HOLD_ACROSS_STEPS if config.holds_factor else {}),
        "factor_precision": config.factor_precision,
    }
    # The predictor follows the options: "acceleration" when they hold the factor.
    integrator = ImplicitEuler(newton=NewtonOptions(**policy), linear_solver=config.linear_solver)
    return FemArmPlant(scene, integrator=integrator, linear_solver=config.linear_solver)


def is_rom(plant) -> bool:
    from softquad.plants.rom import RomArmPlant

    return isinstance(plant, RomArmPlant)


def full_unknowns(plant) -> int:
    """The full model's unknowns (after supports and ties). For the ROM it is counted on its one
    arm (the arms are separate, identical bodies), so no full multi-arm System is built."""
    if is_rom(plant):
        return plant.n_arms * plant.arm_system.dofmap.n_reduced
    return plant.system.dofmap.n_reduced


@dataclass(frozen=True)
class OutputMesh:
    tets: np.ndarray  # (m, nn) global nodes of all bodies
    regions: np.ndarray  # (m,) material region id, 1 + index in `region_names`
    region_names: tuple[str, ...]  # ("actuator", "spine") for the arm
    cavity_nodes: tuple[np.ndarray, ...]  # global wall nodes of each cavity


def output_mesh(system: System) -> OutputMesh:
    """All elements of a system with their material region (by the region's name)."""
    names: list[str] = []
    tets, regions = [], []
    for t in system.elastic_terms:
        region = t.name.split(":")[1]  # "<body>:<region>:<k>", see softquad.physics.build
        region = region if region != "*" else t.body
        if region not in names:
            names.append(region)
        tets.append(t.kinematics.nodes)
        regions.append(np.full(len(t.kinematics.nodes), names.index(region) + 1))
    cav = tuple(np.unique(c.triangles) for c in system.cavities)
    return OutputMesh(np.vstack(tets), np.concatenate(regions), tuple(names), cav)


class ArmOutput:
    """Writes the plant's FEM state as VTU steps: displacement, cavity wall pressure, region.
    The full system and mesh are taken from the plant on first use only: a ROM run without VTU
    output never builds or reconstructs them (RomArmPlant.system, .state)."""

    def __init__(self, plant):
        self.plant = plant

    @cached_property
    def system(self) -> System:
        return self.plant.system

    @cached_property
    def output_mesh(self) -> OutputMesh:
        return output_mesh(self.system)

    def write_vtu(self, writer, state, pressures) -> None:
        p_all = np.asarray(pressures, float)
        wall_pressure = np.zeros(self.system.n_nodes)
        for nodes, p in zip(self.output_mesh.cavity_nodes, p_all, strict=True):
            wall_pressure[nodes] = p
        writer.write(
            state.time,
            state.positions,
            self.output_mesh.tets,
            point_data={
                "displacement_m": state.positions - self.system.rest_positions,
                "cavity_wall_pressure_pa": wall_pressure,
            },
            cell_data={"region": self.output_mesh.regions},
            field_data={"cavity_pressures_pa": p_all, "time_s": state.time},
        )
