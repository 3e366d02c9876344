"""Reduced-order arm: accuracy against the full FEM on held-out inputs, and speed.

    python benchmarks/bench_rom.py reference --level coarse --out REF     full FEM runs (slow)
    python benchmarks/bench_rom.py accuracy  --rom DIR --ref REF          ROM errors per case
    python benchmarks/bench_rom.py sweep     --rom DIR --ref REF --out F  error vs modes / elements
    python benchmarks/bench_rom.py limits    --rom DIR                    beyond training
    python benchmarks/bench_rom.py speed     --rom DIR                    ms per step, steps/s
    python benchmarks/bench_rom.py speed     --rom DIR --no-env           ROM steps only (no gym envs)

Held-out cases (none is in the training set, which has random PCHIP sequences of seed 0):
  paper     eq. 2-3 with the paper's A = P0 = 0.65 scene values, f = 0.05 Hz, one period, dt 0.1 s,
            from the equilibrium at P(0) under gravity (as softquad.experiments.periodic);
  fast      A = 25 kPa, P0 = 35 kPa, f = 0.5 Hz, two periods, dt 0.02 s;
  steps     random pressure steps: new uniform [0, Pmax] pressures every 0.5 s (seed 123), 5 s,
            dt 0.02 s;
  pi        the paper's PI (eq. 4-12) on the ROM at every control step (no predictor), target Q1,
            until it converges (e = 0 held 1 s) or 300 s; its pressure history is replayed on the
            FEM with implicit Euler steps of 1 s (as the PI experiment's FEM), compared every 1 s.
The pressure scale is the coarse arm's calibrated 61.6 kPa per scene value (Pmax = 80.1 kPa).
Errors: tip |p_rom - p_fem| over time, max and RMS, relative to the
largest tip excursion from the start; cavity volumes, max relative error.
Timings are minima over repeats on a shared machine: provisional.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

#: Pa per scene pressure value, calibrated on the coarse arm to the paper's |dY| = 5 cm
#: (softquad.experiments.calibration; 446 s on the loaded machine): Pmax = 1.3 values = 80.1 kPa.
PA_PER_VALUE = 61617.9
P_MAX = 1.3 * PA_PER_VALUE
#: The FEM replays the PI's pressures with implicit Euler steps of 1 s (the PI experiment's
#: FEM step, ExperimentConfig.pi_fem_dt_s), the pressure of the last control step of each.
PI_REPLAY_DT = 1.0


def cases(p_max: float = P_MAX) -> dict[str, dict]:
    from softquad.control.periodic import periodic_pressures

    A = 0.65 * PA_PER_VALUE
    out = {}
    dt = 0.1
    t = np.arange(1, int(round(20.0 / dt)) + 1) * dt
    out["paper"] = {
        "dt": dt,
        "p0": periodic_pressures(0.0, A, A, 0.05),
        "P": periodic_pressures(t, A, A, 0.05),
    }
    dt = 0.02
    t = np.arange(1, int(round(4.0 / dt)) + 1) * dt
    out["fast"] = {
        "dt": dt,
        "p0": periodic_pressures(0.0, 25e3, 35e3, 0.5),
        "P": periodic_pressures(t, 25e3, 35e3, 0.5),
    }
    rng = np.random.default_rng(123)
    levels = rng.uniform(0, p_max, (10, 4))
    t = np.arange(1, 251) * dt
    out["steps"] = {"dt": dt, "p0": np.zeros(4), "P": levels[np.minimum((t / 0.5 - 1e-9).astype(int), 9)]}
    return out


def _scene(level: str):
    from softquad.arm.scene import build_arm_scene

    return build_arm_scene(level=level)


def run_plant(plant, case: dict, gravity_state, fem: bool):
    """Trajectory of tips (T, 3) and volumes (T, 4) under case["P"], from the equilibrium at p0."""
    from softquad.model.state import Control, State

    p0 = case["p0"]
    if fem:
        s = plant.equilibrium(p0, initial=gravity_state) if np.any(p0) else gravity_state
        plant.reset(State(s.positions, np.zeros_like(s.velocities), 0.0), pressures=p0)
    else:
        a = plant.equilibrium_reduced(p0, load_steps=2)
        plant.reset_reduced(a, pressures=p0)
    o = plant.observation
    tips, vols = [o.tip_displacements_m[0]], [o.cavity_volumes_m3]
    for p in case["P"]:
        o = plant.step(Control(p), case["dt"])
        tips.append(o.tip_displacements_m[0])
        vols.append(o.cavity_volumes_m3)
    return np.array(tips), np.array(vols)


def cmd_reference(args) -> None:
    from softquad.plants.fem import FemArmPlant

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plant = FemArmPlant(_scene(args.level))
    g = plant.equilibrium(load_steps=2)
    names = args.cases.split(",")
    for name, case in cases().items():
        if name not in names or (out / f"{name}.npz").exists():
            continue
        t0 = time.perf_counter()
        tips, vols = run_plant(plant, case, g, fem=True)
        wall = time.perf_counter() - t0
        np.savez(
            out / f"{name}.npz", tips=tips, vols=vols, P=case["P"], dt=case["dt"], p0=case["p0"], wall_s=wall
        )
        print(
            f"{name}: {len(case['P'])} FEM steps in {wall:.1f} s ({wall / len(case['P']):.2f} s/step)",
            flush=True,
        )
    if "pi" in names and (out / "pi_rom_pressures.npz").exists() and not (out / "pi.npz").exists():
        d = np.load(out / "pi_rom_pressures.npz")
        case = {"dt": float(d["dt"]), "p0": np.zeros(4), "P": d["P"]}
        t0 = time.perf_counter()
        tips, vols = run_plant(plant, case, g, fem=True)
        np.savez(
            out / "pi.npz",
            tips=tips,
            vols=vols,
            P=case["P"],
            dt=case["dt"],
            p0=case["p0"],
            wall_s=time.perf_counter() - t0,
        )
        print(f"pi replay: {len(case['P'])} FEM steps in {time.perf_counter() - t0:.1f} s", flush=True)


def errors(tips_f, vols_f, tips_r, vols_r) -> dict[str, float]:
    exc = float(np.linalg.norm(tips_f - tips_f[0], axis=1).max())
    e = np.linalg.norm(tips_r - tips_f, axis=1)
    return {
        "excursion_mm": exc * 1e3,
        "tip_max_pct": 100 * float(e.max()) / exc,
        "tip_rms_pct": 100 * float(np.sqrt(np.mean(e**2))) / exc,
        "volume_max_pct": 100 * float(np.abs(vols_r / vols_f - 1).max()),
    }


def rom_plant(rom, level: str, arm_system=None):
    from softquad.plants.rom import RomArmPlant

    return RomArmPlant(_scene(level), rom, arm_system=arm_system)


def pi_pressures(plant, max_time_s: float = 300.0, target=(0.0, 0.015, 0.010)):
    """The paper's PI on the ROM at every control step from the gravity equilibrium; returns
    the control dt, the pressure history (every step), the time to converge (s or None)."""
    from softquad.control.arms import PerArmPI
    from softquad.control.pi import PIParams
    from softquad.paper import paper_parameters_si

    params = PIParams.from_paper(paper_parameters_si(dt_scene=1e3 / PA_PER_VALUE))
    ctrl = PerArmPI(params, np.asarray(target, float), n_cavities=plant.n_inputs)
    plant.reset_reduced(plant.equilibrium_reduced(load_steps=2))
    obs = plant.observation
    dt = params.dt_s
    P, hold, converged = [], None, None
    n = int(round(max_time_s / dt))
    for k in range(1, n + 1):
        p = ctrl(k * dt, obs)
        obs = plant.step(p, dt)
        P.append(p)
        info = ctrl.last_info
        hold = (hold if hold is not None else k * dt) if info.error_norm_m == 0.0 else None
        if hold is not None and k * dt - hold >= 1.0:
            converged = hold
            break
    return dt, np.array(P), converged


def evaluate(rom, ref: Path, level: str, arm_system=None, names=("paper", "fast", "steps", "pi")) -> dict:
    plant = rom_plant(rom, level, arm_system)
    out = {}
    cs = cases()
    for name in names:
        f = ref / f"{name}.npz"
        if not f.exists():
            continue
        d = np.load(f)
        case = cs[name] if name in cs else {"dt": float(d["dt"]), "p0": d["p0"], "P": d["P"]}
        tips, vols = run_plant(plant, case, None, fem=False)
        out[name] = errors(d["tips"], d["vols"], tips, vols)
    return out


def cmd_accuracy(args) -> None:
    ref = Path(args.ref)
    if not (ref / "pi_rom_pressures.npz").exists():
        dt, P, conv = pi_pressures(rom_plant(args.rom, args.level))
        every = max(1, int(round(PI_REPLAY_DT / dt)))
        np.savez(
            ref / "pi_rom_pressures.npz",
            dt=every * dt,
            P=P[every - 1 :: every],
            converged=np.nan if conv is None else conv,
        )
        print(f"PI on the ROM: converged at {conv} s after {len(P)} control steps of {dt * 1e3:.2f} ms")
    res = evaluate(args.rom, ref, args.level)
    for k, v in res.items():
        print(
            f"{k:6s} excursion {v['excursion_mm']:6.2f} mm  tip max {v['tip_max_pct']:.2f} %  "
            f"RMS {v['tip_rms_pct']:.2f} %  volume max {v['volume_max_pct']:.2f} %"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))


def cmd_sweep(args) -> None:
    """Rebuild from the ROM's snapshots with fewer modes / other ECSW tolerances."""
    import dataclasses

    from softquad.reduced.build import BuildConfig, build_reduced_model

    base = rom_plant(args.rom, args.level)
    sys_ = base.arm_system
    U = np.load(Path(args.rom) / "snapshots.npz")["u"]
    rows = []
    for modes in [int(m) for m in args.modes.split(",")]:
        for tol in [float(t) for t in args.tolerances.split(",")]:
            cfg = dataclasses.replace(
                BuildConfig(), pod_tolerance=0.0, max_modes=modes, ecsw_tolerance=tol, wall_tolerance=tol
            )
            t0 = time.perf_counter()
            try:
                rom = build_reduced_model(sys_, U, cfg)
            except Exception as exc:  # noqa: BLE001 - a failed fit is a row of the table
                rows.append({"modes": modes, "tol": tol, "error": str(exc)[:80]})
                continue
            b = rom.training["build"]
            try:
                res = evaluate(rom, Path(args.ref), args.level, sys_, names=("paper", "fast", "steps"))
            except Exception as exc:  # noqa: BLE001
                rows.append({"modes": rom.n_modes, "tol": tol, "error": str(exc)[:80]})
                continue
            row = {
                "modes": rom.n_modes,
                "tol": tol,
                "elements": sum(b["sampled_elements"].values()),
                "triangles": b["sampled_wall_triangles"],
                "build_s": time.perf_counter() - t0,
                **{f"{k}_{m}": v[m] for k, v in res.items() for m in ("tip_max_pct", "volume_max_pct")},
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    Path(args.out).write_text(json.dumps(rows, indent=1))


def cmd_plot(args) -> None:
    """Tip error (max over the paper, fast and steps cases) against sampled elements, one line
    per basis size, from a sweep's JSON (--ref) to a PNG (--out)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in json.loads(Path(args.ref).read_text()) if "error" not in r]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for modes in sorted({r["modes"] for r in rows}):
        rs = sorted((r for r in rows if r["modes"] == modes), key=lambda r: r["elements"])
        for ax, case in zip(axes, ("paper", "steps"), strict=True):
            ax.loglog(
                [r["elements"] for r in rs],
                [r[f"{case}_tip_max_pct"] for r in rs],
                "o-",
                label=f"r = {modes}",
            )
    for ax, case in zip(axes, ("paper periodic (0.05 Hz)", "random steps"), strict=True):
        ax.axhline(2.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel("sampled elements (of 4143)")
        ax.set_ylabel("max tip error (% of excursion)")
        ax.set_title(case)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)


def cmd_limits(args) -> None:
    """Where the ROM stops being valid. (1) Pressures beyond training: a ROM rebuilt from the
    snapshots whose pressures stay below --train-max-kpa, against the FEM along a static ramp of
    cavities 2 + 4 up to 80 kPa (the FEM loses its static solution just above, docs). (2) Long
    horizons: the ROM alone over many periods of the paper's signal: drift of the tip between
    periods (the FEM gives a periodic response after the first)."""
    from softquad.plants.fem import FemArmPlant
    from softquad.reduced.build import build_reduced_model

    base = rom_plant(args.rom, args.level)
    sys_ = base.arm_system
    snaps = np.load(Path(args.rom) / "snapshots.npz")
    keep = snaps["pressures_pa"].max(axis=1) <= args.train_max_kpa * 1e3
    rom = build_reduced_model(sys_, snaps["u"][keep])
    plant = rom_plant(rom, args.level, sys_)
    fem = FemArmPlant(_scene(args.level))
    g = fem.equilibrium(load_steps=2)
    d0 = fem.tip_displacements(g)[0]
    print(
        f"ROM from {keep.sum()}/{len(keep)} snapshots (P <= {args.train_max_kpa:g} kPa), {rom.n_modes} modes"
    )
    print("| P (kPa) | P / P_train | FEM dy (mm) | ROM tip error (% of FEM displacement) |")
    s, a = g, plant.equilibrium_reduced(load_steps=2)
    for p_kpa in np.arange(10.0, 80.1, 10.0):
        p = np.array([0.0, 1.0, 0.0, 1.0]) * p_kpa * 1e3
        try:
            s = fem.equilibrium(p, initial=s)
        except Exception as exc:  # noqa: BLE001
            print(f"| {p_kpa:.0f} | {p_kpa / args.train_max_kpa:.2f} | FEM failed: {str(exc)[:60]} | |")
            break
        d_fem = fem.tip_displacements(s)[0] - d0
        try:
            a = plant.equilibrium_reduced(p, a0=a)
            e = np.linalg.norm(plant.model.tip_displacements(a[0])[0] - d0 - d_fem)
            err = f"{100 * e / np.linalg.norm(d_fem):.2f}"
        except Exception as exc:  # noqa: BLE001
            err = f"ROM failed: {str(exc)[:50]}"
        print(
            f"| {p_kpa:.0f} | {p_kpa / args.train_max_kpa:.2f} | {1e3 * d_fem[1]:.2f} | {err} |", flush=True
        )
    # Long horizon on the full ROM: ten periods of the paper's signal at dt 0.1 s.
    case = cases()["paper"]
    long = {"dt": case["dt"], "p0": case["p0"], "P": np.tile(case["P"], (10, 1))}
    tips, _ = run_plant(base, long, None, fem=False)
    per = len(case["P"])
    exc = np.linalg.norm(tips[:per] - tips[0], axis=1).max()
    drift = [
        np.linalg.norm(tips[k * per : (k + 1) * per] - tips[:per], axis=1).max() / exc for k in range(1, 10)
    ]
    print("long horizon: max tip difference from period 1, % of the excursion, periods 2..10:")
    print(" ".join(f"{100 * d:.3f}" for d in drift))


def _min_time(fn, repeats: int, number: int) -> float:
    """Minimum over repeats of the wall time per call (s); the CPU time of this thread per call
    (s) is kept in CPU_TIMES: on a shared machine it estimates the unloaded wall time of this
    single-threaded code (BLAS pinned to one thread, serial kernels)."""
    best, best_cpu = np.inf, np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
        best_cpu = min(best_cpu, (time.thread_time() - c0) / number)
    CPU_TIMES.append(best_cpu)
    return best


CPU_TIMES: list[float] = []


def cmd_speed(args) -> None:
    from threadpoolctl import threadpool_limits

    from softquad.control.periodic import periodic_pressures
    from softquad.model.state import Control

    with threadpool_limits(1, user_api="blas"):
        res = {}
        for n_arms in (1, 4):
            from softquad.arm.scene import build_arm_scene
            from softquad.plants.rom import RomArmPlant

            plant = RomArmPlant(build_arm_scene(level=args.level, n_arms=n_arms), args.rom)
            plant.reset_reduced(plant.equilibrium_reduced(load_steps=2))
            dt = args.dt
            counter = [0]

            def step(plant=plant, dt=dt, counter=counter):
                counter[0] += 1
                p = np.tile(periodic_pressures(counter[0] * dt, 25e3, 35e3, 0.5), plant.n_arms)
                plant.step(Control(p), dt)

            for _ in range(20):
                step()
            its = []

            def counted(step=step, plant=plant, its=its):
                step()
                its.append(plant.last_report.iterations)

            res[f"rom_step_ms_{n_arms}arm"] = 1e3 * _min_time(counted, args.repeats, 50)
            res[f"rom_step_cpu_ms_{n_arms}arm"] = 1e3 * CPU_TIMES[-1]
            res[f"rom_newton_iterations_per_step_{n_arms}arm"] = float(np.mean(its)) / n_arms
            if n_arms == 1:
                # The PI experiment's input: the paper's control step (16.2 ms at the coarse
                # arm's scale) and a slow ramp of cavities 2 and 4 (1 kPa/s from 20 kPa).
                h, ramp = 1e3 / PA_PER_VALUE, [0]  # s (paper_parameters_si)

                def pi_step(plant=plant, h=h, ramp=ramp):
                    ramp[0] += 1
                    p = 20e3 + 1e3 * ramp[0] * h
                    plant.step(Control(np.array([0.0, p, 0.0, p])), h)

                for _ in range(20):
                    pi_step()
                res["rom_step_ms_1arm_pi"] = 1e3 * _min_time(pi_step, args.repeats, 50)
                res["rom_step_cpu_ms_1arm_pi"] = 1e3 * CPU_TIMES[-1]
        if args.fem:
            from softquad.plants.fem import FemArmPlant

            fem = FemArmPlant(build_arm_scene(level=args.level))
            fem.reset(fem.equilibrium(load_steps=2))
            k = [0]

            def fstep():
                k[0] += 1
                fem.step(Control(periodic_pressures(k[0] * args.dt, 25e3, 35e3, 0.5)), args.dt)

            fstep()
            res["fem_step_ms_1arm"] = 1e3 * _min_time(fstep, 3, 3)
            # softquad._threads pins MKL (PARDISO) and numba to one thread, so the FEM's CPU time
            # of this thread is its whole work, as the ROM's is: a like-for-like ratio under load.
            res["fem_step_cpu_ms_1arm"] = 1e3 * CPU_TIMES[-1]
            res["speedup_1arm_wall"] = res["fem_step_ms_1arm"] / res["rom_step_ms_1arm"]
            res["speedup_1arm_cpu"] = res["fem_step_cpu_ms_1arm"] / res["rom_step_cpu_ms_1arm"]
        if not args.no_env:
            res.update(env_speed(args))
    for k2, v in res.items():
        print(f"{k2}: {v:.4g}")


def env_speed(args) -> dict:
    import gymnasium as gym

    import softquad.envs  # noqa: F401

    # Actions: new uniform random actions at every step (the hardest input for Newton: the
    # slew-limited pressures move by up to 2 Pmax/s x 0.05 s = 0.1 Pmax per step), the same
    # sequence for each measurement; episodes reset when they end (a reset is ~0.1 s).
    out = {}
    env = gym.make("softquad/ArmReach-v0", rom=args.rom, level=args.level)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (2000, 8, 4)).astype(np.float32)
    i = [0]

    def one():
        i[0] += 1
        _, _, te, tr, _ = env.step(acts[i[0] % 2000, 0])
        if te or tr:
            env.reset()

    out["env_steps_per_s_1"] = 1.0 / _min_time(one, args.repeats, 100)
    out["env_step_cpu_ms_1"] = 1e3 * CPU_TIMES[-1]
    for mode in ("sync", "async"):
        # async: one worker process per environment (8 processes on this machine's 2 cores);
        # only the wall time counts there (the parent thread's CPU time is not the work).
        vec = gym.make_vec(
            "softquad/ArmReach-v0", num_envs=8, vectorization_mode=mode, rom=args.rom, level=args.level
        )
        vec.reset(seed=0)
        j = [0]

        def vstep(vec=vec, j=j):
            j[0] += 1
            vec.step(acts[j[0] % 2000])

        for _ in range(3):
            vstep()
        out[f"env_steps_per_s_vec8_{mode}"] = 8.0 / _min_time(vstep, args.repeats, 15)
        CPU_TIMES.pop()
        vec.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("reference", "accuracy", "sweep", "limits", "speed", "plot"):
        p = sub.add_parser(name)
        p.add_argument("--level", default="coarse")
        p.add_argument("--rom")
        p.add_argument("--ref")
        p.add_argument("--out")
        p.add_argument("--json")
        p.add_argument("--cases", default="paper,fast,steps,pi")
        p.add_argument("--modes", default="4,8,12,16,24")
        p.add_argument("--tolerances", default="3e-2,1e-2,5e-3,2e-3")
        p.add_argument("--dt", type=float, default=0.02)
        p.add_argument("--repeats", type=int, default=5)
        p.add_argument("--fem", action="store_true")
        p.add_argument("--no-env", action="store_true", help="speed: skip the gym environment timings")
        p.add_argument("--train-max-kpa", type=float, default=45.0)
    args = ap.parse_args(argv)
    {
        "reference": cmd_reference,
        "accuracy": cmd_accuracy,
        "sweep": cmd_sweep,
        "limits": cmd_limits,
        "plot": cmd_plot,
        "speed": cmd_speed,
    }[args.cmd](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
