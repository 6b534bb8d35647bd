"""A scene's frames for ParaView: the granules (zbgym.vtk's point files) and each mesh where it
is at that moment (PolyData with its triangles), with one .pvd collection per kind; open
granules.pvd and meshes.pvd together and apply the Glyph filter to the granules."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..vtk import write_pvd, write_vtp


def write_mesh_vtp(path, facets: np.ndarray, mesh_id: np.ndarray) -> None:
    """Triangles (m, 3, 3) as VTK XML PolyData, cell data `mesh` (the mesh's index)."""
    n = len(facets)

    def arr(name, a, comps=1, kind="Float64"):
        text = " ".join(repr(float(v)) if kind == "Float64" else str(int(v)) for v in np.asarray(a).ravel())
        return f'<DataArray type="{kind}" Name="{name}" NumberOfComponents="{comps}" format="ascii">{text}</DataArray>'

    xml = ['<?xml version="1.0"?>', '<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">', "<PolyData>",
           f'<Piece NumberOfPoints="{3 * n}" NumberOfVerts="0" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="{n}">',
           "<Points>", arr("Points", facets.reshape(-1, 3), 3), "</Points>",
           '<CellData Scalars="mesh">', arr("mesh", mesh_id, kind="Int64"), "</CellData>",
           "<Polys>", arr("connectivity", np.arange(3 * n), kind="Int64"),
           arr("offsets", 3 * np.arange(1, n + 1), kind="Int64"), "</Polys>", "</Piece>", "</PolyData>", "</VTKFile>"]
    Path(path).write_text("\n".join(xml) + "\n", encoding="utf-8")


class FrameWriter:
    def __init__(self, folder, sim, every: float):
        if not every > 0:
            raise ValueError(f"the VTK frame interval must be > 0 s, got {every!r}")
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.every = float(every)
        self.next = 0.0
        self.frames: list[tuple[float, str]] = []
        self.mesh_frames: list[tuple[float, str]] = []
        self.moving = any(m.motion is not None for m in sim.meshes)

    def __call__(self, sim) -> None:
        if sim.time + 1e-12 < self.next:
            return
        k = len(self.frames)
        name = f"granules_{k:05d}.vtp"
        write_vtp(self.folder / name, sim.s_pos, sim.s_radius, sim.b_vel[sim.s_body], sim.body_id[sim.s_body],
                  sim.s_material)
        self.frames.append((float(sim.time), name))
        write_pvd(self.folder / "granules.pvd", self.frames)
        if sim.meshes and (self.moving or not self.mesh_frames):
            tri = sim._mesh["tri"].reshape(-1, 3, 3)
            mname = f"meshes_{k:05d}.vtp"
            write_mesh_vtp(self.folder / mname, tri, sim._mesh["tri_mesh"])
            self.mesh_frames.append((float(sim.time), mname))
            write_pvd(self.folder / "meshes.pvd", self.mesh_frames)
        self.next = sim.time + self.every
