"""The sequential design for a costly test (zbgym.diagnosis.sequential) on analytic surfaces: a
cheap test (six drop heights) and a costly one (two cylinders), three candidates. The bound must
hold data set by data set and draw by draw, the rule must never name an effect that the design
simulating every candidate would not, and it must save the costly runs where they cannot
change the verdict."""
from __future__ import annotations

import numpy as np
import pytest

from zbgym.diagnosis import sequential, stats
from zbgym.diagnosis.stats import Scatter


class Analytic:
    """mean = theta x (1 + a S (x - x0) / w) + b S at conditions x, on a parameter axis [0.5, 2];
    run-to-run s.d. `sd` at every node (K runs per node), the same for every model."""

    def __init__(self, x, a=0.0, b=0.0, x0=0.0, w=1.0, sd=0.0, k=1):
        self.x = np.asarray(x, dtype=float)
        self.a, self.b, self.x0, self.w = a, b, x0, w
        self.theta_nodes = np.array([0.5, 2.0])
        self.kurtosis = 0.0
        self.sd, self.k = sd, k
        self.node_sd = np.full((len(self.x), 2, 1), float(sd))
        self.node_count = np.full((len(self.x), 2, 1), k)

    def strength_range(self):
        return 0.0, 1.0

    def evaluate(self, theta, strengths):
        x = self.x[:, None, None]
        th = np.asarray(theta)[None, :, None]
        s = np.asarray(strengths)[None, None, :]
        mean = th * x * (1 + self.a * s * (x - self.x0) / self.w) + self.b * s
        sd = np.full(mean.shape, self.sd)
        return mean, sd, sd**2 / self.k

    def numerical_variance(self):
        return np.zeros(len(self.x))

    def mean_weight(self, theta, strengths):
        return np.full((len(self.x), len(np.atleast_1d(theta)), len(np.atleast_1d(strengths))), 1.0 / self.k)


DROP_X = np.arange(1.0, 7.0)
PILE_X = np.array([4.0, 5.0])  # two cylinders, in a scale where theta 1 gives angles of 4 and 5
PILE_SD, PILE_K = 0.4, 3
TOL = 1e-4
# Candidates: A shows in the drop only, B in the piles only (the difference between cylinders),
# C in both (a shift the drop's parameter cannot absorb, a small tilt of the piles).
CANDIDATES = {"A": ((0.2, 0.0), (0.0, 0.0)), "B": ((0.0, 0.0), (1.5, 0.0)), "C": ((0.0, 0.3), (0.3, 0.0))}


def surfaces(candidate_k=PILE_K):
    """`candidate_k`: the candidates' piles per node (the sphere's PILE_K; fewer as
    Calibrated.candidate_seeds makes them)."""
    out = {"none": {"drop": Analytic(DROP_X, x0=3.0), "repose": Analytic(PILE_X, x0=4.5, sd=PILE_SD, k=PILE_K)}}
    for e, ((a, b), (ar, br)) in CANDIDATES.items():
        out[e] = {"drop": Analytic(DROP_X, a, b, x0=3.0),
                  "repose": Analytic(PILE_X, ar, br, x0=4.5, w=PILE_X[1], sd=PILE_SD, k=candidate_k)}
    return out


def data(rng, truth=None, s=0.0, theta=1.2, n=5):
    """A file of the sphere (truth None) or of a candidate at strength s: drop noise 0.2, pile
    noise 0.3 plus the runs' own scatter."""
    surf = surfaces()["none" if truth is None else truth]
    out = {}
    for test, sd, noise in (("drop", 0.0, 0.2), ("repose", PILE_SD, 0.3)):
        mean, _, _ = surf[test].evaluate(np.array([theta]), np.array([s]))
        mu = mean[:, 0, 0]
        y = mu[:, None] + np.sqrt(noise**2 + sd**2) * rng.standard_normal((len(mu), n))
        key = "drop_height_mm" if test == "drop" else "cylinder_diameter_mm"
        out[test] = stats.TestData(test, [{key: float(v)} for v in surf[test].x], y.mean(1), y.var(1, ddof=1),
                                   np.full(len(mu), float(n)), noise)
    return out


def restricted(simulated):
    """The surfaces the sequential design has after simulating `simulated` in the piles."""
    full = surfaces()
    return {e: (t if e == "none" or e in simulated else {"drop": t["drop"]}) for e, t in full.items()}


def run_rule(d, seed, draws=150):
    """The rule as zbgym.diagnosis.procedure runs it: simulate the open candidate with the
    largest bound until none is open."""
    simulated = []
    while True:
        scr = sequential.screen(restricted(simulated), d, list(CANDIDATES), True, seed, simulated, draws=draws)
        nxt = scr.next_candidate()
        if nxt is None:
            return scr, simulated
        simulated.append(nxt)


def named(scr):
    stat = [(s, e) for e, s, f in zip(scr.effects, scr.statistics, scr.simulated) if f and s > scr.threshold]
    return max(stat)[1] if stat else "none"


def test_the_shared_scatter_is_the_spheres_pooled_over_its_parameter_nodes():
    s = Analytic(PILE_X, sd=PILE_SD, k=PILE_K)
    s.node_sd[1, 0, 0] = 0.2  # one node scatters less: pooled with its neighbour's at equal counts
    c = Scatter.of(s)
    assert c.k == PILE_K
    assert c.sd == pytest.approx([PILE_SD, np.sqrt((0.2**2 + PILE_SD**2) / 2)])


def test_a_model_takes_the_shared_scatter_with_its_own_runs_per_node_and_never_more_than_the_spheres():
    c = Scatter(np.array([PILE_SD, PILE_SD]), PILE_K)
    mean = np.zeros((2, 3, 4))
    sd, var = c.applied(mean, 1 / 2)
    assert sd.shape == mean.shape and np.allclose(var, PILE_SD**2 / 2)
    assert np.allclose(c.applied(mean)[1], PILE_SD**2 / PILE_K)
    with pytest.raises(ValueError, match="saturated bound"):
        c.applied(mean, 1 / (PILE_K + 1))
    d = data(np.random.default_rng(4), "B", 0.8)
    m = stats.Model.build("B", surfaces(2)["B"], d, scatter=sequential.shared_scatter(surfaces()["none"]))
    assert np.allclose(m.pred["repose"][2], PILE_SD**2 / 2)  # numerical variance 0 on these surfaces


@pytest.mark.parametrize("candidate_k", [PILE_K, 2])
@pytest.mark.parametrize("truth, strength", [(None, 0.0), ("A", 0.7), ("B", 0.8), ("C", 0.6)])
def test_the_bound_holds_for_every_data_set_and_every_bootstrap_draw(truth, strength, candidate_k):
    rng = np.random.default_rng(11)
    for k in range(6):
        d = data(rng, truth, strength)
        full = sequential.screen(surfaces(candidate_k), d, list(CANDIDATES), True, k, draws=100)
        bounded = sequential.screen(restricted([]), d, list(CANDIDATES), True, k, [], draws=100)
        assert all(full.simulated) and not any(bounded.simulated)
        # Up to the fits' parabolic refinement between the fine grid's points (its vertex of a
        # sum is not the sum of the vertices): measured below 1e-5.
        assert np.all(bounded.statistics >= full.statistics - TOL)
        # The same draws (the sphere's fit and the seed are the same): draw by draw.
        assert np.all(bounded.boot >= full.boot - TOL)
        assert bounded.threshold >= full.threshold - TOL
        if truth in (None, "A"):
            # Where the piles are the sphere's, A's bound (A shows in the drop only) exceeds its
            # statistic by the sphere's lack of fit of two piles (one degree of freedom).
            assert bounded.statistics[0] - full.statistics[0] < 12.0


def test_the_rule_names_an_effect_only_where_the_full_design_does_and_saves_the_piles_on_sphere_files():
    rng = np.random.default_rng(5)
    trials, alarms_full, alarms_rule, stopped_at_once = 40, 0, 0, 0
    for k in range(trials):
        d = data(rng)
        full = sequential.screen(surfaces(), d, list(CANDIDATES), True, k, draws=100)
        scr, simulated = run_rule(d, k, draws=100)
        verdict_full, verdict_rule = named(full), named(scr)
        alarms_full += verdict_full != "none"
        alarms_rule += verdict_rule != "none"
        if verdict_rule != "none":  # the rule's threshold is at least the full design's, on the same draws
            assert verdict_full != "none" and scr.threshold >= full.threshold - TOL
        stopped_at_once += not simulated
    # 5 % nominal over the three candidates at once: 2 expected of 40, 7 or more is p < 0.005.
    assert alarms_rule <= alarms_full <= 6
    # On sphere files the cheap test and the sphere's own piles mostly settle the verdict.
    assert stopped_at_once >= 0.7 * trials


@pytest.mark.parametrize("truth, strength", [("A", 0.7), ("B", 1.0)])
def test_the_rule_finds_an_effect_that_shows_in_either_test(truth, strength):
    rng = np.random.default_rng(3)
    d = data(rng, truth, strength)
    scr, simulated = run_rule(d, 0)
    assert named(scr) == truth == named(sequential.screen(surfaces(), d, list(CANDIDATES), True, 0, draws=150))
    assert truth in simulated  # named only once simulated in every test
    assert scr.settled


def test_a_round_opens_only_the_candidates_that_can_change_the_verdict():
    rng = np.random.default_rng(3)
    d = data(rng, "A", 0.7)
    scr = sequential.screen(restricted([]), d, list(CANDIDATES), True, 0, [], draws=150)
    # A's drop alone puts its bound far above the rest: it is simulated first.
    assert scr.next_candidate() == "A"
    after = sequential.screen(restricted(["A"]), d, list(CANDIDATES), True, 0, ["A"], draws=150)
    lead = after.statistics[0]
    assert after.leader() == lead > after.threshold
    bar = max(lead, after.threshold)
    assert after.open_candidates() == [e for e, b in zip(list(CANDIDATES)[1:], after.statistics[1:]) if b > bar]


def test_a_leader_that_fails_the_held_out_check_closes_no_candidate():
    """The verdict skips a candidate that predicts left-out conditions worse than the sphere,
    so its statistic must not close a candidate whose bound lies below it."""
    def screening(heldout):
        return sequential.Screening(["A", "B"], None, None, [None, None], [None, None], np.array([50.0, 40.0]),
                                    [True, False], 20.0, np.zeros((2, 1)), 1, ("repose",), heldout)

    assert screening([True, None]).open_candidates() == [] and screening([True, None]).settled
    assert screening([None, None]).open_candidates() == []  # not judged (one condition a test): it leads
    failed = screening([False, None])
    assert failed.leader() == -np.inf and failed.open_candidates() == ["B"] and failed.next_candidate() == "B"
