"""Time the DEM engine on the standard settled bed (and, with --vs-lammps, LAMMPS on the same bed).

The bed: N granules (default 4000, a 20 x 20 x 10 simple cubic lattice at 6 mm with 0.5 mm
seeded jitter) in a closed box, d 5.127 mm, rho 997, E 15.68 MPa, nu 0.168, e 0.4, mu_s 0.6,
mu_r 0.014 (type A), gravity, dt = 20 % of Rayleigh; settled for 0.7 s, then S timed steps.
LAMMPS starts from zbgym's settled bed (positions and velocities), runs 500 warm-up steps
and then the same S steps, timed by its own "Loop time", on 1 and 2 MPI ranks.

    python scripts/bench_engine.py [--particles N] [--steps S] [--threads T] [--vs-lammps] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numba

from zbgym.dem.materials import effective_shear_modulus, effective_youngs_modulus
from zbgym.dem.scenes import BED_DIAMETER, BED_INTERACTION, BED_MATERIAL, bed_simulation


def lammps_rate(sim, steps: int, ranks: int) -> float:
    from zbgym.verify import lammps as lmp

    side = float(sim.w_geom0[2, 0])  # the +x wall
    m = BED_MATERIAL
    xt = lmp.tangential_damping_ratio(effective_youngs_modulus(m, m), effective_shear_modulus(m, m))
    e, mu, mu_r = BED_INTERACTION.restitution, BED_INTERACTION.static_friction, BED_INTERACTION.rolling_friction
    # sds saturates at mu_roll R_eff F_n: R_eff = R/2 between equal spheres, R on a wall.
    law_pp = lmp.granular_law(m.youngs_modulus, e, m.poisson_ratio, xt, mu, 2 * mu_r, 1000.0, 0.0)
    law_w = lmp.granular_law(m.youngs_modulus, e, m.poisson_ratio, xt, mu, mu_r, 1000.0, 0.0)
    data = "bed.data"
    lo, hi = sim.lo, sim.hi
    deck = lmp.granular_deck(law_pp, sim.dt, sim.skin, f"""fix wz all wall/gran granular {law_w} zplane 0.0 NULL
fix wx all wall/gran granular {law_w} xplane 0.0 {side}
fix wy all wall/gran granular {law_w} yplane 0.0 {side}
fix g all gravity 9.81 vector 0 0 -1
thermo 1000
run 500
run {steps}""", data_file=data)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp, data)
        lmp.write_data(p, sim.b_pos, sim.b_vel, BED_DIAMETER, m.density, lo, hi)
        log, _ = lmp.run_deck(deck, {data: p.read_text()}, ranks=ranks)
    seconds, n = lmp.loop_time(log)
    return len(sim.b_pos) * n / seconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    ap.add_argument("--vs-lammps", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.particles < 1 or a.steps < 1:
        print("error: --particles and --steps must be >= 1", file=sys.stderr)
        return 2
    if a.threads:
        numba.set_num_threads(a.threads)
    log = (lambda *x: print(*x, file=sys.stderr)) if a.json else print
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
        for ranks in (1, 2):
            rate = lammps_rate(sim, a.steps, ranks)
            result[f"lammps_{ranks}_rank_particle_steps_per_s"] = rate
            result[f"speedup_vs_lammps_{ranks}_rank"] = result["particle_steps_per_s"] / rate
            log(f"LAMMPS {ranks} rank(s): {rate:.3e} particle-steps/s; zbgym/LAMMPS = "
                f"{result['particle_steps_per_s'] / rate:.2f}")
    if a.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
