"""The diagnosis on data zbgym did not make: LAMMPS drops (fix wall/gran) with EDEM's damping
(the sphere model: the verdict should be none) and with LAMMPS's viscoelastic damping (the
restitution falls with impact speed: restitution_speed); with --roll also LAMMPS rolls with
its `sds` rolling law (a spring with a slider: zbgym's type C is of that kind, and in steady
rolling it gives type A's torque, so none or rolling_type_c are both right); with --clump A
also LAMMPS drops of a 3-sphere clump of aspect ratio A (fix rigid, a new random orientation
every repeat: shape, at strength A - 1).

    python scripts/diagnose_lammps_data.py [--eta 7.5e5] [--seeds 3] [--roll] [--mu-r 0.061]
        [--clump 1.5] [--only-extra] [--quick] [--workers 2] [--out DIR] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from zbgym.diagnosis import diagnose
from zbgym.verify.lammps import clump_drop_measurements, drop_measurements, lmp_executable, roll_measurements


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eta", type=float, default=7.5e5, help="viscoelastic eta_n0 (1/(m s))")
    ap.add_argument("--seeds", type=int, default=3, help="noise draws per law")
    ap.add_argument("--roll", action="store_true", help="also roll data made with LAMMPS's sds rolling")
    ap.add_argument("--mu-r", type=float, default=0.061, help="--roll: rolling friction (default: zbgym's calibrated)")
    ap.add_argument("--clump", type=float, default=None, metavar="A",
                    help="also drops of a 3-sphere clump of aspect ratio A (1 < A <= 3)")
    ap.add_argument("--only-extra", action="store_true", help="only the --roll and --clump cases")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="folder for the files and the shared runs")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.clump is not None and not 1.0 < a.clump <= 3.0:
        print(f"error: --clump must be an aspect ratio in (1, 3], got {a.clump:g}", file=sys.stderr)
        return 2
    if a.only_extra and not (a.roll or a.clump is not None):
        print("error: --only-extra needs --roll or --clump", file=sys.stderr)
        return 2
    if lmp_executable() is None:
        print("error: LAMMPS is not installed (pip install 'lammps[mpi]')", file=sys.stderr)
        return 2
    results = []
    with tempfile.TemporaryDirectory(prefix="zbgym-lammps-data-") as tmp:
        folder = Path(a.out or tmp)
        (folder / "runs").mkdir(parents=True, exist_ok=True)
        cases = [] if a.only_extra else [("coeff_restitution", 0.437, ("none",)),
                                          ("viscoelastic", a.eta, ("restitution_speed",))]
        if a.roll:
            cases.append(("sds_rolling", a.mu_r, ("none", "rolling_type_c")))
        if a.clump is not None:
            cases.append(("clump", a.clump, ("shape",)))
        for law, coefficient, truth in cases:
            for seed in range(a.seeds):
                if law == "sds_rolling":
                    table = roll_measurements(coefficient, seed=seed)
                elif law == "clump":
                    table = clump_drop_measurements(coefficient, seed=seed)
                else:
                    table = drop_measurements(law, coefficient, seed=seed)
                r = diagnose(table, quick=a.quick, workers=a.workers, cache_dir=folder / "runs", seed=seed,
                             progress=False)
                top = r["ranking"][0]
                results.append({"lammps_law": law, "coefficient": coefficient, "seed": seed, "expected": list(truth),
                                "verdict": r["verdict"], "top": top["effect"], "statistic": top["statistic"],
                                "threshold": r["threshold"], "strength": top["strength"],
                                "strength_interval": top.get("strength_interval"),
                                "gap_before": r["gap_before"]["deviance_gap"],
                                "gap_after": r["gap_after"]["deviance_gap"]})
                x = results[-1]
                print(f"{law} (seed {seed}): verdict {x['verdict']} (expected {' or '.join(truth)}); best {x['top']} "
                      f"statistic {x['statistic']:.1f} vs threshold {x['threshold']:.1f}, strength {x['strength']:.2f}; "
                      f"gap {x['gap_before']:.2f} -> {x['gap_after']:.2f}", flush=True)
    right = sum(x["verdict"] in x["expected"] for x in results)
    print(f"{right} of {len(results)} right")
    if a.json:
        print(json.dumps({"results": results, "right": right, "cases": len(results)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
