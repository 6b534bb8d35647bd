"""Walls: infinite plane, finite rectangle, finite cylinder (inner surface), each with a
material and a prescribed motion (translation, or rotation about a hinge axis).

Python classes describe a wall; `pack_walls` turns them into the flat arrays the kernels
read. The numba functions give a wall's pose at time t and the closest point of its
surface to a sphere centre, from which the contact normal and overlap follow.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numba import njit

PLANE = 0
RECTANGLE = 1
CYLINDER = 2

STATIC = 0
TRANSLATE = 1
ROTATE = 2

GEOM_WIDTH = 12
MOTION_WIDTH = 10


def _unit(v, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if v.shape != (3,) or not math.isfinite(n) or n == 0.0:
        raise ValueError(f"{what} must be a finite, non-zero 3-vector, got {v!r}")
    return v / n


@dataclass
class Motion:
    """When a wall moves: between t_start and t_end (s), given by name."""

    t_start: float = field(default=0.0, kw_only=True)
    t_end: float = field(default=math.inf, kw_only=True)

    def pack(self) -> np.ndarray:
        m = np.zeros(MOTION_WIDTH)
        m[6], m[7] = self.t_start, self.t_end
        self._pack(m)
        return m


@dataclass
class Translation(Motion):
    """Move at `velocity` (m/s)."""

    velocity: tuple

    def _pack(self, m):
        m[0:3] = np.asarray(self.velocity, dtype=np.float64)


@dataclass
class Rotation(Motion):
    """Turn about the axis through `hinge_point` along `axis` at `angular_velocity` (rad/s,
    right-handed about `axis`)."""

    hinge_point: tuple
    axis: tuple
    angular_velocity: float

    def _pack(self, m):
        m[0:3] = np.asarray(self.hinge_point, dtype=np.float64)
        m[3:6] = _unit(self.axis, "rotation axis")
        m[8] = self.angular_velocity


@dataclass
class Wall:
    """What every wall has besides its geometry: its motion (None: static), given by name, and
    its kind (the kernel's code), which each kind of wall names once: `class Plane(Wall, kind=PLANE)`."""

    motion: Translation | Rotation | None = field(default=None, kw_only=True)
    kind: ClassVar[int]

    def __init_subclass__(cls, kind: int, **kw):
        super().__init_subclass__(**kw)
        cls.kind = kind


@dataclass
class Plane(Wall, kind=PLANE):
    """Infinite plane through `point`; granules live on the side `normal` points to."""

    point: tuple
    normal: tuple
    material: int

    def pack(self) -> np.ndarray:
        g = np.zeros(GEOM_WIDTH)
        g[0:3] = self.point
        g[3:6] = _unit(self.normal, "plane normal")
        return g


@dataclass
class Rectangle(Wall, kind=RECTANGLE):
    """Finite, two-sided rectangle: centre, in-plane unit axes u and v, half-lengths along them.
    Contacts with its face, edges and corners are all handled (closest point)."""

    center: tuple
    u: tuple
    v: tuple
    half_u: float
    half_v: float
    material: int

    def pack(self) -> np.ndarray:
        u = _unit(self.u, "rectangle axis u")
        v = _unit(self.v, "rectangle axis v")
        if abs(float(u @ v)) > 1e-9:
            raise ValueError("rectangle axes u and v must be perpendicular")
        if not (self.half_u > 0 and self.half_v > 0):
            raise ValueError("rectangle half-lengths must be > 0")
        g = np.zeros(GEOM_WIDTH)
        g[0:3] = self.center
        g[3:6] = u
        g[6:9] = v
        g[9], g[10] = self.half_u, self.half_v
        return g


@dataclass
class Cylinder(Wall, kind=CYLINDER):
    """Thin-walled tube: base centre, unit axis, radius, height. Granules touch its inner
    surface and its rims (closest point on the finite tube)."""

    base_center: tuple
    axis: tuple
    radius: float
    height: float
    material: int

    def pack(self) -> np.ndarray:
        if not (self.radius > 0 and self.height > 0):
            raise ValueError("cylinder radius and height must be > 0")
        g = np.zeros(GEOM_WIDTH)
        g[0:3] = self.base_center
        g[3:6] = _unit(self.axis, "cylinder axis")
        g[6], g[7] = self.radius, self.height
        return g


def pack_walls(walls):
    """Flat arrays (type, geometry, motion type, motion parameters, material) for the kernels."""
    n = len(walls)
    w_type = np.zeros(n, dtype=np.int64)
    w_geom = np.zeros((n, GEOM_WIDTH))
    w_motion = np.zeros(n, dtype=np.int64)
    w_mparam = np.zeros((n, MOTION_WIDTH))
    w_material = np.zeros(n, dtype=np.int64)
    for k, w in enumerate(walls):
        w_type[k] = w.kind
        w_geom[k] = w.pack()
        w_material[k] = w.material
        if w.motion is None:
            w_motion[k] = STATIC
            w_mparam[k, 7] = math.inf
        else:
            w_motion[k] = TRANSLATE if isinstance(w.motion, Translation) else ROTATE
            w_mparam[k] = w.motion.pack()
    return w_type, w_geom, w_motion, w_mparam, w_material


@njit(cache=True, inline="always")
def _rotate(x, y, z, ax, ay, az, c, s):
    """Rodrigues' rotation of (x, y, z) about the unit axis a by the angle with cos c, sin s."""
    d = ax * x + ay * y + az * z
    cx = ay * z - az * y
    cy = az * x - ax * z
    cz = ax * y - ay * x
    return (x * c + cx * s + ax * d * (1.0 - c),
            y * c + cy * s + ay * d * (1.0 - c),
            z * c + cz * s + az * d * (1.0 - c))


def speed_bounds(w_motion, w_mparam, lo, hi) -> np.ndarray:
    """The fastest any point of each wall inside the domain (lo, hi) moves, m/s: |v| for a
    translation, |omega| times the farthest domain corner from the hinge axis for a
    rotation, 0 for a static wall (the near-wall lists use it to know when to rebuild)."""
    out = np.zeros(len(w_motion))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    for k, mt in enumerate(w_motion):
        if mt == TRANSLATE:
            out[k] = float(np.linalg.norm(w_mparam[k, 0:3]))
        elif mt == ROTATE:
            rel = corners - w_mparam[k, 0:3]
            axial = rel @ w_mparam[k, 3:6]
            lever = float(np.sqrt(np.max(np.sum(rel * rel, axis=1) - axial * axial)))
            out[k] = abs(float(w_mparam[k, 8])) * lever
    return out


@njit(cache=True, inline="always")
def wall_travel(t, k, w_motion, w_mparam):
    """Time wall k has moved so far at time t (a start time of +inf means "not started yet")."""
    if w_motion[k] == STATIC:
        return 0.0
    t0 = w_mparam[k, 6]
    return 0.0 if t <= t0 else min(t, w_mparam[k, 7]) - t0


@njit(cache=True)
def update_wall_poses(t, w_type, w_geom0, w_motion, w_mparam, w_now):
    """Write each wall's geometry at time t into w_now (same layout as w_geom0)."""
    for k in range(w_type.shape[0]):
        for q in range(GEOM_WIDTH):
            w_now[k, q] = w_geom0[k, q]
        mt = w_motion[k]
        if mt == STATIC:
            continue
        tau = wall_travel(t, k, w_motion, w_mparam)
        if mt == TRANSLATE:
            for q in range(3):
                w_now[k, q] += w_mparam[k, q] * tau
        else:
            ang = w_mparam[k, 8] * tau
            c = math.cos(ang)
            s = math.sin(ang)
            ax, ay, az = w_mparam[k, 3], w_mparam[k, 4], w_mparam[k, 5]
            px, py, pz = w_mparam[k, 0], w_mparam[k, 1], w_mparam[k, 2]
            x, y, z = _rotate(w_geom0[k, 0] - px, w_geom0[k, 1] - py, w_geom0[k, 2] - pz,
                              ax, ay, az, c, s)
            w_now[k, 0], w_now[k, 1], w_now[k, 2] = x + px, y + py, z + pz
            # Direction vectors: the plane normal, the rectangle axes, the cylinder axis.
            nvec = 2 if w_type[k] == RECTANGLE else 1
            for v in range(nvec):
                o = 3 + 3 * v
                x, y, z = _rotate(w_geom0[k, o], w_geom0[k, o + 1], w_geom0[k, o + 2],
                                  ax, ay, az, c, s)
                w_now[k, o], w_now[k, o + 1], w_now[k, o + 2] = x, y, z


@njit(cache=True, inline="always")
def wall_point_velocity(t, k, w_motion, w_mparam, x, y, z):
    """Velocity and angular velocity of wall k's material at point (x, y, z) at time t."""
    mt = w_motion[k]
    if mt == STATIC or t < w_mparam[k, 6] or t >= w_mparam[k, 7]:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if mt == TRANSLATE:
        return w_mparam[k, 0], w_mparam[k, 1], w_mparam[k, 2], 0.0, 0.0, 0.0
    om = w_mparam[k, 8]
    wx, wy, wz = om * w_mparam[k, 3], om * w_mparam[k, 4], om * w_mparam[k, 5]
    rx, ry, rz = x - w_mparam[k, 0], y - w_mparam[k, 1], z - w_mparam[k, 2]
    return wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx, wx, wy, wz


@njit(cache=True, inline="always")
def wall_closest_point(k, w_type, w_now, x, y, z):
    """Closest point of wall k's surface to (x, y, z), and a fallback normal for when the
    centre lies on the surface itself (distance zero)."""
    g = w_now
    typ = w_type[k]
    if typ == PLANE:
        nx, ny, nz = g[k, 3], g[k, 4], g[k, 5]
        d = (x - g[k, 0]) * nx + (y - g[k, 1]) * ny + (z - g[k, 2]) * nz
        return x - d * nx, y - d * ny, z - d * nz, nx, ny, nz
    if typ == RECTANGLE:
        rx, ry, rz = x - g[k, 0], y - g[k, 1], z - g[k, 2]
        ux, uy, uz = g[k, 3], g[k, 4], g[k, 5]
        vx, vy, vz = g[k, 6], g[k, 7], g[k, 8]
        cu = min(max(rx * ux + ry * uy + rz * uz, -g[k, 9]), g[k, 9])
        cv = min(max(rx * vx + ry * vy + rz * vz, -g[k, 10]), g[k, 10])
        nx = uy * vz - uz * vy
        ny = uz * vx - ux * vz
        nz = ux * vy - uy * vx
        return (g[k, 0] + cu * ux + cv * vx, g[k, 1] + cu * uy + cv * vy,
                g[k, 2] + cu * uz + cv * vz, nx, ny, nz)
    # CYLINDER
    ax, ay, az = g[k, 3], g[k, 4], g[k, 5]
    rx, ry, rz = x - g[k, 0], y - g[k, 1], z - g[k, 2]
    h = rx * ax + ry * ay + rz * az
    px, py, pz = rx - h * ax, ry - h * ay, rz - h * az
    rho = math.sqrt(px * px + py * py + pz * pz)
    if rho > 0.0:
        ex, ey, ez = px / rho, py / rho, pz / rho
    else:
        # On the axis every rim point is equally far; pick one deterministically.
        ex, ey, ez = (1.0, 0.0, 0.0) if abs(ax) < 0.9 else (0.0, 1.0, 0.0)
        dd = ex * ax + ey * ay + ez * az
        ex, ey, ez = ex - dd * ax, ey - dd * ay, ez - dd * az
        nrm = math.sqrt(ex * ex + ey * ey + ez * ez)
        ex, ey, ez = ex / nrm, ey / nrm, ez / nrm
    hc = min(max(h, 0.0), g[k, 7])
    rad = g[k, 6]
    return (g[k, 0] + hc * ax + rad * ex, g[k, 1] + hc * ay + rad * ey,
            g[k, 2] + hc * az + rad * ez, -ex, -ey, -ez)


@njit(cache=True)  # a compiled call: an IR-inlined one reference-counts the wall arrays
def wall_distance(k, w_type, w_now, x, y, z):
    """Distance from (x, y, z) to wall k's surface and the unit normal towards the point. A
    plane is one-sided: a centre behind it has a negative distance (a deep overlap, not a
    contact from the other side)."""
    cpx, cpy, cpz, nx, ny, nz = wall_closest_point(k, w_type, w_now, x, y, z)
    if w_type[k] == PLANE:
        return (x - cpx) * nx + (y - cpy) * ny + (z - cpz) * nz, nx, ny, nz
    ex, ey, ez = x - cpx, y - cpy, z - cpz
    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
    if dist > 0.0:
        nx, ny, nz = ex / dist, ey / dist, ez / dist
    return dist, nx, ny, nz
