"""What a diagnosis will simulate before it starts: its bench runs per test and candidate
effect, how many a run cache already holds, and what the rest will cost, estimated from the
times of the cached runs (`zbgym diagnose FILE --plan`).

A repose run costs seconds to minutes and a drop a few milliseconds, and a pile's cost
depends on its cylinder and its granules (a clump's sphere pairs), so each run still to make
is priced at the median time of the cached runs of the same test, effect and condition set,
or failing that of the same test and effect, on whatever machine made them. Runs with no
cached peer are priced by the shipped table of measured run times (zbgym/data/run_times.csv:
the test, a sphere or a clump, the repose's numerics; `priced_by_table`), so a diagnosis from
nothing has a price too. The winner's strength refinement (added only once there is a winner,
about 3000 cheap runs for a shape) is not in the plan.
"""
from __future__ import annotations

import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from ..sweep import cached_runs, plan as sweep_plan
from .surface import Plan

COLUMNS = ["test", "effect", "runs", "cached", "to_run", "seconds_per_run", "spent_core_seconds", "core_seconds",
           "priced_by_table", "unpriced"]


def _effect(effects: dict, base: dict | None = None) -> str:
    """A run's row label: its effects beyond the base model's (Plan.base_effects: a material
    card's, on in every run), so that the card's own model is "none" and a candidate its name."""
    base = base or {}
    return ",".join(sorted(k for k, v in effects.items() if base.get(k) != v)) or "none"


def _conditions(conditions: dict, names) -> tuple:
    return tuple(float(conditions[n]) for n in names)


@lru_cache(maxsize=None)
def table_price(test: str, clump: bool, fidelity: str, stiff: bool = False) -> float | None:
    """Seconds of one run from the shipped table (zbgym.campaign.plan.run_times): the test, the
    granule's kind and, for the repose, its numerics, at the fidelity preset's own fill. A pile
    at `fast` numerics softened less than the preset (`stiff`: stiffness x 0.1, as the diagnosis
    and synth run them) is priced as at `fast-stiff`, and so is a clump's, the table's only fast
    clump pile (stiffer, so dearer: an upper price)."""
    from ..campaign.plan import run_times

    table = run_times()
    kind = "clump" if clump else "sphere"
    fid = fidelity if test == "repose" else ""
    for f in (("fast-stiff",) if fid == "fast" and stiff else (fid, "fast-stiff") if fid == "fast" else (fid,)):
        hit = table[(table["test"] == test) & (table["granule"] == kind) & (table["fidelity"] == f)]
        if len(hit):
            return float(hit["seconds"].iloc[0])
    return None


def _priced_by_table(test: str, task: dict, clump: bool, fidelity: str) -> float | None:
    """table_price for one run; a pile's scaled by its granules against the preset's fill (a
    pile's steps do not depend much on its fill, its cost per step goes with the granules)."""
    if test != "repose":
        return table_price(test, clump, fidelity)
    from ..benches.repose import FIDELITIES, fill_count

    c = task["conditions"]
    stiff = float(c.get("stiffness_scale", FIDELITIES[fidelity]["stiffness_scale"])) >= 0.1
    price = table_price(test, clump, fidelity, stiff)
    if price is None:
        return None
    n = (fill_count(float(c["fill_height_mm"]), float(c["cylinder_diameter_mm"])) if "fill_height_mm" in c
         else int(c.get("n_granules", FIDELITIES[fidelity]["n_granules"])))
    return price * n / FIDELITIES[fidelity]["n_granules"]


def _card_is_clump(plan: Plan) -> bool:
    """Whether the plan's granule card (if any) is a clump: then every run is a clump's."""
    if plan.granule is None:
        return False
    from ..granule_card import load_granule

    return not load_granule(plan.granule).is_sphere


def plan_costs(plan: Plan, cache_dir=None, calls=None) -> pd.DataFrame:
    """One row per test and effect ("none": the sphere model) of the plan's runs: runs, those
    `cache_dir` holds (cached), those still to run (to_run), the median time of the test's
    cached runs of the effect (seconds_per_run), the time the cached ones took
    (spent_core_seconds; with core_seconds, the diagnosis's cost from nothing), the estimated
    core-seconds of those to run (core_seconds: NaN where none of them could be priced), how
    many of them the shipped table priced for want of a cached peer (priced_by_table) and how
    many neither could (unpriced). `calls`: those of Plan.calls to price (default: all)."""
    card_clump = _card_is_clump(plan) or "shape" in plan.base_effects
    tasks = {}
    for call in (plan.calls() if calls is None else calls):
        for task in sweep_plan(**plan.sweep_arguments(call)):
            tasks.setdefault(task["test"], {})[task["key"]] = task  # a run in two calls counts once
    rows = []
    for test, by_key in tasks.items():
        done = cached_runs(test, Path(cache_dir) / f"{test}.csv") if cache_dir is not None else None
        names = sorted({n for t in by_key.values() for n in t["conditions"]})
        times_here, times_effect = {}, {}
        cached_keys, spent = set(), {}
        if done is not None and len(done):
            cached_keys = set(done["key"]) & set(by_key)
            made = done[done["key"].isin(cached_keys)].drop_duplicates("key")
            label = made["effects"].map(lambda s: _effect(json.loads(s), plan.base_effects))
            for eff, sec in made["seconds"].groupby(label):
                spent[eff] = float(sec.sum())
            # Every cached run of the test prices its peers, this plan's or another's (a file
            # at other conditions, a run of another strength of the same effect).
            ok = done[done["status"] == "ok"]
            if len(ok):
                effect_of = ok["effects"].map(lambda s: _effect(json.loads(s), plan.base_effects))
                condition_of = pd.Series([_conditions(r, names) for r in ok[names].to_dict("records")], index=ok.index)
                for (eff, cond), sec in ok["seconds"].groupby([effect_of, condition_of]):
                    times_here[(eff, cond)] = float(sec.median())
                for eff, sec in ok["seconds"].groupby(effect_of):
                    times_effect[eff] = float(sec.median())
        groups = {}
        for key, task in by_key.items():
            eff = _effect(task["effects"], plan.base_effects)
            g = groups.setdefault(eff, {"runs": 0, "cached": 0, "prices": [], "unpriced": 0, "table": 0})
            g["runs"] += 1
            if key in cached_keys:
                g["cached"] += 1
                continue
            price = times_here.get((eff, _conditions(task["conditions"], names)), times_effect.get(eff))
            if price is None:
                price = _priced_by_table(test, task, card_clump or "shape" in task["effects"], plan.fidelity)
                g["table"] += price is not None
            if price is None:
                g["unpriced"] += 1
            else:
                g["prices"].append(price)
        for eff, g in groups.items():
            rows.append({"test": test, "effect": eff, "runs": g["runs"], "cached": g["cached"],
                         "to_run": g["runs"] - g["cached"], "seconds_per_run": times_effect.get(eff, math.nan),
                         "spent_core_seconds": spent.get(eff, 0.0),
                         "core_seconds": float(np.sum(g["prices"])) if g["prices"] else
                         (0.0 if g["runs"] == g["cached"] else math.nan),
                         "priced_by_table": g["table"], "unpriced": g["unpriced"]})
    return pd.DataFrame(rows, columns=COLUMNS)


def summary(costs: pd.DataFrame, workers: int) -> dict:
    """Totals of plan_costs's table: runs, cached, to run, the cached runs' time, the estimated
    core-seconds of the priced ones, the unpriced count, and the wall time on `workers` cores
    if every worker were busy throughout (a lower bound: the last runs leave workers idle)."""
    core = float(costs["core_seconds"].fillna(0.0).sum())
    return {"runs": int(costs["runs"].sum()), "cached": int(costs["cached"].sum()),
            "priced_by_table": int(costs["priced_by_table"].sum()),
            "to_run": int(costs["to_run"].sum()), "spent_core_seconds": float(costs["spent_core_seconds"].sum()),
            "estimated_core_seconds": core,
            "estimated_seconds_at_least": core / workers, "workers": workers,
            "unpriced_runs": int(costs["unpriced"].sum())}


def check_core_budget(s: dict, core_seconds: float | None) -> None:
    """Refuse, before any run, a plan whose totals `s` (summary) price it above `core_seconds`
    (the runs still to make); the winner's refinement is not in the price."""
    if core_seconds is None:
        return
    if s["unpriced_runs"]:
        raise ValueError(f"--budget {core_seconds:g} core-s: {s['unpriced_runs']} of the diagnosis's runs have no "
                         "price (no cached peer, no row in the shipped table of run times); give the budget in runs")
    if s["estimated_core_seconds"] > core_seconds:
        raise ValueError(f"the diagnosis's {s['to_run']} runs still to make are priced at about "
                         f"{s['estimated_core_seconds']:.0f} core-s ({s['priced_by_table']} of them by the shipped "
                         f"table of run times, the rest by cached runs), more than --budget {core_seconds:g} core-s; "
                         f"raise the budget, use --quick, name fewer effects or tests (--plan shows the price)")
