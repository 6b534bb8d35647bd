"""The time-step kernel: many velocity-Verlet steps of rigid bodies made of spheres, in one
compiled call.

Each step: half kick and drift of the bodies (and their spheres), wall poses, a check of the
pair list (the call returns REBUILD once a sphere has moved half the skin; the caller
rebuilds the list and resumes the step), pair forces (row by row, the rows cut between the
threads by measured time), the sum per sphere in a fixed order plus its wall contacts, then
the sum per body and the second half kick. Every loop writes only its own index, so the
result does not depend on the number of threads or on where the rows are cut. The same
source is compiled twice: parallel (large systems) and serial (a lone granule, where thread
start-up would cost more than the work).
"""
from __future__ import annotations

import math
import types

from numba import njit, prange

from .contact import (CHUNK, G_BETA, G_D2, G_DX, G_DY, G_DZ, G_E_STAR, G_G_STAR, G_HX, G_INV_I_SUM, G_M_EFF, G_MU_R,
                      G_MU_S, G_R_EFF, G_RI, G_RJ, G_VIX, G_VJX, G_WIX, G_WJX, O_H, O_OUT, common_law_chunk, contact_force,
                      jkr_holds, pair_coefficients, pair_kinematics, pair_torques)
from .cycles import cycles
from .model import (C_BETA, C_E_STAR, C_G_STAR, C_MU_R, C_MU_S, M_CLAMP, M_H_NORMAL, M_H_ROLLING, M_H_TANGENTIAL,
                    M_NORMAL, M_ROLLING, MODEL_LENGTH, NORMAL_JKR, ROLLING_A, ROLLING_C)
from .walls import PLANE, update_wall_poses, wall_closest_point, wall_distance, wall_point_velocity, wall_travel

assert MODEL_LENGTH == 9, "the kernel unpacks exactly MODEL_LENGTH model entries into `law`"

OK = 0
NON_FINITE = 1
LEFT_DOMAIN = 2
OVERLAP = 3
REBUILD = 4  # not an error: the pair list must be rebuilt before this step's forces
WATCHED = 5  # not an error: the watched body met its stop condition (WATCH_* below)

PRIME = 1  # mode: compute forces at the current state, no motion
RESUME = 2  # mode: continue a step whose drift was done before a rebuild

PAIR_OUT_WIDTH = 10  # F on i (3), torque on i (3), torque on j (3), overlap / min radius
# pair_out[k, 9] of a pair out of contact whose zero row and cleared history are written: the
# next steps out of contact skip rewriting them (measured: 3 % of the bed's step).
NO_CONTACT = -math.inf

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


@njit(cache=True, inline="always")
def quat_to_matrix(q, b):
    """Rotation matrix of body b's unit quaternion q[b] = (w, x, y, z), as a 9-tuple in row
    order (scalars, so the hot loops allocate nothing). The helpers here take the whole array
    and an index, not a row view: a view is reference-counted, an atomic operation that the
    threads contend for (measured: the body update barely gained from a second thread)."""
    w, x, y, z = q[b, 0], q[b, 1], q[b, 2], q[b, 3]
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


@njit(cache=True, inline="always")
def world_omega(R, inv_i, L, b):
    """omega = R I^-1 R^T L of body b (angular momentum L[b] in the world frame, inertia
    inv_i[b] in the body frame)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    a0 = r00 * L[b, 0] + r10 * L[b, 1] + r20 * L[b, 2]
    a1 = r01 * L[b, 0] + r11 * L[b, 1] + r21 * L[b, 2]
    a2 = r02 * L[b, 0] + r12 * L[b, 1] + r22 * L[b, 2]
    b0 = inv_i[b, 0, 0] * a0 + inv_i[b, 0, 1] * a1 + inv_i[b, 0, 2] * a2
    b1 = inv_i[b, 1, 0] * a0 + inv_i[b, 1, 1] * a1 + inv_i[b, 1, 2] * a2
    b2 = inv_i[b, 2, 0] * a0 + inv_i[b, 2, 1] * a1 + inv_i[b, 2, 2] * a2
    return (r00 * b0 + r01 * b1 + r02 * b2,
            r10 * b0 + r11 * b1 + r12 * b2,
            r20 * b0 + r21 * b1 + r22 * b2)


@njit(cache=True, inline="always")
def rotate_quaternion(q, b, wx, wy, wz, dt):
    """q[b] <- exp(w dt / 2) q[b]: the exact rotation by the angle |w| dt about w (world frame)."""
    wm = math.sqrt(wx * wx + wy * wy + wz * wz)
    ang = wm * dt
    if ang == 0.0:
        return
    s = math.sin(0.5 * ang) / wm
    c = math.cos(0.5 * ang)
    rx, ry, rz = s * wx, s * wy, s * wz
    w, x, y, z = q[b, 0], q[b, 1], q[b, 2], q[b, 3]
    nw = c * w - rx * x - ry * y - rz * z
    nx = c * x + rx * w + ry * z - rz * y
    ny = c * y - rx * z + ry * w + rz * x
    nz = c * z + rx * y - ry * x + rz * w
    norm = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    q[b, 0], q[b, 1], q[b, 2], q[b, 3] = nw / norm, nx / norm, ny / norm, nz / norm


@njit(cache=True)  # a compiled call that LLVM inlines, as load_history below
def moved2(s_pos, ref, s):
    """Squared distance of sphere s from its position `ref[s]` at a list build."""
    d0 = s_pos[s, 0] - ref[s, 0]
    d1 = s_pos[s, 1] - ref[s, 1]
    d2 = s_pos[s, 2] - ref[s, 2]
    return d0 * d0 + d1 * d1 + d2 * d2


# moved_flags: set by the passes that place the spheres (1. and the fused 5.) when a sphere
# needs the pair list (PAIRS_MOVED) or its near-wall list (WALLS_MOVED) rebuilt.
PAIRS_MOVED, WALLS_MOVED = 0, 1
MOVED_FLAGS_LENGTH = 2


@njit(cache=True)
def lists_watch(t_next, moved_flags, w_speed, w_tau_build, w_motion, w_mparam):
    """Clear moved_flags before a pass that places the spheres for the step ending at t_next,
    and return the largest wall travel since the near-wall lists were built, at t_next."""
    moved_flags[PAIRS_MOVED] = 0
    moved_flags[WALLS_MOVED] = 0
    moved = 0.0
    for w in range(w_speed.shape[0]):
        moved = max(moved, w_speed[w] * abs(wall_travel(t_next, w, w_motion, w_mparam) - w_tau_build[w]))
    return moved


@njit(cache=True)
def flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw):
    """Flag a rebuild if sphere s, just placed, has moved past the pair list's limit or could
    have closed the skin to a wall left out of its near-wall list.

    The thread that places a sphere tests it, so that no thread reads the cache lines another
    has just written (a scan of every sphere after the pass did, at every step, and slowed
    the second thread: docs/engine.md, "Threads on the EPYC host"). A flag is written only
    when set, as b_status only when it changes. The decision is a scan's exactly: sqrt and +
    are monotonic, so some sphere's sqrt(d2w) + moved > skin if and only if the largest
    one's is."""
    if s_disp2[s] > pair_limit and moved_flags[PAIRS_MOVED] == 0:
        moved_flags[PAIRS_MOVED] = 1
    if nw > 0 and math.sqrt(s_disp2w[s]) + wall_moved > skin and moved_flags[WALLS_MOVED] == 0:
        moved_flags[WALLS_MOVED] = 1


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


# A compiled call, not inlined into the kernel's IR: an array handed to an IR-inlined function
# is reference-counted (an atomic operation) on every contact; LLVM still inlines these.
@njit(cache=True)
def load_history(hist, k, columns):
    """Row k of a history array as the contact law's tuple (contact.HISTORY_LENGTH)."""
    ht, hr, hn, roll_c, jkr = columns
    return (hist[k, ht], hist[k, ht + 1], hist[k, ht + 2],
            hist[k, hr] if roll_c else 0.0, hist[k, hr + 1] if roll_c else 0.0,
            hist[k, hr + 2] if roll_c else 0.0, hist[k, hn] if jkr else 0.0)


@njit(cache=True)
def store_history(hist, k, columns, h):
    """Write the contact law's new history tuple back into row k."""
    ht, hr, hn, roll_c, jkr = columns
    hist[k, ht], hist[k, ht + 1], hist[k, ht + 2] = h[0], h[1], h[2]
    if roll_c:
        hist[k, hr], hist[k, hr + 1], hist[k, hr + 2] = h[3], h[4], h[5]
    if jkr:
        hist[k, hn] = h[6]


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


@njit(cache=True)
def scatter_chunk(chunk, chunk_pair, part, n, pair_out, pair_hist, ht):
    """Copy the outputs of the first n contacts of the chunk's row `part` to their pairs' rows."""
    for c in range(n):
        k = chunk_pair[part, c]
        for f in range(PAIR_OUT_WIDTH):
            pair_out[k, f] = chunk[part, (O_OUT + f) * CHUNK + c]
        for a in range(3):
            pair_hist[k, ht + a] = chunk[part, (O_H + a) * CHUNK + c]


@njit(cache=True)
def shared_coefficients(chunk, n_parts, s_material, coef):
    """With every sphere of one material, fill the pair coefficients' fields of every part's
    chunk once and return True: the gather then skips them (five loads and stores per contact;
    with the finite check below summed as a tree, +1-5 % on the bed in three measured A/B runs,
    docs/engine.md). False otherwise."""
    ns = s_material.shape[0]
    if ns == 0:
        return False
    m = s_material[0]
    for s in range(ns):
        if s_material[s] != m:
            return False
    for part in range(n_parts):
        for c in range(CHUNK):
            chunk[part, G_E_STAR * CHUNK + c] = coef[m, m, C_E_STAR]
            chunk[part, G_G_STAR * CHUNK + c] = coef[m, m, C_G_STAR]
            chunk[part, G_BETA * CHUNK + c] = coef[m, m, C_BETA]
            chunk[part, G_MU_S * CHUNK + c] = coef[m, m, C_MU_S]
            chunk[part, G_MU_R * CHUNK + c] = coef[m, m, C_MU_R]
    return True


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


def _run_steps(n_steps, mode, t, dt, gravity, b_drag,
               b_pos, b_vel, b_quat, b_angmom, b_omega, b_mass, b_inv_mass, b_inv_inertia, b_i_scalar,
               b_inv_i_scalar, b_inv_i_sphere, b_sph_start, b_force, b_torque, b_status, b_bad_value,
               s_body, s_offset, s_radius, s_material, s_pos, s_vel, s_force, s_torque,
               s_pos_build, s_disp2, s_overlap, s_pos_wbuild, s_disp2w, moved_flags,
               row_start, pair_j, pair_reduced, pair_hist, inc_start, inc_pair, pair_out,
               w_type, w_geom0, w_motion, w_mparam, w_material, w_now, w_hist,
               w_speed, w_tau_build, sw_count, sw_wall,
               model, coef,
               lo, hi, ncell, cell_size, skin, reach, use_pairs, max_overlap, watch_body, watch,
               chunked, chunk, chunk_pair,
               n_parts, row_cut, row_busy):
    """Advance up to n_steps; mode PRIME only computes the forces at the current state.

    `model` and `coef` are the contact law's tables (model.assemble); `gravity` and `b_drag`
    (1/2 rho C_d A per body) the body forces. `b_inv_mass` and `b_inv_i_scalar` are 1 / m and
    1 / I_min, divided once at set-up (the same quotients, so the same bits, as dividing in
    every step; a division per body and two per contact each step otherwise), and
    `pair_reduced` the pairs' R* and m* (neighbors.reduced_pairs). `b_inv_i_sphere` is 1/I
    for a body that is one sphere at its centre (isotropic inertia: omega = L / I in any
    frame, and its orientation acts on nothing, so it is not integrated) and 0 for a clump. Returns (status, steps done, offending body,
    its value, time). Status REBUILD means a
    sphere has moved half the skin: the caller rebuilds the pair list and calls again with
    mode RESUME, which finishes the interrupted step without drifting twice.

    Each sphere tests only the walls near it: sw_wall[s * nw : s * nw + sw_count[s]], those
    within its radius plus the skin (and the cohesive reach) when the list was built (at s_pos_wbuild, wall travel
    w_tau_build). The kernel rebuilds these lists itself once a sphere's displacement plus
    the fastest wall's (w_speed: m/s bound) since then could exceed the skin: a wall left out
    cannot have reached the sphere. A wall out of the list would only have had its (zero)
    history cleared, so the lists change no result.

    With `chunked` (contact.chunk_law_applies) the pair forces go through the vectorised law,
    each part gathering CHUNK contacts at a time into its row of `chunk` (their pairs in
    `chunk_pair`); otherwise contact by contact. The same bits either way.

    With watch_body >= 0 the call follows that body (`watch`, WATCH_*) and returns WATCHED once
    its stop condition holds: a bench that needs the highest point of a flight (a clump turning,
    a granule under drag) or the moment a granule comes to rest gets it from one call, not one
    call per look.
    """
    nb = b_pos.shape[0]
    ns = s_pos.shape[0]
    nw = w_type.shape[0]
    prime = mode == PRIME
    jkr = model[M_NORMAL] == NORMAL_JKR  # contacts may outlive zero overlap
    # Where each sub-model's history lives in a history row (load_history).
    columns = (model[M_H_TANGENTIAL], model[M_H_ROLLING], model[M_H_NORMAL],
               model[M_ROLLING] == ROLLING_C, jkr)
    hn = model[M_H_NORMAL]
    # The model's codes as a tuple of scalars: passed by value to the contact law, so the
    # threads share no array (and no reference count) for them.
    law = (model[0], model[1], model[2], model[3], model[4], model[5], model[6], model[7], model[8])  # MODEL_LENGTH
    # The inverse inertias only the rolling law in use needs (four divisions per contact
    # otherwise; measured: about 1 % of the bed's step on one thread).
    roll_a = model[M_ROLLING] == ROLLING_A
    roll_c = model[M_ROLLING] == ROLLING_C
    clamp = model[M_CLAMP] != 0
    ht = model[M_H_TANGENTIAL]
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
    shared_cf = chunked and shared_coefficients(chunk, n_parts, s_material, coef)
    for it in range(n_iter):
        resuming = it == 0 and mode == RESUME
        # The next step's first half kick and drift join this step's second half kick (5.),
        # one pass over the bodies instead of two; not on a call's last step, so that a call
        # returns full-step velocities. The same operations in the same order: the same bits.
        # Not before a watch's look: it reads the step's end state, which fusing would advance.
        fuse = not prime and it + 1 < n_iter and not (watch_body >= 0 and (
            watch[WATCH_KIND] == WATCH_APEX or watch[WATCH_PHASE] + 1.0 >= watch[WATCH_PERIOD]))
        # 1. First half kick and drift of each body; place its spheres. Done already at the end
        # of the previous step (5.) within a call.
        placing = not (resuming or drifted)
        if placing:
            wall_moved = lists_watch(t + step_dt, moved_flags, w_speed, w_tau_build, w_motion, w_mparam)
        for b in prange(nb if placing else 0):
            inv_m = b_inv_mass[b]
            for a in range(3):
                b_vel[b, a] += half * b_force[b, a] * inv_m
                b_angmom[b, a] += half * b_torque[b, a]
                b_pos[b, a] += step_dt * b_vel[b, a]
            inv_i = b_inv_i_sphere[b]
            if inv_i > 0.0:
                # A lone sphere: no quaternion, no rotation of its inertia (a third of the
                # step's cost in a bed of spheres, measured).
                s = b_sph_start[b]
                for a in range(3):
                    b_omega[b, a] = inv_i * b_angmom[b, a]
                    s_pos[s, a] = b_pos[b, a]
                    s_vel[s, a] = b_vel[b, a]
                s_disp2[s] = moved2(s_pos, s_pos_build, s)
                s_disp2w[s] = moved2(s_pos, s_pos_wbuild, s)
                flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw)
                continue
            R = quat_to_matrix(b_quat, b)
            wx, wy, wz = world_omega(R, b_inv_inertia, b_angmom, b)
            rotate_quaternion(b_quat, b, wx, wy, wz, step_dt)
            R = quat_to_matrix(b_quat, b)
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
            # Contacts see the half-step velocities, as in LAMMPS. Predicting the full-step
            # velocity (v + dt/2 a) made the dashpots more accurate at 20 % of Rayleigh but
            # let granules in static packings spin up (an explicit damping instability).
            wx, wy, wz = world_omega(R, b_inv_inertia, b_angmom, b)
            b_omega[b, 0], b_omega[b, 1], b_omega[b, 2] = wx, wy, wz
            for s in range(b_sph_start[b], b_sph_start[b + 1]):
                ox = r00 * s_offset[s, 0] + r01 * s_offset[s, 1] + r02 * s_offset[s, 2]
                oy = r10 * s_offset[s, 0] + r11 * s_offset[s, 1] + r12 * s_offset[s, 2]
                oz = r20 * s_offset[s, 0] + r21 * s_offset[s, 1] + r22 * s_offset[s, 2]
                s_pos[s, 0] = b_pos[b, 0] + ox
                s_pos[s, 1] = b_pos[b, 1] + oy
                s_pos[s, 2] = b_pos[b, 2] + oz
                s_vel[s, 0] = b_vel[b, 0] + wy * oz - wz * oy
                s_vel[s, 1] = b_vel[b, 1] + wz * ox - wx * oz
                s_vel[s, 2] = b_vel[b, 2] + wx * oy - wy * ox
                s_disp2[s] = moved2(s_pos, s_pos_build, s)
                s_disp2w[s] = moved2(s_pos, s_pos_wbuild, s)
                flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw)
        if not resuming:
            t += step_dt
            update_wall_poses(t, w_type, w_geom0, w_motion, w_mparam, w_now)
            # 2a. The near-wall lists hold while no sphere and wall can have closed the skin.
            if nw > 0:
                # Some sphere flagged, or none needed (sqrt(0) + moved > skin).
                if moved_flags[WALLS_MOVED] or wall_moved > skin:
                    for s in prange(ns):
                        px, py, pz = s_pos[s, 0], s_pos[s, 1], s_pos[s, 2]
                        count = 0
                        for w in range(nw):
                            dist, nx, ny, nz = wall_distance(w, w_type, w_now, px, py, pz)
                            if dist < s_radius[s] + skin + reach:
                                sw_wall[s * nw + count] = w
                                count += 1
                        sw_count[s] = count
                        for a in range(3):
                            s_pos_wbuild[s, a] = s_pos[s, a]
                        s_disp2w[s] = 0.0
                    for w in range(nw):
                        w_tau_build[w] = wall_travel(t, w, w_motion, w_mparam)
            # 2b. The pair list holds while no sphere has moved half the skin since it was built.
            if use_pairs and (moved_flags[PAIRS_MOVED] or 0.0 > pair_limit):
                return REBUILD, done, -1, 0.0, t

        # 3. Sphere-sphere contacts, row by row (sphere i and its partners j > i); each thread takes
        # the rows between two cuts, which balance_rows moves so that the threads take equal time.
        # With the common law (contact.chunk_law_applies) the contacts are gathered CHUNK at a
        # time into the thread's row of `chunk` and computed there by a vectorised loop
        # (contact.common_law_chunk), then written out (scatter_chunk); other laws go contact by
        # contact. Both give the same bits.
        for part in prange(n_parts):
            c0 = cycles() if timed else 0
            n_chunk = 0
            for i in range(row_cut[part], row_cut[part + 1]):
                bi = s_body[i]
                ri = s_radius[i]
                for k in range(row_start[i], row_start[i + 1]):
                    j = pair_j[k]
                    bj = s_body[j]
                    rj = s_radius[j]
                    dx = s_pos[i, 0] - s_pos[j, 0]
                    dy = s_pos[i, 1] - s_pos[j, 1]
                    dz = s_pos[i, 2] - s_pos[j, 2]
                    rsum = ri + rj
                    d2 = dx * dx + dy * dy + dz * dz
                    ma = s_material[i]
                    mb = s_material[j]
                    if d2 >= rsum * rsum and not (jkr and jkr_holds(pair_hist[k, hn], law, pair_coefficients(coef, ma, mb),
                                                                    pair_reduced[k, 0], rsum - math.sqrt(d2))):
                        if pair_out[k, 9] != NO_CONTACT:
                            for c in range(pair_hist.shape[1]):
                                pair_hist[k, c] = 0.0
                            for c in range(PAIR_OUT_WIDTH - 1):
                                pair_out[k, c] = 0.0
                            pair_out[k, 9] = NO_CONTACT
                        continue
                    inv_i_sum = b_inv_i_scalar[bi] + b_inv_i_scalar[bj] if roll_a else 0.0
                    if chunked:
                        # The contact's inputs into the chunk (contact.G_*), written out: as a call
                        # LLVM does not inline, passing the arrays field by field cost more than the
                        # vectorised law saves (measured).
                        c = n_chunk
                        chunk_pair[part, c] = k
                        chunk[part, G_DX * CHUNK + c] = dx
                        chunk[part, G_DY * CHUNK + c] = dy
                        chunk[part, G_DZ * CHUNK + c] = dz
                        chunk[part, G_D2 * CHUNK + c] = d2
                        chunk[part, G_RI * CHUNK + c] = ri
                        chunk[part, G_RJ * CHUNK + c] = rj
                        for a in range(3):
                            chunk[part, (G_VIX + a) * CHUNK + c] = s_vel[i, a]
                            chunk[part, (G_VJX + a) * CHUNK + c] = s_vel[j, a]
                            chunk[part, (G_WIX + a) * CHUNK + c] = b_omega[bi, a]
                            chunk[part, (G_WJX + a) * CHUNK + c] = b_omega[bj, a]
                            chunk[part, (G_HX + a) * CHUNK + c] = pair_hist[k, ht + a]
                        chunk[part, G_R_EFF * CHUNK + c] = pair_reduced[k, 0]
                        chunk[part, G_M_EFF * CHUNK + c] = pair_reduced[k, 1]
                        chunk[part, G_INV_I_SUM * CHUNK + c] = inv_i_sum
                        if not shared_cf:  # filled once for all (shared_coefficients)
                            chunk[part, G_E_STAR * CHUNK + c] = coef[ma, mb, C_E_STAR]
                            chunk[part, G_G_STAR * CHUNK + c] = coef[ma, mb, C_G_STAR]
                            chunk[part, G_BETA * CHUNK + c] = coef[ma, mb, C_BETA]
                            chunk[part, G_MU_S * CHUNK + c] = coef[ma, mb, C_MU_S]
                            chunk[part, G_MU_R * CHUNK + c] = coef[ma, mb, C_MU_R]
                        n_chunk += 1
                        if n_chunk == CHUNK:
                            common_law_chunk(chunk, part, n_chunk, step_dt, roll_a, clamp)
                            scatter_chunk(chunk, chunk_pair, part, n_chunk, pair_out, pair_hist, ht)
                            n_chunk = 0
                        continue
                    wix, wiy, wiz = b_omega[bi, 0], b_omega[bi, 1], b_omega[bi, 2]
                    wjx, wjy, wjz = b_omega[bj, 0], b_omega[bj, 1], b_omega[bj, 2]
                    nx, ny, nz, delta, arm_i, arm_j, vx, vy, vz = pair_kinematics(
                        dx, dy, dz, d2, ri, rj, s_vel[i, 0], s_vel[i, 1], s_vel[i, 2], s_vel[j, 0], s_vel[j, 1], s_vel[j, 2],
                        wix, wiy, wiz, wjx, wjy, wjz)
                    mi = b_mass[bi]
                    mj = b_mass[bj]
                    ii = b_i_scalar[bi]
                    ij = b_i_scalar[bj]
                    inv_ir = 1.0 / (ii + mi * arm_i * arm_i) + 1.0 / (ij + mj * arm_j * arm_j) if roll_c else 0.0
                    fx, fy, fz, tx, ty, tz, mx, my, mz, h0, h1, h2, h3, h4, h5, h6 = contact_force(
                        load_history(pair_hist, k, columns), law, pair_coefficients(coef, ma, mb), nx, ny, nz, delta, vx, vy, vz,
                        wix - wjx, wiy - wjy, wiz - wjz,
                        pair_reduced[k, 0], pair_reduced[k, 1], arm_i, inv_i_sum, inv_ir, step_dt)
                    store_history(pair_hist, k, columns, (h0, h1, h2, h3, h4, h5, h6))
                    pair_out[k, 0], pair_out[k, 1], pair_out[k, 2] = fx, fy, fz
                    (pair_out[k, 3], pair_out[k, 4], pair_out[k, 5],
                     pair_out[k, 6], pair_out[k, 7], pair_out[k, 8]) = pair_torques(nx, ny, nz, tx, ty, tz, mx, my, mz,
                                                                                    arm_i, arm_j)
                    pair_out[k, 9] = delta / min(ri, rj)
            if n_chunk > 0:
                common_law_chunk(chunk, part, n_chunk, step_dt, roll_a, clamp)
                scatter_chunk(chunk, chunk_pair, part, n_chunk, pair_out, pair_hist, ht)
            if timed:
                row_busy[part, 0] += cycles() - c0

        # 4. Per sphere: its pair forces in pair order (neighbors.incidence), then its wall contacts.
        for s in prange(ns):
            fx = 0.0
            fy = 0.0
            fz = 0.0
            tx = 0.0
            ty = 0.0
            tz = 0.0
            ov = 0.0
            for q in range(inc_start[s], inc_start[s + 1]):  # pairs (i, s), i < s
                k = inc_pair[q]
                fx -= pair_out[k, 0]
                fy -= pair_out[k, 1]
                fz -= pair_out[k, 2]
                tx += pair_out[k, 6]
                ty += pair_out[k, 7]
                tz += pair_out[k, 8]
                ov = max(ov, pair_out[k, 9])
            for k in range(row_start[s], row_start[s + 1]):  # pairs (s, j), s < j
                fx += pair_out[k, 0]
                fy += pair_out[k, 1]
                fz += pair_out[k, 2]
                tx += pair_out[k, 3]
                ty += pair_out[k, 4]
                tz += pair_out[k, 5]
                ov = max(ov, pair_out[k, 9])
            b = s_body[s]
            r = s_radius[s]
            px, py, pz = s_pos[s, 0], s_pos[s, 1], s_pos[s, 2]
            for q in range(sw_count[s]):
                w = sw_wall[s * nw + q]
                h = s * nw + w
                # walls.wall_distance, written out: as a call (LLVM keeps it one here) it cost the
                # slip bench 15 %; inlined into the IR it reference-counts the wall arrays.
                cpx, cpy, cpz, nx, ny, nz = wall_closest_point(w, w_type, w_now, px, py, pz)
                if w_type[w] == PLANE:
                    dist = (px - cpx) * nx + (py - cpy) * ny + (pz - cpz) * nz
                else:
                    ex, ey, ez = px - cpx, py - cpy, pz - cpz
                    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
                    if dist > 0.0:
                        nx, ny, nz = ex / dist, ey / dist, ez / dist
                delta = r - dist
                ma = s_material[s]
                mb = w_material[w]
                if delta <= 0.0 and not (jkr and jkr_holds(w_hist[h, hn], law, pair_coefficients(coef, ma, mb), r, delta)):
                    for c in range(w_hist.shape[1]):
                        w_hist[h, c] = 0.0
                    continue
                arm = r - delta
                vwx, vwy, vwz, wwx, wwy, wwz = wall_point_velocity(
                    t, w, w_motion, w_mparam, px - arm * nx, py - arm * ny, pz - arm * nz)
                wix, wiy, wiz = b_omega[b, 0], b_omega[b, 1], b_omega[b, 2]
                vx = s_vel[s, 0] - arm * (wiy * nz - wiz * ny) - vwx
                vy = s_vel[s, 1] - arm * (wiz * nx - wix * nz) - vwy
                vz = s_vel[s, 2] - arm * (wix * ny - wiy * nx) - vwz
                m = b_mass[b]
                ii = b_i_scalar[b]
                inv_i_sum = b_inv_i_scalar[b] if roll_a else 0.0
                inv_ir = 1.0 / (ii + m * arm * arm) if roll_c else 0.0
                cfx, cfy, cfz, ctx, cty, ctz, mx, my, mz, h0, h1, h2, h3, h4, h5, h6 = contact_force(
                    load_history(w_hist, h, columns), law, pair_coefficients(coef, ma, mb), nx, ny, nz, delta, vx, vy, vz,
                    wix - wwx, wiy - wwy, wiz - wwz,
                    r, m, arm, inv_i_sum, inv_ir, step_dt)
                store_history(w_hist, h, columns, (h0, h1, h2, h3, h4, h5, h6))
                fx += cfx
                fy += cfy
                fz += cfz
                tx += -arm * (ny * ctz - nz * cty) + mx
                ty += -arm * (nz * ctx - nx * ctz) + my
                tz += -arm * (nx * cty - ny * ctx) + mz
                ov = max(ov, delta / r)
            s_force[s, 0], s_force[s, 1], s_force[s, 2] = fx, fy, fz
            s_torque[s, 0], s_torque[s, 1], s_torque[s, 2] = tx, ty, tz
            s_overlap[s] = ov

        # 5. Per body: total force and torque, second half kick, sanity checks; within a call,
        # the next step's first half kick and drift (1.).
        if fuse:
            wall_moved = lists_watch(t + step_dt, moved_flags, w_speed, w_tau_build, w_motion, w_mparam)
        for b in prange(nb):
            m = b_mass[b]
            fx = m * gravity[0]
            fy = m * gravity[1]
            fz = m * gravity[2]
            if b_drag[b] > 0.0:
                # Quadratic air drag on the (half-step) velocity, like the contact dashpots.
                vx, vy, vz = b_vel[b, 0], b_vel[b, 1], b_vel[b, 2]
                drag = b_drag[b] * math.sqrt(vx * vx + vy * vy + vz * vz)
                fx -= drag * vx
                fy -= drag * vy
                fz -= drag * vz
            tx = 0.0
            ty = 0.0
            tz = 0.0
            status = OK
            bad = 0.0
            for s in range(b_sph_start[b], b_sph_start[b + 1]):
                ox = s_pos[s, 0] - b_pos[b, 0]
                oy = s_pos[s, 1] - b_pos[b, 1]
                oz = s_pos[s, 2] - b_pos[b, 2]
                fx += s_force[s, 0]
                fy += s_force[s, 1]
                fz += s_force[s, 2]
                tx += oy * s_force[s, 2] - oz * s_force[s, 1] + s_torque[s, 0]
                ty += oz * s_force[s, 0] - ox * s_force[s, 2] + s_torque[s, 1]
                tz += ox * s_force[s, 1] - oy * s_force[s, 0] + s_torque[s, 2]
                if s_overlap[s] > max_overlap and status == OK:
                    status = OVERLAP
                    bad = s_overlap[s]
                for a in range(3):
                    if (s_pos[s, a] < lo[a] or s_pos[s, a] > hi[a]) and status == OK:
                        status = LEFT_DOMAIN
                        bad = s_pos[s, a]
            b_force[b, 0], b_force[b, 1], b_force[b, 2] = fx, fy, fz
            b_torque[b, 0], b_torque[b, 1], b_torque[b, 2] = tx, ty, tz
            inv_m = b_inv_mass[b]
            for a in range(3):
                b_vel[b, a] += half * b_force[b, a] * inv_m
                b_angmom[b, a] += half * b_torque[b, a]
            inv_i = b_inv_i_sphere[b]
            if inv_i > 0.0:
                wx, wy, wz = inv_i * b_angmom[b, 0], inv_i * b_angmom[b, 1], inv_i * b_angmom[b, 2]
            else:
                wx, wy, wz = world_omega(quat_to_matrix(b_quat, b), b_inv_inertia, b_angmom, b)
            b_omega[b, 0], b_omega[b, 1], b_omega[b, 2] = wx, wy, wz
            # Summed as a tree, not a chain (non-finite if any term is, or the sum overflows): the
            # fourteen additions in a row were a latency chain the next body waited for
            # (shared_coefficients gives the measured gain of the two).
            total = (((fx + fy) + (fz + tx)) + ((ty + tz) + (wx + wy))) + (((wz + b_pos[b, 0]) + (b_pos[b, 1] + b_pos[b, 2]))
                     + ((b_vel[b, 0] + b_vel[b, 1]) + b_vel[b, 2]))
            if not math.isfinite(total):
                status = NON_FINITE
                bad = total
            if b_status[b] != status:  # written only when it changes (flag_moved says why)
                b_status[b] = status
            if status != OK:  # read only for a body that failed (first_failed)
                b_bad_value[b] = bad
            if fuse:
                # The next step's 1., the same operations written out again. Not a shared
                # function: one inlined into the serial kernel's IR reference-counts its 21 arrays
                # at every call, atomically (the roll bench took twice as long), as a call LLVM
                # keeps it one (the bed 20 % slower), and a single loop serving as both 1. and 5.
                # compiled 15 % slower (all measured). tests/test_engine.py holds the copies equal:
                # N steps in one call give the same bits as N calls of one step.
                inv_m = b_inv_mass[b]
                for a in range(3):
                    b_vel[b, a] += half * b_force[b, a] * inv_m
                    b_angmom[b, a] += half * b_torque[b, a]
                    b_pos[b, a] += step_dt * b_vel[b, a]
                inv_i = b_inv_i_sphere[b]
                if inv_i > 0.0:
                    # A lone sphere: no quaternion, no rotation of its inertia (a third of the
                    # step's cost in a bed of spheres, measured).
                    s = b_sph_start[b]
                    for a in range(3):
                        b_omega[b, a] = inv_i * b_angmom[b, a]
                        s_pos[s, a] = b_pos[b, a]
                        s_vel[s, a] = b_vel[b, a]
                    s_disp2[s] = moved2(s_pos, s_pos_build, s)
                    s_disp2w[s] = moved2(s_pos, s_pos_wbuild, s)
                    flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw)
                else:
                    R = quat_to_matrix(b_quat, b)
                    wx, wy, wz = world_omega(R, b_inv_inertia, b_angmom, b)
                    rotate_quaternion(b_quat, b, wx, wy, wz, step_dt)
                    R = quat_to_matrix(b_quat, b)
                    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
                    # Contacts see the half-step velocities, as in LAMMPS. Predicting the full-step
                    # velocity (v + dt/2 a) made the dashpots more accurate at 20 % of Rayleigh but
                    # let granules in static packings spin up (an explicit damping instability).
                    wx, wy, wz = world_omega(R, b_inv_inertia, b_angmom, b)
                    b_omega[b, 0], b_omega[b, 1], b_omega[b, 2] = wx, wy, wz
                    for s in range(b_sph_start[b], b_sph_start[b + 1]):
                        ox = r00 * s_offset[s, 0] + r01 * s_offset[s, 1] + r02 * s_offset[s, 2]
                        oy = r10 * s_offset[s, 0] + r11 * s_offset[s, 1] + r12 * s_offset[s, 2]
                        oz = r20 * s_offset[s, 0] + r21 * s_offset[s, 1] + r22 * s_offset[s, 2]
                        s_pos[s, 0] = b_pos[b, 0] + ox
                        s_pos[s, 1] = b_pos[b, 1] + oy
                        s_pos[s, 2] = b_pos[b, 2] + oz
                        s_vel[s, 0] = b_vel[b, 0] + wy * oz - wz * oy
                        s_vel[s, 1] = b_vel[b, 1] + wz * ox - wx * oz
                        s_vel[s, 2] = b_vel[b, 2] + wx * oy - wy * ox
                        s_disp2[s] = moved2(s_pos, s_pos_build, s)
                        s_disp2w[s] = moved2(s_pos, s_pos_wbuild, s)
                        flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw)

        b = first_failed(b_status)
        if b >= 0:
            return b_status[b], done, b, b_bad_value[b], t
        if not prime:
            done += 1
            if timed:
                row_busy[0, 1] += 1
                if row_busy[0, 1] >= BALANCE_STEPS:
                    balance_rows(row_cut, row_busy, n_parts, ns)
        drifted = fuse
        if watch_body >= 0 and not prime:
            look = True
            if watch[WATCH_KIND] == WATCH_REST:
                watch[WATCH_PHASE] += 1.0
                look = watch[WATCH_PHASE] >= watch[WATCH_PERIOD]
                if look:
                    watch[WATCH_PHASE] = 0.0
            if look and watched(watch_body, watch, t, b_pos, b_vel, b_omega, b_sph_start, s_pos, s_radius):
                return WATCHED, done, watch_body, 0.0, t
    return OK, done, -1, 0.0, t


def _compiled(name: str, parallel: bool):
    # A distinct function object (and qualified name) per variant, so numba's on-disk cache
    # keeps the serial and the parallel machine code apart.
    fn = types.FunctionType(_run_steps.__code__, _run_steps.__globals__, name,
                            _run_steps.__defaults__, _run_steps.__closure__)
    fn.__qualname__ = name
    fn.__doc__ = _run_steps.__doc__
    return njit(cache=True, parallel=parallel, error_model="numpy")(fn)


run_steps_parallel = _compiled("run_steps_parallel", True)
run_steps_serial = _compiled("run_steps_serial", False)
