"""The whole chain checked blind: measurements, then the diagnosis, then a calibration with
the diagnosed effect, then the card judged against all four tests, and its intervals against
the truth.

    python scripts/closed_loop.py --cases 16 --seed 0 --workers 2 --scratch DIR --json

A case (draw): an effect or none (zbgym.diagnosis.blind.draw_cases: none in about a quarter of
the cases, else an effect at a strength uniform in [0.05, 1]) and six contact parameters,
each uniform over the middle PARAMETER_SPAN of the calibration's search box (so the truth lies
inside what the stages search). Its file (zbgym synth): drop, roll and slip at synth's default
conditions (several per test, so that an effect can be told from the sphere), 5 repeats, and
the repose at one cylinder (REPOSE_CONDITION) with REPOSE_REPEATS repeats, all at synth's
default noise. The repose is made and calibrated at one consistent fidelity, `fast` (synth's
repose numerics; `zbgym calibrate --repose-fidelity fast`): a converged pile costs minutes, and
the check is of the chain, not of the fast bench's bias (docs/repose.md measures that).

The chain, as a user runs it: `zbgym diagnose FILE --quick` (drop, roll, slip; every case's
diagnosis shares one cache of runs: they depend on the conditions only), then `zbgym calibrate
--from-diagnosis DIR --quick --repose-fidelity fast --repose-evals 12,0`, and the same file calibrated with the
sphere for comparison (the same calibration where the verdict is none).

Scores (summarise): the share of cases whose four tests are all met at the card's values;
coverage per parameter (a single-granule parameter inside its reported 95 % interval, value
+- 1.96 uncertainty; a repose parameter inside the reported solution set's span); the true
strength inside the diagnosis's interval where the effect was named right; the sphere's share
of all four met. Cases whose effect the diagnosis could not see (its statistic below the
diagnosis's threshold: the file does not show it at the chosen false-alarm rate) are reported
apart, as the diagnosis's blind check does.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..campaign.stages import DEFAULT_RANGES
from ..diagnosis.blind import NONE_SHARE, draw_cases, share_interval
from ..study import PARAMETER_NAMES

PARAMETER_SPAN = 0.8  # the middle share of each search box the true parameters are drawn from
# The repose: one cylinder of 30 mm (about half a 40 mm fill's granules: a fast pile costs
# 10-20 s), 4 repeats, and 12 fast piles in each calibration's stage (its 8-point design and 4
# of the calibrator's): the chain's cost is mostly piles.
REPOSE_CONDITION = {"cylinder_diameter_mm": 30.0}
REPOSE_REPEATS = 4
REPOSE_RUNS = 12
SINGLE = ("drop", "roll", "slip")
KEYS = ("cases", "all_tests_met", "coverage", "strength_coverage", "sphere_all_tests_met", "wall_s")


def draw_parameters(case: int, seed: int) -> dict:
    """The case's true contact parameters: each uniform over the middle PARAMETER_SPAN of its box."""
    rng = np.random.default_rng([seed, 7, case])
    out = {}
    for name in PARAMETER_NAMES:
        lo, hi = DEFAULT_RANGES[name]
        margin = (1.0 - PARAMETER_SPAN) / 2 * (hi - lo)
        out[name] = float(rng.uniform(lo + margin, hi - margin))
    return out


def draw(n: int, seed: int, none_share: float = NONE_SHARE) -> list[dict]:
    """n cases: effect, strength and the true parameters."""
    return [{**c, "parameters": draw_parameters(c["case"], seed)} for c in draw_cases(n, seed, none_share=none_share)]


def case_conditions(one: bool = False) -> list[tuple[str, dict]]:
    """synth's default conditions for the single-granule tests (several each), or with `one`
    the study's single condition per test (each bench's defaults); the repose at REPOSE_CONDITION."""
    from ..synth import DEFAULT_CONDITIONS

    single = [(t, {}) for t in SINGLE] if one else [(t, c) for t in SINGLE for c in DEFAULT_CONDITIONS[t]]
    return single + [("repose", dict(REPOSE_CONDITION))]


def write_case_file(case: dict, path: Path, seed: int, workers, one: bool = False) -> Path:
    """The case's measurement file (zbgym synth with its effect and parameters)."""
    from ..measurements import write_measurements
    from ..synth import synthesize

    if path.exists():
        return path
    import pandas as pd

    effects = {} if case["truth"] == "none" else {case["truth"]: case["strength"]}
    conditions = case_conditions(one)
    synth_seed = 1000 * seed + case["case"]
    parts = [synthesize(effects, SINGLE, conditions=conditions, repeats=5, seed=synth_seed,
                        parameters=case["parameters"], workers=workers, progress=False),
             synthesize(effects, ("repose",), conditions=conditions, repeats=REPOSE_REPEATS, seed=synth_seed,
                        parameters=case["parameters"], workers=workers, progress=False, fidelity="fast")]
    path.parent.mkdir(parents=True, exist_ok=True)
    write_measurements(pd.concat(parts, ignore_index=True), path)
    return path


def _calibrate(path: Path, out: Path, workers: int, effects=None, intervals=None, origin=None,
               rescore: bool = False) -> dict:
    """The case's calibration (its results kept in `out`; `rescore`: computed again from its
    store, which holds every evaluation, so nothing is simulated twice)."""
    from ..campaign import calibrate

    if (out / "results.json").exists() and not rescore:
        return json.loads((out / "results.json").read_text(encoding="utf-8"))
    return calibrate(str(path), workers=workers, out=out, quick=True, resume=(out / "campaign.sqlite").exists(),
                     effects=effects, effect_intervals=intervals, origin=origin, repose_fidelity="fast",
                     repose_budget=(REPOSE_RUNS, 0), progress=False)


def covered(res: dict, truth: dict) -> dict:
    """Per calibrated parameter: is the true value inside the reported 95 % interval (results'
    interval95: a single-granule parameter's value +- t u, a repose one's solution set span)?
    None where no interval is reported; an empty solution set holds nothing."""
    repose = next((s for s in res["stages"] if s["test"] == "repose"), None)
    spans = (repose or {}).get("solution_set", {}).get("span", {})
    out = {}
    for n in res["calibrated"]:
        iv = res["interval95"].get(n)
        if iv is None:
            out[n] = False if n in spans else None
        else:
            out[n] = bool(iv[0] <= truth[n] <= iv[1])
    return out


def run_case(case: dict, scratch: Path, seed: int, workers: int, cache_dir: Path, one: bool = False,
             rescore: bool = False) -> dict:
    """One case through the chain; its row (kept in scratch/caseNNN/row.json: a rerun reads it,
    unless `rescore`, which scores it again from its kept file, runs and stores)."""
    from ..campaign.effect import from_diagnosis
    from ..diagnosis import diagnose
    from ..measurements import load_measurements

    folder = scratch / f"case{case['case']:03d}"
    kept = folder / "row.json"
    if kept.exists() and not rescore:
        row = json.loads(kept.read_text(encoding="utf-8"))
        if row["truth"] == case["truth"] and row["strength"] == case["strength"]:
            return row
    t0 = time.perf_counter()
    path = write_case_file(case, folder / "measurements.csv", seed, workers, one)
    table = load_measurements(path)
    d = diagnose(table, quick=True, workers=workers, out_dir=folder / "diagnosis", cache_dir=cache_dir,
                 seed=case["case"], progress=False, tests=list(SINGLE), name=str(path))
    effects, intervals, origin = from_diagnosis(folder / "diagnosis")
    res = _calibrate(path, folder / "calibration", workers, effects, intervals, origin, rescore)
    sphere = res if not effects else _calibrate(path, folder / "sphere", workers, rescore=rescore)
    named = next((x for x in d["ranking"] if x["effect"] == d["verdict"]), None)
    truth_stat = next((x["statistic"] for x in d["ranking"] if x["effect"] == case["truth"]), None)
    iv = named["strength_interval"] if named else None
    row = {**case, "verdict": d["verdict"], "right": d["verdict"] == case["truth"], "threshold": d["threshold"],
           "truth_statistic": truth_stat,
           "visible": case["truth"] == "none" or (truth_stat is not None and truth_stat >= d["threshold"]),
           "strength_found": named["strength"] if named else 0.0, "strength_interval": iv,
           "strength_inside": (None if not (named and d["verdict"] == case["truth"] and iv) else
                               bool(iv[0] <= case["strength"] <= iv[1])),
           "all_tests_met": bool(res["all_tests_met"]), "not_met": res["fit"]["not_met"],
           "sphere_all_tests_met": bool(sphere["all_tests_met"]), "sphere_not_met": sphere["fit"]["not_met"],
           "calibrated": {n: res["parameters"][n] for n in res["calibrated"]},
           "uncertainty": {n: res["uncertainty"].get(n) for n in res["calibrated"]},
           "covered": covered(res, case["parameters"]), "seconds": time.perf_counter() - t0}
    kept.write_text(json.dumps(row, indent=1) + "\n", encoding="utf-8")
    return row


def summarise(rows: list[dict], wall_s: float) -> dict:
    """The check's figures over its cases: all four met, coverage (over the cases whose effect
    the file shows, and the none cases), the strength inside its interval, the sphere's."""
    seen = [r for r in rows if r["visible"]]
    hidden = [r for r in rows if not r["visible"]]

    def share(flags):
        flags = [f for f in flags if f is not None]
        k, n = sum(flags), len(flags)
        return {"share": (k / n if n else None), "k": k, "n": n, "interval95": share_interval(k, n) if n else None}

    coverage = {name: share([r["covered"].get(name) for r in seen]) for name in PARAMETER_NAMES}
    return {"cases": len(rows), "all_tests_met": share([r["all_tests_met"] for r in rows]),
            "coverage": coverage,
            "strength_coverage": share([r["strength_inside"] for r in rows if r["truth"] != "none" and r["right"]]),
            "sphere_all_tests_met": share([r["sphere_all_tests_met"] for r in rows]),
            "named_right": share([r["right"] for r in seen]),
            "below_detection": {"cases": len(hidden), "all_tests_met": share([r["all_tests_met"] for r in hidden]),
                                "coverage": {n: share([r["covered"].get(n) for r in hidden]) for n in PARAMETER_NAMES}},
            "not_met": {t: sum(t in r["not_met"] for r in rows) for t in ("drop", "slip", "roll", "repose")},
            "median_case_s": (float(np.median([r["seconds"] for r in rows])) if rows else None),
            "wall_s": wall_s}


def closed_loop_study(cases: int, seed: int = 0, workers: int = 2, scratch=None, none_share: float = NONE_SHARE,
                      progress: bool = True, one_condition: bool = False,
                      rescore: bool = False) -> tuple[list[dict], dict]:
    """Run the check (a rerun with the same scratch folder resumes case by case).
    `one_condition`: files with one condition set per test, as the study's (what the chain can
    tell from so little; reported beside the check, not as it). `rescore`: every kept case
    scored again from its file and stores (after a change to the calibration's reporting)."""
    import tempfile

    from tqdm import tqdm

    if not isinstance(cases, int) or cases < 1:
        raise ValueError(f"cases must be a whole number >= 1, got {cases!r}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    t0 = time.perf_counter()
    plan = draw(cases, seed, none_share)
    with tempfile.TemporaryDirectory(prefix="zbgym-loop-") as tmp:
        root = Path(scratch) if scratch is not None else Path(tmp)
        (root / "runs").mkdir(parents=True, exist_ok=True)
        rows = []
        for case in tqdm(plan, desc="closed-loop cases", unit=" case", disable=not progress):
            rows.append(run_case(case, root, seed, workers, root / "runs", one_condition, rescore))
        summary = {**summarise(rows, time.perf_counter() - t0), "one_condition": one_condition}
        if scratch is not None:
            (root / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    return rows, summary


def describe(summary: dict) -> list[str]:
    """The lines a person reads."""
    def pct(s):
        return "-" if s["share"] is None else f"{100 * s['share']:.0f} % ({s['k']} of {s['n']})"

    L = [f"cases: {summary['cases']} ({summary['below_detection']['cases']} whose effect the file does not show)",
         f"all four tests met at the card: {pct(summary['all_tests_met'])}; with the sphere: "
         f"{pct(summary['sphere_all_tests_met'])}",
         f"diagnosis named right (cases it can see): {pct(summary['named_right'])}",
         f"true strength inside its interval (named right): {pct(summary['strength_coverage'])}",
         "coverage (cases it can see): " + ", ".join(f"{n} {pct(s)}" for n, s in summary["coverage"].items()),
         "tests not met, cases: " + ", ".join(f"{t} {k}" for t, k in summary["not_met"].items()),
         f"wall time {summary['wall_s']:.0f} s, median case {summary['median_case_s'] or math.nan:.0f} s"]
    return L
