"""Materials, interaction parameters and the closed-form results of the Hertz-Mindlin law.

Everything here is plain Python/numpy evaluated at set-up: effective moduli, the damping
ratio from restitution, the Rayleigh time step and the Hertz contact time (docs/study.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    """An isotropic elastic solid. SI units."""

    name: str
    youngs_modulus: float  # Pa
    poisson_ratio: float
    density: float  # kg/m^3

    def __post_init__(self):
        if not (self.youngs_modulus > 0 and math.isfinite(self.youngs_modulus)):
            raise ValueError(f"{self.name}: Young's modulus must be > 0, got {self.youngs_modulus}")
        if not (-1.0 < self.poisson_ratio < 0.5):
            raise ValueError(f"{self.name}: Poisson's ratio must lie in (-1, 0.5), got {self.poisson_ratio}")
        if not (self.density > 0 and math.isfinite(self.density)):
            raise ValueError(f"{self.name}: density must be > 0, got {self.density}")

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class Interaction:
    """Contact parameters of one pair of materials: restitution, static and rolling friction,
    and the work of adhesion Gamma (J/m^2), read only by the `jkr` normal sub-model."""

    restitution: float
    static_friction: float
    rolling_friction: float = 0.0
    work_of_adhesion: float = 0.0

    def __post_init__(self):
        if not (0.0 < self.restitution <= 1.0):
            raise ValueError(f"restitution must lie in (0, 1], got {self.restitution}")
        if not (self.static_friction >= 0.0 and math.isfinite(self.static_friction)):
            raise ValueError(f"static friction must be >= 0, got {self.static_friction}")
        if not (self.rolling_friction >= 0.0 and math.isfinite(self.rolling_friction)):
            raise ValueError(f"rolling friction must be >= 0, got {self.rolling_friction}")
        if not (self.work_of_adhesion >= 0.0 and math.isfinite(self.work_of_adhesion)):
            raise ValueError(f"work of adhesion must be >= 0 J/m^2, got {self.work_of_adhesion}")


def effective_youngs_modulus(a: Material, b: Material) -> float:
    """E* from 1/E* = (1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b."""
    return 1.0 / ((1 - a.poisson_ratio**2) / a.youngs_modulus + (1 - b.poisson_ratio**2) / b.youngs_modulus)


def overlap_share(a: Material, b: Material) -> float:
    """The part of a contact's overlap that body a takes: its compliance (1 - nu_a^2)/E_a over
    the pair's, 1/E* (Hertz: each surface gives way in proportion to its compliance). Equal
    materials share it half and half; a granule on steel takes nearly all of it, a granule on
    silicone 250 times softer almost none, so that its contact point stays on its surface."""
    ca = (1 - a.poisson_ratio**2) / a.youngs_modulus
    return ca / (ca + (1 - b.poisson_ratio**2) / b.youngs_modulus)  # exactly 1/2 for equal materials


def effective_shear_modulus(a: Material, b: Material) -> float:
    """G* from 1/G* = 2(2 - nu_a)(1 + nu_a)/E_a + 2(2 - nu_b)(1 + nu_b)/E_b (EDEM's form)."""
    def part(m: Material) -> float:
        return 2.0 * (2.0 - m.poisson_ratio) * (1.0 + m.poisson_ratio) / m.youngs_modulus

    return 1.0 / (part(a) + part(b))


def damping_beta(restitution: float) -> float:
    """beta = ln(e) / sqrt(ln(e)^2 + pi^2); zero (no damping) for e = 1."""
    if restitution >= 1.0:
        return 0.0
    le = math.log(restitution)
    return le / math.sqrt(le * le + math.pi**2)


def rayleigh_time_step(radius: float, material: Material) -> float:
    """T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766)."""
    return (math.pi * radius * math.sqrt(material.density / material.shear_modulus)
            / (0.1631 * material.poisson_ratio + 0.8766))


def hertz_contact_time(m_eff: float, r_eff: float, e_eff: float, speed: float) -> float:
    """Duration of an elastic Hertz impact: T_h = 2.87 (m*^2 / (R* E*^2 v))^(1/5)."""
    return 2.87 * (m_eff**2 / (r_eff * e_eff**2 * speed)) ** 0.2


class InteractionTable:
    """Per material-pair constants: E*, G*, restitution and beta, mu_s, mu_r, Gamma
    (`model.assemble` turns them into the kernel's coefficient table).

    Indexed [i, j] by material id; walls use the same ids. Every pair that can touch must
    have an Interaction; a missing one is an error at set-up, not a silent zero.
    """

    def __init__(self, materials: list[Material], interactions: dict[tuple[int, int], Interaction]):
        n = len(materials)
        self.materials = list(materials)
        self.e_star = np.zeros((n, n))
        self.g_star = np.zeros((n, n))
        self.beta = np.zeros((n, n))
        self.mu_s = np.zeros((n, n))
        self.mu_r = np.zeros((n, n))
        self.overlap_share = np.zeros((n, n))  # [a, b]: the part of the overlap a takes
        self.restitution = np.ones((n, n))
        self.work_of_adhesion = np.zeros((n, n))
        self.defined = np.zeros((n, n), dtype=np.bool_)
        for (i, j), inter in interactions.items():
            if not (0 <= i < n and 0 <= j < n):
                raise ValueError(f"interaction ({i}, {j}) names a material id outside 0..{n - 1}")
            for a, b in ((i, j), (j, i)):
                self.e_star[a, b] = effective_youngs_modulus(materials[a], materials[b])
                self.g_star[a, b] = effective_shear_modulus(materials[a], materials[b])
                self.overlap_share[a, b] = overlap_share(materials[a], materials[b])
                self.beta[a, b] = damping_beta(inter.restitution)
                self.mu_s[a, b] = inter.static_friction
                self.mu_r[a, b] = inter.rolling_friction
                self.restitution[a, b] = inter.restitution
                self.work_of_adhesion[a, b] = inter.work_of_adhesion
                self.defined[a, b] = True
