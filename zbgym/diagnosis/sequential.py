"""The screening, and the sequential design for a costly test (the repose: Calibrated.costly):
its runs are made candidate by candidate, only while they can still change the verdict.

The first round simulates every candidate in the cheap tests (drop, roll, slip) and only the
sphere in the costly ones. Each round then
- fits the sphere on every test, each candidate already simulated in the costly tests on every
  test, and each other candidate on the cheap tests alone;
- bounds each unsimulated candidate's statistic (stats.bound_statistic): its fit of the cheap
  tests plus the saturated likelihood of the costly ones. A costly test's run-to-run scatter is
  the sphere's, shared by every model (stats.Scatter), so no model's likelihood of it exceeds
  the saturated one whatever its runs would show, and the bound holds for any data (up to the
  fits' parabolic refinement between the fine grid's points: a vertex of a sum is not the sum
  of the vertices; below 1e-5 on the analytic surfaces of tests/test_diagnosis_sequential.py);
- sets the threshold by the parametric bootstrap of the largest of the simulated candidates'
  statistics and the others' bounds, draw by draw;
- stops when no unsimulated candidate can change the verdict (every bound at or below the
  threshold, or below the leader's statistic once it is above it; the leader is a candidate
  the verdict can name, one that predicts left-out conditions no worse than the sphere); otherwise the candidate with
  the largest bound is simulated in the costly tests, and the round repeats.

Why the false-alarm rate holds for the rule as run: for whatever set E of candidates has been
simulated when it stops, the largest of E's statistics and the others' bounds is, data set by
data set, at least the largest statistic of the design that simulates every candidate; so its
quantile t_E is at least that design's threshold t, and a simulated statistic above t_E means
the full design's largest statistic is above t, which happens with probability at most
1 - LEVEL under the sphere, however E came to be chosen. With every candidate simulated the
rule is the full design. The price of the bound is power: a threshold raised by the
unsimulated candidates' bounds, which the rounds remove where they matter.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import stats
from .stats import Fit, Model, Scatter, fit
from .surface import CALIBRATION


@dataclass
class Screening:
    """One round of the screening: the sphere and every candidate, fitted."""

    effects: list  # the candidates, in order
    sphere: Model
    sphere_fit: Fit
    models: list  # per candidate: its model of every test, or of the cheap tests (None: no cheap test)
    fits: list  # per candidate: the fit of that model (None where the model is None)
    statistics: np.ndarray  # per candidate: its statistic, or its bound where unsimulated
    simulated: list  # per candidate: True where it is simulated in every test
    threshold: float
    boot: np.ndarray  # (candidates, draws): the same quantities on the bootstrap's data
    draws: int
    costly: tuple  # the costly tests
    # Per candidate: whether it predicts left-out conditions better than the sphere (False
    # bars it from the verdict, as in procedure.diagnose); None where not judged (unsimulated,
    # at or below the threshold, or no test with two conditions).
    heldout_better: list = None

    def leader(self) -> float:
        """The largest statistic of a simulated candidate that can be the verdict (-inf: none)."""
        ok = [s for s, f, h in zip(self.statistics, self.simulated, self.heldout_better or [None] * len(self.effects))
              if f and h is not False]
        return float(max(ok)) if ok else -np.inf

    def open_candidates(self) -> list[str]:
        """The unsimulated candidates whose bound could change the verdict: above the threshold
        and, once a simulated candidate is above it, above that candidate's statistic."""
        bar = max(self.threshold, self.leader())
        return [e for e, s, b in zip(self.effects, self.simulated, self.statistics) if not s and b > bar]

    @property
    def settled(self) -> bool:
        return not self.open_candidates()

    def next_candidate(self) -> str | None:
        """The open candidate with the largest bound (None once settled)."""
        ranked = self.next_candidates()
        return ranked[0] if ranked else None

    def next_candidates(self) -> list[str]:
        """The open candidates, largest bound first."""
        return sorted(self.open_candidates(), key=lambda e: -self.statistics[self.effects.index(e)])


def shared_scatter(sphere_surfaces: dict) -> dict:
    """The costly tests' scatter, shared by every model: the sphere's (stats.Scatter.of)."""
    return {t: Scatter.of(s) for t, s in sphere_surfaces.items() if CALIBRATION[t].costly}


def screen(surfaces: dict, data: dict, effects, quick: bool, seed: int, simulated=None,
           draws: int | None = None) -> Screening:
    """The screening on the runs made so far. `surfaces`: model -> {test: Surface}, every test
    for the sphere and the simulated candidates, the cheap tests for the others; `simulated`:
    the candidates simulated in the costly tests (None: all of them, the full design)."""
    effects = list(effects)
    costly = tuple(t for t in data if CALIBRATION[t].costly)
    simulated = set(effects) if simulated is None or not costly else set(simulated)
    scatter = shared_scatter(surfaces["none"])
    sphere = Model.build("none", surfaces["none"], data, scatter=scatter)
    sphere_fit = fit(sphere)
    numerical = sphere.numerical  # every candidate carries the sphere's interpolation error
    sat = sum(stats.saturated_of(sphere, t, data[t]) for t in costly) if costly else 0.0
    cheap_data = {t: d for t, d in data.items() if t not in costly}
    models, fits, statistics, flags = [], [], [], []
    for e in effects:
        if e in simulated:
            m = Model.build(e, surfaces[e], data, numerical, scatter)
            f = fit(m)
            statistics.append(2 * (f.loglik - sphere_fit.loglik))
        else:
            m = (Model.build(e, {t: surfaces[e][t] for t in cheap_data}, cheap_data, numerical)
                 if cheap_data else None)
            f = fit(m) if m is not None else None
            statistics.append(stats.bound_statistic(sphere_fit, f, sat))
        models.append(m)
        fits.append(f)
        flags.append(e in simulated)
    if draws is None:
        from .procedure import BOOTSTRAP_DRAWS, QUICK_BOOTSTRAP_DRAWS

        draws = QUICK_BOOTSTRAP_DRAWS if quick else BOOTSTRAP_DRAWS
    full = [m for m, s in zip(models, flags) if s]
    bounded = [m for m, s in zip(models, flags) if not s]
    threshold, boot = stats.bootstrap_threshold(sphere, sphere_fit, full, data, draws, np.random.default_rng([seed, 3]),
                                                bounded=bounded, unsimulated=costly)
    # bootstrap_threshold returns the simulated candidates' rows first: back to the candidates' order.
    order = [i for i, s in enumerate(flags) if s] + [i for i, s in enumerate(flags) if not s]
    rows = np.empty_like(boot)
    rows[order] = boot
    statistics = np.array(statistics, dtype=float)
    held = [_heldout_better(sphere, m, data) if f and s > threshold else None
            for m, f, s in zip(models, flags, statistics)]
    return Screening(effects, sphere, sphere_fit, models, fits, statistics, flags, threshold, rows, draws, costly,
                     held)


def _heldout_better(sphere: Model, model: Model, data: dict):
    """Whether `model` predicts each left-out condition better than the sphere (rms of the
    standardized errors, stats.heldout, as procedure's ranking judges it); None where no test
    has two conditions."""
    ours, theirs = stats.heldout(model, data), stats.heldout(sphere, data)
    if not ours:
        return None
    rms = lambda h: float(np.sqrt(np.mean([z * z for *_, z, _ in h])))  # noqa: E731
    return bool(rms(ours) < rms(theirs))
