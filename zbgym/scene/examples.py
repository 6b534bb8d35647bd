"""The shipped example scenes, built in Python at any design: a flat-bottomed hopper with a
circular orifice under a slide gate, and a rotating drum. The files in zbgym/data/scenes are
these at their defaults (`python scripts/make_example_scenes.py` writes them again)."""
from __future__ import annotations

from pathlib import Path

from ..dem import Material, Rotation, Translation
from ..dem.meshes import Mesh
from .geometry import drum_facets, gate_facets, hopper_facets, write_stl
from .scene import CylinderRegion, Probe, Scene

EXAMPLES = Path(__file__).resolve().parent.parent / "data" / "scenes"

# The hopper's and the drum's wall: steel, with the granule as on EDEM's generic steel.
STEEL = Material("steel", youngs_modulus=200e9, poisson_ratio=0.3, density=7800.0)
STEEL_CONTACT = dict(restitution=0.5, static_friction=0.4, rolling_friction=0.01)

HOPPER_DIAMETER = 0.12  # m
HOPPER_HEIGHT = 0.2  # m
GATE_SPEED = 3.0  # m/s: the slide gate is pulled clear of the orifice in a few milliseconds
GATE_TRAVEL_S = 0.05  # s it moves for
OUTLET_DEPTH = 0.012  # m below the orifice (2.3 granule diameters) where discharged granules leave


def hopper_scene(orifice_diameter: float = 0.03, count: int = 3000, card=None, granule=None, duration: float = 0.5,
                 settle: float = 0.25, sample_every: float = 0.01, seed: int = 0, stiffness_scale: float = 0.1,
                 diameter: float = HOPPER_DIAMETER, height: float = HOPPER_HEIGHT) -> Scene:
    """A hopper filled with `count` granules, settled on its closed gate, then discharged: the
    probe `orifice` counts the mass through the orifice's plane (its steady rate in the result's
    summary). stiffness_scale softens the granule (time step x 1/sqrt(scale)); a discharge
    rate depends on the granules' friction and size, hardly on their stiffness."""
    scene = Scene(card=card, granule=granule, duration=duration, settle=settle, sample_every=sample_every, seed=seed,
                  stiffness_scale=stiffness_scale)
    scene.add_material("steel", STEEL, **STEEL_CONTACT)
    scene.add_mesh(Mesh.from_facets(hopper_facets(orifice_diameter, diameter, height), 0, name="hopper"), "steel")
    gate = Mesh.from_facets(gate_facets(orifice_diameter + 0.01), 0, name="gate",
                            motion=Translation((GATE_SPEED, 0.0, 0.0)))
    scene.add_mesh(gate, "steel", start="settled", run_for=GATE_TRAVEL_S)
    r = scene.granule.bounding_radius(scene.granule.diameter)
    scene.fill(CylinderRegion((0.0, 0.0, 2 * r), diameter / 2 - r, height - 3 * r), count=count)
    scene.outlet_below(-OUTLET_DEPTH)
    scene.probe(Probe("orifice", "flow", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0)))
    return scene


def drum_scene(rpm: float = 10.0, count: int = 2000, card=None, granule=None, duration: float = 1.0,
               settle: float = 0.3, sample_every: float = 0.01, seed: int = 0, stiffness_scale: float = 0.1,
               diameter: float = 0.2, length: float = 0.05) -> Scene:
    """A closed drum (axis y) half full or less, turning at `rpm` once the fill has settled; the
    probe `drum` reports the torque the granules put on it and the power that turning them takes."""
    scene = Scene(card=card, granule=granule, duration=duration, settle=settle, sample_every=sample_every, seed=seed,
                  stiffness_scale=stiffness_scale)
    scene.add_material("steel", STEEL, **STEEL_CONTACT)
    import math

    drum = Mesh.from_facets(drum_facets(diameter, length), 0, name="drum",
                            motion=Rotation((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), rpm * 2 * math.pi / 60))
    scene.add_mesh(drum, "steel", start="settled")
    r = scene.granule.bounding_radius(scene.granule.diameter)
    from .scene import BoxRegion

    half = diameter / 2 * 0.68
    scene.fill(BoxRegion((-half, -length / 2 + r, -half), (half, length / 2 - r, half)), count=count)
    scene.probe(Probe("drum", "mesh", mesh="drum"))
    return scene


STEEL_TOML = f"""\
[materials.steel]
youngs_modulus_pa = {STEEL.youngs_modulus:g}
poisson_ratio = {STEEL.poisson_ratio:g}
density_kg_m3 = {STEEL.density:g}
restitution = {STEEL_CONTACT['restitution']:g}
static_friction = {STEEL_CONTACT['static_friction']:g}
rolling_friction = {STEEL_CONTACT['rolling_friction']:g}
"""

HOPPER_TOML = """\
# A flat-bottomed hopper with a circular orifice under a slide gate (zbgym/scene/examples.py:
# hopper_scene). `zbgym run hopper.toml`; docs/scenes.md explains every key.
format = "zbgym-scene/1"
name = "hopper"
# card = "material.json"        # a calibrated card (zbgym calibrate); the study's values without one
duration_s = 0.5                 # after settling
settle_s = 0.25                  # the fill settles on the closed gate
sample_every_s = 0.01
stiffness_scale = 0.1            # the granule softened 10x: a discharge rate hardly depends on it

{steel}
[[mesh]]
name = "hopper"
file = "hopper.stl"              # in mm: diameter 120, height 200, orifice 30
scale = 0.001
material = "steel"

[[mesh]]
name = "gate"
file = "gate.stl"
scale = 0.001
material = "steel"
motion = { kind = "translation", velocity_m_s = [3.0, 0.0, 0.0], start = "settled", duration_s = 0.05 }

[[fill]]
region = { kind = "cylinder", base_m = [0.0, 0.0, 0.0052], radius_m = 0.0574, height_m = 0.19 }
count = 3000

[[outlet]]                       # discharged granules leave here, 2.3 granule diameters down
kind = "below"
z_m = {outlet_z}

[[probe]]
name = "orifice"
kind = "flow"
point_m = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, -1.0]
"""

DRUM_TOML = """\
# A closed drum turning about a horizontal axis (zbgym/scene/examples.py: drum_scene).
# `zbgym run drum.toml`; docs/scenes.md explains every key.
format = "zbgym-scene/1"
name = "drum"
duration_s = 1.0
settle_s = 0.3
sample_every_s = 0.01
stiffness_scale = 0.1

{steel}
[[mesh]]
name = "drum"
file = "drum.stl"                # in mm: diameter 200, length 50, axis y
scale = 0.001
material = "steel"
closed = true
motion = { kind = "rotation", hinge_point_m = [0.0, 0.0, 0.0], axis = [0.0, 1.0, 0.0], rpm = 10.0, start = "settled" }

[[fill]]
region = { kind = "box", lo_m = [-0.068, -0.0224, -0.068], hi_m = [0.068, 0.0224, 0.068] }
count = 2000

[[probe]]
name = "drum"
kind = "mesh"
mesh = "drum"
"""


def write_example_files(folder=EXAMPLES) -> list[Path]:
    """The example scenes' files (STL in mm, scene TOML) at their defaults."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = [write_stl(folder / "hopper.stl", hopper_facets(0.03, HOPPER_DIAMETER, HOPPER_HEIGHT) * 1e3, "hopper"),
           write_stl(folder / "gate.stl", gate_facets(0.04) * 1e3, "gate"),
           write_stl(folder / "drum.stl", drum_facets(0.2, 0.05) * 1e3, "drum")]
    for name, text in (("hopper.toml", HOPPER_TOML), ("drum.toml", DRUM_TOML)):
        text = text.replace("{steel}", STEEL_TOML).replace("{outlet_z}", f"{-OUTLET_DEPTH:g}")
        (folder / name).write_text(text, encoding="utf-8")
        out.append(folder / name)
    return out
