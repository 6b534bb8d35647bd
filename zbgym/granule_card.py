"""The granule card: your own granule in one file (JSON or TOML, one schema), for every bench,
synth, diagnose, calibrate and the environments (`--granule FILE`, `granule=`).

    format = "zbgym-granule/1"
    name = "maize kernel (dent, 14 % moisture)"

    [material]                    # the granule's solid
    youngs_modulus_pa = 3.0e8
    poisson_ratio = 0.4
    density_kg_m3 = 1197

    [size]                        # one of: a mean (and s.d.), or sieve fractions
    diameter_mm = 8.0             # volume-equivalent diameter
    sd_mm = 0.6                   # optional: log-normal spread
    # sieve = [[6.3, 8.0, 0.4], [8.0, 10.0, 0.6]]    # [d_low_mm, d_high_mm, mass fraction]

    [shape]                       # one of the kinds below
    kind = "sphere"
    # kind = "line"; aspect_ratio = 1.4; spheres = 3          equal spheres on a line
    # kind = "measured"; length_mm = 11.9; width_mm = 8.2; thickness_mm = 4.4
    # kind = "spheres"; centres_mm = [[0, 0, 0], [2, 0, 0]]; radii_mm = [2.5, 2.0]
    # kind = "mesh"; file = "kernel.stl"; unit_mm = 1.0; spheres = 8     a scanned surface, filled

    adhesion_j_m2 = 0.0           # optional: JKR work of adhesion (needs the cohesion law)

    [walls.drop]                  # optional, per bench: drop, slip, roll, repose (WALL_SURFACES)
    name = "steel"                # the bench's surfaces of this material instead of the study's silicone
    youngs_modulus_pa = 2.0e11
    poisson_ratio = 0.3
    density_kg_m3 = 7850

A `measured` shape is a template fitted to a caliper's length, width and thickness: a line of
MEASURED_SPHERES spheres along the length whose radii follow the ellipse of the length and the
mean of width and thickness (a sphere's cross-section is round: width and thickness enter as
their geometric mean, sqrt(W T)), spaced so the template's length is the measured one.
`fit_report` gives the template's length, width, thickness and volume against the measured
and the ellipsoid's. A `spheres` template is the card's own centres and radii; its size is
its volume-equivalent diameter unless `[size]` gives one. A `mesh` shape is a closed STL or OBJ
surface (its path relative to the card; `unit_mm` millimetres per file unit) filled with
`spheres` spheres (zbgym.shape_fill); its size is the mesh's volume-equivalent diameter unless
`[size]` gives one, and `shape_report` gives the template's volume and inertia errors.

A bench whose surfaces the card does not name keeps the study's silicone. A surface's material
changes the elastic contact (Hertz's effective modulus); the granule-wall coefficients (e_pw,
mu_s_pw, mu_r_pw) stay the card's one set, as each test measures them on its own surface.

    zbgym init DIR                      # writes DIR/granule.toml (this schema) and a measurement template
    zbgym bench drop --granule granule.toml
"""
from __future__ import annotations

import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from .dem import Material
from .dem.bodies import union_mass_properties
from .granule import RANGES, WALL_SURFACES, Granule

FORMAT = "zbgym-granule/1"
KINDS = ("sphere", "line", "measured", "spheres", "mesh")
MEASURED_SPHERES = 5
MATERIAL_RANGES = {"youngs_modulus_pa": (1e3, 1e12), "poisson_ratio": (0.0, 0.5), "density_kg_m3": (10.0, 2e4)}
SECTIONS = {"format", "name", "material", "size", "shape", "adhesion_j_m2", "walls", "note"}
EXACT = ("diameter_m", "relative_sd", "sieve_m")  # [size] as zbgym writes it (to_dict)


class GranuleCardError(ValueError):
    """A granule card that does not follow the schema; the message names the field."""


def _number(d: dict, key: str, where: str, lo: float, hi: float, unit: str = "") -> float:
    if key not in d:
        raise GranuleCardError(f"{where}: {key} is missing")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise GranuleCardError(f"{where}: {key} = {v!r} must be a number in [{lo:g}, {hi:g}] {unit}".rstrip())
    return float(v)


def _known(d: dict, keys: set, where: str):
    for k in d:
        if k not in keys:
            raise GranuleCardError(f"{where}: unknown field {k!r}; fields: {', '.join(sorted(keys))}")


def measured_template(length: float, width: float, thickness: float, k: int = MEASURED_SPHERES) -> np.ndarray:
    """((x, y, z, r), ...) of k spheres along x fitted to length, width and thickness (any
    unit): radii on the ellipse of semi-axes L/2 and sqrt(W T)/2, the end spheres' outer faces
    at +-L/2."""
    a, b = length / 2, math.sqrt(width * thickness) / 2
    if a <= b * (1 + 1e-9):
        return np.array([[0.0, 0.0, 0.0, (length * width * thickness) ** (1 / 3) / 2]])
    # Centres at fractions of the span c of the ellipse; each radius is the ellipse's
    # half-height there; c is set so that c + r_end = a (the template's length is L).
    u = np.linspace(-1.0, 1.0, k)

    def end_gap(c):
        r_end = b * math.sqrt(max(0.0, 1 - (c / a) ** 2))
        return c + r_end - a

    lo, hi = 0.0, a
    for _ in range(100):  # bisection: end_gap rises with c from -(a - b) to 0
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if end_gap(mid) < 0 else (lo, mid)
    c = (lo + hi) / 2
    x = u * c
    r = b * np.sqrt(np.clip(1 - (x / a) ** 2, 0.0, None))
    return np.column_stack([x, np.zeros(k), np.zeros(k), r])


def fit_report(template: np.ndarray, length: float, width: float, thickness: float) -> dict:
    """The template's extents and volume against the measured (any one unit)."""
    c, r = template[:, :3], template[:, 3]
    ext = [float((c[:, i] + r).max() - (c[:, i] - r).min()) for i in range(3)]
    volume, _, _ = union_mass_properties(c, r, 1.0)
    ellipsoid = math.pi / 6 * length * width * thickness
    return {"length": ext[0], "width": ext[1], "thickness": ext[2], "measured": [length, width, thickness],
            "volume": float(volume), "ellipsoid_volume": ellipsoid,
            "volume_error": float(volume / ellipsoid - 1), "spheres": len(r)}


def from_dict(d: dict, where: str = "granule card", base=None) -> Granule:
    """The Granule a card describes (`base`: the folder a mesh file's path is relative to, the
    card's own). Raises GranuleCardError naming the field."""
    if not isinstance(d, dict):
        raise GranuleCardError(f"{where}: expected a table of fields, got {type(d).__name__}")
    _known(d, SECTIONS, where)
    if d.get("format", FORMAT) != FORMAT:
        raise GranuleCardError(f"{where}: format {d['format']!r} is not {FORMAT!r}")
    material = _material(d, where)
    walls = _walls(d.get("walls", {}), where)
    line, template, own_d = _shape(d.get("shape", {"kind": "sphere"}), where, base)
    diameter, size_sd, sieve = _size(d.get("size", {}), material, own_d, where)
    adhesion = (_number(d, "adhesion_j_m2", where, *RANGES["work_of_adhesion"][:2], "J/m^2")
                if "adhesion_j_m2" in d else 0.0)
    try:
        return Granule(material, diameter, size_sd=size_sd, work_of_adhesion=adhesion, template=template,
                       sieve=sieve, walls=walls, **line)
    except ValueError as err:
        raise GranuleCardError(f"{where}: {err}") from None


def _material(d: dict, where: str) -> Material:
    return _solid(d.get("material"), f"{where}, [material]", str(d.get("name", "granule")))


def _solid(m, where: str, name: str) -> Material:
    """A Material from a table of youngs_modulus_pa, poisson_ratio, density_kg_m3 (and a name)."""
    if not isinstance(m, dict):
        raise GranuleCardError(f"{where} is missing (youngs_modulus_pa, poisson_ratio, density_kg_m3)")
    _known(m, set(MATERIAL_RANGES) | {"name"}, where)
    vals = {k: _number(m, k, where, *MATERIAL_RANGES[k]) for k in MATERIAL_RANGES}
    return Material(str(m.get("name", name)), youngs_modulus=vals["youngs_modulus_pa"],
                    poisson_ratio=vals["poisson_ratio"], density=vals["density_kg_m3"])


def _walls(walls, where: str) -> tuple:
    """((bench, Material), ...) of a card's [walls.BENCH] tables, in WALL_SURFACES' order."""
    if not isinstance(walls, dict):
        raise GranuleCardError(f"{where}: [walls] must hold a table per bench ({', '.join(WALL_SURFACES)})")
    for bench in walls:
        if bench not in WALL_SURFACES:
            raise GranuleCardError(f"{where}: [walls.{bench}]: not a bench; benches: {', '.join(WALL_SURFACES)}")
    return tuple((b, _solid(walls[b], f"{where}, [walls.{b}]", f"{b} surface")) for b in WALL_SURFACES if b in walls)


def _shape(shape, where: str, base=None) -> tuple[dict, tuple, float | None]:
    """(a line clump's fields, a template's spheres, the shape's own equivalent diameter in m)."""
    if not isinstance(shape, dict):
        raise GranuleCardError(f"{where}: [shape] must be a table with a kind ({', '.join(KINDS)})")
    kind = shape.get("kind", "sphere")
    sw = f"{where}, [shape]"
    if kind not in KINDS:
        raise GranuleCardError(f"{sw}: kind {kind!r} is not one of {', '.join(KINDS)}")
    fields = {"sphere": set(), "line": {"aspect_ratio", "spheres"},
              "measured": {"length_mm", "width_mm", "thickness_mm", "spheres"},
              "spheres": {"centres_mm", "radii_mm"}, "mesh": {"file", "unit_mm", "spheres", "resolution"}}[kind]
    _known(shape, fields | {"kind"}, sw)
    if kind == "line":
        return ({"aspect_ratio": _number(shape, "aspect_ratio", sw, *RANGES["aspect_ratio"][:2]),
                 "spheres": int(_number(shape, "spheres", sw, 2, RANGES["spheres"][1]))}, (), None)
    if kind == "measured":
        L, W, T = (_number(shape, k, sw, 0.1, 100.0, "mm") for k in ("length_mm", "width_mm", "thickness_mm"))
        if not L >= W >= T:
            raise GranuleCardError(f"{sw}: expected length >= width >= thickness, got {L:g}, {W:g}, {T:g} mm")
        k = int(_number(shape, "spheres", sw, 3, 9)) if "spheres" in shape else MEASURED_SPHERES
        t = measured_template(L, W, T, k)
        return {}, tuple(map(tuple, t.tolist())), (L * W * T) ** (1 / 3) * 1e-3  # the caliper's equivalent
    if kind == "mesh":
        template, report = _mesh_shape(shape, sw, base)
        return {}, template, report["equivalent_diameter"] * 1e-3
    if kind == "spheres":
        try:
            c = np.array(shape.get("centres_mm"), dtype=np.float64).reshape(-1, 3)
            r = np.array(shape.get("radii_mm"), dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise GranuleCardError(f"{sw}: centres_mm must be [[x, y, z], ...] and radii_mm [r, ...] in mm") from None
        if len(c) != len(r) or not 1 <= len(r) <= 64 or not np.all(np.isfinite(c)) or not np.all(r > 0):
            raise GranuleCardError(f"{sw}: {len(c)} centres and {len(r)} radii: give 1-64 spheres, each with a "
                                   "centre and a radius > 0")
        volume, _, _ = union_mass_properties(c, r, 1.0)
        return {}, tuple(map(tuple, np.column_stack([c, r]).tolist())), (6 * volume / math.pi) ** (1 / 3) * 1e-3
    return {}, (), None


def _mesh_shape(shape: dict, sw: str, base) -> tuple[tuple, dict]:
    """The template (in mm) of a card's mesh shape and its fit report (shape_fill.fill)."""
    if not isinstance(shape.get("file"), str):
        raise GranuleCardError(f"{sw}: kind mesh needs file = \"PATH.stl\" (or .obj), relative to the card")
    path = Path(shape["file"])
    if not path.is_absolute() and base is not None:
        path = Path(base) / path
    unit = _number(shape, "unit_mm", sw, 1e-6, 1e6, "mm per file unit") if "unit_mm" in shape else 1.0
    from .shape_fill import DEFAULT_RESOLUTION, DEFAULT_SPHERES, RESOLUTIONS, SPHERES

    k = int(_number(shape, "spheres", sw, *SPHERES)) if "spheres" in shape else DEFAULT_SPHERES
    res = int(_number(shape, "resolution", sw, *RESOLUTIONS)) if "resolution" in shape else DEFAULT_RESOLUTION
    try:
        stamp = path.stat().st_mtime_ns if path.is_file() else None
        return _filled(str(path.resolve()), stamp, unit, k, res)
    except ValueError as err:  # shape_fill.ShapeError: the file named, the problem said
        raise GranuleCardError(f"{sw}: {err}") from None


@lru_cache(maxsize=16)
def _filled(path: str, stamp, unit: float, spheres: int, resolution: int) -> tuple[tuple, dict]:
    """A mesh file's template in mm, once per file version and settings (filling takes seconds)."""
    from .shape_fill import fill, read_surface

    template, report = fill(read_surface(path) * unit, spheres, resolution, name=path)
    return template, report


def shape_report(source) -> dict | None:
    """How well a card's template stands for the shape it was made from: a `measured` shape's
    extents and volume against the caliper's (fit_report), a `mesh` shape's volume and inertia
    errors against the mesh (zbgym.shape_fill); None for the other kinds."""
    fields = source if isinstance(source, dict) else read(source)
    shape = fields.get("shape") or {}
    base = None if isinstance(source, dict) else Path(source).parent
    where = "granule card" if isinstance(source, dict) else str(source)
    from_dict(fields, where, base)  # the card's own refusals first
    if shape.get("kind") == "mesh":
        return _mesh_shape(shape, f"{where}, [shape]", base)[1]
    if shape.get("kind") == "measured":
        L, W, T = (float(shape[k]) for k in ("length_mm", "width_mm", "thickness_mm"))
        return fit_report(measured_template(L, W, T, int(shape.get("spheres", MEASURED_SPHERES))), L, W, T)
    return None


def _size(size, material: Material, own_d: float | None, where: str) -> tuple[float, float, tuple]:
    """(mean volume-equivalent diameter in m, relative s.d., sieve classes in m)."""
    sz = f"{where}, [size]"
    if not isinstance(size, dict):
        raise GranuleCardError(f"{where}: [size] must be a table (diameter_mm, sd_mm or sieve)")
    _known(size, {"diameter_mm", "sd_mm", "sieve", *EXACT}, sz)
    lo, hi = RANGES["diameter"][0] * 1e3, RANGES["diameter"][1] * 1e3
    if set(size) & set(EXACT):  # the form zbgym writes (to_dict): SI units, read back bit for bit
        try:
            return (float(size["diameter_m"]), float(size.get("relative_sd", 0.0)),
                    tuple(tuple(float(v) for v in c) for c in size.get("sieve_m", ())))
        except (KeyError, TypeError, ValueError):
            raise GranuleCardError(f"{sz}: diameter_m (and relative_sd or sieve_m) must be numbers") from None
    if "sieve" in size:
        if "diameter_mm" in size or "sd_mm" in size:
            raise GranuleCardError(f"{sz}: give either sieve or diameter_mm (with sd_mm), not both")
        try:
            sieve = tuple((float(a) * 1e-3, float(b) * 1e-3, float(f)) for a, b, f in size["sieve"])
        except (TypeError, ValueError):
            raise GranuleCardError(f"{sz}: sieve must be [[d_low_mm, d_high_mm, mass fraction], ...]") from None
        if not sieve or any(not (lo * 1e-3 <= a < b <= hi * 1e-3) or f < 0 for a, b, f in sieve) \
                or sum(f for *_, f in sieve) <= 0:
            raise GranuleCardError(f"{sz}: each sieve class needs {lo:g} <= d_low < d_high <= {hi:g} mm "
                                   "and a fraction >= 0; fractions summing above 0")
        probe = Granule(material, sieve[0][1], sieve=sieve)
        return (6 * probe.mean_volume() / math.pi) ** (1 / 3), 0.0, sieve  # the classes' equivalent mean
    if "diameter_mm" in size:
        diameter = _number(size, "diameter_mm", sz, lo, hi, "mm") * 1e-3
    elif own_d is not None:
        diameter = own_d
    else:
        raise GranuleCardError(f"{where}: [size] needs diameter_mm (or sieve) for this shape")
    size_sd = 0.0
    if "sd_mm" in size:
        size_sd = _number(size, "sd_mm", sz, 0.0, RANGES["size_sd"][1] * diameter * 1e3, "mm") / (diameter * 1e3)
    return diameter, size_sd, ()


def read(path) -> dict:
    """The fields of a card file: JSON (.json) or TOML (.toml)."""
    path = Path(path)
    if path.is_dir():
        raise GranuleCardError(f"{path}: is a folder; give the granule card (.toml or .json) inside it")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise GranuleCardError(f"{path}: {err.strerror}") from None
    text = raw.decode("utf-8-sig", errors="strict") if raw else ""
    if path.suffix.lower() == ".toml":
        try:
            import tomllib
        except ImportError:  # Python 3.10
            raise GranuleCardError(f"{path}: TOML cards need Python 3.11 or newer; write the card as JSON") from None

        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise GranuleCardError(f"{path}: not TOML ({err})") from None
    if path.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as err:
            raise GranuleCardError(f"{path}: not JSON ({err.msg}, line {err.lineno})") from None
    raise GranuleCardError(f"{path}: a granule card is a .toml or .json file")


def card_fields(source) -> dict:
    """A card's fields as zbgym passes them on (to_dict: exact, SI), its name kept."""
    if isinstance(source, Granule):
        return to_dict(source)
    fields = source if isinstance(source, dict) else read(source)
    g = from_dict(fields, "granule card" if isinstance(source, dict) else str(source),
                  None if isinstance(source, dict) else Path(source).parent)
    return to_dict(g, fields.get("name") or (None if isinstance(source, dict) else Path(source).stem))


def load_granule(source) -> Granule:
    """A Granule from a card file (path), its fields (dict), or a Granule (as it is)."""
    if isinstance(source, Granule):
        return source
    if isinstance(source, dict):
        return from_dict(source)
    return from_dict(read(source), str(source), Path(source).parent)


def study_card() -> Path:
    """The shipped card of the study's granule (the default of every command)."""
    from importlib import resources

    return Path(str(resources.files("zbgym.data") / "study_granule.toml"))


def to_dict(g: Granule, name: str | None = None) -> dict:
    """A card's fields for a Granule (the inverse of from_dict for what it reads); the name
    defaults to the material's."""
    out = {"format": FORMAT, "name": name or g.material.name,
           "material": {"youngs_modulus_pa": g.material.youngs_modulus, "poisson_ratio": g.material.poisson_ratio,
                        "density_kg_m3": g.material.density, "name": g.material.name}}
    # SI and relative, as the Granule holds them: the fields read back bit for bit
    out["size"] = {"diameter_m": g.diameter, **({"relative_sd": g.size_sd} if g.size_sd else {}),
                   **({"sieve_m": [list(c) for c in g.sieve]} if g.sieve else {})}
    if g.template:
        t = np.array(g.template)
        out["shape"] = {"kind": "spheres", "centres_mm": t[:, :3].tolist(), "radii_mm": t[:, 3].tolist()}
    elif not g.is_sphere:
        out["shape"] = {"kind": "line", "aspect_ratio": g.aspect_ratio, "spheres": g.spheres}
    else:
        out["shape"] = {"kind": "sphere"}
    if g.work_of_adhesion:
        out["adhesion_j_m2"] = g.work_of_adhesion
    if g.walls:
        out["walls"] = {b: {"name": m.name, "youngs_modulus_pa": m.youngs_modulus, "poisson_ratio": m.poisson_ratio,
                            "density_kg_m3": m.density} for b, m in g.walls}
    return out


TEMPLATE = """# A granule card (docs/granules.md): edit the values, keep the units in the names.
format = "zbgym-granule/1"
name = "my granule"

[material]
youngs_modulus_pa = 15.68e6    # the granule's solid (uniaxial compression)
poisson_ratio = 0.168
density_kg_m3 = 997.0          # the solid's, not the bulk's

[size]
diameter_mm = 5.127            # volume-equivalent diameter, (L W T)^(1/3)
# sd_mm = 0.3                  # a log-normal spread of the diameter
# sieve = [[4.0, 5.0, 0.3], [5.0, 6.3, 0.7]]   # or sieve classes [d_low_mm, d_high_mm, mass fraction]

[shape]
kind = "sphere"
# kind = "measured"            # a clump fitted to a caliper's mean length, width, thickness
# length_mm = 5.512
# width_mm = 4.999
# thickness_mm = 4.892
# kind = "line"                # equal spheres on a line
# aspect_ratio = 1.4
# spheres = 3
# kind = "spheres"             # your own template
# centres_mm = [[-1.0, 0, 0], [1.0, 0, 0]]
# radii_mm = [2.5, 2.5]
# kind = "mesh"                # a scanned granule: a closed STL or OBJ surface, filled with spheres
# file = "granule.stl"         # relative to this card
# unit_mm = 1.0                # millimetres per file unit
# spheres = 8

# adhesion_j_m2 = 0.0          # JKR work of adhesion of a sticky surface

# [walls.drop]                 # a bench's surfaces of another material than the study's silicone
# name = "steel"               # (drop, slip, roll or repose; one table each)
# youngs_modulus_pa = 2.0e11
# poisson_ratio = 0.3
# density_kg_m3 = 7850
"""


def measurement_template_rows(repeats: int = 5) -> list[list[str]]:
    """A measurement file to fill: every test at the study's conditions, `repeats` rows each,
    the value empty, the first row's note saying what to measure and in which unit."""
    from .benches import BENCHES
    from .measurements import condition_columns, experiment_conditions

    cols = condition_columns()
    what = {"drop": "peak rebound height above the sheet after the first impact, mm",
            "slip": "plate angle when the board starts to slide, deg",
            "roll": "horizontal distance on the sheet from the slope's foot to rest, mm",
            "repose": "angle of the pile's silhouette after the cylinder is lifted, deg"}
    rows = [["test", *cols, "observable", "value", "repeat", "note"]]
    for test, module in BENCHES.items():
        declared = experiment_conditions(test)
        for r in range(1, repeats + 1):
            conds = [f"{declared[c].default:g}" if c in declared else "" for c in cols]
            note = f"{what[test]}; conditions in the units of their column names" if r == 1 else ""
            rows.append([test, *conds, module.OBSERVABLE, "", str(r), note])
    return rows


def init_folder(folder) -> list[Path]:
    """Write folder/granule.toml and folder/measurements.csv for a laboratory to fill; an
    existing file is not overwritten (ValueError)."""
    import csv

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{folder}: exists and is not a folder")
    targets = [folder / "granule.toml", folder / "measurements.csv"]
    there = [str(t) for t in targets if t.exists()]
    if there:
        raise ValueError(f"{', '.join(there)} already exist; nothing was written (move them, or choose another folder)")
    folder.mkdir(parents=True, exist_ok=True)
    targets[0].write_text(TEMPLATE, encoding="utf-8")
    with targets[1].open("w", newline="", encoding="utf-8") as fh:
        csv.writer(fh, lineterminator="\n").writerows(measurement_template_rows())
    return targets
