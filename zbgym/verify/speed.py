"""The engine's speed measurements: the settled bed against LAMMPS, the cost against the number
of granules, the cost of the order granules are stored in, the single-granule benches and the
`paper` angle of repose against LAMMPS. `scripts/bench_engine.py` prints them; docs/engine.md
holds the figures.

Every function takes `log` (a print-like callable) for its progress lines and returns a dict
of measured numbers. Timings are wall-clock after compilation (each function runs its kernels
once before it times them).
"""
from __future__ import annotations

import copy
import statistics
import time

import numpy as np

from ..dem.scenes import bed_simulation

# The deck lines printed beside the race's figures (what a reader needs to judge the set-up).
KEY_LINES = ("processors", "pair_style", "pair_coeff", "timestep", "neighbor", "neigh_modify", "fix wz", "newton",
             "comm_modify")
BED_SETTLE_S = 0.7


def engine_bytes(sim) -> int:
    """Bytes of every array the simulation holds (state, pair list, history, walls)."""
    return int(sum(v.nbytes for v in vars(sim).values() if isinstance(v, np.ndarray)))


def cost_exponent(particles, seconds_per_step) -> float | None:
    """The slope of log(cost per step) against log(N), least squares: 1 is linear; None for
    fewer than two sizes."""
    if len(particles) < 2:
        return None
    return float(np.polyfit(np.log(particles), np.log(seconds_per_step), 1)[0])


def _wide_bed(n: int, config=None):
    # The bed grows sideways (10 layers at every size), as a wider bin would, so that every
    # size settles alike and the contacts per granule stay the same.
    return bed_simulation(n, per_side=max(1, int(round((n / 10) ** 0.5))), config=config)


def bed_race(particles: int, steps: int, ranks=(1, 2), lammps: bool = True, rounds: int = 1, log=print) -> dict:
    """zbgym on the settled bed (particles granules, settled BED_SETTLE_S, then `steps` timed
    steps) and, with `lammps`, LAMMPS from the same state (zbgym.verify.lammps.bed_run) on each
    rank count with newton pair on and off; the best LAMMPS figure is the one compared.

    With `rounds` > 1 the engines take turns: each round times zbgym, then every LAMMPS run, from
    the bed's state at that round, and the race's figures are the medians over the rounds (its
    ratio the median of the rounds' ratios). A host whose speed swings within minutes (the Zen 5
    host of docs/engine.md) then gives each engine the same windows, and one window no longer
    decides the race. `rounds` holds each round's figures."""
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    t0 = time.perf_counter()
    sim = bed_simulation(particles)
    log(f"set-up and compilation (cached after the first run): {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    sim.run_for(BED_SETTLE_S)
    log(f"settled {BED_SETTLE_S} s ({sim.steps} steps) in {time.perf_counter() - t0:.1f} s")
    result = {"particles": particles, "steps": steps, "time_step_s": sim.dt, "rounds": []}
    for r in range(rounds):
        tag = f"round {r + 1}/{rounds}: " if rounds > 1 else ""
        result["rounds"].append(_bed_round(sim, particles, steps, ranks, lammps, result, lambda x: log(tag + x)))
    runs = result["rounds"]
    for key in ("particle_steps_per_s", "mean_contacts", "seconds", "rebuilds"):
        result[key] = statistics.median(run[key] for run in runs)
    if not lammps:
        return result
    result["lammps_best_particle_steps_per_s"] = statistics.median(run["lammps_best_particle_steps_per_s"] for run in runs)
    result["speedup_vs_best_lammps"] = statistics.median(run["speedup_vs_best_lammps"] for run in runs)
    log(f"{result['lammps_version']}; box {result['lammps_box']}; deck:")
    for line in result["lammps_deck_key_lines"]:
        log(f"    {line}")
    if rounds > 1:
        each = ", ".join(f"{run['speedup_vs_best_lammps']:.2f}" for run in runs)
        log(f"zbgym / best LAMMPS, median of {rounds} rounds = {result['speedup_vs_best_lammps']:.2f} "
            f"(rounds: {each}); zbgym {result['particle_steps_per_s']:.3e}, best LAMMPS "
            f"{result['lammps_best_particle_steps_per_s']:.3e} particle-steps/s (medians)")
    return result


def _bed_round(sim, particles, steps, ranks, lammps, race, log) -> dict:
    """One round of bed_race: zbgym's `steps` from the bed's present state, then each LAMMPS run
    from that state. The LAMMPS version, box and the best run's deck lines go into `race`."""
    r0 = sim.n_rebuilds
    t0 = time.perf_counter()
    sim.run(steps)
    elapsed = time.perf_counter() - t0
    result = {"particle_steps_per_s": particles * steps / elapsed, "mean_contacts": sim.mean_contacts(),
              "seconds": elapsed, "rebuilds": sim.n_rebuilds - r0}
    log(f"zbgym: {result['particle_steps_per_s']:.3e} particle-steps/s, "
        f"mean contacts per particle {result['mean_contacts']:.2f}")
    if not lammps:
        return result
    best, runs = _lammps_best(sim, steps, ranks, log, result["particle_steps_per_s"])
    for (n, newton), run in runs.items():
        result[f"lammps_{n}_rank_newton_{newton}_particle_steps_per_s"] = run["rate"]
    for n in ranks:
        newton = max(("on", "off"), key=lambda m: runs[n, m]["rate"])
        result[f"lammps_{n}_rank_particle_steps_per_s"] = runs[n, newton]["rate"]
        result[f"speedup_vs_lammps_{n}_rank"] = result["particle_steps_per_s"] / runs[n, newton]["rate"]
    race["lammps_deck_key_lines"], race["lammps_version"], race["lammps_box"] = best["deck_key_lines"], best["version"], best["box"]
    result["lammps_best_ranks"], result["lammps_best_particle_steps_per_s"] = best["ranks"], best["rate"]
    result["lammps_best_newton"] = best["newton"]
    result["speedup_vs_best_lammps"] = result["particle_steps_per_s"] / best["rate"]
    log(f"zbgym / best LAMMPS ({best['ranks']} rank(s), newton {best['newton']}) = {result['speedup_vs_best_lammps']:.2f}")
    return result


def _lammps_best(sim, steps, ranks, log, zbgym_rate) -> tuple[dict, dict]:
    """LAMMPS from the simulation's present state (zbgym.verify.lammps.bed_run), `steps` steps on
    each rank count with newton pair on and off: which is faster depends on the machine, so each
    is timed. Returns the best run (its ranks, rate, newton setting, version, box and the deck's
    KEY_LINES) and every run by (ranks, newton)."""
    from . import lammps as lmp

    best, runs = None, {}
    for n in ranks:
        for newton in ("on", "off"):
            run = runs[n, newton] = lmp.bed_run(sim, steps, n, newton)
            log(f"LAMMPS {n} rank(s), newton {newton}, processor grid {run['grid']}: {run['rate']:.3e} "
                f"particle-steps/s; zbgym/LAMMPS = {zbgym_rate / run['rate']:.2f}")
            if best is None or run["rate"] > best["rate"]:
                best = {"ranks": n, "rate": run["rate"], "newton": newton, "version": run["version"], "box": run["box"],
                        "deck_key_lines": [line for line in run["deck"].splitlines() if line.startswith(KEY_LINES)]}
    return best, runs


def scaling(sizes, settle: float, steps: int, log=print, lammps: bool = False, ranks=(1, 2), config=None) -> dict:
    """Particle-steps per second, bytes per granule and contacts per granule of the bed at each
    size (settled `settle` s, then `steps` timed steps), and the fitted exponent of the cost
    per step against N. With `lammps`, LAMMPS too at each size, from the same settled state
    (_lammps_best: each rank count, newton on and off, the best counting), and its exponent: on
    the same host in the same run, it tells the engine's growth from the host's (a bed that
    outgrows a shared cache costs more per granule in any engine). `config` (an EngineConfig)
    runs the beds with other settings, e.g. spatial_sort."""
    rows = []
    for n in sizes:
        sim = _wide_bed(n, config)
        sim.run_for(settle)
        t0 = time.perf_counter()
        sim.run(steps)
        dt = time.perf_counter() - t0
        row = {"particles": n, "particle_steps_per_s": n * steps / dt, "seconds_per_step": dt / steps,
               "bytes_per_granule": engine_bytes(sim) / n, "mean_contacts": sim.mean_contacts()}
        log(f"{n:6d} granules: {row['particle_steps_per_s']:.3e} particle-steps/s, "
            f"{row['bytes_per_granule']:.0f} bytes per granule, {row['mean_contacts']:.2f} contacts")
        if lammps:
            best, _ = _lammps_best(sim, steps, ranks, lambda x: log(f"{n:6d} granules: {x}"), row["particle_steps_per_s"])
            row.update({"lammps_best_ranks": best["ranks"], "lammps_best_newton": best["newton"],
                        "lammps_particle_steps_per_s": best["rate"], "lammps_seconds_per_step": n / best["rate"],
                        "speedup_vs_best_lammps": row["particle_steps_per_s"] / best["rate"]})
        rows.append(row)
    counts = [r["particles"] for r in rows]
    exponent = cost_exponent(counts, [r["seconds_per_step"] for r in rows])
    log(f"cost per step ~ N^{exponent:.3f}" if exponent is not None else "one size: no exponent")
    result = {"scaling": rows, "exponent": exponent, "settle_s": settle, "steps": steps,
              "spatial_sort": sim.config.spatial_sort}
    if lammps:
        result["lammps_version"], result["lammps_deck_key_lines"] = best["version"], best["deck_key_lines"]
        log(f"{best['version']}; deck of the last size:")
        for line in best["deck_key_lines"]:
            log(f"    {line}")
        result["lammps_exponent"] = cost_exponent(counts, [r["lammps_seconds_per_step"] for r in rows])
        if result["lammps_exponent"] is not None:
            log(f"LAMMPS (best of {', '.join(map(str, ranks))} ranks at each size): cost per step ~ "
                f"N^{result['lammps_exponent']:.3f}")
    return result


def storage_order(sizes, settle: float, steps: int, rounds: int = 3, log=print) -> dict:
    """What the order the granules are stored in costs. The bed at each size settled as
    scaling's, then three copies of that state: stored as built (in layers), sorted along a
    Morton curve (Simulation.sort_bodies: what EngineConfig.spatial_sort keeps) and shuffled
    (Simulation.reorder_bodies with a seeded permutation: what a long mixing flow leaves).
    The copies take turns for `rounds` rounds of `steps` steps each; the medians count."""
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    rows = []
    for n in sizes:
        bed = _wide_bed(n)
        bed.run_for(settle)
        sims = {"lattice": bed, "morton": copy.deepcopy(bed), "random": copy.deepcopy(bed)}
        sims["morton"].sort_bodies()
        sims["random"].reorder_bodies(np.random.default_rng(0).permutation(n))
        for sim in sims.values():
            sim.run(100)  # untimed: the copies' first steps on their new pair lists
        rates = {name: [] for name in sims}
        for r in range(rounds):
            for name, sim in sims.items():
                t0 = time.perf_counter()
                sim.run(steps)
                rates[name].append(n * steps / (time.perf_counter() - t0))
            log(f"{n:6d} granules, round {r + 1}/{rounds}: " +
                ", ".join(f"{name} {v[-1]:.3e}" for name, v in rates.items()) + " particle-steps/s")
        for name, sim in sims.items():
            rows.append({"particles": n, "order": name, "particle_steps_per_s": statistics.median(rates[name]),
                         "rounds_particle_steps_per_s": rates[name], "mean_contacts": sim.mean_contacts()})
        log(f"{n:6d} granules, medians: " + ", ".join(f"{r['order']} {r['particle_steps_per_s']:.3e}" for r in rows[-3:])
            + f"; morton / lattice {rows[-2]['particle_steps_per_s'] / rows[-3]['particle_steps_per_s']:.2f}")
    return {"storage_order": rows, "settle_s": settle, "steps": steps, "rounds": rounds}


def bench_times(seeds: int, log=print) -> dict:
    """Seconds per evaluation of each single-granule bench at its defaults, and of the drop as
    the diagnosis runs it (drop.CONVERGED) for a clump (shape 0.5) and under air drag (0.5),
    whose flights are watched step by step to their apex: the median over `seeds` seeds, after
    one untimed run."""
    from ..benches import BENCHES, drop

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


def repose_race(seeds: int, lammps_seeds: int, ranks, log=print) -> dict:
    """The `paper` repose evaluation per seed (seconds, steps, angle) and, on the first
    `lammps_seeds` seeds, the same test in LAMMPS (zbgym.verify.lammps.repose_run) on each rank
    count with newton on and off, the faster counting; the ratio of the median times over the
    seeds both ran."""
    from ..benches import repose
    from . import lammps as lmp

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
