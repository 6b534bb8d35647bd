"""Time the DEM engine on the standard settled bed (and, with --vs-lammps, LAMMPS on the same bed).

The bed: N granules (default 4000, a 20 x 20 x 10 simple cubic lattice at 6 mm with 0.5 mm
seeded jitter) in a closed box, d 5.127 mm, rho 997, E 15.68 MPa, nu 0.168, e 0.4, mu_s 0.6,
mu_r 0.014 (type A), gravity, dt = 20 % of Rayleigh; settled for 0.7 s, then S timed steps.
LAMMPS starts from zbgym's settled bed (positions and velocities), runs 500 warm-up steps
and then the same S steps, timed by its own "Loop time", on 1 and 2 MPI ranks, set up as its
own users would: the same law, skin and time step, the box fitted to the bed (its top a few
diameters above the highest granule, not the engine domain's empty headroom) and
`processors * * 1`, so that two ranks split the bed side by side and each gets half the
granules (a split in z would give the upper rank an almost empty half), each with newton
pair on (LAMMPS's default) and off. The best LAMMPS figure is the one compared; the LAMMPS
version and the deck's key lines are printed.

    python scripts/bench_engine.py [--particles N] [--steps S] [--threads T] [--vs-lammps]
        [--ranks 1,2] [--json]
    python scripts/bench_engine.py --scaling 1000,4000,16000,64000 [--settle 0.5] [--steps 2000]

--scaling times each bed size (settled --settle s, then --steps steps) and fits the cost per
step against N (log-log slope: 1 is linear); memory per granule is the simulation's arrays
(state, pair list, contact history) over N.

    python scripts/bench_engine.py --storage-order 4000,64000 [--settle 0.5] [--steps 2000]

--storage-order asks what the order the granules are stored in costs: each bed size settled
as --scaling's, then rebuilt from the settled positions and velocities (no contact history)
three times, its granules stored in lattice order (as built), in Morton order of their
positions (a spatial sort) and in random order (as a mixed flow leaves them), each timed over
--steps steps (best of 2).

    python scripts/bench_engine.py --benches [--seeds 5]
    python scripts/bench_engine.py --repose [--seeds 3] [--lammps-seeds 1] [--ranks 2]

--benches times one evaluation of each single-granule bench (drop, slip, roll) at its
defaults, and the drop as the diagnosis runs it (5 % of the Rayleigh step) for a clump (shape
0.5) and under air drag (0.5), compiled kernels cached (one warm-up run first): the median
over --seeds seeds.

--repose times the angle-of-repose evaluation at the `paper` fidelity (the study's geometry,
converged lift, the study's calibrated parameters) for each seed, compiled kernels cached,
and the same test in LAMMPS (zbgym.verify.lammps.repose_deck: the same granules at the same
places, laws, time step, skin, stiffness and procedure; newton on and off, the faster counting)
on the first --lammps-seeds seeds;
it prints seconds per evaluation (median), both engines' particle-steps per second and
angles, and the ratio of the median times.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
import time
from pathlib import Path

import numba

from zbgym.dem.materials import effective_shear_modulus, effective_youngs_modulus
from zbgym.dem.scenes import BED_DIAMETER, BED_INTERACTION, BED_MATERIAL, bed_simulation


def lammps_deck(sim, steps: int, newton: str = "on") -> tuple[str, str]:
    """(deck, data file name) of the bed in LAMMPS: box fitted to the bed, ranks side by side,
    `newton` pair on (LAMMPS's default) or off."""
    from zbgym.verify import lammps as lmp

    side = float(sim.w_geom0[2, 0])  # the +x wall
    m = BED_MATERIAL
    xt = lmp.tangential_damping_ratio(effective_youngs_modulus(m, m), effective_shear_modulus(m, m))
    e, mu, mu_r = BED_INTERACTION.restitution, BED_INTERACTION.static_friction, BED_INTERACTION.rolling_friction
    # sds saturates at mu_roll R_eff F_n: R_eff = R/2 between equal spheres, R on a wall.
    law_pp = lmp.granular_law(m.youngs_modulus, e, m.poisson_ratio, xt, mu, 2 * mu_r, 1000.0, 0.0)
    law_w = lmp.granular_law(m.youngs_modulus, e, m.poisson_ratio, xt, mu, mu_r, 1000.0, 0.0)
    data = "bed.data"
    deck = lmp.granular_deck(law_pp, sim.dt, sim.skin, f"""fix wz all wall/gran granular {law_w} zplane 0.0 NULL
fix wx all wall/gran granular {law_w} xplane 0.0 {side}
fix wy all wall/gran granular {law_w} yplane 0.0 {side}
fix g all gravity 9.81 vector 0 0 -1
thermo 1000
run 500
run {steps}""", data_file=data, newton=newton)
    # ranks side by side: the processor grid is set before the box is read
    deck = deck.replace("read_data", "processors * * 1\nread_data", 1)
    return deck, data


def fitted_box(sim):
    """The bed's walls in x and y, and z from just below the floor to 3 diameters above the
    highest granule (what a LAMMPS user would give for a settled bed)."""
    side = float(sim.w_geom0[2, 0])
    pad = 0.5 * BED_DIAMETER
    top = float(sim.b_pos[:, 2].max()) + 3 * BED_DIAMETER
    return (-pad, -pad, -pad), (side + pad, side + pad, top)


def lammps_rate(sim, steps: int, ranks: int, newton: str = "on") -> dict:
    from zbgym.verify import lammps as lmp

    deck, data = lammps_deck(sim, steps, newton)
    lo, hi = fitted_box(sim)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp, data)
        lmp.write_data(p, sim.b_pos, sim.b_vel, BED_DIAMETER, BED_MATERIAL.density, lo, hi)
        log, _ = lmp.run_deck(deck, {data: p.read_text()}, ranks=ranks)
    seconds, n = lmp.loop_time(log)
    version = next((line.strip() for line in log.splitlines() if line.startswith("LAMMPS (")), "LAMMPS (unknown)")
    atoms = re.findall(r"(\d+) atoms", log)
    grid = re.findall(r"(\d+ by \d+ by \d+) MPI processor grid", log)
    return {"rate": len(sim.b_pos) * n / seconds, "version": version, "atoms": int(atoms[-1]) if atoms else None,
            "grid": grid[-1] if grid else None, "box": [list(lo), list(hi)], "deck": deck}


def engine_bytes(sim) -> int:
    """Bytes of every array the simulation holds (state, pair list, history, walls)."""
    import numpy as np

    return int(sum(v.nbytes for v in vars(sim).values() if isinstance(v, np.ndarray)))


def scaling(sizes, settle, steps, log) -> dict:
    import numpy as np

    rows = []
    for n in sizes:
        # The bed grows sideways (10 layers at every size), as a wider bin would, so that every
        # size settles alike and the contacts per granule stay the same.
        sim = bed_simulation(n, per_side=max(1, int(round((n / 10) ** 0.5))))
        sim.run_for(settle)
        t0 = time.perf_counter()
        sim.run(steps)
        dt = time.perf_counter() - t0
        rows.append({"particles": n, "particle_steps_per_s": n * steps / dt, "seconds_per_step": dt / steps,
                     "bytes_per_granule": engine_bytes(sim) / n, "mean_contacts": sim.mean_contacts()})
        log(f"{n:6d} granules: {rows[-1]['particle_steps_per_s']:.3e} particle-steps/s, "
            f"{rows[-1]['bytes_per_granule']:.0f} bytes per granule, {rows[-1]['mean_contacts']:.2f} contacts")
    x = np.log([r["particles"] for r in rows])
    y = np.log([r["seconds_per_step"] for r in rows])
    exponent = float(np.polyfit(x, y, 1)[0]) if len(rows) > 1 else None
    log(f"cost per step ~ N^{exponent:.3f}" if exponent is not None else "one size: no exponent")
    return {"scaling": rows, "exponent": exponent, "settle_s": settle, "steps": steps}


def morton_order(pos, cell):
    """Indices sorting positions along a Morton (Z-order) curve through cells of size `cell`."""
    import numpy as np

    c = np.floor((pos - pos.min(axis=0)) / cell).astype(np.int64)
    key = np.zeros(len(pos), dtype=np.int64)
    for bit in range(20):
        for axis in range(3):
            key |= ((c[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(key, kind="stable")


def storage_order(sizes, settle, steps, log) -> dict:
    import numpy as np

    from zbgym.dem import Simulation, make_sphere

    rows = []
    for n in sizes:
        bed = bed_simulation(n, per_side=max(1, int(round((n / 10) ** 0.5))))
        bed.run_for(settle)
        orders = {"lattice": np.arange(n), "morton": morton_order(bed.b_pos, BED_DIAMETER),
                  "random": np.random.default_rng(0).permutation(n)}
        for name, order in orders.items():
            best = math.inf
            for _ in range(2):
                sim = Simulation([make_sphere(p, BED_DIAMETER / 2, 0, BED_MATERIAL.density) for p in bed.b_pos[order]],
                                 bed.walls, [BED_MATERIAL], {(0, 0): BED_INTERACTION}, (bed.lo, bed.hi))
                sim.set_body_velocity(slice(None), bed.b_vel[order])
                sim.run(100)
                t0 = time.perf_counter()
                sim.run(steps)
                best = min(best, time.perf_counter() - t0)
            rows.append({"particles": n, "order": name, "particle_steps_per_s": n * steps / best,
                         "mean_contacts": sim.mean_contacts()})
            log(f"{n:6d} granules, {name:7s} order: {rows[-1]['particle_steps_per_s']:.3e} particle-steps/s")
    return {"storage_order": rows, "settle_s": settle, "steps": steps}


def bench_times(seeds: int, log) -> dict:
    import statistics

    from zbgym.benches import BENCHES

    from zbgym.benches import drop

    # The drops the diagnosis runs too: at its numerics (the impact at a finer step), a clump
    # and a granule under drag, whose flights are watched step by step to their apex
    # (Simulation.run_until_apex).
    converged = drop.CONVERGED
    cases = {"drop": ("drop", {}), "slip": ("slip", {}), "roll": ("roll", {}),
             "drop_shape": ("drop", {"effects": {"shape": 0.5}, "config": converged}),
             "drop_air_drag": ("drop", {"effects": {"air_drag": 0.5}, "config": converged})}
    out = {}
    for name, (test, kw) in cases.items():
        bench = BENCHES[test]
        bench.run(**kw)  # compile or load the kernels outside the timings
        times = []
        for seed in range(seeds):
            t0 = time.perf_counter()
            bench.run(seed=seed, **kw)
            times.append(time.perf_counter() - t0)
        out[name] = {"seconds_median": statistics.median(times), "seconds": times}
        log(f"{name}: {out[name]['seconds_median']:.3f} s per evaluation (median of {seeds})")
    return out


def repose_race(seeds: int, lammps_seeds: int, ranks: list[int], log) -> dict:
    import statistics

    from zbgym.benches import repose
    from zbgym.verify import lammps as lmp

    # Compile or load the kernels outside the timings: the serial ones (tiny's 150 granules)
    # and the parallel ones (a paper fill, one step).
    repose.run(fidelity="tiny")
    repose.prepare(fidelity="paper", seed=0).sim.run(1)
    rows = []
    for seed in range(seeds):
        t0 = time.perf_counter()
        r = repose.run(fidelity="paper", seed=seed)
        seconds = time.perf_counter() - t0
        row = {"seed": seed, "zbgym_seconds": seconds, "zbgym_angle_deg": r.value, "zbgym_steps": r.details["steps"],
               "zbgym_simulated_s": r.details["simulated_time_s"], "granules": r.details["granules"]}
        log(f"seed {seed}: zbgym {seconds:.1f} s, {r.details['steps']} steps ({r.details['simulated_time_s']:.2f} s "
            f"simulated), angle {r.value:.2f} deg")
        if seed < lammps_seeds:
            for n in ranks:
                # Both newton settings, the faster counts (as in the bed's race).
                runs = {m: lmp.repose_run(repose.prepare(fidelity="paper", seed=seed), ranks=n, newton=m)
                        for m in ("on", "off")}
                for m, run in runs.items():
                    row[f"lammps_{n}_newton_{m}_seconds"] = run["seconds"]
                    log(f"        LAMMPS {n} rank(s), newton {m}: {run['seconds']:.1f} s")
                newton = min(runs, key=lambda m: runs[m]["seconds"])
                run = runs[newton]
                row[f"lammps_{n}_newton"] = newton
                row[f"lammps_{n}_seconds"] = run["seconds"]
                row[f"lammps_{n}_steps"] = run["steps"]
                row[f"lammps_{n}_angle_deg"] = run["angle_deg"]
                row[f"lammps_{n}_particle_steps_per_s"] = run["particle_steps"] / run["seconds"]
                row["lammps_version"] = run["version"]
                log(f"        LAMMPS {n} rank(s), newton {newton}: {run['seconds']:.1f} s, {run['steps']} steps, "
                    f"{run['particle_steps'] / run['seconds']:.3e} particle-steps/s, angle {run['angle_deg']:.2f} deg")
        rows.append(row)
    out = {"rows": rows, "zbgym_median_seconds": statistics.median(r["zbgym_seconds"] for r in rows)}
    log(f"zbgym paper evaluation: median {out['zbgym_median_seconds']:.1f} s over {seeds} seeds")
    timed = [r for r in rows if any(k.startswith("lammps_") for k in r)]
    if timed:
        best = {n: statistics.median(r[f"lammps_{n}_seconds"] for r in timed) for n in ranks}
        n_best = min(best, key=best.get)
        zb = statistics.median(r["zbgym_seconds"] for r in timed)
        out.update({"lammps_best_ranks": n_best, "lammps_median_seconds": best[n_best],
                    "zbgym_median_seconds_same_seeds": zb, "speedup_vs_best_lammps": best[n_best] / zb})
        log(f"LAMMPS ({n_best} rank(s)) median {best[n_best]:.1f} s on the same seeds against zbgym's {zb:.1f} s: "
            f"zbgym is {best[n_best] / zb:.2f}x as fast")
    return out


KEY_LINES = ("processors", "pair_style", "pair_coeff", "timestep", "neighbor", "neigh_modify", "fix wz", "newton",
             "comm_modify")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    ap.add_argument("--vs-lammps", action="store_true")
    ap.add_argument("--ranks", default="1,2", help="MPI ranks of the LAMMPS runs (default %(default)s)")
    ap.add_argument("--scaling", metavar="N,N,...", help="time these bed sizes instead (cost against N)")
    ap.add_argument("--storage-order", metavar="N,N,...", help="time these bed sizes stored in three orders")
    ap.add_argument("--settle", type=float, default=0.5, help="--scaling, --storage-order: settling time (s)")
    ap.add_argument("--benches", action="store_true", help="time the single-granule benches")
    ap.add_argument("--repose", action="store_true", help="time the paper repose evaluation (and LAMMPS's)")
    ap.add_argument("--seeds", type=int, default=None, help="--benches, --repose: seeds timed (default 5, 3)")
    ap.add_argument("--lammps-seeds", type=int, default=1, help="--repose: seeds also run in LAMMPS")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.particles < 1 or a.steps < 1:
        print("error: --particles and --steps must be >= 1", file=sys.stderr)
        return 2
    if a.threads:
        numba.set_num_threads(a.threads)
    log = (lambda *x: print(*x, file=sys.stderr)) if a.json else print
    if a.benches:
        result = {"threads": numba.get_num_threads(), "benches": bench_times(max(1, a.seeds or 5), log)}
        if a.json:
            print(json.dumps(result))
        return 0
    if a.repose:
        a.seeds = 3 if a.seeds is None else a.seeds
        if a.seeds < 1 or a.lammps_seeds < 0:
            print("error: --seeds must be >= 1 and --lammps-seeds >= 0", file=sys.stderr)
            return 2
        ranks = [int(r) for r in a.ranks.split(",")] if a.ranks != ap.get_default("ranks") else [2]
        result = {"threads": numba.get_num_threads(), **repose_race(a.seeds, a.lammps_seeds, ranks, log)}
        if a.json:
            print(json.dumps(result))
        return 0
    if a.scaling or a.storage_order:
        option, text = ("--scaling", a.scaling) if a.scaling else ("--storage-order", a.storage_order)
        try:
            sizes = [int(v) for v in text.split(",")]
        except ValueError:
            print(f"error: {option} expects comma-separated whole numbers, got {text!r}", file=sys.stderr)
            return 2
        study = scaling if a.scaling else storage_order
        result = {"threads": numba.get_num_threads(), **study(sizes, a.settle, a.steps, log)}
        if a.json:
            print(json.dumps(result))
        return 0
    t0 = time.perf_counter()
    sim = bed_simulation(a.particles)
    log(f"set-up and compilation (cached after the first run): {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    sim.run_for(0.7)
    log(f"settled 0.7 s ({sim.steps} steps) in {time.perf_counter() - t0:.1f} s")
    r0 = sim.n_rebuilds
    t0 = time.perf_counter()
    sim.run(a.steps)
    elapsed = time.perf_counter() - t0
    result = {"particle_steps_per_s": a.particles * a.steps / elapsed,
              "mean_contacts": sim.mean_contacts(),
              "particles": a.particles, "steps": a.steps, "threads": numba.get_num_threads(),
              "seconds": elapsed, "rebuilds": sim.n_rebuilds - r0, "time_step_s": sim.dt}
    log(f"zbgym: {result['particle_steps_per_s']:.3e} particle-steps/s on {result['threads']} threads, "
        f"mean contacts per particle {result['mean_contacts']:.2f}")
    if a.vs_lammps:
        best = None
        for ranks in (int(r) for r in a.ranks.split(",")):
            # Both newton settings (pair forces across ranks computed once or on both sides):
            # which is faster depends on the machine, so each is timed and the best one counts.
            runs = {m: lammps_rate(sim, a.steps, ranks, m) for m in ("on", "off")}
            for m, run in runs.items():
                result[f"lammps_{ranks}_rank_newton_{m}_particle_steps_per_s"] = run["rate"]
                log(f"LAMMPS {ranks} rank(s), newton {m}, processor grid {run['grid']}: {run['rate']:.3e} "
                    f"particle-steps/s; zbgym/LAMMPS = {result['particle_steps_per_s'] / run['rate']:.2f}")
            newton = max(runs, key=lambda m: runs[m]["rate"])
            run = runs[newton]
            rate = run["rate"]
            result[f"lammps_{ranks}_rank_particle_steps_per_s"] = rate
            result[f"speedup_vs_lammps_{ranks}_rank"] = result["particle_steps_per_s"] / rate
            if best is None or rate > best[1]:
                best = (ranks, rate, newton)
                result["lammps_deck_key_lines"] = [line for line in run["deck"].splitlines()
                                                   if line.startswith(KEY_LINES)]
            result["lammps_version"] = run["version"]
            result["lammps_box"] = run["box"]
        result["lammps_best_ranks"], result["lammps_best_particle_steps_per_s"], result["lammps_best_newton"] = best
        result["speedup_vs_best_lammps"] = result["particle_steps_per_s"] / best[1]
        log(f"{result['lammps_version']}; box {result['lammps_box']}; deck:")
        for line in result["lammps_deck_key_lines"]:
            log(f"    {line}")
        log(f"zbgym / best LAMMPS ({best[0]} rank(s), newton {best[2]}) = {result['speedup_vs_best_lammps']:.2f}")
    if a.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
