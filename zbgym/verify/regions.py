"""Where a step of the kernel goes: each pass's wall time (state.PASSES), from the cycle
counters the step loop itself keeps while a simulation is `profiling` (kernels._run_steps).
The counters change no arithmetic: a profiled run ends on the kernel's bits
(tests/test_speed.py). `scripts/profile_engine.py --regions` prints the figures.
"""
from __future__ import annotations

import time

import numba

from ..dem.cycles import now
from ..dem.scenes import bed_simulation
from ..dem.state import P_KERNEL, PASSES


def count(sim):
    """Profile `sim` from now on; returns its counters, which accumulate over every later
    call: wall[p] pass p's cycles (PASSES), wall[P_KERNEL] the kernel calls' (all from the
    time-stamp counter)."""
    sim.profiling = True
    sim._entry = None  # the profiled call has other arguments' values, not other types
    kernel = sim._kernel
    wall = sim.profile_wall
    wall[:] = 0

    def entry(*args):
        t0 = now()
        try:
            return kernel(*args)
        finally:
            wall[P_KERNEL] += now() - t0

    sim._entry = entry  # Simulation._kernel_call calls its entry point with the kernel's arguments
    return wall


def regions(particles: int, steps: int, repeats: int, threads=None) -> dict:
    """The settled bed (scripts/bench_engine.py's): for each repeat and thread count, `steps`
    steps, each pass's wall time (us per step), the kernel's time outside the passes, and the
    time outside the kernel (list rebuilds, Python). Threads: 1 and 2 (as many as there are,
    if fewer)."""
    if threads is None:
        threads = sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)})
    sim = bed_simulation(particles)
    sim.run_for(0.7)  # settle, as the speed benchmark does
    wall = count(sim)
    rounds = []
    for _ in range(repeats):
        for n_threads in threads:
            numba.set_num_threads(n_threads)
            sim.run(10)  # the rows' cuts for this thread count
            wall[:] = 0
            c0, t0 = now(), time.perf_counter()
            sim.run(steps)
            c1, t1 = now(), time.perf_counter()
            per_us = (t1 - t0) / (c1 - c0) * 1e6 / steps  # cycles -> us per step
            passes = {name: float(wall[p] * per_us) for p, name in enumerate(PASSES)}
            kernel_us = float(wall[P_KERNEL] * per_us)
            rounds.append({"threads": n_threads, "step_us": (t1 - t0) / steps * 1e6,
                           "particle_steps_per_s": particles * steps / (t1 - t0),
                           "passes_us": passes,
                           "kernel_outside_passes_us": kernel_us - sum(passes.values()),
                           "outside_kernel_us": (t1 - t0) / steps * 1e6 - kernel_us})
    return {"particles": particles, "steps": steps, "repeats": repeats, "rounds": rounds}
