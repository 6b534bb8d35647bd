"""Standard scenes used to time and verify the engine: the settled bed of the speed benchmark.

Kept in the engine (it needs only the engine) so that the benchmark script, the tests and the
LAMMPS comparison build exactly the same system.
"""
from __future__ import annotations

import numpy as np

from .bodies import make_sphere
from .materials import Interaction, Material
from .simulation import EngineConfig, Simulation
from .walls import Plane, Rectangle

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


def beds_side_by_side(copies: int, n_particles: int, gap: float = 0.2, seed: int = 0,
                      per_side: int | None = None) -> Simulation:
    """`copies` copies of bed_simulation's bed, side by side along x and `gap` (m) apart, stored
    one after the other. Each bed's two walls across x are finite two-sided rectangles of its
    own (planes would reach the other beds); the floor and the two walls along y are shared
    planes. With two copies on two threads each thread's share is one whole bed: nothing that
    one thread writes is read by the other, the best case of any decomposition between the
    threads (zbgym.verify.profile.decomposition). One copy is the bed alone, with the same walls."""
    if copies < 1 or gap <= 0:
        raise ValueError(f"copies must be >= 1 and gap > 0, got {copies} and {gap}")
    pos, side, height = bed_lattice(n_particles, seed, per_side)
    bodies, walls = [], []
    for c in range(copies):
        x0 = c * (side + gap)
        bodies += [make_sphere(p + (x0, 0.0, 0.0), BED_DIAMETER / 2, 0, BED_MATERIAL.density) for p in pos]
        walls += [Rectangle((x, side / 2, height), (0, 1, 0), (0, 0, 1), side / 2, height, 0) for x in (x0, x0 + side)]
    walls += [Plane((0, 0, 0), (0, 0, 1), 0), Plane((0, 0, 0), (0, 1, 0), 0), Plane((0, side, 0), (0, -1, 0), 0)]
    margin = 0.02
    domain = ((-margin, -margin, -margin), (copies * side + (copies - 1) * gap + margin, side + margin, height + 4 * margin))
    return Simulation(bodies, walls, [BED_MATERIAL], {(0, 0): BED_INTERACTION}, domain)
