"""Per thread, where a step of the kernel goes: its three parallel passes (pair forces; the
sum per sphere with its wall contacts; the pass over the bodies) timed by each thread and by
the thread that waits for them, so that a thread's busy time in a pass can be set against
the pass's wall time. What a thread did not spend busy in a pass it spent waiting for the
other at the pass's end.

The counted kernel is a copy of kernels.py's, made from its source with cycle counters
(the processor's time-stamp counter) inserted at the start and end of each pass and of each
iteration of it, and two counter arrays added to its arguments. The counters change no
arithmetic, so a counted run ends on the kernel's bits (tests/test_speed.py). A copy is
compiled afresh for each process (about a minute), never cached: it is a measuring
instrument, not a second kernel. `scripts/profile_engine.py --regions` prints the figures.
"""
from __future__ import annotations

import time

import numba
import numpy as np

from ..dem.cycles import now
from ..dem.scenes import bed_simulation
from .kernel_copy import compiled_copy, edited_source

PASSES = ("pair forces", "sum per sphere and walls", "per body")
SLOT = 8  # counters per thread: a row of 64 bytes, so no two threads write one cache line
KERNEL = SLOT - 1  # wall[KERNEL]: the kernel calls' cycles, whole


# (anchor in kernels.py, what it becomes). A pass p's wall time goes to wall[p], each
# thread's busy time to busy[thread, p]. Every anchor must occur exactly once.
_PAIR_START = "        for part in prange(n_parts):\n"
_PAIR_END = "            if timed:\n                row_busy[part, 0] += cycles() - c0\n"
_SUM_START = "        for s in prange(ns):\n            fx = 0.0\n"
_SUM_END = "            s_overlap[s] = ov\n"
_BODY_START = "        for b in prange(nb):\n            m = b_mass[b]\n"
_BODY_END = "\n        b = first_failed(b_status)\n"
_EDITS = (
    ("from numba import njit, prange\n",
     "from numba import get_thread_id, njit, prange\n"),
    ("n_parts, row_cut, row_busy):\n", "n_parts, row_cut, row_busy, busy, wall):\n"),
    (_PAIR_START, "        _w0 = cycles()\n" + _PAIR_START + "            _c0 = cycles()\n"),
    (_PAIR_END, _PAIR_END + "            busy[get_thread_id(), 0] += cycles() - _c0\n"
                            "        wall[0] += cycles() - _w0\n"),
    (_SUM_START, "        _w0 = cycles()\n        for s in prange(ns):\n            _c0 = cycles()\n"
                 "            fx = 0.0\n"),
    (_SUM_END, _SUM_END + "            busy[get_thread_id(), 1] += cycles() - _c0\n"
                          "        wall[1] += cycles() - _w0\n"),
    (_BODY_START, "        _w0 = cycles()\n        for b in prange(nb):\n            _c0 = cycles()\n"
                  "            m = b_mass[b]\n"),
    (_BODY_END, "\n            busy[get_thread_id(), 2] += cycles() - _c0\n        wall[2] += cycles() - _w0\n"
                "        b = first_failed(b_status)\n"),
)

_COUNTED = None


def counted_kernel():
    """The parallel kernel with counters: a function of the kernel's arguments plus
    busy (threads x SLOT, int64) and wall (SLOT, int64). Raises RuntimeError when kernels.py
    no longer has a pass where the counters go."""
    global _COUNTED
    if _COUNTED is None:
        _COUNTED = compiled_copy(edited_source(_EDITS, "counters"), "counted kernel")
    return _COUNTED


def count(sim):
    """Run `sim` on the counted kernel from now on; returns its counters (busy, wall), which
    accumulate over every later call: busy[t, p] thread t's cycles in pass p, wall[p] the
    pass's cycles, wall[KERNEL] the kernel calls' (all from the time-stamp counter)."""
    kernel = counted_kernel()
    busy = np.zeros((numba.config.NUMBA_NUM_THREADS, SLOT), dtype=np.int64)
    wall = np.zeros(SLOT, dtype=np.int64)

    def entry(*args):
        t0 = now()
        try:
            return kernel(*args, busy, wall)
        finally:
            wall[KERNEL] += now() - t0

    sim._entry = entry  # Simulation._kernel_call calls its entry point with the kernel's arguments
    return busy, wall


def regions(particles: int, steps: int, repeats: int, threads=None) -> dict:
    """The settled bed (scripts/bench_engine.py's) on the counted kernel: for each repeat and
    thread count, `steps` steps, each pass's wall time and each thread's busy time in it (us
    per step), the kernel's time outside the passes, and the time outside the kernel (list
    rebuilds, Python). Threads: 1 and 2 (as many as there are, if fewer)."""
    if threads is None:
        threads = sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)})
    sim = bed_simulation(particles)
    sim.run_for(0.7)  # settle, as the speed benchmark does
    busy, wall = count(sim)
    sim.run(10)  # compile the counted copy
    rounds = []
    for _ in range(repeats):
        for n_threads in threads:
            numba.set_num_threads(n_threads)
            busy[:] = 0
            wall[:] = 0
            c0, t0 = now(), time.perf_counter()
            sim.run(steps)
            c1, t1 = now(), time.perf_counter()
            per_us = (t1 - t0) / (c1 - c0) * 1e6 / steps  # cycles -> us per step
            passes = {name: {"wall_us": float(wall[p] * per_us),
                             "busy_us": [float(busy[t, p] * per_us) for t in range(n_threads)]}
                      for p, name in enumerate(PASSES)}
            kernel_us = float(wall[KERNEL] * per_us)
            rounds.append({"threads": n_threads, "step_us": (t1 - t0) / steps * 1e6,
                           "particle_steps_per_s": particles * steps / (t1 - t0),
                           "passes": passes,
                           "kernel_outside_passes_us": kernel_us - sum(v["wall_us"] for v in passes.values()),
                           "outside_kernel_us": (t1 - t0) / steps * 1e6 - kernel_us})
    return {"particles": particles, "steps": steps, "repeats": repeats, "rounds": rounds}
