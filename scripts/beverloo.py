"""The hopper scene against Beverloo's correlation (zbgym.verify.beverloo): discharges at several
orifice diameters, then the exponent, C and k fitted with their standard errors.

    python scripts/beverloo.py [--ratios 5,6.5,8,10,12] [--count 16000] [--height 0.2] [--seeds 0,1]
                               [--stiffness-scale 0.1] [--json]
"""
import argparse
import json
import sys

from zbgym.verify.beverloo import COUNT, HOPPER_HEIGHT, RATIOS, STIFFNESS_SCALE, study

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--ratios", default=",".join(f"{r:g}" for r in RATIOS), help="orifice / granule diameters")
ap.add_argument("--count", type=int, default=COUNT, help="granules in the hopper")
ap.add_argument("--height", type=float, default=HOPPER_HEIGHT, help="the hopper's height (m): a deeper fill needs more")
ap.add_argument("--seeds", default="0", help="fill seeds, comma-separated: one fit to all their discharges")
ap.add_argument("--stiffness-scale", type=float, default=STIFFNESS_SCALE,
                help="the granule's Young's modulus over the study's (1: unsoftened, a 3.2x finer step)")
ap.add_argument("--json", action="store_true", help="print one JSON object")
a = ap.parse_args()


def show(run):  # each discharge as it ends (on stderr with --json)
    print(f"seed {run['seed']}, D/d = {run['ratio']:g}: W = {run['rate_kg_s']:.4f} +- {run['rate_sd_kg_s']:.4f} kg/s, "
              f"rho_b = {run['bulk_density_kg_m3']:.0f} kg/m3 ({run['seconds']:.0f} s)", flush=True,
          file=sys.stderr if a.json else sys.stdout)


r = study([float(x) for x in a.ratios.split(",")], a.count, [int(x) for x in a.seeds.split(",")], show,
          height=a.height, stiffness_scale=a.stiffness_scale)
if a.json:
    print(json.dumps(r))
else:
    print(f"exponent {r['exponent']:.2f} +- {r['exponent_sd']:.2f}, C {r['C']:.3f} +- {r['C_sd']:.3f}, "
          f"k {r['k']:.2f} +- {r['k_sd']:.2f}; at n = 5/2: C {r['C_at_5_2']:.3f} +- {r['C_at_5_2_sd']:.3f}, "
          f"k {r['k_at_5_2']:.2f} +- {r['k_at_5_2_sd']:.2f}")
