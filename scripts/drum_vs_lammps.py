"""The rotating drum in zbgym (mesh) and in LAMMPS (a rotating wall/gran/region cylinder): the
dynamic angle of repose at each rate (zbgym.verify.drum).

    python scripts/drum_vs_lammps.py [--rpm 10,20] [--granules 4000] [--duration 3.0] [--frames 12] [--json]
"""
import argparse
import json

from zbgym.verify.drum import race

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--rpm", default="10,20", help="rotation rates, comma-separated")
ap.add_argument("--granules", type=int, default=4000)
ap.add_argument("--duration", type=float, default=3.0, help="seconds of turning after the settling")
ap.add_argument("--frames", type=int, default=12, help="frames read over the last third of the turning")
ap.add_argument("--json", action="store_true", help="print one JSON object")
a = ap.parse_args()
r = race([float(x) for x in a.rpm.split(",")], a.granules, a.duration, frames=a.frames)
if a.json:
    print(json.dumps(r))
else:
    for x in r["rates"]:
        print(f"{x['rpm']:g} rpm: zbgym {x['zbgym_angle_deg']:.2f} deg, LAMMPS {x['lammps_angle_deg']:.2f} deg "
              f"(difference {x['difference_deg']:+.2f} +- {x['difference_se_deg']:.2f}; {x['zbgym_s']:.0f} s and {x['lammps_s']:.0f} s)")
