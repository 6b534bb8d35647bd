"""The passes of one time step, each a loop over one kind of thing (kernels.py calls them in
order): the bodies' first half kick and drift with their spheres placed; the walls' poses and
the near-wall lists; the pair forces, row by row; the sum per sphere with its wall contacts;
the bodies' total force, checks and second half kick.

Every loop writes only its own index, so a result does not depend on the number of threads
or on where rows are cut. The functions here are plain Python: kernels.py compiles each one
twice, parallel (its `prange` loops run on the threads) and serial (a lone granule, where
starting threads would cost more than the work). Helpers they call are compiled calls that
LLVM inlines: a helper inlined into numba's IR instead reference-counts (atomically) every
array handed to it, at every call.
"""
from __future__ import annotations

import math

from numba import njit, prange

from .contact import (CHUNK, G_BETA, G_D2, G_DX, G_DY, G_DZ, G_E_STAR, G_G_STAR, G_HX, G_INV_I_SUM, G_M_EFF, G_MU_R,
                      G_MU_S, G_R_EFF, G_RI, G_RJ, G_VIX, G_VJX, G_WIX, G_WJX, O_H, O_OUT, common_law_chunk, contact_force,
                      jkr_holds, pair_coefficients, pair_kinematics, pair_torques)
from .cycles import cycles
from .model import (C_BETA, C_E_STAR, C_G_STAR, C_MU_R, C_MU_S, C_OVERLAP_SHARE, M_CLAMP, M_H_NORMAL, M_H_ROLLING,
                    M_H_TANGENTIAL, M_NORMAL, M_ROLLING, MODEL_LENGTH, NORMAL_JKR, ROLLING_A, ROLLING_C)
from .rotation import quat_to_matrix, rotate_quaternion, world_omega
from .state import LEFT_DOMAIN, NO_CONTACT, NON_FINITE, OK, OVERLAP, PAIR_OUT_WIDTH, PAIRS_MOVED, WALLS_MOVED
from .walls import PLANE, update_wall_poses, wall_closest_point, wall_distance, wall_point_velocity, wall_travel

assert MODEL_LENGTH == 9, "law_codes unpacks exactly MODEL_LENGTH model entries"


# -- helpers ------------------------------------------------------------------------------
@njit(cache=True)
def law_codes(model):
    """The model table as a tuple of scalars: passed by value to the contact law, so the
    threads share no array (and no reference count) for it."""
    return (model[0], model[1], model[2], model[3], model[4], model[5], model[6], model[7], model[8])


@njit(cache=True)
def history_columns(model):
    """Where each sub-model's history lives in a history row (load_history)."""
    return (model[M_H_TANGENTIAL], model[M_H_ROLLING], model[M_H_NORMAL], model[M_ROLLING] == ROLLING_C,
            model[M_NORMAL] == NORMAL_JKR)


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
def moved2(s_pos, ref, s):
    """Squared distance of sphere s from its position `ref[s]` at a list build."""
    d0 = s_pos[s, 0] - ref[s, 0]
    d1 = s_pos[s, 1] - ref[s, 1]
    d2 = s_pos[s, 2] - ref[s, 2]
    return d0 * d0 + d1 * d1 + d2 * d2


@njit(cache=True)
def flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw):
    """Flag a rebuild if sphere s, just placed, has moved past the pair list's limit or could
    have closed the skin to a wall left out of its near-wall list.

    The thread that places a sphere tests it, so that no thread reads the cache lines another
    has just written (a scan of every sphere after the pass did, at every step, and slowed
    the second thread: docs/engine.md, "Threads on the EPYC host"). A flag is written only
    when set, as a body's status only when it changes. The decision is a scan's exactly: sqrt
    and + are monotonic, so some sphere's sqrt(d2w) + moved > skin if and only if the largest
    one's is."""
    if s_disp2[s] > pair_limit and moved_flags[PAIRS_MOVED] == 0:
        moved_flags[PAIRS_MOVED] = 1
    if nw > 0 and math.sqrt(s_disp2w[s]) + wall_moved > skin and moved_flags[WALLS_MOVED] == 0:
        moved_flags[WALLS_MOVED] = 1


@njit(cache=True)
def put_coefficients(chunk, part, c, coef, ma, mb):
    """The pair coefficients the vectorised law reads, of materials (ma, mb), into contact c
    of the chunk's row `part`."""
    chunk[part, G_E_STAR * CHUNK + c] = coef[ma, mb, C_E_STAR]
    chunk[part, G_G_STAR * CHUNK + c] = coef[ma, mb, C_G_STAR]
    chunk[part, G_BETA * CHUNK + c] = coef[ma, mb, C_BETA]
    chunk[part, G_MU_S * CHUNK + c] = coef[ma, mb, C_MU_S]
    chunk[part, G_MU_R * CHUNK + c] = coef[ma, mb, C_MU_R]


@njit(cache=True)
def shared_coefficients(chunk, n_parts, s_material, coef):
    """With every sphere of one material, fill the pair coefficients' fields of every part's
    chunk once and return True: the gather then skips them (five loads and stores per contact;
    with the finite check of body_kick summed as a tree, +1-5 % on the bed in three measured
    A/B runs, docs/engine.md). False otherwise."""
    ns = s_material.shape[0]
    if ns == 0:
        return False
    m = s_material[0]
    for s in range(ns):
        if s_material[s] != m:
            return False
    for part in range(n_parts):
        for c in range(CHUNK):
            put_coefficients(chunk, part, c, coef, m, m)
    return True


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
def clear_pair(pair_hist, pair_out, k):
    """A pair whose contact has ended: zero history and output row, marked NO_CONTACT."""
    for c in range(pair_hist.shape[1]):
        pair_hist[k, c] = 0.0
    for c in range(PAIR_OUT_WIDTH - 1):
        pair_out[k, c] = 0.0
    pair_out[k, 9] = NO_CONTACT


@njit(cache=True)
def lists_watch(t_next, moved_flags, w_speed, w_tau_build, w_motion, w_mparam):
    """Clear moved_flags before the pass that places the spheres for the step ending at
    t_next, and return the largest wall travel since the near-wall lists were built, at t_next."""
    moved_flags[PAIRS_MOVED] = 0
    moved_flags[WALLS_MOVED] = 0
    moved = 0.0
    for w in range(w_speed.shape[0]):
        moved = max(moved, w_speed[w] * abs(wall_travel(t_next, w, w_motion, w_mparam) - w_tau_build[w]))
    return moved


# -- the passes (compiled by kernels.py, parallel and serial) -------------------------------
def walls_and_lists(t, spheres, walls, moved_flags, wall_moved, skin, reach):
    """2. The walls' poses at t; each sphere's near-wall list rebuilt when some sphere and wall
    can have closed the skin since the last build (a wall left out of a list cannot have
    reached its sphere: the lists change no result)."""
    w_type, w_geom0, w_motion, w_mparam, w_now = walls.type, walls.geom0, walls.motion, walls.mparam, walls.now
    near, near_count, w_tau_build = walls.near, walls.near_count, walls.tau_build
    s_pos, s_radius, s_pos_wbuild, s_disp2w = spheres.pos, spheres.radius, spheres.pos_wbuild, spheres.disp2w
    update_wall_poses(t, w_type, w_geom0, w_motion, w_mparam, w_now)
    nw = w_type.shape[0]
    # Some sphere flagged, or none needed (sqrt(0) + moved > skin).
    if nw == 0 or not (moved_flags[WALLS_MOVED] or wall_moved > skin):
        return
    for s in prange(s_pos.shape[0]):
        px, py, pz = s_pos[s, 0], s_pos[s, 1], s_pos[s, 2]
        count = 0
        for w in range(nw):
            dist, nx, ny, nz = wall_distance(w, w_type, w_now, px, py, pz)
            if dist < s_radius[s] + skin + reach:
                near[s * nw + count] = w
                count += 1
        near_count[s] = count
        for a in range(3):
            s_pos_wbuild[s, a] = s_pos[s, a]
        s_disp2w[s] = 0.0
    for w in range(nw):
        w_tau_build[w] = wall_travel(t, w, w_motion, w_mparam)


def pair_forces(bodies, spheres, pairs, law, work, step_dt, chunked, shared_cf, n_parts, timed):
    """3. Sphere-sphere contacts, row by row (sphere i and its partners j > i); part p takes
    rows row_cut[p]..row_cut[p + 1], cuts that kernels.balance_rows moves so that the threads
    take equal time. With `chunked` (ContactLaw.vectorised) the contacts are gathered CHUNK
    at a time into the part's row of `chunk` and computed there by the vectorised law
    (contact.common_law_chunk), then written out (scatter_chunk); other laws go contact by
    contact (contact_force). Both give the same bits."""
    s_body, s_radius, s_material, s_pos, s_vel = spheres.body, spheres.radius, spheres.material, spheres.pos, spheres.vel
    b_omega, b_mass, b_i_scalar, b_inv_i_scalar = bodies.omega, bodies.mass, bodies.i_scalar, bodies.inv_i_scalar
    row_start, pair_j, pair_reduced, pair_hist, pair_out = pairs.row_start, pairs.j, pairs.reduced, pairs.hist, pairs.out
    chunk, chunk_pair, row_cut, row_busy = work.chunk, work.chunk_pair, work.row_cut, work.row_busy
    model, coef = law.model, law.coef
    codes = law_codes(model)
    columns = history_columns(model)
    jkr = model[M_NORMAL] == NORMAL_JKR  # contacts may outlive zero overlap
    hn, ht = model[M_H_NORMAL], model[M_H_TANGENTIAL]
    # The inverse inertias only the rolling law in use needs (four divisions per contact
    # otherwise; measured: about 1 % of the bed's step on one thread).
    roll_a = model[M_ROLLING] == ROLLING_A
    roll_c = model[M_ROLLING] == ROLLING_C
    clamp = model[M_CLAMP] != 0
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
                if d2 >= rsum * rsum and not (jkr and jkr_holds(pair_hist[k, hn], codes, pair_coefficients(coef, ma, mb),
                                                                pair_reduced[k, 0], rsum - math.sqrt(d2))):
                    if pair_out[k, 9] != NO_CONTACT:  # the call only when a contact ends
                        clear_pair(pair_hist, pair_out, k)
                    continue
                inv_i_sum = b_inv_i_scalar[bi] + b_inv_i_scalar[bj] if roll_a else 0.0
                if not chunked:  # contact by contact, written out: as a call, the pile 1.5x slower
                    wix, wiy, wiz = b_omega[bi, 0], b_omega[bi, 1], b_omega[bi, 2]
                    wjx, wjy, wjz = b_omega[bj, 0], b_omega[bj, 1], b_omega[bj, 2]
                    nx, ny, nz, delta, arm_i, arm_j, vx, vy, vz = pair_kinematics(
                        dx, dy, dz, d2, ri, rj, s_vel[i, 0], s_vel[i, 1], s_vel[i, 2], s_vel[j, 0], s_vel[j, 1],
                        s_vel[j, 2], wix, wiy, wiz, wjx, wjy, wjz)
                    inv_ir = (1.0 / (b_i_scalar[bi] + b_mass[bi] * arm_i * arm_i)
                              + 1.0 / (b_i_scalar[bj] + b_mass[bj] * arm_j * arm_j)) if roll_c else 0.0
                    fx, fy, fz, tx, ty, tz, mx, my, mz, h0, h1, h2, h3, h4, h5, h6 = contact_force(
                        load_history(pair_hist, k, columns), codes, pair_coefficients(coef, ma, mb), nx, ny, nz, delta,
                        vx, vy, vz, wix - wjx, wiy - wjy, wiz - wjz, pair_reduced[k, 0], pair_reduced[k, 1], arm_i,
                        inv_i_sum, inv_ir, step_dt)
                    store_history(pair_hist, k, columns, (h0, h1, h2, h3, h4, h5, h6))
                    pair_out[k, 0], pair_out[k, 1], pair_out[k, 2] = fx, fy, fz
                    (pair_out[k, 3], pair_out[k, 4], pair_out[k, 5], pair_out[k, 6], pair_out[k, 7],
                     pair_out[k, 8]) = pair_torques(nx, ny, nz, tx, ty, tz, mx, my, mz, arm_i, arm_j)
                    pair_out[k, 9] = delta / min(ri, rj)
                    continue
                # The contact's inputs into the chunk (contact.G_*), written out: as a call LLVM
                # does not inline, passing the arrays field by field cost more than the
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
                if not shared_cf:  # filled once for all (shared_coefficients); written out, as above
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
        if n_chunk > 0:
            common_law_chunk(chunk, part, n_chunk, step_dt, roll_a, clamp)
            scatter_chunk(chunk, chunk_pair, part, n_chunk, pair_out, pair_hist, ht)
        if timed:
            row_busy[part, 0] += cycles() - c0


def sphere_sums(t, bodies, spheres, pairs, walls, law, step_dt):
    """4. Per sphere: its pair forces in pair order (sum_pairs), then its wall contacts (its
    near-wall list), into its force, torque and largest overlap."""
    s_body, s_radius, s_material, s_pos, s_vel = spheres.body, spheres.radius, spheres.material, spheres.pos, spheres.vel
    s_force, s_torque, s_overlap = spheres.force, spheres.torque, spheres.overlap
    b_omega, b_mass, b_i_scalar, b_inv_i_scalar = bodies.omega, bodies.mass, bodies.i_scalar, bodies.inv_i_scalar
    w_type, w_motion, w_mparam, w_material, w_now = walls.type, walls.motion, walls.mparam, walls.material, walls.now
    w_hist, near, near_count = walls.hist, walls.near, walls.near_count
    inc_start, inc_pair, row_start, pair_out = pairs.inc_start, pairs.inc_pair, pairs.row_start, pairs.out
    model, coef = law.model, law.coef
    codes = law_codes(model)
    columns = history_columns(model)
    jkr = model[M_NORMAL] == NORMAL_JKR
    hn = model[M_H_NORMAL]
    roll_a = model[M_ROLLING] == ROLLING_A
    roll_c = model[M_ROLLING] == ROLLING_C
    nw = w_type.shape[0]
    for s in prange(s_pos.shape[0]):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        ov = 0.0
        for q in range(inc_start[s], inc_start[s + 1]):
            k = inc_pair[q]
            fx -= pair_out[k, 0]
            fy -= pair_out[k, 1]
            fz -= pair_out[k, 2]
            tx += pair_out[k, 6]
            ty += pair_out[k, 7]
            tz += pair_out[k, 8]
            ov = max(ov, pair_out[k, 9])
        for k in range(row_start[s], row_start[s + 1]):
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
        for q in range(near_count[s]):
            w = near[s * nw + q]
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
            if delta <= 0.0 and not (jkr and jkr_holds(w_hist[h, hn], codes, pair_coefficients(coef, ma, mb), r, delta)):
                for c in range(w_hist.shape[1]):
                    w_hist[h, c] = 0.0
                continue
            # The contact point lies where the granule's surface gives way: it takes its
            # compliance's share of the overlap (all of it on steel, almost none on silicone).
            arm = r - coef[ma, mb, C_OVERLAP_SHARE] * delta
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
                load_history(w_hist, h, columns), codes, pair_coefficients(coef, ma, mb), nx, ny, nz, delta, vx, vy, vz,
                wix - wwx, wiy - wwy, wiz - wwz, r, m, arm, inv_i_sum, inv_ir, step_dt)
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




def advance_bodies(bodies, spheres, moved_flags, gravity, lo, hi, max_overlap, half, step_dt, kick, drift,
                   pair_limit, wall_moved, skin, nw):
    """Per body: with `kick` (5.), gravity, drag and its spheres' forces summed, the checks
    (overlap, domain, finite) and the second half kick; with `drift` (1.), the first half kick
    and drift, its spheres placed and tested for a list rebuild (flag_moved). Within a call
    the two join (kernels._run_steps): the bodies are read once per step."""
    b_pos, b_vel, b_angmom, b_omega, b_quat = bodies.pos, bodies.vel, bodies.angmom, bodies.omega, bodies.quat
    b_force, b_torque, b_mass, b_inv_mass = bodies.force, bodies.torque, bodies.mass, bodies.inv_mass
    b_inv_inertia, b_inv_i_sphere, b_sph_start, b_drag = bodies.inv_inertia, bodies.inv_i_sphere, bodies.sph_start, bodies.drag
    b_status, b_bad_value = bodies.status, bodies.bad_value
    s_offset, s_pos, s_vel, s_force, s_torque = spheres.offset, spheres.pos, spheres.vel, spheres.force, spheres.torque
    s_overlap, s_disp2, s_disp2w, s_pos_build, s_pos_wbuild = (spheres.overlap, spheres.disp2, spheres.disp2w,
                                                               spheres.pos_build, spheres.pos_wbuild)
    for b in prange(b_pos.shape[0]):
        if kick:
            m = b_mass[b]
            fx, fy, fz = m * gravity[0], m * gravity[1], m * gravity[2]
            if b_drag[b] > 0.0:  # quadratic air drag on the half-step velocity, as the dashpots
                vx, vy, vz = b_vel[b, 0], b_vel[b, 1], b_vel[b, 2]
                drag = b_drag[b] * math.sqrt(vx * vx + vy * vy + vz * vz)
                fx -= drag * vx
                fy -= drag * vy
                fz -= drag * vz
            tx, ty, tz = 0.0, 0.0, 0.0
            status, bad = OK, 0.0
            for s in range(b_sph_start[b], b_sph_start[b + 1]):
                ox, oy, oz = s_pos[s, 0] - b_pos[b, 0], s_pos[s, 1] - b_pos[b, 1], s_pos[s, 2] - b_pos[b, 2]
                fx += s_force[s, 0]
                fy += s_force[s, 1]
                fz += s_force[s, 2]
                tx += oy * s_force[s, 2] - oz * s_force[s, 1] + s_torque[s, 0]
                ty += oz * s_force[s, 0] - ox * s_force[s, 2] + s_torque[s, 1]
                tz += ox * s_force[s, 1] - oy * s_force[s, 0] + s_torque[s, 2]
                if s_overlap[s] > max_overlap and status == OK:
                    status, bad = OVERLAP, s_overlap[s]
                for a in range(3):
                    if (s_pos[s, a] < lo[a] or s_pos[s, a] > hi[a]) and status == OK:
                        status, bad = LEFT_DOMAIN, s_pos[s, a]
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
            # Summed as a tree, not a chain (non-finite if any term is, or the sum overflows):
            # the fourteen additions in a row were a latency chain the next body waited for
            # (shared_coefficients gives the measured gain of the two).
            total = (((fx + fy) + (fz + tx)) + ((ty + tz) + (wx + wy))) + (((wz + b_pos[b, 0]) + (b_pos[b, 1] + b_pos[b, 2]))
                     + ((b_vel[b, 0] + b_vel[b, 1]) + b_vel[b, 2]))
            if not math.isfinite(total):
                status, bad = NON_FINITE, total
            if b_status[b] != status:  # written only when it changes (flag_moved says why)
                b_status[b] = status
            if status != OK:  # read only for a body that failed (kernels.first_failed)
                b_bad_value[b] = bad
        if not drift:
            continue
        inv_m = b_inv_mass[b]
        for a in range(3):
            b_vel[b, a] += half * b_force[b, a] * inv_m
            b_angmom[b, a] += half * b_torque[b, a]
            b_pos[b, a] += step_dt * b_vel[b, a]
        inv_i = b_inv_i_sphere[b]
        if inv_i > 0.0:
            s = b_sph_start[b]  # a lone sphere: no quaternion (a third of a bed's step, measured)
            for a in range(3):
                b_omega[b, a] = inv_i * b_angmom[b, a]
                s_pos[s, a] = b_pos[b, a]
                s_vel[s, a] = b_vel[b, a]
            # Tested here, not in a loop over its one sphere (the `paper` pile 2.5 % slower so).
            s_disp2[s] = moved2(s_pos, s_pos_build, s)
            s_disp2w[s] = moved2(s_pos, s_pos_wbuild, s)
            flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw)
            continue
        R = quat_to_matrix(b_quat, b)
        wx, wy, wz = world_omega(R, b_inv_inertia, b_angmom, b)
        rotate_quaternion(b_quat, b, wx, wy, wz, step_dt)
        R = quat_to_matrix(b_quat, b)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
        # Contacts see the half-step velocities, as in LAMMPS (the full-step velocity let
        # granules in static packings spin up: an explicit damping instability).
        wx, wy, wz = world_omega(R, b_inv_inertia, b_angmom, b)
        b_omega[b, 0], b_omega[b, 1], b_omega[b, 2] = wx, wy, wz
        for s in range(b_sph_start[b], b_sph_start[b + 1]):
            ox = r00 * s_offset[s, 0] + r01 * s_offset[s, 1] + r02 * s_offset[s, 2]
            oy = r10 * s_offset[s, 0] + r11 * s_offset[s, 1] + r12 * s_offset[s, 2]
            oz = r20 * s_offset[s, 0] + r21 * s_offset[s, 1] + r22 * s_offset[s, 2]
            s_pos[s, 0], s_pos[s, 1], s_pos[s, 2] = b_pos[b, 0] + ox, b_pos[b, 1] + oy, b_pos[b, 2] + oz
            s_vel[s, 0] = b_vel[b, 0] + wy * oz - wz * oy
            s_vel[s, 1] = b_vel[b, 1] + wz * ox - wx * oz
            s_vel[s, 2] = b_vel[b, 2] + wx * oy - wy * ox
            s_disp2[s] = moved2(s_pos, s_pos_build, s)
            s_disp2w[s] = moved2(s_pos, s_pos_wbuild, s)
            flag_moved(s, s_disp2, s_disp2w, moved_flags, pair_limit, wall_moved, skin, nw)
