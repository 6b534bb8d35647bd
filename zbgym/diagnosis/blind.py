"""The blind check of the diagnosis: synthetic measurement files with a randomly drawn effect
(or none) at a random strength, diagnosed without being told, scored.

    python scripts/blind_diagnosis.py --cases 40 --seed 1 --tests drop,roll --workers 2 --json

Each case: effect "none" with probability NONE_SHARE, else one of the candidates uniformly;
strength uniform in [STRENGTH_LOW, 1]; the file is `zbgym synth`'s (default conditions, 5
repeats, default noise) with its own seed. The diagnosis's runs depend only on the conditions,
so all cases share one cache of them. `listed_study` runs named cases instead
(scripts/diagnose_cases.py), optionally diagnosing each file twice, on more and on fewer tests.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..effects import EFFECTS
from ..measurements import load_measurements, write_measurements
from ..pool import pool_for
from ..synth import DEFAULT_CONDITIONS, REPOSE_FIDELITY, synthesize
from .procedure import candidate_effects, diagnose

NONE_SHARE = 0.25
STRENGTH_LOW = 0.05
TARGET = 0.90  # share named right above the detection threshold
# The verdict of a case whose file could not be written (a synth run failed): left out of
# the scores, counted and its reason kept; a rerun of the study tries it again.
FAILED = "failed"
CASE_COLUMNS = ("case", "truth", "strength", "verdict", "right", "statistic", "threshold", "named_statistic",
                "truth_statistic", "strength_found", "strength_interval", "gap_reduction", "seconds", "tests", "error",
                "synth_seed", "p_value_any")


def study_conditions(tests, repose_diameters=None, repose_fill_mm=None) -> list[tuple[str, dict]]:
    """The conditions of every case's file: synth's defaults, except the repose's cylinder
    diameters when given, each filled to `repose_fill_mm` (default synth's height for the
    fidelity). A repose surface is built at each diameter, so fewer diameters cost fewer runs."""
    conditions = [(t, c) for t in tests if t != "repose" for c in DEFAULT_CONDITIONS[t]]
    if "repose" in tests:
        diameters = ([c["cylinder_diameter_mm"] for c in DEFAULT_CONDITIONS["repose"]] if repose_diameters is None
                     else [float(d) for d in repose_diameters])
        if not diameters or min(diameters) <= 0:
            raise ValueError(f"repose cylinder diameters must be positive, got {list(repose_diameters)}")
        if repose_fill_mm is not None and not float(repose_fill_mm) > 0:
            raise ValueError(f"the repose's fill height must be positive, got {repose_fill_mm}")
        fill = {} if repose_fill_mm is None else {"fill_height_mm": float(repose_fill_mm)}
        conditions += [("repose", {"cylinder_diameter_mm": d, **fill}) for d in diameters]
    return conditions


def draw_cases(n: int, seed: int, effects=tuple(EFFECTS), none_share: float = NONE_SHARE) -> list[dict]:
    """n cases: "none" with probability `none_share` (1 for a study of the false alarms alone),
    else an effect drawn uniformly at a strength uniform in [STRENGTH_LOW, 1]."""
    if not 0.0 <= none_share <= 1.0:
        raise ValueError(f"the share of none cases must be in [0, 1], got {none_share:g}")
    rng = np.random.default_rng([seed, 4])
    cases = []
    for i in range(n):
        if rng.random() < none_share:
            cases.append({"case": i, "truth": "none", "strength": 0.0})
        else:
            cases.append({"case": i, "truth": str(rng.choice(effects)),
                          "strength": float(rng.uniform(STRENGTH_LOW, 1.0))})
    return cases


def case_file(folder, case: dict, tests, seed: int, conditions=None, fidelity: str = REPOSE_FIDELITY) -> Path:
    """Where a case's measurement file is kept: its name carries a digest of everything that
    made it (truth, strength, tests, conditions, synth seed, and a repose's numerics where they
    are not `fast`, the numerics of the files kept before `paper` became the default), so a file
    is reused only for the same case."""
    made = json.dumps([case["truth"], float(case["strength"]), list(tests), conditions, seed]
                      + ([fidelity] if "repose" in tests and fidelity != "fast" else []), sort_keys=True)
    return Path(folder, f"case{case['case']:03d}_{hashlib.sha256(made.encode()).hexdigest()[:12]}.csv")


def case_seed(case: dict, seed: int) -> int:
    """The synth seed of a drawn case's file."""
    return 1000 * seed + case["case"]


def run_case(case: dict, tests, quick: bool, workers, cache_dir, seed: int, conditions=None,
             synth_seed: int | None = None, files=None, fidelity: str = REPOSE_FIDELITY, candidates=None) -> dict:
    """Write the case's file with zbgym synth (`conditions`: synth's, default its defaults)
    and diagnose it without telling; `synth_seed` defaults to case_seed's. With
    `files` (a folder) the file is kept there and read back on a rerun instead of written
    again (a repose file takes minutes), so that the cases can be scored again cheaply.
    `fidelity`: the repose's numerics, for the file and the diagnosis alike."""
    effects = {} if case["truth"] == "none" else {case["truth"]: case["strength"]}
    synth_seed = case_seed(case, seed) if synth_seed is None else synth_seed
    path = None if files is None else case_file(files, case, tests, synth_seed, conditions, fidelity)
    if path is not None and path.exists():
        return {**score(case, load_measurements(path), tests, quick, workers, cache_dir, candidates, fidelity),
                "synth_seed": synth_seed}
    try:
        table = synthesize(effects, tests, conditions=conditions, repeats=5, seed=synth_seed, workers=workers,
                           progress=False, fidelity=fidelity)
    except RuntimeError as err:  # a bench run of the file failed (synth says which and why)
        return {**case, "verdict": FAILED, "right": False, "error": str(err), "tests": ",".join(tests),
                "synth_seed": synth_seed}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_measurements(table, path)
        table = load_measurements(path)  # diagnosed as read back, as a rerun will
    return {**score(case, table, tests, quick, workers, cache_dir, candidates, fidelity), "synth_seed": synth_seed}


def score(case: dict, table, tests, quick: bool, workers, cache_dir, candidates=None,
          fidelity: str = REPOSE_FIDELITY) -> dict:
    """Diagnose a case's table on `tests` (among `candidates`, default every effect) and score
    the verdict against the truth."""
    r = diagnose(table, effects=candidates, quick=quick, workers=workers, cache_dir=cache_dir, seed=case["case"],
                 progress=False, tests=list(tests), fidelity=fidelity)
    named = next((x for x in r["ranking"] if x["effect"] == r["verdict"]), None)
    return {**case, "verdict": r["verdict"], "right": r["verdict"] == case["truth"],
            "statistic": r["ranking"][0]["statistic"], "threshold": r["threshold"], "p_value_any": r["p_value_any"],
            "named_statistic": named["statistic"] if named else None,
            "truth_statistic": next((x["statistic"] for x in r["ranking"] if x["effect"] == case["truth"]), None),
            "strength_found": named["strength"] if named else 0.0,
            "strength_interval": named["strength_interval"] if named else None,
            "gap_reduction": named["gap_reduction"] if named else 0.0, "seconds": r["seconds"],
            "tests": ",".join(tests)}


def listed_study(effects: list[tuple[str, float]], tests, compare_tests=None, conditions=None, quick: bool = True,
                 workers=1, cache_dir=None, seed_base: int = 0, progress: bool = False,
                 candidates=None, fidelity: str = REPOSE_FIDELITY) -> pd.DataFrame:
    """Named cases instead of drawn ones: case k is effect k (or "none") at its strength, its
    file synth's with seed seed_base + k at `conditions`, diagnosed on `tests` and, when
    given, again on `compare_tests` (what the extra tests add), among `candidates` (default
    every effect). One row per diagnosis; `progress` shows a bar over the cases."""
    candidates = candidate_effects(candidates)  # judged before any run, as the cases are
    for effect, strength in effects:  # all judged before any run
        if effect != "none" and effect not in EFFECTS:
            raise ValueError(f"unknown effect {effect!r}; effects: none, {', '.join(EFFECTS)}")
        if effect != "none" and not 0.0 <= strength <= 1.0:
            raise ValueError(f"strength of {effect} must be in [0, 1], got {strength:g}")
    from tqdm import tqdm

    rows = []
    bar = tqdm(total=len(effects), desc="named cases", unit=" cases", disable=not progress)
    with pool_for(workers) as pool:
        for k, (effect, strength) in enumerate(effects):
            case = {"case": k, "truth": effect, "strength": float(strength)}
            truth = {} if effect == "none" else {effect: float(strength)}
            table = synthesize(truth, tests, conditions=conditions, repeats=5, seed=seed_base + k, workers=pool,
                               progress=False, fidelity=fidelity)
            for test_set in [tests] + ([compare_tests] if compare_tests else []):
                rows.append(score(case, table, test_set, quick, pool, cache_dir, candidates, fidelity))
            bar.update(1)
    bar.close()
    return pd.DataFrame(rows)


def detection_table(results: pd.DataFrame) -> pd.DataFrame:
    """Per tests, truth and strength of named cases (listed_study's rows): how many files, how
    many detected (a verdict other than none) and named right, each share with its exact 95 %
    interval: the power of the diagnosis at that strength (its false-alarm rate for none)."""
    rows = []
    for (tests, truth, strength), g in results.groupby(["tests", "truth", "strength"], sort=True):
        n, detected, right = len(g), int((g["verdict"] != "none").sum()), int(g["right"].sum())
        rows.append({"tests": tests, "truth": truth, "strength": float(strength), "files": n,
                     "detected": detected, "detected_share": detected / n,
                     "detected_interval": share_interval(detected, n),
                     "right": right, "right_share": right / n, "right_interval": share_interval(right, n)})
    return pd.DataFrame(rows)


def plot_detection(table: pd.DataFrame, path) -> None:
    """The share named right against strength, per effect and tests, with exact 95 % intervals
    (detection_table), and the blind check's 90 % bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for (tests, truth), g in table[table["truth"] != "none"].groupby(["tests", "truth"]):
        lo, hi = (np.array([iv[k] for iv in g["right_interval"]]) for k in (0, 1))
        y = g["right_share"].to_numpy()
        ax.errorbar(g["strength"], y, yerr=[y - lo, hi - y], marker="o", capsize=3, label=f"{truth} ({tests})")
    ax.axhline(TARGET, color="grey", ls="--", lw=1, label=f"{TARGET:.0%}")
    ax.set_xlabel("strength S")
    ax.set_ylabel("share of files named right")
    ax.set_ylim(-0.03, 1.03)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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


def share_interval(k: int, n: int) -> list[float] | None:
    """The exact (Clopper-Pearson) 95 % interval of a share seen k times in n cases: how far a
    rate found on a few cases can be trusted (1 false alarm in 13 allows anything up to 36 %)."""
    if n == 0:
        return None
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=0.95, method="exact")
    return [float(ci.low), float(ci.high)]


# The levels at which the none cases' p-values are held against their nominal share.
P_LEVELS = (0.01, 0.05, 0.1, 0.25, 0.5)


def null_p_values(none: pd.DataFrame) -> dict | None:
    """Whether the bootstrap is calibrated, from the none cases' family-wise p-values (the
    diagnosis's `p_value_any`): under the sphere model a share of about `level` of them lies at
    or below each level (before the held-out check, which can only lower the false alarms).
    They are not uniform over [0, 1]: where no candidate fits better than the sphere (each
    nested one at S = 0, each other worse) the largest statistic is 0, every bootstrap draw
    reaches it and p = 1; `at_one` counts that atom."""
    if "p_value_any" not in none:
        return None
    p = pd.to_numeric(none["p_value_any"], errors="coerce").dropna().to_numpy()
    if not len(p):
        return None
    at = {f"{level:g}": [int((p <= level).sum()), share_interval((p <= level).sum(), len(p))] for level in P_LEVELS}
    return {"cases": int(len(p)), "at_or_below": at, "at_one": int((p >= 1.0).sum())}


def _holds(interval, strength: float) -> bool:
    """Whether an interval (a list, or its text as cases.csv keeps it) holds `strength`."""
    lo, hi = json.loads(interval) if isinstance(interval, str) else interval
    return bool(lo <= strength <= hi)


def summarise(results: pd.DataFrame) -> dict:
    """Detection threshold per effect; share named right above it (over all effects); false
    alarms on none cases; median gap reduction and the strength intervals' coverage where named
    right; the confusion matrix; the cases whose file could not be written, left out of all of
    these."""
    failed = results[results["verdict"] == FAILED]
    results = results[results["verdict"] != FAILED]
    effects = sorted(set(results["truth"]) - {"none"})
    thresholds = {e: detection_threshold(results, e) for e in effects}
    undetectable = [e for e, t in thresholds.items() if t is None]
    above = results[[t != "none" and thresholds[t] is not None and s >= thresholds[t]
                     for t, s in zip(results["truth"], results["strength"])]]
    none = results[results["truth"] == "none"]
    alarms = none["verdict"] != "none"
    right = results[(results["truth"] != "none") & results["right"]]
    held = [_holds(interval, truth) for interval, truth in zip(right["strength_interval"], right["strength"])]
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
        "accuracy_interval": share_interval(above["right"].sum(), len(above)),
        "cases_above_threshold": int(len(above)),
        "false_alarm_rate": float(alarms.mean()) if len(none) else None,
        "false_alarm_interval": share_interval(alarms.sum(), len(none)),
        "none_cases": int(len(none)),
        # Which candidates the false alarms named: one that dominates is the most flexible fit to
        # noise, since the threshold holds for the largest statistic over all of them.
        "false_alarms_named": {v: int(n) for v, n in none.loc[alarms, "verdict"].value_counts().items()},
        "none_p_values": null_p_values(none),
        "median_gap_reduction": float(right["gap_reduction"].median()) if len(right) else None,
        # Where named right: the share whose 95 % strength interval holds the true strength.
        "interval_coverage": float(np.mean(held)) if len(held) else None,
        "interval_coverage_per_effect": {e: [int(sum(h for h, t in zip(held, right["truth"]) if t == e)),
                                             int(sum(1 for t in right["truth"] if t == e))] for e in effects},
        "confusion": confusion,
        "seconds_per_case_median": float(results["seconds"].median()),
        "failed_cases": [{"case": int(r["case"]), "truth": r["truth"], "strength": float(r["strength"]),
                          "error": r["error"]} for r in failed.to_dict("records")],
    }


def _keep_row(out: Path, row: dict):
    """Append a case's row to cases.csv, in the file's own columns (a failed case's row has
    fewer); a file written before a column existed is rewritten with it, so that the column is
    not dropped from every later row."""
    if not out.exists():
        pd.DataFrame([row]).reindex(columns=list(CASE_COLUMNS)).to_csv(out, index=False)
        return
    columns = list(pd.read_csv(out, nrows=0).columns)
    new = [c for c in CASE_COLUMNS if c in row and c not in columns]
    if new:
        pd.concat([pd.read_csv(out), pd.DataFrame([row])]).reindex(columns=columns + new).to_csv(out, index=False)
    else:
        pd.DataFrame([row]).reindex(columns=columns).to_csv(out, mode="a", header=False, index=False)


def blind_study(cases: int, seed: int = 0, tests=("drop", "roll"), quick: bool = True, workers=1,
                scratch=None, progress: bool = True, conditions=None, rescore: bool = False,
                none_share: float = NONE_SHARE, fidelity: str = REPOSE_FIDELITY,
                candidates=None) -> tuple[pd.DataFrame, dict]:
    """Run the blind check; with `scratch`, every finished case is kept in scratch/cases.csv
    (a rerun resumes), its file in scratch/files and the runs in scratch/runs. `rescore`
    diagnoses every case again (from its kept file, where there is one) instead of resuming.
    `conditions` (study_conditions) are the files' conditions, synth's defaults when None;
    `none_share` the chance that a case is none (draw_cases); `fidelity` the repose's numerics;
    `candidates` the effects diagnosed and drawn (default every effect)."""
    candidates = candidate_effects(candidates)
    plan = draw_cases(cases, seed, effects=candidates, none_share=none_share)
    done = {}
    out = None
    if scratch is not None:
        Path(scratch, "runs").mkdir(parents=True, exist_ok=True)
        out = Path(scratch, "cases.csv")
        if out.exists() and rescore:
            out.unlink()
        if out.exists():
            prev = pd.read_csv(out)
            done = {int(r["case"]): r for r in prev.to_dict("records") if r["verdict"] != FAILED}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), initial=len(done), desc="blind cases", unit=" cases")
    rows = []
    with pool_for(workers) as pool:  # one pool for every case's synth and diagnosis
        for case in plan:
            # A kept row is this case's only if it was drawn alike and written with the same seed
            # (a scratch folder reused with another --seed or --none-share holds other cases).
            kept = done.get(case["case"])
            if (kept is not None and kept["truth"] == case["truth"] and float(kept["strength"]) == case["strength"]
                    and kept.get("synth_seed") == case_seed(case, seed)):
                rows.append(kept)
                continue
            row = run_case(case, tests, quick, pool, None if scratch is None else Path(scratch, "runs"), seed,
                           conditions=conditions, files=None if scratch is None else Path(scratch, "files"),
                           fidelity=fidelity, candidates=list(candidates))
            rows.append(row)
            if out is not None:
                _keep_row(out, row)
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    results = pd.DataFrame(rows)
    return results, summarise(results)
