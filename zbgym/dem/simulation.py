"""The engine's Python face: builds the arrays from bodies, walls and materials, calls the
compiled kernel for many steps at a time, and turns a kernel failure into an error that says
what went wrong and the likely cause. No loop over particles lives here.
"""
from __future__ import annotations

import math
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field

import numba
import numpy as np
from numba.core.errors import NumbaPerformanceWarning

from . import kernels
from .bodies import Body
from .contact import CHUNK, CHUNK_FIELDS, check_law, jkr_separation_overlap
from .materials import Interaction, InteractionTable, Material, rayleigh_time_step
from .model import M_H_ROLLING, M_H_TANGENTIAL, M_NORMAL, M_WIDTH, NORMAL_JKR, BodyForces, ContactLaw, assemble
from .neighbors import INDEX, build_pairs, cell_grid, empty_cells, incidence, morton_order, reduced_pairs, transfer_history
from .mesh_pass import CAND_GEOM, LOAD_WIDTH, MESH_SLOTS, POSE_WIDTH, bin_triangles, near_triangles, take_rows
from .meshes import Mesh, mesh_speed_bounds, pack_meshes
from .walls import pack_walls, speed_bounds, wall_travel
from .state import PROFILE_SLOT, Bodies, Law, Meshes, Pairs, Settings, Spheres, Walls, Work


class SimulationError(RuntimeError):
    """The simulation became unphysical (non-finite values, particles out of the domain,
    excessive overlap). The message names the likely cause."""


@dataclass
class EngineConfig:
    """The physics (contact law, body forces) and the numerical settings. Defaults follow
    EDEM's: Hertz-Mindlin no slip, rolling type A, time step 20 % of Rayleigh."""

    law: ContactLaw = field(default_factory=ContactLaw)
    body_forces: BodyForces = field(default_factory=BodyForces)
    time_step_fraction: float = 0.2
    time_step: float | None = None  # seconds; overrides time_step_fraction when given
    # The step, as a fraction of Rayleigh's, through the impacts a bench knows of (the drop's
    # contact with the sheet, the roll's hops at the slope's foot), where it is finer than the
    # step above; None: one step throughout. A contact that ends within a step errs by an
    # amount that depends on where in the step it ends, so at a coarse step the result jitters
    # with every parameter the contact's duration depends on (docs/engine.md, "Impacts at a
    # finer step"). The engine keeps one step per call (Simulation.use_time_step).
    impact_time_step_fraction: float | None = None
    skin: float | None = None  # Verlet skin in metres; default 0.3 x smallest radius
    max_overlap_fraction: float = 0.5  # overlap / radius beyond which the run is stopped
    parallel: bool | None = None  # None: parallel when there are 200 spheres or more
    # False: a body that is one sphere skips its quaternion (omega = L / I; its orientation
    # acts on nothing), about 30 % less time per step in a bed of spheres. True integrates it
    # as for a clump: a sphere's orientation for pictures, and the arithmetic of the engine
    # before the fast path bit for bit (R I^-1 R^T L rounds differently from L / I).
    sphere_orientation: bool = False
    # Every how many pair-list rebuilds the bodies are stored anew along a Morton curve of
    # their positions (Simulation.sort_bodies), and at the start; 0: never, the bodies keep
    # the order they were given in. Order matters once a bed outgrows the caches: a bed of
    # 64 000 granules ran 1.2-1.6x faster sorted than stored in layers (docs/engine.md).
    # Sorting renumbers the bodies (Simulation.body_id keeps their first indices) and sums
    # each sphere's forces in another order, so the bits differ from an unsorted run's.
    spatial_sort: int = 0

    def __post_init__(self):
        if not (0.0 < self.time_step_fraction <= 1.0):
            raise ValueError(f"time_step_fraction must lie in (0, 1], got {self.time_step_fraction}")
        if self.time_step is not None and not (self.time_step > 0 and math.isfinite(self.time_step)):
            raise ValueError(f"time_step must be a positive number of seconds, got {self.time_step}")
        if self.impact_time_step_fraction is not None and not (0.0 < self.impact_time_step_fraction <= 1.0):
            raise ValueError(f"impact_time_step_fraction must lie in (0, 1] or be None, "
                             f"got {self.impact_time_step_fraction}")
        if not isinstance(self.law, ContactLaw) or not isinstance(self.body_forces, BodyForces):
            raise ValueError("law must be a ContactLaw and body_forces a BodyForces")
        if not (0.0 < self.max_overlap_fraction < 1.0):
            raise ValueError("max_overlap_fraction must lie in (0, 1)")
        if isinstance(self.spatial_sort, bool) or not isinstance(self.spatial_sort, (int, np.integer)) \
                or not 0 <= self.spatial_sort <= 1_000_000:
            raise ValueError(f"spatial_sort must be a whole number of pair-list rebuilds in [0, 1000000] "
                             f"(0: never sort), got {self.spatial_sort!r}")


# Callables observer(simulation) run after every run() call of every simulation while they are
# registered (zbgym.vtk records states this way, without the benches knowing).
_OBSERVERS: list = []
# Compiled entry points of the kernels by their arguments' types (_argument_types): a new
# simulation whose arguments have the types of an earlier one's calls the machine code at
# once, without the dispatcher's type resolution of its 60 arguments (1 ms, a third of a
# drop evaluation).
_ENTRIES: dict = {}


def _argument_types(args) -> tuple:
    """What numba's type of each kernel argument depends on, cheaply: an array's dtype,
    dimensions, layout, writeability and alignment; a scalar's Python type; a record's
    (state.Bodies, ...) type and its fields'."""
    return tuple((a.dtype.str, a.ndim, a.flags.c_contiguous, a.flags.f_contiguous, a.flags.writeable, a.flags.aligned)
                 if isinstance(a, np.ndarray) else (type(a), _argument_types(a)) if isinstance(a, tuple) else type(a)
                 for a in args)


@contextmanager
def observe(observer):
    """Call observer(sim) after each run() of any Simulation inside the with-block."""
    _OBSERVERS.append(observer)
    try:
        yield observer
    finally:
        _OBSERVERS.remove(observer)


def observed() -> bool:
    """Whether an observer is registered (observe): a bench that would take many steps in one
    call for speed takes them in its usual chunks, so a recording gets its frames."""
    return bool(_OBSERVERS)


class Simulation:
    """Rigid bodies of spheres among walls, advanced by velocity Verlet.

    `domain` is (lo, hi): a sphere leaving it is an error (a blow-up, or a domain too small).
    `walls` holds analytic walls (walls.py) and triangle meshes (meshes.Mesh) alike; the meshes
    are numbered among themselves in the order given (mesh_load).
    """

    def __init__(self, bodies: list[Body], walls: list, materials: list[Material],
                 interactions: dict[tuple[int, int], Interaction], domain, config: EngineConfig | None = None):
        self.config = config or EngineConfig()
        check_law(self.config.law)
        if not bodies:
            raise ValueError("a simulation needs at least one body")
        self.materials = list(materials)
        self.table = InteractionTable(self.materials, interactions)
        self.meshes = [w for w in walls if isinstance(w, Mesh)]
        self.walls = [w for w in walls if not isinstance(w, Mesh)]
        # Each given wall's place among the analytic walls or among the meshes (start_wall).
        counts = {True: 0, False: 0}
        self._wall_slot = []
        for w in walls:
            is_mesh = isinstance(w, Mesh)
            self._wall_slot.append((is_mesh, counts[is_mesh]))
            counts[is_mesh] += 1
        self._check_interactions(bodies)
        self.lo = np.asarray(domain[0], dtype=np.float64).copy()
        self.hi = np.asarray(domain[1], dtype=np.float64).copy()
        if self.lo.shape != (3,) or self.hi.shape != (3,) or np.any(self.hi <= self.lo):
            raise ValueError("domain must be (lo, hi) with lo < hi along every axis")

        self._mesh = None  # the mesh tables (_mesh_arrays, after the spatial sort of _numerics)
        rot = self._body_arrays(bodies)
        self._sphere_arrays(bodies, rot)
        width = self._wall_and_law_arrays()
        self._numerics(bodies)
        self._pair_arrays(width)
        self._mesh_arrays(width)
        self._call(0, kernels.PRIME)

    def _body_arrays(self, bodies):
        """The bodies' state and mass properties; returns their rotation matrices."""
        nb = len(bodies)
        counts = np.array([len(b.radii) for b in bodies])
        if counts.sum() > np.iinfo(INDEX).max:
            raise ValueError(f"{counts.sum()} spheres: at most {np.iinfo(INDEX).max} (the engine's index arrays "
                             f"are {np.dtype(INDEX).name})")
        self.b_sph_start = np.zeros(nb + 1, dtype=INDEX)
        self.b_sph_start[1:] = np.cumsum(counts)
        self.b_pos = np.array([b.position for b in bodies], dtype=np.float64)
        self.b_vel = np.array([b.velocity for b in bodies], dtype=np.float64)
        self.b_quat = np.array([b.quaternion for b in bodies], dtype=np.float64)
        self.b_mass = np.array([b.mass for b in bodies], dtype=np.float64)
        inertia = np.array([b.inertia for b in bodies], dtype=np.float64)
        self.b_inv_inertia = np.linalg.inv(inertia)
        # The rolling-torque limiter uses the smallest principal moment: the spin it stops
        # can never be reversed about any axis.
        self.b_i_scalar = np.linalg.eigvalsh(inertia)[:, 0].copy()
        self.b_inv_i_scalar = 1.0 / self.b_i_scalar
        self.b_inv_mass = 1.0 / self.b_mass
        self.b_inv_i_sphere = np.array([0.0 if self.config.sphere_orientation else _lone_sphere_inverse_inertia(b, I)
                                        for b, I in zip(bodies, inertia)])
        rot = np.array([_quat_matrix(q) for q in self.b_quat])
        # Angular momentum L = R I R^T omega, in the world frame.
        self.b_angmom = np.einsum("bij,bjk,blk,bl->bi", rot, inertia, rot, np.array(
            [b.angular_velocity for b in bodies], dtype=np.float64))
        self.b_omega = np.zeros((nb, 3))
        self.b_force = np.zeros((nb, 3))
        self.b_torque = np.zeros((nb, 3))
        self.b_status = np.zeros(nb, dtype=np.int64)
        self.b_bad_value = np.zeros(nb)
        self.body_id = np.arange(nb)  # each stored body's index in `bodies` (sort_bodies, remove_bodies)
        return rot

    def _sphere_arrays(self, bodies, rot):
        """The spheres' state, placed on their bodies."""
        nb = len(bodies)
        counts = np.diff(self.b_sph_start)
        self.s_body = np.repeat(np.arange(nb), counts).astype(INDEX)
        self.s_offset = np.concatenate([b.offsets for b in bodies]).astype(np.float64)
        self.s_radius = np.concatenate([b.radii for b in bodies]).astype(np.float64)
        self.s_material = np.repeat([b.material for b in bodies], counts).astype(INDEX)
        ns = len(self.s_radius)
        self.s_pos = self.b_pos[self.s_body] + np.einsum("sij,sj->si", rot[self.s_body], self.s_offset)
        self.s_vel = np.zeros((ns, 3))
        self.s_force = np.zeros((ns, 3))
        self.s_torque = np.zeros((ns, 3))
        self.s_pos_build = self.s_pos.copy()
        self.s_disp2 = np.zeros(ns)
        self.s_overlap = np.zeros(ns)
        # The near-wall lists (kernels._run_steps): built by the kernel on its first call.
        self.s_pos_wbuild = np.full((ns, 3), np.inf)
        self.s_disp2w = np.full(ns, np.inf)
        self.moved_flags = np.zeros(kernels.MOVED_FLAGS_LENGTH, dtype=np.int64)

    def _wall_and_law_arrays(self):
        """The walls' tables and the contact law's; returns the history width."""
        ns = len(self.s_radius)
        (self.w_type, self.w_geom0, self.w_motion, self.w_mparam, self.w_material) = pack_walls(self.walls)
        self.w_now = self.w_geom0.copy()
        self.w_speed = speed_bounds(self.w_motion, self.w_mparam, self.lo, self.hi)
        self.w_tau_build = np.zeros(len(self.walls))
        self.sw_count = np.zeros(ns, dtype=INDEX)
        self.sw_wall = np.zeros(ns * len(self.walls), dtype=INDEX)
        self.model, self.coef = assemble(self.config.law, self.table)
        width = int(self.model[M_WIDTH])
        self.w_hist = np.zeros((ns * len(self.walls), width))
        # A pair's history seen from its other sphere (sort_bodies swaps i and j): the tangential
        # spring and the rolling spring torque turn over, the normal history (JKR) does not.
        self._swap_sign = np.ones(width)
        for slot, at in (("tangential", M_H_TANGENTIAL), ("rolling", M_H_ROLLING)):
            first = int(self.model[at])
            self._swap_sign[first:first + self.config.law.sub_model(slot).history] = -1.0
        return width

    def _numerics(self, bodies):
        """Time step, skin, cells, the kernel variant and its workspace, body forces, counters."""
        nb, ns = len(bodies), len(self.s_radius)
        particle_materials = sorted(set(int(m) for m in self.s_material))
        self.rayleigh_time_step = min(rayleigh_time_step(float(self.s_radius[self.s_material == m].min()),
                                                         self.materials[m]) for m in particle_materials)
        self.dt = self.configured_time_step = (self.config.time_step if self.config.time_step is not None
                                               else self.config.time_step_fraction * self.rayleigh_time_step)
        self.skin = self.config.skin if self.config.skin is not None else 0.3 * float(self.s_radius.min())
        # A JKR contact acts until its (negative) breaking overlap: the pair list reaches that
        # much further, so no acting pair is missing from it.
        self.reach = self._cohesive_reach()
        self.ncell, self.cell_size = cell_grid(self.lo, self.hi, 2.0 * float(self.s_radius.max()) + self.skin + self.reach)
        self.use_pairs = nb > 1
        self.cell_heads = empty_cells(self.ncell if self.use_pairs else (0,))  # build_pairs' workspace
        parallel = self.config.parallel if self.config.parallel is not None else ns >= 200
        self._kernel = kernels.run_steps_parallel if parallel else kernels.run_steps_serial
        self._parallel = parallel
        # The pair forces' rows cut between the threads, moved by measured time (kernels.balance_rows);
        # sized for the parts at the first call.
        self.row_cut = np.zeros(0, dtype=np.int64)
        self.row_busy = np.zeros((0, kernels.ROW_BUSY_WIDTH), dtype=np.int64)
        # The common law's pair forces go through the vectorised law, a chunk of contacts at a
        # time (contact.common_law_chunk) when every sub-model is declared vectorised
        # (model.SUB_MODELS); False computes them contact by contact, the same bits
        # (tests/test_engine.py compares the two).
        self.chunked_law = self.config.law.vectorised
        self.chunk = np.zeros((0, CHUNK_FIELDS * CHUNK))
        self.chunk_pair = np.zeros((0, CHUNK), dtype=np.int64)
        self.gravity = np.asarray(self.config.body_forces.gravity, dtype=np.float64)
        densities = np.array([self.materials[b.material].density for b in bodies])
        self.b_drag = np.ascontiguousarray(self.config.body_forces.drag_factor(self.b_mass, densities), dtype=np.float64)
        self.time = 0.0
        self.steps = 0
        self.n_rebuilds = 0
        self._failed: str | None = None
        self._entry = None  # the kernel's compiled entry point, after the first call
        self._no_watch = np.zeros(kernels.WATCH_LENGTH)  # the watch argument when none is kept
        # The passes' profile counters (state.Work.wall), filled while `profiling` is set
        # (zbgym.verify.regions sets it).
        self.profiling = False
        self.profile_wall = np.zeros(PROFILE_SLOT, dtype=np.int64)
        self._watch, self._watch_body = None, -1  # run_until_apex's, for a resumed watch
        self._rebuilds_unsorted = 0
        self.sinks: list[tuple[np.ndarray, np.ndarray]] = []  # add_sink's planes
        self._sunk: list[tuple[np.ndarray, np.ndarray, float]] = []  # what they took, until take_sunk
        if self.config.spatial_sort:
            self._take_bodies(self._spatial_order())

    def _pair_arrays(self, width):
        """The pair list and its rows (after the spatial sort, if any)."""
        ns = len(self.s_radius)
        if self.use_pairs:
            self.row_start, self.pair_j = build_pairs(self.s_pos, self.s_radius, self.s_body, self.lo, self.cell_size,
                                                      self.ncell, self.skin + self.reach, self.cell_heads)
        else:
            self.row_start, self.pair_j = np.zeros(ns + 1, dtype=INDEX), np.zeros(0, dtype=INDEX)
        self.pair_hist = np.zeros((len(self.pair_j), width))
        self.pair_reduced = reduced_pairs(self.row_start, self.pair_j, self.s_radius, self.s_body, self.b_mass)
        self.inc_start, self.inc_pair = incidence(self.row_start, self.pair_j)
        self.pair_out = np.zeros((len(self.pair_j), kernels.PAIR_OUT_WIDTH))

    def _mesh_arrays(self, width):
        """The meshes' tables (meshes.pack_meshes), the spheres' contact slots and the
        near-triangle lists; empty arrays of the same kinds without meshes (one kernel)."""
        ns, nm = len(self.s_radius), len(self.meshes)
        if nm and self.model[M_NORMAL] == NORMAL_JKR:
            raise ValueError("mesh walls do not take the JKR (adhesion) law yet: use analytic walls, or a card "
                             "without adhesion")
        for m in self.meshes:
            lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
            if np.any(hi < self.lo) or np.any(lo > self.hi):
                raise ValueError(f"mesh {m.name!r} lies outside the domain {self.lo.tolist()}..{self.hi.tolist()} m "
                                 f"(its box {lo.tolist()}..{hi.tolist()} m): check its units and placement")
        t = pack_meshes(self.meshes)
        n = ns if nm else 0
        t.update(tri=t["tri0"].copy(), ref=t["ref0"].copy(), speed=mesh_speed_bounds(self.meshes, t["mparam"]),
                 tau_build=np.zeros(nm), pose=_unplaced(nm),
                 near_start=np.zeros(n + 1, dtype=np.int64), near=np.zeros(0, dtype=np.int64),
                 near_spheres=np.zeros(0, dtype=np.int64),
                 near_built_at=np.full((n, 3), np.inf),
                 slot_mesh=np.full((n, MESH_SLOTS), -1, dtype=np.int64), slot_point=np.zeros((n, MESH_SLOTS, 3)),
                 slot_hist=np.zeros((n * MESH_SLOTS, width)), cand_count=np.zeros(n, dtype=np.int64),
                 cand_tri=np.zeros((n, MESH_SLOTS), dtype=np.int64), cand_geom=np.zeros((n, MESH_SLOTS, CAND_GEOM)),
                 cand_slot=np.zeros((n, MESH_SLOTS), dtype=np.int64), cand_load=np.zeros((n, MESH_SLOTS, LOAD_WIDTH)),
                 load=np.zeros((nm, LOAD_WIDTH)), impulse=np.zeros((nm, 6)), work=np.zeros(nm))
        self._mesh = t
        self._mesh_bins = None  # bin_triangles' tables, made at the first list build (_new_mesh_lists)
        if nm:
            self._new_mesh_lists()

    def _new_mesh_lists(self):
        """Each sphere's near triangles (within its radius plus the skin) at the meshes' poses now.
        The fixed meshes' triangles are binned once on the pair search's grid; each moving mesh's
        once, at time 0, on a grid of its own, where a sphere is looked up at its place in the
        mesh's frame (a rigid mesh's triangles never move in it)."""
        t = self._mesh
        cell, inflate = self.cell_size, float(self.s_radius.max()) + self.skin
        if self._mesh_bins is None:
            moving = (t["motion"] != 0)[t["tri_mesh"]]
            fixed = bin_triangles(t["tri0"], ~moving, self.lo, cell, np.asarray(self.ncell, dtype=np.int64), inflate)
            mids = np.flatnonzero(t["motion"] != 0).astype(np.int64)
            keys, tris, starts, los, ncells = [], [], [0], [], []
            for m in mids:
                chosen = t["tri_mesh"] == m
                corners = t["tri0"][chosen].reshape(-1, 3)
                lo = corners.min(axis=0) - inflate - cell
                n = np.maximum(1, np.ceil((corners.max(axis=0) + inflate + cell - lo) / cell)).astype(np.int64)
                k, tr = bin_triangles(t["tri0"], chosen, lo, cell, n, inflate)
                keys.append(k)
                tris.append(tr)
                starts.append(starts[-1] + len(k))
                los.append(lo)
                ncells.append(n)
            cat = (lambda parts: np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64))
            self._mesh_bins = fixed + (cat(keys), cat(tris), np.array(starts, dtype=np.int64),
                                       np.array(los, dtype=np.float64).reshape(-1, 3),
                                       np.array(ncells, dtype=np.int64).reshape(-1, 3), mids)
        keys, tris, mkeys, mtris, mstart, mlo, mncell, mids = self._mesh_bins
        # A sphere's row holds while it has moved less than the whole skin since the row was
        # built and no mesh has moved (a triangle left out lay a skin beyond its reach). The
        # pair list is built anew before any sphere moves half the skin from here, so a row
        # built less than half the skin ago holds until then: only the others are searched.
        # In a discharge those are the stream and the granules at the orifice, a tenth of
        # the fill (all of them cost 3.9 of a rebuild's 6.3 ms in scripts/bench_scene.py).
        travel = np.array([wall_travel(self.time, k, t["motion"], t["mparam"]) for k in range(len(self.meshes))])
        if np.any(travel != t["tau_build"]):
            redo = np.ones(len(self.s_radius), dtype=np.bool_)
        else:
            redo = ((self.s_pos - t["near_built_at"]) ** 2).sum(axis=1) > (0.5 * self.skin) ** 2
        t["near_start"], t["near"] = near_triangles(self.s_pos, self.s_radius, self.skin, t["tri"], t["tri0"], keys, tris,
                                                    self.lo, cell, np.asarray(self.ncell, dtype=np.int64), mkeys, mtris,
                                                    mstart, mlo, mncell, mids, t["pose"], t["mparam"], t["motion"], redo,
                                                    t["near_start"], t["near"])
        t["near_built_at"][redo] = self.s_pos[redo]
        t["near_spheres"] = _near_spheres(t)
        t["tau_build"][:] = travel

    def mesh_load(self, k: int) -> dict:
        """Mesh k's load at the last step: force on it (N) and torque about its torque point (N m),
        the power it puts into the granules (W); and since the start, the impulse (N s), angular
        impulse (N m s) and work (J): averages over an interval are their differences over the
        interval's length."""
        if not 0 <= k < len(self.meshes):
            raise ValueError(f"mesh {k} is not one of 0..{len(self.meshes) - 1}")
        t = self._mesh
        return {"force": t["load"][k, 0:3].copy(), "torque": t["load"][k, 3:6].copy(), "power": float(t["load"][k, 6]),
                "impulse": t["impulse"][k, 0:3].copy(), "angular_impulse": t["impulse"][k, 3:6].copy(),
                "work": float(t["work"][k]), "torque_point": t["ref"][k].copy()}

    def mesh_triangles(self, k: int) -> np.ndarray:
        """Mesh k's triangles where they are now, (m, 3, 3)."""
        t = self._mesh
        return t["tri"][t["tri_mesh"] == k].reshape(-1, 3, 3).copy()

    def _cohesive_reach(self) -> float:
        if self.model[M_NORMAL] != NORMAL_JKR:
            return 0.0
        gamma, e_star = self.table.work_of_adhesion, self.table.e_star
        pairs = [(a, b) for a in range(len(self.materials)) for b in range(len(self.materials))
                 if self.table.defined[a, b] and gamma[a, b] > 0]
        r_max = float(self.s_radius.max())  # R* of two such spheres is r_max / 2 < r_max
        return max([-jkr_separation_overlap(gamma[a, b], r_max, e_star[a, b]) for a, b in pairs], default=0.0)

    def _check_interactions(self, bodies):
        used = sorted(set(b.material for b in bodies))
        for m in used:
            if not 0 <= m < len(self.materials):
                raise ValueError(f"body material id {m} is not one of 0..{len(self.materials) - 1}")
        pairs = {(a, b) for a in used for b in used} | {(a, w.material) for a in used for w in self.walls + self.meshes}
        for a, b in sorted(pairs):
            if not self.table.defined[a, b]:
                raise ValueError(f"no Interaction given for materials {self.materials[a].name!r} "
                                 f"and {self.materials[b].name!r}")

    # -- running -------------------------------------------------------------------------
    def _rebuild(self, watching: bool = False):
        """A new pair list (every config.spatial_sort-th one with the bodies sorted first; not
        while a watch follows a body by its index), the sinks' bodies taken out first."""
        if self.sinks and not watching:
            gone = self._sunk_mask()
            if gone.any():
                self._log_sunk(gone)
                self._take_pairs(self._take_bodies(np.flatnonzero(~gone)), rebuilt=True)
                self.use_pairs = self.n_bodies > 1
        if self.config.spatial_sort and not watching:
            self._rebuilds_unsorted += 1
            if self._rebuilds_unsorted >= self.config.spatial_sort:
                self._take_pairs(self._take_bodies(self._spatial_order()), rebuilt=True)
                self._rebuilds_unsorted = 0
        self._new_pair_list()

    def _new_pair_list(self):
        if self.meshes:
            self._new_mesh_lists()
        if not self.use_pairs:  # a lone granule among meshes: only its near-triangle list
            ns, width = len(self.s_radius), self.pair_hist.shape[1]
            self.row_start, self.pair_j = np.zeros(ns + 1, dtype=INDEX), np.zeros(0, dtype=INDEX)
            self.pair_hist, self.pair_reduced = np.zeros((0, width)), np.zeros((0, 2))
            self.inc_start, self.inc_pair = incidence(self.row_start, self.pair_j)
            self.pair_out = np.zeros((0, kernels.PAIR_OUT_WIDTH))
            self.s_pos_build[:] = self.s_pos
            self.n_rebuilds += 1
            return
        new_start, new_j = build_pairs(self.s_pos, self.s_radius, self.s_body, self.lo, self.cell_size,
                                       self.ncell, self.skin + self.reach, self.cell_heads)
        self.pair_hist = transfer_history(self.row_start, self.pair_j, self.pair_hist, new_start, new_j)
        self.row_start, self.pair_j = new_start, new_j
        self.pair_reduced = reduced_pairs(self.row_start, self.pair_j, self.s_radius, self.s_body, self.b_mass)
        self.inc_start, self.inc_pair = incidence(self.row_start, self.pair_j)
        self.pair_out = np.zeros((len(self.pair_j), kernels.PAIR_OUT_WIDTH))
        self.s_pos_build[:] = self.s_pos
        self.n_rebuilds += 1

    def _call(self, n_steps: int, mode: int = 0, watch_body: int = -1, watch=None) -> bool:
        """Run; True when a watch stopped the call (kernels.WATCHED)."""
        if self._failed:
            raise SimulationError(f"this simulation already failed: {self._failed}")
        while True:
            status, done, bad_body, bad_value = self._kernel_call(n_steps, mode, watch_body, watch)
            n_steps -= done
            if status != kernels.REBUILD:
                break
            self._rebuild(watching=watch_body >= 0)
            mode = kernels.RESUME
        if status == kernels.WATCHED:
            return True
        if status != kernels.OK:
            self._failed = self._explain(status, bad_body, bad_value)
            raise SimulationError(self._failed)
        return False

    def _parts(self) -> int:
        """Into how many parts the pair forces' rows are cut: one per thread in use."""
        return numba.get_num_threads() if self._parallel else 1

    def _records(self, parts, watch_body=-1, watch=None) -> tuple:
        """The kernel's grouped state (state.Bodies, ... Settings) from this simulation's arrays."""
        bodies = Bodies(*(getattr(self, "b_" + f) for f in Bodies._fields))
        spheres = Spheres(*(getattr(self, "s_" + f) for f in Spheres._fields))
        pairs = Pairs(self.row_start, self.pair_j, self.pair_reduced, self.pair_hist, self.inc_start, self.inc_pair,
                      self.pair_out)
        walls = Walls(self.w_type, self.w_geom0, self.w_motion, self.w_mparam, self.w_material, self.w_now, self.w_hist,
                      self.w_speed, self.w_tau_build, self.sw_count, self.sw_wall)
        meshes = Meshes(*(self._mesh[f] for f in Meshes._fields))
        work = Work(self.moved_flags, self.chunk, self.chunk_pair, self.row_cut, self.row_busy,
                    self._no_watch if watch is None else watch, self.profile_wall)
        settings = Settings(self.dt, self.gravity, self.lo, self.hi, self.skin, self.reach, self.use_pairs,
                            float(self.config.max_overlap_fraction), self.chunked_law, parts, watch_body,
                            self.profiling)
        return bodies, spheres, pairs, walls, meshes, Law(self.model, self.coef), work, settings

    def _kernel_call(self, n_steps, mode, watch_body=-1, watch=None):
        parts = self._parts()
        if parts > self.row_busy.shape[0]:  # the kernel cuts evenly at once (the last entry: -1 parts)
            self.row_cut = np.full(parts + 2, -1, dtype=np.int64)
            self.row_busy = np.zeros((parts, kernels.ROW_BUSY_WIDTH), dtype=np.int64)
            # Each part's chunk of contacts for the vectorised law (contact.common_law_chunk).
            self.chunk = np.zeros((parts, CHUNK_FIELDS * CHUNK))
            self.chunk_pair = np.zeros((parts, CHUNK), dtype=np.int64)
        args = (n_steps, mode, self.time) + self._records(parts, watch_body, watch)
        if self._entry is None:
            key = (self._kernel.py_func.__name__, _argument_types(args))
            self._entry = _ENTRIES.get(key)
        if self._entry is None:
            with warnings.catch_warnings():  # the call that may compile (kernels.NOTHING_PARALLEL)
                warnings.filterwarnings("ignore", message=kernels.NOTHING_PARALLEL, category=NumbaPerformanceWarning)
                status, done, bad_body, bad_value, self.time = self._kernel(*args)
            # From now on the compiled entry point of exactly these argument types: it skips
            # the dispatcher's type resolution of the 60 arguments (about 10 us a call, a fifth
            # of a roll evaluation). The types cannot change: every array the simulation
            # replaces (rebuilds, removals) is made with the same dtype and C layout.
            compiled = self._kernel.overloads.get(tuple(numba.typeof(a) for a in args))
            self._entry = compiled.entry_point if compiled is not None else self._kernel
            if compiled is not None:
                _ENTRIES[key] = self._entry
        else:
            status, done, bad_body, bad_value, self.time = self._entry(*args)
        self.steps += done
        return status, done, bad_body, bad_value

    def run(self, n_steps: int):
        """Advance n_steps time steps in one compiled call."""
        if n_steps < 0:
            raise ValueError("n_steps must be >= 0")
        if n_steps:
            self._call(int(n_steps))
            self._notify()

    def run_until_apex(self, body: int, fall: float, max_steps: int, resume: bool = False) -> float | None:
        """Step on, at most max_steps, until body's lowest point dips below zero height (the
        floor) or its centre, moving down, has fallen `fall` below the highest it reached; one
        compiled call, the state looked at after every step (kernels.WATCH_*). Returns the
        highest the lowest point reached at a step's end since the watch began, or None if
        the limit came first (then `resume=True` goes on with the same watch). With `fall`
        the body's bounding radius nothing higher can follow once it stops: its lowest point
        never lies above its centre, and at the centre's apex at most that radius below it.
        The same steps, bit for bit, as one call per step."""
        self._check_body(body)
        watch = self._watch
        if not resume or watch is None or self._watch_body != body:
            lo, hi = self.b_sph_start[body], self.b_sph_start[body + 1]
            watch = np.zeros(kernels.WATCH_LENGTH)
            watch[kernels.WATCH_FLOOR] = 0.0
            watch[kernels.WATCH_FALL] = fall
            watch[kernels.WATCH_LOWEST] = float(np.min(self.s_pos[lo:hi, 2] - self.s_radius[lo:hi]))
            watch[kernels.WATCH_CENTRE] = float(self.b_pos[body, 2])
            self._watch, self._watch_body = watch, body
        stopped = self._call(int(max_steps), watch_body=int(body), watch=watch)
        self._notify()
        return float(watch[kernels.WATCH_LOWEST]) if stopped else None

    def run_until_rest(self, body: int, reach: float, speed: float, rest_time: float, period: int,
                       time_limit: float) -> float | None:
        """Step on, looking at `body` every `period` steps, until at every look for
        `rest_time` its speed and its spin times `reach` have stayed below `speed`; returns the
        time of the first of those looks. Returns None once a look at or after `time_limit`
        (simulated seconds) finds it not at rest. Compiled calls with the look inside
        (kernels.WATCH_REST): the same steps, bit for bit, as `run(period)` and a look in
        Python, for a few percent of the steps' cost instead of about 10 us a look."""
        self._check_body(body)
        if period < 1 or reach <= 0.0 or speed <= 0.0 or rest_time < 0.0 or not math.isfinite(time_limit):
            raise ValueError("run_until_rest needs period >= 1, reach > 0, speed > 0, rest_time >= 0 "
                             "and a finite time_limit")
        watch = np.zeros(kernels.WATCH_LENGTH)
        watch[kernels.WATCH_KIND] = kernels.WATCH_REST
        watch[kernels.WATCH_PERIOD] = period
        watch[kernels.WATCH_SPEED] = speed
        watch[kernels.WATCH_REACH] = reach
        watch[kernels.WATCH_REST_TIME] = rest_time
        watch[kernels.WATCH_STILL_SINCE] = -np.inf
        watch[kernels.WATCH_TIME_LIMIT] = time_limit
        self._watch, self._watch_body = None, -1  # not a watch run_until_apex may resume
        # One call, with enough steps for the time limit's look (more only if the rounding of
        # the time left it short); while a recording observes, a call per look, as run(period).
        steps = period if _OBSERVERS else int(max(0.0, time_limit - self.time) / self.dt) + 2 * period + 1
        while True:
            stopped = self._call(steps, watch_body=int(body), watch=watch)
            self._notify()
            if stopped:
                break
            steps = period
        if watch[kernels.WATCH_OUTCOME] == kernels.WATCH_TIME_UP:
            return None
        return float(watch[kernels.WATCH_STILL_SINCE])

    def _notify(self):
        """The observers (observe) after a compiled call."""
        for observer in _OBSERVERS:
            observer(self)

    def _check_body(self, body):
        # The kernel indexes the watched body unchecked: a bad index would read other memory.
        if not 0 <= body < self.n_bodies:
            raise ValueError(f"body {body} is not one of 0..{self.n_bodies - 1}")

    def use_time_step(self, dt: float):
        """Step at dt seconds from the next call on. A call ends on a whole step (positions,
        velocities and forces of one instant), so the steps before and after form velocity
        Verlet with a variable step: exact under a constant force, second order otherwise."""
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"the time step must be a positive number of seconds, got {dt}")
        self.dt = dt

    def impact_time_step(self) -> float | None:
        """The step through a bench's impacts (EngineConfig.impact_time_step_fraction of the
        Rayleigh step), or None where it is not finer than the configured step."""
        fraction = self.config.impact_time_step_fraction
        if fraction is None:
            return None
        dt = fraction * self.rayleigh_time_step
        return dt if dt < self.configured_time_step else None

    def run_for(self, seconds: float):
        self.run(int(round(seconds / self.dt)))

    def _explain(self, status, body, value) -> str:
        where = f"body {body} at t = {self.time:.6g} s (dt = {self.dt:.3g} s, " \
                f"{self.dt / self.rayleigh_time_step:.0%} of the Rayleigh step {self.rayleigh_time_step:.3g} s)"
        if status == kernels.NON_FINITE:
            return (f"non-finite position, velocity or force on {where}: the time step is too large for "
                    f"the contact stiffness, or a parameter is invalid")
        if status == kernels.MESH_CROWDED:
            return (f"a sphere of {where} touches {int(value)} mesh triangles at once, more than its "
                    f"{MESH_SLOTS} contact slots: spheres generated overlapping a mesh, or a mesh with many "
                    f"triangles meeting at a point closer together than a granule")
        if status == kernels.LEFT_DOMAIN:
            return (f"a sphere of {where} left the domain {self.lo.tolist()}..{self.hi.tolist()} m "
                    f"(coordinate {value:.4g} m): a blow-up (time step too large, or spheres generated "
                    f"overlapping and flung apart), or a domain too small for the test")
        return (f"overlap of {value:.0%} of the radius on {where} exceeds the limit "
                f"{self.config.max_overlap_fraction:.0%}: the time step is too large, the impact too fast for "
                f"this stiffness, or spheres were generated overlapping")

    def set_body_velocity(self, b, velocity, angular_velocity=None):
        """Give body b a new velocity (and angular velocity), e.g. to launch a settled granule.
        b may also be an index array or a slice, with one row of velocity per body (or one
        row for all): the forces are then recomputed once, not once per body."""
        idx = np.atleast_1d(np.arange(self.n_bodies)[b])
        self.b_vel[idx] = np.broadcast_to(np.asarray(velocity, dtype=np.float64), (len(idx), 3))
        if angular_velocity is not None:
            spins = np.broadcast_to(np.asarray(angular_velocity, dtype=np.float64), (len(idx), 3))
            for body, w in zip(idx, spins):
                R = _quat_matrix(self.b_quat[body])
                inertia = np.linalg.inv(self.b_inv_inertia[body])
                self.b_angmom[body] = R @ inertia @ R.T @ w
                self.b_omega[body] = w
        self._call(0, kernels.PRIME)  # forces (damping, friction) follow the new velocities

    def remove_bodies(self, remove) -> int:
        """Take bodies out of the simulation (e.g. granules that fell off the sheet). `remove`
        is a boolean mask over bodies or a list of indices. The others keep their order (and
        body_id) and the contact history of their pairs; returns the number removed."""
        mask = np.zeros(self.n_bodies, dtype=bool)
        mask[np.asarray(remove)] = True
        if not mask.any():
            return 0
        if mask.all():
            raise ValueError("cannot remove every body")
        self._take_pairs(self._take_bodies(np.flatnonzero(~mask)), rebuilt=bool(self.meshes))
        self.use_pairs = self.n_bodies > 1
        if self.meshes:  # the near-triangle lists anew, and the pair list with them (_new_mesh_lists)
            self._new_pair_list()
        else:
            self.inc_start, self.inc_pair = incidence(self.row_start, self.pair_j)
        self._call(0, kernels.PRIME)
        return int(mask.sum())

    def add_sink(self, point, normal):
        """A plane that takes out the bodies whose centre lies past it (against `normal`): an
        outlet. They leave at the engine's next list build, which a body in motion brings within
        half the skin of its travel, so they cost no list build of their own (each removal
        between builds costs a whole one: remove_bodies); `sink_now` takes them at once.
        `take_sunk` says which left and when. One body always stays."""
        n = np.asarray(normal, dtype=np.float64)
        if n.shape != (3,) or not np.isfinite(n).all() or np.linalg.norm(n) == 0:
            raise ValueError(f"a sink's normal must be a non-zero 3-vector, got {normal!r}")
        self.sinks.append((np.asarray(point, dtype=np.float64).reshape(3), n / np.linalg.norm(n)))

    def sink_now(self) -> int:
        """Take out now every body past a sink (a list build); returns how many left."""
        gone = self._sunk_mask()
        if not gone.any():
            return 0
        self._log_sunk(gone)
        return self.remove_bodies(gone)

    def take_sunk(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bodies the sinks took since the last call: their body ids, masses and the times
        they left (s)."""
        log, self._sunk = self._sunk, []
        if not log:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
        return (np.concatenate([a for a, _, _ in log]), np.concatenate([m for _, m, _ in log]),
                np.concatenate([np.full(len(a), t) for a, _, t in log]))

    def _sunk_mask(self) -> np.ndarray:
        gone = np.zeros(self.n_bodies, dtype=bool)
        for point, normal in self.sinks:
            gone |= (self.b_pos - point) @ normal < 0
        if gone.all():  # the engine keeps one body: the one least far past the first sink
            point, normal = self.sinks[0]
            gone[np.argmax((self.b_pos - point) @ normal)] = False
        return gone

    def _log_sunk(self, gone):
        self._sunk.append((self.body_id[gone].copy(), self.b_mass[gone].copy(), self.time))

    def add_bodies(self, bodies: list[Body]) -> np.ndarray:
        """Put new bodies into the running simulation (an inlet's granules); returns their indices.
        They keep the time step: a sphere smaller than the smallest the step was chosen for, or
        of a material without its interactions, is refused. The lists are built anew (contact
        history carried over) and the forces recomputed."""
        if not bodies:
            return np.zeros(0, dtype=np.int64)
        self._check_interactions(bodies)
        r_min = float(self.s_radius.min())
        if min(float(np.min(b.radii)) for b in bodies) < r_min * (1 - 1e-12):
            raise ValueError(f"a new body has a sphere smaller than the smallest radius {r_min:.4g} m the time step "
                             f"was chosen for")
        new = Simulation.__new__(Simulation)
        new.config = self.config
        new._sphere_arrays(bodies, new._body_arrays(bodies))
        densities = np.array([self.materials[b.material].density for b in bodies])
        new.b_drag = np.ascontiguousarray(self.config.body_forces.drag_factor(new.b_mass, densities), dtype=np.float64)
        nb0, ns0, nw = self.n_bodies, len(self.s_radius), len(self.walls)
        new.body_id = new.body_id + int(self.body_id.max()) + 1
        new.s_body = (new.s_body + nb0).astype(INDEX)
        new.sw_count = np.zeros(len(new.s_radius), dtype=INDEX)
        for name in self._BODY_ARRAYS:
            setattr(self, name, np.ascontiguousarray(np.concatenate([getattr(self, name), getattr(new, name)])))
        for name in self._SPHERE_ARRAYS:
            setattr(self, name, np.ascontiguousarray(np.concatenate([getattr(self, name), getattr(new, name)])))
        self.s_body = np.ascontiguousarray(np.concatenate([self.s_body, new.s_body]))
        self.b_sph_start = np.concatenate([self.b_sph_start[:-1], new.b_sph_start + ns0]).astype(INDEX)
        n_new = len(new.s_radius)
        width = self.w_hist.shape[1]
        self.w_hist = np.ascontiguousarray(np.concatenate([self.w_hist, np.zeros((n_new * nw, width))]))
        self.sw_wall = np.ascontiguousarray(np.concatenate([self.sw_wall, np.zeros(n_new * nw, dtype=INDEX)]))
        self.s_pos_wbuild[:] = np.inf  # every near-wall list rebuilt at the next step
        if self.meshes:
            t = self._mesh
            grow = {"slot_mesh": -1, "slot_point": 0.0, "cand_count": 0, "cand_tri": 0, "cand_geom": 0.0,
                    "cand_slot": 0, "cand_load": 0.0}
            for name, fill in grow.items():
                extra = np.full((n_new,) + t[name].shape[1:], fill, dtype=t[name].dtype)
                t[name] = np.ascontiguousarray(np.concatenate([t[name], extra]))
            t["slot_hist"] = np.ascontiguousarray(np.concatenate([t["slot_hist"], np.zeros((n_new * MESH_SLOTS, width))]))
            t["near_start"] = np.concatenate([t["near_start"], np.full(n_new, t["near_start"][-1])])  # empty rows,
            t["near_built_at"] = np.concatenate([t["near_built_at"], np.full((n_new, 3), np.inf)])  # searched next
        self.use_pairs = self.n_bodies > 1
        if self.use_pairs and len(self.cell_heads) != int(np.prod(self.ncell)):
            self.cell_heads = empty_cells(self.ncell)  # it had no pairs until now
        self._new_pair_list()
        self._call(0, kernels.PRIME)
        return np.arange(nb0, self.n_bodies)

    def sort_bodies(self) -> np.ndarray:
        """Store the bodies along a Morton curve of their positions (cells of the pair search's
        size), so that neighbours in space are neighbours in memory; EngineConfig.spatial_sort
        does this at pair-list rebuilds. Returns the order: the earlier index of each body now
        stored at 0, 1, ... (body_id follows it too)."""
        order = self._spatial_order()
        self.reorder_bodies(order)
        self._rebuilds_unsorted = 0
        return order

    def reorder_bodies(self, order):
        """Store the bodies in `order` (a permutation of the body indices: the earlier index of
        the body to store at 0, 1, ...). Contact history, wall history and forces go with their
        bodies, and the pair list is built anew."""
        order = np.asarray(order)
        if order.shape != (self.n_bodies,) or not np.array_equal(np.sort(order), np.arange(self.n_bodies)):
            raise ValueError(f"order must be a permutation of the {self.n_bodies} body indices 0..{self.n_bodies - 1}")
        self._take_pairs(self._take_bodies(order), rebuilt=True)
        self._new_pair_list()
        self._call(0, kernels.PRIME)  # the forces of the new pair rows, as after remove_bodies

    _BODY_ARRAYS = ("b_pos", "b_vel", "b_quat", "b_angmom", "b_omega", "b_mass", "b_inv_inertia", "b_inv_mass",
                    "b_i_scalar", "b_inv_i_scalar", "b_inv_i_sphere", "b_force", "b_torque", "b_status",
                    "b_bad_value", "b_drag", "body_id")
    _SPHERE_ARRAYS = ("s_offset", "s_radius", "s_material", "s_pos", "s_vel", "s_force", "s_torque",
                      "s_pos_build", "s_disp2", "s_overlap", "s_pos_wbuild", "s_disp2w", "sw_count")

    def _spatial_order(self) -> np.ndarray:
        return morton_order(self.b_pos, self.lo, self.cell_size)

    def _take_bodies(self, order) -> np.ndarray:
        """Keep the bodies `order` (indices, each once) in that order, with their spheres, wall
        histories and near-wall lists. Returns each earlier sphere's new index (-1: gone), for
        _take_pairs."""
        order = np.asarray(order, dtype=np.int64)
        ns_old, nw = len(self.s_radius), len(self.walls)
        counts = np.diff(self.b_sph_start)[order]
        new_start = np.concatenate([[0], np.cumsum(counts)]).astype(INDEX)
        sphere_order = np.repeat(self.b_sph_start[order] - new_start[:-1], counts) + np.arange(new_start[-1])
        body_index = np.full(self.n_bodies, -1, dtype=INDEX)
        body_index[order] = np.arange(len(order))
        self.s_body = np.take(body_index, np.take(self.s_body, sphere_order))
        self.b_sph_start = new_start
        # np.take, not a[order]: 3.7x as fast on these row gathers (the same copies), and a
        # removal at every list build of a discharge pays it (Simulation.add_sink).
        for name in self._BODY_ARRAYS:
            setattr(self, name, np.take(getattr(self, name), order, axis=0))
        for name in self._SPHERE_ARRAYS:
            setattr(self, name, np.take(getattr(self, name), sphere_order, axis=0))
        width = self.w_hist.shape[1]
        self.w_hist = np.take(self.w_hist.reshape(ns_old, nw, width), sphere_order, axis=0).reshape(-1, width)
        self.sw_wall = np.take(self.sw_wall.reshape(ns_old, nw), sphere_order, axis=0).reshape(-1)
        if self.meshes and self._mesh is not None:
            t = self._mesh
            for name in ("slot_mesh", "slot_point", "cand_count"):
                t[name] = np.take(t[name], sphere_order, axis=0)
            # The step's own scratch (mesh_contacts writes a sphere's rows before anything reads
            # them, and skips only a sphere whose cand_count is 0): cut to size, not carried (it
            # was half of a removal's time in the 10 000-granule discharge).
            for name in ("cand_tri", "cand_geom", "cand_slot", "cand_load"):
                t[name] = t[name][:len(sphere_order)]
            t["slot_hist"] = np.take(t["slot_hist"].reshape(ns_old, MESH_SLOTS, width), sphere_order,
                                     axis=0).reshape(-1, width)
            t["near_start"], t["near"] = take_rows(t["near_start"], t["near"], sphere_order.astype(np.int64))
            t["near_built_at"] = np.take(t["near_built_at"], sphere_order, axis=0)
            t["near_spheres"] = _near_spheres(t)
        sphere_index = np.full(ns_old, -1, dtype=INDEX)
        sphere_index[sphere_order] = np.arange(len(sphere_order))
        return sphere_index

    def _take_pairs(self, sphere_index, rebuilt: bool = False):
        """The pair list renumbered after _take_bodies: pairs of removed spheres dropped, a pair
        whose spheres changed order swapped (i < j) with its history seen from the other side,
        rows in the new order. Within a row the pairs keep their order, so a removal that
        keeps the order changes no sum, and its pair rows (R* and m*, forces) stay valid. A
        reorder swaps pairs, whose force rows are then one-sided: it is always followed by a new
        pair list (_new_pair_list: history carried over, every pair row and the incidence lists
        built afresh), so neither the rows nor the incidence lists are mended here. With
        `rebuilt` a new pair list follows: only the history is carried (the rows are made anew)."""
        pair_i = np.repeat(np.arange(len(self.row_start) - 1), np.diff(self.row_start))
        a, b = sphere_index[pair_i], sphere_index[self.pair_j]
        kept = (a >= 0) & (b >= 0)
        kept = np.flatnonzero(kept)
        a, b = a[kept], b[kept]
        hist = np.take(self.pair_hist, kept, axis=0)
        swap = a > b
        if swap.any():
            a, b = np.where(swap, b, a), np.where(swap, a, b)
            hist[swap] *= self._swap_sign
        rows = np.argsort(a, kind="stable")
        self.pair_j = np.ascontiguousarray(b[rows])
        self.row_start = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=len(self.s_radius)))]).astype(INDEX)
        self.pair_hist = np.take(hist, rows, axis=0)
        if not rebuilt:
            self.pair_reduced = np.take(self.pair_reduced, kept[rows], axis=0)
            self.pair_out = np.take(self.pair_out, kept[rows], axis=0)

    def _motion_row(self, k: int):
        """Wall k (in the order given, meshes included)'s motion parameters."""
        if not 0 <= k < len(self._wall_slot):
            raise ValueError(f"wall {k} is not one of 0..{len(self._wall_slot) - 1}")
        is_mesh, at = self._wall_slot[k]
        return self._mesh["mparam"][at] if is_mesh else self.w_mparam[at]

    def start_wall(self, k: int, duration: float | None = None):
        """Start wall k's prescribed motion now (build it with t_start = math.inf to wait), for
        `duration` seconds if given (a slide gate pulled clear); k counts the walls as given,
        meshes included."""
        row = self._motion_row(k)
        row[6] = self.time
        row[7] = max(row[7], self.time) if duration is None else self.time + float(duration)
        self.s_pos_wbuild[:] = np.inf  # the near-wall lists are rebuilt at the next step

    def stop_wall(self, k: int):
        """End wall k's prescribed motion now: it stays where it is."""
        row = self._motion_row(k)
        row[7] = min(row[7], self.time)
        self.s_pos_wbuild[:] = np.inf

    # -- observing -----------------------------------------------------------------------
    @property
    def n_bodies(self) -> int:
        return len(self.b_mass)

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy of all bodies (J)."""
        return float(0.5 * np.sum(self.b_mass * np.sum(self.b_vel**2, axis=1))
                     + 0.5 * np.sum(self.b_omega * self.b_angmom))

    def mean_contacts(self) -> float:
        """Particle-particle coordination number: 2 x (touching sphere pairs) / bodies."""
        return 2.0 * float(np.count_nonzero(self.pair_out[:, 9] > 0.0)) / self.n_bodies

    def wall_pose(self, k: int) -> np.ndarray:
        """Current geometry row of wall k (layout of walls.pack)."""
        return self.w_now[k].copy()


def _near_spheres(t) -> np.ndarray:
    """The spheres the mesh pass visits, in index order: those with a near triangle or a contact
    at the last step (the others have nothing to do). Its threads share these, not all spheres:
    stored along a Morton curve, the hopper's floor lies in the first half of the indices, and
    one thread had most of the work."""
    return np.flatnonzero((np.diff(t["near_start"]) > 0) | (t["cand_count"] > 0)).astype(np.int64)


def _unplaced(nm: int) -> np.ndarray:
    """The meshes' poses before the first step: none placed yet (travel NaN), at time 0's pose."""
    pose = np.zeros((nm, POSE_WIDTH))
    pose[:, 3] = 1.0
    pose[:, 5] = np.nan
    return pose


def _lone_sphere_inverse_inertia(body, inertia) -> float:
    """1/I for a body that is one sphere at its centre with an isotropic inertia tensor (the
    kernel's fast path), else 0."""
    iso = inertia[0, 0]
    if (len(body.radii) == 1 and not np.any(np.asarray(body.offsets, dtype=np.float64))
            and np.array_equal(inertia, iso * np.eye(3)) and iso > 0.0):
        return 1.0 / iso
    return 0.0


def _quat_matrix(q):
    return np.array(kernels.quat_to_matrix.py_func(np.asarray(q, dtype=np.float64).reshape(1, 4), 0)).reshape(3, 3)
