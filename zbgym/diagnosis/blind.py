"""The blind check of the diagnosis: synthetic measurement files with a randomly drawn effect
(or none) at a random strength, diagnosed without being told, scored.

    python scripts/blind_diagnosis.py --cases 40 --seed 1 --tests drop,roll --workers 2 --json

Each case: effect "none" with probability NONE_SHARE, else one of the candidates uniformly;
strength uniform in [STRENGTH_LOW, 1]; the file is `zbgym synth`'s (default conditions, 5
repeats, default noise) with its own seed. The diagnosis's runs depend only on the conditions,
so all cases share one cache of them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..effects import EFFECTS
from ..synth import synthesize
from . import diagnose

NONE_SHARE = 0.25
STRENGTH_LOW = 0.05
TARGET = 0.90  # share named right above the detection threshold


def draw_cases(n: int, seed: int, effects=tuple(EFFECTS)) -> list[dict]:
    rng = np.random.default_rng([seed, 4])
    cases = []
    for i in range(n):
        if rng.random() < NONE_SHARE:
            cases.append({"case": i, "truth": "none", "strength": 0.0})
        else:
            cases.append({"case": i, "truth": str(rng.choice(effects)),
                          "strength": float(rng.uniform(STRENGTH_LOW, 1.0))})
    return cases


def run_case(case: dict, tests, quick: bool, workers: int, cache_dir, seed: int) -> dict:
    effects = {} if case["truth"] == "none" else {case["truth"]: case["strength"]}
    table = synthesize(effects, tests, repeats=5, seed=1000 * seed + case["case"], workers=workers, progress=False)
    r = diagnose(table, quick=quick, workers=workers, cache_dir=cache_dir, seed=case["case"], progress=False,
                 tests=list(tests))
    named = next((x for x in r["ranking"] if x["effect"] == r["verdict"]), None)
    return {**case, "verdict": r["verdict"], "right": r["verdict"] == case["truth"],
            "statistic": r["ranking"][0]["statistic"], "threshold": r["threshold"],
            "strength_found": named["strength"] if named else 0.0,
            "gap_reduction": named["gap_reduction"] if named else 0.0, "seconds": r["seconds"]}


def detection_threshold(results: pd.DataFrame, effect: str) -> float | None:
    """The least strength above which at least TARGET of `effect`'s cases are detected (a
    verdict other than none, right or wrong); None when no strength in the cases reaches it."""
    sub = results[results["truth"] == effect].sort_values("strength")
    detected = (sub["verdict"] != "none").to_numpy()
    s = sub["strength"].to_numpy()
    for i in range(len(s)):
        if detected[i:].mean() >= TARGET:
            return float(s[i])
    return None


def summarise(results: pd.DataFrame) -> dict:
    """Detection threshold per effect; share named right above it (over all effects); false
    alarms on none cases; median gap reduction where named right; the confusion matrix."""
    effects = sorted(set(results["truth"]) - {"none"})
    thresholds = {e: detection_threshold(results, e) for e in effects}
    undetectable = [e for e, t in thresholds.items() if t is None]
    above = results[[t != "none" and thresholds[t] is not None and s >= thresholds[t]
                     for t, s in zip(results["truth"], results["strength"])]]
    none = results[results["truth"] == "none"]
    right = results[(results["truth"] != "none") & results["right"]]
    labels = ["none", *effects]
    verdicts = sorted(set(results["verdict"]) | set(labels))
    confusion = {t: {v: int(((results["truth"] == t) & (results["verdict"] == v)).sum()) for v in verdicts}
                 for t in labels}
    known = [t for t in thresholds.values() if t is not None]
    return {
        "cases": int(len(results)),
        "detection_threshold": max(known) if known else None,
        "per_effect_threshold": thresholds,
        "undetectable": undetectable,
        "accuracy_above_threshold": float(above["right"].mean()) if len(above) else None,
        "cases_above_threshold": int(len(above)),
        "false_alarm_rate": float((none["verdict"] != "none").mean()) if len(none) else None,
        "none_cases": int(len(none)),
        "median_gap_reduction": float(right["gap_reduction"].median()) if len(right) else None,
        "confusion": confusion,
        "seconds_per_case_median": float(results["seconds"].median()),
    }


def blind_study(cases: int, seed: int = 0, tests=("drop", "roll"), quick: bool = True, workers: int = 1,
                scratch=None, progress: bool = True) -> tuple[pd.DataFrame, dict]:
    """Run the blind check; with `scratch`, every finished case is kept in scratch/cases.csv
    (a rerun resumes) and the runs in scratch/runs."""
    plan = draw_cases(cases, seed)
    done = {}
    out = None
    if scratch is not None:
        Path(scratch, "runs").mkdir(parents=True, exist_ok=True)
        out = Path(scratch, "cases.csv")
        if out.exists():
            prev = pd.read_csv(out)
            done = {int(r["case"]): r for r in prev.to_dict("records")}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), initial=len(done), desc="blind cases", unit=" cases")
    rows = []
    for case in plan:
        if case["case"] in done and done[case["case"]]["truth"] == case["truth"]:
            rows.append(done[case["case"]])
            continue
        row = run_case(case, tests, quick, workers, None if scratch is None else Path(scratch, "runs"), seed)
        rows.append(row)
        if out is not None:
            pd.DataFrame([row]).to_csv(out, mode="a", header=not out.exists(), index=False)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    results = pd.DataFrame(rows)
    return results, summarise(results)
