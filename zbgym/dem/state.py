"""The kernel's state, grouped: what the step loop (kernels.py) and its passes (passes.py) read
and write, as named tuples of arrays, one per kind of thing, instead of 72 positional
arguments. A pass takes the groups it needs and unpacks the fields it uses at its start, so
its loops see plain arrays (an array read from a tuple inside a loop costs nothing more, but
the unpacking says at a glance what the pass touches).

Named tuples, not jitclasses: numba caches functions that take them (it does not cache a
function that takes a jitclass), and they cost nothing to build per call. Simulation fills
them from its own arrays (`Simulation._records`); their field names are the simulation's
attribute names without the prefix (b_, s_, w_).
"""
from __future__ import annotations

import math
from collections import namedtuple

# Rigid bodies: pose and momenta, mass properties (inverses divided once at set-up), their
# spheres' range sph_start[b]..sph_start[b + 1], the force and torque of the last step, the
# status of the last checks (OK, or why not) with the offending value, and the drag factor
# 1/2 rho C_d A.
Bodies = namedtuple("Bodies", "pos vel quat angmom omega mass inv_mass inv_inertia i_scalar inv_i_scalar "
                              "inv_i_sphere sph_start force torque status bad_value drag")
# Spheres: their body, offset in the body frame, radius and material; placed position and
# velocity; the force and torque summed on them; the positions at the last pair-list and
# near-wall-list builds with the squared displacements since, and the largest overlap.
Spheres = namedtuple("Spheres", "body offset radius material pos vel force torque pos_build disp2 overlap "
                                "pos_wbuild disp2w")
# The pair list: row i holds sphere i's partners j > i at row_start[i]..row_start[i + 1];
# reduced R* and m*, the history row, and the output row (PAIR_OUT_WIDTH) per pair; the
# incidence inc_pair[inc_start[s]..] lists the pairs (i, s), i < s, in a fixed order.
Pairs = namedtuple("Pairs", "row_start j reduced hist inc_start inc_pair out")
# Walls: kind, geometry at time 0 and now, motion and its parameters, material, speed bound
# and travel at the near-wall lists' build; per sphere, its near walls near[s * nw ..] and
# how many (near_count[s]); a history row per (sphere, wall).
Walls = namedtuple("Walls", "type geom0 motion mparam material now hist speed tau_build near_count near")
# Mesh walls (meshes.pack_meshes, mesh_pass.py): triangles as corner rows at time 0 and now,
# each corner's distance from its opposite edge's line, each triangle's plane now (unit normal,
# offset), its mesh, global edge and vertex ids, and the triangles on each edge and vertex (CSR);
# per mesh its motion, material, conveyor surface velocity, speed bound, travel at the lists'
# build, pose at this step, and torque point at time 0 and now; per sphere its near triangles
# (CSR), the spheres that have any, each sphere's contact slots (mesh, point, history) and this
# step's contacts (triangle, closest point and distance, slot, load); per mesh the load of the
# step and its time integrals.
Meshes = namedtuple("Meshes", "tri0 tri heights plane tri_mesh tri_edge tri_vert edge_start edge_tris vert_start "
                              "vert_tris motion mparam material surface speed tau_build pose ref0 ref near_start near "
                              "near_spheres "
                              "slot_mesh slot_point slot_hist cand_count cand_tri cand_geom cand_slot cand_load "
                              "load impulse work")
# The contact law's tables (model.assemble): sub-model codes and history offsets, and the
# coefficients per material pair.
Law = namedtuple("Law", "model coef")
# Workspace: the moved flags of the passes that place spheres, the vectorised law's chunks,
# the pair rows' cuts between the threads and their measured cycles, the watched body's
# record (WATCH_*), and the profile counters wall[pass] (cycles) that the step loop fills
# when Settings.profile is set.
Work = namedtuple("Work", "moved_flags chunk chunk_pair row_cut row_busy watch wall")
# Scalars and small constants of a call.
Settings = namedtuple("Settings", "dt gravity lo hi skin reach use_pairs max_overlap chunked n_parts "
                                  "watch_body profile")

# -- statuses a call returns ----------------------------------------------------------------
OK = 0
NON_FINITE = 1
LEFT_DOMAIN = 2
OVERLAP = 3
REBUILD = 4  # not an error: the pair list must be rebuilt before this step's forces
WATCHED = 5  # not an error: the watched body met its stop condition (kernels.WATCH_*)
MESH_CROWDED = 6  # a sphere touches more mesh triangles at once than it has slots for

PAIR_OUT_WIDTH = 10  # F on i (3), torque on i (3), torque on j (3), overlap / min radius
# pair_out[k, 9] of a pair out of contact whose zero row and cleared history are written: the
# next steps out of contact skip rewriting them (measured: 3 % of the bed's step).
NO_CONTACT = -math.inf

# moved_flags: set by the pass that places the spheres when a sphere needs the pair list
# (PAIRS_MOVED) or its near-wall list (WALLS_MOVED) rebuilt.
PAIRS_MOVED, WALLS_MOVED = 0, 1
MOVED_FLAGS_LENGTH = 2

# The passes in step order, as the profile counters (Work.wall) number them.
PASSES = ("a call's first drift", "walls and lists", "pair forces", "sum per sphere and walls",
          "per body: kick and the next drift", "mesh contacts")
(P_DRIFT, P_WALLS, P_PAIRS, P_SUMS, P_BODIES, P_MESHES) = range(len(PASSES))
PROFILE_SLOT = 8  # wall's length
P_KERNEL = PROFILE_SLOT - 1  # wall[P_KERNEL]: the whole calls' cycles (filled by the caller)
