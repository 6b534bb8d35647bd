"""The diagnosis itself: the inputs checked, the screening of every candidate effect against
the sphere model, the winner's strength refined, the result assembled (the package's
docstring gives the method)."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ..benches.repose import FIDELITIES
from ..effects import EFFECTS
from ..pool import pool_for
from ..study import STUDY_SWEEP_RANGES
from ..synth import NOISE_SD, REPOSE_FIDELITY
from . import sequential, stats
from .stats import LEVEL, TIE_MARGIN, Model, fit, heldout, lack_of_fit, pool, predictions, standardized
from .surface import (CALIBRATION, DEFAULT_TESTS, SUPPORTED_TESTS, Plan, Surface, run_plan, simulated_conditions,
                      strength_nodes)

BOOTSTRAP_DRAWS = 400
QUICK_BOOTSTRAP_DRAWS = 200
# Refits of the winner on bootstrap samples of its surfaces' runs (its strength interval).
SURFACE_DRAWS = 200
QUICK_SURFACE_DRAWS = 100
# The winner's strength refinement (_refine_strength): at most this many rounds of new
# strength nodes, on this grid (no two nodes closer).
REFINE_ROUNDS = 3
REFINE_STEP = 0.01
# How a costly test's runs are spent (zbgym.diagnosis.sequential): "sequential", candidate by
# candidate while they can change the verdict, or "full", every candidate's at once.
DESIGNS = ("sequential", "full")


def check_inputs(table, effects=None, noise_sd=None, budget=None, quick=False, tests=None,
                 fidelity=REPOSE_FIDELITY, material=None, granule=None, sequential: bool = False):
    """(the tests diagnosed, tests left out, effects, noise s.d. per test, the plan): every
    input judged before any simulation. `tests`: those to diagnose (default: the file's, but
    repose only when named, for its cost); `material`: a card whose model (its parameters and
    effects) the candidates are added to, instead of the study's sphere; `granule`: a granule
    card (zbgym.granule_card) every run uses."""
    if granule is not None:
        from ..granule_card import card_fields

        granule = card_fields(granule)
    present = list(dict.fromkeys(table["test"]))
    if tests is None:
        tests = [t for t in present if t in DEFAULT_TESTS]
        if not tests:
            extra = ("; repose is diagnosed when asked (tests=[\"repose\"], --tests repose): its runs take "
                     "seconds to minutes each" if "repose" in present else "")
            raise ValueError(f"the file has no rows of a test the diagnosis covers by default "
                             f"({', '.join(DEFAULT_TESTS)}); it has: {', '.join(present)}{extra}")
    else:
        tests = list(dict.fromkeys(tests))
        for t in tests:
            if t not in SUPPORTED_TESTS:
                raise ValueError(f"the diagnosis does not cover test {t!r}; tests: {', '.join(SUPPORTED_TESTS)}")
            if t not in present:
                raise ValueError(f"test {t!r} has no rows in the file; it has: {', '.join(present)}")
        if not tests:
            raise ValueError("no tests to diagnose")
    if fidelity not in FIDELITIES:
        raise ValueError(f"unknown repose fidelity {fidelity!r}; choose one of: {', '.join(FIDELITIES)}")
    skipped = [t for t in present if t not in tests]
    effects = candidate_effects(effects)
    base_effects, base_parameters = {}, {}
    if material is not None:
        from ..synth import material_model

        base_parameters, base_effects = material_model(material, None, None)
        effects = tuple(e for e in effects if e not in base_effects)  # a card's own effect is no candidate
        if not effects:
            raise ValueError(f"every candidate effect is already in the card ({', '.join(base_effects)}); "
                             "name others with --effects")
    noise = {t: NOISE_SD[t] for t in tests}
    for t, v in (noise_sd or {}).items():
        if t not in NOISE_SD:
            raise ValueError(f"noise sd for unknown test {t!r}")
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"noise sd of {t} must be a number > 0, got {v!r}")
        noise[t] = float(v)
    measured = {t: table[table["test"] == t].to_dict("records") for t in tests}
    data = {t: pool(t, rows, noise[t]) for t, rows in measured.items()}
    plan = Plan({t: simulated_conditions(t, data[t].conditions) for t in tests}, effects, quick, fidelity,
                base_effects, base_parameters, granule)
    first = plan.runs(plan.first_calls(sequential))
    if budget is not None and first > budget:
        raise ValueError(f"the diagnosis needs {first} bench runs{' in its first round' if first < plan.runs() else ''}, "
                         f"more than --budget {budget}; "
                         f"raise the budget, use --quick ({Plan(plan.tests, effects, True, fidelity, base_effects, base_parameters).runs()} runs) "
                         f"or name fewer effects")
    return tests, skipped, effects, noise, data, plan


def plan_diagnosis(table, effects=None, quick: bool = False, tests=None, fidelity: str = REPOSE_FIDELITY,
                   budget: int | None = None, cache_dir=None, workers: int = 1, material=None,
                   noise_sd=None, granule=None, core_budget: float | None = None,
                   design: str = "sequential") -> dict:
    """What diagnose() with these arguments would simulate, simulating nothing: the inputs
    judged as diagnose() judges them, then its runs per test and effect, those `cache_dir`
    already holds and the estimated cost of the rest (zbgym.diagnosis.cost), as
    {"tests", "effects", "quick", "costs" (a DataFrame), **totals}. The totals are the worst
    case, every run of the plan; in the sequential design (a costly test among `tests`) the
    costs' column `sequential` says which rows its first round makes ("first round") and which
    only where their candidate can change the verdict ("if needed"), and `first_round` holds
    the first round's totals: the design's cost lies between the two."""
    from .cost import check_core_budget, plan_costs, summary

    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; choose one of: {', '.join(DESIGNS)}")
    is_sequential = design == "sequential"
    tests, skipped, effects, _, _, plan = check_inputs(table, effects, noise_sd, budget, quick, tests, fidelity,
                                                       material, granule, sequential=is_sequential)
    is_sequential = is_sequential and bool(plan.costly_tests())
    costs = plan_costs(plan, cache_dir)
    totals = summary(costs, workers)
    out = {"tests": tests, "skipped_tests": skipped, "effects": list(effects), "quick": quick,
           "design": "sequential" if is_sequential else "full"}
    if is_sequential:
        costly = set(plan.costly_tests())
        costs["sequential"] = ["if needed" if t in costly and e != "none" else "first round"
                               for t, e in zip(costs["test"], costs["effect"])]
        first = summary(costs[costs["sequential"] == "first round"], workers)
        check_core_budget(first, core_budget)
        out["first_round"] = first
        out["expected"] = expected_costs(costs, first)
    else:
        check_core_budget(totals, core_budget)
    return {**out, "costs": costs, **totals}


def expected_costs(costs, first: dict) -> dict:
    """What the sequential design is expected to spend (estimated core-seconds of the runs
    still to make), between its first round and its worst case:
    - `if_none`: a file of no effect. A round opens a candidate only where its bound passes the
      threshold, and the first round's threshold is the bootstrap's LEVEL quantile of the
      largest bound under the fitted sphere, so a sphere file opens one with probability about
      1 - LEVEL, mostly the one with the largest bound: the first round plus that share of the
      dearest candidate's piles (an estimate; the null study of docs/diagnosis.md opened none
      in 20).
    - `if_effect`: per candidate, a file that shows it: the first round plus its own piles (it
      opens where its bound leads, and once simulated its statistic closes the bounds below it).
      Typical, not a bound: a rival whose bound stays above that statistic opens too, and a
      round on more workers than one candidate's piles fill opens the next ones beside it.
    """
    extra = (costs[costs["sequential"] == "if needed"].groupby("effect")["core_seconds"]
             .apply(lambda c: float(c.fillna(0.0).sum())))
    base = first["estimated_core_seconds"]
    return {"if_none_core_seconds": base + (1 - stats.LEVEL) * float(extra.max() if len(extra) else 0.0),
            "if_effect_core_seconds": {e: base + float(v) for e, v in extra.items()}}


def verdict_notes(winner: dict | None, tests, quick: bool) -> list[str]:
    """What to bear in mind about the winner (a ranking entry, None for the verdict none): an
    effect the blind checks cannot trust without the repose (Effect.needs_repose), and a strength at
    the lowest node of an effect that is not nested (no weaker one was simulated, so its
    interval is cut there: every type C false alarm of the study sat at the quick grid's 0.5)."""
    if winner is None:
        return []
    effect, notes = winner["effect"], []
    if EFFECTS[effect].needs_repose and "repose" not in tests:
        notes.append(f"{effect}: without the repose the blind checks found it rarely or never, and it named most "
                     f"false alarms on files of the sphere model (docs/diagnosis.md, \"False alarms\"); a repose "
                     f"measurement (--tests {','.join(tests)},repose) would confirm or reject it")
    if not EFFECTS[effect].nested:
        low, full_low = min(strength_nodes(effect, quick)), min(strength_nodes(effect, False))
        if winner["strength"] <= low + REFINE_STEP:
            notes.append(f"{effect}: the strength found, {winner['strength']:.2f}, is the grid's lowest node ({low:g}), "
                         f"and its interval is cut there: no weaker {effect} was simulated"
                         + (f" (the full grid's lowest node is {full_low:g})" if full_low < low else ""))
    return notes


def candidate_effects(effects=None) -> tuple:
    """The candidate effects a diagnosis scores: every effect for None or "all", else the
    named ones, each known, at least one."""
    effects = tuple(EFFECTS) if effects in (None, "all") else tuple(effects)
    for e in effects:
        if e not in EFFECTS:
            raise ValueError(f"unknown effect {e!r}; effects: {', '.join(EFFECTS)}")
    if not effects:
        raise ValueError("no candidate effects")
    return effects


def diagnose(table, effects=None, quick: bool = False, workers=1, out_dir=None, noise_sd=None,
             budget: int | None = None, seed: int = 0, progress: bool | None = None,
             name: str = "the measurements", cache_dir=None, tests=None, fidelity: str = REPOSE_FIDELITY,
             scheduler: str | None = None, material=None, granule=None, core_budget: float | None = None,
             design: str = "sequential") -> dict:
    """Diagnose a measurement table (zbgym.measurements); returns the result as a dict (and,
    with out_dir, writes report.md, figures and diagnosis.json there, its runs under
    out_dir/runs). `cache_dir` keeps the runs elsewhere: they depend only on the conditions,
    not on the measured values, so diagnoses of files at the same conditions share them.
    `tests`: the tests to diagnose (default: the file's except repose, which is costly);
    `fidelity`: the repose bench's preset for its numerics (surface.bench_conditions);
    `workers`: local processes (a count) or a zbgym.pool.WorkerPool to run in; `scheduler`: a
    Dask scheduler's address (tcp://HOST:PORT), to run the simulations on its cluster;
    `granule`: a granule card every run uses (zbgym.granule_card; the study's sphere by default);
    `budget` caps the bench runs and `core_budget` their price in core-seconds (zbgym.diagnosis.cost),
    each refused before any run (in the sequential design: its first round's, and each later
    round stops the design where it would pass the budget);
    `design`: how a costly test's runs are spent (DESIGNS; zbgym.diagnosis.sequential)."""
    t0 = time.perf_counter()
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; choose one of: {', '.join(DESIGNS)}")
    tests, skipped, effects, noise, data, plan = check_inputs(table, effects, noise_sd, budget, quick, tests, fidelity,
                                                              material, granule, sequential=design == "sequential")
    is_sequential = design == "sequential" and bool(plan.costly_tests())
    cached = cache_dir if cache_dir is not None else (Path(out_dir) / "runs" if out_dir else None)
    priced = 0.0  # core-seconds of the runs this diagnosis has had to make, as priced before each round
    if core_budget is not None:
        from .cost import check_core_budget, plan_costs, summary

        first = summary(plan_costs(plan, cached, calls=plan.first_calls(is_sequential)), 1)
        check_core_budget(first, core_budget)
        priced = first["estimated_core_seconds"]
    # One pool for every batch of runs (spawned once; a scheduler is reached before any work).
    with pool_for(workers, scheduler) as pool:
        options = {"effects": list(effects), "quick": quick, "noise_sd": noise, "seed": seed, "tests": list(tests),
                   "fidelity": fidelity, **({"granule": plan.granule} if plan.granule is not None else {})}
        cache = _claim(out_dir, cache_dir, table, name, options, plan)
        calls = plan.first_calls(is_sequential)
        runs = run_plan(plan, pool, cache, progress, calls=calls)
        made = plan.runs(calls)
        simulated, rounds, design_notes = [], [], []
        while True:
            surfaces, usable, notes = _surfaces(plan, runs, tests, effects, quick, cache,
                                                simulated if is_sequential else None)
            scr = sequential.screen(surfaces, data, usable, quick, seed, simulated if is_sequential else None)
            rounds.append({"simulated": [e for e, f in zip(scr.effects, scr.simulated) if f],
                           "threshold": scr.threshold, "open": scr.open_candidates(), "runs": made})
            if not is_sequential or scr.settled:
                break
            # The open candidates with the largest bounds, as many as keep the pool's every
            # worker busy (one at least): a round on a cluster simulates several at once.
            nxt, calls = [], []
            for e in scr.next_candidates():
                if nxt and plan.runs(calls) >= pool.slots:
                    break
                nxt.append(e)
                calls += list(plan.calls(tests=plan.costly_tests(), models=(e,)))
            over, price = _over_budget(plan, cache, calls, made, budget, priced, core_budget)
            if over and len(nxt) > 1:  # a round sized to the pool: the first candidate alone may fit
                nxt, calls = nxt[:1], list(plan.calls(tests=plan.costly_tests(), models=tuple(nxt[:1])))
                over, price = _over_budget(plan, cache, calls, made, budget, priced, core_budget)
            priced += price
            if over:
                design_notes.append(f"the sequential design stopped unsettled: simulating {', '.join(nxt)} in "
                                    f"{', '.join(plan.costly_tests())}: {over}; {', '.join(scr.open_candidates())} "
                                    "could still change the verdict, and the verdict is read without them")
                break
            new = run_plan(plan, pool, cache, progress, calls=calls)
            for t, df in new.items():
                runs[t] = pd.concat([runs[t], df], ignore_index=True)
            made += plan.runs(calls)
            simulated += nxt
        sphere, sphere_fit, threshold, boot, draws = scr.sphere, scr.sphere_fit, scr.threshold, scr.boot, scr.draws
        numerical = sphere.numerical

        before = _assess(sphere, sphere_fit, data, fitted=1)
        sphere_heldout = heldout(sphere, data)
        gap0 = _rms([z for *_, z, _ in sphere_heldout]) if sphere_heldout else None
        ranking = []
        for k, (e, m, f) in enumerate(zip(scr.effects, scr.models, scr.fits)):
            lr = float(scr.statistics[k])
            if scr.simulated[k]:
                ranking.append({"effect": e, "statistic": lr, "p_value": float((boot[k] >= lr).mean()),
                                "simulated_in_every_test": True, **_scored(m, f, data, before, gap0)})
            else:
                ranking.append(_bounded_entry(e, lr, m, f, scr.costly))
        ranking.sort(key=lambda r: -r["statistic"])
        # The family-wise p of the largest statistic: the share of bootstrap draws whose largest
        # statistic over all candidates reaches it. Under the sphere model about a share `level`
        # of files lie at or below any level (with an atom at 1 where no candidate beats the
        # sphere), which a study of none files checks (scripts/blind_diagnosis.py --none-share 1).
        p_any = p_value_any(boot, ranking[0]["statistic"]) if ranking else None
        winner = next((r for r in ranking if r["simulated_in_every_test"] and r["statistic"] > threshold
                       and r["heldout_better"] is not False), None)
        refinement_runs = 0
        if winner is not None:
            refinement_runs = _refine_winner(winner, plan, runs, data, numerical, pool, cache, progress, quick, seed,
                                             sphere_fit, before, gap0, notes)
        ties = _ties(winner, ranking, threshold, sphere, sphere_fit, data, plan) if winner else []
        notes += design_notes + verdict_notes(winner, tests, quick)
        after = winner["after"] if winner else before
        result = {
            "file": name,
            "verdict": winner["effect"] if winner else "none",
            "threshold": threshold, "level": LEVEL, "bootstrap_draws": draws, "p_value_any": p_any,
            "ranking": [{k: v for k, v in r.items() if not k.startswith("_") and k != "after"} for r in ranking],
            "located": before["located"],
            "gap_before": _gap_summary(before, gap0, sphere_heldout, data),
            "gap_after": _gap_summary(after, winner["heldout_gap"] if winner else gap0,
                                      heldout(winner["_model"], data) if winner else sphere_heldout, data),
            "ties": ties,
            "where": before,
            "after": after,
            "tests": tests, "skipped_tests": skipped, "effects": list(effects), "notes": notes,
            "noise_sd": noise, "quick": quick, "runs": made + refinement_runs, "fidelity": fidelity,
            "design": "sequential" if is_sequential else "full", "rounds": rounds,
            "settled": not rounds[-1]["open"], "runs_design": made, "runs_full_design": plan.runs(),
            "runs_refinement": refinement_runs,
            "base": {"effects": plan.base_effects, "parameters": plan.base_parameters},
            "calibrated": {t: CALIBRATION[t].parameter for t in tests},
        }
        result["seconds"] = time.perf_counter() - t0
        if out_dir is not None:
            from .report import write_report

            write_report(result, out_dir, sphere, sphere_fit, winner, data, plan)
        return result


def _over_budget(plan: Plan, cache, calls, made: int, budget, priced: float, core_budget):
    """(why the calls would pass the budget or None, their price in core-seconds): the runs
    against `budget`, the price against `core_budget` with `priced` already spent. A run the
    cache and the shipped table cannot price counts as passing a budget in core-seconds."""
    if budget is not None and made + plan.runs(calls) > budget:
        return f"its {plan.runs(calls)} runs would pass --budget {budget} runs ({made} made)", 0.0
    if core_budget is None:
        return None, 0.0
    from .cost import plan_costs

    costs = plan_costs(plan, cache, calls=calls)
    price = float(costs["core_seconds"].fillna(0.0).sum())
    if int(costs["unpriced"].sum()):
        return f"{int(costs['unpriced'].sum())} of its runs have no price against --budget {core_budget:g} core-s", price
    if priced + price > core_budget:
        return (f"about {price:.0f} core-s would pass --budget {core_budget:g} core-s "
                f"({priced:.0f} priced so far)"), price
    return None, price


def _bounded_entry(effect: str, bound: float, m, f, costly) -> dict:
    """The ranking entry of a candidate the sequential design did not simulate in the costly
    tests: its statistic is the bound (at most this), its strength the cheap tests' (if any)."""
    return {"effect": effect, "statistic": bound, "statistic_is_bound": True, "p_value": None,
            "simulated_in_every_test": False, "not_simulated_in": list(costly),
            "heldout_gap": None, "heldout_better": None, "gap_reduction": None,
            "strength": f.strength if f is not None else None,
            "strength_interval": list(f.interval) if f is not None else None,
            "physical": ({EFFECTS[effect].parameter: EFFECTS[effect].physical(f.strength)} if f is not None else {}),
            "nested": EFFECTS[effect].nested}


def _claim(out_dir, cache_dir, table, name: str, options: dict, plan: Plan):
    """Claim out_dir for this diagnosis (its file's digest and options, report.claim) and
    return the folder the runs are kept in (cache_dir, else out_dir/runs, else None)."""
    cache = cache_dir
    if out_dir is not None:
        import hashlib

        from .report import claim

        digest = hashlib.sha256(table.drop(columns=["line", "note"], errors="ignore").to_csv(index=False).encode())
        base = ({"base": {"effects": plan.base_effects, "parameters": plan.base_parameters}}
                if plan.base_effects or plan.base_parameters else {})
        claim(out_dir, {"file": name, "sha256": digest.hexdigest(), "options": {**options, **base}})
        if cache is None:
            cache = Path(out_dir) / "runs"
    if cache is not None:
        Path(cache).mkdir(parents=True, exist_ok=True)
    return cache


def _surfaces(plan: Plan, runs: dict, tests, effects, quick: bool, cache, simulated=None):
    """Every model's surface per test; the candidates whose every surface is usable, and a
    note for each left out. The sphere's surfaces must all be usable. `simulated`: the
    candidates simulated in the costly tests so far (None: all); the others have surfaces of
    the cheap tests only."""
    def wanted(e, t):
        return e == "none" or simulated is None or not CALIBRATION[t].costly or e in simulated

    surfaces = {e: {t: Surface(t, e, runs[t], plan.bench_conditions(t), quick, base_effects=plan.base_effects,
                               base_parameters=plan.base_parameters) for t in tests if wanted(e, t)}
                for e in ("none", *effects)}
    bad = [t for t, s in surfaces["none"].items() if not s.usable]
    if bad:
        raise RuntimeError(f"the sphere model's runs failed at some nodes of {', '.join(bad)} "
                           f"(see {cache or 'the runs'}); the diagnosis cannot start")
    usable, notes = [], []
    for e in effects:
        broken = [t for t, s in surfaces[e].items() if not s.usable]
        if broken:
            notes.append(f"{e}: left out, {sum(surfaces[e][t].missing for t in broken)} grid nodes of "
                         f"{', '.join(broken)} failed to simulate")
        else:
            usable.append(e)
    return surfaces, usable, notes


def _refine_winner(winner: dict, plan: Plan, runs: dict, data: dict, numerical: dict, pool, cache, progress,
                   quick: bool, seed: int, sphere_fit, before: dict, gap0, notes: list) -> int:
    """The winner's strength refined on its surfaces and its interval widened by their Monte
    Carlo error, in place; returns the refinement's runs."""
    m, f, added, refinement_runs = _refine_strength(winner["_model"], winner["_fit"], plan, runs, data,
                                                    numerical, pool, cache, progress)
    winner["heldout_better_screening"] = winner["heldout_better"]
    if added:
        # The verdict and its statistic stay the screening's (the threshold's bootstrap ran on
        # the grid); the strength, its interval and how far the gap closes are read from the
        # refined surfaces.
        winner.update(_scored(m, f, data, before, gap0), statistic_refined=2 * (f.loglik - sphere_fit.loglik))
        if winner["heldout_better"] is False:
            notes.append(f"{winner['effect']}: on its refined surfaces the held-out gap is "
                         f"{winner['heldout_gap']:.3g} against the sphere's {gap0:.3g}, no better; "
                         f"the verdict rests on the screening's held-out check, which it passed")
    winner["strength_nodes_added"] = added
    # The winner's interval with its surfaces' Monte Carlo error (stats.surface_interval).
    interval, refits = stats.surface_interval(winner["_model"], winner["_fit"], data,
                                              QUICK_SURFACE_DRAWS if quick else SURFACE_DRAWS,
                                              np.random.default_rng([seed, 5]))
    winner["strength_interval_profile"] = winner["strength_interval"]
    winner["strength_interval"] = list(interval)
    winner["surface_refits"] = len(refits)
    return refinement_runs


def screen(surfaces: dict, data: dict, effects, quick: bool, seed: int):
    """The screening with every candidate simulated in every test (sequential.screen): the
    sphere and every candidate fitted on the data, and the bootstrap of the largest statistic
    under the fitted sphere. Returns (sphere, its fit, models, fits, threshold, bootstrap
    statistics (candidates, draws), draws)."""
    s = sequential.screen(surfaces, data, effects, quick, seed)
    return s.sphere, s.sphere_fit, s.models, s.fits, s.threshold, s.boot, s.draws


def p_value_any(boot, statistic: float) -> float:
    """The family-wise p of the largest statistic: the share of bootstrap draws whose largest
    statistic over all candidates reaches it."""
    return float((boot.max(axis=0) >= statistic).mean())


def _scored(m: Model, f, data: dict, before: dict, gap0) -> dict:
    """A fitted candidate's ranking entry beyond its statistic: held-out gap, gap reduction,
    strength with its interval."""
    ho = heldout(m, data)
    gap = _rms([z for *_, z, _ in ho]) if ho else None
    after = _assess(m, f, data, fitted=2)
    ref_before, ref_after = (gap0, gap) if gap is not None else (before["gap"], after["gap"])
    return {"heldout_gap": gap, "heldout_better": None if gap is None else bool(gap < gap0),
            "gap_reduction": 1 - ref_after / ref_before if ref_before else 0.0,
            "strength": f.strength, "strength_interval": list(f.interval),
            "physical": {EFFECTS[m.effect].parameter: EFFECTS[m.effect].physical(f.strength)},
            "nested": EFFECTS[m.effect].nested, "after": after, "_model": m, "_fit": f}


def _refine_strength(m: Model, f, plan: Plan, runs: dict, data: dict, numerical: dict, workers, cache,
                     progress):
    """The winner's surfaces given strength nodes at its estimate and its interval's ends
    (rounded to REFINE_STEP, each more than REFINE_STEP from every node it has), then refitted,
    until no node is wanted or REFINE_ROUNDS are done; in the tests whose runs are cheap.
    Between the grid's strength nodes (0, 0.5 and 1 in a quick run) the interpolated surface
    errs by more than the noise where the data pin the strength tightly, and that error would
    bias the estimate and leave its interval without the truth (air drag at 0.30 read 0.34,
    interval 0.335-0.348; docs/diagnosis.md). Returns (model, fit, strengths added, runs added)."""
    cheap = [t for t in data if not CALIBRATION[t].costly]
    if m.effect == "none" or not cheap:
        return m, f, [], 0
    lo, hi = float(m.strengths[0]), float(m.strengths[-1])
    runs = dict(runs)
    added: list[float] = []
    n_runs = 0
    for _ in range(REFINE_ROUNDS):
        have = set(m.surfaces[cheap[0]].s_nodes.tolist())
        want = []
        for s in (f.strength, *f.interval):
            s = round(min(max(s, lo), hi) / REFINE_STEP) * REFINE_STEP
            if all(abs(s - k) > REFINE_STEP * 1.001 for k in have | set(want)):
                want.append(round(s, 6))
        if not want:
            break
        calls = list(plan.refinement_calls(m.effect, want))
        n_runs += plan.runs(calls)
        new = run_plan(plan, workers, cache, progress, calls=calls)
        for t, df in new.items():
            runs[t] = pd.concat([runs[t], df], ignore_index=True)
        added += want
        surfaces = {t: (Surface(t, m.effect, runs[t], plan.bench_conditions(t), plan.quick, extra_strengths=added,
                                base_effects=plan.base_effects, base_parameters=plan.base_parameters)
                        if t in cheap else m.surfaces[t]) for t in data}
        if not all(s.usable for s in surfaces.values()):
            break  # a refinement run failed: keep the last usable surfaces
        m = Model.build(m.effect, surfaces, data, numerical, m.scatter)
        f = fit(m)
    return m, f, sorted(added), n_runs


def _rms(z):
    return float(math.sqrt(np.mean(np.square(z)))) if len(z) else None


def _assess(model: Model, f, data: dict, fitted: int) -> dict:
    """Residuals, lack of fit, trends, spread and parameter range of a fitted model."""
    per_test, located, z_all, deviance = {}, [], [], 0.0
    for test, d in data.items():
        mean, sd, mean_var = predictions(model, f, test)
        z = standardized(d, mean, sd, mean_var)
        z_all += list(z)
        deviance += float(np.sum(z**2)) + stats.spread_deviance(d, sd, model.kurtosis.get(test, 0.0))
        cal = CALIBRATION[test]
        value = float(cal.from_axis(f.theta[test]))
        axis = model.theta[test]
        step = axis[1] - axis[0]
        lo, hi = STUDY_SWEEP_RANGES.get(cal.parameter, (-math.inf, math.inf))
        per_test[test] = {
            "parameter": cal.parameter, "value": value,
            "at_edge_of_search": bool(min(f.theta[test] - axis[0], axis[-1] - f.theta[test]) < step),
            "outside_study_range": bool(not lo <= value <= hi), "study_range": [lo, hi],
            "residuals": [{"condition": dict(c), "measured": float(y), "simulated": float(mu), "residual": float(r)}
                          for c, y, mu, r in zip(d.conditions, d.ybar, mean, z)],
            "lack_of_fit": lack_of_fit(d, mean, sd, mean_var, fitted),
            "trends": stats.trends(d, z),
            "spread": stats.spread_check(d, sd, model.kurtosis.get(test, 0.0)),
        }
        located += [{"test": test, "condition": dict(c), "residual": float(r)}
                    for c, r in zip(d.conditions, z) if abs(r) > 2]
    located.sort(key=lambda x: -abs(x["residual"]))
    chi2 = float(np.sum(np.square(z_all)))
    # The gap: root mean deviance per condition, of the means (z^2) and of the repeats' spread.
    return {"tests": per_test, "located": located, "chi2": chi2, "gap": float(math.sqrt(deviance / len(z_all)))}


def _gap_summary(assessed, heldout_gap, ho, data) -> dict:
    per_test = {}
    for test, d in data.items():
        errs = [(c, e) for t, c, _, e in ho if t == test]
        entry = {"chi2": assessed["tests"][test]["lack_of_fit"]["chi2"],
                 "passes_lack_of_fit": assessed["tests"][test]["lack_of_fit"]["passes"]}
        if errs:
            entry["heldout_rms"] = float(math.sqrt(np.mean([e * e for _, e in errs])))
            entry["heldout_rms_relative"] = float(math.sqrt(np.mean([(e / d.ybar[c]) ** 2 for c, e in errs
                                                                       if d.ybar[c] != 0])))
        per_test[test] = entry
    return {"chi2": assessed["chi2"], "deviance_gap": assessed["gap"], "heldout_rms_standardized": heldout_gap,
            "tests": per_test}


def _ties(winner, ranking, threshold, sphere, sphere_fit, data, plan) -> list[dict]:
    """Effects the data cannot tell from the winner, with the simulated condition where their
    recalibrated predictions differ most (in units of a 5-repeat mean's noise)."""
    out = []
    wm, wf = winner["_model"], winner["_fit"]
    for r in ranking:
        if r is winner or r["statistic"] <= threshold or winner["statistic"] - r["statistic"] >= TIE_MARGIN:
            continue
        if not r["simulated_in_every_test"]:
            out.append({"effects": [winner["effect"], r["effect"]], "statistic_difference": None,
                        "not_simulated_in": r["not_simulated_in"], "signature_cosine": None,
                        "separating_condition": None})
            continue
        m, f = r["_model"], r["_fit"]
        dev_w, dev_r, best = [], [], None
        for test, d in data.items():
            mu0 = predictions(sphere, sphere_fit, test)[0]
            mw, sw, vw = predictions(wm, wf, test)
            mr, sr, vr = predictions(m, f, test)
            se = np.sqrt(d.noise_sd**2 / 5 + vw + vr + (sw**2 + sr**2) / 10)
            dev_w += list((mw[: d.m] - mu0[: d.m]) / se[: d.m])
            dev_r += list((mr[: d.m] - mu0[: d.m]) / se[: d.m])
            sep = np.abs(mw - mr) / se
            i = int(np.argmax(sep))
            if best is None or sep[i] > best["separation"]:
                best = {"test": test, "condition": plan.tests[test][i], "separation": float(sep[i]),
                        winner["effect"]: float(mw[i]), r["effect"]: float(mr[i])}
        a, b = np.array(dev_w), np.array(dev_r)
        cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b))) if a.any() and b.any() else 1.0
        out.append({"effects": [winner["effect"], r["effect"]], "statistic_difference": winner["statistic"] - r["statistic"],
                    "signature_cosine": cos, "separating_condition": best})
    return out
