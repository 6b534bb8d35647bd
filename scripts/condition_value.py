"""What a condition not yet measured would add to a diagnosis: the verdict's model and the
sphere at their fitted values, simulated there (zbgym.diagnosis.condition_value).

    python scripts/condition_value.py DIAG [--data FILE] --test repose --condition cylinder_diameter_mm=40
        [--seeds 4] [--repeats N] [--effect NAME] [--workers 2] [--out FILE] [--json]

DIAG: a `zbgym diagnose` folder (its diagnosis.json); --data: its measurement file (default the
one diagnosis.json names); --out: a CSV the runs are kept in (a rerun resumes).
"""
import argparse
import json
import sys
from pathlib import Path

from zbgym.diagnosis.condition_value import condition_value
from zbgym.measurements import load_measurements

if __name__ == "__main__":  # the sweep's worker processes import this file
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("diag")
    ap.add_argument("--data", default=None)
    ap.add_argument("--test", default="repose")
    ap.add_argument("--condition", required=True, help="NAME=V[,NAME=V]: the new condition (the rest as measured)")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--effect", default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    try:
        result = json.loads(Path(a.diag, "diagnosis.json").read_text())
        condition = {k: float(v) for k, v in (item.split("=") for item in a.condition.split(","))}
        table = load_measurements(a.data or result["file"])
        out = condition_value(result, table, a.test, condition, a.seeds, a.repeats, a.effect, a.workers, a.out)
    except (OSError, ValueError, KeyError) as exc:
        print(f"condition_value: {exc}", file=sys.stderr)
        sys.exit(2)
    if a.json:
        print(json.dumps(out))
    else:
        e = out["effect"]
        print(f"{a.test} at {out['condition']}: sphere {out['sphere']['mean']:.3f} +- {out['sphere']['sd']:.3f}, "
              f"{e} {out[e]['mean']:.3f} +- {out[e]['sd']:.3f} ({a.seeds} runs each); contrast "
              f"{out['contrast']:+.3f} +- {out['contrast_se']:.3f} ({out['repeats']} repeats): lambda {out['lambda']:.2f}; "
              f"{out['core_seconds']:.0f} core-s")
