"""Machine geometry: STL files in and out, and the shipped example parts (a flat-bottomed hopper
with a circular orifice and its slide gate, a closed drum).

STL through numpy-stl: a maintained, small library (numpy only) that reads binary and ASCII
STL alike and writes both; the engine's Mesh then welds the facets' corners and finds the
topology itself, so no heavier mesh library is needed.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..dem.meshes import Mesh


class GeometryError(ValueError):
    """A mesh file that cannot be used, with the file and the reason in one line."""


def read_stl(path) -> np.ndarray:
    """The facets (m, 3, 3) of an STL file, binary or ASCII, in the file's units."""
    from stl import mesh as stl_mesh

    path = Path(path)
    if not path.exists():
        raise GeometryError(f"{path}: no such file")
    if path.is_dir():
        raise GeometryError(f"{path}: is a folder, not an STL file")
    try:
        data = stl_mesh.Mesh.from_file(str(path))
    except Exception as exc:  # numpy-stl raises several kinds on a bad file
        raise GeometryError(f"{path}: not a readable STL file ({type(exc).__name__}: {exc})") from None
    facets = np.asarray(data.vectors, dtype=np.float64)
    if facets.size == 0:
        raise GeometryError(f"{path}: the file holds no triangles")
    if not np.all(np.isfinite(facets)):
        raise GeometryError(f"{path}: a vertex coordinate is not a finite number")
    return facets


def write_stl(path, facets, name: str = "zbgym") -> Path:
    """Write facets (m, 3, 3) as a binary STL file."""
    from stl import Mode
    from stl import mesh as stl_mesh

    facets = np.asarray(facets, dtype=np.float64)
    data = stl_mesh.Mesh(np.zeros(len(facets), dtype=stl_mesh.Mesh.dtype), name=name)
    data.vectors[:] = facets
    data.update_normals()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data.save(str(path), mode=Mode.BINARY)
    return path


def load_mesh(path, material: int, scale: float = 1.0, closed: bool = False, **kw) -> Mesh:
    """An STL file as an engine mesh: coordinates times `scale` (0.001 for a file in mm), the
    facets' corners welded; `closed` refuses a surface that is not watertight and manifold."""
    if not (scale > 0 and math.isfinite(scale)):
        raise GeometryError(f"{path}: scale must be a positive number, got {scale!r}")
    facets = read_stl(path) * scale
    kw.setdefault("name", Path(path).stem)
    try:
        mesh = Mesh.from_facets(facets, material, **kw)
    except ValueError as exc:
        raise GeometryError(f"{path}: {exc}") from None
    if closed and not (mesh.closed and mesh.manifold):
        uses = np.bincount(mesh.edge_use)
        raise GeometryError(f"{path}: the surface must be closed, but {int(np.sum(mesh.edge_use != 2))} of its "
                            f"{len(mesh.edges)} edges are not shared by exactly two triangles (edge uses: "
                            f"{dict((k, int(v)) for k, v in enumerate(uses) if v and k != 2)})")
    return mesh


# -- the shipped example parts (metres) ------------------------------------------------------
def _ring(radius: float, n: int, z: float) -> np.ndarray:
    phi = 2 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(phi), radius * np.sin(phi), np.full(n, z)], axis=1)


def annulus_facets(r_in: float, r_out: float, z: float, n: int, rings: int = 1) -> np.ndarray:
    """A flat ring between radii r_in and r_out at height z, n segments around, `rings` rows."""
    radii = np.linspace(r_in, r_out, rings + 1)
    out = []
    for a, b in zip(radii[:-1], radii[1:]):
        inner, outer = _ring(a, n, z), _ring(b, n, z)
        for k in range(n):
            j = (k + 1) % n
            out += [(inner[k], outer[k], outer[j]), (inner[k], outer[j], inner[j])]
    return np.array(out)


def disc_facets(radius: float, z: float, n: int, center=(0.0, 0.0)) -> np.ndarray:
    rim = _ring(radius, n, z) + (center[0], center[1], 0.0)
    c = np.array([center[0], center[1], z])
    return np.array([(c, rim[k], rim[(k + 1) % n]) for k in range(n)])


def tube_facets(radius: float, z0: float, z1: float, n: int, rows: int = 1) -> np.ndarray:
    heights = np.linspace(z0, z1, rows + 1)
    out = []
    for a, b in zip(heights[:-1], heights[1:]):
        lo, hi = _ring(radius, n, a), _ring(radius, n, b)
        for k in range(n):
            j = (k + 1) % n
            out += [(lo[k], lo[j], hi[j]), (lo[k], hi[j], hi[k])]
    return np.array(out)


def hopper_facets(orifice_diameter: float, diameter: float = 0.12, height: float = 0.2, segments: int = 96,
                  rows: int = 20, rings: int = 12) -> np.ndarray:
    """A flat-bottomed cylindrical hopper (bottom at z = 0) with a central circular orifice; a
    few thousand triangles at the defaults (segments x (2 rows + 2 rings))."""
    if not 0 < orifice_diameter < diameter:
        raise ValueError(f"orifice_diameter must lie in (0, {diameter:g}) m, got {orifice_diameter!r}")
    return np.concatenate([annulus_facets(orifice_diameter / 2, diameter / 2, 0.0, segments, rings),
                           tube_facets(diameter / 2, 0.0, height, segments, rows)])


def gate_facets(diameter: float, z: float = -0.5e-3, segments: int = 48) -> np.ndarray:
    """A disc under the orifice (the slide gate that holds the fill until it is pulled)."""
    return disc_facets(diameter / 2, z, segments)


def drum_facets(diameter: float = 0.2, length: float = 0.05, segments: int = 128, rows: int = 4) -> np.ndarray:
    """A closed drum, axis along y through the origin, both end plates on."""
    tube = tube_facets(diameter / 2, -length / 2, length / 2, segments, rows)
    ends = np.concatenate([disc_facets(diameter / 2, -length / 2, segments),
                           disc_facets(diameter / 2, length / 2, segments)[:, ::-1]])
    facets = np.concatenate([tube, ends])
    # The tube was built along z: turn z into y (x, y, z) -> (x, z, -y).
    return np.stack([facets[..., 0], facets[..., 2], -facets[..., 1]], axis=-1)
