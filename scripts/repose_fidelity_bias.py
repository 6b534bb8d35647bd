"""The repose's `fast` numerics against `paper` at the diagnosis's conditions: the sphere at the
study's values, the same fill seeds at both, each cylinder filled to one height with a stated
lift speed, simulated as zbgym diagnose simulates a measurement (diagnosis.surface.bench_conditions).

    python scripts/repose_fidelity_bias.py [--diameters 40,50] [--fill 61.3] [--lift 2] [--seeds 5]
                                           [--workers 2] [--out DIR] [--json]
"""
import argparse
import json
from pathlib import Path

import pandas as pd

from zbgym.diagnosis.surface import bench_conditions
from zbgym.sweep import sweep

if __name__ == "__main__":  # the sweep's worker processes import this file
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diameters", default="40,50")
    ap.add_argument("--fill", type=float, default=61.3, help="fill height (mm)")
    ap.add_argument("--lift", type=float, default=2.0, help="the stated lift speed (mm/s)")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="folder for the runs (a rerun resumes)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for fidelity in ("paper", "fast"):
        conditions = [bench_conditions("repose", {"cylinder_diameter_mm": float(d), "fill_height_mm": a.fill,
                                                  "lift_speed_mm_s": a.lift}, fidelity) for d in a.diameters.split(",")]
        out = None if a.out is None else Path(a.out, f"{fidelity}.csv")
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
        df = sweep("repose", conditions, seeds=list(range(a.seeds)), fidelity=fidelity, workers=a.workers, out=out)
        rows.append(df.assign(numerics=fidelity))
    runs = pd.concat(rows, ignore_index=True)
    table = runs.groupby(["cylinder_diameter_mm", "numerics"])["value"].agg(["mean", "std", "count"]).unstack()
    bias = {str(d): float(table["mean"].loc[d, "fast"] - table["mean"].loc[d, "paper"]) for d in table.index}
    if a.json:
        print(json.dumps({"mean": {f"{d}/{n}": v for (n, d), v in table["mean"].stack().swaplevel().items()},
                          "sd": {f"{d}/{n}": v for (n, d), v in table["std"].stack().swaplevel().items()},
                          "fast_minus_paper": bias}))
    else:
        print(table.to_string(float_format=lambda v: f"{v:.2f}"))
        print("fast - paper:", ", ".join(f"{d} mm {b:+.2f} deg" for d, b in bias.items()))
