"""The repose deck of a card (`zbgym export lammps CARD --bench repose`) run in LAMMPS against the
bench at the same card, fill, seed and numerics, seed by seed (docs/calibration.md).

    python scripts/repose_deck_vs_bench.py [--effect shape=0.3] [--seeds 0,1,2] [--json]

The card: the study's values with the default sphere card's wall values (e_pw 0.354, mu_s_pw
0.751) and mu_r_pw 0.06, mu_r_pp 0.05; 700 granules in a 40 mm cylinder on a 120 mm sheet,
lifted at 5 mm/s, at the `paper` preset's stiffness and step.
"""
import argparse
import json
import time

from zbgym.benches import repose
from zbgym.decks import bench_deck, run_deck
from zbgym.material import MaterialCard
from zbgym.study import STUDY_CALIBRATED

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--effect", action="append", default=[], help="NAME=S, repeatable (default: the sphere)")
ap.add_argument("--seeds", default="0,1,2")
ap.add_argument("--json", action="store_true")
a = ap.parse_args()
card = MaterialCard({**STUDY_CALIBRATED, "e_pw": 0.354, "mu_s_pw": 0.751, "mu_r_pw": 0.06, "mu_r_pp": 0.05},
                    effects={n: float(v) for n, v in (e.split("=") for e in a.effect)})
conditions = {"n_granules": 700, "cylinder_diameter_mm": 40.0, "sheet_side_mm": 120.0, "lift_speed_mm_s": 5.0}
rows = []
for seed in (int(s) for s in a.seeds.split(",")):
    t0 = time.perf_counter()
    lammps = run_deck(bench_deck(card, "repose", conditions, seed=seed), timeout=7200)
    t1 = time.perf_counter()
    zbgym = repose.run(material=card, conditions=conditions, seed=seed, fidelity="paper").value
    rows.append({"seed": seed, "lammps_deg": lammps, "lammps_s": t1 - t0, "zbgym_deg": zbgym,
                 "zbgym_s": time.perf_counter() - t1})
    if not a.json:
        print(f"seed {seed}: LAMMPS {lammps:.2f} deg ({t1 - t0:.0f} s), zbgym {zbgym:.2f} deg "
              f"({rows[-1]['zbgym_s']:.0f} s)", flush=True)
if a.json:
    print(json.dumps({"effects": card.effects, "conditions": conditions, "runs": rows}))
