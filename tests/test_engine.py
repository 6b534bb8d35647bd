"""Engine mechanics: clump mass properties, walls, neighbour list and contact history,
determinism, blow-up detection."""
import math

import numpy as np
import pytest

from zbgym.dem import (ContactLaw, Cylinder, EngineConfig, Interaction, Material, Plane, Rectangle, Rotation,
                       Simulation, SimulationError, Translation, make_clump, make_sphere, union_mass_properties)
from zbgym.dem import contact as C
from zbgym.dem.model import DAMPING_RESTITUTION, NORMAL_HERTZ, ROLLING_A, ROLLING_NONE
from zbgym.dem.neighbors import build_pairs, cell_grid, empty_cells, transfer_history
from zbgym.dem.scenes import bed_lattice, bed_simulation
from zbgym.study import GRANULE, SILICONE

from .helpers import R, engine_config, sphere_on_plane

RHO = GRANULE.density


def test_single_sphere_inertia():
    m, com, inertia = union_mass_properties([(0.1, 0.2, 0.3)], [R], RHO)
    m0 = RHO * 4 / 3 * math.pi * R**3
    assert m == pytest.approx(m0, rel=1e-12)
    np.testing.assert_allclose(com, (0.1, 0.2, 0.3))
    np.testing.assert_allclose(inertia, 0.4 * m0 * R**2 * np.eye(3), rtol=1e-12, atol=0)


def test_two_touching_spheres_inertia():
    m, com, inertia = union_mass_properties([(0, 0, 0), (2 * R, 0, 0)], [R, R], RHO)
    m0 = RHO * 4 / 3 * math.pi * R**3
    assert m == pytest.approx(2 * m0)
    np.testing.assert_allclose(com, (R, 0, 0), atol=1e-15)
    axial = 2 * 0.4 * m0 * R**2
    transverse = 2 * (0.4 * m0 * R**2 + m0 * R**2)
    np.testing.assert_allclose(inertia, np.diag([axial, transverse, transverse]), rtol=1e-12, atol=1e-20)


def test_overlapping_spheres_count_shared_volume_once():
    # Two spheres with centres R apart: the union is 2 V - lens, lens = pi (4R + d)(2R - d)^2 / 12.
    d = R
    m, com, inertia = union_mass_properties([(0, 0, 0), (d, 0, 0)], [R, R], RHO)
    lens = math.pi * (4 * R + d) * (2 * R - d) ** 2 / 12
    assert m == pytest.approx(RHO * (2 * 4 / 3 * math.pi * R**3 - lens), rel=5e-3)
    np.testing.assert_allclose(com, (d / 2, 0, 0), atol=R * 5e-3)
    assert inertia[1, 1] == pytest.approx(inertia[2, 2], rel=1e-2)
    assert inertia[0, 0] < inertia[1, 1]


def test_spinning_clump_conserves_angular_momentum_and_energy():
    # A free asymmetric clump: torque-free precession keeps L and the kinetic energy.
    clump = make_clump([(0, 0, 0), (2 * R, 0, 0), (0, 1.5 * R, 0)], [R, R, 0.8 * R], 0, RHO,
                       angular_velocity=(3.0, 20.0, 7.0))
    sim = Simulation([clump], [], [GRANULE], {(0, 0): Interaction(0.5, 0.5)}, ((-1,) * 3, (1,) * 3),
                     engine_config(gravity=(0, 0, 0)))
    L0, ke0 = sim.b_angmom[0].copy(), sim.kinetic_energy()
    sim.run(20000)
    np.testing.assert_allclose(sim.b_angmom[0], L0, rtol=1e-12)
    assert sim.kinetic_energy() == pytest.approx(ke0, rel=1e-3)
    assert np.linalg.norm(sim.b_quat[0]) == pytest.approx(1.0, abs=1e-12)


def test_sphere_rests_on_rectangle_and_falls_past_its_edge():
    inter = Interaction(0.5, 0.5)
    plate = Rectangle((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.01, 0.01, 1)
    on = make_sphere((0.0, 0.0, R), R, 0, RHO)
    off = make_sphere((0.02, 0.0, R), R, 0, RHO)
    edge = make_sphere((0.0105, 0.0, R * 0.9), R, 0, RHO)  # its centre just past the edge
    sim = Simulation([on, off, edge], [plate], [GRANULE, SILICONE], {(0, 0): inter, (0, 1): inter},
                     ((-0.1, -0.1, -0.2), (0.1, 0.1, 0.1)))
    sim.run_for(0.1)
    assert sim.b_pos[0, 2] == pytest.approx(R, abs=0.05 * R)  # held by the face
    assert sim.b_pos[1, 2] < -0.01  # nothing under it
    assert sim.b_vel[2, 0] > 0 or sim.b_pos[2, 0] > 0.0105  # the edge pushes it outwards


def test_cylinder_inner_surface_reflects_and_translation_moves_it():
    inter = Interaction(0.9, 0.0)
    tube = Cylinder((0, 0, 0), (0, 0, 1), 0.02, 0.05, 1, motion=Translation((0, 0, 0.01)))
    ball = make_sphere((0.0, 0.0, 0.025), R, 0, RHO, velocity=(0.3, 0, 0))
    sim = Simulation([ball], [tube], [GRANULE, SILICONE], {(0, 0): inter, (0, 1): inter},
                     ((-0.1,) * 3, (0.1,) * 3), engine_config(gravity=(0, 0, 0)))
    sim.run_for(0.1)  # one bounce, at about 0.06 s
    assert sim.b_vel[0, 0] == pytest.approx(-0.9 * 0.3, rel=0.02)  # bounced off the inner wall
    assert abs(sim.b_pos[0, 0]) < 0.02 - R * 0.5
    np.testing.assert_allclose(sim.wall_pose(0)[:3], (0, 0, 0.01 * sim.time), atol=1e-12)


def test_rotating_wall_carries_a_resting_granule():
    # A granule on a slowly turning plate moves with it (static friction holds it).
    inter = Interaction(0.4, 0.9)
    plate = Rectangle((0.1, 0, 0), (1, 0, 0), (0, 1, 0), 0.1, 0.05, 1,
                      motion=Rotation((0, 0, 0), (0, -1, 0), 0.5, t_start=0.1))
    ball = make_clump([(0, 0, 0), (2 * R, 0, 0)], [R, R], 0, RHO, position=(0.1, 0, R))
    sim = Simulation([ball], [plate], [GRANULE, SILICONE], {(0, 0): inter, (0, 1): inter},
                     ((-0.1,) * 3, (0.3, 0.1, 0.3)))
    sim.run_for(1.1)
    angle = 0.5 * (sim.time - 0.1)  # 29 deg, below the 42 deg of atan(0.9)
    normal = np.array([-math.sin(angle), 0, math.cos(angle)])
    along = np.array([math.cos(angle), 0, math.sin(angle)])
    assert sim.b_pos[0] @ along == pytest.approx(0.1, rel=1e-3)
    assert sim.b_pos[0] @ normal == pytest.approx(R, rel=0.02)


def test_cell_list_finds_every_pair_a_brute_force_finds(rng):
    pos = rng.uniform(0, 0.03, size=(400, 3))
    radius = rng.uniform(0.5e-3, 1.5e-3, size=400)
    body = np.arange(400)
    body[1] = 0  # spheres of one body never pair
    skin = 0.3e-3
    lo, hi = np.zeros(3), np.full(3, 0.03)
    ncell, size = cell_grid(lo, hi, 2 * radius.max() + skin)
    heads = empty_cells(ncell)
    start, pj = build_pairs(pos, radius, body, lo, size, ncell, skin, heads)
    found = {(i, int(j)) for i in range(400) for j in pj[start[i]:start[i + 1]]}
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    cut = radius[:, None] + radius[None] + skin
    brute = {(i, j) for i in range(400) for j in range(i + 1, 400) if d[i, j] < cut[i, j] and body[i] != body[j]}
    assert found == brute and len(found) > 100
    # Each row in its fixed order (the forces' summation order): by cell, z-major (the
    # stencil's order), and by index within a cell; the grid's workspace is left empty for
    # the next build, which then finds the same list.
    ix = np.minimum((pos / size).astype(int), ncell - 1)
    cell = (ix[:, 2] * ncell[1] + ix[:, 1]) * ncell[0] + ix[:, 0]
    for i in range(400):
        row = pj[start[i]:start[i + 1]]
        assert list(row) == sorted(row, key=lambda j: (cell[j], j))
    assert (heads == -1).all()
    again = build_pairs(pos, radius, body, lo, size, ncell, skin, heads)
    np.testing.assert_array_equal(again[1], pj)


def test_history_transfer_keeps_rows_of_surviving_pairs():
    old_start, old_j = np.array([0, 2, 3, 3]), np.array([1, 2, 2])
    hist = np.arange(18, dtype=float).reshape(3, 6)
    new_start, new_j = np.array([0, 1, 1, 1]), np.array([2])
    out = transfer_history(old_start, old_j, hist, new_start, new_j)
    np.testing.assert_array_equal(out[0], hist[1])


def test_mean_contacts_counts_the_touching_pairs():
    # The contacts counted from the pairs' overlaps (the kernel's) against all pairs of spheres.
    sim = bed_simulation(400, seed=2, per_side=6)
    sim.run_for(0.2)
    d = np.linalg.norm(sim.s_pos[:, None, :] - sim.s_pos[None, :, :], axis=2)
    touching = np.triu(d < sim.s_radius[:, None] + sim.s_radius[None, :], k=1).sum()
    assert touching > 200
    assert sim.mean_contacts() == 2.0 * touching / sim.n_bodies


def test_contact_history_survives_rebuilds():
    # A rebuild in the middle of sustained contacts reorders the pair list (so the sums
    # round differently) but must keep every contact's tangential and rolling history:
    # the runs agree to round-off, while dropping the history changes them far more.
    def run(extra, forget=False):
        sim = bed_simulation(800, config=EngineConfig(skin=2 * R))  # two layers, settling
        sim.run_for(0.25)
        if extra:
            sim._rebuild()
        if forget:
            sim.pair_hist[:] = 0.0
        sim.run(500)
        return sim.b_pos.copy(), np.count_nonzero(sim.pair_hist[:, :3])
    (a, n_hist), (b, _), (c, _) = run(False), run(True), run(True, forget=True)
    assert n_hist > 100  # many contacts carry tangential history
    assert np.max(np.abs(a - b)) < 1e-12
    assert np.max(np.abs(a - c)) > 1e-9


def test_deterministic_bits_and_thread_independence(two_threads):
    def run(parallel):
        sim = bed_simulation(600, seed=3, config=EngineConfig(parallel=parallel))
        assert sim._parts() == (two_threads if parallel else 1)
        sim.run(3000)
        return sim.b_pos.copy(), sim.b_vel.copy(), sim.b_angmom.copy(), sim.n_rebuilds
    a, b, c = run(True), run(True), run(False)
    assert a[3] > 0  # the list was rebuilt along the way
    for x, y, z in zip(a[:3], b[:3], c[:3]):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(x, z)


@pytest.mark.parametrize("law", [ContactLaw(), ContactLaw(rolling="C")], ids=["chunked", "contact_by_contact"])
def test_the_pair_rows_cuts_move_and_change_no_bit(monkeypatch, law):
    # Three parts whatever the cores, the first starting with 7 rows: balance_rows moves the
    # cuts by measured time, and the run ends on the serial run's bits (a row dropped or
    # taken twice at a cut would change them), whichever way the pairs are computed.
    serial = bed_simulation(600, seed=3, config=EngineConfig(parallel=False, law=law))
    cut = bed_simulation(600, seed=3, config=EngineConfig(parallel=True, law=law))
    assert cut.chunked_law == (law.rolling == "A")
    monkeypatch.setattr(cut, "_parts", lambda: 3)
    cut.run(1)
    ns = len(cut.s_radius)
    cut.row_cut[:4] = (0, 7, ns // 2, ns)
    cut.row_cut[-1] = 3
    serial.run(1)
    moved = set()
    for _ in range(30):
        cut.run(100)
        serial.run(100)
        moved.add(tuple(cut.row_cut[:4]))
    assert cut.n_rebuilds == serial.n_rebuilds > 0
    for name in ("b_pos", "b_vel", "b_angmom", "pair_hist", "pair_out"):
        np.testing.assert_array_equal(getattr(cut, name), getattr(serial, name), err_msg=name)
    assert len(moved) > 5 and all(0 < a < b < c == ns for _, a, b, c in moved)


def _two_material_bed(law, n=600, seed=3, materials=2):
    # The bed with every third granule smaller and of a stiffer material: the vectorised law
    # reads each contact's radii and coefficients, and this mixes three pairs of each. With
    # materials=1 every granule is of the soft one (the sizes still mixed): the coefficients
    # are then filled into the chunks once (kernels.shared_coefficients), not gathered.
    pos, side, height = bed_lattice(n, seed)
    soft = Material("soft", youngs_modulus=15.68e6, poisson_ratio=0.168, density=997.0)
    hard = Material("hard", youngs_modulus=60e6, poisson_ratio=0.3, density=1200.0)
    kind = [int(k % 3 == 0 and materials == 2) for k in range(len(pos))]
    bodies = [make_sphere(p, (2.56e-3, 2.2e-3)[int(k % 3 == 0)], kind[k], (soft, hard)[kind[k]].density)
              for k, p in enumerate(pos)]
    walls = [Plane((0, 0, 0), (0, 0, 1), 0), Plane((0, 0, 0), (1, 0, 0), 0), Plane((side, 0, 0), (-1, 0, 0), 1),
             Plane((0, 0, 0), (0, 1, 0), 0), Plane((0, side, 0), (0, -1, 0), 1)]
    pairs = {(0, 0): Interaction(0.4, 0.6, 0.014), (0, 1): Interaction(0.6, 0.3, 0.03),
             (1, 1): Interaction(0.8, 0.9, 0.005)}
    return Simulation(bodies, walls, [soft, hard], pairs, ((-0.02,) * 3, (side + 0.02, side + 0.02, height + 0.08)),
                      EngineConfig(law=law))


VECTOR_LAWS = {"rolling_A": (ContactLaw(), 2), "rolling_none": (ContactLaw(rolling="none"), 2),
               "clamped": (ContactLaw(clamp_normal=True), 2), "rolling_A_one_material": (ContactLaw(), 1)}


@pytest.mark.parametrize("law, materials", VECTOR_LAWS.values(), ids=VECTOR_LAWS)
def test_the_vectorised_pair_law_gives_the_contact_by_contact_bits(law, materials):
    # The common law's pair forces go through chunks of contacts (contact.common_law_chunk);
    # the same simulation computed contact by contact (contact_force) must end on the same
    # bits: a field gathered into the wrong slot, a chunk flushed twice or a contact left out
    # would change them. Thousands of contacts a step: many full chunks and a partial last one.
    def run(chunked):
        sim = _two_material_bed(law, materials=materials)
        sim.chunked_law = chunked
        sim.run_for(0.25)  # fallen and settling: about 2 contacts a granule, 10 chunks a step
        return sim
    chunked, by_contact = run(True), run(False)
    assert chunked.chunked_law and chunked.n_rebuilds > 0 and chunked.mean_contacts() > 1.5
    # Each case takes the path it is for: one material fills the coefficients once, two gather them.
    from zbgym.dem.contact import CHUNK, CHUNK_FIELDS
    from zbgym.dem.kernels import shared_coefficients
    lanes = np.zeros((1, CHUNK_FIELDS * CHUNK))
    assert shared_coefficients(lanes, 1, chunked.s_material, chunked.coef) == (materials == 1)
    assert np.count_nonzero(chunked.pair_hist[:, 0]) > 300
    for name in ("b_pos", "b_vel", "b_angmom", "pair_hist", "pair_out"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(by_contact, name), err_msg=name)


@pytest.mark.parametrize("law", [ContactLaw(normal="jkr"), ContactLaw(damping="power"), ContactLaw(rolling="C")],
                         ids=["jkr", "power_dashpot", "rolling_C"])
def test_other_laws_go_contact_by_contact(law):
    assert not bed_simulation(8, config=EngineConfig(law=law)).chunked_law


def test_the_chunk_law_is_contact_force_in_every_case(rng):
    # contact by contact against the vectorised law, on inputs that take each case: no
    # history (not turned), history to turn, capped and uncapped friction, no spin, no
    # rolling friction, clamped and unclamped normal force. Bit for bit.
    n = C.CHUNK
    chunk = np.zeros((2, C.CHUNK_FIELDS * C.CHUNK))
    g = chunk[1, :C.O_OUT * n].reshape(C.O_OUT, n)
    d = rng.normal(size=(3, n))
    dist = np.linalg.norm(d, axis=0)
    g[C.G_DX:C.G_DZ + 1] = d / dist * 5e-3
    g[C.G_D2] = (g[C.G_DX:C.G_DZ + 1] ** 2).sum(axis=0)
    g[C.G_RI] = 2.6e-3
    g[C.G_RJ] = np.sqrt(g[C.G_D2]) - 2.6e-3 + rng.uniform(1e-7, 6e-5, n)
    g[C.G_VIX:C.G_VJZ + 1] = rng.normal(scale=0.1, size=(6, n))
    g[C.G_WIX:C.G_WJZ + 1] = rng.normal(scale=20.0, size=(6, n))
    g[C.G_WIX:C.G_WJZ + 1, :8] = 0.0  # no spin
    g[C.G_R_EFF], g[C.G_M_EFF], g[C.G_INV_I_SUM] = 1.3e-3, 3.5e-5, rng.uniform(1e8, 3e8, n)
    g[C.G_HX:C.G_HZ + 1] = rng.normal(scale=rng.choice([1e-9, 1e-6], n), size=(3, n))
    g[C.G_HX:C.G_HZ + 1, 8:16] = 0.0  # a new contact
    g[C.G_E_STAR], g[C.G_G_STAR], g[C.G_BETA] = 8.4e6, 3.6e6, rng.uniform(-0.5, -0.05, n)
    g[C.G_MU_S], g[C.G_MU_R] = rng.uniform(0.2, 0.9, n), rng.choice([0.0, 0.014, 0.05], n)
    dt = 2.2e-6
    for roll_a, clamp in ((True, False), (False, True)):
        C.common_law_chunk(chunk, 1, n, dt, roll_a, clamp)
        model = (NORMAL_HERTZ, DAMPING_RESTITUTION, 0, ROLLING_A if roll_a else ROLLING_NONE, int(clamp), 0, 0, 0, 3)
        capped = 0
        for c in range(n):
            x = chunk[1, c::n][:C.O_OUT]
            nx, ny, nz, delta, arm_i, arm_j, vx, vy, vz = C.pair_kinematics(*x[C.G_DX:C.G_WJZ + 1])
            cf = (x[C.G_E_STAR], x[C.G_G_STAR], x[C.G_BETA], x[C.G_MU_S], x[C.G_MU_R], 0.0, 0.0, 0.0, 0.0, 0.0)
            h = (x[C.G_HX], x[C.G_HY], x[C.G_HZ], 0.0, 0.0, 0.0, 0.0)
            w = x[C.G_WIX:C.G_WIX + 3] - x[C.G_WJX:C.G_WJX + 3]
            out = C.contact_force(h, model, cf, nx, ny, nz, delta, vx, vy, vz, *w,
                                  x[C.G_R_EFF], x[C.G_M_EFF], arm_i, x[C.G_INV_I_SUM], 0.0, dt)
            fx, fy, fz, tx, ty, tz, mx, my, mz = out[:9]
            cx, cy, cz = ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx
            expected = (fx, fy, fz, -arm_i * cx + mx, -arm_i * cy + my, -arm_i * cz + mz,
                        -arm_j * cx - mx, -arm_j * cy - my, -arm_j * cz - mz, delta / min(x[C.G_RI], x[C.G_RJ]),
                        *out[9:12])
            got = chunk[1, C.O_OUT * n + c::n][:13]
            assert got.tolist() == list(expected), c
            capped += math.hypot(*out[3:6]) >= x[C.G_MU_S] * abs(fx * nx + fy * ny + fz * nz) * (1 - 1e-12)
        assert 5 < capped < n - 5  # both friction cases taken


@pytest.mark.parametrize("parallel", [True, False], ids=["parallel", "serial"])
@pytest.mark.parametrize("orientation", [False, True], ids=["lone_spheres", "quaternions"])
def test_steps_in_one_call_equal_one_call_per_step(parallel, orientation, request):
    if parallel:  # both threads: a race between them shows only there
        request.getfixturevalue("two_threads")
    # Within a call the next step's kick and drift run in the pass that ends a step (the
    # kernel writes them out twice); a call's first step runs them on their own. So N steps
    # in one call and N calls of one step take different copies, and must give the same bits
    # (a list rebuild inside the call included). Both body paths: lone spheres and quaternions.
    def run(calls, steps):
        sim = bed_simulation(250, seed=5, config=EngineConfig(parallel=parallel, sphere_orientation=orientation))
        for _ in range(calls):
            sim.run(steps)
        return sim
    one, many = run(1, 600), run(600, 1)
    assert one.n_rebuilds > 0 and one.steps == many.steps == 600
    assert one.n_rebuilds == many.n_rebuilds  # the fused pass flags the rebuilds as pass 1 does
    for name in ("b_pos", "b_vel", "b_angmom", "b_omega", "b_quat", "s_pos"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name), err_msg=name)


def test_list_flags_decide_as_the_largest_displacement_would():
    # Each thread flags the spheres it places (kernels.flag_moved) instead of one thread
    # scanning them all: the rebuild decisions must be the scan's, sqrt(max d2w) + moved > skin
    # and max(0, max d2) > limit, with NaN entries passed over (as max(m, nan) does) and inf
    # entries (a list never built); and the first failed body is found as the plain loop finds it.
    from zbgym.dem.kernels import (MOVED_FLAGS_LENGTH, OK, OVERLAP, PAIRS_MOVED, WALLS_MOVED, first_failed,
                                   flag_moved)
    rng = np.random.default_rng(4)
    skin = 1.0
    for n in range(0, 9):
        for trial in range(40):
            d2 = rng.uniform(0, 0.5, n) ** 2
            d2w = rng.uniform(0, 1.2, n) ** 2
            if n > 3 and trial % 3 == 0:
                d2[1], d2w[2] = np.nan, np.nan
            if n > 2 and trial % 5 == 0:
                d2w[n - 1] = np.inf
            moved = rng.choice([0.0, rng.uniform(0, 1.1)])
            limit = 0.25 * skin * skin
            flags = np.zeros(MOVED_FLAGS_LENGTH, dtype=np.int64)
            for s in range(n):
                flag_moved(s, d2, d2w, flags, limit, moved, skin, 1)
            worst = max([0.0] + [x for x in d2 if not np.isnan(x)])
            worst_w = max([0.0] + [x for x in d2w if not np.isnan(x)])
            assert bool(flags[PAIRS_MOVED]) == (worst > limit)
            assert (bool(flags[WALLS_MOVED]) or moved > skin) == (math.sqrt(worst_w) + moved > skin)
        status = np.full(n, OK, dtype=np.int64)
        assert first_failed(status) == -1
        if n:
            status[n // 2:] = OVERLAP
            assert first_failed(status) == n // 2


def test_time_step_too_large_is_reported_not_returned():
    sim = sphere_on_plane(e=0.5, velocity=(0, 0, -3.0), time_step=5e-3)
    with pytest.raises(SimulationError, match="time step"):
        sim.run(200)
    with pytest.raises(SimulationError, match="already failed"):
        sim.run(1)


def test_generated_overlap_is_reported():
    a = make_sphere((0, 0, 0.01), R, 0, RHO)
    b = make_sphere((0.2 * R, 0, 0.01), R, 0, RHO)
    with pytest.raises(SimulationError, match="overlap"):
        Simulation([a, b], [], [GRANULE], {(0, 0): Interaction(0.5, 0.5)}, ((-1,) * 3, (1,) * 3))


def test_missing_interaction_is_an_error():
    with pytest.raises(ValueError, match="no Interaction"):
        Simulation([make_sphere((0, 0, R), R, 0, RHO)], [Plane((0, 0, 0), (0, 0, 1), 1)],
                   [GRANULE, SILICONE], {(0, 0): Interaction(0.5, 0.5)}, ((-1,) * 3, (1,) * 3))


def test_lone_sphere_fast_path_is_the_clump_arithmetic_up_to_rounding():
    # A settling, shearing bed: spheres spin against each other and the walls. The fast path
    # (omega = L / I, no quaternion) and the clump path (omega = R I^-1 R^T L) differ only in
    # rounding, so after 400 steps the states agree far below any physical scale, while a
    # missed torque or a wrong inertia would move them by orders of magnitude more.
    fast = bed_simulation(300, seed=2)
    full = bed_simulation(300, seed=2, config=EngineConfig(sphere_orientation=True))
    assert np.all(fast.b_inv_i_sphere > 0) and np.all(full.b_inv_i_sphere == 0)
    q0 = fast.b_quat.copy()
    fast.run(400)
    full.run(400)
    spin = np.abs(full.b_omega).max()
    assert spin > 1.0  # rad/s: the comparison is not between beds at rest
    np.testing.assert_allclose(fast.b_pos, full.b_pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.b_omega, full.b_omega, rtol=0, atol=1e-9 * spin)
    assert not np.array_equal(fast.b_omega, full.b_omega)  # the paths are really different
    np.testing.assert_array_equal(fast.b_quat, q0)  # a lone sphere's orientation is not integrated
    assert not np.array_equal(full.b_quat, q0)


def test_fast_path_only_for_a_centred_sphere():
    sphere = make_sphere((0, 0, 0.01), R, 0, RHO)
    clump = make_clump([(0, 0, 0), (1.5 * R, 0, 0)], [R, R], 0, RHO, position=(0.02, 0, 0.01))
    sim = Simulation([sphere, clump], [], [GRANULE], {(0, 0): Interaction(0.5, 0.5)}, ((-1,) * 3, (1,) * 3))
    assert sim.b_inv_i_sphere[0] == pytest.approx(1 / (0.4 * sim.b_mass[0] * R**2), rel=1e-12)
    assert sim.b_inv_i_sphere[1] == 0.0


def test_near_wall_lists_hold_the_walls_within_the_skin_only():
    sim = bed_simulation(4000, seed=2)  # 10 layers of 20 x 20
    sim.run(800)  # the bottom layer has reached the floor
    nw = len(sim.walls)
    listed = [set(sim.sw_wall[s * nw:s * nw + sim.sw_count[s]]) for s in range(len(sim.s_radius))]
    touching_floor = np.flatnonzero(sim.s_pos[:, 2] < sim.s_radius)
    assert len(touching_floor) > 10 and all(0 in listed[s] for s in touching_floor)
    assert np.mean(sim.sw_count == 0) > 0.3  # inner granules test no wall at all
    far = sim.s_pos[:, 2] > sim.s_radius + 2 * sim.skin
    assert not any(0 in listed[s] for s in np.flatnonzero(far))


def test_a_moving_wall_reaches_a_sphere_listed_far_from_it():
    # The sphere's near-wall list is built while the wall is 45 mm away; the wall's own travel
    # must trigger the rebuild that lets it push the sphere (else it would pass through it).
    inter = Interaction(0.5, 0.3)
    sphere = make_sphere((0.05, 0.0, 0.0), R, 0, RHO)
    wall = Plane((0.0, 0.0, 0.0), (1, 0, 0), 1, motion=Translation((0.5, 0.0, 0.0)))
    sim = Simulation([sphere], [wall], [GRANULE, SILICONE], {(0, 0): inter, (0, 1): inter},
                     ((-0.1,) * 3, (0.5,) * 3), engine_config(gravity=(0.0, 0.0, 0.0)))
    assert sim.sw_count[0] == 0
    sim.run_for(0.2)
    assert sim.b_pos[0, 0] > 0.1 + R  # ahead of the wall, which has reached x = 0.1
    assert sim.b_vel[0, 0] > 0.5


def test_velocities_set_for_many_bodies_at_once_equal_one_body_at_a_time():
    # Spheres apart, without walls: no contact history, which each call's force update could
    # otherwise change (a spring capped at the friction limit is reset to the new velocities).
    from zbgym.dem import BodyForces, make_sphere

    rng = np.random.default_rng(3)
    v, w = rng.normal(0, 0.1, (27, 3)), rng.normal(0, 5.0, (27, 3))
    sims = []
    for _ in range(2):
        grid = [(0.02 * i, 0.02 * j, 0.02 * k) for i in range(3) for j in range(3) for k in range(3)]
        sims.append(Simulation([make_sphere(p, R, 0, GRANULE.density) for p in grid], [], [GRANULE],
                               {(0, 0): Interaction(0.5, 0.5)}, ((-0.05,) * 3, (0.1,) * 3),
                               EngineConfig(body_forces=BodyForces(gravity=(0.0, 0.0, 0.0)))))
    one, many = sims
    for b in range(27):
        one.set_body_velocity(b, v[b], w[b])
    many.set_body_velocity(slice(None), v, w)
    assert np.array_equal(one.b_vel, v) and np.array_equal(one.b_angmom, many.b_angmom)
    for sim in sims:
        sim.run(50)
    assert np.array_equal(one.b_pos, many.b_pos) and np.array_equal(one.b_omega, many.b_omega)
    many.set_body_velocity([3, 5], (0.0, 0.0, 1.0))
    assert np.array_equal(many.b_vel[[3, 5]], [[0, 0, 1.0]] * 2) and not np.allclose(many.b_vel[4], (0, 0, 1.0))


@pytest.mark.parametrize("parallel", [True, False], ids=["parallel", "serial"])
def test_a_watched_flight_stops_where_one_look_per_step_does(parallel, request):
    if parallel:  # both threads: a race between them shows only there
        request.getfixturevalue("two_threads")
    # A spinning clump bounces off a plane; Simulation.run_until_apex watches it inside one
    # call. Looking after every step from Python (one call per step) must give the same
    # highest lowest point, the same stopping step and the same bits: the watch reads each
    # step's end state, which the kernel's fused kick and drift would otherwise advance.
    def start():
        clump = make_clump([(0, 0, 0), (1.6 * R, 0, 0), (0, 1.2 * R, 0)], [R, R, 0.8 * R], 0, RHO,
                           position=(0.0, 0.0, 0.012), velocity=(0.0, 0.0, 1.2),  # in flight, rising
                           angular_velocity=(40.0, 90.0, 15.0))
        return Simulation([clump], [Plane((0, 0, 0), (0, 0, 1), 0)], [GRANULE], {(0, 0): Interaction(0.5, 0.5)},
                          ((-1,) * 3, (1,) * 3), engine_config(parallel=parallel))

    def lowest(sim):
        return float(np.min(sim.s_pos[:, 2] - sim.s_radius))

    reach = 3 * R
    looked = start()
    best, apex = lowest(looked), float(looked.b_pos[0, 2])
    while True:
        looked.run(1)
        z = lowest(looked)
        if z < 0.0:
            break
        best, apex = max(best, z), max(apex, float(looked.b_pos[0, 2]))
        if looked.b_vel[0, 2] < 0.0 and looked.b_pos[0, 2] < apex - reach:
            break
    watched = start()
    assert watched.run_until_apex(0, reach, 10**6) == best and watched.steps == looked.steps
    again = start()  # a call's limit reached first, then the same watch resumed
    assert again.run_until_apex(0, reach, looked.steps - 1) is None and again.steps == looked.steps - 1
    assert again.run_until_apex(0, reach, 10**6, resume=True) == best and again.steps == looked.steps
    assert best > 0.05 and looked.b_vel[0, 2] < 0.0  # a real flight, ended by the fall
    for name in ("b_pos", "b_vel", "b_angmom", "b_quat", "s_pos"):
        np.testing.assert_array_equal(getattr(watched, name), getattr(looked, name), err_msg=name)


@pytest.mark.parametrize("parallel", [True, False], ids=["parallel", "serial"])
@pytest.mark.parametrize("clump", [False, True], ids=["sphere", "clump"])
def test_a_watched_rest_stops_where_a_look_per_period_in_python_does(parallel, clump, request):
    if parallel:  # both threads: a race between them shows only there
        request.getfixturevalue("two_threads")
    # A granule rolls to rest on a plane under rolling friction; Simulation.run_until_rest
    # looks at it every `period` steps inside one call. A look in Python after each
    # run(period) must stop at the same step with the same rest time and the same bits, and a
    # time limit reached first must end at the first look at or after it, not at rest.
    speed, rest_time, period = 1e-4, 0.02, 50

    def start():
        if clump:
            body = make_clump([(0, 0, 0), (1.2 * R, 0, 0)], [R, 0.7 * R], 0, RHO, position=(0, 0, R),
                              velocity=(0.05, 0.0, 0.0), angular_velocity=(0.0, 5.0, 2.0))
        else:
            body = make_sphere((0, 0, R), R, 0, RHO, velocity=(0.05, 0.0, 0.0), angular_velocity=(0.0, 0.05 / R, 0.0))
        inter = Interaction(0.5, 0.5, 0.1)
        return Simulation([body], [Plane((0, 0, 0), (0, 0, 1), 1)], [GRANULE, SILICONE], {(0, 0): inter, (0, 1): inter},
                          ((-5, -5, -0.01), (5, 5, 0.5)), engine_config(parallel=parallel))

    def look_in_python(sim, limit):
        reach = 2.2 * R if clump else R
        still = None
        while True:
            sim.run(period)
            v, w = np.linalg.norm(sim.b_vel[0]), np.linalg.norm(sim.b_omega[0]) * reach
            if v < speed and w < speed:
                still = sim.time if still is None else still
                if sim.time - still >= rest_time:
                    return still
            else:
                still = None
            if sim.time >= limit:
                return None

    reach = 2.2 * R if clump else R
    looked = start()
    rest = look_in_python(looked, 10.0)
    watched = start()
    assert watched.run_until_rest(0, reach, speed, rest_time, period, 10.0) == rest
    assert rest > 0.02 and watched.steps == looked.steps and watched.steps % period == 0
    for name in ("b_pos", "b_vel", "b_angmom", "b_quat", "s_pos"):
        np.testing.assert_array_equal(getattr(watched, name), getattr(looked, name), err_msg=name)
    limit = 0.5 * rest  # still rolling then
    looked, watched = start(), start()
    assert look_in_python(looked, limit) is None
    assert watched.run_until_rest(0, reach, speed, rest_time, period, limit) is None
    assert watched.steps == looked.steps and limit <= watched.time < limit + period * watched.dt
    np.testing.assert_array_equal(watched.b_pos, looked.b_pos)
    with pytest.raises(ValueError, match="body 1 is not one of 0..0"):
        watched.run_until_rest(1, reach, speed, rest_time, period, 10.0)
    with pytest.raises(ValueError, match="body -1"):
        watched.run_until_apex(-1, reach, 10)


def test_a_new_simulation_runs_the_machine_code_of_an_earlier_ones_argument_types():
    # Simulation keeps the kernels' compiled entry points by their arguments' types: a second
    # simulation of the same kinds of arrays must find the first's, and give the same bits as
    # one that went through numba's dispatcher.
    from zbgym.dem import simulation as sim_module

    def drop():
        sim = sphere_on_plane(e=0.4, z=0.01)
        sim.run(2000)
        return sim
    sim_module._ENTRIES.clear()
    first = drop()
    assert len(sim_module._ENTRIES) == 1
    second = drop()
    assert second._entry is first._entry is next(iter(sim_module._ENTRIES.values()))
    for name in ("b_pos", "b_vel", "b_angmom"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name), err_msg=name)
    # Whatever changes numba's type of an argument changes its key.
    readonly = np.zeros(3)
    readonly.flags.writeable = False
    kinds = [np.zeros(3), np.zeros(3, dtype=np.int64), readonly, np.zeros((3, 1)), np.zeros((3, 3))[:, 0],
             np.zeros((3, 3), order="F"), 1.0, 1, True]
    assert len({sim_module._argument_types((k,)) for k in kinds}) == len(kinds)


def test_a_step_changed_between_calls_keeps_a_free_fall_exact():
    # Velocity Verlet with a variable step (Simulation.use_time_step) still places a body under
    # a constant force exactly: z0 - g t^2 / 2 and -g t after steps of 2e-5, then 1e-6, then 3e-5 s.
    ball = make_sphere((0.0, 0.0, 0.5), R, 0, RHO)
    sim = Simulation([ball], [], [GRANULE], {(0, 0): Interaction(0.5, 0.5)}, ((-1,) * 3, (1,) * 3), engine_config())
    g = -sim.gravity[2]
    t = 0.0
    for dt, n in ((2e-5, 1000), (1e-6, 777), (3e-5, 500)):
        sim.use_time_step(dt)
        sim.run(n)
        t += n * dt
    assert sim.time == pytest.approx(t, rel=1e-12)
    assert sim.b_pos[0, 2] == pytest.approx(0.5 - 0.5 * g * t * t, rel=1e-12)
    assert sim.b_vel[0, 2] == pytest.approx(-g * t, rel=1e-12)
    for bad in (0.0, -1e-6, math.nan, math.inf):
        with pytest.raises(ValueError, match="time step"):
            sim.use_time_step(bad)


def test_the_impact_step_is_the_configured_fraction_where_finer():
    ball = make_sphere((0.0, 0.0, 0.5), R, 0, RHO)

    def sim(**config):
        return Simulation([ball], [], [GRANULE], {(0, 0): Interaction(0.5, 0.5)}, ((-1,) * 3, (1,) * 3),
                          EngineConfig(**config))

    s = sim(impact_time_step_fraction=0.01)
    assert s.impact_time_step() == pytest.approx(0.01 * s.rayleigh_time_step, rel=1e-15)
    assert s.dt == pytest.approx(0.2 * s.rayleigh_time_step, rel=1e-15)  # the step itself unchanged
    assert sim().impact_time_step() is None
    assert sim(time_step_fraction=0.01, impact_time_step_fraction=0.05).impact_time_step() is None
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match="impact_time_step_fraction"):
            EngineConfig(impact_time_step_fraction=bad)
