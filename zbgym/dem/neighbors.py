"""Neighbour search: a cell list feeding a Verlet pair list with a skin, and the transfer of
contact history from the old list to the new one at each rebuild.

The pair list is half (i < j) and stored row by row (CSR: pairs of sphere i are
row_start[i]..row_start[i+1]), so each pair's force is computed once and written by the
thread that owns row i; `incidence` lists, for every sphere, the pairs it is the second
sphere of, so forces are summed in a fixed order (bit-identical results with any thread count).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


ROW_KEPT = 16  # partners per row kept by build_pairs' counting sweep (a settled bed has 3-7)
# The dtype of the engine's index arrays (the pair list, the incidence lists, each sphere's body
# and material, each body's first sphere, the near-wall lists, the cell heads): the step streams
# them, and at half the bytes of int64 the sorted 64 000-granule bed ran 1.10-1.14x as fast on two
# threads, the same bits (docs/engine.md, "Index arrays of 32 bits"). Simulation and build_pairs
# refuse sizes they cannot index.
INDEX = np.int32


@njit(cache=True)
def _cell_of(x, lo, cell_size, ncell):
    c = int((x - lo) / cell_size)
    if c < 0:
        return 0
    if c >= ncell:
        return ncell - 1
    return c


def empty_cells(ncell):
    """The cell grid's workspace for `build_pairs`: each cell's first sphere, -1 (none)."""
    return np.full(int(np.prod(ncell)), -1, dtype=INDEX)


@njit(cache=True, parallel=True)
def build_pairs(s_pos, s_radius, s_body, lo, cell_size, ncell, skin, head):
    """Half Verlet list of sphere pairs of different bodies closer than r_i + r_j + skin.

    Returns (row_start, pair_j). Rows are filled in cell order, and within a cell in index
    order, so the list is the same on every run.

    `head` (empty_cells(ncell), kept by the caller) is every cell's first sphere, -1 on entry
    and again on return; a cell's spheres are chained through `chain`. Only the cells that
    hold a sphere are touched, so a rebuild costs O(spheres), not O(cells): a dense count
    over the whole grid cost 1.3 of a rebuild's 2.3 ms in the repose fill (2100 granules,
    258k cells: the grid spans the space the lifted cylinder sweeps).
    """
    ns = s_pos.shape[0]
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    cell = np.empty(ns, dtype=INDEX)
    for i in range(ns):
        cx = _cell_of(s_pos[i, 0], lo[0], cell_size, nx)
        cy = _cell_of(s_pos[i, 1], lo[1], cell_size, ny)
        cz = _cell_of(s_pos[i, 2], lo[2], cell_size, nz)
        cell[i] = (cz * ny + cy) * nx + cx
    # Pushed in falling index order, each chain runs in rising index order.
    chain = np.empty(ns, dtype=INDEX)
    for i in range(ns - 1, -1, -1):
        chain[i] = head[cell[i]]
        head[cell[i]] = i

    # The first sweep counts each row and keeps its first ROW_KEPT partners; the second copies
    # those and searches again only the rows that held more (half the search's time).
    found = np.zeros(ns, dtype=np.int64)
    starts = np.zeros(ns + 1, dtype=INDEX)
    # Flat: with a 2-D (ns, ROW_KEPT) array, numba 0.68's parallel pass returned `starts` two
    # entries short (found by the cell-list test).
    kept = np.empty(ns * ROW_KEPT, dtype=INDEX)
    for sweep in range(2):
        if sweep == 1:
            if found.sum() > np.iinfo(INDEX).max:
                raise ValueError("more sphere pairs than the pair list's index type can hold")
            for i in range(ns):
                starts[i + 1] = starts[i] + found[i]
            pair_j = np.empty(starts[ns], dtype=INDEX)
        else:
            pair_j = np.empty(0, dtype=INDEX)
        for i in prange(ns):
            out = starts[i]
            if sweep == 1 and found[i] <= ROW_KEPT:
                for q in range(found[i]):
                    pair_j[out + q] = kept[i * ROW_KEPT + q]
            else:
                c = cell[i]
                cx = c % nx
                cy = (c // nx) % ny
                cz = c // (nx * ny)
                n_found = 0
                for dz in range(-1, 2):
                    z = cz + dz
                    if z < 0 or z >= nz:
                        continue
                    for dy in range(-1, 2):
                        y = cy + dy
                        if y < 0 or y >= ny:
                            continue
                        for dx in range(-1, 2):
                            x = cx + dx
                            if x < 0 or x >= nx:
                                continue
                            j = head[(z * ny + y) * nx + x]
                            while j >= 0:
                                if j > i and s_body[j] != s_body[i]:
                                    cut = s_radius[i] + s_radius[j] + skin
                                    ddx = s_pos[i, 0] - s_pos[j, 0]
                                    ddy = s_pos[i, 1] - s_pos[j, 1]
                                    ddz = s_pos[i, 2] - s_pos[j, 2]
                                    if ddx * ddx + ddy * ddy + ddz * ddz < cut * cut:
                                        if sweep == 1:
                                            pair_j[out + n_found] = j
                                        elif n_found < ROW_KEPT:
                                            kept[i * ROW_KEPT + n_found] = j
                                        n_found += 1
                                j = chain[j]
                if sweep == 0:
                    found[i] = n_found
    for i in range(ns):
        head[cell[i]] = -1
    return starts, pair_j


@njit(cache=True)
def transfer_history(old_start, old_j, old_hist, new_start, new_j):
    """History rows of pairs present in both lists are carried over; new pairs start at zero."""
    ns = new_start.shape[0] - 1
    hist = np.zeros((new_j.shape[0], old_hist.shape[1]))
    for i in range(ns):
        if i + 1 >= old_start.shape[0]:
            break
        for k in range(new_start[i], new_start[i + 1]):
            j = new_j[k]
            for q in range(old_start[i], old_start[i + 1]):
                if old_j[q] == j:
                    for c in range(old_hist.shape[1]):
                        hist[k, c] = old_hist[q, c]
                    break
    return hist


@njit(cache=True)
def reduced_pairs(row_start, pair_j, s_radius, s_body, b_mass):
    """Per pair, the reduced radius R* = r_i r_j / (r_i + r_j) and mass m* = m_i m_j / (m_i + m_j),
    formed once per list build (the same expressions as in the step, so the same bits; two
    divisions per contact and step otherwise)."""
    ns = row_start.shape[0] - 1
    out = np.empty((pair_j.shape[0], 2))
    for i in range(ns):
        ri = s_radius[i]
        mi = b_mass[s_body[i]]
        for k in range(row_start[i], row_start[i + 1]):
            j = pair_j[k]
            rj = s_radius[j]
            mj = b_mass[s_body[j]]
            out[k, 0] = ri * rj / (ri + rj)
            out[k, 1] = mi * mj / (mi + mj)
    return out


@njit(cache=True)
def incidence(row_start, pair_j):
    """For each sphere j, the pairs (i, j) with i < j it is the second sphere of, in pair order
    (CSR: inc_pair[inc_start[j]:inc_start[j + 1]]). Its own pairs are its row of the list.
    The kernel sums a sphere's forces over these first, then over its row: the pair order in
    which a sphere meets all its pairs (rows come in sphere order, j > i), fixed whatever
    the threads."""
    ns = row_start.shape[0] - 1
    inc_start = np.zeros(ns + 1, dtype=INDEX)
    for k in range(pair_j.shape[0]):
        inc_start[pair_j[k] + 1] += 1
    for i in range(ns):
        inc_start[i + 1] += inc_start[i]
    fill = inc_start[:-1].copy()
    inc_pair = np.empty(inc_start[ns], dtype=INDEX)
    for k in range(pair_j.shape[0]):
        j = pair_j[k]
        inc_pair[fill[j]] = k
        fill[j] += 1
    return inc_start, inc_pair


MORTON_BITS = 21  # per axis: 3 x 21 bits fit a signed 64-bit key


def morton_order(pos, lo, cell):
    """Indices that store points along a Morton (Z-order) curve through cubic cells of side
    `cell` from `lo`: points close in space end up close in memory at every scale, so a
    sphere's neighbours lie in the cache lines of its own (Simulation.sort_bodies). Stable:
    points of one cell keep their order. Cells beyond 2**21 per axis share the last."""
    c = np.floor((np.asarray(pos, dtype=np.float64) - np.asarray(lo, dtype=np.float64)) / cell).astype(np.int64)
    c = np.clip(c, 0, (1 << MORTON_BITS) - 1)
    key = np.zeros(len(c), dtype=np.int64)
    for bit in range(MORTON_BITS):
        for axis in range(3):
            key |= ((c[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(key, kind="stable")


def cell_grid(lo, hi, cell_size, max_cells=4_000_000):
    """Cells per axis and the cell width (at least cell_size). The last cell of each axis
    takes the remainder (positions are clamped into it), so every cell is at least as wide
    as the cut-off and the 27-cell stencil finds every pair."""
    span = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
    size = float(cell_size)
    while True:
        ncell = np.maximum(1, np.floor(span / size)).astype(np.int64)
        if int(np.prod(ncell)) <= max_cells:
            return ncell, size
        size *= 1.25
