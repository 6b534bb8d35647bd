"""The statistics of the diagnosis: the measurements as condition means and spreads, the
Gaussian likelihood of a model on a parameter x strength grid, profile fits with one strength
shared by all tests, the parametric-bootstrap threshold, leave-one-condition-out prediction,
lack of fit against pure error, residual trends and the spread check.

Model of a condition's n repeats: y ~ N(mu, v) with v = sigma_m^2 + sigma_sim^2 (measurement
noise, known per test, plus the model's own run-to-run scatter); the simulated mean has its
own variance sigma_sim^2 / K (K runs per node). The mean and the spread of the repeats are
independent sufficient statistics, so a condition contributes

    log N(ybar; mu, v / n + sigma_sim^2 / K)  +  log f_d(s^2; v)  (if s known),

f_d the density of s^2 when d s^2 / v ~ chi2_d. For Gaussian repeats d = n - 1. A model
whose runs scatter with excess kurtosis kappa (a clump's rebounds over orientations are
skewed and heavy-tailed) gives y excess kurtosis kappa_y = kappa (sigma_sim^2 / v)^2, so
Var(s^2) = v^2 (2 / (n - 1) + kappa_y / n), and d is Satterthwaite's 2 v^2 / Var(s^2): the
spread of a few repeats then weighs as little as it tells.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats as st
from scipy.special import gammaln

from ..measurements import experiment_conditions
from .surface import condition_key

# Points of the fine parameter axis: the log-likelihood of precise data peaks within a few
# tenths of a percent of the observable, and with 121 points the parabola through the best
# three overshot by up to 3 log units, alternating with the strength (a false alarm's worth);
# at 481 the profile agrees with one at 1921 to 0.05.
THETA_POINTS = 481
BOOTSTRAP_CHUNK = 50  # draws evaluated at once (memory: chunk x theta x strength)
STRENGTH_POINTS = 41
LEVEL = 0.95  # of the bootstrap threshold, the strength interval and the tests
TIE_MARGIN = 2 * math.log(20)  # likelihood ratio below 20: the data cannot tell two effects apart


@dataclass
class TestData:
    """One test's measurements, pooled per condition (file order)."""

    test: str
    conditions: list  # dicts of the test's experiment conditions
    ybar: np.ndarray
    s2: np.ndarray  # NaN where the spread is not known
    n: np.ndarray
    noise_sd: float

    @property
    def has_s(self):
        return np.isfinite(self.s2) & (self.n > 1)

    @property
    def m(self) -> int:
        return len(self.ybar)


def pool(test: str, rows, noise_sd: float) -> TestData:
    """Pool a test's rows (repeats and summaries) per condition: counts, means and spreads
    combine exactly; a summary without sd leaves its condition's spread unknown."""
    groups: dict = {}
    for r in rows:
        k = condition_key(test, r)
        g = groups.setdefault(k, {"cond": {n: float(r[n]) for n in experiment_conditions(test)}, "parts": []})
        if r["kind"] == "repeat":
            g["parts"].append((1, r["value"], 0.0))
        else:
            n, sd = int(r["n"]), r["sd"]
            m2 = (n - 1) * sd * sd if n > 1 and np.isfinite(sd) else (0.0 if n == 1 else math.nan)
            g["parts"].append((n, r["value"], m2))
    conds, ybar, s2, n = [], [], [], []
    for g in groups.values():
        ns = np.array([p[0] for p in g["parts"]], dtype=float)
        means = np.array([p[1] for p in g["parts"]])
        total = ns.sum()
        mean = (ns * means).sum() / total
        m2 = sum(p[2] for p in g["parts"]) + (ns * (means - mean) ** 2).sum()
        conds.append(g["cond"])
        ybar.append(mean)
        n.append(total)
        s2.append(m2 / (total - 1) if total > 1 and np.isfinite(m2) else math.nan)
    return TestData(test, conds, np.array(ybar), np.array(s2), np.array(n), float(noise_sd))


def spread_dof(n, sd, v, kurtosis: float):
    """Satterthwaite's degrees of freedom of the spread s^2 of n repeats whose model scatter sd
    (of variance v with the noise) has excess kurtosis `kurtosis` (>= 0: Surface.kurtosis):
    n - 1 for Gaussian repeats, fewer for heavy tails."""
    k_y = kurtosis * (sd**2 / v) ** 2
    return (n - 1) / (1 + (n - 1) * k_y / (2 * n))


def condition_terms(data: TestData, mean, sd, mean_var, ybar=None, s2=None, kurtosis: float = 0.0):
    """Log-likelihood of every condition on the grid: (conditions, theta, strength), or with
    bootstrap data ybar, s2 of shape (B, conditions): (B, conditions, theta, strength).
    `kurtosis`: the excess kurtosis of the model's run-to-run scatter (Surface.kurtosis)."""
    m = data.m
    mean, sd, mean_var = mean[:m], sd[:m], mean_var[:m]
    ybar = data.ybar if ybar is None else ybar
    s2 = data.s2 if s2 is None else s2
    n = data.n[:, None, None]
    v = data.noise_sd**2 + sd**2
    var_mean = v / n + mean_var
    y = ybar[..., None, None]
    out = -0.5 * np.log(2 * np.pi * var_mean) - (y - mean) ** 2 / (2 * var_mean)
    has = data.has_s
    if has.any():
        # The whole density of s^2 (d s^2 / v ~ chi2_d), constants included: d varies with
        # the model where its scatter is heavy-tailed.
        d = np.maximum(spread_dof(n, sd, v, kurtosis), 1e-9)  # 0 only where n = 1 (masked below)
        s = np.maximum(np.where(has, np.nan_to_num(s2), 1.0), 1e-300)[..., None, None]
        x = d * s / v
        spread = np.log(d / v) + (0.5 * d - 1) * np.log(x) - 0.5 * x - 0.5 * d * math.log(2.0) - gammaln(0.5 * d)
        out = out + np.where(has[:, None, None], spread, 0.0)
    return out


class SummedTerms:
    """condition_terms(...) summed over the conditions, for bootstrap data: calling it with
    ybar, s2 of shape (B, conditions) gives (B, theta, strength). Each condition's
    log-likelihood is a model-only term plus data terms linear in (y - c), (y - c)^2, log s^2
    and s^2 (c: the measured mean), so the model's coefficients are computed once and every
    batch of draws is four matrix products, not the logarithms and log-gammas of every draw at
    every grid point. Equal to the sum to rounding (tests/test_diagnosis.py)."""

    def __init__(self, data: TestData, mean, sd, mean_var, kurtosis: float = 0.0):
        m = data.m
        mean, sd, mean_var = mean[:m], sd[:m], mean_var[:m]
        n = data.n[:, None, None]
        v = data.noise_sd**2 + sd**2
        var_mean = v / n + mean_var
        self.data, self.grid = data, mean.shape[1:]
        off = mean - data.ybar[:, None, None]  # (y - mu) = (y - c) - (mu - c): no cancellation near the fit
        const = (-0.5 * np.log(2 * np.pi * var_mean) - off**2 / (2 * var_mean)).sum(axis=0)
        flat = lambda a: a.reshape(m, -1)  # noqa: E731
        self.linear, self.square = flat(off / var_mean), flat(-0.5 / var_mean)
        self.log_s = self.s = None
        if data.has_s.any():
            h = data.has_s[:, None, None]
            d = np.maximum(spread_dof(n, sd, v, kurtosis), 1e-9)
            model_part = (np.log(d / v) + (0.5 * d - 1) * (np.log(d) - np.log(v)) - 0.5 * d * math.log(2.0)
                          - gammaln(0.5 * d))
            const = const + np.where(h, model_part, 0.0).sum(axis=0)
            self.log_s, self.s = flat(np.where(h, 0.5 * d - 1, 0.0)), flat(np.where(h, -0.5 * d / v, 0.0))
        self.const = const

    def __call__(self, ybar, s2):
        d = self.data
        dy = ybar - d.ybar  # (B, m)
        out = dy @ self.linear + (dy * dy) @ self.square
        if self.s is not None:
            s = np.maximum(np.where(d.has_s, np.nan_to_num(s2), 1.0), 1e-300)  # as condition_terms has it
            out = out + np.log(s) @ self.log_s + s @ self.s
        return out.reshape((-1, *self.grid)) + self.const


@dataclass(frozen=True)
class Scatter:
    """A run-to-run scatter that every model of a test shares (the sphere's, pooled over its
    parameter nodes: Scatter.of), in place of each model's own: per simulated condition the
    s.d., the runs per node K (the simulated mean's variance is sd^2 / K) and the excess
    kurtosis. With it the spread of the repeats weighs alike in every model, so a model's
    likelihood of a test is at most the saturated one (saturated()), which bounds what that
    test can add to a statistic before its runs are made (zbgym.diagnosis.sequential)."""

    sd: np.ndarray
    k: int
    kurtosis: float = 0.0

    @classmethod
    def of(cls, surface) -> "Scatter":
        """The scatter of a surface's strength-0 (or lowest) node: per condition, its node s.d.
        (pooled over the parameter's nodes where the test pools its scatter)."""
        sd = np.asarray(surface.node_sd)[:, :, 0]
        count = np.asarray(surface.node_count)[:, :, 0]
        dof = np.maximum(count - 1, 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            pooled = np.sqrt((dof * sd**2).sum(axis=1) / dof.sum(axis=1))
        return cls(np.nan_to_num(pooled), runs_per_node(surface), float(surface.kurtosis))

    def applied(self, mean, weight=None):
        """(sd, variance of the simulated mean) broadcast to `mean`'s shape (conditions, ...);
        `weight`: the model's own 1 / K per point (Surface.mean_weight; default the sphere's
        1 / K). A model with fewer runs per node (Calibrated.candidate_seeds) has a less
        certain mean, never a surer one, so the saturated likelihood at K still bounds it."""
        shape = (-1,) + (1,) * (np.ndim(mean) - 1)
        sd = np.broadcast_to(self.sd.reshape(shape), np.shape(mean)).copy()
        if weight is None:
            return sd, sd**2 / self.k
        weight = np.broadcast_to(weight, np.shape(mean))
        if np.any(weight < 1.0 / self.k - 1e-12):
            raise ValueError(f"a model with more runs per node than the shared scatter's {self.k}: "
                             "its likelihood could pass the saturated bound")
        return sd, sd**2 * weight


def runs_per_node(surface) -> int:
    """A surface's runs per node (the most any node has: a failed run leaves one short)."""
    return max(1, int(np.asarray(surface.node_count).max()))


@dataclass
class Model:
    """One candidate (the sphere, or an effect) evaluated on the fine grid for every test."""

    effect: str
    theta: dict  # test -> fine theta axis
    strengths: np.ndarray
    pred: dict  # test -> (mean, sd, k) over all simulated conditions
    terms: dict = field(default_factory=dict)  # test -> (conditions, theta, strength)
    surfaces: dict = field(default_factory=dict)
    numerical: dict = field(default_factory=dict)  # test -> variance per condition, shared by all models
    kurtosis: dict = field(default_factory=dict)  # test -> excess kurtosis of the model's scatter
    scatter: dict = field(default_factory=dict)  # test -> Scatter shared by all models (else its own)

    @classmethod
    def build(cls, effect, surfaces: dict, data: dict[str, TestData], numerical: dict | None = None,
              scatter: dict | None = None):
        """`numerical`: per test, the interpolation variance per simulated condition that every
        candidate carries alike (the sphere's; default: this model's own); `scatter`: per test,
        a run-to-run scatter every model shares (Scatter; the tests not in it keep each
        model's own)."""
        any_s = next(iter(surfaces.values()))
        lo, hi = any_s.strength_range()
        strengths = np.array([0.0]) if effect == "none" else np.linspace(lo, hi, STRENGTH_POINTS)
        numerical = numerical or {t: s.numerical_variance() for t, s in surfaces.items()}
        scatter = {t: c for t, c in (scatter or {}).items() if t in surfaces}
        theta, pred, terms = {}, {}, {}
        kurtosis = {test: (scatter[test].kurtosis if test in scatter else s.kurtosis) for test, s in surfaces.items()}
        for test, s in surfaces.items():
            theta[test] = np.linspace(s.theta_nodes[0], s.theta_nodes[-1], THETA_POINTS)
            mean, sd, mean_var = s.evaluate(theta[test], strengths)
            if test in scatter:
                sd, mean_var = scatter[test].applied(mean, s.mean_weight(theta[test], strengths))
            pred[test] = (mean, sd, mean_var + numerical[test][:, None, None])
            terms[test] = condition_terms(data[test], *pred[test], kurtosis=kurtosis[test])
        return cls(effect, theta, strengths, pred, terms, dict(surfaces), numerical, kurtosis, scatter)


def refine(values, axis):
    """Maximum along `axis` with a parabola through the best grid point and its neighbours
    (the log-likelihood is smooth and near its peak quadratic), so that the grid's step does
    not leak into the fit. Returns (maximum, index of the best point, offset in steps)."""
    values = np.moveaxis(values, axis, -1)
    j = values.argmax(axis=-1)
    n = values.shape[-1]
    if n < 3:
        return values.max(axis=-1), j, np.zeros(j.shape)
    jc = np.clip(j, 1, n - 2)
    take = lambda k: np.take_along_axis(values, k[..., None], axis=-1)[..., 0]  # noqa: E731
    lm, l0, lp = take(jc - 1), take(jc), take(jc + 1)
    curv = lm - 2 * l0 + lp
    inner = (j == jc) & (curv < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(inner, np.clip((lm - lp) / (2 * curv), -0.5, 0.5), 0.0)
        # The parabola's value at its vertex: l0 - (lp - lm)^2 / (8 curv).
        vertex = np.where(inner, l0 - (lp - lm) ** 2 / (8 * curv), values.max(axis=-1))
    return np.maximum(vertex, values.max(axis=-1)), j, delta


def profile(terms: dict, drop: tuple | None = None):
    """Best log-likelihood over each test's parameter at every strength, summed over tests;
    `drop` = (test, condition index) leaves one condition out. Returns (total per strength,
    {test: (best theta index, offset) per strength})."""
    total, best = 0.0, {}
    for test, t in terms.items():
        ll = t.sum(axis=-3)
        if drop is not None and drop[0] == test:
            ll = ll - t[..., drop[1], :, :]
        peak, j, delta = refine(ll, axis=-2)
        best[test] = (j, delta)
        total = total + peak
    return total, best


@dataclass
class Fit:
    loglik: float
    strength: float
    theta: dict  # test -> value on the parameter's axis
    interval: tuple


def _fit_from(model: Model, total, best) -> Fit:
    peak, i, di = refine(total, axis=-1)
    i = int(i)
    ds = float(model.strengths[1] - model.strengths[0]) if len(model.strengths) > 1 else 0.0
    strength = float(np.clip(model.strengths[i] + float(di) * ds, model.strengths[0], model.strengths[-1]))
    theta = {}
    for test, (j, delta) in best.items():
        axis = model.theta[test]
        jj, dd = int(j[i]), float(delta[i])
        theta[test] = float(np.clip(axis[jj] + dd * (axis[1] - axis[0]), axis[0], axis[-1]))
    return Fit(float(peak), strength, theta, (strength, strength))


def profile_interval(strengths, total, strength: float, loglik: float, cut: float) -> tuple:
    """The strengths whose profile log-likelihood is at least `cut`, from the lowest to the
    highest, each end interpolated to where the profile crosses the cut between the last grid
    point inside and the first outside (the refined maximum counts as a point). Taking only
    the grid points inside left a sharply peaked profile (a strength pinned to better than the
    grid's step) an interval of zero width. The interpolation is linear in the root deviance
    sqrt(loglik - profile), which is exact for a quadratic profile (a chord of the profile
    itself would cut into its concave peak)."""
    s = np.append(strengths, strength)
    ll = np.append(total, loglik)
    order = np.argsort(s, kind="stable")
    s, ll = s[order], ll[order]
    root = np.sqrt(np.maximum(loglik - ll, 0.0))
    root_cut = math.sqrt(loglik - cut)
    inside = np.flatnonzero(root <= root_cut)
    lo_i, hi_i = int(inside[0]), int(inside[-1])

    def crossing(a, b):  # a inside, b outside
        return float(s[a] + (root_cut - root[a]) / (root[b] - root[a]) * (s[b] - s[a]))

    lo = crossing(lo_i, lo_i - 1) if lo_i > 0 else float(s[0])
    hi = crossing(hi_i, hi_i + 1) if hi_i < len(s) - 1 else float(s[-1])
    return lo, hi


def fit(model: Model) -> Fit:
    total, best = profile(model.terms)
    f = _fit_from(model, total, best)
    if len(model.strengths) > 1:
        cut = f.loglik - 0.5 * st.chi2.ppf(LEVEL, 1)
        f.interval = profile_interval(model.strengths, total, f.strength, f.loglik, cut)
    return f


def surface_interval(model: Model, f: Fit, data: dict, draws: int, rng):
    """The strength's interval with the surfaces' own Monte Carlo error added. The profile
    interval takes the simulated surfaces as given (their mean's run-to-run variance aside),
    yet where a few runs per node must resolve a heavy-tailed scatter (a clump's rebounds) the
    surface along the strength is itself uncertain, and the estimate moves with it. So the
    model is refitted on `draws` bootstrap samples of its runs (Surface.resampled), and on
    each side of the estimate the profile interval's half-width and the refits' (from the
    estimate to their 2.5 or 97.5 % point) add in quadrature, data and surface errors being
    independent. A model without scatter between runs keeps its profile interval. Returns
    (interval, the refits' strengths)."""
    if len(model.strengths) < 2 or all(s.node_count.max() <= 1 for s in model.surfaces.values()):
        return f.interval, np.array([])
    found = []
    for _ in range(draws):
        surfaces = {t: s.resampled(rng) for t, s in model.surfaces.items()}
        if all(s.usable for s in surfaces.values()):
            found.append(fit(Model.build(model.effect, surfaces, data, model.numerical, model.scatter)).strength)
    found = np.array(found)
    if not len(found):
        return f.interval, found
    q_lo, q_hi = np.quantile(found, [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
    (lo, hi), s = f.interval, f.strength
    lo = s - math.hypot(s - lo, max(0.0, s - q_lo))
    hi = s + math.hypot(hi - s, max(0.0, q_hi - s))
    return (max(lo, float(model.strengths[0])), min(hi, float(model.strengths[-1]))), found


def evaluate(model: Model, test: str, theta: float, strength: float):
    """(mean, sd, variance of the mean) at every simulated condition of `test`."""
    at = np.array([theta]), np.array([strength])
    mean, sd, mean_var = model.surfaces[test].evaluate(*at)
    if test in model.scatter:
        sd, mean_var = model.scatter[test].applied(mean, model.surfaces[test].mean_weight(*at))
    return mean[:, 0, 0], sd[:, 0, 0], mean_var[:, 0, 0] + model.numerical[test]


def saturated(data: TestData, sd, mean_var, kurtosis: float = 0.0, ybar=None, s2=None):
    """The log-likelihood of a test's data under a model whose mean at every measured
    condition is the measured mean, with the run-to-run s.d. `sd` and the simulated mean's
    variance `mean_var` given per simulated condition: the most any model with that scatter can
    reach (its mean term is at its peak, its spread term is the model's own). With bootstrap
    data ybar, s2 of shape (B, conditions): one value per draw."""
    m = data.m
    sd, mean_var = np.asarray(sd)[:m], np.asarray(mean_var)[:m]
    cube = lambda a: a[:, None, None]  # noqa: E731
    if ybar is None:
        return float(condition_terms(data, cube(data.ybar), cube(sd), cube(mean_var), kurtosis=kurtosis).sum())
    # condition_terms at a mean of 0, with the mean's squared error added back: the terms at
    # mean = ybar, draw by draw.
    terms = condition_terms(data, cube(np.zeros(m)), cube(sd), cube(mean_var), ybar=ybar, s2=s2, kurtosis=kurtosis)
    var_mean = (data.noise_sd**2 + sd**2) / data.n + mean_var
    return terms[..., 0, 0].sum(axis=-1) + (np.square(ybar) / (2 * var_mean)).sum(axis=-1)


def predictions(model: Model, f: Fit, test: str):
    """(mean, sd, k) at every simulated condition of `test` under the fit."""
    return evaluate(model, test, f.theta[test], f.strength)


def standardized(data: TestData, mean, sd, mean_var):
    m = data.m
    var = (data.noise_sd**2 + sd[:m] ** 2) / data.n + mean_var[:m]
    return (data.ybar - mean[:m]) / np.sqrt(var)


def saturated_of(model: Model, test: str, data: TestData, ybar=None, s2=None):
    """saturated() of a test whose scatter the models share (model.scatter[test]), with the
    numerical variance they all carry: the most any model's log-likelihood of it can be."""
    c = model.scatter[test]
    return saturated(data, c.sd, c.sd**2 / c.k + model.numerical[test], c.kurtosis, ybar, s2)


def bound_statistic(sphere_fit: Fit, cheap_fit: Fit | None, saturated_total: float) -> float:
    """The most a candidate's statistic can be once the tests it has not been simulated in are
    (zbgym.diagnosis.sequential): its best log-likelihood of the tests it has (cheap_fit; None:
    none) plus the saturated log-likelihood of the others, against the sphere's fit of all."""
    return 2 * ((cheap_fit.loglik if cheap_fit is not None else 0.0) + saturated_total - sphere_fit.loglik)


def bootstrap_threshold(sphere: Model, sphere_fit: Fit, models: list[Model], data: dict, draws: int, rng,
                        bounded=(), unsimulated=()):
    """The LEVEL quantile of the largest likelihood-ratio statistic over all candidates on
    data drawn from the fitted sphere model (so the false-alarm rate holds for all at once),
    and each candidate's bootstrap p-value is computed from the same draws.

    `bounded`: candidates not yet simulated in the tests `unsimulated` (whose scatter the
    models share), each as its model of the other tests (None: it has none); each enters
    the largest statistic by its bound (bound_statistic) draw by draw, which is at least its
    statistic would be, so the threshold is at least the one with every candidate simulated.
    Returns (threshold, statistics (models then bounded, draws))."""
    ybar, s2 = {}, {}
    for test, d in data.items():
        mean, sd, mean_var = predictions(sphere, sphere_fit, test)
        v = d.noise_sd**2 + sd[: d.m] ** 2
        se = np.sqrt(v / d.n + mean_var[: d.m])
        ybar[test] = mean[: d.m] + se * rng.standard_normal((draws, d.m))
        # The spreads with the degrees of freedom the likelihood gives them (spread_dof).
        dof = np.where(d.n > 1, spread_dof(d.n, sd[: d.m], v, sphere.kurtosis.get(test, 0.0)), 1.0)
        s2[test] = np.where(d.has_s, v * rng.chisquare(dof, size=(draws, d.m)) / dof, np.nan)

    def total(model):
        if model is None:
            return np.zeros(draws)
        summed = {t: SummedTerms(data[t], *model.pred[t], model.kurtosis.get(t, 0.0)) for t in model.pred}
        out = []
        for a in range(0, draws, BOOTSTRAP_CHUNK):
            part = slice(a, min(draws, a + BOOTSTRAP_CHUNK))
            # profile(), with each test's conditions summed as matrix products
            tot = sum(refine(summed[t](ybar[t][part], s2[t][part]), axis=-2)[0] for t in model.pred)
            out.append(refine(tot, axis=-1)[0])
        return np.concatenate(out)

    base = total(sphere)
    stats = [2 * (total(m) - base) for m in models]
    if bounded:
        sat = sum(saturated_of(sphere, t, data[t], ybar[t], s2[t]) for t in unsimulated)
        stats += [2 * (total(m) + sat - base) for m in bounded]
    stats = np.array(stats).reshape(len(stats), draws)  # (candidates, draws)
    return float(np.quantile(stats.max(axis=0), LEVEL)), stats


def heldout(model: Model, data: dict):
    """Leave each condition of every test with two or more conditions out in turn, refit,
    predict it. Returns a list of (test, condition index, standardized residual, error)."""
    out = []
    for test, d in data.items():
        if d.m < 2:
            continue
        for c in range(d.m):
            total, best = profile(model.terms, drop=(test, c))
            f = _fit_from(model, total, best)
            mean, sd, mean_var = predictions(model, f, test)
            mu, s = mean[c], sd[c]
            var = (d.noise_sd**2 + s**2) / d.n[c] + mean_var[c]
            out.append((test, c, float((d.ybar[c] - mu) / math.sqrt(var)), float(d.ybar[c] - mu)))
    return out


def lack_of_fit(data: TestData, mean, sd, mean_var, fitted: int) -> dict:
    """Lack of fit of one test: the chi-square of the condition means (noise known), and the
    F test of lack of fit against the repeats' pure error (where repeats allow it)."""
    z = standardized(data, mean, sd, mean_var)
    dof = data.m - fitted
    chi2 = float((z**2).sum())
    out = {"chi2": chi2, "dof": int(dof), "p_value": float(st.chi2.sf(chi2, dof)) if dof > 0 else None}
    has = data.has_s
    n_pe = float((data.n[has] - 1).sum())
    if dof > 0 and has.all() and n_pe > 0:
        ss_lof = float((data.n * (data.ybar - mean[: data.m]) ** 2).sum())
        ss_pe = float(((data.n - 1) * data.s2).sum())
        f = (ss_lof / dof) / (ss_pe / n_pe) if ss_pe > 0 else math.inf
        out.update({"f": f, "f_dof": [int(dof), int(n_pe)], "f_p_value": float(st.f.sf(f, dof, n_pe))})
    else:
        out.update({"f": None, "f_dof": None, "f_p_value": None})
    out["passes"] = out["p_value"] is None or out["p_value"] > 1 - LEVEL
    return out


def spread_check(data: TestData, sd, kurtosis: float = 0.0) -> dict | None:
    """Do the repeats scatter as the model says (noise plus its own scatter)? Each spread
    counts with its Satterthwaite degrees of freedom (spread_dof), as in the likelihood."""
    has = data.has_s
    if not has.any():
        return None
    v = data.noise_sd**2 + sd[: data.m][has] ** 2
    dof = spread_dof(data.n[has], sd[: data.m][has], v, kurtosis)
    stat = float((dof * data.s2[has] / v).sum())
    total = float(dof.sum())
    ratio = math.sqrt(float(((data.n[has] - 1) * data.s2[has]).sum()) / float(((data.n[has] - 1) * v).sum()))
    return {"sd_ratio": ratio, "p_too_wide": float(st.chi2.sf(stat, total)),
            "p_too_narrow": float(st.chi2.cdf(stat, total)), "dof": float(total)}


def spread_deviance(data: TestData, sd, kurtosis: float = 0.0) -> float:
    """Deviance of the repeats' spreads against the model's variance v: the sum over
    conditions of d (s^2/v - 1 - log(s^2/v)), d the spread's Satterthwaite degrees of freedom
    (spread_dof, n - 1 for Gaussian repeats), zero when they scatter as predicted: twice the
    spread term's log-likelihood below its best over v (d held), so the gap weighs a spread
    as the fit does."""
    has = data.has_s
    if not has.any():
        return 0.0
    sd = sd[: data.m][has]
    v = data.noise_sd**2 + sd**2
    r = data.s2[has] / v
    d = spread_dof(data.n[has], sd, v, kurtosis)
    return float((d * (r - 1 - np.log(np.maximum(r, 1e-300)))).sum())


def trends(data: TestData, z) -> list[dict]:
    """Slope of the standardized residual against every condition that varies in the file."""
    out = []
    if data.m < 3:
        return out
    for name in data.conditions[0]:
        x = np.array([float(c[name]) for c in data.conditions])
        if np.ptp(x) == 0:
            continue
        res = st.linregress(x, z)
        out.append({"condition": name, "slope_per_unit": float(res.slope), "p_value": float(res.pvalue),
                    "trend": bool(res.pvalue < 1 - LEVEL)})
    return out
