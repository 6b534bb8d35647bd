"""The repose stage: a multi-fidelity calibration of e_pp, mu_s_pp, mu_r_pp.

`paper` (the study's geometry at a converged lift) costs about 3 minutes a run on one core,
too much for a 3-parameter search; `fast` (600 granules, 5 mm/s, x 0.01 stiffness) costs 7 s
but reads about 9 deg low, so calibrating on it alone gives wrong parameters. The stage uses
`fast` for the shape of the response surface and `paper` for where it lies:

1. `fast` on a scrambled Sobol design over the box (half the low-fidelity budget), fitted by
   a Gaussian process f(x) with its standard error (calibrators.reference.ReferenceSurface);
2. a first `paper` batch at design points spread over f's range;
3. the link paper = a + b f(x), fitted to the `paper` runs: b = 1 (a constant offset) unless
   at least 4 runs show a slope that an F-test finds at p < 0.05 and that is credibly
   positive (its one-sided 97.5 % bound above 0);
4. the calibrator's campaign on `fast` against the target mapped through the link,
   T_fast = (T - a) / b, for the other half of the low-fidelity budget;
5. the remaining `paper` runs in batches on the predicted solution set (first the
   recommendation, then the set's points farthest from those already run), refitting the
   link after each batch; from DELTA_MIN_RUNS paper runs on, the prediction is
   a + b f(x) + delta(x), delta a Gaussian process through the runs' residuals about the link
   (Kennedy and O'Hagan's discrepancy: where the paper runs say the link is off locally,
   the prediction follows them), and the recommendation is the point whose predicted angle
   is expected closest to the target;
6. the recommendation (that point, or without delta the recommendation of a calibrator told
   every `fast` run against the final T_fast), its predicted `paper` angle with a standard
   error from the link's fit, f's and delta's, the scatter of one `paper` run, and the set of
   parameter combinations predicted to fit as well (one angle fixes one combination of three
   parameters).

The `paper` runs of step 5 are the check: each is an independent run at a calibrated
combination, so their mean against the measured angle says whether the link holds there.
With no `paper` budget (--quick) step 2-5 are skipped and the result is marked uncorrected.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

from calibrators.driver import ask_tell
from calibrators.reference import ReferenceSurface, sobol_design

from ..effects import EFFECTS
from ..envs.repose import TOLERANCE_DEG as REPOSE_TOLERANCE
from ..synth import REPOSE_STIFFNESS_SCALE
from .driver import build_calibrator
from .evaluate import make_task

LOW, HIGH = "fast", "paper"
HIGH_SEED_OFFSET = 50_000  # paper runs' seeds: seed_base + HIGH_SEED_OFFSET + j
CANDIDATES = 4096
SLOPE_P = 0.05
DELTA_MIN_RUNS = 4  # paper runs before the discrepancy term is fitted
DELTA_MIN_LENGTH = 0.3  # its shortest correlation length, a fraction of the box


@dataclass
class Link:
    """paper = a + b f, from m runs; cov the (a, b) covariance (b fixed at 1: a only)."""

    a: float
    b: float
    cov: np.ndarray
    s: float  # residual s.d. of one paper run about the link (scatter + surrogate error)
    m: int
    slope_p: float | None  # F-test of a free slope against b = 1 (None: too few runs)
    fitted_slope: bool
    refused_slope: tuple | None = None  # (b, its s.e.) of a free slope the F-test found but not credibly > 0

    def __call__(self, f):
        return self.a + self.b * np.asarray(f)

    def inverse(self, y: float) -> float:
        return (y - self.a) / self.b

    def var(self, f):
        f = np.asarray(f, dtype=np.float64)
        if self.fitted_slope:
            return self.cov[0, 0] + 2 * f * self.cov[0, 1] + f * f * self.cov[1, 1]
        return np.full_like(f, self.cov[0, 0])

    def to_dict(self):
        return {"a": self.a, "b": self.b, "a_se": math.sqrt(self.cov[0, 0]),
                "b_se": math.sqrt(self.cov[1, 1]) if self.fitted_slope else None, "residual_sd": self.s,
                "runs": self.m, "slope_p": self.slope_p, "slope_fitted": self.fitted_slope,
                "refused_slope": None if self.refused_slope is None else list(self.refused_slope)}


def fit_link(f: np.ndarray, y: np.ndarray, f_se: np.ndarray) -> Link:
    m = len(y)
    r = y - f
    a = float(r.mean())
    s_const = float(r.std(ddof=1)) if m > 1 else float("nan")
    # One run's scatter is not known from a single run: assume the surrogate's error only.
    s = s_const if m > 1 else float(np.sqrt(np.mean(f_se**2)) + 1.0)
    const = Link(a, 1.0, np.array([[s * s / m, 0.0], [0.0, 0.0]]), s, m, None, False)
    if m < 4 or np.ptp(f) < 1e-9:
        return const
    X = np.column_stack([np.ones(m), f])
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ beta
    rss1 = float(res @ res)
    rss0 = float(r @ r) - m * a * a  # the constant-offset fit's residual sum of squares
    dof = m - 2
    if rss1 <= 0 or dof < 1:
        return const
    F = (rss0 - rss1) / (rss1 / dof)
    p = float(stats.f.sf(F, 1, dof))
    const.slope_p = p
    if p >= SLOPE_P:
        return const
    s1 = math.sqrt(rss1 / dof)
    cov = s1 * s1 * np.linalg.inv(X.T @ X)
    b, b_se = float(beta[1]), math.sqrt(cov[1, 1])
    # A fast pile and a paper pile of the same parameters are one physics at two numerics: a
    # higher fast angle cannot mean a lower paper angle. A slope whose one-sided 97.5 % bound
    # reaches 0 says that the fast surface does not predict paper at these runs, and inverting
    # it (T_fast = (T - a) / b) sends the fast campaign to angles no pile reaches (76.7 deg in
    # one default run, from b = -0.08 +- 0.19). The constant offset is kept; the discrepancy
    # term (PaperSurface) takes up what the paper runs say beyond it.
    if b - stats.t.ppf(0.975, dof) * b_se <= 0.0:
        const.refused_slope = (b, b_se)
        return const
    return Link(float(beta[0]), b, cov, s1, m, p, True)


class PaperSurface:
    """The paper-level prediction link(f(x)) + delta(x) with its standard error, for figures,
    sets and the recommendation. delta is the discrepancy the link leaves (Kennedy and
    O'Hagan's): a Gaussian process (Matern 5/2, one length of at least DELTA_MIN_LENGTH of the
    box, plus white noise for one paper run's scatter) through the paper runs' residuals
    about the link, fitted once there are DELTA_MIN_RUNS of them. Where the paper runs say
    the link is off, the prediction follows them; where they are only scatter, delta fits
    as noise and stays near zero."""

    def __init__(self, low: ReferenceSurface, link: Link | None, high_X=None, high_y=None, seed: int = 0):
        self.low, self.link = low, link
        self.bounds, self.X = low.bounds, low.X
        self.delta = None
        if link is not None and high_X is not None and len(high_y) >= DELTA_MIN_RUNS:
            f, _ = low.predict(high_X)
            self.delta = _fit_delta(self._unit(high_X), np.asarray(high_y) - link(f), seed)

    def _unit(self, X):
        return (np.atleast_2d(X) - self.bounds[:, 0]) / (self.bounds[:, 1] - self.bounds[:, 0])

    def predict(self, X):
        mu, se = self.low.predict(X)
        if self.link is None:
            return mu, se
        m, v = self.link(mu), self.link.var(mu) + (self.link.b * se) ** 2
        if self.delta is not None:
            gp = self.delta
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                d, d_sd = gp.predict(self._unit(X), return_std=True)
            noise = gp.kernel_.k2.noise_level
            m = m + d
            # plus the discrepancy's own uncertainty (its prediction less one run's scatter)
            v = v + np.maximum(d_sd**2 - noise, 0.0)
        return m, np.sqrt(v)


def _fit_delta(U, r, seed):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    kernel = (ConstantKernel(1.0, (1e-2, 1e2)) * Matern(0.5, (DELTA_MIN_LENGTH, 1e1), nu=2.5)
              + WhiteKernel(1.0, (1e-2, 1e2)))
    gp = GaussianProcessRegressor(kernel, normalize_y=False, n_restarts_optimizer=3, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gp.fit(U, r)
    return gp


def best_point(surface, target: float, bounds, seed: int) -> np.ndarray:
    """The candidate whose predicted angle is expected closest to the target,
    (mu - target)^2 + se^2 (the choice GP-BO makes on its own surface)."""
    C = sobol_design(bounds, CANDIDATES, seed=seed + 11)
    mu, se = surface.predict(C)
    return C[int(np.argmin((mu - target) ** 2 + se**2))]


def solution_set(surface, target: float, target_se: float, bounds, seed: int):
    """Candidates (a Sobol cloud) whose predicted angle is within its standard error (and the
    measurement's) of the target."""
    C = sobol_design(bounds, CANDIDATES, seed=seed + 7)
    mu, se = surface.predict(C)
    inside = np.abs(mu - target) <= np.sqrt(se**2 + target_se**2)
    return C, mu, se, inside


def _farthest(candidates: np.ndarray, chosen: list, bounds, n: int) -> list:
    """n points of `candidates` each farthest (in box units) from all chosen so far."""
    span = bounds[:, 1] - bounds[:, 0]
    U = (candidates - bounds[:, 0]) / span
    picked = []
    ref = [(np.asarray(c) - bounds[:, 0]) / span for c in chosen]
    for _ in range(min(n, len(U))):
        d = np.full(len(U), np.inf) if not ref else np.min([np.linalg.norm(U - r, axis=1) for r in ref], axis=0)
        i = int(np.argmax(d))
        picked.append(candidates[i])
        ref.append(U[i])
    return picked


def run_repose_stage(stage, calibrator_name: str, n_low: int, n_high: int, batch: int, evaluator,
                     fixed: dict, seed: int, seed_base: int, pictures_dir=None, bar=None,
                     effects: dict | None = None, consistent: bool = False, granule: dict | None = None) -> dict:
    """The multi-fidelity repose stage: a Sobol design of `fast` piles, a first batch of
    `paper` piles spread over the surrogate's range, the calibrator against the target mapped
    onto the fast piles' scale (the one ask/tell loop), `paper` piles on the predicted
    solution set, and the result. `consistent`: the measurement was made at the fast numerics
    (the stage's conditions are the fast bench's): no paper pile, and the result is the
    calibration at that fidelity, not an uncorrected one."""
    st = _ReposeRuns(stage, n_low, 0 if consistent else n_high, batch, evaluator, fixed, seed, seed_base, pictures_dir,
                     bar, effects, granule)
    if consistent:
        st.low_kwargs["conditions"] = dict(stage.conditions)
        n_high = 0
    low = st.design()
    link = st.spread(low)
    t_low = st.T if link is None else link.inverse(st.T)
    cal = build_calibrator(calibrator_name, st.space, t_low, seed)
    cal.tell(np.array(st.low_X), np.array(st.low_y))
    ask_tell(cal, st.run_low, n_low - st.n_design, batch)
    low = st.surface()
    while n_high > 0 and st.counts["high"] < n_high:
        st.run_high(st.solution_points(calibrator_name, low, min(batch, n_high - st.counts["high"])), "set")
    if not consistent:
        return {**st.result(calibrator_name, low), "consistent": False}
    # At the file's own numerics no paper pile checks the recommendation: CHECK_PILES piles at
    # it do (the paper runs' part). Where they miss the target, the fast surface misled the
    # calibrator (a few piles over a 3-parameter box, each scattering by a degree): the piles
    # join the surface, the calibrator goes on for one budget more, and new piles check its
    # new recommendation.
    x, angles = st.check_piles(calibrator_name, low)
    extended = 0
    if _piles_missed(angles, st.T, stage.target_se):
        extended = n_low
        if bar is not None:
            bar.total += n_low + CHECK_PILES
            bar.refresh()
        st.low_X += [np.asarray(x, dtype=np.float64)] * len(angles)
        st.low_y += angles
        cal.tell(np.array([x] * len(angles)), np.array(angles))
        ask_tell(cal, st.run_low, n_low, batch)
        low = st.surface()
        _, angles = st.check_piles(calibrator_name, low)
    out = st.result(calibrator_name, low)
    checked = _check(angles, st.T, stage.target_se)  # None: every check pile failed (the fit then judges)
    out["check"] = None if checked is None else {**checked, "fidelity": LOW, "extended": extended}
    return {**out, "consistent": True}


CHECK_PILES = 4  # fast piles at a consistent stage's recommendation
CHECK_SEED_OFFSET = 40_000  # their seeds: seed_base + CHECK_SEED_OFFSET + j


def _piles_missed(angles, target: float, target_se) -> bool:
    """Whether the check piles' mean misses the target by more than two standard errors of the
    difference (theirs and the measured mean's) and by more than the stage's 0.25 deg."""
    c = _check(angles, target, target_se)
    return c is not None and c["z"] is not None and not c["confirmed"] and abs(c["mean"] - target) > REPOSE_TOLERANCE


class _ReposeRuns:
    """The repose stage's runs at both fidelities and the surfaces made of them."""

    def __init__(self, stage, n_low, n_high, batch, evaluator, fixed, seed, seed_base, pictures_dir, bar, effects,
                 granule=None):
        self.stage, self.n_low, self.n_high, self.batch, self.evaluator = stage, n_low, n_high, batch, evaluator
        self.seed, self.seed_base, self.pictures_dir, self.bar = seed, seed_base, pictures_dir, bar
        self.names = list(stage.varied)
        self.bounds = np.array([stage.ranges[n] for n in self.names], dtype=np.float64)
        self.space = {n: stage.ranges[n] for n in self.names}
        self.T = stage.target
        self.low_kwargs = {"fidelity": LOW, "target": self.T, "ranges": self.space, "fixed_parameters": fixed}
        self.high_kwargs = {"fidelity": HIGH, "target": self.T, "ranges": self.space, "fixed_parameters": fixed,
                            "conditions": dict(stage.conditions)}
        if effects:
            self.low_kwargs["effects"] = self.high_kwargs["effects"] = dict(effects)
            if any(EFFECTS[e].random for e in effects):
                # The fast preset's granules are too soft for clumps and mixed sizes: they overlap
                # past the engine's limit while the fill settles (zbgym.synth.REPOSE_STIFFNESS_SCALE).
                self.low_kwargs["conditions"] = {"stiffness_scale": REPOSE_STIFFNESS_SCALE}
        if granule is not None:
            from ..granule_card import load_granule

            self.low_kwargs["granule"] = self.high_kwargs["granule"] = granule
            if load_granule(granule).random:  # a card's clump or mixed sizes: stiffer, as for the effects above
                self.low_kwargs["conditions"] = {"stiffness_scale": REPOSE_STIFFNESS_SCALE}
        self.low_X, self.low_y, self.high = [], [], []  # high: dicts of x, value, phase, key, seed, ...
        self.counts = {"low": 0, "high": 0}
        self.n_design = max(2 * len(self.names) + 2, n_low // 2)

    def run_low(self, X) -> list[dict]:
        tasks = [make_task("repose", self.stage.env_id, self.low_kwargs, dict(zip(self.names, map(float, x))),
                           self.seed_base + self.counts["low"] + i) for i, x in enumerate(X)]
        rows = self.evaluator.run(tasks)
        for x, r in zip(X, rows):
            self.counts["low"] += 1
            if r["status"] == "ok":
                self.low_X.append(np.asarray(x, dtype=np.float64))
                self.low_y.append(r["value"])
        if self.bar is not None:
            self.bar.update(len(X))
        return rows

    def run_high(self, X, phase: str):
        tasks = []
        for i, x in enumerate(X):
            seed_i = self.seed_base + HIGH_SEED_OFFSET + self.counts["high"] + i
            pic = None if self.pictures_dir is None else str(self.pictures_dir / f"repose_paper_{seed_i}.png")
            tasks.append(make_task("repose", self.stage.env_id, self.high_kwargs, dict(zip(self.names, map(float, x))),
                                   seed_i, picture=pic))
        rows = self.evaluator.run(tasks)
        for x, t, r in zip(X, tasks, rows):
            self.counts["high"] += 1
            if r["status"] == "ok":
                self.high.append({"x": np.asarray(x, dtype=np.float64), "value": r["value"], "phase": phase,
                                  "key": r["key"], "seed": r["seed"], "picture": t["picture"],
                                  "details": r["info"].get("details", {})})
        if self.bar is not None:
            self.bar.update(len(X))
            if self.high:
                self.bar.set_postfix_str(f"paper runs {len(self.high)}, last {self.high[-1]['value']:.2f} deg")

    def check_piles(self, calibrator_name: str, low) -> tuple[np.ndarray, list[float]]:
        """CHECK_PILES fast piles at the recommendation now, at seeds of their own (the next
        ones after any earlier check's); (the recommendation, their angles without the failed)."""
        x = self.calibrated(calibrator_name, low)[3]
        first = self.counts.get("check", 0)
        tasks = [make_task("repose", self.stage.env_id, self.low_kwargs, dict(zip(self.names, map(float, x))),
                           self.seed_base + CHECK_SEED_OFFSET + first + i) for i in range(CHECK_PILES)]
        rows = self.evaluator.run(tasks)
        self.counts["check"] = first + CHECK_PILES
        if self.bar is not None:
            self.bar.update(CHECK_PILES)
        return x, [r["value"] for r in rows if r["status"] == "ok"]

    def surface(self):
        return ReferenceSurface(self.bounds, np.array(self.low_X), np.array(self.low_y), seed=self.seed)

    def link_of(self, low):
        if not self.high:
            return None
        f, f_se = low.predict(np.array([h["x"] for h in self.high]))
        return fit_link(f, np.array([h["value"] for h in self.high]), f_se)

    def paper_surface(self, low, link):
        X = np.array([h["x"] for h in self.high]) if self.high else None
        return PaperSurface(low, link, X, np.array([h["value"] for h in self.high]), self.seed)

    def _in_batches(self, points, fn, *args):
        for i in range(0, len(points), self.batch):
            fn(points[i:i + self.batch], *args)

    def design(self):
        """1. The low-fidelity Sobol design; its surface."""
        self._in_batches(list(sobol_design(self.bounds, self.n_design, seed=self.seed)), self.run_low)
        if len(self.low_y) < 2 * len(self.names) + 2:
            raise RuntimeError(f"repose stage: only {len(self.low_y)} of {self.n_design} low-fidelity runs "
                               "succeeded; too few for a response surface")
        return self.surface()

    def spread(self, low):
        """2. A first paper batch spread over the surrogate's range; the link it gives (None without)."""
        if self.n_high <= 0:
            return None
        h1 = min(self.n_high, max(2, self.batch))
        Xd = np.array(self.low_X)
        f, _ = low.predict(Xd)
        order = np.argsort(f, kind="stable")
        picks = [Xd[order[min(len(order) - 1, int((i + 0.5) / h1 * len(order)))]] for i in range(h1)]
        self._in_batches(picks, self.run_high, "spread")
        return self.link_of(low)

    def calibrated(self, calibrator_name: str, low):
        """The paper surface and its best point now (the calibrator's recommendation until the
        discrepancy surface exists); the target on the fast piles' scale."""
        link = self.link_of(low)
        t_low = self.T if link is None else link.inverse(self.T)
        paper = self.paper_surface(low, link)
        x = (best_point(paper, self.T, self.bounds, self.seed) if paper.delta is not None
             else _recommend(calibrator_name, self.space, t_low, self.seed, self.low_X, self.low_y))
        return paper, link, t_low, x

    def solution_points(self, calibrator_name: str, low, k: int) -> list:
        """5. The next k paper points: the calibrated one (if new), then the predicted solution
        set's points farthest from those chosen."""
        paper, _, _, rec = self.calibrated(calibrator_name, low)
        C, mu, se, inside = solution_set(paper, self.T, self.stage.target_se or 0.0, self.bounds, self.seed)
        chosen = [h["x"] for h in self.high if h["phase"] == "set"]
        pts = [] if any(np.allclose(rec, c) for c in chosen) else [rec]
        if len(pts) < k:
            pool = C[inside] if inside.sum() >= k else C[np.argsort(np.abs(mu - self.T))[:64]]
            pts += _farthest(pool, chosen + pts, self.bounds, k - len(pts))
        return pts

    def result(self, calibrator_name: str, low) -> dict:
        """6. The calibrated point, its prediction, the solution set, the box's reach, the runs."""
        names, bounds, T, high, stage = self.names, self.bounds, self.T, self.high, self.stage
        paper, link, t_low, x_star = self.calibrated(calibrator_name, low)
        mu_star, se_star = paper.predict(x_star[None])
        C, mu, se, inside = solution_set(paper, T, stage.target_se or 0.0, bounds, self.seed)
        sol = C[inside]
        checks = [h["value"] for h in high if h["phase"] == "set"]
        # Can the box reach the target at all? The predicted angle's range over it, and where
        # the calibrated point sits (a point at a face of the box means the target lies beyond).
        lo_i, hi_i = int(np.argmin(mu)), int(np.argmax(mu))
        at_edge = [n for n, v, (a, b) in zip(names, x_star, bounds) if min(v - a, b - v) <= 0.01 * (b - a)]
        reach = {"min": float(mu[lo_i]), "min_se": float(se[lo_i]), "max": float(mu[hi_i]), "max_se": float(se[hi_i]),
                 "min_at": dict(zip(names, map(float, C[lo_i]))), "max_at": dict(zip(names, map(float, C[hi_i]))),
                 "reachable": bool(mu[lo_i] - se[lo_i] <= T <= mu[hi_i] + se[hi_i]), "at_edge": at_edge}
        out = {
            "target": T, "target_se": stage.target_se,
            "parameters": dict(zip(names, map(float, x_star))),
            "predicted_angle": float(mu_star[0]), "predicted_angle_se": float(se_star[0]),
            "paper_run_sd": (None if link is None else
                             float(np.sqrt(paper.delta.kernel_.k2.noise_level)) if paper.delta is not None else link.s),
            "corrected": link is not None,
            "link": None if link is None else link.to_dict(),
            "discrepancy": None if paper.delta is None else {
                "runs": len(high), "kernel": str(paper.delta.kernel_),
                "scatter_sd": float(np.sqrt(paper.delta.kernel_.k2.noise_level)),
                "sd": float(np.sqrt(paper.delta.kernel_.k1.k1.constant_value)),
                "length": float(paper.delta.kernel_.k1.k2.length_scale)},
            "target_low": float(t_low),
            "low": {"runs": self.counts["low"], "ok": len(self.low_y), "design": self.n_design, "angles": [float(v) for v in self.low_y],
                    "noise_sd": low.noise_sd, **low.cross_validate()},
            "high_runs": [{"parameters": dict(zip(names, map(float, h["x"]))), "angle": h["value"], "phase": h["phase"],
                           "seed": h["seed"], "picture": h["picture"],
                           "surrogate": float(low.predict(h["x"][None])[0][0])} for h in high],
            "check": _check(checks, T, stage.target_se),
            "solution_set": {"fraction_of_box": float(inside.mean()), "points": len(sol),
                             "span": {n: ([float(sol[:, i].min()), float(sol[:, i].max())] if len(sol) else None)
                                      for i, n in enumerate(names)}},
            "uncertainty": {n: (float(sol[:, i].std()) if len(sol) > 1 else None) for i, n in enumerate(names)},
            "reach": reach,
            "_surface": paper, "_low": low,
        }
        return out


def _check(angles, target, target_se):
    """The paper runs at calibrated combinations against the measured angle: their mean, its
    standard error and z = (mean - target) / sqrt(se^2 + target_se^2); confirmed when |z| <= 2.
    With one run, its scatter is not known and no verdict is given."""
    if not angles:
        return None
    mean = float(np.mean(angles))
    if len(angles) < 2:
        return {"runs": 1, "mean": mean, "se": None, "z": None, "confirmed": None}
    se = float(np.std(angles, ddof=1) / math.sqrt(len(angles)))
    z = (mean - target) / math.sqrt(se * se + (target_se or 0.0) ** 2)
    return {"runs": len(angles), "mean": mean, "se": se, "z": float(z), "confirmed": bool(abs(z) <= 2.0)}


def _recommend(calibrator_name, space, target, seed, X, y) -> np.ndarray:
    """The recommendation of a fresh calibrator told every low-fidelity run (a pure function of
    the runs, so a resumed campaign gets the same)."""
    cal = build_calibrator(calibrator_name, space, target, seed)
    cal.tell(np.array(X), np.array(y))
    rec = cal.recommend()
    return np.array([rec.parameters[n] for n in cal.names], dtype=np.float64)
