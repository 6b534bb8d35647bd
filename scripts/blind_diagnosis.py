"""The diagnosis checked blind: random effects (none in about a quarter of the cases) at random
strengths, written by zbgym synth, diagnosed without being told (zbgym.diagnosis.blind).

    python scripts/blind_diagnosis.py [--cases 40] [--seed 0] [--tests drop,roll] [--full] [--none-share 0.25]
        [--repose-diameters D1,D2,...] [--repose-fill MM] [--effects LIST] [--fidelity paper|fast] [--workers 2 | --scheduler ADDRESS] [--scratch DIR] [--rescore] [--json]

Prints the confusion matrix, the detection threshold in strength per effect, the share named
right above it, the false-alarm rate on none cases and the median gap reduction where the
effect was named right, each share with its exact 95 % interval; with --json the last line is one JSON object. --scratch keeps the
cases, their files and the runs (a rerun resumes; --rescore diagnoses the kept files again);
by default they go to a temporary folder. The files'
conditions are synth's defaults, except the repose's cylinder diameters (--repose-diameters,
with --tests ...,repose).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile

from zbgym.diagnosis import candidate_effects
from zbgym.diagnosis.blind import NONE_SHARE, blind_study, study_conditions
from zbgym.pool import WorkerPool


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tests", default="drop,roll")
    ap.add_argument("--none-share", type=float, default=NONE_SHARE,
                    help="the chance that a case is none (default %(default)s; 1: a study of the false alarms)")
    ap.add_argument("--full", action="store_true", help="the diagnosis's full grids (default: --quick)")
    ap.add_argument("--repose-diameters", default=None, metavar="D1,D2,...")
    ap.add_argument("--repose-fill", type=float, default=None, metavar="MM",
                    help="the repose's fill height (default synth's for the fidelity)")
    ap.add_argument("--effects", default=None, metavar="E1,E2,...", help="the candidates (default: every effect)")
    ap.add_argument("--fidelity", default="paper", choices=("paper", "fast"),
                    help="the repose's numerics, for the files and the diagnosis (default %(default)s)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="a Dask scheduler (tcp://HOST:PORT): every case's runs on its cluster")
    ap.add_argument("--scratch", default=None)
    ap.add_argument("--rescore", action="store_true",
                    help="diagnose every case again (from the files kept in --scratch), instead of resuming")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.cases < 1:
        print("error: --cases must be >= 1", file=sys.stderr)
        return 2
    if not 0.0 <= a.none_share <= 1.0:
        print(f"error: --none-share must be in [0, 1], got {a.none_share:g}", file=sys.stderr)
        return 2
    tests = tuple(a.tests.split(","))
    try:
        conditions = study_conditions(tests, a.repose_diameters.split(",") if a.repose_diameters else None,
                                      a.repose_fill)
        candidates = candidate_effects(a.effects.split(",") if a.effects else None)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        pool = WorkerPool(a.workers, a.scheduler)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    with pool, tempfile.TemporaryDirectory(prefix="zbgym-blind-") as tmp:
        results, summary = blind_study(a.cases, a.seed, tests, quick=not a.full, workers=pool,
                                       scratch=a.scratch or tmp, progress=True, conditions=conditions,
                                       rescore=a.rescore, none_share=a.none_share, fidelity=a.fidelity,
                                       candidates=candidates)
    summary.update({"tests": a.tests, "seed": a.seed, "none_share": a.none_share, "quick": not a.full, "repose_diameters": a.repose_diameters,
                    "repose_fill_mm": a.repose_fill, "fidelity": a.fidelity, "effects": list(candidates)})
    print(results[["case", "truth", "strength", "verdict", "right", "strength_found", "gap_reduction"]]
          .to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    print("\nconfusion (rows: truth, columns: verdict):")
    for truth, row in summary["confusion"].items():
        print(f"  {truth:>18}: " + ", ".join(f"{v} {n}" for v, n in row.items() if n))
    print(f"detection threshold (strength) per effect: {summary['per_effect_threshold']}")
    print(f"named right above it: {summary['accuracy_above_threshold']} ({summary['cases_above_threshold']} cases, "
          f"95 % interval {summary['accuracy_interval']}); "
          f"false alarms on none: {summary['false_alarm_rate']} ({summary['none_cases']} cases, "
          f"95 % interval {summary['false_alarm_interval']}; named {summary['false_alarms_named']}); "
          f"median gap reduction: {summary['median_gap_reduction']}")
    if summary["none_p_values"]:
        q = summary["none_p_values"]
        print(f"none cases' family-wise bootstrap p-values ({q['cases']}; {q['at_one']} at 1, no candidate better "
              "than the sphere): at or below " + ", ".join(f"{lv}: {n} (95 % interval {lo:.3f}-{hi:.3f})"
                                                           for lv, (n, (lo, hi)) in q["at_or_below"].items()))
    print(f"strength intervals holding the truth where named right: {summary['interval_coverage']} "
          f"(per effect, held of named: {summary['interval_coverage_per_effect']})")
    for f in summary["failed_cases"]:
        print(f"case {f['case']} ({f['truth']} {f['strength']:.2f}) left out: its file could not be written: {f['error']}")
    if a.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
