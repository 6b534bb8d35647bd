"""Triangle-mesh walls against the analytic walls and against contact mechanics: a flat mesh of 2
or 2 000 triangles is the plane (drop rebound, roll distance), a contact on a shared edge or
vertex is counted once, history survives a passage from triangle to triangle, a concave valley
holds two contacts, and the loads on a mesh balance the granules' weight."""
from __future__ import annotations

import math

import numpy as np
import pytest

from zbgym.benches import drop, roll
from zbgym.dem import Interaction, Material, Plane, Rotation, Simulation, SimulationError, make_sphere
from zbgym.dem.meshes import Mesh, Vibration, cylinder_mesh, plane_mesh
from zbgym.dem.mesh_pass import closest_on_triangle

GRANULE = Material("granule", 15.68e6, 0.168, 997.0)
WALL = Material("wall", 30e6, 0.3, 1200.0)
LAW = {(0, 0): Interaction(0.4, 0.6, 0.014), (0, 1): Interaction(0.5, 0.5, 0.02)}
R = 2.5e-3
BOX = ((-0.1, -0.1, -0.02), (0.1, 0.1, 0.1))


def mesh_surfaces(monkeypatch, module, n_triangles, extent):
    """The bench module's analytic walls (Plane, Rectangle) replaced by flat meshes of
    n_triangles each, the plane cut to the square of half-side `extent`."""
    def plane(point, normal, material, **kw):
        n = np.asarray(normal, float)
        u = np.cross(n, (0, 1, 0) if abs(n[1]) < 0.9 else (1, 0, 0))
        return plane_mesh(point, u, np.cross(n, u), extent, extent, material, n_triangles=n_triangles, **kw)

    def rectangle(center, u, v, half_u, half_v, material, **kw):
        return plane_mesh(center, u, v, half_u, half_v, material, n_triangles=n_triangles, **kw)

    monkeypatch.setattr(module, "Plane", plane)
    if hasattr(module, "Rectangle"):
        monkeypatch.setattr(module, "Rectangle", rectangle)


@pytest.mark.parametrize("n_triangles", [2, 2000])
def test_flat_mesh_gives_the_drop_rebound_of_the_plane(monkeypatch, n_triangles):
    analytic = drop.run(seed=0)
    mesh_surfaces(monkeypatch, drop, n_triangles, 0.6)
    meshed = drop.run(seed=0)
    assert meshed.value == pytest.approx(analytic.value, rel=1e-6)
    assert meshed.details["contact_time_s"] == pytest.approx(analytic.details["contact_time_s"], rel=1e-6)


@pytest.mark.parametrize("n_triangles", [2, 2000])
def test_flat_mesh_gives_the_roll_distance_of_the_plane(monkeypatch, n_triangles):
    analytic = roll.run(seed=0)
    mesh_surfaces(monkeypatch, roll, n_triangles, 1.5)
    meshed = roll.run(seed=0)
    assert analytic.value > 20.0  # it rolled well across the sheet's triangles
    assert meshed.value == pytest.approx(analytic.value, rel=1e-6)
    assert meshed.details["time_to_rest_s"] == pytest.approx(analytic.details["time_to_rest_s"], rel=1e-6)


def one_sphere(walls, centre, velocity=(0.0, 0.0, 0.0), spin=None):
    sim = Simulation([make_sphere(centre, R, 0, GRANULE.density)], walls, [GRANULE, WALL], LAW, BOX)
    sim.set_body_velocity(0, velocity, spin)
    return sim


def fan(n=6, radius=0.02, height=0.0):
    """n triangles around a vertex at the origin (a pyramid of `height`: 0 is flat)."""
    phi = 2 * np.pi * np.arange(n) / n
    rim = np.stack([radius * np.cos(phi), radius * np.sin(phi), np.full(n, -height)], axis=1)
    verts = np.vstack([[0.0, 0.0, 0.0], rim])
    tris = [(0, 1 + k, 1 + (k + 1) % n) for k in range(n)]
    return Mesh(verts, np.array(tris), 1)


@pytest.mark.parametrize("where", ["face", "edge", "vertex"])
def test_a_contact_on_a_shared_edge_or_vertex_is_counted_once(where):
    # The sphere pressed 50 um into a flat fan of six triangles: on a face, on an edge two
    # triangles share, on the vertex all six share; the force is the plane's each time.
    at = {"face": (0.004, 0.0015, 0.0), "edge": (0.006, 0.0, 0.0), "vertex": (0.0, 0.0, 0.0)}[where]
    centre = np.array(at) + (0, 0, R - 50e-6)
    plane = one_sphere([Plane((0, 0, 0), (0, 0, 1), 1)], centre)
    meshed = one_sphere([fan()], centre)
    fz = plane.s_force[0, 2]
    assert fz > 0.0
    np.testing.assert_allclose(meshed.s_force[0], plane.s_force[0], rtol=1e-9, atol=1e-12 * fz)
    assert meshed._mesh["cand_count"][0] == 1


def test_a_convex_ridge_and_corner_hold_one_contact_a_valley_two():
    # A pyramid's apex (convex corner): one contact of the overlap the distance gives.
    apex = one_sphere([fan(height=0.005)], (0.0, 0.0, R - 50e-6))
    assert apex._mesh["cand_count"][0] == 1
    assert apex.s_force[0, 2] == pytest.approx(one_sphere([Plane((0, 0, 0), (0, 0, 1), 1)],
                                                          (0.0, 0.0, R - 50e-6)).s_force[0, 2], rel=1e-9)
    # A V-shaped valley along y, faces at +-45 deg: a sphere resting in it touches both faces.
    s = 0.02
    verts = np.array([[-s, -s, s], [-s, s, s], [0, -s, 0], [0, s, 0], [s, -s, s], [s, s, s]], float)
    valley = Mesh(verts, np.array([(0, 2, 3), (0, 3, 1), (2, 4, 5), (2, 5, 3)]), 1)
    depth = 50e-6
    sim = one_sphere([valley], (0.0, 0.0, (R - depth) * math.sqrt(2)))
    assert sim._mesh["cand_count"][0] == 2
    assert abs(sim.s_force[0, 0]) < 1e-9 * sim.s_force[0, 2]  # symmetric
    one_face = one_sphere([Plane((0, 0, 0), (1, 0, 1), 1)], (R - depth) * np.array([1, 0, 1]) / math.sqrt(2))
    assert sim.s_force[0, 2] == pytest.approx(2 * one_face.s_force[0, 2], rel=1e-9)


def test_history_carries_over_from_triangle_to_triangle():
    # A sphere rolling across the edges of a fine flat mesh: static friction (its tangential
    # spring, below the Coulomb cap) and the rolling resistance hold it to rolling, so the
    # spring's history decides the force. The plane's force at every look; a spring lost at an
    # edge would start again from zero.
    centre = (-0.0013, 0.0007, R - 1e-6)
    v = np.array([0.05, 0.01, 0.0])
    spin = (-v[1] / R, v[0] / R, 0.0)
    plane = one_sphere([Plane((0, 0, 0), (0, 0, 1), 1)], centre, v, spin)
    meshed = one_sphere([plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.01, 0.01, 1, n_triangles=800)], centre, v, spin)
    crossings, slot, springs = 0, None, []
    for _ in range(120):
        for sim in (plane, meshed):
            sim.run(50)
        tri = meshed._mesh["cand_tri"][0, 0]
        crossings += slot is not None and tri != slot
        slot = tri
        springs.append(np.linalg.norm(plane.w_hist[0, 0:3]))
        np.testing.assert_allclose(meshed.s_force[0], plane.s_force[0], rtol=1e-7, atol=1e-9 * plane.s_force[0, 2])
        np.testing.assert_allclose(meshed.b_pos[0], plane.b_pos[0], rtol=0, atol=1e-12)
    assert crossings >= 5  # it passed from triangle to triangle
    assert min(springs) > 0.0  # with a tangential spring throughout


def test_loads_on_a_mesh_balance_the_weight_resting_on_it():
    mesh = plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.05, 0.05, 1, n_triangles=50, name="floor")
    bodies = [make_sphere((x, y, R), R, 0, GRANULE.density) for x in (-0.01, 0.0, 0.01) for y in (-0.01, 0.01)]
    sim = Simulation(bodies, [mesh], [GRANULE, WALL], LAW, BOX)
    sim.run(20000)
    load = sim.mesh_load(0)
    weight = float(np.sum(sim.b_mass)) * 9.81
    assert load["force"][2] == pytest.approx(-weight, rel=1e-3)
    # Torque about the mesh's centroid (the origin): the weights at +-x balance.
    assert abs(load["torque"][1]) < 1e-3 * weight * 0.01
    assert load["work"] == 0.0  # a fixed mesh does no work
    t = sim.time
    assert load["impulse"][2] / t == pytest.approx(-weight, rel=0.05)  # averaged over the settling


def test_a_mesh_takes_the_reaction_where_the_granule_feels_the_force():
    """Angular momentum balances contact by contact: the torque a sliding granule puts on a
    silicone mesh (about its centroid) is minus the force's moment on the granule about the
    same point plus the granule's own torque. The contact point lies where the softer surface
    gives way, on the granule's surface here: taking the reaction at the triangle instead
    leaves 1e-3 of the moment unbalanced."""
    from zbgym.study import SILICONE

    mesh = plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.05, 0.05, 1, n_triangles=50, name="floor")
    sim = Simulation([make_sphere((0.01, 0.003, R * 0.99), R, 0, GRANULE.density)], [mesh], [GRANULE, SILICONE],
                     LAW, BOX)
    sim.set_body_velocity(0, (0.3, 0.1, 0.0), (0.0, 0.0, 0.0))  # sliding: friction at its cap
    sim.run(30)
    load = sim.mesh_load(0)
    moment = np.cross(sim.s_pos[0], sim.s_force[0])
    np.testing.assert_allclose(load["force"], -sim.s_force[0], rtol=0, atol=1e-15)
    assert np.linalg.norm(moment) > 1e-6
    np.testing.assert_allclose(load["torque"], -(moment + sim.s_torque[0]), rtol=0, atol=1e-12 * np.linalg.norm(moment))


def test_a_rotating_mesh_drives_a_granule_and_reports_its_power():
    # A sphere pressed on a turning disc by gravity: the disc's torque times its rate is the
    # power it reports, and the power goes into the granule (it spins up).
    disc = cylinder_mesh((0, 0, 0), (0, 0, 1), 0.05, 0.01, 1, facets=32, caps=(True, False),
                         motion=Rotation((0, 0, 0), (0, 0, 1), 5.0))
    sim = one_sphere([disc], (0.02, 0.0, R - 2e-6))
    e0 = sim.kinetic_energy()
    sim.run(20000)
    load = sim.mesh_load(0)
    assert load["work"] > 0.0 and sim.kinetic_energy() > e0
    # Power into the granules = -(torque on the disc) . omega, the torque about its axis.
    assert load["power"] != 0.0
    assert load["power"] == pytest.approx(-5.0 * load["torque"][2], rel=1e-9)


def test_a_conveyor_surface_sets_a_sphere_rolling_at_two_sevenths_of_its_speed():
    # Friction at the contact leaves the angular momentum about the contact point at zero: once
    # it rolls without slipping, v - omega r = v_belt and m v r + 2/5 m r^2 omega = 0 give
    # v = 2/7 v_belt (no rolling resistance here, which would go on dragging it along).
    belt = plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.09, 0.05, 1, n_triangles=20, surface_velocity=(0.2, 0, 0))
    law = {(0, 0): LAW[(0, 0)], (0, 1): Interaction(0.5, 0.5, 0.0)}
    sim = Simulation([make_sphere((-0.05, 0.0, R - 1e-6), R, 0, GRANULE.density)], [belt], [GRANULE, WALL], law, BOX)
    sim.run(int(0.2 / sim.dt))
    assert sim.b_vel[0, 0] == pytest.approx(2 / 7 * 0.2, rel=2e-3)
    assert sim.b_omega[0, 1] * R == pytest.approx(-5 / 7 * 0.2, rel=2e-3)


def test_a_vibrating_mesh_moves_sinusoidally():
    shaker = plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.05, 0.05, 1, n_triangles=2,
                        motion=Vibration((0, 0, 1e-3), 10.0))
    sim = one_sphere([shaker], (0.0, 0.0, 0.05))
    sim.run(int(0.025 / sim.dt))
    z = sim.mesh_triangles(0)[0, 0, 2]
    assert z == pytest.approx(1e-3 * math.sin(2 * math.pi * 10.0 * sim.time), abs=1e-9)


def test_closest_point_regions():
    tri = np.array([[0, 0, 0, 1, 0, 0, 0, 1, 0]], float)
    assert closest_on_triangle(tri, 0, 0.2, 0.2, 1.0)[:3] == pytest.approx((0.2, 0.2, 0.0))
    assert closest_on_triangle(tri, 0, -1.0, -1.0, 0.0)[:3] == pytest.approx((0, 0, 0))
    assert closest_on_triangle(tri, 0, 1.0, 1.0, 0.0)[:3] == pytest.approx((0.5, 0.5, 0.0))
    assert closest_on_triangle(tri, 0, 0.5, -2.0, 3.0)[:3] == pytest.approx((0.5, 0.0, 0.0))


def test_bad_meshes_are_refused():
    with pytest.raises(ValueError, match="zero area"):
        Mesh(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float), np.array([[0, 1, 2]]), 1)
    with pytest.raises(ValueError, match="names vertex 5"):
        Mesh(np.eye(3), np.array([[0, 1, 5]]), 1)
    far = plane_mesh((5, 5, 5), (1, 0, 0), (0, 1, 0), 0.1, 0.1, 1, name="far")
    with pytest.raises(ValueError, match="'far' lies outside the domain"):
        one_sphere([far], (0, 0, 0.05))
    with pytest.raises(ValueError, match="no Interaction"):
        Simulation([make_sphere((0, 0, 0.05), R, 0, 997.0)], [plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.1, 0.1, 2)],
                   [GRANULE, WALL, WALL], LAW, BOX)


def test_a_crowded_contact_is_an_error_that_says_why():
    # Twelve triangles meeting in a thin needle of spikes all around the sphere.
    tris, verts = [], []
    for k in range(12):
        phi = 2 * np.pi * k / 12
        d = np.array([math.cos(phi), math.sin(phi), 0.0])
        base = len(verts)
        verts += [tuple(0.9 * R * d + (0, 0, 0.03)), tuple(2 * R * d + (0, 0, 0.03 + R)),
                  tuple(2 * R * d + (0, 0, 0.03 - R))]
        tris.append((base, base + 1, base + 2))
    spikes = Mesh(np.array(verts), np.array(tris), 1)
    with pytest.raises(SimulationError, match="mesh triangles at once"):
        one_sphere([spikes], (0.0, 0.0, 0.03))


@pytest.mark.slow
def test_a_512_facet_cylinder_gives_the_analytic_cylinders_angle_of_repose(monkeypatch):
    # The repose bench's lifted tube as a mesh of 512 flat sides: the same angle as the analytic
    # tube within the bench's scatter (the same fills; chaos parts the piles after the lift).
    from zbgym.benches import repose

    seeds = (0, 1, 2)
    analytic = [repose.run(fidelity="fast", seed=s).value for s in seeds]

    def tube(base_center, axis, radius, height, material, **kw):
        return cylinder_mesh(base_center, axis, radius, height, material, facets=512, **kw)

    monkeypatch.setattr(repose, "Cylinder", tube)
    meshed = [repose.run(fidelity="fast", seed=s).value for s in seeds]
    scatter = float(np.std(analytic, ddof=1))
    assert 0 < scatter < 3.0
    assert abs(np.mean(meshed) - np.mean(analytic)) < 2 * scatter * math.sqrt(2 / len(seeds))


def test_bodies_added_to_a_running_simulation_move_as_if_they_had_been_there():
    # An inlet's granules: a simulation given its last bodies by add_bodies before its first
    # step runs as the one built with all of them, bit for bit, meshes and walls included.
    from zbgym.dem.scenes import bed_lattice

    pos, side, _ = bed_lattice(60, seed=2, per_side=4)
    bodies = [make_sphere(p + (0.01, 0.01, 0.0), R, 0, GRANULE.density) for p in pos]
    floor = [plane_mesh((0.02, 0.02, 0), (1, 0, 0), (0, 1, 0), 0.05, 0.05, 1, n_triangles=50), Plane((0, 0, 0), (1, 0, 0), 1)]
    whole = Simulation(bodies, floor, [GRANULE, WALL], LAW, BOX)
    part = Simulation(bodies[:40], floor, [GRANULE, WALL], LAW, BOX)
    added = part.add_bodies(bodies[40:])
    assert list(added) == list(range(40, 60)) and list(part.body_id) == list(range(60))
    for sim in (whole, part):
        sim.run(3000)
    np.testing.assert_array_equal(part.b_pos, whole.b_pos)
    np.testing.assert_array_equal(part.b_vel, whole.b_vel)
    with pytest.raises(ValueError, match="smaller than the smallest radius"):
        part.add_bodies([make_sphere((0.02, 0.02, 0.08), R / 2, 0, GRANULE.density)])


class _CountedNearLists(Simulation):
    """Counts, at each list build, the rows kept from the last."""

    def _new_mesh_lists(self):
        before = self._mesh["near_built_at"].copy()
        super()._new_mesh_lists()
        if len(before) == len(self._mesh["near_built_at"]):
            self.rows_kept = getattr(self, "rows_kept", []) + [(self._mesh["near_built_at"] == before).all(axis=1).mean()]


class _WholeNearLists(Simulation):
    """Every sphere's near-triangle row searched anew at every list build (as before rows were
    kept): the reference for the rows kept between builds."""

    def _new_mesh_lists(self):
        self._mesh["near_built_at"][:] = np.inf
        super()._new_mesh_lists()


def test_near_triangle_rows_kept_between_list_builds_change_no_bit():
    # A discharge through the hopper's mesh: most granules keep their near-triangle rows from one
    # list build to the next, the stream's and the orifice's are searched anew. The run must be
    # the one in which every row is searched at every build, bit for bit (the outlet's
    # removals and the spatial sort reorder the rows in between).
    from zbgym.scene.examples import hopper_scene
    from zbgym.scene.probes import Sampler

    ends = []
    for cls in (_CountedNearLists, _WholeNearLists):
        scene = hopper_scene(orifice_diameter=0.03, count=500, settle=0.1, duration=0.15, diameter=0.06, height=0.08)
        sim = scene.build()
        sim.__class__ = cls
        sampler = Sampler(scene, sim)
        sim.run(int(round(scene.settle / sim.dt)))
        scene._start_motions(sim)
        sampler.opened(sim)
        sim.run_for(0.05)  # the gate pulled clear: its motion had every row searched at every build
        sim.rows_kept = []
        for _ in range(12):
            sim.run(100)
            sampler.outlets(sim)
        ends.append((sim.b_pos.copy(), sim.b_vel.copy(), sim.body_id.copy(), sim.mesh_load(0)["impulse"], sim.n_rebuilds,
                     sampler.removed_count, getattr(sim, "rows_kept", [])))
    (pos, vel, ids, imp, builds, removed, kept), ref = ends
    assert builds > 10 and removed > 0  # the lists were rebuilt and the outlet took granules
    assert np.median(kept) > 0.5  # most rows were kept at most builds
    np.testing.assert_array_equal(ids, ref[2])
    np.testing.assert_array_equal(pos, ref[0])
    np.testing.assert_array_equal(vel, ref[1])
    np.testing.assert_array_equal(imp, ref[3])


def test_a_sink_takes_its_bodies_at_the_next_list_build_and_says_which():
    # Spheres at rest above and below a plane at z = 0.02 m, falling: none leaves before the
    # engine's next list build, the two below have left after it, and take_sunk names them.
    heights = [0.05, 0.04, 0.03, 0.015, 0.005]
    bodies = [make_sphere((0.01 * i, 0.0, z), R, 0, GRANULE.density) for i, z in enumerate(heights)]
    sim = Simulation(bodies, [Plane((0, 0, -0.015), (0, 0, 1), 1)], [GRANULE, WALL], LAW, BOX)
    sim.add_sink((0, 0, 0.02), (0, 0, 1))
    with pytest.raises(ValueError, match="non-zero 3-vector"):
        sim.add_sink((0, 0, 0), (0, 0, 0))
    assert sim.take_sunk()[0].size == 0
    builds = sim.n_rebuilds
    while sim.n_rebuilds == builds:
        assert sim.n_bodies == 5
        sim.run(1)
    ids, mass, when = sim.take_sunk()
    assert sorted(ids) == [3, 4] and sim.n_bodies == 3
    np.testing.assert_allclose(mass, [bodies[3].mass, bodies[4].mass])
    assert np.all(when <= sim.time) and np.all(sim.b_pos[:, 2] >= 0.02)
    # Once all have fallen past it and lie still, sink_now takes them; the last one stays.
    sim.run_for(0.3)
    sim.sink_now()
    assert sim.n_bodies == 1 and len(sim.take_sunk()[0]) == 2
