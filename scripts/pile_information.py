"""What one repose pile tells the diagnosis beyond its angle (its height and base radius), and
what common fill seeds across models buy: the sphere and candidates at the same seeds, at one
condition as zbgym diagnose simulates a measurement (zbgym.diagnosis.pile_features).

    python scripts/pile_information.py [--seeds 12] [--diameter 40] [--fill 61.3] [--lift 2]
        [--candidates rolling_type_c=0.5,size_spread=0.5] [--fidelity paper] [--workers 2]
        [--out DIR] [--json]
"""
import argparse
import json
from pathlib import Path

from zbgym.diagnosis.pile_features import figure, measure, summarise

if __name__ == "__main__":  # the sweep's worker processes import this file
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--diameter", type=float, default=40.0, help="cylinder diameter (mm)")
    ap.add_argument("--fill", type=float, default=61.3, help="fill height (mm)")
    ap.add_argument("--lift", type=float, default=2.0, help="the stated lift speed (mm/s)")
    ap.add_argument("--candidates", default="rolling_type_c=0.5,size_spread=0.5")
    ap.add_argument("--fidelity", default="paper")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="folder for the runs, the tables and the figure (a rerun resumes)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    models = {"none": {}}
    for item in a.candidates.split(","):
        name, s = item.split("=")
        models[name] = {name: float(s)}
    piles = measure(models, a.seeds, a.diameter, a.fill, a.lift, a.fidelity, a.workers, a.out)
    res = summarise(piles)
    if a.out is not None:
        piles.to_csv(Path(a.out, "features.csv"), index=False)
        Path(a.out, "summary.json").write_text(json.dumps(res, indent=1) + "\n")
        figure(piles, Path(a.out, "features.png"))
    if a.json:
        print(json.dumps(res))
    else:
        for m, fs in res["features"].items():
            print(m, "  ".join(f"{f} {v['mean']:.2f} +- {v['sd']:.2f}" for f, v in fs.items()))
        for m, r in res["candidates"].items():
            print(f"{m}: per-pile D^2 angle {r['d2_angle']:.2f}, all {r['d2_all']:.2f} (raw {r['d2_angle_raw']:.2f}, "
                  f"{r['d2_all_raw']:.2f}); angles at shared seeds rho {r['angle_correlation_shared_seeds']:+.2f} "
                  f"+- {r['rho_se']:.2f}")
