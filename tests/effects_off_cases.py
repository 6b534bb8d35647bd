"""The cases whose results must not change by a single bit while every effect is off.

`compute()` runs them through the public API only; tests/data/effects_off_reference.json
holds what the engine gave before the physics became switchable (commit 4182820), as
float.hex strings. The beds of spheres run with `sphere_orientation=True`, the former
arithmetic; the default fast path for lone spheres rounds omega differently (a test shows it
agrees to rounding). The slip entry was recorded again when the slip bench's procedure changed
(an interpolated onset, sampled in time, at its own converged step: 37.29964 -> 37.29596 deg);
the engine under it is unchanged. It runs at that step, half the Rayleigh step, given
explicitly: the bench's own step is now the whole Rayleigh step (37.29595 deg). Every entry with
a wall contact off the vertical was recorded again when a wall contact's point moved to where
the softer surface gives way (materials.overlap_share); the vertical drops kept their bits.
Regenerate only on purpose:

    python -m tests.effects_off_cases > tests/data/effects_off_reference.json
"""
from __future__ import annotations

import hashlib
import json

import numpy as np


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def compute() -> dict:
    from zbgym.benches import drop, repose, roll, slip
    from zbgym.dem import ContactLaw, EngineConfig

    former = EngineConfig(sphere_orientation=True)
    from zbgym.dem.scenes import bed_simulation

    out = {}
    for h in (10.0, 40.0, 100.0):
        r = drop.run({"e_pw": 0.437}, {"drop_height_mm": h})
        out[f"drop_{h:g}"] = r.value.hex()
    out["slip"] = slip.run(config=EngineConfig(time_step_fraction=0.5)).value.hex()
    out["roll_A"] = roll.run().value.hex()
    out["roll_C"] = roll.run(config=EngineConfig(law=ContactLaw(rolling="C"))).value.hex()
    r = repose.run(seed=1, fidelity="tiny", config=former)
    out["repose_tiny"] = r.value.hex()
    out["repose_tiny_positions"] = _digest(r.positions)
    sim = bed_simulation(300, seed=2, config=former)
    sim.run(400)
    out["bed_300"] = _digest(sim.b_pos, sim.b_vel, sim.b_angmom)
    return out


if __name__ == "__main__":
    print(json.dumps(compute(), indent=1))
