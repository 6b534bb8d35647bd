"""zbgym.verify.speed's helpers and the refusals of scripts/bench_engine.py's and
profile_engine.py's options (zbgym.verify.engine_commands; the timings themselves are
measurements, run by the scripts, never by a test)."""
import subprocess
import sys

import numpy as np
import pytest

from zbgym.dem.scenes import bed_simulation
from zbgym.verify import engine_commands, profile, speed
from zbgym.verify.engine_commands import OptionError

from .helpers import SCRIPTS


def test_cost_exponent_recovers_a_power_law():
    n = np.array([1000, 4000, 16000, 64000])
    assert speed.cost_exponent(n, 3e-9 * n) == pytest.approx(1.0, abs=1e-12)
    assert speed.cost_exponent(n, 2e-12 * n**1.3) == pytest.approx(1.3, abs=1e-12)
    assert speed.cost_exponent([4000], [1e-3]) is None


def test_storage_order_times_the_same_state_in_three_orders():
    out = speed.storage_order([200], settle=0.02, steps=5, rounds=2, log=lambda *_: None)
    rows = out["storage_order"]
    assert [r["order"] for r in rows] == ["lattice", "morton", "random"]
    assert all(len(r["rounds_particle_steps_per_s"]) == 2 and r["particle_steps_per_s"] > 0 for r in rows)
    # The same bed in each order: the same contacts.
    assert rows[0]["mean_contacts"] == pytest.approx(rows[1]["mean_contacts"], abs=0.05) == pytest.approx(rows[2]["mean_contacts"], abs=0.05)


def test_engine_bytes_grow_with_the_bed():
    small, large = bed_simulation(400), bed_simulation(1600)
    assert 0 < speed.engine_bytes(small) < speed.engine_bytes(large)
    assert speed.engine_bytes(large) / 1600 == pytest.approx(speed.engine_bytes(small) / 400, rel=0.3)


@pytest.mark.parametrize("options, names", [
    ({"steps": 0}, "--steps"),
    ({"vs_lammps": True, "rounds": 0}, "--rounds"),
    ({"ranks": "1,x"}, "--ranks"),
    ({"ranks": "0"}, "--ranks"),
    ({"scaling": "1000,lots"}, "--scaling"),
    ({"storage_order": "-5"}, "--storage-order"),
    ({"scaling": "1000", "sort": -1}, "--sort"),
    ({"sort": 5}, "--sort"),
    ({"repose": True, "seeds": 0}, "--seeds"),
])
def test_bench_engine_refuses_bad_input(options, names):
    with pytest.raises(OptionError) as err:
        engine_commands.bench(**options)
    assert names in str(err.value)


def test_the_profiles_lattice_has_no_contacts():
    """The bed's kernel is split by running the same spheres without contacts: the lattice
    must stay contact-free, walls or not."""
    for walls in (True, False):
        sim = profile.spread_lattice(300, walls)
        sim.run(200)
        assert sim.mean_contacts() == 0.0
        assert np.array_equal(sim.b_vel, np.zeros_like(sim.b_vel))


def test_repose_profile_times_the_same_evaluation():
    """Timing a repose evaluation by wrapping the simulation's methods leaves its result as it
    is, bit for bit, and the wrappers see the kernel's calls and the list rebuilds."""
    from zbgym.benches import repose

    cond = {"fill_height_mm": 20}
    plain = repose.run(fidelity="tiny", seed=3, conditions=cond)
    timed = profile.repose_breakdown(3, "tiny", conditions=cond)
    assert timed["angle_deg"] == plain.value and timed["steps"] == plain.details["steps"]
    assert 0.0 < timed["breakdown_s"]["step kernel"] < timed["seconds"]
    assert timed["kernel_calls"] > 0 and timed["rebuilds"] > 0


def test_the_process_profile_runs_the_same_bed_in_each_process():
    """Two spawned processes of one thread each run their own copy of the bed at once: the
    same bed, so the same bits in both, and every figure a rate."""
    r = profile.processes(64, 200, 1)
    assert r["same_bed_in_every_process"] is True
    assert set(r["particle_steps_per_s"]) == {"1 thread", "2 threads", "2 processes"}
    assert all(len(v) == 1 and np.isfinite(v[0]) and v[0] > 0 for v in r["particle_steps_per_s"].values())


def test_the_decomposition_profile_times_two_beds_that_do_not_interact():
    """Two beds side by side are the bed twice, the second shifted along x, and they do not
    interact: no pair or near-wall entry joins them (beds closer than the skin would); every
    figure is a rate."""
    from zbgym.dem.scenes import bed_lattice, beds_side_by_side

    one, two = beds_side_by_side(1, 50), beds_side_by_side(2, 50, gap=0.1)
    shift = bed_lattice(50)[1] + 0.1  # the bed's side and the gap
    assert two.n_bodies == 100 and two.walls[2].center[0] - two.walls[0].center[0] == pytest.approx(shift)
    assert np.array_equal(two.b_pos[:50], one.b_pos)
    assert np.allclose(two.b_pos[50:] - one.b_pos, [shift, 0.0, 0.0], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="gap > 0"):
        beds_side_by_side(2, 50, gap=0.0)
    assert not profile._beds_apart(beds_side_by_side(2, 50, gap=1e-4), 50)
    r = profile.decomposition(64, 200, 1, settle=0.05)
    assert r["beds_apart"] is True
    assert set(r["gain_of_second_thread"]) == {"one bed of 2N", "two beds of N", "one bed of N"}
    for rates in r["particle_steps_per_s"].values():
        assert all(len(v) == 1 and np.isfinite(v[0]) and v[0] > 0 for v in rates.values())


@pytest.mark.parametrize("parallel", [False, True])
def test_a_profiled_run_ends_on_the_kernels_bits_and_its_counters_add_up(parallel):
    from zbgym.dem import EngineConfig
    from zbgym.dem.state import P_MESHES
    from zbgym.verify import regions

    plain, counted = (bed_simulation(300, config=EngineConfig(parallel=parallel)) for _ in range(2))
    for sim in (plain, counted):
        sim.run_for(0.02)
    wall = regions.count(counted)
    plain.run(300)
    counted.run(300)
    for name in ("b_pos", "b_vel", "b_angmom", "pair_hist", "pair_out"):
        assert np.array_equal(getattr(plain, name), getattr(counted, name)), name
    assert counted.steps == plain.steps and counted.n_rebuilds == plain.n_rebuilds
    passes = wall[:len(regions.PASSES)]
    # Every pass but a call's first drift (which the fused drift replaces within a call) and
    # the mesh pass (a bed has no mesh) ran at every step; the passes lie within the calls.
    ran = np.ones(len(passes), dtype=bool)
    ran[[0, P_MESHES]] = False
    assert (passes[ran] > 0).all() and passes[P_MESHES] == 0 and passes.sum() < wall[regions.P_KERNEL]
    plain.profile_wall[:] = 0
    plain.run(10)
    assert not plain.profile_wall.any()  # not profiling: no counter moves


@pytest.mark.parametrize("options, names", [
    ({"regions": True, "steps": 50}, "--steps"),
    ({"regions": True, "repeats": 0}, "--repeats"),
    ({"processes": True, "particles": 4}, "--particles"),
    ({"decomposition": True, "repeats": 0}, "--repeats"),
    ({"host": True, "megabytes": 0}, "--megabytes"),
])
def test_profile_engine_refuses_bad_input(options, names):
    with pytest.raises(OptionError) as err:
        engine_commands.profile_engine(**options)
    assert names in str(err.value)


@pytest.mark.parametrize("script, argv, names", [
    ("bench_engine", ["--ranks", "0"], "--ranks"),
    ("profile_engine", ["--host", "--megabytes", "0"], "--megabytes"),
])
def test_the_scripts_print_a_refusal_and_exit_2(script, argv, names):
    run = subprocess.run([sys.executable, str(SCRIPTS / f"{script}.py"), *argv], capture_output=True, text=True)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.startswith("error:") and names in run.stderr and run.stderr.count("\n") == 1
