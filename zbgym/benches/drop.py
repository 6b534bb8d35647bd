"""Drop test (particle-wall restitution): a granule released from rest above a silicone sheet.

Definition: the sphere's lowest point starts `drop_height_mm` above the sheet; the observable
`rebound_height_mm` is the greatest height of the lowest point above the sheet after the
first impact. Once the granule has left the sheet moving up, it flies ballistically (gravity
only), so the apex is z + v_z^2 / (2 g) exactly; velocity Verlet integrates a constant force
exactly, so this equals what stepping on to the apex would give.
"""
from __future__ import annotations

import numpy as np

from ..dem import EngineConfig, Plane, Simulation, make_sphere
from ..study import GRANULE, GRANULE_DIAMETER, GRANULE_ID, SILICONE_ID, MATERIALS, interactions
from .base import BenchResult, Condition, engine_config, resolve_conditions, resolve_parameters

NAME = "drop"
OBSERVABLE = "rebound_height_mm"
OBSERVABLE_RANGE = (0.0, 500.0)  # mm: up to the highest release
VARIED = ("e_pw",)
# SPEC: all other contact parameters zero; particle-particle values play no part (one granule).
DEFAULT_PARAMETERS = {"e_pw": 0.437, "mu_s_pw": 0.0, "mu_r_pw": 0.0,
                      "e_pp": 0.437, "mu_s_pp": 0.0, "mu_r_pp": 0.0}
CONDITIONS = {
    "drop_height_mm": Condition(40.0, 1.0, 500.0, "mm", "release height of the lowest point above the sheet"),
}
_CHUNK = 20  # steps between looks at the state


def run(parameters: dict | None = None, conditions: dict | None = None, seed: int = 0,
        config: EngineConfig | None = None) -> BenchResult:
    p = resolve_parameters(DEFAULT_PARAMETERS, parameters)
    c = resolve_conditions(NAME, CONDITIONS, conditions)
    r = GRANULE_DIAMETER / 2
    h0 = c["drop_height_mm"] * 1e-3
    granule = make_sphere((0.0, 0.0, h0 + r), r, GRANULE_ID, GRANULE.density)
    sheet = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), SILICONE_ID)
    domain = ((-0.1, -0.1, -r), (0.1, 0.1, h0 + 4 * r + 0.01))
    sim = Simulation([granule], [sheet], MATERIALS, interactions(p), domain, engine_config(config))
    g = -sim.gravity[2]

    def lowest():
        return float(sim.b_pos[0, 2]) - r

    fall_time = np.sqrt(2 * h0 / g)
    limit = sim.time + 4 * fall_time + 1.0
    touched = False
    while sim.time < limit:
        sim.run(_CHUNK)
        z, vz = lowest(), float(sim.b_vel[0, 2])
        if z < 0.0:
            touched = True
        elif touched and vz > 0.0:
            rebound = z + vz * vz / (2 * g)
            details = {"impact_speed_m_s": float(np.sqrt(2 * g * h0)),
                       "rebound_speed_m_s": float(np.sqrt(2 * g * rebound)),
                       "contact_time_s": _contact_time_estimate(sim, h0, rebound),
                       "time_step_s": sim.dt}
            return BenchResult(NAME, OBSERVABLE, rebound * 1e3, p, c, seed, details)
        elif touched and vz <= 0.0:
            # Left the sheet and already falling: the granule did not bounce at all.
            return BenchResult(NAME, OBSERVABLE, 0.0, p, c, seed, {"time_step_s": sim.dt})
    raise RuntimeError("drop bench: the granule neither hit nor left the sheet in the time allowed")


def _contact_time_estimate(sim, h0, rebound):
    """Time the lowest point spent below the sheet's surface (s): the time now, less the fall
    time to the surface and the flight time since leaving it (both ballistic, exact)."""
    g = -sim.gravity[2]
    t_fall = np.sqrt(2 * h0 / g)
    t_since = (np.sqrt(2 * g * rebound) - float(sim.b_vel[0, 2])) / g
    return float(sim.time - t_since - t_fall)
