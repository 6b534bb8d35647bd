"""`zbgym calibrate --plan`: what a calibration would run and what it would cost, running
nothing. The inputs are judged by the calibration's own check (the same refusals); the runs
are counted stage by stage as the campaign makes them (each single-granule stage's budget and
its check, times its condition sets, times the runs averaged per evaluation for a drawn
granule, and in the worst case once more where its check misses, again at each end of an effect's strength interval; the repose's fast and paper piles;
the fit's runs at the card); each run is priced by the median time of the same kind of run
in DIR's store, or, where the store has none, by the shipped table of measured run times
(zbgym/data/run_times.csv). Failed runs retried with another seed come on top.

    zbgym calibrate --plan --quick --out calib      # or from Python: plan_calibration(...)
"""
from __future__ import annotations

import statistics
from importlib import resources
from pathlib import Path

import pandas as pd

from .driver import RANDOM_REPEATS
from .fit import runs_for
from .multifidelity import CHECK_PILES
from .store import CampaignStore

STORE = "campaign.sqlite"


def run_times() -> pd.DataFrame:
    """The shipped table of measured run times (test, granule sphere|clump, fidelity, seconds)."""
    with resources.files("zbgym.data").joinpath("run_times.csv").open("r", encoding="utf-8") as fh:
        return pd.read_csv(fh, keep_default_na=False)


def plan_rows(stages, spec: dict, random_granule: bool, clump: bool) -> list[dict]:
    """(what, test, fidelity, runs) of every part of the campaign."""
    reps = RANDOM_REPEATS if random_granule else 1
    ends = 2 * len(spec["effect_intervals"])
    fidelity = spec["repose_fidelity"]
    # fast piles at 10x the preset's stiffness: a synthetic file's, and every clump's or mixed fill's
    stiff = "fast-stiff" if (fidelity == "fast" or clump or random_granule) else "fast"
    rows = []
    for st in stages:
        if st.test == "repose":
            n_low, n_high = spec["repose_budget"]
            rows.append({"part": "repose stage", "test": "repose", "fidelity": stiff, "runs": n_low})
            if n_high:
                rows.append({"part": "repose stage", "test": "repose", "fidelity": "paper", "runs": n_high})
            if fidelity == "fast":  # its check piles, and once more with a budget if they miss
                rows.append({"part": "repose stage's check", "test": "repose", "fidelity": stiff, "runs": CHECK_PILES})
                rows.append({"part": "repose stage if its check misses", "test": "repose", "fidelity": stiff,
                             "runs": n_low + CHECK_PILES, "worst_case_only": True})
            continue
        m = max(1, len(st.points))
        stage = (spec["budget"] + 1) * m * reps
        rows.append({"part": f"{st.test} stage", "test": st.test, "fidelity": "", "runs": stage})
        # a stage whose check misses goes on for one budget more (campaign._check_missed): the worst case
        rows.append({"part": f"{st.test} stage if its check misses", "test": st.test, "fidelity": "",
                     "runs": stage, "worst_case_only": True})
        if ends:
            rows.append({"part": f"{st.test} at the interval's ends", "test": st.test, "fidelity": "",
                         "runs": ends * stage})
            rows.append({"part": f"{st.test} at the ends if a check misses", "test": st.test, "fidelity": "",
                         "runs": ends * stage, "worst_case_only": True})
    for st in stages:
        n = runs_for(st.test, random_granule, spec["fit_runs"]) * max(1, len(st.points))
        if n:
            rows.append({"part": f"{st.test} fit at the card", "test": st.test,
                         "fidelity": (stiff if fidelity == "fast" else "paper") if st.test == "repose" else "",
                         "runs": n})
    for r in rows:
        r["granule"] = "clump" if clump else "sphere"
    return rows


def price(rows: list[dict], store_path: Path | None) -> list[dict]:
    """Each row's seconds per run (the store's median of that test and fidelity, else the
    shipped table's) and its core-seconds."""
    stored = {}
    if store_path is not None and store_path.exists():
        store = CampaignStore(store_path)
        try:
            for r in store.rows():
                if r["status"] == "ok":
                    test = r["stage"].split("@")[0] if r["stage"] != "fit" else r["env"].split("/")[-1][:-3].lower()
                    fid = r.get("fidelity") or ""
                    stored.setdefault((test, "fast" if fid == "fast" else fid), []).append(r["seconds"])
        finally:
            store.close()
    table = run_times()
    out = []
    for r in rows:
        key = (r["test"], "fast" if r["fidelity"].startswith("fast") else r["fidelity"])
        if key in stored:
            sec, source = statistics.median(stored[key]), "store"
        else:
            hit = table[(table["test"] == r["test"]) & (table["granule"] == r["granule"])
                        & (table["fidelity"] == r["fidelity"])]
            sec, source = float(hit["seconds"].iloc[0]), "table"
        out.append({**r, "seconds_per_run": float(sec), "priced_by": source, "core_seconds": float(sec) * r["runs"]})
    return out


def plan_calibration(data=None, workers: int = 1, out=None, **options) -> dict:
    """What `calibrate(data, workers=..., out=..., **options)` would run and cost: the inputs
    judged as it judges them (ValueError), the rows of plan_rows priced, and the totals."""
    from ..granule_card import load_granule
    from .campaign import _random_granule, check

    names = ("calibrator", "budget", "repose_budget", "batch", "quick", "seed", "ranges", "tests", "effects",
             "effect_intervals", "fit_runs", "repose_fidelity", "granule")
    unknown = set(options) - set(names)
    if unknown:
        raise TypeError(f"unknown options {sorted(unknown)}")
    args = {k: options[k] for k in names if k in options}
    stages, spec, label = check(data, workers=workers, **args)
    granule = load_granule(spec["granule"]) if spec.get("granule") else None
    clump = any(e == "shape" for e in spec["effects"]) or (granule is not None and not granule.is_sphere)
    rows = price(plan_rows(stages, spec, _random_granule(spec, spec["effects"]), clump),
                 None if out is None else Path(out) / STORE)
    for r in rows:
        r.setdefault("worst_case_only", False)
    core = sum(r["core_seconds"] for r in rows if not r["worst_case_only"])
    worst = sum(r["core_seconds"] for r in rows)
    return {"data": label, "rows": rows, "runs": sum(r["runs"] for r in rows if not r["worst_case_only"]),
            "core_seconds": core, "workers": workers, "seconds_at_least": core / workers,
            "worst_case_runs": sum(r["runs"] for r in rows), "worst_case_core_seconds": worst}
