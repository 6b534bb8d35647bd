"""The diagnosis's surfaces: strength grids, each condition's granules, the repose's pooled
scatter, resampled surfaces and the interval's Monte Carlo error."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from zbgym.diagnosis import stats
from zbgym.diagnosis.stats import Model, fit
from zbgym.effects import EFFECTS as ALL_EFFECTS


# ---------------------------------------------------------------- repose's plumbing

@pytest.mark.parametrize("quick", [True, False])
@pytest.mark.parametrize("effect", list(ALL_EFFECTS))
def test_a_costly_tests_strength_grid_spans_the_same_range(effect, quick):
    """All tests share one strength, so repose's coarser grid must reach the same ends as the
    drop's (a non-nested effect's lowest node, or the sphere at 0) and be coarser."""
    from zbgym.diagnosis.surface import strength_nodes

    cheap, costly = strength_nodes(effect, quick), strength_nodes(effect, quick, "repose")
    assert max(costly) == max(cheap) and set(costly) <= set(cheap) | set(strength_nodes(effect, True))
    assert min(costly) == min(cheap) or ALL_EFFECTS[effect].nested
    assert len(costly) <= len(cheap) and (not quick or len(costly) <= 2)  # coarser: a quick grid's ends only


def test_each_condition_draws_its_own_granules_the_same_in_every_file():
    """A node's runs at two conditions must be other granules (the likelihood takes each
    condition's simulated mean as an independent estimate), and a condition's seeds must not
    depend on the file around it (files at the same conditions share their runs)."""
    from zbgym.diagnosis.surface import Plan, condition_seeds

    heights = [{"drop_height_mm": h} for h in (10.0, 20.0, 40.0, 80.0, 160.0, 320.0)]
    plan = Plan({"drop": heights}, ("shape",), quick=True)
    calls = [c for c in plan.calls() if c[2] == [{"shape": s} for s in (0.05, 0.25, 0.5, 1.0)]]
    assert len(calls) == 1
    seeds = calls[0][3]
    assert [len(s) for s in seeds] == [12] * 6
    assert len({x for s in seeds for x in s}) == 72  # no seed shared between heights
    other = Plan({"drop": heights[::-1][:3]}, ("shape",), quick=True)
    assert other.seeds("drop", 12) == seeds[::-1][:3]
    assert plan.runs() == sum(len(p) * len(e) * 6 * (12 if e[0] else 1) for _, p, e, _ in plan.calls())
    assert condition_seeds("roll", {"slope_angle_deg": 45.0, "slope_length_mm": 20.0}, 3) != \
        condition_seeds("roll", {"slope_angle_deg": 45.0, "slope_length_mm": 40.0}, 3)
    with pytest.raises(ValueError, match="runs per node must be 1 to 100"):
        condition_seeds("drop", heights[0], 101)


def test_repose_is_simulated_at_the_measured_fill_and_no_slower_than_the_fidelitys_lift():
    from zbgym.diagnosis.surface import bench_conditions

    measured = {"lift_speed_mm_s": 0.5, "cylinder_diameter_mm": 60.0, "fill_height_mm": 100.0, "sheet_side_mm": 180.0}
    sim = bench_conditions("repose", measured, "paper")
    assert sim["lift_speed_mm_s"] == 2.0 and sim["fill_height_mm"] == 100.0 and sim["cylinder_diameter_mm"] == 60.0
    assert sim["stiffness_scale"] == pytest.approx(0.1)
    assert bench_conditions("repose", {**measured, "lift_speed_mm_s": 8.0}, "fast")["lift_speed_mm_s"] == 8.0
    assert bench_conditions("drop", {"drop_height_mm": 40.0}) == {"drop_height_mm": 40.0}


def test_repose_surface_pools_each_nodes_scatter_over_the_parameter():
    """Three runs per node give a rough s.d.; repose's surface uses, per condition and
    strength, the runs' s.d. pooled over the parameter's nodes (degrees of freedom weighted)."""
    import pandas as pd

    from zbgym.diagnosis.surface import CALIBRATION, Surface, bench_conditions

    cal = CALIBRATION["repose"]
    cond = bench_conditions("repose", {"lift_speed_mm_s": 5.0, "cylinder_diameter_mm": 40.0, "fill_height_mm": 61.3,
                                       "sheet_side_mm": 120.0})
    rng = np.random.default_rng(0)
    rows, values = [], {}
    for j, mu in enumerate(cal.grid(True)):
        values[j] = 10 + 5 * j + rng.normal(0, 1.0 + j, size=3)
        rows += [{**cond, "status": "ok", "value": float(v), "parameters": json.dumps({"mu_r_pp": float(mu)}),
                  "effects": "{}"} for v in values[j]]
    s = Surface("repose", "none", pd.DataFrame(rows), [cond], quick=True)
    pooled = math.sqrt(np.mean([np.var(v, ddof=1) for v in values.values()]))
    assert s.node_sd[0, :, 0] == pytest.approx([pooled] * len(values))
    assert s.node_mean[0, :, 0] == pytest.approx([v.mean() for v in values.values()])


def test_repose_surface_from_three_runs_per_node_recovers_parameter_and_strength():
    """Repose's plumbing end to end on an analytic pile: angle = 5 + 3 ln(mu_r / 0.005) + an
    effect of 2 S deg at 40 mm and 6 S at 50 mm, with 0.5 deg run-to-run scatter, 3 runs per
    node, its quick grid (S = 0 and 1 only). The sphere cannot follow the two cylinders; the
    effect's strength and mu_r come back within their intervals."""
    import pandas as pd

    from zbgym.diagnosis.surface import CALIBRATION, Surface, bench_conditions

    cal, rng = CALIBRATION["repose"], np.random.default_rng(5)
    base = {"lift_speed_mm_s": 5.0, "fill_height_mm": 61.3, "sheet_side_mm": 120.0}
    conds = [bench_conditions("repose", {**base, "cylinder_diameter_mm": d}) for d in (40.0, 50.0)]

    def angle(mu, strength, d):
        return 5 + 3 * math.log(mu / 0.005) + strength * (2 if d == 40.0 else 6)

    rows = [{**c, "status": "ok", "value": angle(mu, st_, c["cylinder_diameter_mm"]) + 0.5 * rng.standard_normal(),
             "parameters": json.dumps({"mu_r_pp": float(mu)}), "effects": json.dumps({"cohesion": st_} if st_ else {})}
            for c in conds for mu in cal.grid(True) for st_ in (0.0, 0.05, 1.0) for _ in range(cal.seeds)]
    runs = pd.DataFrame(rows)
    n, noise = 10, 0.3
    y = np.array([[angle(0.03, 0.6, c["cylinder_diameter_mm"]) + math.hypot(noise, 0.5) * rng.standard_normal()
                   for _ in range(n)] for c in conds])
    data = {"repose": stats.TestData("repose", [{**base, "cylinder_diameter_mm": c["cylinder_diameter_mm"]} for c in conds],
                                     y.mean(1), y.var(1, ddof=1), np.full(2, float(n)), noise)}
    sphere = Model.build("none", {"repose": Surface("repose", "none", runs, conds, quick=True)}, data)
    effect = Model.build("cohesion", {"repose": Surface("repose", "cohesion", runs, conds, quick=True)}, data)
    sf, ef = fit(sphere), fit(effect)
    assert 2 * (ef.loglik - sf.loglik) > 10
    lo, hi = ef.interval
    assert lo <= 0.6 <= hi and hi - lo < 0.5
    assert float(cal.from_axis(ef.theta["repose"])) == pytest.approx(0.03, rel=0.3)
    assert effect.surfaces["repose"].node_sd.max() == pytest.approx(0.5, rel=0.4)  # pooled over 3 x 3 runs


def _noisy_pile_runs(rng, runs_per_node, sd=0.5):
    """Runs of an analytic pile (as below) on repose's quick grid, with seeds."""
    import pandas as pd

    from zbgym.diagnosis.surface import CALIBRATION, bench_conditions

    cal = CALIBRATION["repose"]
    base = {"lift_speed_mm_s": 5.0, "fill_height_mm": 61.3, "sheet_side_mm": 120.0}
    conds = [bench_conditions("repose", {**base, "cylinder_diameter_mm": d}) for d in (40.0, 50.0)]
    rows = [{**c, "seed": 100 * i + k, "status": "ok",
             "value": 5 + 3 * math.log(mu / 0.005) + st_ * (2 if c["cylinder_diameter_mm"] == 40.0 else 6)
             + sd * rng.standard_normal(),
             "parameters": json.dumps({"mu_r_pp": float(mu)}), "effects": json.dumps({"cohesion": st_} if st_ else {})}
            for i, c in enumerate(conds) for mu in cal.grid(True) for st_ in (0.0, 0.05, 1.0) for k in range(runs_per_node)]
    return pd.DataFrame(rows), conds, base


def test_a_candidates_simulated_mean_takes_its_own_runs_per_node_under_the_shared_scatter():
    """A nested candidate's surface holds the sphere's 3 piles at S = 0 and its own 2 at S > 0
    (Calibrated.candidate_seeds): under the sphere's scatter its simulated mean's variance is
    sd^2 / 3 at S = 0, sd^2 / 2 at its nodes and between them as the means are interpolated,
    never below the sphere's sd^2 / 3 (which the saturated bound assumes)."""
    from zbgym.diagnosis.sequential import shared_scatter
    from zbgym.diagnosis.surface import Surface

    runs, conds, base = _noisy_pile_runs(np.random.default_rng(2), 3)
    effects = runs["effects"].map(json.loads)
    runs = runs[(effects.map(len) == 0) | (runs["seed"] % 100 < 2)]  # a candidate's 2, the sphere's 3
    sphere = Surface("repose", "none", runs, conds, quick=True)
    cand = Surface("repose", "cohesion", runs, conds, quick=True)
    assert sphere.node_count.max() == 3 and set(np.unique(cand.node_count[:, :, 1:])) == {2}
    data = {"repose": stats.TestData("repose", [{**base, "cylinder_diameter_mm": c["cylinder_diameter_mm"]}
                                                for c in conds], np.array([12.0, 13.0]), np.array([0.3, 0.3]),
                                     np.full(2, 5.0), 0.3)}
    scatter = shared_scatter({"repose": sphere})
    m = Model.build("cohesion", {"repose": cand}, data, scatter=scatter)
    sd = scatter["repose"].sd[:, None, None]
    weight = (m.pred["repose"][2] - m.numerical["repose"][:, None, None]) / sd**2
    assert weight[:, :, 0] == pytest.approx(1 / 3) and weight[:, :, -1] == pytest.approx(1 / 2)
    assert np.all(weight >= 1 / 3 - 1e-12) and np.all(np.diff(weight, axis=2) >= -1e-12)
    with pytest.raises(ValueError, match="saturated bound"):
        scatter["repose"].applied(np.zeros((2, 1, 1)), np.full((2, 1, 1), 1 / 4))


def test_a_resampled_surface_draws_each_conditions_seeds_once_for_all_its_nodes():
    """A bootstrap sample of a surface's runs draws, per condition, its seeds with replacement,
    the same draw at every node of that condition (its nodes share their seeds) and another
    draw at each condition (theirs are independent). Every run's value here is its seed's
    number (0-5), so a node's resampled mean is the mean of the numbers drawn."""
    from zbgym.diagnosis.surface import Surface

    runs, conds, _ = _noisy_pile_runs(np.random.default_rng(1), 6)
    runs["value"] = (runs["seed"] % 100).astype(float)
    surface = Surface("repose", "cohesion", runs, conds, quick=True)
    assert np.all(surface.node_mean == 2.5) and np.all(surface.node_count == 6)
    moved = set()
    rng = np.random.default_rng(3)
    for _ in range(4):
        r = surface.resampled(rng)
        assert np.all(r.node_count == 6)
        for i in range(len(conds)):
            assert np.ptp(r.node_mean[i]) == 0.0  # one draw for all the condition's nodes
        moved.add(tuple(r.node_mean[:, 0, 0]))
    assert len(moved) == 4 and any(a != b for a, b in moved)  # new draws each time, per condition
    assert np.all(surface.node_mean == 2.5)  # the surface itself is left as it was


def test_the_strength_interval_carries_the_surfaces_monte_carlo_error():
    """With noisy surfaces (3 runs per node) the winner's interval widens beyond the profile
    likelihood's on each side; deterministic surfaces keep the profile interval."""
    from zbgym.diagnosis.surface import Surface

    rng = np.random.default_rng(5)
    runs, conds, base = _noisy_pile_runs(rng, 3)
    y = np.array([[5 + 3 * math.log(0.03 / 0.005) + 0.6 * (2 if c["cylinder_diameter_mm"] == 40.0 else 6)
                   + 0.6 * rng.standard_normal() for _ in range(10)] for c in conds])
    data = {"repose": stats.TestData("repose", [{**base, "cylinder_diameter_mm": c["cylinder_diameter_mm"]}
                                                for c in conds], y.mean(1), y.var(1, ddof=1), np.full(2, 10.0), 0.3)}
    model = Model.build("cohesion", {"repose": Surface("repose", "cohesion", runs, conds, quick=True)}, data)
    f = fit(model)
    interval, refits = stats.surface_interval(model, f, data, 60, np.random.default_rng(0))
    assert len(refits) == 60 and np.std(refits) > 0.01
    assert interval[0] < f.interval[0] and interval[1] > f.interval[1]
    assert interval[0] <= f.strength <= interval[1]
    exact, _, _ = _noisy_pile_runs(np.random.default_rng(5), 1, sd=0.0)
    model = Model.build("cohesion", {"repose": Surface("repose", "cohesion", exact, conds, quick=True)}, data)
    f = fit(model)
    interval, refits = stats.surface_interval(model, f, data, 60, np.random.default_rng(0))
    assert interval == f.interval and len(refits) == 0
