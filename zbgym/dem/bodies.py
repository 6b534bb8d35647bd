"""Rigid bodies: a single sphere, or a multi-sphere clump (spheres glued rigidly, possibly
overlapping). Mass, centre of mass and the full inertia tensor of the clump's union volume.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Body:
    """A rigid body made of spheres. Offsets are body-frame positions of the sphere centres
    relative to the centre of mass (set by `make_clump`); orientation a unit quaternion
    (w, x, y, z) taking body to world coordinates."""

    position: np.ndarray
    offsets: np.ndarray  # (k, 3)
    radii: np.ndarray  # (k,)
    material: int
    mass: float
    inertia: np.ndarray  # (3, 3), body frame, about the centre of mass
    quaternion: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray


def union_mass_properties(centers, radii, density, resolution=160):
    """Mass, centre of mass and inertia tensor (about the centre of mass) of a union of spheres.

    Without overlaps the sum of sphere contributions is exact. With overlaps the union is
    integrated on a regular grid (midpoint rule, `resolution` cells along the longest side),
    which keeps overlapped volume from being counted twice; the error is below 0.5 %.
    """
    c = np.atleast_2d(np.asarray(centers, dtype=np.float64))
    r = np.atleast_1d(np.asarray(radii, dtype=np.float64))
    if c.shape != (r.shape[0], 3) or np.any(r <= 0) or not np.all(np.isfinite(c)):
        raise ValueError("clump needs finite (k, 3) centres and k positive radii")
    d = c[:, None, :] - c[None, :, :]
    dist = np.sqrt((d**2).sum(-1))
    iu = np.triu_indices(len(r), 1)
    overlapping = np.any(dist[iu] < (r[:, None] + r[None, :])[iu] * (1 - 1e-12))
    if not overlapping:
        # float ** 3 per sphere (libm's pow), not numpy's vectorised power: its AVX-512 kernel
        # differs from libm in the last bit, and the same granules must weigh the same on any CPU.
        m = density * 4.0 / 3.0 * math.pi * np.array([float(x) ** 3 for x in r])
        mass = m.sum()
        com = (m[:, None] * c).sum(0) / mass
        rel = c - com
        inertia = np.zeros((3, 3))
        for mk, rk, dk in zip(m, r, rel):
            inertia += (0.4 * mk * rk**2 + mk * dk @ dk) * np.eye(3) - mk * np.outer(dk, dk)
        return float(mass), com, inertia
    lo = (c - r[:, None]).min(0)
    hi = (c + r[:, None]).max(0)
    h = (hi - lo).max() / resolution
    axes = [lo[a] + h * (np.arange(int(np.ceil((hi[a] - lo[a]) / h))) + 0.5) for a in range(3)]
    X, Y = np.meshgrid(axes[0], axes[1], indexing="ij")
    dv = h**3
    mass = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))
    for z in axes[2]:  # one slab at a time keeps memory small
        inside = np.zeros(X.shape, dtype=bool)
        for ck, rk in zip(c, r):
            inside |= (X - ck[0]) ** 2 + (Y - ck[1]) ** 2 + (z - ck[2]) ** 2 <= rk * rk
        p = np.stack([X[inside], Y[inside], np.full(inside.sum(), z)], axis=1)
        mass += density * dv * len(p)
        first += density * dv * p.sum(0)
        second += density * dv * p.T @ p
    com = first / mass
    s = second - mass * np.outer(com, com)  # second moment about the centre of mass
    inertia = np.trace(s) * np.eye(3) - s
    return float(mass), com, inertia


def make_clump(centers, radii, material, density, position=(0.0, 0.0, 0.0),
               quaternion=(1.0, 0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
               angular_velocity=(0.0, 0.0, 0.0)) -> Body:
    """A rigid clump. `centers` are given in any frame; the body frame is that frame moved to
    the centre of mass, and `position` places the centre of mass in the world."""
    mass, com, inertia = union_mass_properties(centers, radii, density)
    q = np.asarray(quaternion, dtype=np.float64)
    q = q / np.linalg.norm(q)
    return Body(np.asarray(position, dtype=np.float64),
                np.atleast_2d(np.asarray(centers, dtype=np.float64)) - com,
                np.atleast_1d(np.asarray(radii, dtype=np.float64)), int(material), mass, inertia, q,
                np.asarray(velocity, dtype=np.float64), np.asarray(angular_velocity, dtype=np.float64))


def make_sphere(position, radius, material, density, velocity=(0.0, 0.0, 0.0),
                angular_velocity=(0.0, 0.0, 0.0)) -> Body:
    return make_clump([(0.0, 0.0, 0.0)], [radius], material, density, position=position,
                      velocity=velocity, angular_velocity=angular_velocity)
