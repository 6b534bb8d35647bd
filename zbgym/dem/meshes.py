"""Triangle-mesh walls: machine parts drawn in CAD (a hopper, a drum, a conveyor), each a rigid
surface of one material with a prescribed motion.

`Mesh` holds the triangles and their topology (welded vertices, the triangles around each edge
and each vertex), which the mesh pass (mesh_pass.py) needs to count a contact once where
triangles share an edge or a vertex. `pack_meshes` turns a list of meshes into the flat arrays
the kernel reads. Reading STL files lives outside the engine (zbgym.geometry).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .walls import MOTION_WIDTH, Motion, Rotation, Translation, _unit

# Motion codes of a mesh (walls.STATIC, TRANSLATE and ROTATE, and a vibration).
M_STATIC, M_TRANSLATE, M_ROTATE, M_VIBRATE = 0, 1, 2, 3


@dataclass
class Vibration(Motion):
    """Sinusoidal displacement amplitude * sin(2 pi frequency tau), tau the time since t_start:
    `amplitude` a 3-vector (m) along the direction of motion, `frequency` in Hz."""

    amplitude: tuple
    frequency: float

    def _pack(self, m):
        a = np.asarray(self.amplitude, dtype=np.float64)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ValueError(f"vibration amplitude must be a finite 3-vector (m), got {self.amplitude!r}")
        if not (self.frequency > 0 and math.isfinite(self.frequency)):
            raise ValueError(f"vibration frequency must be > 0 Hz, got {self.frequency!r}")
        m[0:3] = a
        m[8] = 2.0 * math.pi * self.frequency


def weld(vertices: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than `tolerance` (an STL file repeats each corner once per facet):
    returns the distinct vertices and, per input vertex, its index among them. Vertices are
    snapped to a grid of the tolerance's size, so two corners that round to one grid point
    become one; the order is that of first appearance (the same file gives the same mesh)."""
    keys = np.round(vertices / tolerance).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # renumber by first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return vertices[first[order]], rank[inverse.reshape(-1)]


@dataclass
class Mesh:
    """A rigid triangle surface: `vertices` (n, 3) in metres, `triangles` (m, 3) vertex indices,
    the wall material's id, a motion (None: fixed; Translation, Rotation or Vibration) and a
    conveyor's `surface_velocity` (m/s: the surface moves along itself at this velocity,
    projected onto each contact's tangent plane, while the geometry stays put). Granules touch
    either side. `torque_point`: where the torque on the mesh is taken (default: a rotation's
    hinge point, else the vertices' centroid); it moves with the mesh. `name` labels loads."""

    vertices: np.ndarray
    triangles: np.ndarray
    material: int
    motion: Translation | Rotation | Vibration | None = field(default=None, kw_only=True)
    surface_velocity: tuple = field(default=(0.0, 0.0, 0.0), kw_only=True)
    torque_point: tuple | None = field(default=None, kw_only=True)
    name: str = field(default="mesh", kw_only=True)

    def __post_init__(self):
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        t = np.asarray(self.triangles)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise ValueError(f"mesh {self.name!r}: vertices must be a finite (n, 3) array, got shape {v.shape}")
        if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0 or not np.issubdtype(t.dtype, np.integer):
            raise ValueError(f"mesh {self.name!r}: triangles must be a non-empty (m, 3) integer array, got {t.shape}")
        if t.min() < 0 or t.max() >= len(v):
            raise ValueError(f"mesh {self.name!r}: a triangle names vertex {int(t.max())} of 0..{len(v) - 1}")
        self.vertices, self.triangles = v, np.ascontiguousarray(t, dtype=np.int64)
        a, b, c = (v[self.triangles[:, k]] for k in range(3))
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        scale = float(np.ptp(v, axis=0).max()) or 1.0
        bad = np.flatnonzero(area2 <= 1e-12 * scale * scale)
        if len(bad):
            raise ValueError(f"mesh {self.name!r}: triangle {int(bad[0])} has zero area ({len(bad)} such triangles): "
                             f"remove degenerate facets")
        s = np.asarray(self.surface_velocity, dtype=np.float64)
        if s.shape != (3,) or not np.all(np.isfinite(s)):
            raise ValueError(f"mesh {self.name!r}: surface_velocity must be a finite 3-vector (m/s)")
        self.surface_velocity = tuple(float(x) for x in s)
        self._topology()

    @classmethod
    def from_facets(cls, facets, material: int, tolerance: float | None = None, **kw) -> "Mesh":
        """A mesh from facets (m, 3, 3), each three corners, as an STL file stores them; the corners
        welded within `tolerance` (default 1e-9 of the mesh's size)."""
        f = np.asarray(facets, dtype=np.float64)
        if f.ndim != 3 or f.shape[1:] != (3, 3):
            raise ValueError(f"facets must have shape (m, 3, 3), got {f.shape}")
        flat = f.reshape(-1, 3)
        if tolerance is None:
            tolerance = 1e-9 * (float(np.ptp(flat, axis=0).max()) or 1.0)
        vertices, index = weld(flat, tolerance)
        return cls(vertices, index.reshape(-1, 3), material, **kw)

    def _topology(self):
        """Edges (vertex pairs) with the triangles on each, and the triangles on each vertex."""
        t = self.triangles
        # Edge k of a triangle is the one opposite its corner k: (b, c), (c, a), (a, b).
        pairs = np.stack([t[:, [1, 2]], t[:, [2, 0]], t[:, [0, 1]]], axis=1).reshape(-1, 2)
        pairs = np.sort(pairs, axis=1)
        edges, inverse = np.unique(pairs, axis=0, return_inverse=True)
        self.edges = edges
        self.tri_edge = inverse.reshape(-1, 3).astype(np.int64)
        self.edge_start, self.edge_tris = _csr(self.tri_edge, len(edges))
        self.vert_start, self.vert_tris = _csr(t, len(self.vertices))
        # Degenerate: one triangle naming a vertex twice is refused by the area check above.
        self.edge_use = np.diff(self.edge_start)

    @property
    def closed(self) -> bool:
        """Every edge shared by exactly two triangles (a watertight surface)."""
        return bool(np.all(self.edge_use == 2))

    @property
    def manifold(self) -> bool:
        """No edge shared by more than two triangles."""
        return bool(np.all(self.edge_use <= 2))

    def facets(self) -> np.ndarray:
        """The triangles' corners, (m, 3, 3)."""
        return self.vertices[self.triangles]

    def area(self) -> float:
        f = self.facets()
        return float(0.5 * np.linalg.norm(np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0]), axis=1).sum())

    def reference_point(self) -> np.ndarray:
        if self.torque_point is not None:
            return np.asarray(self.torque_point, dtype=np.float64)
        if isinstance(self.motion, Rotation):
            return np.asarray(self.motion.hinge_point, dtype=np.float64)
        return self.vertices.mean(axis=0)

    def motion_code(self) -> int:
        if self.motion is None:
            return M_STATIC
        for code, kind in ((M_TRANSLATE, Translation), (M_ROTATE, Rotation), (M_VIBRATE, Vibration)):
            if isinstance(self.motion, kind):
                return code
        raise ValueError(f"mesh {self.name!r}: motion must be a Translation, Rotation or Vibration, "
                         f"got {type(self.motion).__name__}")


def _csr(items: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """For each of n ids, the rows of `items` (m, 3) that name it, in row order (CSR)."""
    rows = np.repeat(np.arange(len(items)), items.shape[1])
    ids = items.reshape(-1)
    order = np.argsort(ids, kind="stable")
    start = np.zeros(n + 1, dtype=np.int64)
    np.add.at(start, ids + 1, 1)
    return np.cumsum(start), np.ascontiguousarray(rows[order], dtype=np.int64)


def plane_mesh(center, u, v, half_u: float, half_v: float, material: int, n_triangles: int = 2, **kw) -> Mesh:
    """A flat rectangle (centre, in-plane axes u and v, half-lengths) as a grid of triangles: at
    least `n_triangles`, two per grid cell, the cells as square as the sides allow."""
    if n_triangles < 2:
        raise ValueError("a rectangle needs at least 2 triangles")
    u, v = _unit(u, "axis u"), _unit(v, "axis v")
    cells = math.ceil(n_triangles / 2)
    nu = max(1, round(math.sqrt(cells * half_u / half_v)))
    nv = max(1, math.ceil(cells / nu))
    su, sv = np.linspace(-half_u, half_u, nu + 1), np.linspace(-half_v, half_v, nv + 1)
    grid = (np.asarray(center, dtype=np.float64) + su[:, None, None] * u + sv[None, :, None] * v).reshape(-1, 3)
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return Mesh(grid, tris, material, **kw)


def cylinder_mesh(base_center, axis, radius: float, height: float, material: int, facets: int = 64,
                  rings: int = 1, caps: tuple[bool, bool] = (False, False), **kw) -> Mesh:
    """A tube of `facets` flat sides (the polygon inscribed in the circle), `rings` rows high,
    open or closed at its base and top (caps)."""
    if facets < 3 or rings < 1 or not (radius > 0 and height > 0):
        raise ValueError("a cylinder mesh needs facets >= 3, rings >= 1, radius > 0 and height > 0")
    a = _unit(axis, "cylinder axis")
    e1 = np.cross(a, (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    phi = 2 * np.pi * np.arange(facets) / facets
    ring = radius * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    base = np.asarray(base_center, dtype=np.float64)
    verts = np.concatenate([base + h * a + ring for h in np.linspace(0.0, height, rings + 1)])
    tris = []
    for r in range(rings):
        for k in range(facets):
            p, q = r * facets + k, r * facets + (k + 1) % facets
            tris += [(p, q, q + facets), (p, q + facets, p + facets)]
    for closed, h, level in ((caps[0], 0.0, 0), (caps[1], height, rings)):
        if closed:
            centre = len(verts)
            verts = np.vstack([verts, base + h * a])
            tris += [(centre, level * facets + k, level * facets + (k + 1) % facets) for k in range(facets)]
    return Mesh(verts, np.array(tris), material, **kw)


@njit(cache=True)
def triangle_plane(tri, k, plane):
    """Triangle k's unit normal and offset (n . x = offset on its plane) into plane[k]."""
    ux, uy, uz = tri[k, 3] - tri[k, 0], tri[k, 4] - tri[k, 1], tri[k, 5] - tri[k, 2]
    vx, vy, vz = tri[k, 6] - tri[k, 0], tri[k, 7] - tri[k, 1], tri[k, 8] - tri[k, 2]
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / nn, ny / nn, nz / nn
    plane[k, 0], plane[k, 1], plane[k, 2] = nx, ny, nz
    plane[k, 3] = nx * tri[k, 0] + ny * tri[k, 1] + nz * tri[k, 2]


@njit(cache=True)
def triangle_planes(tri):
    """Every triangle's plane (triangle_plane), (nt, 4)."""
    plane = np.zeros((tri.shape[0], 4))
    for k in range(tri.shape[0]):
        triangle_plane(tri, k, plane)
    return plane


def pack_meshes(meshes: list[Mesh]):
    """The kernel's mesh tables (state.Meshes, less the per-sphere arrays): triangles as corner
    rows (nt, 9) at time 0, their mesh, the distance of each corner from its opposite edge's
    line, the global edge and vertex ids of each triangle with the triangles on each, and per
    mesh its motion, material, surface velocity and torque point."""
    nm = len(meshes)
    tri0 = np.concatenate([m.facets().reshape(-1, 9) for m in meshes]) if nm else np.zeros((0, 9))
    tri_mesh = np.concatenate([np.full(len(m.triangles), k, dtype=np.int64) for k, m in enumerate(meshes)]) \
        if nm else np.zeros(0, dtype=np.int64)
    f = tri0.reshape(-1, 3, 3)
    heights = np.zeros((len(tri0), 3))
    for k in range(3):
        p, a, b = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
        heights[:, k] = np.linalg.norm(np.cross(b - a, p - a), axis=1) / np.linalg.norm(b - a, axis=1)
    plane = triangle_planes(np.ascontiguousarray(tri0))
    # Global ids: each mesh's edges and vertices after the earlier meshes'.
    tri_edge, tri_vert, edge_start, edge_tris, vert_start, vert_tris = [], [], [0], [], [0], []
    t_off = e_off = v_off = 0
    for m in meshes:
        tri_edge.append(m.tri_edge + e_off)
        tri_vert.append(m.triangles + v_off)
        edge_start.extend((m.edge_start[1:] + sum(len(x) for x in edge_tris)).tolist())
        edge_tris.append(m.edge_tris + t_off)
        vert_start.extend((m.vert_start[1:] + sum(len(x) for x in vert_tris)).tolist())
        vert_tris.append(m.vert_tris + t_off)
        t_off, e_off, v_off = t_off + len(m.triangles), e_off + len(m.edges), v_off + len(m.vertices)

    def cat(parts, shape):
        return np.ascontiguousarray(np.concatenate(parts), dtype=np.int64) if parts else np.zeros(shape, dtype=np.int64)

    motion = np.array([m.motion_code() for m in meshes], dtype=np.int64)
    mparam = np.zeros((nm, MOTION_WIDTH))
    for k, m in enumerate(meshes):
        if m.motion is None:
            mparam[k, 7] = math.inf
        else:
            mparam[k] = m.motion.pack()
    ref0 = np.array([m.reference_point() for m in meshes], dtype=np.float64).reshape(nm, 3)
    return dict(tri0=np.ascontiguousarray(tri0), tri_mesh=tri_mesh, heights=heights, plane=plane,
                tri_edge=cat(tri_edge, (0, 3)), tri_vert=cat(tri_vert, (0, 3)),
                edge_start=np.array(edge_start, dtype=np.int64), edge_tris=cat(edge_tris, (0,)),
                vert_start=np.array(vert_start, dtype=np.int64), vert_tris=cat(vert_tris, (0,)),
                motion=motion, mparam=mparam,
                material=np.array([m.material for m in meshes], dtype=np.int64),
                surface=np.array([m.surface_velocity for m in meshes], dtype=np.float64).reshape(nm, 3),
                ref0=ref0)


def mesh_speed_bounds(meshes: list[Mesh], mparam) -> np.ndarray:
    """The fastest any point of each mesh moves (m/s): |v| of a translation, |omega| times the
    farthest vertex from the hinge axis of a rotation, |A| 2 pi f of a vibration."""
    out = np.zeros(len(meshes))
    for k, m in enumerate(meshes):
        code = m.motion_code()
        if code == M_TRANSLATE:
            out[k] = float(np.linalg.norm(mparam[k, 0:3]))
        elif code == M_VIBRATE:
            out[k] = float(np.linalg.norm(mparam[k, 0:3])) * abs(mparam[k, 8])
        elif code == M_ROTATE:
            rel = m.vertices - mparam[k, 0:3]
            axial = rel @ mparam[k, 3:6]
            out[k] = abs(float(mparam[k, 8])) * float(np.sqrt(np.max(np.sum(rel * rel, axis=1) - axial * axial)))
    return out
