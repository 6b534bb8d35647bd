"""A hopper discharging through its mesh against the settled bed, per particle-step, taking turns
(zbgym.verify.scene_speed).

    python scripts/bench_scene.py [--granules 10000] [--steps 1500] [--rounds 3] [--stiffness-scale 1] [--json]
"""
import argparse
import json

from zbgym.verify.scene_speed import race

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--granules", type=int, default=10000)
ap.add_argument("--steps", type=int, default=1500, help="steps per engine per round")
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--stiffness-scale", type=float, default=1.0,
                help="the hopper granule's stiffness times this (1: the bed's granule and time step; default 1)")
ap.add_argument("--json", action="store_true", help="print one JSON object")
a = ap.parse_args()
r = race(a.granules, a.steps, a.rounds, stiffness_scale=a.stiffness_scale)
if a.json:
    print(json.dumps(r))
else:
    print(f"{r['granules']} granules, hopper mesh of {r['triangles']} triangles, stiffness x{r['stiffness_scale']:g}: "
          f"time step {r['time_step_s'] * 1e6:.2f} us (the bed's {r['bed_time_step_s'] * 1e6:.2f} us)")
    for k, x in enumerate(r["rounds"]):
        print(f"round {k + 1}: hopper {x['hopper_particle_steps_per_s'] / 1e6:.2f} M particle-steps/s "
              f"({x['hopper_granules']} granules left, {x['hopper_rebuilds']} list builds in {x['steps']} steps), "
              f"bed {x['bed_particle_steps_per_s'] / 1e6:.2f} M: hopper costs {x['cost_ratio']:.2f}x per particle-step")
    lo, hi = r["cost_ratio_range"]
    print(f"cost per particle-step, hopper / settled bed: {lo:.2f}-{hi:.2f}x over {len(r['rounds'])} rounds")
