"""zbgym against LAMMPS (pair_style granular, the same Hertz-Mindlin law): an oblique
sphere-sphere impact, a small settled pile and a clump (fix rigid) striking a wall. Skipped,
with the reason, without LAMMPS."""
import tempfile
from pathlib import Path

import numpy as np
import pytest

from zbgym.dem import EngineConfig, Interaction, Plane, Simulation, make_clump, make_sphere
from zbgym.dem.materials import effective_shear_modulus, effective_youngs_modulus
from zbgym.dem.scenes import BED_DIAMETER, BED_MATERIAL, bed_simulation
from zbgym.verify import lammps as lmp

from .helpers import engine_config

pytestmark = [pytest.mark.lammps,
              pytest.mark.skipif(lmp.lmp_executable() is None,
                                 reason="LAMMPS is not installed (pip install 'lammps[mpi]')")]

M = BED_MATERIAL
XT = lmp.tangential_damping_ratio(effective_youngs_modulus(M, M), effective_shear_modulus(M, M))
R = BED_DIAMETER / 2


def run_lammps(pos, vel, lo, hi, law, dt, steps, extra=""):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp, "in.data")
        lmp.write_data(p, pos, vel, BED_DIAMETER, M.density, lo, hi)
        deck = lmp.granular_deck(law, dt, 0.3 * R, f"""{extra}
run {steps}
write_dump all custom final.txt id x y z vx vy vz omegax omegay omegaz""")
        _, files = lmp.run_deck(deck, {"in.data": p.read_text()})
    return lmp.read_dump(files["final.txt"])


def test_oblique_impact_matches_lammps():
    e, mu = 0.5, 0.3
    # Impact parameter half a diameter: normal and tangential parts of comparable size.
    pos = np.array([[-R * 1.01, -R / 2, 0.0], [R * 1.01, R / 2, 0.0]])
    vel = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    bodies = [make_sphere(p, R, 0, M.density, velocity=v) for p, v in zip(pos, vel)]
    sim = Simulation(bodies, [], [M], {(0, 0): Interaction(e, mu)}, ((-0.05,) * 3, (0.05,) * 3),
                     engine_config(gravity=(0, 0, 0), time_step_fraction=0.02, rolling_model="none"))
    steps = int(round(1.5e-3 / sim.dt))
    sim.run(steps)
    law = lmp.granular_law(M.youngs_modulus, e, M.poisson_ratio, XT, mu)
    ref = run_lammps(pos, vel, (-0.05,) * 3, (0.05,) * 3, law, sim.dt, steps)
    v_ref, w_ref = ref[:, 4:7], ref[:, 7:10]
    scale_v = np.abs(v_ref).max()
    scale_w = np.abs(w_ref).max()
    assert scale_w > 10  # the impact did spin the spheres
    np.testing.assert_allclose(sim.b_vel, v_ref, atol=5e-3 * scale_v)
    # Measured: velocities 0.24 %, spins 0.9 % of their peak apart.
    np.testing.assert_allclose(sim.b_omega, w_ref, atol=2e-2 * scale_w)
    np.testing.assert_allclose(sim.b_pos, ref[:, 1:4], atol=1e-3 * R)


def test_settled_pile_matches_lammps():
    # 504 granules poured as a 6 x 6 column into a 36 mm box and settled for 0.5 s; the
    # trajectories are chaotic, so the packing is compared: mean height and coordination.
    e, mu = 0.4, 0.6
    sim = bed_simulation(504, per_side=6, interaction=Interaction(e, mu),
                         config=engine_config(rolling_model="none"))
    pos0, vel0 = sim.b_pos.copy(), sim.b_vel.copy()
    steps = int(round(0.5 / sim.dt))
    sim.run(steps)
    side = float(sim.w_geom0[2, 0])
    law = lmp.granular_law(M.youngs_modulus, e, M.poisson_ratio, XT, mu)
    walls = "\n".join([f"fix wz all wall/gran granular {law} zplane 0.0 NULL",
                       f"fix wx all wall/gran granular {law} xplane 0.0 {side}",
                       f"fix wy all wall/gran granular {law} yplane 0.0 {side}",
                       "fix g all gravity 9.81 vector 0 0 -1"])
    ref = run_lammps(pos0, vel0, sim.lo, sim.hi, law, sim.dt, steps, walls)
    z_ours, z_ref = sim.b_pos[:, 2].mean(), ref[:, 3].mean()
    assert z_ours == pytest.approx(z_ref, rel=0.02)
    # Measured: mean height +1.1 %, 90th percentile +1.1 %, coordination -2 % against LAMMPS.
    assert np.percentile(sim.b_pos[:, 2], 90) == pytest.approx(np.percentile(ref[:, 3], 90), rel=0.025)
    d = np.linalg.norm(ref[:, None, 1:4] - ref[None, :, 1:4], axis=-1)
    coordination_ref = (np.count_nonzero(d < 2 * R) - len(ref)) / len(ref)
    assert sim.mean_contacts() == pytest.approx(coordination_ref, rel=0.1)
    assert sim.kinetic_energy() < 1e-6


def rigid_deck(law, dt, steps, extra=""):
    """One rigid body of the spheres in in.data on a wall z = 0."""
    return lmp.granular_deck(law, dt, 0.3 * R, f"""fix wz all wall/gran granular {law} zplane 0.0 NULL
{extra}
run {steps}
write_dump all custom final.txt id x y z vx vy vz omegax omegay omegaz""", rigid=True)


def test_clump_impact_matches_lammps_fix_rigid():
    """A 3-sphere clump (touching spheres in a line, so its mass and inertia are the sum of
    its spheres', as LAMMPS's fix rigid counts them) hits a wall tilted and spinning: one end
    strikes, the clump rocks onto the others. Centre-of-mass velocity and spin after 2 ms
    against fix rigid + fix wall/gran with the same law."""
    e, mu = 0.5, 0.4
    offsets = np.array([[-2 * R, 0.0, 0.0], [0.0, 0.0, 0.0], [2 * R, 0.0, 0.0]])
    tilt = 0.3  # rad about y: the +x end lowest
    rot = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])
    world = offsets @ rot.T
    com = np.array([0.0, 0.0, R * 1.02 - world[:, 2].min()])
    v, w = np.array([0.3, 0.1, -1.0]), np.array([5.0, -20.0, 8.0])
    q = (np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0)
    body = make_clump(offsets, np.full(3, R), 0, M.density, position=com, quaternion=q, velocity=v,
                      angular_velocity=w)
    box = ((-0.05, -0.05, -0.002), (0.05, 0.05, 0.05))
    wall = Plane((0, 0, 0), (0, 0, 1), 0)
    sim = Simulation([body], [wall], [M], {(0, 0): Interaction(e, mu)}, box,
                     engine_config(gravity=(0, 0, 0), time_step_fraction=0.05, rolling_model="none"))
    np.testing.assert_allclose(sim.s_pos, com + world, atol=1e-12)  # the same clump in both engines
    steps = int(round(2e-3 / sim.dt))
    sim.run(steps)
    law = lmp.granular_law(M.youngs_modulus, e, M.poisson_ratio, XT, mu)
    pos = com + world
    vel = v + np.cross(w, world)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp, "in.data")
        lmp.write_data(p, pos, vel, BED_DIAMETER, M.density, *box, omega=np.tile(w, (3, 1)))
        _, files = lmp.run_deck(rigid_deck(law, sim.dt, steps), {"in.data": p.read_text()})
    ref = lmp.read_dump(files["final.txt"])
    v_ref, w_ref = ref[:, 4:7].mean(0), ref[0, 7:10]
    assert np.linalg.norm(v_ref - v) > 0.5  # the impact changed the motion a lot
    # Measured: centre-of-mass velocity 0.9 %, spin 0.7 % of their size apart, the centre
    # 4.4 um (0.0017 R) after the strike and the rock onto the middle sphere. A 5 % error in
    # the inertia moves the velocity by 6 % of its size: this test catches it.
    np.testing.assert_allclose(sim.b_vel[0], v_ref, atol=0.02 * np.linalg.norm(v_ref))
    np.testing.assert_allclose(sim.b_omega[0], w_ref, atol=0.02 * np.linalg.norm(w_ref))
    np.testing.assert_allclose(sim.b_pos[0], ref[:, 1:4].mean(0), atol=4e-3 * R)


def test_clump_rolling_down_a_slope_matches_lammps_and_the_energy_balance():
    """A 3-sphere clump lying across a 30 deg slope (gravity tilted) rolls like a cylinder:
    all three spheres roll without slipping, so a = g sin(b) / (1 + I / (m R^2)) with
    I = 0.4 m R^2 about its long axis. zbgym and LAMMPS fix rigid after 0.1 s."""
    e, mu, b, g = 0.5, 0.5, np.radians(30), 9.81
    offsets = np.array([[0.0, -2 * R, 0.0], [0.0, 0.0, 0.0], [0.0, 2 * R, 0.0]])
    com = np.array([0.0, 0.0, R])
    gravity = np.array([g * np.sin(b), 0.0, -g * np.cos(b)])
    body = make_clump(offsets, np.full(3, R), 0, M.density, position=com)
    box = ((-0.05, -0.05, -0.002), (0.2, 0.05, 0.05))
    sim = Simulation([body], [Plane((0, 0, 0), (0, 0, 1), 0)], [M], {(0, 0): Interaction(e, mu)}, box,
                     engine_config(gravity=tuple(gravity), rolling_model="none"))
    steps = int(round(0.1 / sim.dt))
    sim.run(steps)
    law = lmp.granular_law(M.youngs_modulus, e, M.poisson_ratio, XT, mu)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp, "in.data")
        lmp.write_data(p, com + offsets, np.zeros((3, 3)), BED_DIAMETER, M.density, *box)
        gravity_fix = f"fix g all gravity {g:.10g} vector {np.sin(b):.12g} 0 {-np.cos(b):.12g}"
        _, files = lmp.run_deck(rigid_deck(law, sim.dt, steps, gravity_fix), {"in.data": p.read_text()})
    ref = lmp.read_dump(files["final.txt"])
    v_roll = g * np.sin(b) / 1.4 * sim.time
    # Measured: zbgym 0.024 % and LAMMPS 0.011 % below the loss-free v (the first contacts'
    # settling costs a little); the engines' v 0.013 %, spins 0.03 % apart; v = omega R to 0.04 %.
    assert sim.b_vel[0, 0] == pytest.approx(v_roll, rel=0.003)
    assert sim.b_vel[0, 0] == pytest.approx(ref[:, 4].mean(), rel=0.002)
    assert sim.b_omega[0, 1] == pytest.approx(ref[0, 8], rel=0.002)
    assert sim.b_omega[0, 1] == pytest.approx(sim.b_vel[0, 0] / R, rel=0.002)  # rolling, not sliding


@pytest.mark.parametrize("height", [10.0, 320.0])
def test_drop_rebound_on_silicone_matches_lammps(height):
    """The drop bench's sphere on the silicone (E* and G* of the pair through fix wall/gran's
    equivalent wall) at one time step in both: measured 1e-10 apart."""
    from zbgym.benches import drop

    ours = drop.run(conditions={"drop_height_mm": height}, config=EngineConfig(time_step=5e-6)).value
    assert ours == pytest.approx(lmp.drop_rebound_mm(height, dt=5e-6), rel=1e-8)


@pytest.mark.parametrize("height", [40.0, 160.0])
def test_clump_drop_rebound_matches_lammps_fix_rigid(height):
    """The drop bench with the shape effect (3 overlapping spheres, aspect ratio 1.5, a random
    orientation per seed: the union's mass and inertia, one end strikes and the clump spins
    off) against LAMMPS's fix rigid with the same body (zbgym.verify.lammps.clump_drop_rebound_mm).
    Measured: 0.0004-0.19 % apart at 10-320 mm. The same clump given its spheres' summed mass
    and inertia (fix rigid without infile) rebounds 28-99 % lower in these cases."""
    from dataclasses import replace

    from zbgym.benches import drop
    from zbgym.study import STUDY_GRANULE

    fraction = 0.05  # one step throughout, in both engines

    granule = replace(STUDY_GRANULE, aspect_ratio=1.5, spheres=3)
    for seed in (0, 2):
        rng = np.random.default_rng([seed, 1])  # the bench's draw: size, then orientation
        granule.draw_diameters(rng, 1)
        q = granule.orientation(rng)
        ours = drop.run(conditions={"drop_height_mm": height}, seed=seed, effects={"shape": 0.5},
                        config=EngineConfig(time_step_fraction=fraction)).value
        assert ours == pytest.approx(lmp.clump_drop_rebound_mm(height, 1.5, q, time_step_fraction=fraction), rel=5e-3)
    sphere = drop.run(conditions={"drop_height_mm": height}, config=EngineConfig(time_step_fraction=fraction)).value
    assert abs(ours - sphere) > 0.2 * sphere  # the shape, not the sphere, set the rebound


def test_exported_material_card_reproduces_the_drop_in_lammps(tmp_path):
    """`zbgym export lammps` of a calibrated card, its wall line run in LAMMPS on the drop
    bench, against zbgym's drop with the same card at the same time step."""
    from zbgym.benches import drop
    from zbgym.export import wall_law
    from zbgym.material import MaterialCard

    card = MaterialCard({"e_pw": 0.354, "mu_s_pw": 0.751, "mu_r_pw": 0.0632, "e_pp": 0.44, "mu_s_pp": 0.45,
                         "mu_r_pp": 0.077})
    law = wall_law(card)
    assert law.startswith("granular ")
    for height in (40.0, 160.0):
        ours = drop.run(conditions={"drop_height_mm": height}, material=card,
                        config=EngineConfig(time_step=5e-6)).value
        theirs = lmp.drop_rebound_mm(height, dt=5e-6, law=law[len("granular "):])
        assert ours == pytest.approx(theirs, rel=1e-6)
        # and the card's e_pw is what moves it: the study's e gives another rebound
        assert abs(ours - drop.run(conditions={"drop_height_mm": height},
                                   config=EngineConfig(time_step=5e-6)).value) > 0.5


def test_lammps_repose_refuses_a_fill_struck_off_at_the_rim():
    # zbgym strikes off a fill given by its height; the deck has no strike-off, so it must not
    # run a different procedure silently.
    from zbgym.benches import repose

    with pytest.raises(ValueError, match="struck off"):
        lmp.repose_run(repose.prepare(fidelity="tiny", conditions={"fill_height_mm": 40}), ranks=1)


def test_repose_procedure_runs_the_same_in_lammps():
    # The LAMMPS twin of the repose test (the speed race's deck): the same fill, time step and
    # laws, and the same procedure, so the cylinder stops at the same height, where the rim
    # clears the top of the fill (a deck that lifted from the wrong start, never stopped or
    # lost the fill would miss by centimetres).
    from zbgym.benches import repose

    z = repose.run(fidelity="tiny", seed=1)
    setup = repose.prepare(fidelity="tiny", seed=1)
    deck, _ = lmp.repose_deck(setup)
    assert f"timestep {setup.sim.dt:.12g}" in deck
    assert "newton off" in deck and "newton on" in lmp.repose_deck(setup, newton="on")[0]
    run = lmp.repose_run(setup, ranks=1)
    assert run["lifted_mm"] == pytest.approx(z.details["lifted_mm"], abs=2.0)
    assert run["lifted_mm"] < setup.tube_height * 1e3 - 10
    assert 0.2 * z.details["granules"] < run["granules"] <= len(setup.sim.b_pos)


def test_speed_race_runs_the_same_bed_in_lammps():
    """The race's LAMMPS deck (verify.lammps.bed_run, as scripts/bench_engine.py --vs-lammps
    runs it) is the same settled bed: two ranks split it side by side (grid 2 by 1 by 1), every
    granule kept, and after the deck's 500 + 300 steps its granules lie where zbgym's do (median
    0.0002 R apart, mean height 3e-5 relative). The bounds catch a broken deck: without its
    gravity the granules lie a median 0.019 R from zbgym's and the mean height 1.2e-2 higher;
    without its x walls the mean height is 1.7e-3 lower."""
    sim = bed_simulation(800)
    sim.run_for(0.3)
    run = lmp.bed_run(sim, 300, ranks=2)
    assert run["grid"] == "2 by 1 by 1" and run["atoms"] == 800 and run["steps"] == 300
    assert any(line.startswith("processors * * 1") for line in run["deck"].splitlines())
    sim.run(500 + 300)
    apart = np.linalg.norm(run["positions"] - sim.b_pos, axis=1) / R
    assert np.median(apart) < 0.005
    assert abs(run["positions"][:, 2].mean() / sim.b_pos[:, 2].mean() - 1) < 1e-4


def test_the_bed_race_takes_turns_and_reports_the_medians():
    # bed_race with rounds: zbgym, then each LAMMPS run, once per round from the bed's state at
    # that round; each round's ratio is its own zbgym rate over its own best LAMMPS rate, and the
    # race reports the medians (a swap of engines' windows or a mean would show here).
    from statistics import median

    from zbgym.verify import speed

    lines = []
    race = speed.bed_race(200, 60, ranks=(1,), rounds=3, log=lines.append)
    rounds = race["rounds"]
    assert len(rounds) == 3 and sum("round 2/3: LAMMPS 1 rank(s), newton off" in x for x in lines) == 1
    for r in rounds:
        best = max(r["lammps_1_rank_newton_on_particle_steps_per_s"], r["lammps_1_rank_newton_off_particle_steps_per_s"])
        assert r["lammps_best_particle_steps_per_s"] == best
        assert r["speedup_vs_best_lammps"] == pytest.approx(r["particle_steps_per_s"] / best, rel=1e-12)
    assert race["speedup_vs_best_lammps"] == median(r["speedup_vs_best_lammps"] for r in rounds)
    assert race["particle_steps_per_s"] == median(r["particle_steps_per_s"] for r in rounds)
    assert "pair_style granular" in race["lammps_deck_key_lines"] and race["lammps_version"].startswith("LAMMPS (")
    with pytest.raises(ValueError, match="rounds must be >= 1"):
        speed.bed_race(200, 60, rounds=0)


def test_scaling_fits_lammps_alike_from_the_same_beds():
    # scaling with lammps: at each size LAMMPS runs from zbgym's settled bed, the best of its runs
    # counts, and its exponent is fitted from its own seconds per step exactly as zbgym's is.
    from zbgym.verify import speed

    lines = []
    out = speed.scaling([200, 450], 0.05, 40, log=lines.append, lammps=True, ranks=(1,))
    rows = out["scaling"]
    assert [r["particles"] for r in rows] == [200, 450]
    for r in rows:
        assert r["lammps_best_ranks"] == 1 and r["lammps_best_newton"] in ("on", "off")
        assert r["lammps_seconds_per_step"] == pytest.approx(r["particles"] / r["lammps_particle_steps_per_s"], rel=1e-12)
        assert r["speedup_vs_best_lammps"] == pytest.approx(r["particle_steps_per_s"] / r["lammps_particle_steps_per_s"],
                                                            rel=1e-12)
        assert sum(f"{r['particles']:6d} granules: LAMMPS 1 rank(s)" in x for x in lines) == 2  # newton on, off
    expected = speed.cost_exponent([200, 450], [r["lammps_seconds_per_step"] for r in rows])
    # (its value is a timing: on a loaded machine two sizes this small can give any exponent, so
    # only the fit is checked, not the figure)
    assert out["lammps_exponent"] == expected and np.isfinite(expected)
    assert any(x.startswith("LAMMPS (best of 1 ranks at each size): cost per step ~ N^") for x in lines)
    assert out["lammps_version"].startswith("LAMMPS (") and "pair_style granular" in out["lammps_deck_key_lines"]


# -- the bench decks of `zbgym export lammps CARD --bench` (zbgym.decks) ----------------------
def _deck_card(effects=None, **over):
    from zbgym.material import MaterialCard
    from zbgym.study import STUDY_CALIBRATED

    return MaterialCard({**STUDY_CALIBRATED, "e_pw": 0.354, "mu_s_pw": 0.751, "mu_r_pw": 0.0632, **over},
                        effects=effects or {})


def test_the_drop_deck_of_a_sphere_card_gives_the_bench_observable(tmp_path, capsys):
    """The deck run as a user would (`zbgym export lammps CARD --bench drop --out DIR`, then
    `lmp -in in.deck`): its zbgym-observable line against `zbgym bench drop --material CARD`
    at the same (default) numerics. Measured: 1e-10 apart at 40 mm."""
    from zbgym.benches import drop
    from zbgym.cli import main
    from zbgym.decks import OBSERVABLE_LINE

    card = _deck_card()
    card.save(tmp_path / "m.json")
    for height in (40.0, 160.0):
        out = tmp_path / f"deck{height:g}"
        assert main(["export", "lammps", str(tmp_path / "m.json"), "--bench", "drop", "--out", str(out),
                     "--condition", f"drop_height_mm={height}"]) == 0
        log, _ = lmp.run_deck((out / "in.deck").read_text())
        (name, value), = OBSERVABLE_LINE.findall(log)
        ours = drop.run(conditions={"drop_height_mm": height}, material=card, config=EngineConfig()).value
        assert name == "rebound_height_mm" and float(value) == pytest.approx(ours, rel=1e-6)
    assert "rolling and twisting sds" in capsys.readouterr().out  # what is not exact, said


@pytest.mark.parametrize("seed", [0, 1])
def test_the_drop_deck_of_a_shape_card_runs_the_same_clump(seed):
    """A shape card's clump as a molecule template under fix rigid/small, turned as the
    bench turns it for `seed`, its union mass and inertia from the deck's infile. Without
    friction the engines agree to 2e-4 (measured 0.02 % and 0.003 % at seeds 0 and 1; a
    clump created turned at random, or its inertia summed over the overlaps, reads 7-83 %
    off). With friction alone, the clump's spin-off at impact: 0.001-0.06 % apart (seeds 0-3)
    with each contact acting where the softer surface gives way (on silicone, at the
    granule's surface, as LAMMPS's walls do); with the contact point a whole overlap inside the
    granule they read 9-12 % apart. With the card's rolling and twisting as well (type A in
    zbgym; sds in LAMMPS, its springs as stiff as the step carries): 0.003-0.03 % (springs of
    E* R_eff, sliding only after a turn of 0.05 rad per step at their frequency: up to 6 %)."""
    from zbgym.benches import drop
    from zbgym.decks import bench_deck, run_deck

    bare = _deck_card({"shape": 0.3}, mu_s_pw=0.0, mu_r_pw=0.0)
    ours = drop.run(material=bare, seed=seed, config=EngineConfig()).value  # the decks' numerics
    assert run_deck(bench_deck(bare, "drop", seed=seed)) == pytest.approx(ours, rel=1e-3)
    for card in (_deck_card({"shape": 0.3}, mu_r_pw=0.0), _deck_card({"shape": 0.3})):
        ours = drop.run(material=card, seed=seed, config=EngineConfig()).value
        assert run_deck(bench_deck(card, "drop", seed=seed)) == pytest.approx(ours, rel=2e-3)
        assert abs(ours - drop.run(material=bare, seed=seed, config=EngineConfig()).value) > 0.05 * ours


def test_the_drop_deck_runs_the_speed_dependent_restitution_and_jkr():
    """zbgym's power-law dashpot at exponent 0.2 (Kuwabara-Kono) is LAMMPS's viscoelastic
    damping, eta m* a v_n: measured 1e-7 apart at 10, 40 and 160 mm, where the same card's e
    falls with the speed (the rebounds are not those of constant e). JKR with it: LAMMPS's jkr
    at half the work of adhesion lets a stretched contact go at about half zbgym's separation,
    measured 0.47-0.62 % apart at 10-160 mm. JKR under EDEM's dashpot, which LAMMPS's
    coeff_restitution refuses for a cohesive model: viscoelastic matched at the reference speed
    only, 5-34 % apart (said in the deck)."""
    from zbgym.benches import drop
    from zbgym.decks import bench_deck, run_deck

    speed = _deck_card({"restitution_speed": 1.0})
    assert "damping viscoelastic" in bench_deck(speed, "drop").files["in.deck"]
    for height in (10.0, 160.0):
        c = {"drop_height_mm": height}
        ours = drop.run(conditions=c, material=speed, config=EngineConfig()).value
        assert run_deck(bench_deck(speed, "drop", c)) == pytest.approx(ours, rel=1e-6)
        assert abs(ours - drop.run(conditions=c, material=_deck_card(), config=EngineConfig()).value) > 0.05 * ours
    # a drawn granule of a size spread: its own mass in the dashpot (eta goes as m*^-0.6)
    spread = _deck_card({"restitution_speed": 1.0, "size_spread": 1.0})
    deck = bench_deck(spread, "drop", seed=1)
    result = drop.run(material=spread, seed=1, config=EngineConfig())
    assert abs(result.details["diameter_mm"] / (spread.granule.diameter * 1e3) - 1) > 0.05
    assert run_deck(deck) == pytest.approx(result.value, rel=1e-6)
    sticky = _deck_card({"cohesion": 0.5, "restitution_speed": 1.0})
    deck = bench_deck(sticky, "drop")
    assert " jkr " in deck.files["in.deck"] and "lets a stretched contact go" in deck.files["in.deck"]
    ours = drop.run(material=sticky, config=EngineConfig()).value
    assert run_deck(deck) == pytest.approx(ours, rel=0.01)
    assert abs(ours - drop.run(material=speed, config=EngineConfig()).value) > 0.1 * ours  # the adhesion acts


@pytest.mark.slow
def test_the_roll_deck_of_a_sphere_card_gives_the_bench_observable():
    """The roll deck (looks every 200 steps, at rest after 0.05 s below 0.1 mm/s, as the
    bench). LAMMPS's rolling is sds, elastic below type A's torque limit, its spring as stiff as
    the step carries: measured 0.006 % apart at 45 deg, 40 mm (about 90 s of LAMMPS), 0.005 % at
    15 mm (28 s), which this runs."""
    from zbgym.benches import roll
    from zbgym.decks import bench_deck, run_deck

    card = _deck_card()
    short = {"slope_length_mm": 15.0}  # a shorter roll: LAMMPS's share of CI halved
    assert run_deck(bench_deck(card, "roll", short)) == pytest.approx(
        roll.run(conditions=short, material=card, config=EngineConfig()).value, rel=1e-3)


@pytest.mark.slow
def test_the_roll_deck_of_a_shape_card_comes_to_rest_near_the_bench():
    """A clump on the roll bench in LAMMPS comes to rest (with type A's twisting limit: without
    it the clump kept circling) 2.5 % short of zbgym's at seed 0 from 40 mm, 2.1 % past it from
    15 mm, which this runs. Not the step (2.0 % apart at a quarter of it) nor the springs'
    stiffness (the same at a quarter and four times): type A opposes the whole relative spin up
    to one limit, while LAMMPS caps the rolling and the twisting parts each at that limit, and
    the twisting steers a clump's curving path (0.8 % apart without LAMMPS's twisting)."""
    from zbgym.benches import roll
    from zbgym.decks import bench_deck, run_deck

    card = _deck_card({"shape": 0.08})
    short = {"slope_length_mm": 15.0}
    assert run_deck(bench_deck(card, "roll", short)) == pytest.approx(
        roll.run(conditions=short, material=card, config=EngineConfig()).value, rel=0.03)


@pytest.mark.parametrize("effects", [{}, {"shape": 0.3}, {"size_spread": 0.5}], ids=["sphere", "shape", "sizes"])
def test_the_slip_deck_gives_the_bench_angle(effects):
    """The slip deck in the plate's frame (gravity turning at the plate's rate) against the
    bench's turning plate: the same board (glued as the bench glues it for the seed) slides
    at the same angle. Without rolling friction measured 0.003-0.005 % apart for the sphere, a
    0.3 shape and a 0.5 size spread (the frame's accelerations and the plate's start, left
    out, are that small); with this card's mu_r_pw 0.063 (sds in LAMMPS, type A in zbgym, on a
    board that rocks) 0.06-0.1 % apart at seed 0, mu_s_pw 0.751."""
    from zbgym.benches import slip
    from zbgym.decks import bench_deck, run_deck

    card = _deck_card(effects)
    assert run_deck(bench_deck(card, "slip", seed=1)) == pytest.approx(slip.run(material=card, seed=1).value,
                                                                       rel=2.5e-3)
    # and it moves with the friction: a deck at another mu_s_pw reads another angle
    other = _deck_card(effects, mu_s_pw=0.5)
    assert run_deck(bench_deck(other, "slip", seed=1)) == pytest.approx(slip.run(material=other, seed=1).value,
                                                                        rel=2.5e-3)


def test_the_repose_deck_is_the_benchs_fill_and_refuses_what_it_cannot_map():
    """The repose deck: the bench's fill for the seed (verify.lammps.repose_deck), spheres of
    one size or a spread or clumps, and, last, the pile's angle measured by zbgym's silhouette on the
    final positions and radii. Run on a 700-granule fill in a 40 mm cylinder lifted at 5 mm/s
    (docs/calibration.md): seeds 0-2, 22.6 deg in LAMMPS against 21.8 in zbgym; not run here
    (a pile takes half a minute to minutes)."""
    from zbgym.benches import repose
    from zbgym.decks import bench_deck

    card = _deck_card()
    c = {"n_granules": 700, "cylinder_diameter_mm": 40.0, "sheet_side_mm": 120.0, "lift_speed_mm_s": 5.0}
    deck = bench_deck(card, "repose", conditions=c, seed=3)
    text = deck.files["in.deck"]
    assert text.rstrip().splitlines()[-1] == "shell python3 -m zbgym.verify.pile_angle final.dump"
    assert "write_dump all custom final.dump id x y z radius" in text
    data = next(v for k, v in deck.files.items() if k != "in.deck")
    assert "700 atoms" in data  # the bench's fill
    # a size spread: each sphere's diameter, the fill's own
    sizes = _deck_card({"size_spread": 1.0})
    deck = bench_deck(sizes, "repose", conditions=c, seed=3)
    data = next(v for k, v in deck.files.items() if k != "in.deck")
    atoms = data.split("Atoms # sphere")[1].split("Velocities")[0].split()
    diameters = np.array(atoms[2::7], dtype=float)
    setup = repose.prepare(sizes.parameters, c, 3, sizes.engine_config(), "paper", sizes.granule)
    np.testing.assert_allclose(np.sort(diameters), np.sort(2 * setup.sim.s_radius), rtol=1e-9)
    assert np.ptp(diameters) > 0.1 * diameters.mean()
    assert "different sizes" in deck.files["in.deck"]  # the rolling limit's approximation, said
    # a shape: each clump a molecule of its spheres, the union's mass, centre and inertia in
    # fix rigid/small's infile, the fill's own places
    shaped = _deck_card({"shape": 0.3})
    deck = bench_deck(shaped, "repose", conditions=c, seed=3)
    setup = repose.prepare(shaped.parameters, c, 3, shaped.engine_config(), "paper", shaped.granule)
    sim = setup.sim
    text = deck.files["in.deck"]
    assert "atom_style hybrid sphere molecular" in text and "rigid/small molecule infile body.txt gravity g" in text
    assert "evaporate" in text and "molecule yes" in text and "ke/rigid" in text
    data = deck.files["fill.data"]
    atoms = np.array(data.split("Atoms # hybrid")[1].split("Velocities")[0].split(), dtype=float).reshape(-1, 8)
    np.testing.assert_allclose(atoms[:, 2:5], sim.s_pos, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(atoms[:, 7].astype(int) - 1, sim.s_body)  # molecule = body
    body = np.array(deck.files["body.txt"].split()[1:], dtype=float).reshape(-1, 20)
    assert len(body) == sim.n_bodies == 700 and len(atoms) == len(sim.s_radius) > 700
    np.testing.assert_allclose(body[:, 1], sim.b_mass, rtol=1e-12)
    np.testing.assert_allclose(body[:, 2:5], sim.b_pos, rtol=0, atol=1e-15)
    # an atom's density gives its clump the union's mass over the spheres' summed volume
    vol = 4 / 3 * np.pi * (atoms[:, 5] / 2) ** 3
    np.testing.assert_allclose(np.bincount(sim.s_body, vol * atoms[:, 6]), sim.b_mass, rtol=1e-9)
    # the world inertia (R I R^T: xx yy zz xy xz yz), the velocity and the angular momentum
    from zbgym.dem.simulation import _quat_matrix

    for b in (0, 350, 699):
        R = _quat_matrix(sim.b_quat[b])
        i = R @ np.linalg.inv(sim.b_inv_inertia[b]) @ R.T
        np.testing.assert_allclose(body[b, 5:11], [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]],
                                   rtol=1e-12, atol=1e-12 * i[0, 0])
        assert abs(i[0, 1]) > 1e-3 * i[0, 0]  # turned: the off-diagonal terms are tested too
    np.testing.assert_allclose(body[:, 11:14], sim.b_vel, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(body[:, 14:17], sim.b_angmom, rtol=1e-12, atol=1e-20)
    with pytest.raises(ValueError, match="default law"):
        bench_deck(_deck_card({"cohesion": 0.5}), "repose", conditions=c)
    with pytest.raises(ValueError, match="n_granules"):
        bench_deck(card, "repose", conditions={"fill_height_mm": 60.0})


@pytest.mark.slow  # a tiny frictional pile: 8-20 s
def test_the_pile_angle_of_a_dump_is_the_benchs_measure(tmp_path):
    """pile_angle reads a LAMMPS dump and measures it with the bench's silhouette: a zbgym
    pile written as a dump reads the bench's own angle."""
    from zbgym.benches import repose, silhouette
    from zbgym.verify.pile_angle import pile_angle

    res = repose.run({"mu_r_pp": 0.3, "mu_s_pp": 0.9, "e_pp": 0.1, "mu_r_pw": 0.3, "mu_s_pw": 0.9}, fidelity="tiny", seed=2)
    pos, r = res.positions, res.radius
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", str(len(pos)), "ITEM: BOX BOUNDS ff ff ff",
             "0 1", "0 1", "0 1", "ITEM: ATOMS id x y z"] + [f"{i + 1} {float(x)!r} {float(y)!r} {float(z)!r}" for i, (x, y, z) in
                                                          enumerate(pos)]
    angle = pile_angle("\n".join(lines) + "\n", r)
    assert angle == pytest.approx(res.value, rel=1e-12) and angle > 0  # the bench's own measure
    # the radii from the dump's fifth column, as the deck writes it, each with its atom (the
    # dump's rows shuffled: read_dump sorts them by id)
    radii = r * (1.0 + 0.3 * np.sin(np.arange(len(pos))))
    rows = [f"{line} {float(q)!r}" for line, q in zip(lines[9:], radii)]
    rows = [rows[k] for k in np.random.default_rng(0).permutation(len(rows))]
    varied = pile_angle("\n".join(lines[:8] + ["ITEM: ATOMS id x y z radius"] + rows) + "\n")
    assert varied == pytest.approx(np.mean([v.angle_deg for v in silhouette.measure(pos, radii)]), rel=1e-12)
    assert angle == pytest.approx(np.mean([v.angle_deg for v in silhouette.measure(pos, r)]), rel=1e-12)
