"""The diagnosis on named cases (zbgym.diagnosis.blind.listed_study): each case a zbgym synth
file with one effect (or none) at a given strength, diagnosed without being told, on --tests
and, with --compare, again on fewer tests (what the extra ones add).

    python scripts/diagnose_cases.py --case rolling_type_c=0.6 --case none \\
        --tests drop,roll,repose --compare drop,roll --repose-diameters 40,50 --seed-base 50 \\
        [--fidelity paper|fast] [--full] [--effects rolling_type_c,...] [--repeat N] [--png FILE] [--workers 2] [--scratch DIR] [--json]

--repeat N writes N files of each case (their own noise and granules), and the script then
prints per case the files detected and named right with exact 95 % intervals (--png: that
share against strength, blind.plot_detection). Case k's file has synth seed SEED_BASE + k; the conditions are synth's defaults, except the
repose's cylinder diameters (--repose-diameters). --effects narrows the candidates, as zbgym
diagnose's does (the threshold is then the largest statistic's over those alone). --scratch keeps the shared runs (a rerun
resumes); by default they go to a temporary folder. With --json the last line is the rows as
one JSON list.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from zbgym.diagnosis.blind import detection_table, listed_study, plot_detection, study_conditions


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", action="append", required=True, metavar="EFFECT=S|none")
    ap.add_argument("--tests", default="drop,roll")
    ap.add_argument("--compare", default=None, metavar="TESTS")
    ap.add_argument("--repose-diameters", default=None, metavar="D1,D2,...")
    ap.add_argument("--fidelity", default="paper", choices=("paper", "fast"),
                    help="the repose's numerics, for the files and the diagnosis (default %(default)s)")
    ap.add_argument("--seed-base", type=int, default=0)
    ap.add_argument("--full", action="store_true", help="the diagnosis's full grids (default: --quick)")
    ap.add_argument("--effects", default=None, metavar="E1,E2,...", help="the candidates (default: every effect)")
    ap.add_argument("--repeat", type=int, default=1, help="files per case (default 1)")
    ap.add_argument("--png", default=None, metavar="FILE", help="the share named right against strength")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scratch", default=None)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cases = []
    for text in a.case:
        name, _, value = text.partition("=")
        try:
            cases.append((name, 0.0 if name == "none" else float(value)))
        except ValueError:
            print(f"error: --case {text!r}: expected EFFECT=S or none", file=sys.stderr)
            return 2
    if a.repeat < 1:
        print(f"error: --repeat must be >= 1, got {a.repeat}", file=sys.stderr)
        return 2
    cases = [c for c in cases for _ in range(a.repeat)]
    tests = a.tests.split(",")
    try:
        conditions = study_conditions(tests, a.repose_diameters.split(",") if a.repose_diameters else None)
    except ValueError as err:
        print(f"error: --repose-diameters: {err}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="zbgym-cases-") as tmp:
        runs = Path(a.scratch or tmp, "runs")
        try:
            rows = listed_study(cases, tests, a.compare.split(",") if a.compare else None, conditions,
                                quick=not a.full, workers=a.workers, cache_dir=runs, seed_base=a.seed_base,
                                progress=True, candidates=a.effects.split(",") if a.effects else None,
                                fidelity=a.fidelity)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    print(rows[["case", "truth", "strength", "tests", "verdict", "statistic", "threshold", "truth_statistic",
                "strength_found", "gap_reduction"]].to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    table = detection_table(rows)
    if a.repeat > 1:
        print("\nper case: files detected and named right (exact 95 % intervals)")
        for r in table.to_dict("records"):
            print(f"  {r['truth']} {r['strength']:g} on {r['tests']}: {r['files']} files, detected {r['detected']} "
                  f"({r['detected_interval'][0]:.2f}-{r['detected_interval'][1]:.2f}), named right {r['right']} "
                  f"({r['right_interval'][0]:.2f}-{r['right_interval'][1]:.2f})")
    if a.png:
        plot_detection(table, a.png)
    if a.json:
        print(json.dumps(rows.to_dict("records")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
