"""Particle states for ParaView: VTK XML PolyData (.vtp) files, one per frame, and a .pvd
collection that ParaView opens as a time series.

    from zbgym.vtk import record
    with record("out/vtk/repose", every=0.05):     # a frame every 0.05 s of simulated time
        repose.run(params, fidelity="paper")

Each frame holds the sphere centres as points with point data `radius` (m), `velocity`
(m/s, of the sphere's body), `body` (its body's index among the bodies the simulation was built
from, Simulation.body_id: the same granule in every frame, through removals and spatial
sorting) and `material`; apply ParaView's Glyph
filter (sphere, scale by `radius`, factor 2) to see the granules. Walls are not written.
Frames are recorded after the engine's compiled calls, so the spacing is at least `every`.
Only the first simulation started inside the block is recorded (a bench that reruns at a
smaller time step after a blow-up records the run that started first).
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .dem.simulation import observe


def write_vtp(path, positions, radius, velocity, body, material) -> None:
    n = len(positions)

    def arr(name, a, comps=1, kind="Float64"):
        text = " ".join(repr(float(v)) if kind == "Float64" else str(int(v)) for v in np.asarray(a).ravel())
        return (f'<DataArray type="{kind}" Name="{name}" NumberOfComponents="{comps}" format="ascii">'
                f"{text}</DataArray>")

    xml = ['<?xml version="1.0"?>',
           '<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">',
           "<PolyData>",
           f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="0">',
           "<Points>", arr("Points", positions, 3), "</Points>",
           '<PointData Scalars="radius" Vectors="velocity">', arr("radius", radius), arr("velocity", velocity, 3),
           arr("body", body, kind="Int64"), arr("material", material, kind="Int64"), "</PointData>",
           "<Verts>", arr("connectivity", np.arange(n), kind="Int64"), arr("offsets", np.arange(1, n + 1), kind="Int64"),
           "</Verts>", "</Piece>", "</PolyData>", "</VTKFile>"]
    Path(path).write_text("\n".join(xml) + "\n", encoding="utf-8")


def write_pvd(path, frames: list[tuple[float, str]]) -> None:
    rows = "\n".join(f'<DataSet timestep="{t!r}" group="" part="0" file={quoteattr(f)}/>' for t, f in frames)
    Path(path).write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n<Collection>\n'
                          f"{rows}\n</Collection>\n</VTKFile>\n", encoding="utf-8")


class Recorder:
    def __init__(self, folder, every: float, name: str):
        if not every > 0:
            raise ValueError(f"every must be a positive number of seconds, got {every!r}")
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.every, self.name = float(every), name
        self.frames: list[tuple[float, str]] = []
        self._sim = None
        self._next = 0.0

    def __call__(self, sim) -> None:
        if self._sim is None:
            self._sim = sim
        if sim is not self._sim or sim.time + 1e-12 < self._next:
            return
        file = f"{self.name}_{len(self.frames):05d}.vtp"
        write_vtp(self.folder / file, sim.s_pos, sim.s_radius, sim.b_vel[sim.s_body], sim.body_id[sim.s_body],
                  sim.s_material)
        self.frames.append((float(sim.time), file))
        self._next = sim.time + self.every
        write_pvd(self.folder / f"{self.name}.pvd", self.frames)  # valid after every frame


class record:
    """Context manager: record the simulation run inside it to folder/name.pvd."""

    def __init__(self, folder, every: float = 0.05, name: str = "states"):
        self.recorder = Recorder(folder, every, name)

    def __enter__(self) -> Recorder:
        self._ctx = observe(self.recorder)
        self._ctx.__enter__()
        return self.recorder

    def __exit__(self, *exc):
        self._ctx.__exit__(*exc)
        r = self.recorder
        if r._sim is not None and (not r.frames or r.frames[-1][0] < r._sim.time):
            r._next = 0.0
            r(r._sim)  # the final state, always
        return False


def write_bench_series(folder, parameters: dict, fidelity: str = "paper", seed: int = 0, every: float | None = None,
                       material=None) -> dict:
    """Run every bench once at `parameters` and record each to folder/<bench>/<bench>.pvd
    (the final check runs of a calibration). Returns {bench: pvd path}."""
    from .benches import BENCHES

    out = {}
    for name, module in BENCHES.items():
        kw = {"fidelity": fidelity} if name == "repose" else {}
        step = every if every is not None else {"drop": 0.002, "slip": 0.05, "roll": 0.01, "repose": 0.1}[name]
        with record(Path(folder) / name, every=step, name=name) as rec:
            module.run(parameters, seed=seed, material=material, **kw)
        out[name] = str(rec.folder / f"{name}.pvd")
    return out
