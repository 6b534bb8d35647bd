"""Angle of repose from a lifted bottomless cylinder (particle-particle parameters).

Procedure (the study's, docs/study.md): a bottomless cylinder (silicone lining) stands on a square
silicone sheet; granules are generated without overlap inside it (a jittered, randomly
turned square lattice per layer, seeded) and settle until still; the cylinder rises at
`lift_speed_mm_s`; once its lower rim is above every granule it stops (it can no longer touch
the pile, so lifting it further changes nothing); the pile settles until still; granules that
fall off the sheet leave the simulation. The angle is measured from the silhouette
(`silhouette.py`) from four azimuths.

"Still" means a mean kinetic energy per granule below that of a granule moving at 1 mm/s,
checked every 10 ms (at least 0.1 s after each phase starts).

Fidelity presets set the geometry and the numerical settings; conditions override them.
`stiffness_scale` multiplies the granule's Young's modulus (restitution does not depend on
stiffness with this damping law; the time step grows as 1/sqrt(scale)); its effect on the
angle is measured in `scripts/repose_convergence.py`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..dem import Cylinder, EngineConfig, Rectangle, Simulation, SimulationError, Translation
from ..granule import Granule
from ..study import GRANULE_ID, SILICONE, STUDY_CALIBRATED, interactions
from . import silhouette
from .base import BenchResult, Condition, apply_material, engine_config, resolve_conditions, resolve_parameters, resolve_physics

NAME = "repose"
OBSERVABLE = "angle_of_repose_deg"
OBSERVABLE_RANGE = (0.0, 90.0)  # deg
VARIED = ("e_pp", "mu_s_pp", "mu_r_pp")
# Particle-wall values at the study's calibrated ones (settable); particle-particle varied.
DEFAULT_PARAMETERS = dict(STUDY_CALIBRATED)

FIDELITIES = {
    # The study's geometry at a converged lift speed: in the convergence study (README) the
    # type-A angle no longer changes beyond its seed scatter below 2 mm/s. Stiffness x 0.1:
    # the angle at 2 mm/s fell from 15.8 (x 0.01) through 14.4 (x 0.03) to 13.0 deg (x 0.1),
    # so the softer settings are not used here; x 1 remains to be checked (README).
    "paper": {"n_granules": 2100, "cylinder_diameter_mm": 60.0, "cylinder_height_mm": 100.0,
              "sheet_side_mm": 180.0, "lift_speed_mm_s": 2.0, "stiffness_scale": 0.1},
    # Smaller, softer (x 0.01) and quicker, for calibrator benchmarks; its bias against paper
    # is measured in the README.
    "fast": {"n_granules": 600, "cylinder_diameter_mm": 40.0, "cylinder_height_mm": 100.0,
             "sheet_side_mm": 120.0, "lift_speed_mm_s": 5.0, "stiffness_scale": 0.01},
    # For tests: about a second per evaluation; too small for a real pile (it spreads flat).
    "tiny": {"n_granules": 150, "cylinder_diameter_mm": 26.0, "cylinder_height_mm": 100.0,
             "sheet_side_mm": 80.0, "lift_speed_mm_s": 40.0, "stiffness_scale": 0.01},
}
_RANGES = {"n_granules": (20, 20000, "", "granules filled into the cylinder"),
           "cylinder_diameter_mm": (15.0, 200.0, "mm", "inner diameter of the cylinder"),
           "cylinder_height_mm": (20.0, 500.0, "mm", "height of the cylinder"),
           "fill_height_mm": (10.0, 500.0, "mm", "height of the fill; when given, sets n_granules (fill_count), struck off at the rim"),
           "sheet_side_mm": (40.0, 1000.0, "mm", "side of the square silicone sheet"),
           "lift_speed_mm_s": (0.1, 500.0, "mm/s", "vertical lift speed of the cylinder"),
           "stiffness_scale": (1e-4, 1.0, "", "factor on the granule's Young's modulus")}
STILL_SPEED = 1e-3  # m/s
CHECK_EVERY = 0.01  # s
MIN_PHASE_TIME = 0.1  # s
MAX_SETTLE_TIME = 5.0  # s per settling phase
MAX_STEP_HALVINGS = 2  # reruns of an unstable run at half the time-step fraction
SILICONE_OVERLAP_LIMIT = 0.95  # as the drop bench's (see _physics)


# Solid fraction of the settled fill below its top, and the top's roughness in diameters:
# h = n v / (FILL_FRACTION A) + FILL_TOP d. Measured fill tops of the `tiny` and `fast`
# presets (150 granules in 26 mm, 600 in 40 mm) lie 7 % and 2 % above this; the settled
# height of every run is in details["fill_height_mm"].
FILL_FRACTION = 0.60
FILL_TOP = 1.0


def fill_count(fill_height_mm: float, cylinder_diameter_mm: float, granule: Granule | None = None) -> int:
    """Granules that fill a cylinder to about `fill_height_mm` (see FILL_FRACTION)."""
    from ..study import STUDY_GRANULE

    g = granule or STUDY_GRANULE
    area = math.pi * (cylinder_diameter_mm / 2e3) ** 2
    bulk = max(0.0, fill_height_mm * 1e-3 - FILL_TOP * g.diameter)
    return max(1, int(round(FILL_FRACTION * area * bulk / g.mean_volume())))


def fill_height_mm(n_granules: int, cylinder_diameter_mm: float, granule: Granule | None = None) -> float:
    """The nominal fill height of n granules (the inverse of fill_count)."""
    from ..study import STUDY_GRANULE

    g = granule or STUDY_GRANULE
    area = math.pi * (cylinder_diameter_mm / 2e3) ** 2
    return (n_granules * g.mean_volume() / (FILL_FRACTION * area) + FILL_TOP * g.diameter) * 1e3


def conditions_for(fidelity: str) -> dict[str, Condition]:
    if fidelity not in FIDELITIES:
        raise ValueError(f"unknown fidelity {fidelity!r}; choose one of: {', '.join(FIDELITIES)}")
    preset = dict(FIDELITIES[fidelity])
    preset["fill_height_mm"] = round(fill_height_mm(preset["n_granules"], preset["cylinder_diameter_mm"]), 1)
    return {k: Condition(preset[k], lo, hi, unit, desc) for k, (lo, hi, unit, desc) in _RANGES.items()}


CONDITIONS = conditions_for("paper")


def fill_positions(n, cylinder_radius, r, rng):
    """n non-overlapping centres inside the cylinder: square lattices of spacing 1.1 d, each
    layer turned by a random angle and shifted, with +-0.02 d jitter (so the closest two
    centres are at least 1.03 d apart)."""
    d = 2 * r
    spacing = 1.1 * d
    reach = cylinder_radius - r - 0.05 * d
    if reach < 0:
        raise ValueError("cylinder too narrow for one granule")
    k = np.arange(-int(reach / spacing) - 2, int(reach / spacing) + 3) * spacing
    gx, gy = np.meshgrid(k, k)
    base = np.stack([gx.ravel(), gy.ravel()], axis=1)
    out = []
    z = r + 0.05 * d
    while sum(len(o) for o in out) < n:
        a = rng.uniform(0, 2 * np.pi)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        layer = base @ rot.T + rng.uniform(-0.5, 0.5, size=2) * spacing
        layer = layer[_hypot(layer[:, 0], layer[:, 1]) <= reach - 0.04 * d]
        if len(layer) == 0:
            raise ValueError("cylinder too narrow for one granule")
        rng.shuffle(layer)
        jitter = rng.uniform(-0.02 * d, 0.02 * d, size=(len(layer), 3))
        out.append(np.column_stack([layer, np.full(len(layer), z)]) + jitter)
        z += spacing
    return np.concatenate(out)[:n]


def _mean_kinetic(sim):
    return sim.kinetic_energy() / sim.n_bodies


def run(parameters: dict | None = None, conditions: dict | None = None, seed: int = 0,
        config: EngineConfig | None = None, fidelity: str = "paper", progress: bool = False,
        granule: Granule | None = None, effects: dict | None = None, material=None) -> BenchResult:
    """One repose test. If the engine stops the run as unphysical (in practice: the fill's
    collapse at strong damping, e_pp near 0.1 with high friction, where 20 % of the Rayleigh
    step is beyond the damped stability limit of densely packed contacts), it is rerun from
    the start with half the time-step fraction, at most MAX_STEP_HALVINGS times; the result's
    details record the fraction used and the failures. A fixed `time_step` is never changed."""
    parameters, granule, config = apply_material(material, parameters, granule, config)
    granule, cfg = _physics(granule, config, effects)
    failures = []
    while True:
        try:
            result = _run_once(parameters, conditions, seed, cfg, fidelity, progress, granule)
        except SimulationError as err:
            if cfg.time_step is not None or len(failures) == MAX_STEP_HALVINGS:
                if failures:
                    raise SimulationError(f"{err} (after {len(failures)} reruns with the time step halved)") from err
                raise
            failures.append(str(err))
            cfg = replace(cfg, time_step_fraction=cfg.time_step_fraction / 2)
            continue
        result.details["time_step_fraction"] = cfg.time_step_fraction
        result.details["unstable_reruns"] = failures
        return result


@dataclass
class Setup:
    """A repose test built and not yet run: the simulation (granules generated in the
    cylinder, at rest) and what the procedure needs. zbgym.verify.lammps builds the same test
    in LAMMPS from it."""

    parameters: dict
    conditions: dict
    granule: Granule
    sim: Simulation
    lattice_radius: float  # m, the fill lattice's granule radius (the largest)
    cylinder_radius: float  # m
    tube_height: float  # m
    lift_speed: float  # m/s
    check_steps: int  # steps between checks of stillness and of the rim
    still_ke: float  # J per granule: "still" below it
    levelled: bool = False  # a fill given by its height: struck off level with the rim


def _physics(granule, config, effects):
    """The run's granule and engine settings (benches.base.resolve_physics) with the
    silicone's overlap guard. The silicone (sheet and lining) is 250 times softer than the
    granule and keeps its stiffness when the granule's is scaled down: the fill presses its
    largest granules (size spread) past half their radius into the sheet and the lining, where
    the engine's default guard against a bad impact stops at 50 %. With a wide size spread a
    small granule under a large one goes deeper: a granule of 5.8 mm radius falling 13 mm
    onto one of 1.6 mm presses it 84 % of its radius into the sheet at stiffness x 0.1, the
    same at 20 % and 5 % of the Rayleigh step, so it is the soft sheet's physics, not the
    step's (tests/test_repose.py); at 80 % a synth fill at size spread 0.98 stopped. As in
    the drop bench, the guard sits at 95 %."""
    granule, cfg = resolve_physics(granule, config, effects)
    return granule, engine_config(cfg, max_overlap_fraction=max(cfg.max_overlap_fraction, SILICONE_OVERLAP_LIMIT))


def prepare(parameters: dict | None = None, conditions: dict | None = None, seed: int = 0,
            config: EngineConfig | None = None, fidelity: str = "paper", granule: Granule | None = None,
            effects: dict | None = None) -> Setup:
    """Validate the inputs and build the test (the first half of `run`, without its reruns)."""
    granule, cfg = _physics(granule, config, effects)
    return _prepare(parameters, conditions, seed, cfg, fidelity, granule)


def _prepare(parameters, conditions, seed, config, fidelity, granule) -> Setup:
    p = resolve_parameters(DEFAULT_PARAMETERS, parameters)
    c = resolve_conditions(NAME, conditions_for(fidelity), conditions)
    if "fill_height_mm" in (conditions or {}):
        # The fill sets the count (and a cylinder diameter given with it, the area).
        if "n_granules" in conditions:
            raise ValueError("give fill_height_mm or n_granules, not both (the fill height sets the count)")
        if c["fill_height_mm"] > c["cylinder_height_mm"]:
            raise ValueError(f"fill_height_mm = {c['fill_height_mm']:g} is above the cylinder's height "
                             f"{c['cylinder_height_mm']:g} mm")
        c["n_granules"] = float(fill_count(c["fill_height_mm"], c["cylinder_diameter_mm"], granule))
        if not _RANGES["n_granules"][0] <= c["n_granules"] <= _RANGES["n_granules"][1]:
            raise ValueError(f"fill_height_mm = {c['fill_height_mm']:g} in a {c['cylinder_diameter_mm']:g} mm "
                             f"cylinder needs {c['n_granules']:.0f} granules, outside [20, 20000]")
    else:
        c["fill_height_mm"] = fill_height_mm(c["n_granules"], c["cylinder_diameter_mm"], granule)
    if c["n_granules"] != int(c["n_granules"]):
        raise ValueError(f"n_granules must be a whole number, got {c['n_granules']}")
    n = int(c["n_granules"])
    # Sizes and orientations come from their own stream, so the packing's draws are the same
    # with and without a size spread or a shape.
    shape_rng = np.random.default_rng([seed, 1])
    diameters = granule.draw_diameters(shape_rng, n)
    r = granule.bounding_radius(float(diameters.max()))  # the fill's lattice fits the largest
    rc = c["cylinder_diameter_mm"] / 2e3
    half_sheet = c["sheet_side_mm"] / 2e3
    if half_sheet <= rc:
        raise ValueError("sheet_side_mm must exceed cylinder_diameter_mm")
    material = replace(granule.material, youngs_modulus=granule.material.youngs_modulus * c["stiffness_scale"])
    rng = np.random.default_rng(seed)
    pos = fill_positions(n, rc, r, rng)
    # The tube reaches above the fill: pouring into a taller tube is the same as filling the
    # real one, as long as the settled fill stays below its height (checked below).
    tube_height = max(c["cylinder_height_mm"] * 1e-3, float(pos[:, 2].max()) + 2 * r)
    lift = c["lift_speed_mm_s"] * 1e-3
    tube = Cylinder((0, 0, 0), (0, 0, 1), rc, tube_height, 1,
                    motion=Translation((0, 0, lift), t_start=math.inf))
    sheet = Rectangle((0, 0, 0), (1, 0, 0), (0, 1, 0), half_sheet, half_sheet, 1)
    bodies = [granule.body(x, GRANULE_ID, d, granule.orientation(shape_rng)) for x, d in zip(pos, diameters)]
    lo = (-half_sheet - 0.05, -half_sheet - 0.05, -0.3)
    hi = (half_sheet + 0.05, half_sheet + 0.05, tube_height * 2 + 0.05)
    sim = Simulation(bodies, [tube, sheet], [material, granule.wall(NAME, SILICONE)], interactions(p, granule.work_of_adhesion),
                     (lo, hi), config)
    return Setup(p, c, granule, sim, r, rc, tube_height, lift, max(1, int(round(CHECK_EVERY / sim.dt))),
                 0.5 * float(np.median(sim.b_mass)) * STILL_SPEED**2, "fill_height_mm" in (conditions or {}))


def _run_once(parameters, conditions, seed, config, fidelity, progress, granule) -> BenchResult:
    setup = _prepare(parameters, conditions, seed, config, fidelity, granule)
    p, c, sim, r, rc = setup.parameters, setup.conditions, setup.sim, setup.lattice_radius, setup.cylinder_radius
    tube_height, lift, check_steps, still_ke = setup.tube_height, setup.lift_speed, setup.check_steps, setup.still_ke
    bar = _progress(progress, fidelity)
    removed = 0

    def advance():
        nonlocal removed
        sim.run(check_steps)
        fell = sim.b_pos[:, 2] < -2 * r
        if fell.any():
            removed += sim.remove_bodies(fell)
        if bar is not None:
            bar.set_postfix_str(f"t={sim.time:.2f} s, {phase}")
            bar.update(check_steps)

    def settle():
        t0 = sim.time
        while sim.time - t0 < MIN_PHASE_TIME or _mean_kinetic(sim) > still_ke:
            if sim.time - t0 > MAX_SETTLE_TIME:
                return False
            advance()
        return True

    phase = "filling"
    filled_still = settle()
    fill_top = float((sim.s_pos[:, 2] + sim.s_radius).max())
    rim_height = c["cylinder_height_mm"] * 1e-3
    struck = 0
    if setup.levelled and fill_top > rim_height:
        # A fill given by its height fills to the brim at most, as in the laboratory: the
        # count is an estimate (fill_count), so what settles above the rim is struck off level
        # with it (granules whose centres lie above), and the rest settles again.
        struck = sim.remove_bodies(sim.b_pos[:, 2] > rim_height)
        filled_still = settle() and filled_still
        fill_top = float((sim.s_pos[:, 2] + sim.s_radius).max())
    # Filled to the brim, the ragged top may stand up to a granule proud of the rim.
    if fill_top > rim_height + granule.diameter:
        raise ValueError(f"{int(c['n_granules'])} granules fill the cylinder to {fill_top * 1e3:.0f} mm, above its "
                         f"height {c['cylinder_height_mm']:g} mm: use fewer granules or a lower fill")
    phase = "lifting"
    lift_start = sim.time
    sim.start_wall(0)
    while True:
        advance()
        rim = lift * (sim.time - lift_start)
        inside = _hypot(sim.s_pos[:, 0], sim.s_pos[:, 1]) < rc + sim.s_radius
        if not inside.any() or rim > float((sim.s_pos[inside, 2] + sim.s_radius[inside]).max()):
            sim.stop_wall(0)
            break
        if rim > tube_height:
            raise RuntimeError("repose bench: granules still inside the cylinder after lifting its full height")
    lifted_mm = rim * 1e3
    phase = "settling"
    pile_still = settle()
    if bar is not None:
        bar.close()

    views = silhouette.measure(sim.s_pos, sim.s_radius)
    angles = [v.angle_deg for v in views]
    details = {
        "view_angles_deg": angles,
        "side_angles_deg": [s.angle_deg for v in views for s in v.sides],
        "pile_height_mm": float(np.nanmax(views[0].height)) * 1e3,
        # Where the fitted lines meet the sheet (None for a flat pile).
        "pile_radius_mm": _finite_or_none(np.mean([s.toe for v in views for s in v.sides]) * 1e3),
        "flat_pile": all(s.flat for v in views for s in v.sides),
        "granules": int(sim.n_bodies), "granules_fallen_off": removed, "granules_struck_off": struck,
        "fill_height_mm": fill_top * 1e3, "lifted_mm": lifted_mm,
        "fill_still": filled_still, "pile_still": pile_still,
        "simulated_time_s": sim.time, "steps": sim.steps, "time_step_s": sim.dt,
        "fidelity": fidelity, "rolling_model": sim.config.law.rolling,
    }
    return BenchResult(NAME, OBSERVABLE, float(np.mean(angles)), p, c, seed, details,
                       positions=sim.s_pos.copy(), radius=float(np.median(sim.s_radius)),
                       extra={"views": views, "radii": sim.s_radius.copy()})


def _hypot(x, y) -> np.ndarray:
    """math.hypot per element, not np.hypot, whose AVX-512 kernel differs from libm in the last
    bit: which granules a radius keeps must not depend on the CPU."""
    return np.fromiter(map(math.hypot, x.tolist(), y.tolist()), dtype=np.float64, count=len(x))


def _finite_or_none(x):
    return float(x) if math.isfinite(x) else None


def _progress(enabled, fidelity):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(desc=f"repose ({fidelity})", unit=" steps", unit_scale=True, leave=False)
