"""The bootstrap's calibration on data drawn under the sphere model (zbgym.diagnosis.nullcheck):
the share of family-wise p-values at or below each level, with exact 95 % intervals.

    python scripts/null_check.py [--files 300] [--source bench|surface] [--tests drop,roll]
        [--seed 0] [--full] [--workers 2] [--runs DIR] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys

from zbgym.diagnosis.nullcheck import SOURCES, null_check


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=300)
    ap.add_argument("--source", default="bench", help=f"one of {', '.join(SOURCES)} (default bench)")
    ap.add_argument("--tests", default="drop,roll")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--full", action="store_true", help="the full grids, not the quick ones")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--runs", default=None, help="folder for the diagnosis's runs (resumable, shareable)")
    ap.add_argument("--json", action="store_true", help="one JSON object on the last line of stdout")
    args = ap.parse_args(argv)
    try:
        results, summary = null_check(args.files, args.source, tuple(args.tests.split(",")), not args.full,
                                      args.workers, args.runs, args.seed, progress=True)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    p = summary["none_p_values"]
    print(f"{p['cases']} data sets ({args.source}), {summary['above_threshold']} above the threshold; "
          f"{p['at_one']} at p = 1")
    for test, z in summary["surface_minus_bench_se"].items():
        print(f"  {test}: the sphere's surface at the truth minus its bench, per condition: "
              + ", ".join(f"{v:+.2f}" for v in z) + " standard errors")
    for level, (n, (lo, hi)) in p["at_or_below"].items():
        print(f"  p <= {level}: {n} ({100 * n / p['cases']:.1f} %, 95 % interval {100 * lo:.1f}-{100 * hi:.1f} %)")
    if args.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
