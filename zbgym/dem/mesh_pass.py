"""The mesh walls' pass: sphere-triangle contacts, each counted once, their history carried from
triangle to triangle, and the loads the granules put on each mesh.

Counted once. A sphere near a mesh finds, on each triangle of its near list, the triangle's
closest point p. A contact on a triangle's face stands alone. A closest point on (within TOL of)
an edge or a vertex is a point that other triangles share: the contact is kept only if it is a
local minimum of the distance over all of them, that is, if every triangle on that edge or
vertex has its own closest point at p too (the distance to a triangle is convex, so its local
minimum is its closest point), and then only by the lowest-numbered of them. So a sphere
rolling over a flat mesh of many triangles meets one plane (a neighbour's closest point lies on
the shared edge, nearer the sphere on the other triangle's face, and is dropped), a convex
ridge or corner one contact, and a concave valley two (each face its own).

Carried history. Each sphere keeps MESH_SLOTS contact slots: the mesh, the contact point and the
contact law's history. A contact this step takes the slot of its mesh whose point lies nearest,
within half the sphere's radius (a contact point moves far less in a step); so the tangential
spring and the rolling torque go on when the contact passes from a face to an edge to the next
face. Slots no contact took are cleared, as a wall's history when its contact ends.

The loads: each contact's force and torque on the mesh (about the mesh's torque point) and the
power the mesh puts into the granule, summed per mesh in a fixed order (sphere, then slot)
after the pass; impulse and work accumulate over the steps, so averages over any interval are
differences. The pass runs after the per-sphere sums (passes.sphere_sums) and adds to them;
with no mesh it returns at once.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .contact import contact_force, pair_coefficients
from .model import C_OVERLAP_SHARE, M_ROLLING, ROLLING_A, ROLLING_C
from .meshes import M_ROTATE, M_TRANSLATE, M_VIBRATE, triangle_plane
from .neighbors import _cell_of
from .passes import history_columns, law_codes, load_history, store_history
from .state import PAIRS_MOVED
from .walls import STATIC, _rotate, wall_travel

MESH_SLOTS = 8  # mesh contacts a sphere may have at once (a corner of a hopper: 2-3)
CAND_GEOM = 4  # a contact's closest point (3) and distance
LOAD_WIDTH = 7  # force on the mesh (3), torque on it about its torque point (3), power into the granule
TOL_FRACTION = 1e-9  # of the sphere's radius: a closest point this near an edge or vertex is on it
# A triangle is passed over when its plane lies this much beyond the radius (squared): far past
# the rounding of the plane's distance (1e-15 of it), so no contact the closest point would find
# is lost, and the pass keeps its bits.
PLANE_MARGIN = 1.0 + 1e-6
POSE_WIDTH = 7  # per mesh: displacement (3), cos and sin of the rotation angle, the travel placed, placed this step



@njit(cache=True)
def closest_point(ax, ay, az, bx, by, bz, qx, qy, qz, px, py, pz):
    """Closest point of the triangle (a, b, q) to p, and its barycentric weights on the three
    corners (Ericson, Real-Time Collision Detection, 5.1.5). Scalars only: a call without
    arrays, which LLVM inlines into the pass."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = qx - ax, qy - ay, qz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1.0, 0.0, 0.0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 1.0 - v, v, 0.0
    cpx, cpy, cpz = px - qx, py - qy, pz - qz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return qx, qy, qz, 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 1.0 - w, 0.0, w
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (qx - bx), by + w * (qy - by), bz + w * (qz - bz), 0.0, 1.0 - w, w
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return (ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 1.0 - v - w, v, w)


@njit(cache=True)
def closest_on_triangle(tri, k, px, py, pz):
    """closest_point of triangle k (corners tri[k, 0:3], [3:6], [6:9]) to p."""
    return closest_point(tri[k, 0], tri[k, 1], tri[k, 2], tri[k, 3], tri[k, 4], tri[k, 5], tri[k, 6], tri[k, 7],
                         tri[k, 8], px, py, pz)


@njit(cache=True)
def _same_point(tri, q, cx, cy, cz, px, py, pz, tol2):
    """Whether triangle q's closest point to p lies within sqrt(tol2) of c."""
    qx, qy, qz, _, _, _ = closest_on_triangle(tri, q, px, py, pz)
    return (qx - cx) ** 2 + (qy - cy) ** 2 + (qz - cz) ** 2 <= tol2


@njit(cache=True)
def owns(k, cx, cy, cz, bary0, bary1, bary2, px, py, pz, tol, tri, heights, tri_edge, tri_vert, edge_start,
         edge_tris, vert_start, vert_tris):
    """Whether triangle k counts the contact at its closest point c to sphere centre p (module
    docstring): c on the face, or on an edge or vertex at which every triangle there has its
    closest point, k the lowest-numbered of them."""
    tol2 = tol * tol
    for corner in range(3):
        b = bary0 if corner == 0 else (bary1 if corner == 1 else bary2)
        if b * heights[k, corner] <= tol:  # c on the edge opposite this corner
            e = tri_edge[k, corner]
            for q_at in range(edge_start[e], edge_start[e + 1]):
                q = edge_tris[q_at]
                if q != k and (q < k or not _same_point(tri, q, cx, cy, cz, px, py, pz, tol2)):
                    return False
        o = 3 * corner
        if (tri[k, o] - cx) ** 2 + (tri[k, o + 1] - cy) ** 2 + (tri[k, o + 2] - cz) ** 2 <= tol2:  # on the corner
            v = tri_vert[k, corner]
            for q_at in range(vert_start[v], vert_start[v + 1]):
                q = vert_tris[q_at]
                if q != k and (q < k or not _same_point(tri, q, cx, cy, cz, px, py, pz, tol2)):
                    return False
    return True


@njit(cache=True)
def mesh_point_velocity(t, m, motion, mparam, surface, x, y, z, nx, ny, nz):
    """Velocity and angular velocity of mesh m's surface at (x, y, z) at time t, its conveyor
    surface velocity projected onto the tangent plane of normal n included."""
    sx, sy, sz = surface[m, 0], surface[m, 1], surface[m, 2]
    sn = sx * nx + sy * ny + sz * nz
    vx, vy, vz = sx - sn * nx, sy - sn * ny, sz - sn * nz
    mt = motion[m]
    if mt == STATIC or t < mparam[m, 6] or t >= mparam[m, 7]:
        return vx, vy, vz, 0.0, 0.0, 0.0
    if mt == M_TRANSLATE:
        return vx + mparam[m, 0], vy + mparam[m, 1], vz + mparam[m, 2], 0.0, 0.0, 0.0
    if mt == M_VIBRATE:
        om = mparam[m, 8]
        f = om * math.cos(om * (t - mparam[m, 6]))
        return vx + f * mparam[m, 0], vy + f * mparam[m, 1], vz + f * mparam[m, 2], 0.0, 0.0, 0.0
    om = mparam[m, 8]
    wx, wy, wz = om * mparam[m, 3], om * mparam[m, 4], om * mparam[m, 5]
    rx, ry, rz = x - mparam[m, 0], y - mparam[m, 1], z - mparam[m, 2]
    return vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx, wx, wy, wz


# -- the kernel's passes (compiled by kernels.py, parallel and serial) ----------------------
def mesh_motion(t, meshes, moved_flags, skin):
    """2b. The meshes' poses at t (a mesh whose travel changed since its last placing gets its
    triangles and torque point placed anew); a pair-list rebuild flagged (the near-triangle
    lists are rebuilt with it) once a mesh may have moved half the skin since the lists were
    built."""
    motion, mparam, pose, speed, tau_build = meshes.motion, meshes.mparam, meshes.pose, meshes.speed, meshes.tau_build
    tri0, tri, tri_mesh, ref0, ref, plane = meshes.tri0, meshes.tri, meshes.tri_mesh, meshes.ref0, meshes.ref, meshes.plane
    nm = motion.shape[0]
    any_moving = False
    for m in range(nm):
        pose[m, 6] = 0.0
        if motion[m] == STATIC:
            continue
        tau = wall_travel(t, m, motion, mparam)
        if speed[m] * abs(tau - tau_build[m]) > 0.5 * skin and moved_flags[PAIRS_MOVED] == 0:
            moved_flags[PAIRS_MOVED] = 1
        if tau == pose[m, 5]:  # not started, stopped, or placed at this travel already
            continue
        pose[m, 5] = tau
        pose[m, 6] = 1.0
        any_moving = True
        pose[m, 0], pose[m, 1], pose[m, 2], pose[m, 3], pose[m, 4] = 0.0, 0.0, 0.0, 1.0, 0.0
        if motion[m] == M_TRANSLATE:
            for a in range(3):
                pose[m, a] = mparam[m, a] * tau
        elif motion[m] == M_VIBRATE:
            f = math.sin(mparam[m, 8] * tau)
            for a in range(3):
                pose[m, a] = mparam[m, a] * f
        else:
            pose[m, 3], pose[m, 4] = math.cos(mparam[m, 8] * tau), math.sin(mparam[m, 8] * tau)
        x, y, z = place(pose, mparam, motion, m, ref0[m, 0], ref0[m, 1], ref0[m, 2])
        ref[m, 0], ref[m, 1], ref[m, 2] = x, y, z
    if not any_moving:
        return
    for k in prange(tri.shape[0]):
        m = tri_mesh[k]
        if pose[m, 6] == 0.0:
            continue
        for c in range(3):
            x, y, z = place(pose, mparam, motion, m, tri0[k, 3 * c], tri0[k, 3 * c + 1], tri0[k, 3 * c + 2])
            tri[k, 3 * c], tri[k, 3 * c + 1], tri[k, 3 * c + 2] = x, y, z
        triangle_plane(tri, k, plane)


@njit(cache=True)
def place(pose, mparam, motion, m, x, y, z):
    """A point of mesh m at time 0 where the mesh's pose (mesh_motion) puts it now."""
    if motion[m] == M_ROTATE:
        px, py, pz = mparam[m, 0], mparam[m, 1], mparam[m, 2]
        rx, ry, rz = _rotate(x - px, y - py, z - pz, mparam[m, 3], mparam[m, 4], mparam[m, 5], pose[m, 3], pose[m, 4])
        return rx + px, ry + py, rz + pz
    return x + pose[m, 0], y + pose[m, 1], z + pose[m, 2]


def mesh_contacts(t, bodies, spheres, meshes, law, step_dt):
    """4b. Per sphere: its mesh contacts (module docstring), added to its force, torque and
    largest overlap; each contact's load on its mesh kept for mesh_loads."""
    s_body, s_radius, s_material, s_pos, s_vel = spheres.body, spheres.radius, spheres.material, spheres.pos, spheres.vel
    s_force, s_torque, s_overlap = spheres.force, spheres.torque, spheres.overlap
    b_omega, b_mass, b_i_scalar, b_inv_i_scalar = bodies.omega, bodies.mass, bodies.i_scalar, bodies.inv_i_scalar
    tri, heights, tri_mesh, tri_edge, tri_vert = meshes.tri, meshes.heights, meshes.tri_mesh, meshes.tri_edge, meshes.tri_vert
    plane = meshes.plane
    edge_start, edge_tris, vert_start, vert_tris = meshes.edge_start, meshes.edge_tris, meshes.vert_start, meshes.vert_tris
    motion, mparam, surface, m_material, ref = meshes.motion, meshes.mparam, meshes.surface, meshes.material, meshes.ref
    near_start, near, near_spheres = meshes.near_start, meshes.near, meshes.near_spheres
    slot_mesh, slot_point, slot_hist = meshes.slot_mesh, meshes.slot_point, meshes.slot_hist
    cand_count, cand_tri, cand_geom, cand_slot, cand_load = (meshes.cand_count, meshes.cand_tri, meshes.cand_geom,
                                                            meshes.cand_slot, meshes.cand_load)
    if motion.shape[0] == 0:
        return
    model, coef = law.model, law.coef
    codes = law_codes(model)
    columns = history_columns(model)
    roll_a = model[M_ROLLING] == ROLLING_A
    roll_c = model[M_ROLLING] == ROLLING_C
    for a in prange(near_spheres.shape[0]):
        s = near_spheres[a]
        r = s_radius[s]
        px, py, pz = s_pos[s, 0], s_pos[s, 1], s_pos[s, 2]
        tol = TOL_FRACTION * r
        n_c = 0
        reach2 = r * r * PLANE_MARGIN
        for q in range(near_start[s], near_start[s + 1]):
            k = near[q]
            # No nearer than its plane: a triangle whose plane lies beyond the radius is passed
            # over without its closest point (38 % of the near triangles in a discharge).
            pd = plane[k, 0] * px + plane[k, 1] * py + plane[k, 2] * pz - plane[k, 3]
            if pd * pd >= reach2:
                continue
            cx, cy, cz, b0, b1, b2 = closest_point(tri[k, 0], tri[k, 1], tri[k, 2], tri[k, 3], tri[k, 4], tri[k, 5],
                                                   tri[k, 6], tri[k, 7], tri[k, 8], px, py, pz)
            ex, ey, ez = px - cx, py - cy, pz - cz
            d2 = ex * ex + ey * ey + ez * ez
            if d2 >= r * r:
                continue
            # On the face, clear of every edge (and so of every corner): its own contact. Else
            # the triangles it shares the edge or corner with decide (owns).
            on_face = b0 * heights[k, 0] > tol and b1 * heights[k, 1] > tol and b2 * heights[k, 2] > tol
            if not on_face and not owns(k, cx, cy, cz, b0, b1, b2, px, py, pz, tol, tri, heights, tri_edge, tri_vert,
                                        edge_start, edge_tris, vert_start, vert_tris):
                continue
            if n_c == MESH_SLOTS:
                n_c += 1  # too many: mesh_loads stops the run
                break
            cand_tri[s, n_c] = k
            cand_geom[s, n_c, 0], cand_geom[s, n_c, 1], cand_geom[s, n_c, 2] = cx, cy, cz
            cand_geom[s, n_c, 3] = math.sqrt(d2)
            n_c += 1
        cand_count[s] = n_c
        if n_c > MESH_SLOTS:
            continue
        # Each contact takes its mesh's nearest slot, in contact order; the others a free one.
        claimed = 0
        for c in range(n_c):
            m = tri_mesh[cand_tri[s, c]]
            best, best_d2 = -1, (0.5 * r) ** 2
            for j in range(MESH_SLOTS):
                if slot_mesh[s, j] == m and not (claimed >> j) & 1:
                    dd = ((slot_point[s, j, 0] - cand_geom[s, c, 0]) ** 2 + (slot_point[s, j, 1] - cand_geom[s, c, 1]) ** 2
                          + (slot_point[s, j, 2] - cand_geom[s, c, 2]) ** 2)
                    if dd < best_d2:
                        best, best_d2 = j, dd
            cand_slot[s, c] = best
            if best >= 0:
                claimed |= 1 << best
        for j in range(MESH_SLOTS):
            if not (claimed >> j) & 1 and slot_mesh[s, j] >= 0:  # its contact has ended
                slot_mesh[s, j] = -1
                for f in range(slot_hist.shape[1]):
                    slot_hist[s * MESH_SLOTS + j, f] = 0.0
        for c in range(n_c):
            if cand_slot[s, c] < 0:
                for j in range(MESH_SLOTS):
                    if slot_mesh[s, j] < 0 and not (claimed >> j) & 1:
                        cand_slot[s, c] = j
                        claimed |= 1 << j
                        break
        b = s_body[s]
        for c in range(n_c):
            k = cand_tri[s, c]
            m = tri_mesh[k]
            j = cand_slot[s, c]
            h = s * MESH_SLOTS + j
            cx, cy, cz, dist = cand_geom[s, c, 0], cand_geom[s, c, 1], cand_geom[s, c, 2], cand_geom[s, c, 3]
            if dist > 0.0:
                nx, ny, nz = (px - cx) / dist, (py - cy) / dist, (pz - cz) / dist
            else:  # the centre on the triangle: its face normal
                ux, uy, uz = tri[k, 3] - tri[k, 0], tri[k, 4] - tri[k, 1], tri[k, 5] - tri[k, 2]
                vx_, vy_, vz_ = tri[k, 6] - tri[k, 0], tri[k, 7] - tri[k, 1], tri[k, 8] - tri[k, 2]
                nx, ny, nz = uy * vz_ - uz * vy_, uz * vx_ - ux * vz_, ux * vy_ - uy * vx_
                nn = math.sqrt(nx * nx + ny * ny + nz * nz)
                nx, ny, nz = nx / nn, ny / nn, nz / nn
            delta = r - dist
            ma = s_material[s]
            mb = m_material[m]
            # The same arithmetic as a wall contact's (passes.sphere_sums), so a flat mesh gives
            # the analytic plane's numbers.
            arm = r - coef[ma, mb, C_OVERLAP_SHARE] * delta
            vwx, vwy, vwz, wwx, wwy, wwz = mesh_point_velocity(t, m, motion, mparam, surface, px - arm * nx,
                                                               py - arm * ny, pz - arm * nz, nx, ny, nz)
            wix, wiy, wiz = b_omega[b, 0], b_omega[b, 1], b_omega[b, 2]
            vx = s_vel[s, 0] - arm * (wiy * nz - wiz * ny) - vwx
            vy = s_vel[s, 1] - arm * (wiz * nx - wix * nz) - vwy
            vz = s_vel[s, 2] - arm * (wix * ny - wiy * nx) - vwz
            mass = b_mass[b]
            ii = b_i_scalar[b]
            inv_i_sum = b_inv_i_scalar[b] if roll_a else 0.0
            inv_ir = 1.0 / (ii + mass * arm * arm) if roll_c else 0.0
            cfx, cfy, cfz, ctx, cty, ctz, mx, my, mz, h0, h1, h2, h3, h4, h5, h6 = contact_force(
                load_history(slot_hist, h, columns), codes, pair_coefficients(coef, ma, mb), nx, ny, nz, delta, vx, vy,
                vz, wix - wwx, wiy - wwy, wiz - wwz, r, mass, arm, inv_i_sum, inv_ir, step_dt)
            store_history(slot_hist, h, columns, (h0, h1, h2, h3, h4, h5, h6))
            slot_mesh[s, j] = m
            slot_point[s, j, 0], slot_point[s, j, 1], slot_point[s, j, 2] = cx, cy, cz
            s_force[s, 0] += cfx
            s_force[s, 1] += cfy
            s_force[s, 2] += cfz
            s_torque[s, 0] += -arm * (ny * ctz - nz * cty) + mx
            s_torque[s, 1] += -arm * (nz * ctx - nx * ctz) + my
            s_torque[s, 2] += -arm * (nx * cty - ny * ctx) + mz
            s_overlap[s] = max(s_overlap[s], delta / r)
            # On the mesh: -F at the contact point (where the sphere's force acts, arm from its
            # centre) and -M; the power the mesh puts in.
            rx, ry, rz = px - arm * nx - ref[m, 0], py - arm * ny - ref[m, 1], pz - arm * nz - ref[m, 2]
            cand_load[s, c, 0], cand_load[s, c, 1], cand_load[s, c, 2] = -cfx, -cfy, -cfz
            cand_load[s, c, 3] = -(ry * cfz - rz * cfy) - mx
            cand_load[s, c, 4] = -(rz * cfx - rx * cfz) - my
            cand_load[s, c, 5] = -(rx * cfy - ry * cfx) - mz
            cand_load[s, c, 6] = cfx * vwx + cfy * vwy + cfz * vwz + mx * wwx + my * wwy + mz * wwz


@njit(cache=True)
def mesh_loads(meshes, step_dt):
    """4c. The loads on each mesh this step, summed in sphere then contact order, and their time
    integrals (impulse, angular impulse, work); returns a sphere with more than MESH_SLOTS mesh
    contacts, or -1."""
    load, impulse, work = meshes.load, meshes.impulse, meshes.work
    cand_count, cand_tri, cand_load, tri_mesh = meshes.cand_count, meshes.cand_tri, meshes.cand_load, meshes.tri_mesh
    near_spheres = meshes.near_spheres
    nm = load.shape[0]
    if nm == 0:
        return -1
    for m in range(nm):
        for f in range(LOAD_WIDTH):
            load[m, f] = 0.0
    for a in range(near_spheres.shape[0]):  # the others have no contact
        s = near_spheres[a]
        n = cand_count[s]
        if n > MESH_SLOTS:
            return s
        for c in range(n):
            m = tri_mesh[cand_tri[s, c]]
            for f in range(LOAD_WIDTH):
                load[m, f] += cand_load[s, c, f]
    for m in range(nm):
        for f in range(6):
            impulse[m, f] += load[m, f] * step_dt
        work[m] += load[m, 6] * step_dt
    return -1


# -- near-triangle lists (built by Simulation with the pair list) --------------------------
@njit(cache=True)
def _bin(tri, chosen, lo, cell, ncell, inflate, keys, tris, fill):
    """bin_triangles' sweep: counts the (cell, triangle) pairs of the chosen triangles, and with
    `fill` writes them."""
    nx, ny = ncell[0], ncell[1]
    reach = inflate + 0.5 * math.sqrt(3.0) * cell
    reach2 = reach * reach
    n = 0
    for k in range(tri.shape[0]):
        if not chosen[k]:
            continue
        c0x = _cell_of(min(tri[k, 0], tri[k, 3], tri[k, 6]) - inflate, lo[0], cell, ncell[0])
        c1x = _cell_of(max(tri[k, 0], tri[k, 3], tri[k, 6]) + inflate, lo[0], cell, ncell[0])
        c0y = _cell_of(min(tri[k, 1], tri[k, 4], tri[k, 7]) - inflate, lo[1], cell, ncell[1])
        c1y = _cell_of(max(tri[k, 1], tri[k, 4], tri[k, 7]) + inflate, lo[1], cell, ncell[1])
        c0z = _cell_of(min(tri[k, 2], tri[k, 5], tri[k, 8]) - inflate, lo[2], cell, ncell[2])
        c1z = _cell_of(max(tri[k, 2], tri[k, 5], tri[k, 8]) + inflate, lo[2], cell, ncell[2])
        for cz in range(c0z, c1z + 1):
            for cy in range(c0y, c1y + 1):
                for cx in range(c0x, c1x + 1):
                    x = lo[0] + (cx + 0.5) * cell
                    y = lo[1] + (cy + 0.5) * cell
                    z = lo[2] + (cz + 0.5) * cell
                    qx, qy, qz, _, _, _ = closest_on_triangle(tri, k, x, y, z)
                    if (qx - x) ** 2 + (qy - y) ** 2 + (qz - z) ** 2 <= reach2:
                        if fill:
                            keys[n] = (cz * ny + cy) * nx + cx
                            tris[n] = k
                        n += 1
    return n


@njit(cache=True)
def bin_triangles(tri, chosen, lo, cell, ncell, inflate):
    """The cells each triangle reaches within `inflate` (the largest sphere radius and the skin):
    cells of the grid (lo, cell, ncell) whose centre lies within inflate plus half the cell's
    diagonal of the triangle, for the triangles `chosen` (a boolean per triangle). Returns the
    (cell key, triangle) pairs sorted by key (a stable sort: within a cell, in triangle order).
    A sphere then looks in its own cell only."""
    empty = np.empty(0, dtype=np.int64)
    n = _bin(tri, chosen, lo, cell, ncell, inflate, empty, empty, False)
    keys = np.empty(n, dtype=np.int64)
    tris = np.empty(n, dtype=np.int64)
    _bin(tri, chosen, lo, cell, ncell, inflate, keys, tris, True)
    order = np.argsort(keys, kind="mergesort")
    return keys[order], tris[order]


@njit(cache=True)
def to_mesh_frame(pose, mparam, motion, m, x, y, z):
    """A point where mesh m's pose now puts it, taken back to the mesh's frame at time 0 (place's
    inverse)."""
    if motion[m] == M_ROTATE:
        px, py, pz = mparam[m, 0], mparam[m, 1], mparam[m, 2]
        rx, ry, rz = _rotate(x - px, y - py, z - pz, mparam[m, 3], mparam[m, 4], mparam[m, 5], pose[m, 3], -pose[m, 4])
        return rx + px, ry + py, rz + pz
    return x - pose[m, 0], y - pose[m, 1], z - pose[m, 2]


@njit(cache=True)
def _near_one(s, s_pos, s_radius, skin, tri, tri0, keys, tris, lo, cell, ncell, mkeys, mtris, mstart, mlo, mncell,
              mids, pose, mparam, motion, near, at_out, fill):
    """near_triangles for sphere s: its fixed meshes' triangles from the global bins, then each
    moving mesh's from that mesh's own bins (binned once at time 0, looked up at the sphere's
    place in the mesh's frame); counted, and with `fill` written from near[at_out]."""
    cut = s_radius[s] + skin
    n = 0
    x, y, z = s_pos[s, 0], s_pos[s, 1], s_pos[s, 2]
    for mm in range(-1, mids.shape[0]):
        if mm < 0:
            px, py, pz, source, k_lo, k_hi = x, y, z, tri, 0, keys.shape[0]
            glo0, glo1, glo2, n0, n1, n2 = lo[0], lo[1], lo[2], ncell[0], ncell[1], ncell[2]
        else:
            px, py, pz = to_mesh_frame(pose, mparam, motion, mids[mm], x, y, z)
            source, k_lo, k_hi = tri0, mstart[mm], mstart[mm + 1]
            glo0, glo1, glo2, n0, n1, n2 = mlo[mm, 0], mlo[mm, 1], mlo[mm, 2], mncell[mm, 0], mncell[mm, 1], mncell[mm, 2]
            if not (glo0 <= px < glo0 + n0 * cell and glo1 <= py < glo1 + n1 * cell and glo2 <= pz < glo2 + n2 * cell):
                continue  # outside the mesh's reach altogether
        own = (_cell_of(pz, glo2, cell, n2) * n1 + _cell_of(py, glo1, cell, n1)) * n0 + _cell_of(px, glo0, cell, n0)
        bins_k = keys if mm < 0 else mkeys
        bins_t = tris if mm < 0 else mtris
        at = k_lo + np.searchsorted(bins_k[k_lo:k_hi], own)
        while at < k_hi and bins_k[at] == own:
            k = bins_t[at]
            qx, qy, qz, _, _, _ = closest_on_triangle(source, k, px, py, pz)
            if (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2 < cut * cut:
                if fill:
                    near[at_out + n] = k
                n += 1
            at += 1
    return n


@njit(cache=True, parallel=True)
def near_triangles(s_pos, s_radius, skin, tri, tri0, keys, tris, lo, cell, ncell, mkeys, mtris, mstart, mlo, mncell,
                   mids, pose, mparam, motion, redo, old_start, old_near):
    """Each sphere's triangles within its radius plus the skin (CSR: near[start[s]:start[s + 1]]):
    the fixed meshes' looked up in the global bins (bin_triangles) at the sphere's cell, each
    moving mesh's in its own bins at the sphere's place in that mesh's frame, so that a moving
    mesh is never binned again. Only the spheres `redo` are searched; the others keep their
    rows of the old lists (old_start, old_near), which still hold (Simulation._new_mesh_lists
    says when). A row lists its triangles in bin order whenever it was built, so a contact
    meets them in the same order."""
    ns = s_pos.shape[0]
    count = np.zeros(ns, dtype=np.int64)
    empty = np.empty(0, dtype=np.int64)
    for s in prange(ns):
        if redo[s]:
            count[s] = _near_one(s, s_pos, s_radius, skin, tri, tri0, keys, tris, lo, cell, ncell, mkeys, mtris, mstart,
                                 mlo, mncell, mids, pose, mparam, motion, empty, 0, False)
        else:
            count[s] = old_start[s + 1] - old_start[s]
    start = np.zeros(ns + 1, dtype=np.int64)
    for s in range(ns):
        start[s + 1] = start[s] + count[s]
    near = np.empty(start[ns], dtype=np.int64)
    for s in prange(ns):
        if redo[s]:
            _near_one(s, s_pos, s_radius, skin, tri, tri0, keys, tris, lo, cell, ncell, mkeys, mtris, mstart, mlo, mncell,
                      mids, pose, mparam, motion, near, start[s], True)
        else:
            for q in range(count[s]):
                near[start[s] + q] = old_near[old_start[s] + q]
    return start, near


@njit(cache=True)
def take_rows(start, items, order):
    """CSR rows in a new order (rows `order`, each once; rows left out are dropped)."""
    n = order.shape[0]
    new_start = np.zeros(n + 1, dtype=np.int64)
    for r in range(n):
        new_start[r + 1] = new_start[r] + start[order[r] + 1] - start[order[r]]
    out = np.empty(new_start[n], dtype=items.dtype)
    for r in range(n):
        o = start[order[r]]
        for q in range(new_start[r + 1] - new_start[r]):
            out[new_start[r] + q] = items[o + q]
    return new_start, out
