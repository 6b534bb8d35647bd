"""Where the engine's time goes on the standard settled bed (scripts/bench_engine.py's).

The measurements are zbgym.verify.profile's; this script parses the options and prints them.

Measured, not modelled: the bed's S steps are timed as a whole, with the time in the
compiled step kernel, in neighbour-list rebuilds (Python + numba, between kernel calls)
and the rest (Python between calls) accumulated by wrapping the simulation's own methods.
The kernel is then split by running it on the same spheres without contacts (a lattice
3 diameters apart, no gravity: integration, wall tests and the pair loop's empty rows) and
without walls as well (integration alone). Pair forces and gather = bed kernel - no-contact
kernel (wall contacts included); wall tests = no-contact - no-walls (with the near-wall
lists, spheres away from the walls test almost none).

    python scripts/profile_engine.py [--particles 4000] [--steps 20000] [--threads T] [--json]

--repose times one angle-of-repose evaluation (benches.repose; `paper` unless --fidelity)
the same way: the compiled kernel, the neighbour-list rebuilds (with the cell-list search on
its own) and the rest (Python: the procedure's checks between kernel calls, the silhouette).
--effect, --condition and --parameter run it as the diagnosis does (an effect on, a
measurement's conditions, a node's contact parameter).

    python scripts/profile_engine.py --repose [--seed 0] [--fidelity paper|fast|tiny]
        [--effect NAME=S ...] [--condition NAME=VALUE ...] [--parameter NAME=VALUE ...]
        [--threads T] [--json]

--host asks what a second thread gains on this host without the engine: a compute-bound
chain and a load-bound gather over --megabytes of arrays (the bed's footprint by default),
as numba parallel loops, 1 and 2 threads paired; and, on one thread, the time per square root
and per division at full throughput (the contact law's floor).

    python scripts/profile_engine.py --host [--megabytes 4.8] [--repeats 5] [--json]

--processes times the settled bed on 1 thread, on 2 threads, and as 2 processes of 1 thread
running their own beds at once (summed): what the second core gives threads against what it
gives processes, as LAMMPS's ranks are, with no border exchange counted.

    python scripts/profile_engine.py --processes [--particles 4000] [--steps 20000] [--repeats 5] [--json]

--decomposition times the second thread's gain, 1 and 2 threads back to back in each round, for
one bed of 2 x --particles granules (as high as the others, wider) and for two beds of --particles
side by side, stored one after the other (each thread's share one whole bed, no border between the
shares: the best case of dividing the bed between the threads), and for one bed of --particles
alone; it checks that no pair or near-wall entry joins the two beds. docs/engine.md's figures:

    python scripts/profile_engine.py --decomposition --particles 4000 --steps 1000 --repeats 8 [--json]

--regions runs the settled bed with the kernel's own pass counters on (zbgym.verify.regions):
each pass's wall time per step, on 1 and 2 threads.

    python scripts/profile_engine.py --regions [--particles 4000] [--steps 20000] [--repeats 5] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys

import numba
import numpy as np

from zbgym.verify import profile, regions


def _pairs(items, option) -> dict:
    out = {}
    for text in items:
        name, sep, value = text.partition("=")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"{option} {text!r}: expected NAME=NUMBER") from None
    return out


def _show_regions(result):
    print(f"the settled bed, {result['particles']} granules, {result['steps']} steps; us per step, each pass's wall time:")
    for r in result["rounds"]:
        cells = [f"{name} {us:.0f}" for name, us in r["passes_us"].items()]
        print(f"  {r['threads']} thread{'s' if r['threads'] > 1 else ' '}  {r['particle_steps_per_s'] / 1e6:5.2f} M  "
              f"step {r['step_us']:5.0f}:  " + ",  ".join(cells) +
              f",  rest of kernel {r['kernel_outside_passes_us']:.0f},  outside it {r['outside_kernel_us']:.0f}")


def _show_processes(result):
    print(f"the settled bed, {result['particles']} granules, {result['steps']} steps, {result['repeats']} rounds:")
    for k, v in result["particle_steps_per_s"].items():
        print(f"  {k:12s} median {np.median(v) / 1e6:.2f} M particle-steps/s  ({', '.join(f'{x / 1e6:.2f}' for x in v)})")


def _show_decomposition(result):
    n = result["particles"]
    print(f"{result['steps']} steps per timing, {result['repeats']} rounds; no pair or near-wall entry joins the two beds: "
          f"{result['beds_apart']}")
    for name, rates in result["particle_steps_per_s"].items():
        gains = result["gain_of_second_thread"][name]
        label = name.replace("2N", str(2 * n)).replace(" N", f" {n}")
        print(f"  {label:24s} 1 thread {np.median(rates['1 thread']) / 1e6:6.2f} M, 2 threads "
              f"{np.median(rates['2 threads']) / 1e6:6.2f} M particle-steps/s (medians); gain "
              f"{', '.join(f'{g:.2f}' for g in gains)} (median {np.median(gains):.2f}x)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repose", action="store_true", help="profile a paper repose evaluation instead")
    ap.add_argument("--seed", type=int, default=0, help="--repose: the evaluation's seed")
    ap.add_argument("--fidelity", default="paper", help="--repose: the fidelity preset (default %(default)s)")
    ap.add_argument("--effect", action="append", default=[], metavar="NAME=S", help="--repose: an effect on")
    ap.add_argument("--condition", action="append", default=[], metavar="NAME=VALUE", help="--repose: a condition")
    ap.add_argument("--parameter", action="append", default=[], metavar="NAME=VALUE",
                    help="--repose: a contact parameter (default: the study's calibrated values)")
    ap.add_argument("--host", action="store_true", help="what a second thread gains on this host, without the engine")
    ap.add_argument("--megabytes", type=float, default=4.8, help="--host: the gather's arrays (default %(default)s)")
    ap.add_argument("--repeats", type=int, default=5, help="--host: paired 1- and 2-thread timings (default %(default)s)")
    ap.add_argument("--processes", action="store_true",
                    help="the bed on 1 thread, 2 threads and 2 processes of 1 thread at once (--repeats times)")
    ap.add_argument("--decomposition", action="store_true",
                    help="the second thread's gain on one bed of 2 x --particles and on two beds of --particles side "
                         "by side, one per thread (--repeats rounds)")
    ap.add_argument("--regions", action="store_true",
                    help="each pass's wall time, 1 and 2 threads (--repeats times; the kernel's own counters)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if (a.regions or a.processes or a.decomposition) and not (a.particles >= 8 and a.steps >= 100 and a.repeats >= 1):
        print("error: --particles must be >= 8, --steps >= 100 and --repeats >= 1", file=sys.stderr)
        return 2
    for flag, measure, show in ((a.regions, regions.regions, _show_regions), (a.processes, profile.processes, _show_processes),
                                (a.decomposition, profile.decomposition, _show_decomposition)):
        if flag:
            result = measure(a.particles, a.steps, a.repeats)
            if a.json:
                print(json.dumps(result))
            else:
                show(result)
            return 0
    if a.host:
        if not (a.megabytes > 0 and a.repeats >= 1):
            print("error: --megabytes must be > 0 and --repeats >= 1", file=sys.stderr)
            return 2
        result = profile.host(a.megabytes, a.repeats)
        if a.json:
            print(json.dumps(result))
        else:
            print(f"gain of the second thread, {a.repeats} paired timings, gather over {a.megabytes:g} MB:")
            for k, v in result["gain_of_second_thread"].items():
                print(f"  {k:28s} median {np.median(v):.2f}x  ({', '.join(f'{g:.2f}' for g in v)})")
            d = result["divider"]
            print(f"one thread: {d['ns_per_sqrt']:.2f} ns per square root, {d['ns_per_division']:.2f} ns per division "
                  f"at full throughput; the bed's 8 + 7 per contact: {d['ns_per_contact_floor']:.1f} ns per contact")
        return 0
    if a.threads:
        numba.set_num_threads(a.threads)
    if a.repose:
        try:
            effects, conditions = (_pairs(a.effect, "--effect"), _pairs(a.condition, "--condition"))
            result = profile.repose_breakdown(a.seed, a.fidelity, effects, conditions, _pairs(a.parameter, "--parameter"))
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        if a.json:
            print(json.dumps(result))
        else:
            print(f"repose {a.fidelity}, seed {a.seed}: {result['seconds']:.1f} s, {result['steps']} steps, "
                  f"{result['granules']:.0f} granules ({result['spheres']} spheres), {result['rebuilds']} rebuilds "
                  f"({result['ms_per_rebuild']:.2f} ms each), kernel {result['kernel_ns_per_particle_step']:.1f} "
                  f"ns per particle-step ({result['kernel_ns_per_sphere_step']:.1f} per sphere-step), "
                  f"angle {result['angle_deg']:.2f} deg")
            for k, v in result["breakdown_s"].items():
                print(f"  {k:48s} {v:7.2f} s  {100 * v / result['seconds']:5.1f} %")
        return 0
    if a.particles < 8 or a.steps < 100:
        print("error: --particles must be >= 8 and --steps >= 100", file=sys.stderr)
        return 2
    result = profile.bed_breakdown(a.particles, a.steps)
    rows, total, ns = result["breakdown_s"], result["seconds"], a.particles * a.steps * 1e-9
    if a.json:
        print(json.dumps(result))
    else:
        print(f"{a.particles} granules, {a.steps} steps, {result['threads']} threads: {total:.2f} s, "
              f"{result['particle_steps_per_s']:.3e} particle-steps/s, {result['mean_contacts']:.2f} contacts per granule, "
              f"{result['rebuilds']} rebuilds")
        for k, v in rows.items():
            print(f"  {k:48s} {v:7.2f} s  {100 * v / total:5.1f} %  {v / ns:6.1f} ns per particle-step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
