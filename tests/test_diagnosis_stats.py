"""The diagnosis's statistics on analytic response surfaces: pooling, likelihoods, the
bootstrap threshold and its false-alarm rate, an effect found with its strength."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as st

from zbgym.diagnosis import stats
from zbgym.diagnosis.stats import Model, fit, heldout, lack_of_fit, pool
from zbgym.measurements import read_measurements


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
