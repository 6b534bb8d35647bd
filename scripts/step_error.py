"""The drop's and the roll's numerical error against the noise: at several numerics, the
jitter of the result over the calibrated parameter near the study's value and its largest
distance from the same runs with the impact at a quarter of the diagnosis's step, in
standard errors of a 5-repeat mean at synth's default noise; and the seconds per run.

--flights holds the diagnosis's drop (the flights at the default step) against the same drop at
the impact step throughout, for every effect at strength 0.5 (a clump's flight turns it, drag
bends it), from 10, 40 and 320 mm over 3 seeds.

    python scripts/step_error.py [--points 21] [--flights] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from zbgym.benches import BENCHES, drop, roll
from zbgym.dem import EngineConfig
from zbgym.synth import NOISE_SD
from zbgym.verify.numerics import flight_errors, step_error


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=21, help="parameter values per scan (default 21)")
    ap.add_argument("--flights", action="store_true", help="also the drop's flights at the default step, per effect")
    ap.add_argument("--json", action="store_true", help="one JSON object on the last line of stdout")
    args = ap.parse_args(argv)
    if args.points < 5:
        print("error: --points must be at least 5 (a cubic is fitted through them)", file=sys.stderr)
        return 2
    cases = {
        "drop": ("e_pw", np.linspace(0.42, 0.46, args.points), [{"drop_height_mm": 160.0}, {"drop_height_mm": 320.0}],
                 {"one step of 5 %": EngineConfig(time_step_fraction=0.05), "impact at 1 %":
                  EngineConfig(impact_time_step_fraction=0.01), "impact at 0.5 % (diagnosis)": drop.CONVERGED},
                 EngineConfig(impact_time_step_fraction=drop.IMPACT_TIME_STEP_FRACTION / 4), False),
        "roll": ("mu_r_pw", np.exp(np.linspace(math.log(0.0125), math.log(0.0148), args.points)),
                 [{"slope_length_mm": 40.0}, {"slope_length_mm": 120.0}],
                 {"one step of 20 % (default)": None, "foot at 1 % (diagnosis)": roll.CONVERGED},
                 EngineConfig(impact_time_step_fraction=roll.IMPACT_TIME_STEP_FRACTION / 4), True),
    }
    for test, case in cases.items():  # compile every kernel before timing
        for config in case[3].values():
            BENCHES[test].run(config=config)
    rows = []
    for test, (parameter, values, conditions, numerics, reference, log) in cases.items():
        se = NOISE_SD[test] / math.sqrt(5)
        for c in conditions:
            for name, config in numerics.items():
                r = step_error(test, parameter, values, c, config, reference, se, log)
                rows.append({"test": test, "condition": c, "numerics": name, **r})
                print(f"{test:4s} {json.dumps(c):28s} {name:30s} jitter {r['jitter_se']:.3f} se, "
                      f"from the finer step {r['from_reference_se']:.3f} se, {1e3 * r['seconds_per_run']:.1f} ms a run",
                      flush=True)
    flights = flight_errors() if args.flights else []
    if args.json:
        print(json.dumps({"rows": rows, "flights": flights}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
