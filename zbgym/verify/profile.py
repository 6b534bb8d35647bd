"""Where the engine's time goes: the settled bed's step split into its parts, a repose
evaluation's kernel, rebuilds and Python, what this host gives a second thread of loops of
known kind (no engine code), and what it gives a second process running its own bed.
`scripts/profile_engine.py` prints them; docs/engine.md holds the figures. Measured, not
modelled: the parts are timed by wrapping the simulation's own methods, or by running the
same spheres without contacts.
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np

from ..dem import BodyForces, EngineConfig, Simulation, make_sphere
from ..dem.scenes import (BED_DIAMETER, BED_INTERACTION, BED_MATERIAL, BED_SPACING, bed_lattice, bed_simulation,
                          beds_side_by_side)
from ..dem.walls import Plane


def _timed(sim):
    # Seconds in the compiled kernel and in list rebuilds, accumulated by wrapping this
    # simulation's own methods (the results are the unwrapped ones).
    spent = {"kernel": 0.0, "rebuild": 0.0}
    kernel, rebuild = sim._kernel_call, sim._rebuild

    def k(*args):
        t = time.perf_counter()
        try:
            return kernel(*args)
        finally:
            spent["kernel"] += time.perf_counter() - t

    def r(**kw):
        t = time.perf_counter()
        try:
            return rebuild(**kw)
        finally:
            spent["rebuild"] += time.perf_counter() - t

    sim._kernel_call, sim._rebuild = k, r
    return spent


def spread_lattice(n, walls: bool):
    """n spheres 3 diameters apart, at rest, no gravity: no contact ever forms."""
    side = int(np.ceil(n ** (1 / 3)))
    idx = np.arange(n)
    pos = np.stack([idx % side, (idx // side) % side, idx // side**2], axis=1) * 3 * BED_DIAMETER + 0.01
    span = side * 3 * BED_DIAMETER + 0.02
    w = ([Plane((0, 0, 0), (0, 0, 1), 0), Plane((0, 0, 0), (1, 0, 0), 0), Plane((span, 0, 0), (-1, 0, 0), 0),
          Plane((0, 0, 0), (0, 1, 0), 0), Plane((0, span, 0), (0, -1, 0), 0)] if walls else [])
    cfg = EngineConfig(body_forces=BodyForces(gravity=(0.0, 0.0, 0.0)))
    sim = Simulation([make_sphere(p, BED_DIAMETER / 2, 0, BED_MATERIAL.density) for p in pos], w, [BED_MATERIAL],
                     {(0, 0): BED_INTERACTION}, ((-0.01,) * 3, (span + 0.01,) * 3), cfg)
    return sim


def repose_breakdown(seed: int, fidelity: str = "paper", effects: dict | None = None, conditions: dict | None = None,
                      parameters: dict | None = None) -> dict:
    """One repose evaluation (benches.repose.run with these arguments) timed and split: the
    compiled kernel, the neighbour-list rebuilds (the cell-list search on its own) and Python
    (the procedure's checks between kernel calls, the silhouette); kernels compiled or loaded
    first, outside the timing."""
    from ..benches import repose
    from ..dem import neighbors, simulation

    repose.run(fidelity="tiny", effects=effects)  # compile or load the kernels outside the timing
    repose.prepare(fidelity=fidelity, seed=seed, effects=effects, conditions=conditions).sim.run(1)  # parallel too
    spent = {"kernel": 0.0, "rebuild": 0.0, "search": 0.0, "calls": 0, "rebuilds": 0}
    cls = simulation.Simulation
    kernel, rebuild, search = cls._kernel_call, cls._rebuild, neighbors.build_pairs

    def timed(fn, key, count=None):
        def call(*args, **kw):
            t = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                spent[key] += time.perf_counter() - t
                if count:
                    spent[count] += 1
        return call

    cls._kernel_call, cls._rebuild = timed(kernel, "kernel", "calls"), timed(rebuild, "rebuild", "rebuilds")
    simulation.build_pairs = timed(search, "search")
    try:
        t0 = time.perf_counter()
        r = repose.run(parameters, fidelity=fidelity, seed=seed, effects=effects, conditions=conditions)
        total = time.perf_counter() - t0
    finally:
        cls._kernel_call, cls._rebuild, simulation.build_pairs = kernel, rebuild, search
    steps, n, spheres = r.details["steps"], r.conditions["n_granules"], len(r.extra["radii"])
    rows = {"step kernel": spent["kernel"],
            "neighbour-list rebuilds: cell-list search": spent["search"],
            "neighbour-list rebuilds: history, pair tables": spent["rebuild"] - spent["search"],
            "Python (procedure, silhouette)": total - spent["kernel"] - spent["rebuild"]}
    return {"seed": seed, "fidelity": fidelity, "effects": effects or {}, "conditions": conditions or {},
            "parameters": parameters or {},
            "seconds": total, "spheres": spheres, "kernel_ns_per_sphere_step": spent["kernel"] / (steps * spheres) * 1e9, "steps": steps, "granules": n, "angle_deg": r.value,
            "kernel_calls": spent["calls"], "rebuilds": spent["rebuilds"], "breakdown_s": rows,
            "kernel_ns_per_particle_step": spent["kernel"] / (steps * n) * 1e9,
            "ms_per_rebuild": spent["rebuild"] / max(1, spent["rebuilds"]) * 1e3}


@numba.njit(parallel=True, cache=True)
def _chain(a, rounds):
    """Compute-bound: a latency-bound multiply-add chain per element, no memory traffic."""
    for _ in range(rounds):
        for i in numba.prange(a.shape[0]):
            x = a[i]
            for _k in range(40):
                x = x * 0.999999 + 1e-7
            a[i] = x


@numba.njit(parallel=True, cache=True)
def _gather(src, idx, out, rounds):
    """Load-bound, as the pair loop: each element sums 8 rows of `src` near its own index."""
    for _ in range(rounds):
        for i in numba.prange(out.shape[0]):
            acc = 0.0
            for q in range(8):
                j = idx[i * 8 + q]
                acc += src[j, 0] * src[j, 1] + src[j, 2]
            out[i] = acc


@numba.njit(cache=True)
def _roots(a, n):
    """Throughput of square roots: four independent ones per element, summed."""
    s0 = s1 = s2 = s3 = 0.0
    for i in range(n):
        x = a[i & 1023]
        s0 += math.sqrt(x)
        s1 += math.sqrt(x + 1.0)
        s2 += math.sqrt(x + 2.0)
        s3 += math.sqrt(x + 3.0)
    return s0 + s1 + s2 + s3


@numba.njit(cache=True)
def _quotients(a, n):
    """Throughput of divisions: four independent ones per element, summed."""
    s0 = s1 = s2 = s3 = 0.0
    for i in range(n):
        x = a[i & 1023]
        s0 += 1.0 / x
        s1 += 2.0 / x
        s2 += 3.0 / x
        s3 += 5.0 / x
    return s0 + s1 + s2 + s3


def divider() -> dict:
    """ns per square root and per division when nothing else waits on them (one thread): the
    contact law's floor, since the bed's law needs 8 and 7 of them per contact (Hertz,
    restitution dashpot, Mindlin with its spring's rotation, type A)."""
    a = np.random.default_rng(0).random(1024) + 1.0
    n = 20_000_000
    out = {}
    for name, fn in (("sqrt", _roots), ("division", _quotients)):
        fn(a, 10)
        t = time.perf_counter()
        fn(a, n)
        out[f"ns_per_{name}"] = (time.perf_counter() - t) / (4 * n) * 1e9
    out["ns_per_contact_floor"] = 8 * out["ns_per_sqrt"] + 7 * out["ns_per_division"]
    return out


def host(megabytes: float, repeats: int) -> dict:
    """What a second thread gains on this host for loops of known kind (no engine code): the
    compute-bound chain, and the gather over `megabytes` of arrays (the bed's are 4.8 MB), as
    numba parallel loops. Each repeat times 1 and then 2 threads, so the gains are paired."""
    n = max(1000, int(megabytes * 1e6 / 88))  # 24 B of src and 64 B of indices per element
    rng = np.random.default_rng(0)
    src = rng.random((n, 3))
    idx = (np.repeat(np.arange(n), 8) + rng.integers(-64, 65, n * 8)) % n
    out, chain = np.zeros(n), np.ones(4000)
    rounds = max(2, int(100 / megabytes))

    def timed(fn, *args):
        fn(*args[:-1], 1)  # compiled and warm
        t = time.perf_counter()
        fn(*args)
        return time.perf_counter() - t

    gains = {"compute-bound chain": [], "gather": []}
    for _ in range(repeats):
        times = {}
        for threads in (1, 2):
            numba.set_num_threads(threads)
            times[threads] = (timed(_chain, chain, 2000), timed(_gather, src, idx, out, rounds))
        gains["compute-bound chain"].append(times[1][0] / times[2][0])
        gains["gather"].append(times[1][1] / times[2][1])
    return {"megabytes": megabytes, "repeats": repeats, "gain_of_second_thread": gains, "divider": divider()}


def _bed_in_a_process(particles: int, steps: int, barrier) -> tuple[float, str]:
    # One thread, its own settled bed; every process starts its timed steps together. Returns
    # the time and a hash of the final state (the same bed in every process: the same bits).
    import hashlib

    numba.set_num_threads(1)
    sim = bed_simulation(particles)
    sim.run_for(0.7)
    sim.run(10)
    barrier.wait()
    t = time.perf_counter()
    sim.run(steps)
    elapsed = time.perf_counter() - t
    return elapsed, hashlib.sha256(sim.b_pos.tobytes() + sim.b_vel.tobytes()).hexdigest()


def processes(particles: int, steps: int, repeats: int) -> dict:
    """The settled bed's particle-steps per second on 1 thread, on 2 threads, and summed over 2
    processes of 1 thread each running their own bed at the same time (what a decomposition
    into processes, as LAMMPS's ranks, would get from the second core at best: no border
    exchange counted). Each repeat times the three one after the other."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    sim = bed_simulation(particles)
    sim.run_for(0.7)
    sim.run(10)
    rates = {"1 thread": [], "2 threads": [], "2 processes": []}
    states = set()
    ctx = mp.get_context("spawn")
    with mp.Manager() as manager, ProcessPoolExecutor(2, mp_context=ctx) as pool:
        for _ in range(repeats):
            for threads in (1, 2):
                numba.set_num_threads(threads)
                t = time.perf_counter()
                sim.run(steps)
                rates[f"{threads} thread{'s' if threads > 1 else ''}"].append(particles * steps / (time.perf_counter() - t))
            barrier = manager.Barrier(2)
            done = list(pool.map(_bed_in_a_process, [particles] * 2, [steps] * 2, [barrier] * 2))
            rates["2 processes"].append(sum(particles * steps / t for t, _ in done))
            states.update(h for _, h in done)
    return {"particles": particles, "steps": steps, "repeats": repeats, "particle_steps_per_s": rates,
            "same_bed_in_every_process": len(states) == 1}


def decomposition(particles: int, steps: int, repeats: int, settle: float = 0.7) -> dict:
    """What dividing the bed between the threads could give at best on this host: the gain of
    the second thread (a 2-thread timing over the 1-thread timing next to it, so that both meet
    the same window of the host; which goes first alternates from round to round) for one bed of
    2 x `particles` granules (layers sqrt(2) times as wide, so as high as the others), for two
    beds of `particles` side by side (scenes.beds_side_by_side: each thread's share one whole
    bed, no border between the shares), and for one bed of `particles` alone. The two beds must
    not interact: `beds_apart` says that no pair of the final list and no sphere's near-wall
    list joins one bed to the other."""
    side = int(round(bed_lattice(particles)[1] / BED_SPACING))  # granules along a layer's side
    sims = {"one bed of 2N": beds_side_by_side(1, 2 * particles, per_side=int(round(math.sqrt(2) * side))),
            "two beds of N": beds_side_by_side(2, particles),
            "one bed of N": beds_side_by_side(1, particles)}
    for sim in sims.values():
        sim.run_for(settle)
    rates = {name: {"1 thread": [], "2 threads": []} for name in sims}
    for r in range(repeats):
        for name, sim in sims.items():
            for threads in (1, 2) if r % 2 == 0 else (2, 1):
                numba.set_num_threads(threads)
                t = time.perf_counter()
                sim.run(steps)
                rates[name][f"{threads} thread{'s' if threads > 1 else ''}"].append(sim.n_bodies * steps / (time.perf_counter() - t))
    gains = {name: [two / one for one, two in zip(r["1 thread"], r["2 threads"])] for name, r in rates.items()}
    return {"particles": particles, "steps": steps, "repeats": repeats, "particle_steps_per_s": rates,
            "gain_of_second_thread": gains, "beds_apart": _beds_apart(sims["two beds of N"], particles)}


def _beds_apart(sim, n: int) -> bool:
    # Spheres 0..n-1 are the first bed (one sphere per granule), walls 0 and 1 its own, 2 and 3
    # the second bed's, the rest shared.
    ns, nw = sim.s_pos.shape[0], len(sim.walls)
    rows = np.repeat(np.arange(ns), np.diff(sim.row_start))
    walls = sim.sw_wall.reshape(ns, nw)
    listed = np.arange(nw) < sim.sw_count[:, None]
    first = (np.arange(ns) < n)[:, None]
    others = np.where(first, np.isin(walls, (2, 3)), np.isin(walls, (0, 1)))
    return bool(np.all((rows < n) == (sim.pair_j < n)) and not (others & listed).any())


def bed_breakdown(particles: int, steps: int) -> dict:
    """The settled bed's `steps` steps timed as a whole and split: the compiled kernel, the
    neighbour-list rebuilds and Python between calls (wrapping the simulation's own methods);
    the kernel split further by the same spheres without contacts (spread_lattice), with and
    without the bed's walls."""
    sim = bed_simulation(particles)
    sim.run_for(0.7)  # settle (as the speed benchmark does)
    spent = _timed(sim)
    r0 = sim.n_rebuilds
    t0 = time.perf_counter()
    sim.run(steps)
    total = time.perf_counter() - t0
    rebuilds = sim.n_rebuilds - r0
    contacts = sim.mean_contacts()
    free = {}
    for walls in (True, False):
        s = spread_lattice(particles, walls)
        s.run(10)  # compile this path's variant, if any
        t = time.perf_counter()
        s.run(steps)
        free[walls] = time.perf_counter() - t
    ns = particles * steps * 1e-9
    rows = {
        "kick, drift, body update (no contacts, no walls)": free[False],
        "wall tests of spheres away from the walls": free[True] - free[False],
        "pair forces, wall contacts, history and gather": spent["kernel"] - free[True],
        "neighbour-list rebuilds": spent["rebuild"],
        "Python between kernel calls": total - spent["kernel"] - spent["rebuild"],
    }
    result = {"particles": particles, "steps": steps, "threads": numba.get_num_threads(),
              "seconds": total, "particle_steps_per_s": particles * steps / total,
              "mean_contacts": contacts, "rebuilds": rebuilds,
              "breakdown_s": rows, "breakdown_ns_per_particle_step": {k: v / ns for k, v in rows.items()}}
    return result
