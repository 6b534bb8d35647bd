"""A machine part with the calibrated granule in it: geometry (meshes and analytic walls), a
material card, fills, outlets and probes, run for a time.

    from zbgym.scene import CylinderRegion, Scene, load_mesh
    scene = Scene(card="material.json", duration=1.0)
    scene.add_mesh(load_mesh("hopper.stl", 0, scale=1e-3), material="steel")
    scene.fill(CylinderRegion((0, 0, 0.002), 0.07, 0.12), count=5000)
    scene.outlet_below(-0.05)
    result = scene.run()           # result.samples: a DataFrame, one row per sample

A scene settles for `settle` seconds first (outlets closed, motions that wait for it held:
`start="settled"`), then runs for `duration`; the probes sample every `sample_every` seconds.
Materials: "wall" is the card's wall (its particle-wall parameters); others are declared with
their elastic constants and their contact with the granule (Scene.add_material).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..dem import EngineConfig, Interaction, Material, Simulation
from ..dem.meshes import Mesh
from ..study import GRANULE_ID, SILICONE, SILICONE_ID, interactions

SETTLED = "settled"
SCENE_SKIN = 0.6  # radii (the engine's default: 0.3)
SCENE_SORT = 20  # pair-list builds between spatial sorts (the engine's default: never)


@dataclass(frozen=True)
class BoxRegion:
    lo: tuple
    hi: tuple

    def contains(self, x: np.ndarray) -> np.ndarray:
        return np.all((x >= np.asarray(self.lo)) & (x <= np.asarray(self.hi)), axis=1)

    def lattice(self, spacing: float, margin: float) -> np.ndarray:
        lo, hi = np.asarray(self.lo, float) + margin, np.asarray(self.hi, float) - margin
        axes = [np.arange(a, b + 1e-12, spacing) for a, b in zip(lo, hi)]
        g = np.stack(np.meshgrid(*axes, indexing="xy"), axis=-1).reshape(-1, 3)
        return g[np.lexsort((g[:, 0], g[:, 1], g[:, 2]))]


@dataclass(frozen=True)
class CylinderRegion:
    """A vertical cylinder: base centre, radius, height."""

    base: tuple
    radius: float
    height: float

    def contains(self, x: np.ndarray) -> np.ndarray:
        rel = x - np.asarray(self.base, float)
        return (np.hypot(rel[:, 0], rel[:, 1]) <= self.radius) & (rel[:, 2] >= 0) & (rel[:, 2] <= self.height)

    def lattice(self, spacing: float, margin: float) -> np.ndarray:
        b = np.asarray(self.base, float)
        box = BoxRegion(tuple(b - (self.radius, self.radius, 0)), tuple(b + (self.radius, self.radius, self.height)))
        g = box.lattice(spacing, margin)
        return g[np.hypot(g[:, 0] - b[0], g[:, 1] - b[1]) <= self.radius - margin]


def region_from(spec) -> BoxRegion | CylinderRegion:
    if isinstance(spec, (BoxRegion, CylinderRegion)):
        return spec
    raise ValueError(f"a region must be a BoxRegion or a CylinderRegion, got {type(spec).__name__}")


@dataclass
class Probe:
    """What the scene measures at each sample. kind: "flow" (mass through the plane `point`,
    `normal`, counted positive along the normal, kg and kg/s), "mass" (the mass inside
    `region`), "mesh" (the load on mesh `mesh`, averaged over the sample: force, torque, power)."""

    name: str
    kind: str
    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, -1.0)
    region: object = None
    mesh: str = ""


@dataclass
class Inlet:
    """Granules made at `rate` (kg/s) inside a box region from `start` to `stop` (s after the
    settling begins), at free lattice places (not within a diameter of a granule), moving at
    `velocity`; what does not fit waits for the next sample."""

    region: BoxRegion
    rate: float
    start: float = 0.0
    stop: float = math.inf
    velocity: tuple = (0.0, 0.0, 0.0)
    due: float = 0.0  # kg made but not yet placed
    made: int = 0
    last: float = 0.0


@dataclass
class SceneResult:
    samples: pd.DataFrame  # one row per sample: time and every probe's columns
    summary: dict  # the figures a person asks for first (counts, mean rates, residence times)
    simulation: Simulation = field(repr=False, default=None)


class Scene:
    def __init__(self, card=None, granule=None, duration: float = 1.0, settle: float = 0.0,
                 sample_every: float = 0.01, seed: int = 0, domain=None, config: EngineConfig | None = None,
                 stiffness_scale: float = 1.0):
        from ..benches.base import apply_material, resolve_parameters, resolve_physics
        from ..study import STUDY_CALIBRATED

        for name, value, low in (("duration", duration, 0.0), ("sample_every", sample_every, 0.0)):
            if not (value > low and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
        if not (settle >= 0 and math.isfinite(settle)):
            raise ValueError(f"settle must be >= 0 s, got {settle!r}")
        if not (0 < stiffness_scale <= 1):
            raise ValueError(f"stiffness_scale must lie in (0, 1], got {stiffness_scale!r}")
        self._own_numerics = config is None  # the scene's numerics (build), a card's law in them
        parameters, granule, config = apply_material(card, None, granule, config)
        self.parameters = resolve_parameters(dict(STUDY_CALIBRATED), parameters)
        self.granule, self.config = resolve_physics(granule, config, None)
        self.duration, self.settle, self.sample_every, self.seed = float(duration), float(settle), float(sample_every), seed
        self.domain, self.stiffness_scale = domain, float(stiffness_scale)
        self.materials = {"wall": (SILICONE, None)}  # name -> (Material, Interaction with the granule or None: card's)
        self.meshes: list[tuple[Mesh, str]] = []
        self.walls: list[tuple[object, str]] = []
        self.fills: list[tuple[object, int]] = []
        self.inlets: list[Inlet] = []
        self.outlets: list[tuple[np.ndarray, np.ndarray]] = []
        self.probes: list[Probe] = []

    # -- building ------------------------------------------------------------------------
    def add_material(self, name: str, material: Material, restitution: float, static_friction: float,
                     rolling_friction: float):
        if name == "wall":
            raise ValueError("'wall' is the card's wall material; give another name")
        self.materials[name] = (material, Interaction(restitution, static_friction, rolling_friction))

    def _material(self, name: str) -> str:
        if name not in self.materials:
            raise ValueError(f"unknown material {name!r}; declared: {sorted(self.materials)}")
        return name

    def add_mesh(self, mesh: Mesh, material: str = "wall", start: float | str | None = None,
                 run_for: float | None = None) -> Mesh:
        """A mesh wall; `start` (s, or "settled") delays its motion, which then runs for `run_for`
        seconds if given (a slide gate pulled clear), else to the end."""
        if run_for is not None and not (run_for > 0 and math.isfinite(run_for)):
            raise ValueError(f"mesh {mesh.name!r}: run_for must be a positive number of seconds, got {run_for!r}")
        if start is not None and start != SETTLED and not (isinstance(start, (int, float)) and start >= 0):
            raise ValueError(f"mesh {mesh.name!r}: start must be a time >= 0 s or {SETTLED!r}, got {start!r}")
        if any(m.name == mesh.name for m, _ in self.meshes):
            raise ValueError(f"a mesh named {mesh.name!r} is already in the scene")
        self.meshes.append((mesh, self._material(material)))
        mesh._start, mesh._run_for = start, run_for
        return mesh

    def add_wall(self, wall, material: str = "wall"):
        self.walls.append((wall, self._material(material)))

    def fill(self, region, count: int | None = None, mass: float | None = None):
        """Granules on a lattice inside `region`, lowest layers first: `count` of them, or as many
        as weigh `mass` (kg, at the mean granule's mass)."""
        if (count is None) == (mass is None):
            raise ValueError("a fill takes a count or a mass, one of them")
        if mass is not None:
            if not mass > 0:
                raise ValueError(f"fill mass must be > 0 kg, got {mass!r}")
            count = int(round(mass / (self.granule.material.density * self.granule.mean_volume())))
        if not (isinstance(count, (int, np.integer)) and count >= 1):
            raise ValueError(f"fill count must be a whole number >= 1, got {count!r}")
        self.fills.append((region_from(region), int(count)))

    def inlet(self, region: BoxRegion, rate: float, start: float = 0.0, stop: float = math.inf,
              velocity=(0.0, 0.0, 0.0)):
        """A mass-flow inlet: `rate` kg/s of granules made in the box `region` (Inlet)."""
        if not isinstance(region, BoxRegion):
            raise ValueError(f"an inlet's region must be a box, got {type(region).__name__}")
        if not (rate > 0 and math.isfinite(rate)):
            raise ValueError(f"inlet rate must be a positive number of kg/s, got {rate!r}")
        if not (0 <= start < stop):
            raise ValueError(f"inlet times must satisfy 0 <= start < stop, got {start!r} and {stop!r}")
        v = np.asarray(velocity, dtype=np.float64)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"inlet velocity must be a finite 3-vector (m/s), got {velocity!r}")
        self.inlets.append(Inlet(region, float(rate), float(start), float(stop), tuple(v)))

    def outlet_below(self, z: float):
        """Granules whose centre falls below height z leave the scene (counted)."""
        self.outlets.append((np.array([0.0, 0.0, z]), np.array([0.0, 0.0, 1.0])))

    def probe(self, probe: Probe):
        if probe.kind not in ("flow", "mass", "mesh"):
            raise ValueError(f"probe {probe.name!r}: kind must be flow, mass or mesh, got {probe.kind!r}")
        if probe.kind == "mesh" and probe.mesh not in [m.name for m, _ in self.meshes]:
            raise ValueError(f"probe {probe.name!r}: no mesh named {probe.mesh!r} in the scene")
        if probe.kind == "mass":
            region_from(probe.region)
        if any(p.name == probe.name for p in self.probes):
            raise ValueError(f"a probe named {probe.name!r} is already in the scene")
        self.probes.append(probe)

    # -- running -------------------------------------------------------------------------
    def build(self) -> Simulation:
        from dataclasses import replace

        rng = np.random.default_rng([self.seed, 7])
        g = self.granule
        material = replace(g.material, youngs_modulus=g.material.youngs_modulus * self.stiffness_scale)
        diameters = g.draw_diameters(rng, sum(n for _, n in self.fills) or 1)
        r = g.bounding_radius(float(diameters.max()))
        positions = []
        for region, n in self.fills:
            lattice = region.lattice(2.1 * r, 1.05 * r)
            if len(lattice) < n:
                raise ValueError(f"a fill of {n} granules: its region holds {len(lattice)} at most "
                                 f"(a lattice of {2.1 * r * 1e3:.2f} mm); enlarge the region or fill fewer")
            pts = lattice[:n] + rng.uniform(-0.02 * r, 0.02 * r, size=(n, 3))
            positions.append(pts)
        if not positions and not self.inlets:
            raise ValueError("the scene has no granules: add a fill or an inlet")
        if not positions:  # an inlet's first granule opens the simulation (counted as the inlet's)
            first = self.inlets[0]
            positions.append(first.region.lattice(2.1 * r, 1.05 * r)[:1])
            first.made, first.due = 1, -float(g.material.density * g.mean_volume())
        pos = np.concatenate(positions)
        bodies = [g.body(x, GRANULE_ID, d, g.orientation(rng)) for x, d in zip(pos, diameters)]
        names = ["granule"] + [n for n in self.materials]
        mats = [material] + [self.materials[n][0] for n in names[1:]]
        ids = {n: k for k, n in enumerate(names)}
        law = interactions(self.parameters, g.work_of_adhesion)
        table = {(GRANULE_ID, GRANULE_ID): law[(GRANULE_ID, GRANULE_ID)]}
        for name in names[1:]:
            table[(GRANULE_ID, ids[name])] = self.materials[name][1] or law[(GRANULE_ID, SILICONE_ID)]
        walls = []
        self._mesh_index = {}
        for mesh, mat in self.meshes:
            mesh.material = ids[mat]
            start = getattr(mesh, "_start", None)
            if start is not None and mesh.motion is not None:
                # "settled": started by run() when the settling ends; a number: from then on.
                mesh.motion.t_start = math.inf if start == SETTLED else float(start)
                if start != SETTLED and mesh._run_for is not None:
                    mesh.motion.t_end = float(start) + mesh._run_for
            self._mesh_index[mesh.name] = len(walls)
            walls.append(mesh)
        for wall, mat in self.walls:
            wall.material = ids[mat]
            walls.append(wall)
        domain = self.domain or self._default_domain(pos, r)
        config = self.config
        if self.inlets and config.parallel is None:  # it grows: the threads from the start
            from dataclasses import replace as _replace

            config = _replace(config, parallel=True)
        if self._own_numerics:
            # A flowing scene rebuilds its lists at the pace of its fastest granule (the stream
            # under an orifice): a skin of 0.6 radii and the bodies sorted every 20 builds ran the
            # 10 000-granule discharge 1.23x as fast as the engine's settled-bed defaults
            # (docs/scenes.md, "Speed").
            from dataclasses import replace as _replace

            config = _replace(config, skin=SCENE_SKIN * 0.5 * float(diameters.min()), spatial_sort=SCENE_SORT)
        self.sim = Simulation(bodies, walls, mats, table, domain, config)
        return self.sim

    def _default_domain(self, pos, r):
        pts = [pos] + [m.vertices for m, _ in self.meshes] + [np.array([i.region.lo, i.region.hi]) for i in self.inlets]
        allp = np.concatenate(pts)
        lo, hi = allp.min(axis=0) - 0.02, allp.max(axis=0) + 0.02
        for point, _ in self.outlets:
            # Room below an outlet for what falls past it before it is taken (Sampler.outlets).
            lo[2] = min(lo[2], point[2] - 0.1 - 4 * r)
        return tuple(lo), tuple(hi)

    def run(self, progress: bool = False, vtk_dir=None, vtk_every: float | None = None) -> SceneResult:
        from .probes import Sampler

        sim = self.build()
        sampler = Sampler(self, sim)
        steps = max(1, int(round(self.sample_every / sim.dt)))
        total = self.settle + self.duration
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(total, 6), unit="s", desc="scene", bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s")
        writer = None
        if vtk_dir is not None:
            from ..vtk import Recorder

            writer = Recorder(vtk_dir, vtk_every or self.sample_every, "scene")
            writer(sim)
        started = self.settle == 0.0
        if started:
            self._start_motions(sim)
        while sim.time < total - 0.5 * sim.dt:
            if not started and sim.time >= self.settle - 0.5 * sim.dt:
                self._start_motions(sim)
                started = True
                sampler.opened(sim)
            sim.run(min(steps, max(1, int(round((total - sim.time) / sim.dt)))))
            self._feed(sim, sampler)
            if started:
                sampler.outlets(sim)
            sampler.sample(sim)
            if writer is not None:
                writer(sim)
            if bar is not None:
                bar.n = round(min(sim.time, total), 6)
                bar.set_postfix_str(f"{sim.n_bodies} granules")
                bar.refresh()
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.finish()
        return SceneResult(sampler.table(), sampler.summary(sim), sim)

    def _feed(self, sim, sampler):
        """Each inlet's granules due by now, at free places of its region."""
        from scipy.spatial import cKDTree

        g = self.granule
        mass = g.material.density * g.mean_volume()
        for inlet in self.inlets:
            t0, t1 = max(inlet.last, inlet.start), min(sim.time, inlet.stop)
            inlet.last = sim.time
            if t1 > t0:
                inlet.due += inlet.rate * (t1 - t0)
            n = int(inlet.due // mass)
            if n <= 0:
                continue
            rng = np.random.default_rng([self.seed, 11, inlet.made])
            # No granule smaller than the simulation's smallest sphere (its time step's): with a
            # size spread, the inlet's smallest sizes are raised to that.
            smallest = 2 * float(sim.s_radius.min()) if g.is_sphere else 0.0
            diameters = np.maximum(g.draw_diameters(rng, n), smallest)
            r = g.bounding_radius(float(diameters.max()))
            spots = inlet.region.lattice(2.1 * r, 1.05 * r)
            free = spots[cKDTree(sim.s_pos).query(spots, k=1)[0] > 2.05 * r]
            free = free[rng.permutation(len(free))][:n]
            if len(free) == 0:
                continue  # the region is full: what is due waits
            bodies = [g.body(x, GRANULE_ID, d, g.orientation(rng), velocity=inlet.velocity)
                      for x, d in zip(free, diameters)]
            ids = sim.add_bodies(bodies)
            inlet.made += len(ids)
            inlet.due -= float(sim.b_mass[ids].sum())
            sampler.added(sim, ids)

    def _start_motions(self, sim):
        for mesh, _ in self.meshes:
            if getattr(mesh, "_start", None) == SETTLED and mesh.motion is not None:
                sim.start_wall(self._mesh_index[mesh.name], mesh._run_for)
