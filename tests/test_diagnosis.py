"""The diagnosis: its numerics, its statistics on analytic response surfaces, and end to end on
synthetic files."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as st

from zbgym.benches import drop
from zbgym.cli import main
from zbgym.diagnosis import diagnose, stats
from zbgym.diagnosis.stats import Model, fit, heldout, lack_of_fit, pool
from zbgym.dem import EngineConfig
from zbgym.effects import EFFECTS as ALL_EFFECTS
from zbgym.measurements import read_measurements, write_measurements
from zbgym.synth import NOISE_SD, synthesize
from zbgym.verify.numerics import jitter
from .helpers import SCRIPTS


# ---------------------------------------------------------------- numerics below the noise

def _se(test):
    return NOISE_SD[test] / math.sqrt(5)  # of a 5-repeat mean at the default noise


def test_the_diagnosis_drop_numerics_put_the_step_error_well_below_the_noise():
    """At the diagnosis's numerics (the impact at 0.5 % of Rayleigh) every rebound from 10 to
    320 mm, over e_pw, is within 0.15 standard errors of a 5-repeat mean of its value with the
    impact at a quarter of that step; at one step of 5 % it is not (measured 0.11 at most,
    against 0.64)."""
    worst_new = worst_old = 0.0
    reference = EngineConfig(impact_time_step_fraction=drop.IMPACT_TIME_STEP_FRACTION / 4)
    for e in (0.2, 0.437, 0.8):
        for height in (10.0, 40.0, 160.0, 320.0):
            def rebound(config):
                return drop.run({"e_pw": e}, {"drop_height_mm": height}, config=config).value

            fine = rebound(reference)
            worst_new = max(worst_new, abs(rebound(drop.CONVERGED) - fine) / _se("drop"))
            worst_old = max(worst_old, abs(rebound(EngineConfig(time_step_fraction=0.05)) - fine) / _se("drop"))
    assert worst_new < 0.15 < 0.3 < worst_old


def test_the_diagnosis_drop_numerics_are_smooth_in_the_parameter():
    """A contact that ends within a step errs by where in the step it ends, so at one coarse
    step the rebound jitters with e_pw, and the sphere's surface, interpolated between its
    nodes, then misses its own bench (docs/diagnosis.md, "False alarms"). Measured from 320 mm
    over e_pw 0.42-0.46: 0.06 standard errors at most at the diagnosis's numerics, 0.44 at one
    step of 5 %."""
    es = np.linspace(0.42, 0.46, 21)

    def scanned(config):
        return jitter(es, [drop.run({"e_pw": float(e)}, {"drop_height_mm": 320.0}, config=config).value
                            for e in es]) / _se("drop")

    assert scanned(drop.CONVERGED) < 0.1 < 0.3 < scanned(EngineConfig(time_step_fraction=0.05))


@pytest.mark.parametrize("effect", ["shape", "air_drag"])
def test_the_drops_flights_at_the_default_step_lose_nothing(effect):
    """The diagnosis's drop flies at the default step and takes the impact at a finer one; a
    clump's flight turns it and drag bends it, so its apex is stepped: within 0.05 standard
    errors of the same drop at the impact step throughout (measured 0.02 at most)."""
    throughout = EngineConfig(time_step_fraction=drop.IMPACT_TIME_STEP_FRACTION)
    for seed in (1, 2):
        ours, fine = (drop.run(conditions={"drop_height_mm": 320.0}, seed=seed, effects={effect: 0.5}, config=c).value
                      for c in (drop.CONVERGED, throughout))
        assert abs(ours - fine) / _se("drop") < 0.05


def test_the_diagnosis_roll_numerics_are_smooth_in_the_parameter_and_converged():
    """The roll's hops at the slope's foot at a finer step (roll.CONVERGED): over mu_r_pw the
    120 mm distance jitters by 0.02 standard errors at most, against 0.37 at the default step
    throughout, and lies within 0.1 of its value with the foot at a quarter of that step."""
    from zbgym.benches import roll

    mus = np.exp(np.linspace(math.log(0.0125), math.log(0.0148), 15))

    def distances(config, length=120.0, mu=mus):
        return [roll.run({"mu_r_pw": float(m)}, {"slope_length_mm": length}, config=config).value for m in mu]

    new, old = distances(roll.CONVERGED), distances(None)
    assert jitter(np.log(mus), new, log=True) / _se("roll") < 0.1
    assert jitter(np.log(mus), old, log=True) / _se("roll") > 0.25
    reference = EngineConfig(impact_time_step_fraction=roll.IMPACT_TIME_STEP_FRACTION / 4)
    for length in (40.0, 120.0):
        ours, fine = distances(roll.CONVERGED, length, mus[::7]), distances(reference, length, mus[::7])
        assert np.max(np.abs(np.subtract(ours, fine))) / _se("roll") < 0.1


# ---------------------------------------------------------------- statistics

def test_pooling_repeats_and_summaries_is_exact():
    t = read_measurements("""test,drop_height_mm,observable,value,mean,sd,n
drop,40,rebound_height_mm,5.0,,,
drop,40,rebound_height_mm,6.0,,,
drop,40,rebound_height_mm,,4.0,0.5,3
drop,80,rebound_height_mm,,9.0,,5""".splitlines(), "m.csv")
    d = pool("drop", t.to_dict("records"), 0.2)
    values = [5.0, 6.0] + [4.0] * 3
    # Three summary repeats with mean 4 and s.d. 0.5 add 2 x 0.25 to the sum of squares.
    m2 = sum((v - np.mean(values)) ** 2 for v in values) + 2 * 0.25
    assert d.ybar[0] == pytest.approx(np.mean(values)) and d.n[0] == 5
    assert d.s2[0] == pytest.approx(m2 / 4)
    assert d.ybar[1] == 9.0 and math.isnan(d.s2[1]) and not d.has_s[1]


def test_condition_likelihood_is_the_normal_and_chi2_densities():
    d = stats.TestData("drop", [{"drop_height_mm": 40.0}], np.array([5.0]), np.array([0.09]), np.array([5.0]), 0.2)
    mean = np.array([[[4.8], [5.1]]])  # one condition, two parameter values, one strength
    sd = np.array([[[0.1], [0.0]]])
    ll = stats.condition_terms(d, mean, sd, sd**2 / 4)[0, :, 0]
    expected = []
    for mu, s in [(4.8, 0.1), (5.1, 0.0)]:
        v = 0.2**2 + s**2
        expected.append(st.norm.logpdf(5.0, mu, math.sqrt(v / 5 + s**2 / 4))
                        + st.chi2.logpdf(4 * 0.09 / v, 4) + math.log(4 / v))  # density of s^2, not of the chi2
    # Up to a constant that does not depend on the model: compare the two models.
    assert ll[0] - ll[1] == pytest.approx(expected[0] - expected[1], abs=1e-9)
    assert ll[0] - ll[1] != pytest.approx(0.0, abs=0.1)


def test_heavy_tailed_scatter_gives_the_spread_satterthwaites_degrees_of_freedom():
    """With the model's scatter of excess kurtosis k, the spread term is the density of s^2
    where d s^2 / v ~ chi2_d, d = (n - 1) / (1 + (n - 1) k_y / (2 n)), k_y = k (sd^2 / v)^2."""
    d = stats.TestData("drop", [{"drop_height_mm": 40.0}], np.array([5.0]), np.array([2.0]), np.array([5.0]), 0.2)
    mean = np.array([[[5.0], [5.0]]])
    sd = np.array([[[1.0], [2.0]]])  # two models, same mean, different scatter
    kurt = 10.0
    ll = stats.condition_terms(d, mean, sd, np.zeros_like(sd), kurtosis=kurt)[0, :, 0]
    expected = []
    for s in (1.0, 2.0):
        v = 0.2**2 + s**2
        dof = 4 / (1 + 4 * kurt * (s * s / v) ** 2 / 10)
        assert dof < 4 / 2  # heavy tails: the spread of 5 repeats tells less than 2 degrees of freedom
        expected.append(st.norm.logpdf(5.0, 5.0, math.sqrt(v / 5)) + st.chi2.logpdf(dof * 2.0 / v, dof)
                        + math.log(dof / v))
    assert ll == pytest.approx(expected, abs=1e-9)  # the whole density: d differs between the models
    gauss = stats.condition_terms(d, mean, sd, np.zeros_like(sd))[0, :, 0]
    assert abs((gauss[1] - gauss[0]) - (ll[1] - ll[0])) > 0.1  # the kurtosis changes the comparison


@pytest.mark.parametrize("kurt", [0.0, 10.0])
def test_the_bootstraps_summed_likelihood_is_the_sum_over_conditions(kurt):
    # Four conditions (one a summary without a spread, one a single repeat), a probe beyond
    # them, draws near and far from the model: the matrix-product form adds up the same terms.
    rng = np.random.default_rng(7)
    conds = [{"drop_height_mm": h} for h in (10.0, 40.0, 80.0, 160.0)]
    d = stats.TestData("drop", conds, np.array([2.0, 5.0, 9.0, 17.0]), np.array([0.05, np.nan, 0.3, 0.5]),
                       np.array([5.0, 5.0, 1.0, 4.0]), 0.2)
    mean = d.ybar[:, None, None] * (1 + 0.1 * rng.standard_normal((4, 30, 7)))
    mean = np.concatenate([mean, np.full((1, 30, 7), 40.0)])  # a probe condition, not measured
    sd = 0.3 * rng.random((5, 30, 7))
    mean_var = sd**2 / 12
    ybar = d.ybar + rng.standard_normal((9, 4)) * np.array([0.1, 0.1, 3.0, 0.1])
    s2 = np.where(d.has_s, rng.chisquare(4, (9, 4)) * 0.1, np.nan)
    whole = stats.condition_terms(d, mean, sd, mean_var, ybar=ybar, s2=s2, kurtosis=kurt).sum(axis=1)
    summed = stats.SummedTerms(d, mean, sd, mean_var, kurt)(ybar, s2)
    assert summed.shape == (9, 30, 7)
    assert np.allclose(summed, whole, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("kurt", [0.0, 10.0])
def test_spread_deviance_is_twice_the_spread_likelihood_below_its_best(kurt):
    """The gap scores a spread with the degrees of freedom the likelihood gives it: the
    deviance is 2 (max over v - value at v) of the spread term with d held, so a heavy-tailed
    scatter (fewer degrees of freedom) makes the same spread mismatch cost less."""
    s2, n, noise, sd = 2.0, 5.0, 0.2, 1.0
    d = stats.TestData("drop", [{"drop_height_mm": 40.0}], np.array([5.0]), np.array([s2]), np.array([n]), noise)
    v = noise**2 + sd**2
    dof = stats.spread_dof(n, sd, v, kurt)

    def spread_ll(var):
        return st.chi2.logpdf(dof * s2 / var, dof) + math.log(dof / var)

    expected = 2 * (spread_ll(s2) - spread_ll(v))
    assert stats.spread_deviance(d, np.array([sd]), kurt) == pytest.approx(expected, rel=1e-9)
    if kurt:
        assert stats.spread_deviance(d, np.array([sd]), kurt) < 0.5 * stats.spread_deviance(d, np.array([sd]))
    check = stats.spread_check(d, np.array([sd]), kurt)
    assert check["dof"] == pytest.approx(dof) and check["p_too_wide"] == pytest.approx(st.chi2.sf(dof * s2 / v, dof))


@pytest.mark.parametrize("draw, excess", [("normal", 0.0), ("laplace", 3.0), ("exponential", 6.0)])
def test_pooled_kurtosis_of_node_runs(draw, excess):
    """Nodes of 12 runs at different scales (as a surface's nodes are): the pooled estimate
    recovers the distribution's excess kurtosis."""
    from zbgym.diagnosis.surface import pooled_excess_kurtosis

    rng = np.random.default_rng(0)
    groups = [getattr(rng, draw)(size=12) * scale for scale in rng.uniform(0.5, 2.0, size=3000)]
    assert pooled_excess_kurtosis(groups) == pytest.approx(excess, abs=0.1 + 0.15 * excess)
    assert pooled_excess_kurtosis([[1.0, 2.0, 3.0]]) == 0.0  # fewer than 4 runs: not estimated


def test_lack_of_fit_f_is_the_textbook_one():
    d = stats.TestData("drop", [{}] * 3, np.array([1.0, 2.0, 4.0]), np.array([0.04, 0.09, 0.01]), np.array([4.0, 4.0, 4.0]), 0.2)
    mu = np.array([1.1, 2.0, 3.6])
    out = lack_of_fit(d, mu, np.zeros(3), np.zeros(3), fitted=1)
    ss_lof = 4 * (0.01 + 0 + 0.16)
    ss_pe = 3 * (0.04 + 0.09 + 0.01)
    f = (ss_lof / 2) / (ss_pe / 9)
    assert out["f"] == pytest.approx(f) and out["f_dof"] == [2, 9]
    assert out["f_p_value"] == pytest.approx(st.f.sf(f, 2, 9))


class AnalyticSurface:
    """mean = x (1 + a S (x - 3)) + S b at conditions x = 1..6, parameter on [0.5, 2]: a stand-in
    for a bench whose effect tilts the response against the condition (a) or shifts it (b)."""

    def __init__(self, a, b, scatter=0.0, nested=True):
        self.x = np.arange(1.0, 7.0)
        self.a, self.b, self.scatter = a, b, scatter
        self.theta_nodes = np.array([0.5, 2.0])
        self.nested = nested
        self.kurtosis = 0.0  # Gaussian scatter

    def strength_range(self):
        return (0.0 if self.nested else 0.25), 1.0

    def evaluate(self, theta, strengths):
        x = self.x[:, None, None]
        th = np.asarray(theta)[None, :, None]
        s = np.asarray(strengths)[None, None, :]
        mean = th * x * (1 + self.a * s * (x - 3)) + self.b * s
        sd = self.scatter * s + 0 * mean
        return mean + 0 * th, sd, sd**2 / 6

    def numerical_variance(self):
        return np.zeros(len(self.x))


def analytic_data(rng, theta=1.2, a=0.0, s=0.0, noise=0.2, n=5):
    x = np.arange(1.0, 7.0)
    mu = theta * x * (1 + a * s * (x - 3))
    y = mu[:, None] + noise * rng.standard_normal((6, n))
    return {"drop": stats.TestData("drop", [{"drop_height_mm": v} for v in x], y.mean(1), y.var(1, ddof=1),
                             np.full(6, float(n)), noise)}


CANDIDATES = {"tilt": (0.2, 0.0), "shift": (0.0, 0.3)}


def run_stats(data, rng, draws=200):
    sphere = Model.build("none", {"drop": AnalyticSurface(0, 0)}, data)
    models = [Model.build(e, {"drop": AnalyticSurface(*ab)}, data) for e, ab in CANDIDATES.items()]
    sf = fit(sphere)
    fits = [fit(m) for m in models]
    threshold, _ = stats.bootstrap_threshold(sphere, sf, models, data, draws, rng)
    lr = [2 * (f.loglik - sf.loglik) for f in fits]
    return sphere, models, fits, threshold, lr


def test_bootstrap_threshold_holds_the_false_alarm_rate_over_all_candidates():
    rng = np.random.default_rng(1)
    alarms = 0
    trials = 60
    for _ in range(trials):
        *_, threshold, lr = run_stats(analytic_data(rng), rng, draws=150)
        alarms += max(lr) > threshold
    # 5 % nominal over both candidates at once; 60 trials: 3 expected; 9 or more is p < 0.005,
    # and none at all (p = 0.05) would be a threshold set too high.
    assert 1 <= alarms <= 8


def test_an_effect_is_found_with_its_strength_and_predicts_held_out_conditions():
    rng = np.random.default_rng(2)
    data = analytic_data(rng, a=0.2, s=0.6)
    sphere, models, fits, threshold, lr = run_stats(data, rng)
    assert lr[0] > threshold and lr[0] > lr[1]
    lo, hi = fits[0].interval
    assert lo <= 0.6 <= hi and hi - lo < 0.3
    gap = lambda m: math.sqrt(np.mean([z * z for *_, z, _ in heldout(m, data)]))  # noqa: E731
    assert gap(models[0]) < 2 < gap(sphere)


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


# ---------------------------------------------------------------- end to end

EFFECTS = ["restitution_speed", "air_drag", "size_spread"]  # one random effect; a clump's runs cost more


@pytest.fixture(scope="module")
def runs_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("runs")


def test_diagnose_names_a_strong_effect_and_its_strength(runs_cache):
    table = synthesize({"restitution_speed": 0.8}, ("drop",), repeats=5, seed=3)
    r = diagnose(table, effects=EFFECTS, quick=True, cache_dir=runs_cache, progress=False)
    assert r["verdict"] == "restitution_speed"
    top = r["ranking"][0]
    assert top["effect"] == "restitution_speed" and top["statistic"] > r["threshold"]
    assert top["strength_interval"][0] - 0.03 <= 0.8 <= top["strength_interval"][1] + 0.03
    assert top["gap_reduction"] > 0.7
    assert r["gap_before"]["tests"]["drop"]["passes_lack_of_fit"] is False
    assert r["gap_after"]["tests"]["drop"]["passes_lack_of_fit"] is True
    assert r["located"] and all(abs(x["residual"]) > 2 for x in r["located"])
    assert r["p_value_any"] <= 0.05  # beyond the threshold: in the bootstrap's 5 % tail


def test_diagnose_says_none_for_the_sphere_model(runs_cache):
    table = synthesize({}, ("drop",), repeats=5, seed=4)
    r = diagnose(table, effects=EFFECTS, quick=True, cache_dir=runs_cache, progress=False)
    assert r["verdict"] == "none"
    # Below the threshold, the family-wise p is at least the level's 5 % (the threshold is that
    # quantile of the same draws).
    assert r["ranking"][0]["statistic"] <= r["threshold"] and r["p_value_any"] >= 0.05
    assert r["where"]["tests"]["drop"]["value"] == pytest.approx(0.437, abs=0.01)  # e_pw found again
    assert r["gap_before"]["tests"]["drop"]["passes_lack_of_fit"]


def test_diagnose_command_rejects_bad_input_before_any_run(tmp_path, capsys):
    good = tmp_path / "m.csv"
    good.write_text("test,drop_height_mm,observable,value\ndrop,40,rebound_height_mm,5.0\n"
                    "drop,80,rebound_height_mm,9.0\n")
    other = tmp_path / "other"
    other.mkdir()
    (other / "input.json").write_text(json.dumps({"file": "x.csv", "sha256": "0", "options": {}}))
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    bad = tmp_path / "bad.csv"
    bad.write_text("test,observable,value\ndrop,rebound_height_mm,-1\n")
    pile = tmp_path / "pile.csv"
    pile.write_text("test,observable,value\nrepose,angle_of_repose_deg,17.5\n")
    for argv, message in [
        ([str(pile)], "repose is diagnosed when asked"),
        ([str(good), "--tests", "drop,bounce"], "does not cover test 'bounce'"),
        ([str(good), "--tests", "roll"], "test 'roll' has no rows in the file"),
        ([str(pile), "--tests", "repose", "--fidelity", "rough"], "unknown repose fidelity 'rough'"),
        ([str(bad)], "bad.csv, line 2, column value"),
        ([str(good), "--effects", "shape,gravity"], "unknown effect 'gravity'"),
        ([str(good), "--out", str(other)], "holds another diagnosis"),
        ([str(good), "--out", str(busy)], "is not empty and holds no diagnosis"),
        ([str(good), "--budget", "10"], "more than --budget 10"),
        ([str(good), "--noise-sd", "drop=0"], "noise sd of drop must be a number > 0"),
        ([str(good), "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler at tcp://127.0.0.1:9"),
    ]:
        out = argv if "--out" in argv else argv + ["--out", str(tmp_path / "fresh")]
        assert main(["diagnose", *out]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "fresh" / "runs").exists() or not any((tmp_path / "fresh" / "runs").iterdir())


@pytest.mark.parametrize("cases, candidates, message", [
    ([("none", 0.0), ("gravity", 0.5)], None, "unknown effect 'gravity'"),
    ([("shape", 0.5), ("air_drag", 1.5)], None, "must be in [0, 1]"),
    ([("shape", 0.5)], ["shape", "spin"], "unknown effect 'spin'"),
    ([("shape", 0.5)], [], "no candidate effects")])
def test_named_cases_are_judged_before_any_run(cases, candidates, message, monkeypatch):
    from zbgym.diagnosis import blind

    monkeypatch.setattr(blind, "synthesize", lambda *a, **k: pytest.fail("ran before judging every case"))
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        blind.listed_study(cases, ("drop",), candidates=candidates)


def test_the_studies_conditions_are_synths_unless_the_repose_cylinders_are_given(monkeypatch, tmp_path):
    from zbgym.diagnosis import blind
    from zbgym.synth import DEFAULT_CONDITIONS

    tests = ("drop", "roll", "repose")
    assert blind.study_conditions(tests) == [(t, c) for t in tests for c in DEFAULT_CONDITIONS[t]]
    chosen = blind.study_conditions(tests, ["40", "50"])
    assert [c for t, c in chosen if t == "repose"] == [{"cylinder_diameter_mm": 40.0}, {"cylinder_diameter_mm": 50.0}]
    assert [c for t, c in chosen if t != "repose"] == [c for t in ("drop", "roll") for c in DEFAULT_CONDITIONS[t]]
    assert blind.study_conditions(("drop",), ["40"]) == [("drop", c) for c in DEFAULT_CONDITIONS["drop"]]
    with pytest.raises(ValueError, match="must be positive"):
        blind.study_conditions(tests, ["40", "-5"])
    # blind_study hands them to every case's file.
    seen = []
    monkeypatch.setattr(blind, "run_case", lambda case, *a, conditions=None, **k: seen.append(conditions) or {
        **case, "verdict": "none", "right": case["truth"] == "none", "statistic": 0.0, "threshold": 1.0,
        "named_statistic": None, "truth_statistic": None, "strength_found": 0.0, "strength_interval": None,
        "gap_reduction": 0.0, "seconds": 0.0, "tests": "drop,roll,repose"})
    blind.blind_study(3, 0, tests, scratch=tmp_path, progress=False, conditions=chosen)
    assert seen == [chosen] * 3


def test_a_case_whose_file_fails_is_kept_out_of_the_scores_and_tried_again(monkeypatch, tmp_path):
    import pandas as pd

    from zbgym.diagnosis import blind

    plan = blind.draw_cases(4, 0)
    bad = plan[2]["case"]
    tried = []

    def synthesize(effects, tests, seed, **kw):
        tried.append(seed)
        if seed == bad:
            raise RuntimeError("synth: 1 repose runs failed, e.g. at seed 7: overlap of 96% ...")
        return read_measurements(["test,drop_height_mm,observable,value,repeat",
                                  f"drop,160,rebound_height_mm,{30 + seed},1"])

    monkeypatch.setattr(blind, "synthesize", synthesize)
    monkeypatch.setattr(blind, "score", lambda case, table, tests, *a: {
        **case, "verdict": case["truth"], "right": True, "statistic": 9.0, "threshold": 3.0, "named_statistic": 9.0,
        "truth_statistic": 9.0, "strength_found": case["strength"], "gap_reduction": 0.8, "seconds": 1.0,
        "strength_interval": [case["strength"] + d for d in ((-0.05, 0.05) if case["case"] % 2 else (0.05, 0.1))],
        "tests": ",".join(tests)})
    results, summary = blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False)
    named = [c for c in plan if c["case"] != bad and c["truth"] != "none"]
    assert named and summary["interval_coverage"] == np.mean([c["case"] % 2 == 1 for c in named])
    assert summary["cases"] == 3 and [f["case"] for f in summary["failed_cases"]] == [bad]
    assert "overlap of 96%" in summary["failed_cases"][0]["error"]
    assert sum(summary["confusion"][t][v] for t in summary["confusion"] for v in summary["confusion"][t]) == 3
    kept = pd.read_csv(tmp_path / "cases.csv")
    assert list(kept.columns) == list(blind.CASE_COLUMNS) and len(kept) == 4
    assert kept.loc[kept["case"] == bad, "verdict"].item() == blind.FAILED
    # A rerun resumes the finished cases and tries the failed one again.
    tried.clear()
    _, again = blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False)
    assert tried == [bad]
    assert again["interval_coverage"] == summary["interval_coverage"]  # the kept rows' intervals read back


def test_a_rescore_diagnoses_each_cases_kept_file_again(monkeypatch, tmp_path):
    # The blind check keeps every case's file; --rescore diagnoses the kept files again (a
    # repose file takes minutes to write) and must see exactly the tables first diagnosed.
    from zbgym.diagnosis import blind

    seen = []

    def score(case, table, tests, *a):
        seen.append((case["case"], table["value"].tolist(), table["drop_height_mm"].tolist()))
        return {**case, "verdict": "none", "right": case["truth"] == "none", "statistic": 1.0, "threshold": 3.0,
                "named_statistic": None, "truth_statistic": None, "strength_found": 0.0, "strength_interval": None,
                "gap_reduction": 0.0, "seconds": 1.0, "tests": ",".join(tests)}

    monkeypatch.setattr(blind, "score", score)
    first, _ = blind.blind_study(3, 5, ("drop",), scratch=tmp_path, progress=False)
    made = sorted(p.name for p in (tmp_path / "files").iterdir())
    assert len(made) == 3 and all(p.startswith(f"case{k:03d}_") for k, p in enumerate(made))
    written, seen[:] = list(seen), []
    monkeypatch.setattr(blind, "synthesize", lambda *a, **k: pytest.fail("a kept file was written again"))
    again, _ = blind.blind_study(3, 5, ("drop",), scratch=tmp_path, progress=False, rescore=True)
    assert seen == written and len(written[0][1]) == 30  # synth's 6 heights x 5 repeats, to the bit
    assert again.equals(first)
    # A file is reused only for the same case: another seed's cases are new files.
    monkeypatch.undo()
    monkeypatch.setattr(blind, "score", score)
    blind.blind_study(1, 6, ("drop",), scratch=tmp_path / "other", progress=False)
    assert blind.case_file(tmp_path, blind.draw_cases(1, 6)[0], ("drop",), 6000) != tmp_path / "files" / made[0]


def test_a_false_alarm_study_draws_only_none_and_gives_each_rate_an_exact_interval(monkeypatch, tmp_path):
    import subprocess

    import pandas as pd
    import sys

    from zbgym.diagnosis import blind

    assert {c["truth"] for c in blind.draw_cases(60, 3, none_share=1.0)} == {"none"}
    assert "none" not in {c["truth"] for c in blind.draw_cases(60, 3, none_share=0.0)}
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        blind.draw_cases(3, 0, none_share=1.5)
    # Clopper-Pearson: 1 false alarm in 13 cases allows a rate from 0.2 % to 36 %.
    assert blind.share_interval(1, 13) == [pytest.approx(0.001946, abs=1e-6), pytest.approx(0.360297, abs=1e-6)]
    assert blind.share_interval(0, 13) == [0.0, pytest.approx(1 - 0.025 ** (1 / 13), abs=1e-9)]
    assert blind.share_interval(0, 0) is None

    written = []

    def synthesize(effects, tests, seed, **kw):
        written.append(seed)
        return read_measurements(["test,drop_height_mm,observable,value,repeat",
                                  f"drop,160,rebound_height_mm,{30 + seed % 7},1"])

    def score(case, table, tests, *a):  # case 1 a false alarm, named shape
        verdict = "shape" if case["case"] == 1 else "none"
        return {**case, "verdict": verdict, "right": verdict == case["truth"], "statistic": 1.0, "threshold": 3.0,
                "named_statistic": None, "truth_statistic": None, "strength_found": 0.0, "strength_interval": None,
                "gap_reduction": 0.0, "seconds": 1.0, "tests": ",".join(tests)}

    monkeypatch.setattr(blind, "synthesize", synthesize)
    monkeypatch.setattr(blind, "score", score)
    # A cases.csv kept from before the seed column: its case is not known to be this seed's.
    old = [c for c in blind.CASE_COLUMNS if c != "synth_seed"]
    pd.DataFrame([{**score({"case": 0, "truth": "none", "strength": 0.0}, None, ("drop",))}]).reindex(
        columns=old).to_csv(tmp_path / "cases.csv", index=False)
    _, summary = blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == [blind.case_seed({"case": k}, 0) for k in range(4)]
    assert list(pd.read_csv(tmp_path / "cases.csv", nrows=0).columns) == old + ["synth_seed"]  # the column added
    assert summary["none_cases"] == 4 and summary["false_alarm_rate"] == 0.25
    assert summary["false_alarm_interval"] == blind.share_interval(1, 4) and summary["false_alarms_named"] == {"shape": 1}
    assert summary["accuracy_interval"] is None  # no effect drawn
    assert summary["none_p_values"] is None  # the scores above carry no p-values
    # Calibrated p-values lie at or below each level in that share; an atom at 1 where nothing fits
    # better than the sphere. A bootstrap that understates the tail gives too many small ones.
    even = pd.DataFrame({"truth": "none", "verdict": "none",
                         "p_value_any": np.r_[(np.arange(140) + 0.5) / 200, np.ones(60)]})
    q = blind.null_p_values(even)
    assert q["cases"] == 200 and q["at_one"] == 60
    assert [q["at_or_below"][k][0] for k in ("0.01", "0.05", "0.1", "0.25", "0.5")] == [2, 10, 20, 50, 100]
    assert q["at_or_below"]["0.05"][1] == blind.share_interval(10, 200)
    skewed = blind.null_p_values(even.assign(p_value_any=even["p_value_any"] ** 2))
    assert skewed["at_or_below"]["0.05"][0] == 45
    # The same scratch folder with another seed: the kept none cases are not this seed's files.
    written.clear()
    blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == []  # resumed
    blind.blind_study(4, 1, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == [blind.case_seed({"case": k}, 1) for k in range(4)]
    written.clear()
    blind.blind_study(4, 1, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == []  # and a rerun of that seed resumes
    script = SCRIPTS / "blind_diagnosis.py"
    done = subprocess.run([sys.executable, str(script), "--none-share", "1.5"], capture_output=True, text=True)
    assert done.returncode == 2 and "--none-share must be in [0, 1]" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("quick", [True, False])
@pytest.mark.parametrize("effect", list(ALL_EFFECTS))
def test_a_verdict_the_blind_checks_cannot_trust_is_flagged(effect, quick):
    from zbgym.diagnosis import verdict_notes
    from zbgym.diagnosis.surface import strength_nodes
    from zbgym.effects import EFFECTS

    assert verdict_notes(None, ["drop"], quick) == []
    strong = {"effect": effect, "strength": 0.9}
    flagged = verdict_notes(strong, ["drop", "roll"], quick)
    assert len(flagged) == EFFECTS[effect].needs_repose
    if flagged:
        assert effect in flagged[0] and "--tests drop,roll,repose" in flagged[0]
    assert verdict_notes(strong, ["drop", "roll", "repose"], quick) == []
    # At the lowest node of an effect that is not nested the interval is cut by the grid.
    low = min(strength_nodes(effect, quick))
    at_edge = verdict_notes({"effect": effect, "strength": low}, ["drop", "repose"], quick)
    assert len(at_edge) == (not ALL_EFFECTS[effect].nested)
    if at_edge:
        assert f"lowest node ({low:g})" in at_edge[0]
        assert ("full grid's lowest node" in at_edge[0]) == (min(strength_nodes(effect, False)) < low)


def test_the_detection_table_counts_each_cases_files_with_exact_intervals(tmp_path):
    import subprocess
    import sys

    import pandas as pd

    from zbgym.diagnosis import blind

    verdicts = {("air_drag", 0.02): ["none", "air_drag", "none", "cohesion"],
                ("air_drag", 0.06): ["air_drag"] * 4, ("none", 0.0): ["none", "none", "shape", "none"]}
    rows = pd.DataFrame([{"tests": "drop,roll", "truth": t, "strength": s, "verdict": v, "right": v == t}
                         for (t, s), vs in verdicts.items() for v in vs])
    table = blind.detection_table(rows).set_index(["truth", "strength"])
    weak, strong, none = table.loc[("air_drag", 0.02)], table.loc[("air_drag", 0.06)], table.loc[("none", 0.0)]
    assert (weak["files"], weak["detected"], weak["right"]) == (4, 2, 1)
    assert weak["right_interval"] == blind.share_interval(1, 4) and weak["detected_interval"] == blind.share_interval(2, 4)
    assert (strong["right"], strong["right_share"]) == (4, 1.0) and strong["right_interval"][1] == 1.0
    assert (none["detected"], none["right"]) == (1, 3)  # a none file detected is a false alarm
    png = tmp_path / "power.png"
    blind.plot_detection(blind.detection_table(rows), png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    script = SCRIPTS / "diagnose_cases.py"
    done = subprocess.run([sys.executable, str(script), "--case", "none", "--repeat", "0"], capture_output=True, text=True)
    assert done.returncode == 2 and "--repeat must be >= 1" in done.stderr and "Traceback" not in done.stderr


def test_the_strength_interval_is_resolved_below_the_grids_step():
    # A profile pinned far more tightly than the grid's step: the interval's ends lie where
    # the profile crosses the cut between grid points, not on the grid (which gave a width of 0).
    from zbgym.diagnosis.stats import profile_interval

    grid = np.linspace(0, 1, 41)
    s0, width = 0.3123, 0.004  # the exact 95 % half-width of the parabola below
    ll = lambda s: -0.5 * st.chi2.ppf(0.95, 1) * ((s - s0) / width) ** 2  # noqa: E731
    cut = -0.5 * st.chi2.ppf(0.95, 1)
    lo, hi = profile_interval(grid, ll(grid), s0, 0.0, cut)
    # Interpolated in the root deviance, a quadratic profile's ends come out exact.
    assert (lo, hi) == (pytest.approx(s0 - width, abs=1e-12), pytest.approx(s0 + width, abs=1e-12))
    # A broad profile, and one whose peak is not quadratic (|s - s0|^3): ends between grid points.
    lo, hi = profile_interval(grid, ll(grid) / 400, s0, 0.0, cut)
    assert (lo, hi) == (pytest.approx(s0 - 20 * width, abs=1e-12), pytest.approx(s0 + 20 * width, abs=1e-12))
    cubic = lambda s: cut * (abs(s - s0) / 0.1) ** 3  # noqa: E731
    lo, hi = profile_interval(grid, cubic(grid), s0, 0.0, cut)
    assert (lo, hi) == (pytest.approx(s0 - 0.1, abs=0.002), pytest.approx(s0 + 0.1, abs=0.002))
    # At the grid's ends the interval stops there.
    lo, hi = profile_interval(grid, ll(grid) / 1e6, s0, 0.0, -0.5 * st.chi2.ppf(0.95, 1))
    assert (lo, hi) == (0.0, 1.0)


def test_the_winners_strength_is_refined_off_the_quick_grid(tmp_path, monkeypatch):
    # Air drag at 0.067 on drop and roll pins its strength to +-0.003, far finer than the
    # quick grid's strength nodes (0, 0.5, 1): interpolated between them the surfaces read
    # 0.115 with an interval that misses the truth. With nodes added at the estimate and
    # the interval's ends the interval holds it, and the verdict and statistic stay.
    import zbgym.diagnosis.procedure as dg

    truth = 0.0667
    table = synthesize({"air_drag": truth}, ("drop", "roll"), repeats=5, seed=3023)
    run = lambda: diagnose(table, effects=["air_drag"], quick=True, cache_dir=tmp_path, progress=False)  # noqa: E731
    monkeypatch.setattr(dg, "REFINE_ROUNDS", 0)
    grid = run()["ranking"][0]
    monkeypatch.undo()
    refined = run()
    top = refined["ranking"][0]
    lo, hi = grid["strength_interval"]
    assert grid["strength_nodes_added"] == [] and not lo <= truth <= hi and lo > truth + 0.03
    lo, hi = top["strength_interval"]
    assert refined["verdict"] == "air_drag" and top["statistic"] == grid["statistic"]
    assert lo <= truth <= hi and hi - lo < 0.01
    assert top["strength_nodes_added"] and min(abs(s - truth) for s in top["strength_nodes_added"]) < 0.01
    assert top["statistic_refined"] > top["statistic"] - 1.0  # the refined surfaces fit no worse
    assert top["heldout_better_screening"] is True and top["heldout_better"] is True and not refined["notes"]
    # Where the refined surfaces predict the held-out conditions no better than the sphere,
    # the verdict stands (the screening's check passed) and a note says so.
    refine, scored, state = dg._refine_strength, dg._scored, {"refined": False}

    def refine_then_flag(*args, **kw):
        out = refine(*args, **kw)
        state["refined"] = True
        return out

    def scored_worse_once_refined(*args, **kw):
        out = scored(*args, **kw)
        return {**out, "heldout_better": False} if state["refined"] else out

    monkeypatch.setattr(dg, "_refine_strength", refine_then_flag)
    monkeypatch.setattr(dg, "_scored", scored_worse_once_refined)
    flagged = run()
    assert flagged["verdict"] == "air_drag" and flagged["ranking"][0]["heldout_better_screening"] is True
    assert len(flagged["notes"]) == 1 and "no better" in flagged["notes"][0] and "screening" in flagged["notes"][0]


def _runs(folder):
    import pandas as pd

    return {f.stem: pd.read_csv(f).sort_values("key").reset_index(drop=True) for f in sorted(folder.glob("*.csv"))}


def test_a_diagnosis_spawns_its_workers_once_and_gives_the_in_process_numbers(tmp_path, monkeypatch):
    # Drop and roll are two sweeps (and a winner's refinement more): each used to spawn its
    # own processes. One pool serves them all now; the runs, so the numbers, are those of one
    # process.
    import zbgym.pool as zp

    spawned = []
    real = zp.ProcessPoolExecutor
    monkeypatch.setattr(zp, "ProcessPoolExecutor", lambda *a, **k: spawned.append(1) or real(*a, **k))
    table = synthesize({}, ("drop", "roll"), repeats=5, seed=4)
    kw = dict(effects=["air_drag"], quick=True, progress=False)
    pooled = diagnose(table, workers=2, cache_dir=tmp_path / "two", **kw)
    assert len(spawned) == 1
    alone = diagnose(table, workers=1, cache_dir=tmp_path / "one", **kw)
    assert len(spawned) == 1
    two, one = _runs(tmp_path / "two"), _runs(tmp_path / "one")
    assert set(two) == {"drop", "roll"} and all(len(two[t]) > 100 for t in two)
    for t in two:
        assert two[t]["key"].tolist() == one[t]["key"].tolist()
        assert np.array_equal(two[t]["value"].to_numpy(), one[t]["value"].to_numpy())
    assert pooled["ranking"][0]["statistic"] == alone["ranking"][0]["statistic"]
    assert pooled["threshold"] == alone["threshold"]


def test_a_diagnosis_on_a_dask_cluster_gives_the_local_result(tmp_path):
    distributed = pytest.importorskip("distributed")
    table = synthesize({"air_drag": 0.8}, ("drop",), repeats=5, seed=5)
    kw = dict(effects=["air_drag"], quick=True, progress=False)
    local = diagnose(table, workers=1, cache_dir=tmp_path / "local", **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = diagnose(table, scheduler=cluster.scheduler_address, cache_dir=tmp_path / "dask", **kw)
    assert local["verdict"] == remote["verdict"] == "air_drag"
    for key in ("statistic", "strength", "strength_interval", "strength_nodes_added"):
        assert remote["ranking"][0][key] == local["ranking"][0][key]


def test_the_plan_counts_a_diagnosiss_runs_and_prices_the_missing_ones_from_the_cache(tmp_path, capsys):
    import pandas as pd

    from zbgym.diagnosis import plan_diagnosis

    table = synthesize({}, ("drop",), repeats=5, seed=4)
    kw = dict(effects=["air_drag", "size_spread"], quick=True)
    cold = plan_diagnosis(table, cache_dir=tmp_path / "absent", **kw)
    assert cold["cached"] == 0 and cold["unpriced_runs"] == cold["to_run"] == cold["runs"]
    assert cold["costs"]["core_seconds"].isna().all()
    r = diagnose(table, cache_dir=tmp_path, progress=False, **kw)
    assert r["verdict"] == "none"  # no refinement: the diagnosis made exactly the plan's runs
    done = pd.read_csv(tmp_path / "drop.csv")
    warm = plan_diagnosis(table, cache_dir=tmp_path, workers=2, **kw)
    assert warm["runs"] == r["runs"] == len(done) and warm["cached"] == warm["runs"] and warm["to_run"] == 0
    assert warm["spent_core_seconds"] == pytest.approx(done["seconds"].sum(), rel=1e-12)
    assert warm["estimated_core_seconds"] == 0.0

    # Take out every other run, and all of size spread's at one height: each missing run is
    # priced at the median time of the runs left of its effect at its height, or failing that
    # of its effect at any height.
    gone = (np.arange(len(done)) % 2 == 1) | (done["effects"].str.contains("size_spread")
                                              & (done["drop_height_mm"] == 40.0))
    done[~gone].to_csv(tmp_path / "drop.csv", index=False)
    left = done[~gone].assign(effect=done["effects"].map(lambda e: ",".join(json.loads(e)) or "none"))
    expected = 0.0
    for _, row in done[gone].iterrows():
        effect = ",".join(json.loads(row["effects"])) or "none"
        peers = left[(left["effect"] == effect) & (left["drop_height_mm"] == row["drop_height_mm"])]
        expected += float((peers if len(peers) else left[left["effect"] == effect])["seconds"].median())
    part = plan_diagnosis(table, cache_dir=tmp_path, workers=2, **kw)
    assert part["cached"] == (~gone).sum() and part["to_run"] == gone.sum() and part["unpriced_runs"] == 0
    assert part["estimated_core_seconds"] == pytest.approx(expected, rel=1e-9)
    assert part["estimated_seconds_at_least"] == pytest.approx(expected / 2, rel=1e-9)

    # The command: the same figures, nothing simulated, no folder made.
    path = tmp_path / "m.csv"
    write_measurements(table, path)
    out = tmp_path / "fresh"
    assert main(["diagnose", str(path), "--effects", "air_drag,size_spread", "--quick", "--plan", "--json",
                 "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} is not JSON"))
    assert printed["runs"] == warm["runs"] and printed["cached"] == 0 and not out.exists()
    assert all(row["core_seconds"] is None and row["unpriced"] == row["runs"] for row in printed["per_effect"])
    assert {row["effect"] for row in printed["per_effect"]} == {"none", "air_drag", "size_spread"}


@pytest.mark.parametrize("source", ["bench", "surface"])
def test_the_null_check_draws_reproducible_p_values(runs_cache, source):
    from zbgym.diagnosis.nullcheck import null_check

    kw = dict(tests=("drop",), cache_dir=runs_cache, progress=False, effects=EFFECTS)
    results, summary = null_check(4, source, **kw)
    again, _ = null_check(4, source, **kw)
    assert results["p_value_any"].between(0, 1).all() and len(results) == 4
    assert results["p_value_any"].tolist() == again["p_value_any"].tolist()
    assert summary["none_p_values"]["cases"] == 4
    # The quick sphere surface at the study's e_pw against direct runs there: interpolation only,
    # on the rebound's root (0.03 standard errors at most; on the rebound itself 0.26).
    assert np.all(np.abs(summary["surface_minus_bench_se"]["drop"]) < 0.1)


def test_the_null_check_refuses_what_it_cannot_draw():
    from zbgym.diagnosis.nullcheck import null_check

    with pytest.raises(ValueError, match="source"):
        null_check(2, "lab")
    with pytest.raises(ValueError, match="deterministic"):
        null_check(2, "bench", tests=("repose",))
    with pytest.raises(ValueError, match="files"):
        null_check(0)
