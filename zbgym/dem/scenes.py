"""Standard scenes used to time and verify the engine: the settled bed of the speed benchmark.

Kept in the engine (it needs only the engine) so that the benchmark script, the tests and the
LAMMPS comparison build exactly the same system.
"""
from __future__ import annotations

import numpy as np

from .bodies import make_sphere
from .materials import Interaction, Material
from .simulation import EngineConfig, Simulation
from .walls import Plane

BED_MATERIAL = Material("granule", youngs_modulus=15.68e6, poisson_ratio=0.168, density=997.0)
BED_DIAMETER = 5.127e-3
BED_INTERACTION = Interaction(restitution=0.4, static_friction=0.6, rolling_friction=0.014)
BED_SPACING = 6e-3
BED_JITTER = 0.5e-3


def bed_lattice(n_particles: int, seed: int = 0, per_side: int | None = None):
    """Centres of a simple cubic lattice, per_side x per_side per layer (default 20, fewer when
    n is small) at 6 mm spacing, with seeded uniform jitter of +-0.5 mm; the box side and the
    lattice height (m)."""
    if per_side is None:
        per_side = 20 if n_particles >= 400 else max(1, int(np.ceil(np.sqrt(n_particles))))
    layers = int(np.ceil(n_particles / per_side**2))
    idx = np.arange(n_particles)
    ix, iy, iz = idx % per_side, (idx // per_side) % per_side, idx // per_side**2
    pos = np.stack([ix, iy, iz], axis=1) * BED_SPACING + BED_SPACING / 2
    rng = np.random.default_rng(seed)
    pos += rng.uniform(-BED_JITTER, BED_JITTER, size=pos.shape)
    return pos, per_side * BED_SPACING, layers * BED_SPACING


def bed_simulation(n_particles: int = 4000, seed: int = 0, config: EngineConfig | None = None,
                   per_side: int | None = None, interaction: Interaction = BED_INTERACTION) -> Simulation:
    """N granules in a closed box (floor and four walls of the granules' material), at rest."""
    pos, side, height = bed_lattice(n_particles, seed, per_side)
    bodies = [make_sphere(p, BED_DIAMETER / 2, 0, BED_MATERIAL.density) for p in pos]
    walls = [Plane((0, 0, 0), (0, 0, 1), 0),
             Plane((0, 0, 0), (1, 0, 0), 0), Plane((side, 0, 0), (-1, 0, 0), 0),
             Plane((0, 0, 0), (0, 1, 0), 0), Plane((0, side, 0), (0, -1, 0), 0)]
    margin = 0.02
    domain = ((-margin, -margin, -margin), (side + margin, side + margin, height + 4 * margin))
    return Simulation(bodies, walls, [BED_MATERIAL], {(0, 0): interaction}, domain, config)
