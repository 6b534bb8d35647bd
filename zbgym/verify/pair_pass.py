"""What the pair forces' pass costs, part by part, on the settled bed.

Copies of the kernel (zbgym.verify.kernel_copy) from which one more part of the pass is taken
out at each stage: the vectorised law (contact.common_law_chunk), then the copy of its results
to the pairs' rows (kernels.scatter_chunk), then the gather of each contact's inputs into the
chunk, then the clearing of pairs that leave contact, and last the whole pass (the loop over
the pairs, their partners' loads and the contact test). Each copy evaluates the forces of the
same bed at the same state (the kernel's PRIME mode: no motion, so every copy sees the same
contacts), and the difference between two stages is the cost of the part taken out between
them; the last stage is what the force evaluation spends outside the pass (the sum per sphere
with its wall contacts, the pass over the bodies, which in PRIME mode does no kick or drift).
The copies compute wrong forces by design: they time, they never run a simulation forward.

    python scripts/profile_engine.py --pair-pass [--particles 4000] [--repeats 5] [--threads T] [--json]
"""
from __future__ import annotations

import copy
import time

import numba
import numpy as np

from ..dem import kernels
from ..dem.scenes import bed_simulation
from .kernel_copy import compiled_copy, edited_source

_LAW = "common_law_chunk(chunk, part, n_chunk, step_dt, roll_a, clamp)\n"
_SCATTER = "scatter_chunk(chunk, chunk_pair, part, n_chunk, pair_out, pair_hist, ht)\n"
_GATHER = "                    if chunked:\n                        # The contact's inputs"
_CLEAR = "                        if pair_out[k, 9] != NO_CONTACT:\n"
_PASS = "        for part in prange(n_parts):\n            c0 = cycles() if timed else 0\n"

# (the part taken out at this stage, its edits: (anchor, replacement, occurrences)); each stage
# keeps the edits of those before it.
STAGES = (
    ("the vectorised law", ((_LAW, "pass\n", 2),)),
    ("the copy of the law's results to the pairs' rows", ((_SCATTER, "pass\n", 2),)),
    ("the gather of each contact's inputs", ((_GATHER, "                    if chunked:\n"
                                                       "                        continue\n"
                                                       "                        # The contact's inputs", 1),)),
    ("clearing the pairs that leave contact", ((_CLEAR, "                        if False:\n", 1),)),
    ("the loop over the pairs and their contact test", ((_PASS, "        for part in prange(0):\n"
                                                                "            c0 = cycles() if timed else 0\n", 1),)),
)
REST = "outside the pair pass (sum per sphere and walls, bodies)"


def stage_sources() -> list[str]:
    """The edited kernel source of each stage (RuntimeError if kernels.py lost an anchor)."""
    out, edits = [], []
    for _, stage in STAGES:
        edits += stage
        out.append(edited_source([(a, b) for a, b, _ in edits], "pair-pass stage", [n for _, _, n in edits]))
    return out


def _evaluations_per_s(sim, kernel, calls: int) -> float:
    sim._kernel = kernel
    sim._entry = kernel
    t0 = time.perf_counter()
    for _ in range(calls):
        sim._kernel_call(0, kernels.PRIME)
    return calls / (time.perf_counter() - t0)


def pair_pass(particles: int, repeats: int, calls: int = 300, log=print) -> dict:
    """The settled bed's force evaluation (us) on the kernel and on each stage's copy, timed in
    `repeats` alternating rounds of `calls` evaluations (median over the rounds), and each
    part's cost as the difference of two stages' medians."""
    bed = bed_simulation(particles)
    bed.run_for(0.7)  # settle, as the speed benchmark does
    if not bed.chunked_law:
        raise ValueError("the bed's law does not take the vectorised path; nothing to take apart")
    log(f"compiling {len(STAGES)} copies of the kernel (about a minute each) ...")
    copies = [("the kernel", kernels.run_steps_parallel)]
    copies += [(name, compiled_copy(src, f"pair pass {n}")) for n, ((name, _), src) in
               enumerate(zip(STAGES, stage_sources()))]
    sims = [copy.deepcopy(bed) for _ in copies]
    for sim, (_, k) in zip(sims, copies):
        _evaluations_per_s(sim, k, 3)  # compile, warm up
    us = {name: [] for name, _ in copies}
    for r in range(repeats):
        for sim, (name, k) in zip(sims, copies):
            us[name].append(1e6 / _evaluations_per_s(sim, k, calls))
        log(f"round {r + 1}/{repeats}: " + ", ".join(f"{v[-1]:.0f}" for v in us.values()) + " us")
    med = [float(np.median(v)) for v in us.values()]
    parts = {name: med[n] - med[n + 1] for n, (name, _) in enumerate(STAGES)}
    parts[REST] = med[-1]
    contacts = int((bed.pair_out[:len(bed.pair_j), kernels.PAIR_OUT_WIDTH - 1] > 0).sum())  # overlap / radius
    return {"particles": particles, "threads": numba.get_num_threads(), "repeats": repeats, "calls": calls,
            "pairs": int(len(bed.pair_j)),
            "contacts": contacts, "evaluation_us": med[0], "stage_us": dict(zip(us, med)),
            "part_us": parts, "rounds_us": us}
