"""Configuration of the paper's experiments (one frozen dataclass, saved with every run)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from softquad.errors import SceneError
from softquad.paper import PAPER, PAPER_MAX_DY_M, QUADRANT_TARGETS_M

#: What `softquad reproduce` changes from the config's defaults (issue 10: the paper's
#: experiments on a converged discretisation). Quadratic tets on the coarse mesh are within
#: 2.2 % of medium tet10 (docs/convergence.csv) where linear tets are 36 % from the next level;
#: their full FEM costs about 2 s per implicit step here, so the experiments run on the mesh's
#: reduced model (docs/reduced.md), whose error against the full FEM each run measures and
#: reports. `softquad run` keeps the plain defaults (the full FEM on tet4).
REPRODUCE_DEFAULTS: dict[str, object] = {"order": 2, "plant": "rom"}


@dataclass(frozen=True)
class ExperimentConfig:
    level: str = "coarse"  # arm mesh level: tiny | coarse | medium | paper
    materials: str = "paper"  # material preset: paper | physical
    order: int = 1  # 1: 4-node tets (the paper's), 2: 10-node tets
    n_arms: int = 1  # 1, or 4 for the quadrotor scene
    conforming: bool = False  # one conforming mesh instead of tie-coupled spine + actuator
    # The plant: "fem" (the full model) or "rom" (softquad.plants.rom.RomArmPlant). `rom` is the
    # reduced model's folder; None with plant "rom" means the cached default for the mesh
    # (softquad.reduced.arm_rom.default_rom, built on first use).
    plant: str = "fem"
    rom: str | None = None
    # ROM: measure its static error against the full FEM in the run (three full static solves:
    # about a minute on the coarse mesh, most of it the FEM's first solve)
    rom_check: bool = True
    linear_solver: str | None = None  # pardiso | scipy (None: best available)
    # FEM plant: hold the Newton factorisation across implicit Euler steps, with secant-corrected
    # chord steps, the held factor carried along the node rotations and the acceleration
    # predictor (solvers.newton.HOLD_ACROSS_STEPS). None (the default): on for the FEM plant,
    # off for the reduced one, which has no factorisation. The states agree with those of a
    # factorisation per step (False) to the Newton tolerance; a run resumed from a checkpoint
    # repeats the uninterrupted one bit for bit, because the plant restarts its Newton history
    # at every checkpoint (FemPlant.restart_point). bench_step.py, paper arm: 95-106 ms per
    # step against 161-177 (BENCHMARKS.md, session 8).
    hold_factor: bool | None = None
    # FEM plant: the precision of the Newton factorisations (NewtonOptions.factor_precision).
    # "single": float32 factors as chord matrices, checked, float64 where they do not serve
    # (solvers.mixed_precision); the gradient and the convergence test stay float64, so the
    # states agree with "double"'s to the Newton tolerance. bench_step.py, paper arm, one
    # factorisation per step: 213-243 -> 161-177 ms per step (bench_step.py --policy default
    # against per-step; BENCHMARKS.md, session 8).
    factor_precision: str = "single"
    # Pressure scale: Pa per SOFA scene pressure value. None: calibrate it so that the periodic
    # experiment's maximum |dY| is the paper's 5 cm (the geometry is not published).
    pa_per_value: float | None = None
    calibration_target_m: float = PAPER_MAX_DY_M
    # periodic experiment (paper eq. 2-3): f in Hz, amplitude A and offset P0 in scene values
    # (converted with the pressure scale), the paper's 0.05 Hz, 0.65 and 0.65 by default
    periodic_periods: float = 1.0
    periodic_dt_s: float = 0.1
    periodic_frequency_hz: float = PAPER.frequency_hz
    periodic_amplitude: float = PAPER.amplitude
    periodic_offset: float = PAPER.offset
    # PI experiment (paper eq. 4-12)
    quadrants: tuple[str, ...] = ("Q1", "Q2", "Q3", "Q4")
    pi_fem_dt_s: float = 1.0  # FEM step; the controller runs every control step in between
    pi_predictor: bool = True  # first-order tip prediction between FEM steps (pi_control.py)
    # (the ROM plant is stepped at every control step instead: pi_fem_dt_s and pi_predictor
    # do not apply to it)
    pi_max_time_s: float = 600.0
    pi_hold_s: float = 1.0
    # Stop early as unreachable when a cavity sits at Pmax and e_k has not improved by 1 % for
    # this long (the target lies outside what the bounded pressures can reach).
    pi_stall_s: float = 20.0  # converged once e_k = 0 (all demands in the deadband) this long
    # The controller-rate reference (issue 10, item 2): this quadrant is run again with the full
    # FEM at every control step (out/pi/<Q>-reference/), and the run's PI scheme is compared
    # with it in the report (softquad.experiments.pi_reference). None: no reference run.
    pi_reference: str | None = None
    # Discretisation check for the report: static gravity and lateral tip at the run's (level,
    # order), the other order and the next finer level (experiments.convergence_table)
    convergence: bool = True
    # output
    write_vtu: bool = True  # False: time series only (no full-mesh VTU files)
    output_every: int = 1  # a CSV row every n-th plant step (periodic; PI: FEM step, or ROM step)
    vtu_every_s: float = 0.5
    checkpoint_every_steps: int = 20
    rayleigh_mass: float = 0.0
    rayleigh_stiffness: float = 0.0

    def __post_init__(self) -> None:
        def bad(name, why):
            raise SceneError(f"experiment config: {name} = {getattr(self, name)!r} {why}")

        if self.order not in (1, 2):
            bad("order", "must be 1 (tet4) or 2 (tet10)")
        if self.n_arms not in (1, 4):
            bad("n_arms", "must be 1 or 4")
        if self.plant not in ("fem", "rom"):
            bad("plant", "must be 'fem' (full model) or 'rom' (reduced-order model)")
        if self.rom is not None and self.plant != "rom":
            bad("rom", "is a reduced model folder, which only the reduced plant uses: add --plant rom")
        if self.rom is not None:
            object.__setattr__(self, "rom", str(self.rom))
        if self.factor_precision not in ("single", "double"):
            bad("factor_precision", "must be 'single' (float32 factors, checked) or 'double'")
        if self.hold_factor and self.plant != "fem":
            bad(
                "hold_factor",
                "holds the full FEM's factorisation; the reduced plant has none: drop --hold-factor",
            )
        for name in (
            "periodic_dt_s",
            "pi_fem_dt_s",
            "pi_max_time_s",
            "vtu_every_s",
            "periodic_periods",
            "calibration_target_m",
            "periodic_frequency_hz",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                bad(name, "must be a positive number")
        for name in ("checkpoint_every_steps", "output_every"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                bad(name, "must be an integer >= 1")
        if not (self.periodic_amplitude >= 0 and self.periodic_offset >= 0):
            bad("periodic_amplitude", "and periodic_offset must be >= 0 scene values")
        if self.pa_per_value is not None and not self.pa_per_value > 0:
            bad("pa_per_value", "must be > 0 Pa per scene value, or None to calibrate")
        unknown = [q for q in self.quadrants if q not in QUADRANT_TARGETS_M]
        if unknown:
            raise SceneError(
                f"experiment config: unknown quadrants {unknown}; use {list(QUADRANT_TARGETS_M)}"
            )
        object.__setattr__(self, "quadrants", tuple(self.quadrants))
        if self.pi_reference is not None and self.pi_reference not in self.quadrants:
            first = self.quadrants[0] if self.quadrants else "Q1"
            raise SceneError(
                f"experiment config: pi_reference = {self.pi_reference!r} must be one of the run's "
                f"quadrants {list(self.quadrants)}: use --pi-reference {first}, or add "
                f"{self.pi_reference!r} to --quadrants"
            )

    @property
    def holds_factor(self) -> bool:
        """Whether the FEM plant holds its factorisation across steps (hold_factor, resolved)."""
        return self.plant == "fem" if self.hold_factor is None else bool(self.hold_factor)

    @classmethod
    def for_reproduce(cls, **changes) -> ExperimentConfig:
        """`softquad reproduce`'s configuration: REPRODUCE_DEFAULTS, then `changes`."""
        return cls(**{**REPRODUCE_DEFAULTS, **changes})

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)

    @classmethod
    def from_json(cls, text: str) -> ExperimentConfig:
        data = json.loads(text)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SceneError(f"experiment config: unknown keys {unknown}")
        if "quadrants" in data:
            data["quadrants"] = tuple(data["quadrants"])
        return cls(**data)

    def save(self, path: Path) -> None:
        Path(path).write_text(self.to_json())

    @classmethod
    def load(cls, path: Path) -> ExperimentConfig:
        return cls.from_json(Path(path).read_text())
