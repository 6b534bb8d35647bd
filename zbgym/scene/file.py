"""Scene files (TOML, format "zbgym-scene/1"): the same scene as the Python API, read with one-line
errors that name the file, the key and the accepted values, before anything runs. Paths in the
file (STL files, cards) are relative to the file. docs/scenes.md lists every key."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from ..dem import Cylinder, Material, Plane, Rotation, Translation
from ..dem.meshes import Vibration
from .geometry import GeometryError, load_mesh
from .scene import SETTLED, BoxRegion, CylinderRegion, Probe, Scene

FORMAT = "zbgym-scene/1"
TOP = {"format", "name", "card", "granule", "duration_s", "settle_s", "sample_every_s", "seed", "stiffness_scale",
       "domain_m", "materials", "mesh", "wall", "fill", "inlet", "outlet", "probe"}
MATERIAL = {"youngs_modulus_pa", "poisson_ratio", "density_kg_m3", "restitution", "static_friction", "rolling_friction"}
MESH = {"name", "file", "scale", "material", "motion", "surface_velocity_m_s", "closed"}
MOTION = {"kind", "start", "duration_s", "velocity_m_s", "hinge_point_m", "axis", "rpm", "amplitude_m", "frequency_hz"}
WALL = {"kind", "point_m", "normal", "base_center_m", "axis", "radius_m", "height_m", "material"}
REGION = {"kind", "lo_m", "hi_m", "base_m", "radius_m", "height_m"}


class SceneError(ValueError):
    """A scene file that cannot be run, said in one line."""


def _keys(where: str, table, allowed: set):
    if not isinstance(table, dict):
        raise SceneError(f"{where}: expected a table, got {type(table).__name__}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise SceneError(f"{where}: unknown key {unknown[0]!r}; known: {', '.join(sorted(allowed))}")


def _num(where: str, table: dict, key: str, low: float = -math.inf, high: float = math.inf, default=None,
         strict_low: bool = False) -> float:
    if key not in table:
        if default is None:
            raise SceneError(f"{where}: missing key {key!r}")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or v < low or v > high or (strict_low and v == low):
        bound = f"({low:g}, {high:g}]" if strict_low else f"[{low:g}, {high:g}]"
        raise SceneError(f"{where}: {key} must be a number in {bound}, got {v!r}")
    return float(v)


def _vec(where: str, table: dict, key: str, default=None) -> tuple:
    if key not in table:
        if default is None:
            raise SceneError(f"{where}: missing key {key!r}")
        return default
    v = table[key]
    if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                       and math.isfinite(x) for x in v)):
        raise SceneError(f"{where}: {key} must be three numbers [x, y, z], got {v!r}")
    return tuple(float(x) for x in v)


def _region(where: str, spec) -> BoxRegion | CylinderRegion:
    _keys(where, spec, REGION)
    kind = spec.get("kind")
    if kind == "box":
        return BoxRegion(_vec(where, spec, "lo_m"), _vec(where, spec, "hi_m"))
    if kind == "cylinder":
        return CylinderRegion(_vec(where, spec, "base_m"), _num(where, spec, "radius_m", 0, strict_low=True),
                              _num(where, spec, "height_m", 0, strict_low=True))
    raise SceneError(f"{where}: region kind must be 'box' or 'cylinder', got {kind!r}")


def _motion(where: str, spec):
    _keys(where, spec, MOTION)
    kind = spec.get("kind")
    start = spec.get("start", 0.0)
    if not (start == SETTLED or (isinstance(start, (int, float)) and not isinstance(start, bool) and start >= 0)):
        raise SceneError(f"{where}: start must be a time >= 0 s or \"{SETTLED}\", got {start!r}")
    if kind == "translation":
        m = Translation(_vec(where, spec, "velocity_m_s"))
    elif kind == "rotation":
        m = Rotation(_vec(where, spec, "hinge_point_m"), _vec(where, spec, "axis"),
                     _num(where, spec, "rpm", -1e5, 1e5) * 2 * math.pi / 60)
    elif kind == "vibration":
        m = Vibration(_vec(where, spec, "amplitude_m"), _num(where, spec, "frequency_hz", 0, 1e5, strict_low=True))
    else:
        raise SceneError(f"{where}: motion kind must be translation, rotation or vibration, got {kind!r}")
    run_for = None if "duration_s" not in spec else _num(where, spec, "duration_s", 0, 600, strict_low=True)
    return m, start, run_for


def load_scene(path) -> Scene:
    """A Scene from a scene file."""
    path = Path(path)
    if not path.exists():
        raise SceneError(f"{path}: no such file")
    if path.is_dir():
        raise SceneError(f"{path}: is a folder, not a scene file")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: not a TOML file ({exc})") from None
    where = str(path)
    _keys(where, doc, TOP)
    if doc.get("format") != FORMAT:
        raise SceneError(f"{where}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    base = path.parent

    def rel(p):
        return None if p is None else str(base / p)

    try:
        scene = Scene(card=rel(doc.get("card")), granule=rel(doc.get("granule")),
                      duration=_num(where, doc, "duration_s", 0, 600, strict_low=True),
                      settle=_num(where, doc, "settle_s", 0, 600, default=0.0),
                      sample_every=_num(where, doc, "sample_every_s", 0, 10, default=0.01, strict_low=True),
                      seed=int(_num(where, doc, "seed", 0, 2**31 - 1, default=0)),
                      stiffness_scale=_num(where, doc, "stiffness_scale", 0, 1, default=1.0, strict_low=True),
                      domain=_domain(where, doc))
    except SceneError:
        raise
    except (ValueError, OSError) as exc:
        raise SceneError(f"{where}: {exc}") from None
    for name, spec in (doc.get("materials") or {}).items():
        w = f"{where}: [materials.{name}]"
        _keys(w, spec, MATERIAL)
        try:
            scene.add_material(name, Material(name, _num(w, spec, "youngs_modulus_pa", 0, strict_low=True),
                                              _num(w, spec, "poisson_ratio", -1, 0.5, strict_low=True),
                                              _num(w, spec, "density_kg_m3", 0, strict_low=True)),
                               _num(w, spec, "restitution", 0, 1, strict_low=True),
                               _num(w, spec, "static_friction", 0, 10), _num(w, spec, "rolling_friction", 0, 10))
        except ValueError as exc:
            raise SceneError(f"{w}: {exc}") from None
    for k, spec in enumerate(doc.get("mesh", [])):
        w = f"{where}: [[mesh]] {k + 1}"
        _keys(w, spec, MESH)
        if "file" not in spec:
            raise SceneError(f"{w}: missing key 'file'")
        motion, start, run_for = _motion(f"{w} motion", spec["motion"]) if "motion" in spec else (None, None, None)
        try:
            mesh = load_mesh(base / spec["file"], 0, scale=_num(w, spec, "scale", 0, 1e3, default=1.0, strict_low=True),
                             closed=bool(spec.get("closed", False)), motion=motion,
                             surface_velocity=_vec(w, spec, "surface_velocity_m_s", (0.0, 0.0, 0.0)),
                             name=str(spec.get("name", Path(spec["file"]).stem)))
            scene.add_mesh(mesh, spec.get("material", "wall"), start, run_for)
        except GeometryError as exc:
            raise SceneError(f"{w}: {exc}") from None
        except ValueError as exc:
            raise SceneError(f"{w}: {exc}") from None
    for k, spec in enumerate(doc.get("wall", [])):
        w = f"{where}: [[wall]] {k + 1}"
        _keys(w, spec, WALL)
        kind = spec.get("kind")
        try:
            if kind == "plane":
                wall = Plane(_vec(w, spec, "point_m"), _vec(w, spec, "normal"), 0)
            elif kind == "cylinder":
                wall = Cylinder(_vec(w, spec, "base_center_m"), _vec(w, spec, "axis"),
                                _num(w, spec, "radius_m", 0, strict_low=True), _num(w, spec, "height_m", 0, strict_low=True), 0)
            else:
                raise SceneError(f"{w}: kind must be 'plane' or 'cylinder', got {kind!r}")
            scene.add_wall(wall, spec.get("material", "wall"))
        except SceneError:
            raise
        except ValueError as exc:
            raise SceneError(f"{w}: {exc}") from None
    for k, spec in enumerate(doc.get("fill", [])):
        w = f"{where}: [[fill]] {k + 1}"
        _keys(w, spec, {"region", "count", "mass_kg"})
        if "region" not in spec:
            raise SceneError(f"{w}: missing key 'region'")
        count = spec.get("count")
        if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 1):
            raise SceneError(f"{w}: count must be a whole number >= 1, got {count!r}")
        try:
            scene.fill(_region(f"{w} region", spec["region"]), count=count,
                       mass=None if "mass_kg" not in spec else _num(w, spec, "mass_kg", 0, strict_low=True))
        except ValueError as exc:
            raise SceneError(f"{w}: {exc}") from None
    for k, spec in enumerate(doc.get("inlet", [])):
        w = f"{where}: [[inlet]] {k + 1}"
        _keys(w, spec, {"region", "mass_rate_kg_s", "start_s", "stop_s", "velocity_m_s"})
        if "region" not in spec:
            raise SceneError(f"{w}: missing key 'region'")
        region = _region(f"{w} region", spec["region"])
        try:
            scene.inlet(region, _num(w, spec, "mass_rate_kg_s", 0, 1e3, strict_low=True),
                        _num(w, spec, "start_s", 0, 600, default=0.0), _num(w, spec, "stop_s", 0, 1e6, default=1e6),
                        _vec(w, spec, "velocity_m_s", (0.0, 0.0, 0.0)))
        except ValueError as exc:
            raise SceneError(f"{w}: {exc}") from None
    for k, spec in enumerate(doc.get("outlet", [])):
        w = f"{where}: [[outlet]] {k + 1}"
        _keys(w, spec, {"kind", "z_m"})
        if spec.get("kind") != "below":
            raise SceneError(f"{w}: kind must be 'below' (granules whose centre falls below z_m leave)")
        scene.outlet_below(_num(w, spec, "z_m"))
    for k, spec in enumerate(doc.get("probe", [])):
        w = f"{where}: [[probe]] {k + 1}"
        _keys(w, spec, {"name", "kind", "point_m", "normal", "region", "mesh"})
        kind = spec.get("kind")
        try:
            scene.probe(Probe(str(spec.get("name", f"probe{k + 1}")), kind,
                              _vec(w, spec, "point_m", (0.0, 0.0, 0.0)), _vec(w, spec, "normal", (0.0, 0.0, -1.0)),
                              _region(f"{w} region", spec["region"]) if kind == "mass" else None,
                              str(spec.get("mesh", ""))))
        except SceneError:
            raise
        except ValueError as exc:
            raise SceneError(f"{w}: {exc}") from None
    if not scene.fills and not scene.inlets:
        raise SceneError(f"{where}: the scene has no granules: add a [[fill]] or an [[inlet]]")
    return scene


def _domain(where, doc):
    if "domain_m" not in doc:
        return None
    d = doc["domain_m"]
    ok = isinstance(d, list) and len(d) == 2 and all(isinstance(r, list) and len(r) == 3 for r in d)
    if not ok or not all(d[1][a] > d[0][a] for a in range(3)):
        raise SceneError(f"{where}: domain_m must be [[xlo, ylo, zlo], [xhi, yhi, zhi]] with lo < hi, got {d!r}")
    return tuple(map(tuple, d))
