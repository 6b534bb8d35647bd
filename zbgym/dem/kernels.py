"""The time-step kernel: many velocity-Verlet steps of rigid bodies made of spheres, in one
compiled call, as a loop over the passes of passes.py on the grouped state of state.py.

Each step: the bodies' half kick and drift with their spheres placed; the walls' poses and
near-wall lists; a check of the pair list (the call returns REBUILD once a sphere has moved
half the skin: the caller rebuilds the list and resumes the step); the pair forces (the rows
cut between the threads by measured time); the sum per sphere in a fixed order plus its wall
contacts; the sum per body and the second half kick. Every loop writes only its own index, so
the result does not depend on the number of threads or on where rows are cut. The loop and
its passes are compiled twice: parallel (large systems) and serial (a lone granule, where
thread start-up would cost more than the work).

With Settings.profile the loop adds each pass's cycles to Work.wall and every thread's busy
cycles in it to Work.busy (zbgym.verify.regions reads them); the counters change no
arithmetic.
"""
from __future__ import annotations

import math
import types

from numba import njit

from . import mesh_pass, passes
from .cycles import cycles
# The passes the loop calls, by name: _kernel compiles the loop against their compiled variants.
from .passes import advance_bodies, pair_forces, sphere_sums, walls_and_lists  # noqa: F401
from .mesh_pass import mesh_contacts, mesh_loads, mesh_motion  # noqa: F401
from .passes import flag_moved, lists_watch, scatter_chunk, shared_coefficients  # noqa: F401 (the tests' names)
from .rotation import quat_to_matrix  # noqa: F401 (Simulation's)
from .state import (LEFT_DOMAIN, MESH_CROWDED, MOVED_FLAGS_LENGTH, NO_CONTACT, NON_FINITE, OK, OVERLAP,  # noqa: F401
                    P_BODIES, P_DRIFT, P_MESHES, P_PAIRS, P_SUMS, P_WALLS, PAIR_OUT_WIDTH, PAIRS_MOVED, REBUILD, WALLS_MOVED, WATCHED)

PRIME = 1  # mode: compute forces at the current state, no motion
RESUME = 2  # mode: continue a step whose drift was done before a rebuild

# The watch (a float array) of one body followed inside a call, so that a bench's stop
# condition costs no call per look. Its kind (WATCH_KIND):
# - WATCH_APEX, looked at after every step: the call stops after the first step at which the
#   body's lowest point lies below WATCH_FLOOR, or its centre moves down and lies WATCH_FALL
#   below the highest it reached; until then WATCH_LOWEST and WATCH_CENTRE hold the highest the
#   lowest point and the centre reached (at step ends).
# - WATCH_REST, looked at every WATCH_PERIOD steps (WATCH_PHASE counts the steps since the last
#   look): the call stops at the first look at which the body's speed and its spin times
#   WATCH_REACH have both stayed below WATCH_SPEED, at every look, for WATCH_REST_TIME
#   (WATCH_STILL_SINCE: the time of the first such look, or -inf), with WATCH_OUTCOME =
#   WATCH_AT_REST; or, not at rest, at the first look at or after WATCH_TIME_LIMIT, with
#   WATCH_OUTCOME = WATCH_TIME_UP.
WATCH_KIND = 0
WATCH_APEX, WATCH_REST = 0, 1
WATCH_FLOOR, WATCH_FALL, WATCH_LOWEST, WATCH_CENTRE = 1, 2, 3, 4
(WATCH_PERIOD, WATCH_PHASE, WATCH_SPEED, WATCH_REACH, WATCH_REST_TIME, WATCH_STILL_SINCE, WATCH_TIME_LIMIT,
 WATCH_OUTCOME) = 1, 2, 3, 4, 5, 6, 7, 8
WATCH_AT_REST, WATCH_TIME_UP = 1.0, 2.0
WATCH_LENGTH = 9


@njit(cache=True)
def first_failed(b_status):
    """The first body whose status is not OK, or -1: counted first (a loop without an exit,
    which the compiler vectorises), searched only when there is one."""
    n_bad = 0
    for b in range(b_status.shape[0]):
        n_bad += 1 if b_status[b] != OK else 0
    if n_bad > 0:
        for b in range(b_status.shape[0]):
            if b_status[b] != OK:
                return b
    return -1


@njit(cache=True)
def looks(watch):
    """Whether the watch looks at this step's end: an apex watch after every step, a rest watch
    every WATCH_PERIOD steps (counted in WATCH_PHASE)."""
    if watch[WATCH_KIND] != WATCH_REST:
        return True
    watch[WATCH_PHASE] += 1.0
    if watch[WATCH_PHASE] < watch[WATCH_PERIOD]:
        return False
    watch[WATCH_PHASE] = 0.0
    return True


@njit(cache=True)
def watched(b, watch, t, b_pos, b_vel, b_omega, b_sph_start, s_pos, s_radius):
    """Look at body b's watch at the end of a step (time t); True when its stop condition
    holds. The kernel calls it only at the steps a watch looks at (its arrays' reference
    counts cost a call per step about a third of a lone granule's step, measured)."""
    if watch[WATCH_KIND] == WATCH_REST:
        vx, vy, vz = b_vel[b, 0], b_vel[b, 1], b_vel[b, 2]
        wx, wy, wz = b_omega[b, 0], b_omega[b, 1], b_omega[b, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        spin = math.sqrt(wx * wx + wy * wy + wz * wz) * watch[WATCH_REACH]
        if speed < watch[WATCH_SPEED] and spin < watch[WATCH_SPEED]:
            if watch[WATCH_STILL_SINCE] == -math.inf:
                watch[WATCH_STILL_SINCE] = t
            if t - watch[WATCH_STILL_SINCE] >= watch[WATCH_REST_TIME]:
                watch[WATCH_OUTCOME] = WATCH_AT_REST
                return True
        else:
            watch[WATCH_STILL_SINCE] = -math.inf
        if t >= watch[WATCH_TIME_LIMIT]:
            watch[WATCH_OUTCOME] = WATCH_TIME_UP
            return True
        return False
    low = math.inf
    for s in range(b_sph_start[b], b_sph_start[b + 1]):
        low = min(low, s_pos[s, 2] - s_radius[s])
    if low < watch[WATCH_FLOOR]:
        return True
    watch[WATCH_LOWEST] = max(watch[WATCH_LOWEST], low)
    watch[WATCH_CENTRE] = max(watch[WATCH_CENTRE], b_pos[b, 2])
    return b_vel[b, 2] < 0.0 and b_pos[b, 2] < watch[WATCH_CENTRE] - watch[WATCH_FALL]


# The pair forces' rows are cut between the threads (row_cut[p]..row_cut[p + 1] for part p;
# the last entry holds the number of parts the cuts are for) by measured time: on the EPYC
# host one thread's share ran up to 1.5 times slower per row than the other's in some windows
# (docs/engine.md, "Threads on the EPYC host"). Every row writes only its own pairs, so the
# cuts change no result: the same bits with any cuts (tests/test_engine.py).
BALANCE_STEPS = 20  # steps between moves of the cuts
ROW_BUSY_WIDTH = 8  # row_busy[p, 0]: part p's cycles since the last move; a row per part,
# 64 bytes, so that no two threads write one cache line; row_busy[0, 1]: steps since then


@njit(cache=True)
def even_rows(row_cut, row_busy, n_parts, n):
    """Equal cuts of n rows into n_parts (a new simulation, another thread count, bodies removed)."""
    for p in range(n_parts + 1):
        row_cut[p] = p * n // n_parts
    row_cut[row_cut.shape[0] - 1] = n_parts
    row_busy[:, :] = 0


@njit(cache=True)
def balance_rows(row_cut, row_busy, n_parts, n):
    """Move the cuts so that each part would take the same time at the rows per cycle it
    measured since the last move, halfway there (the times are noisy); each part keeps a row."""
    speed = 0.0  # rows per cycle, all parts
    for p in range(n_parts):
        if row_busy[p, 0] <= 0 or n < n_parts:
            row_busy[:, :2] = 0
            return
        speed += (row_cut[p + 1] - row_cut[p]) / row_busy[p, 0]
    cut = 0.0
    lo = 0  # part p's first row before the move
    for p in range(n_parts - 1):
        size = row_cut[p + 1] - lo
        lo = row_cut[p + 1]
        cut += 0.5 * (size + n * (size / row_busy[p, 0]) / speed)
        row_cut[p + 1] = min(max(int(cut), row_cut[p] + 1), n - (n_parts - 1 - p))
    row_busy[:, :2] = 0


@njit(cache=True)
def lap(profile, wall, p, since):
    """When profiling, add the cycles since `since` to pass p's wall time and return the counter."""
    if not profile:
        return 0
    c = cycles()
    wall[p] += c - since
    return c


def _run_steps(n_steps, mode, t, bodies, spheres, pairs, walls, meshes, law, work, settings):
    """Advance up to n_steps from time t (mode PRIME: only the forces at the current state);
    returns (status, steps done, offending body, its value, time).

    Status REBUILD: a sphere has moved half the skin; the caller rebuilds the pair list and
    calls again with mode RESUME, which finishes the interrupted step without drifting twice.
    With settings.watch_body >= 0 the call follows that body (work.watch, WATCH_*) and returns
    WATCHED once its stop condition holds: a bench that needs the highest point of a flight or
    the moment a granule comes to rest gets it from one call, not one call per look."""
    dt, skin, n_parts, watch_body, profile = settings.dt, settings.skin, settings.n_parts, settings.watch_body, settings.profile
    moved_flags, row_cut, row_busy, watch, wall = work.moved_flags, work.row_cut, work.row_busy, work.watch, work.wall
    ns = spheres.pos.shape[0]
    nw = walls.type.shape[0]
    lists = settings.use_pairs or meshes.motion.shape[0] > 0  # a pair list, or near-triangle lists
    prime = mode == PRIME
    pair_limit = 0.25 * skin * skin  # squared: half the skin
    wall_moved = 0.0
    n_iter = 1 if prime else n_steps
    if row_cut[row_cut.shape[0] - 1] != n_parts or row_cut[n_parts] != ns:
        even_rows(row_cut, row_busy, n_parts, ns)
    timed = n_parts > 1  # one part has nothing to balance (a lone granule: 2 x 12 ns a step)
    half = 0.0 if prime else 0.5 * dt
    step_dt = 0.0 if prime else dt
    done = 0
    drifted = False
    shared_cf = settings.chunked and shared_coefficients(work.chunk, n_parts, spheres.material, law.coef)
    for it in range(n_iter):
        resuming = it == 0 and mode == RESUME
        c = cycles() if profile else 0
        if not (resuming or drifted):  # a call's first drift (the others join the body pass)
            wall_moved = lists_watch(t + step_dt, moved_flags, walls.speed, walls.tau_build, walls.motion, walls.mparam)
            advance_bodies(bodies, spheres, moved_flags, settings.gravity, settings.lo, settings.hi, settings.max_overlap,
                           half, step_dt, False, True, pair_limit, wall_moved, skin, nw)
            c = lap(profile, wall, P_DRIFT, c)
        if not resuming:
            t += step_dt
            walls_and_lists(t, spheres, walls, moved_flags, wall_moved, skin, settings.reach)
            mesh_motion(t, meshes, moved_flags, skin)
            c = lap(profile, wall, P_WALLS, c)
            # The pair list (and the near-triangle lists) hold while no sphere has moved half the
            # skin since they were built (and no mesh half the skin).
            if lists and moved_flags[PAIRS_MOVED]:
                return REBUILD, done, -1, 0.0, t
        pair_forces(bodies, spheres, pairs, law, work, step_dt, settings.chunked, shared_cf, n_parts, timed)
        c = lap(profile, wall, P_PAIRS, c)
        sphere_sums(t, bodies, spheres, pairs, walls, law, step_dt)
        c = lap(profile, wall, P_SUMS, c)
        if meshes.motion.shape[0] > 0:
            mesh_contacts(t, bodies, spheres, meshes, law, step_dt)
            crowded = mesh_loads(meshes, step_dt)
            if crowded >= 0:
                return MESH_CROWDED, done, spheres.body[crowded], meshes.cand_count[crowded], t
            c = lap(profile, wall, P_MESHES, c)
        # The next step's first half kick and drift join this step's second half kick: not on
        # a call's last step, so that a call returns full-step velocities, nor before a watch's
        # look, which reads the step's end state. The same operations in the same order.
        drifted = not prime and it + 1 < n_iter and not (watch_body >= 0 and (
            watch[WATCH_KIND] == WATCH_APEX or watch[WATCH_PHASE] + 1.0 >= watch[WATCH_PERIOD]))
        if drifted:
            wall_moved = lists_watch(t + step_dt, moved_flags, walls.speed, walls.tau_build, walls.motion, walls.mparam)
        advance_bodies(bodies, spheres, moved_flags, settings.gravity, settings.lo, settings.hi, settings.max_overlap,
                       half, step_dt, True, drifted, pair_limit, wall_moved, skin, nw)
        c = lap(profile, wall, P_BODIES, c)
        b = first_failed(bodies.status)
        if b >= 0:
            return bodies.status[b], done, b, bodies.bad_value[b], t
        if prime:
            continue
        done += 1
        if timed:
            row_busy[0, 1] += 1
            if row_busy[0, 1] >= BALANCE_STEPS:
                balance_rows(row_cut, row_busy, n_parts, ns)
        if watch_body >= 0 and looks(watch) and watched(watch_body, watch, t, bodies.pos, bodies.vel, bodies.omega,
                                                        bodies.sph_start, spheres.pos, spheres.radius):
            return WATCHED, done, watch_body, 0.0, t
    return OK, done, -1, 0.0, t


PASS_FUNCTIONS = (("advance_bodies", passes), ("walls_and_lists", passes), ("pair_forces", passes),
                  ("sphere_sums", passes), ("mesh_motion", mesh_pass), ("mesh_contacts", mesh_pass))


def _variant(fn, name: str, namespace: dict, **options):
    # A distinct function object (and qualified name) per variant, so numba's on-disk cache
    # keeps the serial and the parallel machine code apart; `namespace` is what its globals
    # resolve to (the step loop's: the passes of its own variant).
    copy = types.FunctionType(fn.__code__, namespace, name, fn.__defaults__, fn.__closure__)
    copy.__qualname__ = name
    copy.__doc__ = fn.__doc__
    return njit(cache=True, error_model="numpy", **options)(copy)


# The serial loop runs numba's parallel pipeline with every parallel transformation off:
# `prange` stays a plain loop, but its copy propagation removes the copies of the grouped
# arguments that inlining the passes makes (102 against 192 ns a lone granule's step).
# numba warns, when it compiles such a loop, that it has nothing parallel in it: that is the
# point. Simulation silences exactly this warning around the call that compiles.
NOTHING_PARALLEL = "(?s).*'parallel=True' was specified but no transformation"
_SERIAL = dict(comprehension=False, prange=False, setitem=False, numpy=False, reduction=False, inplace_binop=False,
               stencil=False, fusion=False)


def _kernel(suffix: str, parallel: bool):
    """The step loop with its passes inlined (numba's IR), compiled for many threads (each
    `prange` loop runs on the threads) or for one. Called passes would cost more than a lone
    granule's step: their grouped arguments travel as some 400 machine words (measured: 790
    against 129 ns a step); inlined, nothing is passed. The serial loop has no reference
    counting (no NRT: the kernel allocates nothing)."""
    namespace = dict(globals())
    compiled = {p: _variant(getattr(module, p), f"{p}_{suffix}", module.__dict__, inline="always", parallel=parallel)
                for p, module in PASS_FUNCTIONS}
    namespace.update(compiled)
    options = dict(parallel=True) if parallel else dict(parallel=_SERIAL, _nrt=False)
    return _variant(_run_steps, f"run_steps_{suffix}", namespace, **options), compiled


run_steps_parallel, passes_parallel = _kernel("parallel", True)
run_steps_serial, passes_serial = _kernel("serial", False)
