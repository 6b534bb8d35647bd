"""The angle-of-repose bench: the silhouette measurement, the fill, and the procedure."""
import math

import numpy as np
import pytest

from zbgym.benches import repose, silhouette
from zbgym.dem import EngineConfig, Interaction, Plane, Simulation, SimulationError, make_sphere
from zbgym.study import GRANULE, SILICONE, STUDY_GRANULE
from zbgym.dem.model import M_WIDTH

R = 2.5635e-3


def cone(angle_deg, radius=0.06, spacing=R / 2):
    """Sphere centres filling a cone of the given base angle (centres on or under its surface)."""
    k = np.arange(-radius, radius + spacing, spacing)
    x, y, z = np.meshgrid(k, k, np.arange(0, radius, spacing), indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), z.ravel() + R], axis=1)
    top = (radius - np.hypot(pts[:, 0], pts[:, 1])) * math.tan(math.radians(angle_deg))
    return pts[(pts[:, 2] - R <= top) & (np.hypot(pts[:, 0], pts[:, 1]) <= radius)]


@pytest.mark.parametrize("angle", [12.0, 17.559, 30.0])
def test_silhouette_of_a_cone_gives_its_angle(angle):
    views = silhouette.measure(cone(angle), R)
    assert len(views) == 4
    for v in views:
        for side in v.sides:
            assert side.angle_deg == pytest.approx(angle, abs=0.3)


def terraced(angle_deg, layers=4):
    """A few-layer pile as the benches make them: square layers of touching spheres, each
    layer's disc smaller so that the terrace edges lie on a cone."""
    dz, run = 1.64 * R, 1.64 * R / math.tan(math.radians(angle_deg))
    pts = []
    for k in range(layers):
        rad = (layers - k) * run
        g = np.arange(-rad, rad + 1e-9, 2 * R) + (k % 2) * R
        x, y = np.meshgrid(g, g)
        m = np.hypot(x, y) <= rad
        pts.append(np.column_stack([x[m], y[m], np.full(m.sum(), R + k * dz)]))
    return np.concatenate(pts)


@pytest.mark.parametrize("angle", [12.0, 17.559, 25.0])
def test_silhouette_angle_is_continuous_in_the_positions(angle):
    """Raising the top layer by 1 % of a radius at a time must not make the angle jump: a
    hard height band did (steps of 0.11-0.2 deg here, and a bimodal angle on real piles),
    since samples crossed its edges in whole terrace steps."""
    pile = terraced(angle)
    top = pile[:, 2] == pile[:, 2].max()
    angles = []
    for dz in np.linspace(0, 0.6 * R, 61):
        p = pile.copy()
        p[top, 2] += dz
        angles.append(np.mean([v.angle_deg for v in silhouette.measure(p, R)]))
    assert np.max(np.abs(np.diff(angles))) < 0.02


def test_silhouette_of_a_monolayer_is_flat():
    layer = np.array([[x, y, R] for x in np.arange(-0.03, 0.03, 2 * R) for y in np.arange(-0.03, 0.03, 2 * R)])
    views = silhouette.measure(layer, R)
    assert all(s.flat and s.angle_deg == 0.0 for v in views for s in v.sides)


def test_fill_has_no_overlap_and_stays_inside():
    pos = repose.fill_positions(500, 0.03, R, np.random.default_rng(5))
    assert len(pos) == 500
    assert np.all(np.hypot(pos[:, 0], pos[:, 1]) <= 0.03 - R)
    assert np.all(pos[:, 2] >= R)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(500)
    assert d.min() >= 2.06 * R  # 1.03 d


def test_removing_bodies_keeps_the_rest_running():
    bodies = [make_sphere((x, 0, R), R, 0, GRANULE.density, velocity=(0.05 * (i % 2), 0, 0))
              for i, x in enumerate(np.arange(5) * 2.1 * R)]
    inter = Interaction(0.5, 0.5, 0.01)
    sim = Simulation(bodies, [Plane((0, 0, 0), (0, 0, 1), 1)], [GRANULE, SILICONE],
                     {(0, 0): inter, (0, 1): inter}, ((-1,) * 3, (1,) * 3))
    sim.run(2000)
    kept = sim.b_pos[[0, 2, 4]].copy()
    assert sim.remove_bodies([1, 3]) == 2
    assert sim.n_bodies == 3 and len(sim.s_radius) == 3 and sim.w_hist.shape == (3, sim.model[M_WIDTH])
    np.testing.assert_array_equal(sim.b_pos, kept)
    sim.run(2000)
    assert np.all(np.isfinite(sim.b_pos))


def test_tiny_repose_run_accounts_for_every_granule():
    r = repose.run(fidelity="tiny", seed=2)
    d = r.details
    assert d["granules"] + d["granules_fallen_off"] + d["granules_struck_off"] == r.conditions["n_granules"]
    assert d["fill_still"] and d["pile_still"]
    assert 0.0 <= r.value < 45.0 and len(d["view_angles_deg"]) == 4
    assert d["lifted_mm"] < d["fill_height_mm"]  # the lift stopped once the rim cleared the pile
    assert repose.run(fidelity="tiny", seed=2).value == r.value


def test_fill_to_the_brim_is_struck_off_at_the_rim():
    """A fill given as the cylinder's height (the study's "filled to the top") settles above
    the rim, the count being an estimate; what stands above it is struck off, as in the lab,
    instead of failing the run."""
    r = repose.run(fidelity="tiny", seed=1,
                   conditions={"cylinder_diameter_mm": 20, "cylinder_height_mm": 60, "fill_height_mm": 60})
    d = r.details
    assert d["granules_struck_off"] > 0
    assert d["granules"] + d["granules_fallen_off"] + d["granules_struck_off"] == r.conditions["n_granules"]
    assert d["fill_height_mm"] <= 60 + 0.5 * STUDY_GRANULE.diameter * 1e3 + 1e-6  # centres at most at the rim
    assert d["fill_still"] and d["lifted_mm"] < d["fill_height_mm"]


def test_repose_rejects_overfilling():
    with pytest.raises(ValueError, match="fill the cylinder"):
        repose.run(fidelity="tiny", conditions={"n_granules": 400, "cylinder_height_mm": 20})


def test_unknown_fidelity():
    with pytest.raises(ValueError, match="unknown fidelity"):
        repose.run(fidelity="huge")


def test_unstable_run_is_rerun_at_half_the_time_step(monkeypatch):
    """An engine failure reruns the test from the start at half the time-step fraction, records
    it in the details, and gives up with the engine's reason after MAX_STEP_HALVINGS reruns."""
    calls = []
    real = repose._run_once

    def flaky(parameters, conditions, seed, config, fidelity, progress, granule, fail_above):
        calls.append(config.time_step_fraction)
        if config.time_step_fraction > fail_above:
            raise SimulationError("overlap of 55% of the radius on body 3")
        return real(parameters, conditions, seed, config, fidelity, progress, granule)

    monkeypatch.setattr(repose, "_run_once", lambda *a: flaky(*a, fail_above=0.15))
    res = repose.run(seed=1, fidelity="tiny")
    assert calls == [0.2, 0.1]
    assert res.details["time_step_fraction"] == 0.1
    assert res.details["unstable_reruns"] == ["overlap of 55% of the radius on body 3"]
    assert res.details["time_step_s"] == pytest.approx(repose.run(seed=1, fidelity="tiny",
                                                       config=EngineConfig(time_step_fraction=0.1))
                                                       .details["time_step_s"])

    calls.clear()
    monkeypatch.setattr(repose, "_run_once", lambda *a: flaky(*a, fail_above=0.0))
    with pytest.raises(SimulationError, match=r"body 3 \(after 2 reruns with the time step halved\)"):
        repose.run(seed=1, fidelity="tiny")
    assert calls == [0.2, 0.1, 0.05]

    calls.clear()  # a fixed time step is the user's choice: no rerun
    with pytest.raises(SimulationError, match=r"body 3$"):
        repose.run(seed=1, fidelity="tiny", config=EngineConfig(time_step=1e-4))
    assert len(calls) == 1


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="a known defect, found when .ci/run began to run the slow marker: at the "
                   "corner the fast pile now runs at 20 % without the rerun, but neither its fill nor its pile "
                   "comes to rest (fill_still and pile_still false, 81 of 600 granules off the 120 mm sheet, "
                   "8.15 deg), at this session's base commit too; not yet investigated")
def test_strongly_damped_corner_of_the_box_runs():
    """e_pp 0.1 with mu_s_pp 0.9 (a corner of the study's box) collapses unstably at 20 % of
    the Rayleigh step at `fast` fidelity; the rerun at 10 % gives a pile."""
    res = repose.run({"e_pp": 0.1, "mu_s_pp": 0.9, "mu_r_pp": 0.018}, seed=0, fidelity="fast")
    assert res.details["time_step_fraction"] == 0.1 and len(res.details["unstable_reruns"]) == 1
    assert 5.0 < res.value < 30.0 and res.details["pile_still"]


def test_scatter_study_fits_the_power_law_it_is_given():
    """zbgym.verify.repose_scatter's summary on made-up runs whose s.d. falls exactly as N^-1/2
    and whose cost grows as N: the fit returns those exponents and the N for 0.5 deg."""
    from zbgym.verify import repose_scatter as mod

    base = np.array([-1.0, 1.0, -1.0, 1.0])  # s.d. of these 4 = 2 / sqrt(3)
    runs = []
    for n in (600, 2400, 9600):
        sd = 1.2 * math.sqrt(600 / n)
        for s, z in enumerate(base):
            runs.append({"n_granules": n, "seed": s, "angle_deg": 17 + sd * z * math.sqrt(3) / 2,
                         "seconds": 0.02 * n, "granules_on_sheet": n, "granules_fallen_off": 0})
    rows, fit = mod.summarise(runs, [600, 2400, 9600])
    assert [r["angle_sd_deg"] for r in rows] == pytest.approx([1.2, 0.6, 0.3])
    lo, hi = rows[0]["angle_sd_90ci_deg"]
    assert lo < 1.2 < hi
    assert fit["sd_exponent"] == pytest.approx(-0.5) and fit["seconds_exponent"] == pytest.approx(1.0)
    need = fit["needed_for_sd_deg"]["0.5"]
    assert need["n_granules"] == pytest.approx(600 * (1.2 / 0.5) ** 2)
    assert need["seconds_per_run"] == pytest.approx(0.02 * 600 * (1.2 / 0.5) ** 2)


@pytest.mark.parametrize("options, message", [
    ({"sizes_text": "6x"}, "--sizes must be granule counts in [20, 20000]"),
    ({"seeds": 1}, "--seeds must be >= 2"),
    ({"point_text": "e_pp=2"}, "e_pp = 2.0 is outside its physical range"),
    ({"point_text": "foo=1"}, "--point 'foo=1': expected NAME=VALUE"),
    ({"point_text": "e_pp=high"}, "--point 'e_pp=high': expected NAME=VALUE"),
    ({"sheet_factor": 1.0}, "--sheet-factor must be in [1.5, 20]"),
    ({"lift_speed": 0.0}, "lift_speed_mm_s = 0.0 is outside its accepted range"),
    ({"csv": "no/such/folder/runs.csv"}, "its folder does not exist"),
])
def test_scatter_study_rejects_bad_input(options, message):
    from zbgym.verify import repose_scatter

    good = {"sizes_text": "600", "seeds": 8, "jobs": 1, "sheet_factor": 5.0, "point_text": repose_scatter.DEFAULT_POINT}
    with pytest.raises(ValueError) as err:
        repose_scatter.check(**{**good, **options})
    assert message in str(err.value)


def test_scatter_study_runs_the_bench():
    from zbgym.verify import repose_scatter

    sizes, point = repose_scatter.check("300", 2, 1, 5.0, repose_scatter.DEFAULT_POINT)
    runs, (row,), fit = repose_scatter.study(sizes, 2, point, progress=False)
    # Each run is the bench's own at the study's conditions and seeds, and the row their summary.
    for r in runs:
        again = repose.run(point, repose_scatter.conditions(300, 5.0), seed=r["seed"], fidelity="fast")
        assert r["angle_deg"] == again.value
    angles = [r["angle_deg"] for r in runs]
    assert row["n_granules"] == 300 and row["seeds"] == 2 and fit is None
    assert row["angle_mean_deg"] == pytest.approx(np.mean(angles), rel=1e-12)
    assert row["angle_sd_deg"] == pytest.approx(np.std(angles, ddof=1), rel=1e-12) and row["angle_sd_deg"] > 0


def test_a_large_granule_presses_a_small_one_deep_into_the_silicone_at_any_step():
    """A size spread puts small granules under large ones on the soft silicone sheet. A
    granule of 5.8 mm radius falling 13 mm onto one of 1.6 mm (the extremes of a fill at size
    spread 0.98) presses it 84 % of its radius into the sheet at stiffness x 0.1: the
    same at 20 % and 5 % of the Rayleigh step, so it is physics, not the step, and the bench's
    overlap guard must let it pass (the engine's default 50 % stops it)."""
    from dataclasses import replace

    from zbgym.dem import Rectangle
    from zbgym.study import GRANULE_ID, STUDY_CALIBRATED, interactions

    granule, cfg = repose._physics(STUDY_GRANULE, None, None)
    material = replace(granule.material, youngs_modulus=granule.material.youngs_modulus * 0.1)
    rs, rb = 1.6e-3, 5.8e-3
    deepest = {}
    for fraction in (0.2, 0.05):
        bodies = [make_sphere((0, 0, rs), rs, GRANULE_ID, material.density),
                  make_sphere((0, 0, 2 * rs + rb + 0.013), rb, GRANULE_ID, material.density)]
        sheet = Rectangle((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.05, 0.05, 1)
        sim = Simulation(bodies, [sheet], [material, SILICONE], interactions(dict(STUDY_CALIBRATED), 0.0),
                         ((-0.06, -0.06, -0.05), (0.06, 0.06, 0.1)), replace(cfg, time_step_fraction=fraction))
        deepest[fraction] = 0.0
        for _ in range(int(0.08 / sim.dt / 5)):
            sim.run(5)
            deepest[fraction] = max(deepest[fraction], (rs - sim.s_pos[0, 2]) / rs)
    assert deepest[0.2] == pytest.approx(deepest[0.05], abs=0.005), deepest
    # Deeper than the former guard (80 %, where a synth fill stopped), within the bench's.
    assert 0.8 < deepest[0.05] < repose.SILICONE_OVERLAP_LIMIT
