"""Machine parts with the calibrated granule in them: triangle-mesh geometry from STL files,
moving parts, fills, outlets and probes (zbgym.scene.Scene), from Python or from a scene file
(`zbgym run scene.toml`); the shipped examples are a hopper and a drum (zbgym/data/scenes)."""
from .file import SceneError, load_scene
from .geometry import GeometryError, load_mesh, read_stl, write_stl
from .probes import steady_rate
from .scene import BoxRegion, CylinderRegion, Probe, Scene, SceneResult

__all__ = ["BoxRegion", "CylinderRegion", "GeometryError", "Probe", "Scene", "SceneError", "SceneResult",
           "load_mesh", "load_scene", "read_stl", "steady_rate", "write_stl"]
