"""What the diagnosis simulates and how it reads the runs: per test, one calibrated contact
parameter on a grid of nodes; per candidate effect, a grid of strengths; every condition of the
measurement file plus probe conditions; then a response surface (mean and run-to-run scatter
of the observable against parameter and strength, at every condition) interpolated between
the nodes by monotone cubics.

The sphere model is every effect's strength-0 node, so the effects are nested in it (the
rolling model is not: its S -> 0 limit is type C without damping, so its surface starts at its
lowest positive node and the sphere stands apart).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..benches import drop, roll
from ..benches.repose import conditions_for
from ..dem import EngineConfig
from ..effects import EFFECTS
from ..measurements import experiment_conditions
from ..sweep import sweep
from ..synth import DEFAULT_CONDITIONS, REPOSE_FIDELITY
from ..synth import simulation_conditions as simulation_conditions_of


@dataclass(frozen=True)
class Calibrated:
    """The contact parameter a test calibrates, the range searched and how it is gridded."""

    parameter: str
    low: float
    high: float
    scale: str  # "linear", "log" or "atan": the axis on which nodes are evenly spaced
    nodes: int  # full grid
    quick_nodes: int
    # The observable's scale for interpolation, on which it is nearly linear in the parameter's
    # axis: "log" for a rolling distance (~ 1 / mu_r), "sqrt" for a rebound height (~ e^2 h, so
    # its root ~ e: on the observable itself the quick grid's surface missed its bench at the
    # study's e_pw by 0.26 standard errors from 320 mm, on its root by 0.01), "identity".
    output: str
    config: EngineConfig | None = None  # numerics (None: the bench's defaults)
    # Runs per node of a model without a random effect: 1 where the bench is deterministic;
    # more where the bench's own set-up scatters (a repose fill's packing is seeded).
    seeds: int = 1
    # Runs per node of a model with one (SEEDS, below; fewer where one run already averages
    # over many granules' draws, as a pile does).
    random_seeds: int | None = None
    # Pool each node's run-to-run s.d. over the parameter's nodes (per condition and strength):
    # where a node has a few runs only, its own s.d. is too rough to interpolate.
    pooled_scatter: bool = False
    # One run costs seconds, not milliseconds: the effects' strength grids are coarser
    # (strength_nodes) and only the file's own conditions are simulated, no probes.
    costly: bool = False
    # Runs per node of a candidate (an effect switched on) where its scatter is the sphere's
    # (stats.Scatter: a costly test's): its node means then need no scatter of their own, only
    # their mean, whose variance the likelihood takes as sd^2 / K with this K. None: as above.
    # At most the sphere's runs per node, so that no candidate's likelihood can pass the
    # saturated one that bounds it (stats.bound_statistic).
    candidate_seeds: int | None = None

    def __post_init__(self):
        sphere = min(self.seeds, self.random_seeds or self.seeds)
        if self.candidate_seeds is not None and not self.costly:
            raise ValueError(f"{self.parameter}: candidate_seeds needs a costly test, whose scatter every model "
                             "shares (stats.Scatter)")
        if self.candidate_seeds is not None and not 1 <= self.candidate_seeds <= sphere:
            raise ValueError(f"{self.parameter}: candidate_seeds {self.candidate_seeds} outside 1-{sphere} "
                             "(the sphere's runs per node)")

    def to_axis(self, value):
        v = np.asarray(value, dtype=float)
        return {"linear": v, "log": np.log(v), "atan": np.arctan(v)}[self.scale]

    def from_axis(self, x):
        x = np.asarray(x, dtype=float)
        return {"linear": x, "log": np.exp(x), "atan": np.tan(x)}[self.scale]

    def to_output(self, value):
        v = np.asarray(value, dtype=float)
        return {"identity": v, "log": np.log(np.maximum(v, 1e-9)), "sqrt": np.sqrt(np.maximum(v, 0.0))}[self.output]

    def from_output(self, y):
        y = np.asarray(y, dtype=float)
        return {"identity": y, "log": np.exp(y), "sqrt": np.square(np.maximum(y, 0.0))}[self.output]

    def grid(self, quick: bool) -> np.ndarray:
        n = self.quick_nodes if quick else self.nodes
        return self.from_axis(np.linspace(self.to_axis(self.low), self.to_axis(self.high), n))


# The drop and the roll take their impacts at a finer step (drop.CONVERGED, roll.CONVERGED): at
# one coarse step a rebound or a distance jitters with the parameter by up to 0.4 standard errors
# of a 5-repeat mean, which no grid can interpolate, and the sphere's surface then missed its own
# bench at the truth by a fixed pattern that the candidates fitted (docs/diagnosis.md, "False
# alarms"; tests/test_diagnosis.py checks both numerics).
CALIBRATION = {
    "drop": Calibrated("e_pw", 0.15, 0.85, "linear", 13, 9, "sqrt", drop.CONVERGED),
    "roll": Calibrated("mu_r_pw", 0.01, 0.3, "log", 13, 9, "log", roll.CONVERGED),
    # A board's angle is Coulomb's whatever its granules' shapes or sizes: over 12 seeds of a
    # clump or a size spread its runs scatter by 0.0001-0.004 deg (s.d. per node, measured on
    # the quick grid), against synth's 0.3 deg per repeat, so 4 runs per node pin the mean
    # (the rare board that tips, about 1 deg early at mu_s_pw 1.6, enters the surfaces' Monte
    # Carlo error as at 12). 12 made the clump boards three quarters of a slip file's cost.
    "slip": Calibrated("mu_s_pw", 0.3, 1.6, "atan", 5, 4, "identity", random_seeds=4),
    # The pile's angle against its rolling friction, the parameter the sphere model has to
    # absorb a shape or a size spread into. 3 runs per node for the sphere: the fill's packing
    # is seeded, and a pile averages over its granules' shapes and sizes. A candidate's piles
    # scatter with the sphere's s.d. in its likelihood (stats.Scatter), and measured they
    # scatter less (0.61 and 0.78 of it for type C and a size spread at 0.5, 12 piles each:
    # docs/diagnosis.md), so 2 per node give its mean: a third fewer of the dearest runs of
    # a diagnosis (a clump's pile at paper numerics is minutes of a core).
    "repose": Calibrated("mu_r_pp", 0.005, 0.3, "log", 4, 3, "identity", seeds=3, random_seeds=3,
                         pooled_scatter=True, costly=True, candidate_seeds=2),
}
SUPPORTED_TESTS = tuple(CALIBRATION)
# Diagnosed only when asked (`tests=`): a repose run costs seconds to minutes, not milliseconds.
DEFAULT_TESTS = tuple(t for t in SUPPORTED_TESTS if t != "repose")
def strength_nodes(effect: str, quick: bool, test: str | None = None) -> tuple:
    """The strengths at which the diagnosis simulates an effect (full or quick grid) in a
    test. A costly test's grid is coarser: the grid's ends in a quick run, the quick grid and
    the full grid's ends in a full one, so that its range is every other test's (they share
    one strength; a nested effect's lower end is the sphere, S = 0)."""
    if effect == "none":
        return ()
    full, fast = EFFECTS[effect].strengths
    grid = fast if quick else full
    if test is None or not CALIBRATION[test].costly:
        return grid
    ends = {max(grid)} if EFFECTS[effect].nested else {min(grid), max(grid)}
    return tuple(sorted(ends if quick else ends | set(fast)))


# Runs per node for an effect that draws a new granule every repeat. Its scatter can be heavy-
# tailed (a clump's rebound over orientations: pooled excess kurtosis about 75), and then a few
# runs mostly miss the tail: with 3 or 6 per node a shape of 0.5 in LAMMPS's drops came out at
# 0.84-1.00 with intervals missing it; with 12 (and the kurtosis in the spread's likelihood)
# at 0.14-0.77, every interval holding 0.5 (docs/diagnosis.md). The full grids keep 12: more
# is unmeasured, and a full drop, roll and slip file already needs 17460 runs.
SEEDS = 12
# Simulation seeds start here: apart from those zbgym synth uses (100 x seed + repeat).
SEED_BASE = 1_000_000
# Each condition draws its own seeds (condition_seeds): with one set of seeds for all, a node's
# runs are the same granules at every condition (a clump's orientations, a spread's sizes),
# and the error of its simulated mean is then shared by the conditions, where the likelihood
# takes each condition's mean as an independent estimate. Measured on the quick drop surface:
# a clump's rebounds over its 12 seeds correlated 0.85-0.998 between drop heights at strengths
# up to 0.4 (0.15-0.35 above 0.6), a size spread's 0.94-0.99, and a shape's strength
# intervals held the truth in 3 of 7 blind cases (docs/diagnosis.md).
SEED_STRIDE = 100  # at most this many seeds per node and condition


def condition_seeds(test: str, values: dict, k: int) -> list[int]:
    """The k simulation seeds of a condition: a block of SEED_STRIDE from a hash of its values,
    the same in every file and run (so files at the same conditions share their runs)."""
    if not 1 <= k <= SEED_STRIDE:
        raise ValueError(f"runs per node must be 1 to {SEED_STRIDE}, got {k}")
    text = json.dumps([test, condition_key(test, values)])
    block = int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") % 1_000_000
    return [SEED_BASE + SEED_STRIDE * block + i for i in range(k)]


LOO_INFLATION = 8.0


def condition_key(test: str, values: dict) -> tuple:
    return tuple(float(values[k]) for k in experiment_conditions(test))


def bench_conditions(test: str, measured: dict, fidelity: str = REPOSE_FIDELITY) -> dict:
    """The bench conditions that simulate a measurement's conditions: the same, except for
    repose, which fills to the measured height at the fidelity's numerics
    (synth.simulation_conditions) and lifts no slower than the fidelity's lift speed (the
    `paper` preset's 2 mm/s is converged: the angle no longer changes below it)."""
    if test != "repose":
        return dict(measured)
    out = simulation_conditions_of(test, measured, fidelity)
    out["lift_speed_mm_s"] = max(float(measured["lift_speed_mm_s"]), conditions_for(fidelity)["lift_speed_mm_s"].default)
    return out


def simulated_conditions(test: str, measured: list[dict]) -> list[dict]:
    """The file's condition sets of a test, then the probes (synth's default conditions with
    the file's first set's other conditions; none for a costly test), without repeats."""
    base = dict(measured[0])
    probes = [] if CALIBRATION[test].costly else [{**base, **p} for p in DEFAULT_CONDITIONS[test]]
    out, seen = [], set()
    for c in list(measured) + probes:
        k = condition_key(test, c)
        if k not in seen:
            seen.add(k)
            out.append({name: float(c[name]) for name in experiment_conditions(test)})
    return out


@dataclass
class Plan:
    """The runs of a diagnosis, test by test."""

    tests: dict  # test -> list of condition dicts (file's first, then probes)
    effects: tuple
    quick: bool
    fidelity: str = REPOSE_FIDELITY  # the repose bench's preset (its numerics)
    # The model the candidates are added to (a material card's: zbgym diagnose --material):
    # its effects, on in every run, and its contact parameters, all but each test's own.
    # Empty: the study's sphere, the bench's defaults.
    base_effects: dict = field(default_factory=dict)
    base_parameters: dict = field(default_factory=dict)
    granule: dict | None = None  # a granule card's fields (zbgym.granule_card); None: the study's sphere

    def runs_per_node(self, effect: str, test: str) -> int:
        cal = CALIBRATION[test]
        if effect != "none" and cal.candidate_seeds is not None:
            return cal.candidate_seeds
        random = (effect != "none" and EFFECTS[effect].random) or any(EFFECTS[e].random for e in self.base_effects)
        if self.granule is not None and not random:
            from ..granule_card import load_granule

            random = load_granule(self.granule).random  # a card's sizes or shape are drawn per run
        return (cal.random_seeds or SEEDS) if random else cal.seeds

    def _parameter_sets(self, test: str) -> list[dict]:
        cal = CALIBRATION[test]
        others = {k: v for k, v in self.base_parameters.items() if k != cal.parameter}
        return [{**others, cal.parameter: float(v)} for v in cal.grid(self.quick)]

    def _effect_set(self, effect: str | None = None, strength: float = 0.0) -> dict:
        return dict(self.base_effects) if effect is None else {**self.base_effects, effect: float(strength)}

    def seeds(self, test: str, k: int) -> list[list[int]]:
        """k seeds for each of the test's conditions (condition_seeds), in their order."""
        return [condition_seeds(test, c, k) for c in self.tests[test]]

    def bench_conditions(self, test: str) -> list[dict]:
        return [bench_conditions(test, c, self.fidelity) for c in self.tests[test]]

    def calls(self, tests=None, models=None):
        """(test, parameter sets, effect sets, seeds) of every sweep call; of `tests` and of the
        models `models` ("none": the sphere) only, where given."""
        for test in self.tests:
            if tests is not None and test not in tests:
                continue
            params = self._parameter_sets(test)
            groups = {}
            for effect in ("none", *self.effects):
                if models is not None and effect not in models:
                    continue
                sets = ([self._effect_set()] if effect == "none" else
                        [self._effect_set(effect, s) for s in strength_nodes(effect, self.quick, test)])
                groups.setdefault(self.runs_per_node(effect, test), []).extend(sets)
            for k, sets in groups.items():
                yield test, params, sets, self.seeds(test, k)

    def costly_tests(self) -> list[str]:
        return [t for t in self.tests if CALIBRATION[t].costly]

    def first_calls(self, sequential: bool):
        """The calls of a diagnosis's first round: every call, or in the sequential design
        (zbgym.diagnosis.sequential) every candidate's cheap tests and the sphere's costly ones."""
        costly = self.costly_tests()
        if not sequential or not costly:
            return list(self.calls())
        return (list(self.calls(tests=[t for t in self.tests if t not in costly]))
                + list(self.calls(tests=costly, models=("none",))))

    def refinement_calls(self, effect: str, strengths):
        """The sweep calls that add `strengths` to an effect's grid in the tests whose runs
        are cheap (Surface's `extra_strengths`; a costly test keeps its grid)."""
        for test in self.tests:
            cal = CALIBRATION[test]
            if not cal.costly:
                yield (test, self._parameter_sets(test), [self._effect_set(effect, s) for s in strengths],
                       self.seeds(test, self.runs_per_node(effect, test)))

    def runs(self, calls=None) -> int:
        """Bench runs of `calls` (as calls() or refinement_calls() yield them; default every call)."""
        return sum(len(p) * len(e) * sum(map(len, s)) for _, p, e, s in (self.calls() if calls is None else calls))

    def sweep_arguments(self, call) -> dict:
        """The arguments of zbgym.sweep's sweep() and plan() for one of calls()'s sweep calls
        (the one place both run_plan and the cost table take them from)."""
        test, params, effect_sets, seeds = call
        return {"test": test, "conditions": self.bench_conditions(test), "seeds": seeds, "parameters": params,
                "effects": effect_sets, "fidelity": self.fidelity if test == "repose" else None,
                "config": CALIBRATION[test].config, "granule": self.granule}


def run_plan(plan: Plan, workers=1, cache_dir=None, progress: bool | None = None, calls=None):
    """Every run of the plan (or of `calls`, as Plan.calls yields them), resumable from
    `cache_dir`, as {test: DataFrame}."""
    import pandas as pd

    out = {}
    for call in (plan.calls() if calls is None else calls):
        test = call[0]
        path = None if cache_dir is None else f"{cache_dir}/{test}.csv"
        df = sweep(**plan.sweep_arguments(call), workers=workers, out=path, progress=progress)
        out[test] = pd.concat([out[test], df], ignore_index=True) if test in out else df
    return out


def pooled_excess_kurtosis(groups) -> float:
    """Excess kurtosis of the runs about their node means, pooled over the nodes of 4 runs or
    more: the sum of the nodes' fourth cumulants over the sum of their sigma^4, each estimated
    without bias (Fisher's k4; sigma^4 from k2^2, whose mean is sigma^4 (1 + 2 / (K - 1)) + k4 /
    K), so nodes of wide scatter weigh most; 0 where no node has 4 runs or any scatter."""
    k4_sum = s4_sum = 0.0
    for values in groups:
        v = np.asarray(values, dtype=float)
        k = len(v)
        if k < 4:
            continue
        dev = v - v.mean()
        m2, m4 = float(np.mean(dev**2)), float(np.mean(dev**4))
        k2 = k * m2 / (k - 1)
        k4 = k * k * ((k + 1) * m4 - 3 * (k - 1) * m2 * m2) / ((k - 1) * (k - 2) * (k - 3))
        k4_sum += k4
        s4_sum += (k2 * k2 - k4 / k) / (1 + 2 / (k - 1))
    return max(0.0, k4_sum / s4_sum) if s4_sum > 0.0 else 0.0


class Surface:
    """Mean and scatter of one test's observable at its simulated conditions, against the
    calibrated parameter (on its axis) and one effect's strength."""

    def __init__(self, test: str, effect: str, runs, conditions: list[dict], quick: bool, extra_strengths=(),
                 base_effects: dict | None = None, base_parameters: dict | None = None):
        """`conditions`: the bench conditions simulated (Plan.bench_conditions);
        `extra_strengths`: strength nodes beyond the grid's (Plan.refinement_calls);
        `base_effects`, `base_parameters`: the model every run of the diagnosis starts from
        (Plan.base_effects, Plan.base_parameters); runs of another base model are left out."""
        base = dict(base_effects or {})
        fixed = {k: v for k, v in (base_parameters or {}).items() if k != CALIBRATION[test].parameter}
        cal = CALIBRATION[test]
        self.test, self.effect, self.cal = test, effect, cal
        self.keys = [condition_key(test, c) for c in conditions]
        self.theta_nodes = cal.to_axis(cal.grid(quick))
        nested = effect == "none" or EFFECTS[effect].nested
        grid = ([0.0] if nested else []) + list(strength_nodes(effect, quick, test))
        self.s_nodes = np.array(sorted(set(grid) | {float(s) for s in extra_strengths}))
        self.nested = nested
        # Every successful run's node (condition, parameter, strength) in one pass; runs of
        # other effects, or off the grid, have none.
        ok = runs[runs["status"] == "ok"]
        where_c = {k: i for i, k in enumerate(self.keys)}
        where_s = {0.0 if s == 0.0 else float(s): m for m, s in enumerate(self.s_nodes)}
        # A run's strength and parameter nodes, read once per distinct JSON text (a few
        # dozen), not per run (tens of thousands).
        node_s, node_t = {}, {}
        for text in ok["effects"].unique():
            effects = json.loads(text)
            if any(effects.get(k) != v for k, v in base.items()):
                node_s[text] = None  # a run of another base model
                continue
            effects = {k: v for k, v in effects.items() if k not in base}
            node_s[text] = (where_s.get(0.0) if not effects else
                            where_s.get(float(effects[effect])) if set(effects) == {effect} else None)
        for text in ok["parameters"].unique():
            given = json.loads(text)
            if any(given.get(k) != v for k, v in fixed.items()):
                node_t[text] = None
                continue
            t = float(cal.to_axis(given[cal.parameter]))
            j = int(np.argmin(np.abs(self.theta_nodes - t)))
            node_t[text] = j if abs(self.theta_nodes[j] - t) <= 1e-9 else None
        conditions_of = zip(*(ok[k].to_numpy(dtype=float).tolist() for k in experiment_conditions(test)))
        groups: dict = {}
        # A table without seeds (made by hand) numbers each node's runs in their order.
        seeds = ok["seed"].to_numpy().tolist() if "seed" in ok else [None] * len(ok)
        for key, params, effects, seed, value in zip(conditions_of, ok["parameters"], ok["effects"], seeds,
                                                     ok["value"].to_numpy().tolist()):
            i, j, m = where_c.get(key), node_t[params], node_s[effects]
            if i is None or j is None or m is None:
                continue
            node = groups.setdefault((i, j, m), {})
            node[len(node) if seed is None else int(seed)] = value
        # Each node's runs by seed (resampled() draws seeds, the same at every node of a condition).
        self.node_runs = {k: (np.array(sorted(v)), np.array([v[x] for x in sorted(v)])) for k, v in groups.items()}
        self._set_nodes({k: values for k, (_, values) in self.node_runs.items()})

    def _set_nodes(self, groups: dict):
        """Node means, s.d.s and counts (and what follows from them) from each node's run values."""
        cal = self.cal
        shape = (len(self.keys), len(self.theta_nodes), len(self.s_nodes))
        mean, sd, count = np.full(shape, np.nan), np.zeros(shape), np.zeros(shape, dtype=int)
        self.kurtosis = pooled_excess_kurtosis(groups.values())
        for (i, j, m), v in groups.items():
            # The arithmetic mean (what repeats average to), on the output's scale (Calibrated.output).
            mean[i, j, m] = float(cal.to_output(v.mean()))
            sd[i, j, m] = v.std(ddof=1) if len(v) > 1 else 0.0
            count[i, j, m] = len(v)
        if cal.pooled_scatter:
            dof = np.maximum(count - 1, 0)
            with np.errstate(invalid="ignore", divide="ignore"):
                pooled = np.sqrt((dof * sd**2).sum(axis=1, keepdims=True) / dof.sum(axis=1, keepdims=True))
            sd = np.broadcast_to(np.nan_to_num(pooled), sd.shape).copy()
        self.node_mean, self.node_sd, self.node_count = mean, sd, count
        self.usable = bool(np.isfinite(mean).all())
        self.missing = int(np.isnan(mean).sum())
        self.interp_var = (self._interpolation_variance() if self.usable
                           else np.zeros((len(self.keys), len(self.s_nodes))))

    def resampled(self, rng) -> "Surface":
        """The surface from a bootstrap sample of its runs: at each condition, as many seeds as
        it has drawn with replacement, and every node of that condition takes the runs of the
        drawn seeds (its nodes share their seeds, condition_seeds; the conditions' are
        independent). What the surface would have been with other granules: its own Monte
        Carlo error, which the strength's profile interval does not see (stats.surface_interval)."""
        out = object.__new__(Surface)
        out.__dict__.update(self.__dict__)
        universe: dict = {}
        for (i, _, _), (seeds, _) in self.node_runs.items():
            universe.setdefault(i, set()).update(seeds.tolist())
        drawn = {}
        for i, u in universe.items():
            u = np.array(sorted(u))
            drawn[i] = rng.choice(u, size=len(u), replace=True)
        groups = {}
        for (i, j, m), (seeds, values) in self.node_runs.items():
            at = np.searchsorted(seeds, drawn[i]).clip(0, len(seeds) - 1)
            take = at[seeds[at] == drawn[i]]
            # A node missing runs (failed) takes the drawn seeds it has; one with none of
            # them keeps its own runs rather than vanishing from the surface.
            groups[(i, j, m)] = values[take] if len(take) else values
        out._set_nodes(groups)
        return out

    def numerical_variance(self):
        """Per condition, the interpolation error's variance at the sphere's end (strength 0,
        or the lowest node). The diagnosis adds the sphere's to every candidate alike: a
        numerical uncertainty must not let a model gain likelihood by being rough."""
        return self.interp_var[:, 0]

    def _interpolation_variance(self):
        """Per condition and strength node, the variance of the interpolation's own error
        (observable units): every interior parameter node predicted from the others, the
        squared errors averaged over the parameter nodes and divided by LOO_INFLATION, since
        leaving a node out doubles the local spacing of a third-order interpolant. Added to
        the variance of the simulated mean, so that the likelihood does not read the
        surface's wiggles as physics (measured on the roll: LOO estimate 0.08-0.12 %, actual
        error at random points 0.05 % rms, 0.1 % at most)."""
        n = len(self.theta_nodes)
        out = np.zeros((len(self.keys), len(self.s_nodes)))
        if n < 4:
            return out
        err = []
        for j in range(1, n - 1):
            keep = [i for i in range(n) if i != j]
            guess = PchipInterpolator(self.theta_nodes[keep], self.node_mean[:, keep, :], axis=1)(self.theta_nodes[j])
            truth = self.node_mean[:, j, :]
            err.append(self.cal.from_output(guess) - self.cal.from_output(truth))
        return np.mean(np.square(err), axis=0) / LOO_INFLATION  # (conditions, strength nodes)

    def evaluate(self, theta, strengths):
        """(mean, run-to-run s.d., variance of the simulated mean from its runs) at every
        condition, on the theta x strength grid: arrays (conditions, len(theta),
        len(strengths)). The interpolation's own error is `numerical_variance()`."""
        theta = np.asarray(theta, dtype=float)
        strengths = np.asarray(strengths, dtype=float)
        mean = self._interp(self.node_mean, theta, strengths)
        sd = np.maximum(0.0, self._interp(self.node_sd, theta, strengths))
        mean = self.cal.from_output(mean)
        k = max(1, int(self.node_count.max()))
        return mean, sd, sd**2 / k

    def mean_weight(self, theta, strengths):
        """1 / K, each node's runs per node interpolated as the means are: with a scatter sd
        that every model shares (stats.Scatter), a simulated mean's variance is sd^2 times this.
        A nested candidate's strength-0 node is the sphere's (its 3 piles), its others its own
        (Calibrated.candidate_seeds)."""
        inverse = 1.0 / np.maximum(self.node_count, 1)  # a node without runs has no mean either
        return self._interp(inverse, np.asarray(theta, dtype=float), np.asarray(strengths, dtype=float))

    def _interp(self, nodes, theta, strengths):
        # Along theta at every strength node, then along strength.
        along = PchipInterpolator(self.theta_nodes, nodes, axis=1, extrapolate=False)(theta)
        if len(self.s_nodes) == 1:
            return np.repeat(along, len(strengths), axis=2)
        if len(self.s_nodes) == 2:
            w = (strengths - self.s_nodes[0]) / (self.s_nodes[1] - self.s_nodes[0])
            return along[:, :, :1] * (1 - w) + along[:, :, 1:2] * w
        return PchipInterpolator(self.s_nodes, along, axis=2, extrapolate=False)(strengths)

    def strength_range(self) -> tuple[float, float]:
        return float(self.s_nodes.min()), float(self.s_nodes.max())


def observable_unit(test: str) -> str:
    return {"drop": "mm", "roll": "mm", "slip": "deg", "repose": "deg"}[test]


__all__ = ["CALIBRATION", "Calibrated", "DEFAULT_TESTS", "Plan", "Surface", "SUPPORTED_TESTS", "bench_conditions",
           "run_plan", "simulated_conditions", "condition_key", "strength_nodes"]
