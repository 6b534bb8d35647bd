"""The granule description every bench takes: material, shape template (a sphere or a
multi-sphere clump), size distribution and surface adhesion.

A shape is a rigid clump of spheres: either equal spheres on a line, `spheres` of them, whose
length over width is `aspect_ratio` (1 and 1 sphere: the study's sphere), or a `template` of
spheres (centres and radii, as a granule card gives them: zbgym.granule_card). Its size is its
volume-equivalent diameter: a clump of diameter d has the volume of a sphere of diameter d,
whatever its shape. Sizes are drawn from a log-normal distribution whose mean is `diameter`
and whose standard deviation is `size_sd` x `diameter` exactly (so it never gives a negative
size), or from sieve fractions (`sieve`: classes of diameters with their mass fractions).
Non-spherical granules are turned to a uniformly random orientation per repeat.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .dem import Body, Material
from .dem.bodies import union_mass_properties

RANGES = {  # accepted ranges: (low, high, unit)
    "diameter": (1e-4, 0.1, "m"),
    "aspect_ratio": (1.0, 3.0, ""),
    "spheres": (1, 9, ""),
    "size_sd": (0.0, 0.5, ""),
    "work_of_adhesion": (0.0, 10.0, "J/m^2"),
}


# The surfaces a granule card can give a material of its own, per bench; the contact parameters
# with the granule (e_pw, mu_s_pw, mu_r_pw) stay the card's, the elastic law takes the material.
WALL_SURFACES = {"drop": "the drop test's plate", "slip": "the slip test's plate",
                 "roll": "the roll test's slope and floor", "repose": "the repose test's sheet and cylinder"}


@lru_cache(maxsize=64)
def unit_template(aspect_ratio: float, spheres: int, template: tuple = ()):
    """(centres (k, 3), radii (k,), volume, inertia / (density d^5)) of the shape at
    volume-equivalent diameter 1, long axis along x, centre of mass at the origin. `template`:
    ((x, y, z, r), ...) of a granule card's spheres, in any unit (scaled here)."""
    if template:
        t = np.array(template, dtype=np.float64)
        centres, radii = t[:, :3], t[:, 3]
    elif spheres == 1 or aspect_ratio == 1.0:
        return np.zeros((1, 3)), np.array([0.5]), math.pi / 6, np.eye(3) * 0.4 * (math.pi / 6) * 0.25
    else:
        r = 0.5
        span = (aspect_ratio - 1.0) * 2 * r  # centre-to-centre length of the line of spheres
        x = np.linspace(-span / 2, span / 2, spheres)
        centres = np.column_stack([x, np.zeros(spheres), np.zeros(spheres)])
        radii = np.full(spheres, r)
    volume, com, inertia = union_mass_properties(centres, radii, 1.0)
    scale = (math.pi / 6 / volume) ** (1.0 / 3.0)  # to volume-equivalent diameter 1
    return (centres - com) * scale, radii * scale, math.pi / 6, inertia * scale**5


def random_quaternion(rng) -> np.ndarray:
    """A uniformly distributed rotation (a normalised 4-d Gaussian)."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def rotation_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class Granule:
    """A kind of granule: its material, shape, size distribution and surface adhesion."""

    material: Material
    diameter: float  # m, mean volume-equivalent diameter
    aspect_ratio: float = 1.0
    spheres: int = 1
    size_sd: float = 0.0  # relative standard deviation of the diameter
    work_of_adhesion: float = 0.0  # J/m^2, JKR Gamma of its contacts (granule and silicone)
    template: tuple = ()  # ((x, y, z, r), ...): a granule card's own spheres (any unit); () the line clump
    sieve: tuple = ()  # ((d_low, d_high, mass fraction), ...) in m: diameters by sieve classes
    walls: tuple = ()  # ((bench, Material), ...): a bench surface's own material (WALL_SURFACES); else the study's

    def __post_init__(self):
        for name, (lo, hi, unit) in RANGES.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"granule {name} = {v!r} is outside its accepted range [{lo:g}, {hi:g}] {unit}".rstrip())
        if self.spheres != int(self.spheres):
            raise ValueError(f"granule spheres must be a whole number, got {self.spheres}")
        if self.aspect_ratio > 1.0 and self.spheres < 2:
            raise ValueError("an elongated granule (aspect_ratio > 1) needs at least 2 spheres")
        if self.template and (self.aspect_ratio != 1.0 or self.spheres != 1):
            raise ValueError("a granule with its own sphere template is not also a line clump (aspect_ratio, "
                             "spheres); the shape effect applies to a sphere")
        for bench, material in self.walls:
            if bench not in WALL_SURFACES:
                raise ValueError(f"granule walls: {bench!r} is not a bench surface; surfaces: {', '.join(WALL_SURFACES)}")
            if not isinstance(material, Material):
                raise ValueError(f"granule walls: {bench}'s material must be a Material, got {material!r}")
        if len({b for b, _ in self.walls}) != len(self.walls):
            raise ValueError("granule walls: a bench surface is given twice")
        if self.sieve and self.size_sd != 0.0:
            raise ValueError("a granule has either sieve fractions or a size_sd, not both")
        if self.sieve:
            if any(not (0 < lo < hi) or f < 0 for lo, hi, f in self.sieve) or sum(f for *_, f in self.sieve) <= 0:
                raise ValueError("sieve classes need 0 < d_low < d_high and fractions >= 0 that sum above 0")

    def _sieve_probabilities(self):
        """Per class: its chance for one granule (mass fractions over the class's mean d^3,
        diameters uniform within a class) and its E[d^3]."""
        lo = np.array([c[0] for c in self.sieve])
        hi = np.array([c[1] for c in self.sieve])
        frac = np.array([c[2] for c in self.sieve], dtype=np.float64)
        # E[d^3] for d uniform in [lo, hi]; float ** 4 per class (libm), as numpy's vectorised
        # power differs in the last bit between CPUs
        d3 = np.array([(h**4 - lo_**4) / (4 * (h - lo_)) for lo_, h in zip(lo.tolist(), hi.tolist())])
        p = frac / d3
        return lo, hi, p / p.sum(), d3

    def wall(self, bench: str, default: Material) -> Material:
        """The material of `bench`'s surfaces (its plate, slope and floor, or sheet and cylinder)."""
        return dict(self.walls).get(bench, default)

    @property
    def is_sphere(self) -> bool:
        if self.template:
            return len(self.template) == 1
        return self.aspect_ratio == 1.0 or self.spheres == 1

    @property
    def random(self) -> bool:
        """Whether a run draws its granule (a size, an orientation), so one seed is one sample."""
        return not self.is_sphere or self.size_sd > 0.0 or bool(self.sieve)

    def shape(self):
        """(centres, radii, volume, inertia / (density d^5)) at volume-equivalent diameter 1."""
        return unit_template(float(self.aspect_ratio), int(self.spheres), tuple(self.template))

    def draw_diameters(self, rng, n: int) -> np.ndarray:
        """n diameters (m): all equal without a size spread; log-normal with the granule's
        mean and relative s.d.; or by sieve class (a class by its share of the granules,
        uniform within it)."""
        if self.sieve:
            lo, hi, p, _ = self._sieve_probabilities()
            k = rng.choice(len(p), size=n, p=p)
            return lo[k] + (hi[k] - lo[k]) * rng.random(n)
        if self.size_sd == 0.0:
            return np.full(n, self.diameter)
        s2 = math.log1p(self.size_sd**2)
        # math.exp per draw, not np.exp: numpy's vectorised exp differs in the last bit between
        # CPUs (its AVX-512 and AVX2 kernels), and the same seed must give the same granules.
        return self.diameter * np.array([math.exp(x) for x in rng.normal(-0.5 * s2, math.sqrt(s2), size=n)])

    def mean_volume(self) -> float:
        """Mean volume of a granule (m^3): for log-normal diameters of mean d and relative
        s.d. s, E[d^3] = d^3 (1 + s^2)^3 (a clump is volume-equivalent to its diameter)."""
        if self.sieve:
            _, _, p, d3 = self._sieve_probabilities()
            return math.pi / 6 * float(p @ d3)
        return math.pi / 6 * self.diameter**3 * (1 + self.size_sd**2) ** 3

    def orientation(self, rng) -> np.ndarray:
        return random_quaternion(rng) if not self.is_sphere else np.array([1.0, 0.0, 0.0, 0.0])

    def bounding_radius(self, diameter: float) -> float:
        """Radius of the smallest sphere about the centre of mass holding the whole granule."""
        c, r, _, _ = self.shape()
        return float(np.max(np.linalg.norm(c, axis=1) + r)) * diameter

    def spheres_at(self, diameter: float, quaternion=(1.0, 0.0, 0.0, 0.0)):
        """(offsets from the centre of mass in the world frame, radii) at this size and turn."""
        c, r, _, _ = self.shape()
        return c @ rotation_matrix(np.asarray(quaternion, dtype=np.float64)).T * diameter, r * diameter

    def body(self, position, material_id: int, diameter: float | None = None,
             quaternion=(1.0, 0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)) -> Body:
        """One granule as a rigid body, its centre of mass at `position`."""
        from .dem import make_sphere

        d = self.diameter if diameter is None else float(diameter)
        if self.is_sphere:
            return make_sphere(position, d / 2, material_id, self.material.density, velocity=velocity)
        c, r, volume, inertia = self.shape()
        q = np.asarray(quaternion, dtype=np.float64)
        return Body(np.asarray(position, dtype=np.float64), c * d, r * d, int(material_id),
                    self.material.density * volume * d**3, self.material.density * inertia * d**5,
                    q / np.linalg.norm(q), np.asarray(velocity, dtype=np.float64), np.zeros(3))


def rigid_union(bodies: list[Body], material_id: int) -> Body:
    """Several bodies glued into one rigid body (the slip bench's board): masses add, the
    inertia tensors move to the common centre of mass (parallel axes)."""
    mass = sum(b.mass for b in bodies)
    com = sum(b.mass * np.asarray(b.position) for b in bodies) / mass
    inertia = np.zeros((3, 3))
    offsets, radii = [], []
    for b in bodies:
        R = rotation_matrix(b.quaternion)
        d = np.asarray(b.position) - com
        inertia += R @ b.inertia @ R.T + b.mass * ((d @ d) * np.eye(3) - np.outer(d, d))
        offsets.append(b.offsets @ R.T + d)
        radii.append(b.radii)
    return Body(com, np.concatenate(offsets), np.concatenate(radii), int(material_id), float(mass), inertia,
                np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))
