"""The cases whose results must not change by a single bit when the kernel is restructured,
with every effect on in turn (tests/effects_off_cases.py holds the effects-off ones).

Each effect at strength 0.5 runs a 40 mm drop (the apex watch), a roll (the rest watch), a
slip and a `tiny` angle of repose (pairs, walls and the lifted cylinder, clumps, the
vectorised and the contact-by-contact laws); the settled bed runs serial and parallel.
`compute()` uses the public API only. tests/data/kernel_reference.json holds what the kernel
gave before it became passes over grouped state, with the roll, slip, repose and bed entries
recorded again when a wall contact's point moved to where the softer surface gives way
(materials.overlap_share); regenerate only on purpose:

    python -m tests.kernel_cases > tests/data/kernel_reference.json
"""
from __future__ import annotations

import json

from .effects_off_cases import _digest

STRENGTH = 0.5


def compute() -> dict:
    from zbgym.benches import drop, repose, roll, slip
    from zbgym.dem import EngineConfig
    from zbgym.dem.scenes import bed_simulation
    from zbgym.effects import EFFECTS

    out = {}
    for name in EFFECTS:
        eff = {name: STRENGTH}
        out[f"drop_{name}"] = drop.run({"e_pw": 0.437}, {"drop_height_mm": 40.0}, seed=3, effects=eff).value.hex()
        out[f"roll_{name}"] = roll.run(seed=3, effects=eff).value.hex()
        out[f"slip_{name}"] = slip.run(seed=3, effects=eff).value.hex()
        r = repose.run(seed=1, fidelity="tiny", effects=eff)
        out[f"repose_{name}"] = r.value.hex()
        out[f"repose_{name}_positions"] = _digest(r.positions)
    for parallel in (False, True):
        sim = bed_simulation(300, seed=2, config=EngineConfig(parallel=parallel))
        sim.run(400)
        out[f"bed_300_parallel_{parallel}"] = _digest(sim.b_pos, sim.b_vel, sim.b_angmom, sim.b_quat)
    return out


if __name__ == "__main__":
    print(json.dumps(compute(), indent=1))
