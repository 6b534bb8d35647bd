"""Run the same systems in LAMMPS (GRANULAR package, PyPI `lammps[mpi]`), the independent
engine zbgym is checked against (docs/engine.md).

We drive the `lmp` executable through input decks rather than the Python module: it needs no
LD_LIBRARY_PATH set-up and runs under `mpiexec` for the 2-rank timings.

Law mapping: `hertz/material E e nu`, `tangential mindlin NULL xt mu`, `damping
coeff_restitution`. LAMMPS scales its tangential damping from the normal one by xt, whereas
EDEM's uses S_t; xt = sqrt(S_t / S_n) = sqrt(4 G* / E*) makes the two equal. LAMMPS has no
constant-torque rolling; `rolling sds` saturates at mu_roll R_eff F_n, so mu_roll = mu_r R_i /
R_eff gives our type A torque in steady rolling.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..dem.model import equivalent_wall, tangential_damping_ratio  # noqa: F401 (the decks' formulas)


def lmp_executable() -> str | None:
    """Path of `lmp` next to this interpreter or on PATH, or None when LAMMPS is not installed."""
    here = Path(sys.executable).parent / "lmp"
    if here.exists():
        return str(here)
    return shutil.which("lmp")


def mpiexec_executable() -> str | None:
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else shutil.which("mpiexec")


def granular_law(E, e, nu, xt, mu, mu_roll=0.0, k_roll=0.0, gamma_roll=0.0) -> str:
    law = (f"hertz/material {E:.10g} {e:.10g} {nu:.10g} tangential mindlin NULL {xt:.10g} {mu:.10g} "
           f"damping coeff_restitution")
    if mu_roll > 0.0:
        law += f" rolling sds {k_roll:.10g} {gamma_roll:.10g} {mu_roll:.10g}"
    return law


def granular_deck(pair_law, dt, skin, body="", data_file="in.data", rigid=False, rigid_options="",
                  newton="off", clumps=False) -> str:
    """An input deck for equal spheres read from `data_file`, with `pair_style granular`,
    velocity-Verlet (nve/sphere) and a checked neighbour list; `body` holds the walls,
    gravity, runs and outputs of the case. `rigid`: all spheres are one rigid body (fix rigid
    single with `rigid_options`, no pair forces inside it, thermo output reduced to the step:
    a rigid body leaves the temperature compute no degrees of freedom). `newton` pair "on" or
    "off": pair forces across ranks computed once or on both sides. `clumps`: the data file's
    molecules are clumps (clump_data_text): no pair forces inside one, no integrator here (the
    case's `body` puts them under fix rigid/small)."""
    if newton not in ("on", "off"):
        raise ValueError(f"newton must be 'on' or 'off', got {newton!r}")
    motion = ("fix int all nve/sphere" if not rigid
              else f"fix body all rigid single {rigid_options}".rstrip() + "\nthermo_style custom step")
    exclude = " exclude type 1 1" if rigid else ""
    style = "sphere"
    if clumps:  # molecules of spheres, each a body that `body` puts under fix rigid/small
        motion, exclude, style = "", " exclude molecule/intra all", "hybrid sphere molecular"
    return f"""units si
atom_style {style}
atom_modify map array
boundary f f f
newton {newton}
comm_modify vel yes
read_data {data_file}
pair_style granular
pair_coeff * * {pair_law}
{motion}
timestep {dt:.12g}
neighbor {skin:.10g} bin
neigh_modify delay 0 every 1 check yes{exclude}
{body}
"""


def write_data(path, pos, vel, diameter, density, box_lo, box_hi, omega=None):
    """A LAMMPS data file (atom_style sphere) of equal spheres (spins `omega`, default 0)."""
    Path(path).write_text(data_text(pos, vel, diameter, density, box_lo, box_hi, omega))


def data_text(pos, vel, diameter, density, box_lo, box_hi, omega=None) -> str:
    """The text of write_data's file; `diameter` one for all or one per sphere."""
    omega = np.zeros((len(pos), 3)) if omega is None else np.asarray(omega, dtype=np.float64)
    n = len(pos)
    diameters = np.broadcast_to(np.asarray(diameter, dtype=np.float64), (n,))
    lines = ["LAMMPS data file written by zbgym", "", f"{n} atoms", "1 atom types", ""]
    for a, name in enumerate("xyz"):
        lines.append(f"{box_lo[a]:.10g} {box_hi[a]:.10g} {name}lo {name}hi")
    lines += ["", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {d:.10g} {density:.10g} {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}"
              for i, (p, d) in enumerate(zip(pos, diameters))]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {v[0]:.12g} {v[1]:.12g} {v[2]:.12g} {w[0]:.12g} {w[1]:.12g} {w[2]:.12g}"
              for i, (v, w) in enumerate(zip(vel, omega))]
    return "\n".join(lines) + "\n"


def run_deck(deck: str, files: dict[str, str] | None = None, ranks: int = 1, timeout: float = 1800):
    """Run an input deck in a scratch folder; returns (log text, {name: text} of files written)."""
    lmp = lmp_executable()
    if lmp is None:
        raise RuntimeError("LAMMPS is not installed: pip install 'lammps[mpi]'")
    with tempfile.TemporaryDirectory(prefix="zbgym-lammps-") as tmp:
        for name, text in (files or {}).items():
            Path(tmp, name).write_text(text)
        Path(tmp, "in.deck").write_text(deck)
        cmd = [lmp, "-in", "in.deck", "-log", "log.lammps", "-screen", "none"]
        if ranks > 1:
            cmd = [mpiexec_executable() or "mpiexec", "-n", str(ranks)] + cmd
        env = dict(os.environ, OMP_NUM_THREADS="1")
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=timeout, env=env)
        log = Path(tmp, "log.lammps").read_text() if Path(tmp, "log.lammps").exists() else ""
        if proc.returncode != 0:
            tail = "\n".join((log + proc.stdout + proc.stderr).splitlines()[-15:])
            raise RuntimeError(f"LAMMPS failed (exit {proc.returncode}):\n{tail}")
        out = {p.name: p.read_text() for p in Path(tmp).iterdir() if p.suffix in (".txt", ".dump")}
        out["stdout"] = proc.stdout  # what a deck's `shell` commands printed
    return log, out


def loop_time(log: str) -> tuple[float, int]:
    """Seconds and steps of the last `run` in a LAMMPS log."""
    m = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps", log)
    if not m:
        raise RuntimeError("no 'Loop time' line in the LAMMPS log")
    return float(m[-1][0]), int(m[-1][1])


def read_dump(text: str) -> np.ndarray:
    """Rows of the last snapshot of a `dump custom` file, sorted by atom id."""
    lines = text.splitlines()
    start = max(i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS"))
    rows = np.array([[float(x) for x in line.split()] for line in lines[start + 1:] if line.strip()])
    return rows[np.argsort(rows[:, 0])]


def drop_rebound_mm(height_mm: float, damping: str = "coeff_restitution", coefficient: float = 0.437,
                    dt: float = 5e-6, law: str | None = None) -> float:
    """Rebound of the study's sphere dropped on the study's silicone in LAMMPS (fix wall/gran,
    `hertz/material`, no friction): the greatest height of its lowest point after the first
    impact, in mm. `damping` is LAMMPS's damping model: `coeff_restitution` (EDEM's law;
    `coefficient` = e) or `viscoelastic` (`coefficient` = eta_n0, 1/(m s): the damping grows
    with the contact radius, so the restitution falls with impact speed). `law`: the whole
    wall law instead (e.g. what `zbgym export lammps` writes, without its leading `granular`)."""
    from ..dem.materials import effective_shear_modulus, effective_youngs_modulus
    from ..study import GRANULE, GRANULE_DIAMETER, SILICONE

    e_star = effective_youngs_modulus(GRANULE, SILICONE)
    g_star = effective_shear_modulus(GRANULE, SILICONE)
    e_wall, nu_wall = equivalent_wall(e_star, g_star)
    xt = tangential_damping_ratio(e_star, g_star)
    if law is None:
        law = (f"hertz/material {e_wall:.10g} {coefficient:.10g} {nu_wall:.10g} tangential mindlin NULL {xt:.10g} "
               f"0.0 damping {damping}")
    r = GRANULE_DIAMETER / 2
    h = height_mm * 1e-3
    g = 9.81
    t_end = 2.2 * math.sqrt(2 * h / g) + 0.02
    every = 10
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp, "in.data")
        write_data(data, [(0.0, 0.0, h + r)], [(0.0, 0.0, 0.0)], GRANULE_DIAMETER, GRANULE.density,
                   (-0.05, -0.05, -0.01), (0.05, 0.05, h + 0.05))
        deck = granular_deck(law, dt, 0.3 * r, f"""fix wz all wall/gran granular {law} zplane 0.0 NULL
fix g all gravity {g} vector 0 0 -1
dump d all custom {every} traj.dump id z vz
dump_modify d format float %.15g
run {int(t_end / dt)}""")
        _, files = run_deck(deck, {"in.data": data.read_text()})
    rows = [line.split() for line in files["traj.dump"].splitlines() if line and line[0].isdigit()]
    z = np.array([float(x[1]) for x in rows if len(x) == 3])
    vz = np.array([float(x[2]) for x in rows if len(x) == 3])
    touched = np.flatnonzero(z < r)
    if not len(touched):
        raise RuntimeError("LAMMPS drop: the sphere never reached the wall")
    after = np.arange(len(z)) > touched[0]
    flying = after & (z >= r)
    if not flying.any():
        return 0.0
    first = np.flatnonzero(flying)[0]
    falling = np.flatnonzero((np.arange(len(z)) > first) & (vz < 0))
    stop = falling[0] if len(falling) else len(z)
    # Between samples the flight is ballistic: the apex from the last rising sample.
    k = stop - 1
    return float((z[k] + max(vz[k], 0.0) ** 2 / (2 * g) - r) * 1e3)


def drop_measurements(damping: str = "coeff_restitution", coefficient: float = 0.437, heights_mm=None,
                      repeats: int = 5, noise_sd: float | None = None, seed: int = 0):
    """A drop measurement table (zbgym.measurements format) made by LAMMPS, not by zbgym: the
    rebound at each height (synth's default heights) plus Gaussian noise per repeat (synth's
    default s.d.)."""
    from ..synth import DEFAULT_CONDITIONS, NOISE_SD

    from ..benches.drop import IMPACT_TIME_STEP_FRACTION
    from ..dem.materials import rayleigh_time_step
    from ..study import GRANULE, GRANULE_DIAMETER

    heights = [c["drop_height_mm"] for c in DEFAULT_CONDITIONS["drop"]] if heights_mm is None else heights_mm
    # At the diagnosis's impact step throughout (LAMMPS keeps one step), so that the data hold
    # the law's physics, not a step's error: at 5e-6 s a rebound errs by up to half a standard
    # error of a 5-repeat mean.
    dt = IMPACT_TIME_STEP_FRACTION * rayleigh_time_step(GRANULE_DIAMETER / 2, GRANULE)
    values = [({"drop_height_mm": float(h)}, drop_rebound_mm(h, damping, coefficient, dt=dt)) for h in heights]
    return _repeat_table("drop", "rebound_height_mm", values, NOISE_SD["drop"] if noise_sd is None else noise_sd,
                         repeats, np.random.default_rng([seed, 5]))


def _repeat_table(test, observable, values, sd, repeats, rng):
    """Measurement rows (zbgym.measurements format): each (conditions, value) repeated with
    Gaussian noise of s.d. `sd`, clipped at zero; a value may also be a sequence, one per
    repeat (a granule that differs from repeat to repeat)."""
    import pandas as pd

    from ..measurements import condition_columns

    rows = []
    for conditions, value in values:
        per_repeat = np.broadcast_to(np.asarray(value, dtype=np.float64), (repeats,))
        for r in range(repeats):
            row = {c: math.nan for c in condition_columns()}
            row.update({"test": test, "observable": observable, "kind": "repeat", "sd": math.nan, "n": 1,
                        "value": max(0.0, per_repeat[r] + sd * rng.standard_normal()), "repeat": r + 1, **conditions})
            rows.append(row)
    return pd.DataFrame(rows)


def clump_drop_rebound_mm(height_mm: float, aspect_ratio: float, quaternion, spheres: int = 3, e: float = 0.437,
                          time_step_fraction: float | None = None) -> float:
    """The drop bench with a clump in LAMMPS: zbgym's clump of `spheres` overlapping spheres
    on a line (zbgym.granule, the study's volume-equivalent diameter, length/width
    `aspect_ratio`) turned by `quaternion`, released at rest with its lowest point
    `height_mm` above the silicone; the rebound of the lowest point, in mm, by the bench's
    definition (zbgym.benches.drop). The clump is `fix rigid single`, its mass and inertia
    those of the union of its spheres (`infile`: LAMMPS would count the overlaps twice),
    gravity on the body through `fix rigid ... gravity`, the sheet `fix wall/gran` with the
    drop's law (e_pw = e, no friction). Time step: the fraction of the sphere's Rayleigh step
    (default: the drop's impact step, drop.IMPACT_TIME_STEP_FRACTION, throughout)."""
    from dataclasses import replace

    from ..benches.drop import IMPACT_TIME_STEP_FRACTION
    from ..dem.materials import effective_shear_modulus, effective_youngs_modulus, rayleigh_time_step
    from ..granule import rotation_matrix
    from ..study import GRANULE, SILICONE, STUDY_GRANULE

    granule = replace(STUDY_GRANULE, aspect_ratio=float(aspect_ratio), spheres=int(spheres))
    if granule.is_sphere:
        raise ValueError("clump_drop_rebound_mm needs a clump: aspect_ratio > 1 and spheres >= 2")
    q = np.asarray(quaternion, dtype=np.float64)
    q = q / np.linalg.norm(q)
    d = granule.diameter
    offsets, radii = granule.spheres_at(d, q)
    r = float(radii[0])
    body = granule.body((0.0, 0.0, 0.0), 0, d, q)
    rot = rotation_matrix(q)
    inertia = rot @ body.inertia @ rot.T  # world frame, as infile wants it
    h = height_mm * 1e-3
    com = np.array([0.0, 0.0, h - float(np.min(offsets[:, 2] - radii))])
    e_star = effective_youngs_modulus(GRANULE, SILICONE)
    g_star = effective_shear_modulus(GRANULE, SILICONE)
    e_wall, nu_wall = equivalent_wall(e_star, g_star)
    law = (f"hertz/material {e_wall:.10g} {e:.10g} {nu_wall:.10g} tangential mindlin NULL "
           f"{tangential_damping_ratio(e_star, g_star):.10g} 0.0 damping coeff_restitution")
    fraction = IMPACT_TIME_STEP_FRACTION if time_step_fraction is None else time_step_fraction
    dt = fraction * rayleigh_time_step(r, GRANULE)
    g = 9.81
    every = 10  # steps between samples; the apex of the lowest point moves < 1 um between them
    chunk = 20  # the bench looks at the state every 20 steps (drop._CHUNK)
    t_end = 2.2 * math.sqrt(2 * h / g) + 0.05
    # Without friction the sheet pushes only along z: the clump never moves sideways, so a
    # narrow box (LAMMPS's neighbour bins fill the whole box).
    lo, hi = (-0.03, -0.03, -0.01), (0.03, 0.03, h + 0.05)
    i = inertia
    infile = (f"1\n1 {body.mass:.17g} {com[0]:.17g} {com[1]:.17g} {com[2]:.17g} {i[0, 0]:.17g} {i[1, 1]:.17g} "
              f"{i[2, 2]:.17g} {i[0, 1]:.17g} {i[0, 2]:.17g} {i[1, 2]:.17g} 0 0 0 0 0 0 0 0 0\n")
    data = data_text(com + offsets, np.zeros((len(radii), 3)), 2 * r, GRANULE.density, lo, hi)
    # Gravity on the body at its centre of mass (an empty group for fix gravity): on the atoms
    # it would act with their summed, overlap-counted mass.
    deck = granular_deck(law, dt, 0.3 * r, f"""group none empty
fix g none gravity {g} vector 0 0 -1
fix wz all wall/gran granular {law} zplane 0.0 NULL
variable zl atom z-radius
compute low all reduce min v_zl
fix out all print {every} "$(step) $(c_low:%.15g) $(f_body[1][6]:%.15g) $(f_body[1][3]:%.15g)" file traj.txt screen no
run {int(t_end / dt)}""", rigid=True, rigid_options="infile body.txt gravity g")
    _, files = run_deck(deck, {"in.data": data, "body.txt": infile})
    rows = np.array([[float(x) for x in line.split()] for line in files["traj.txt"].splitlines()
                     if line and line[0].isdigit()])
    step, low, vz, zc = rows.T
    reach = granule.bounding_radius(d)
    # The bench's procedure on the sampled path: at each look (every `chunk` steps) a touch
    # (lowest point below the sheet), then the first look clear of it: moving up, the apex
    # follows; already falling, no rebound.
    looks = np.flatnonzero(step % chunk == 0)
    touched = looks[low[looks] < 0.0]
    if not len(touched):
        raise RuntimeError("LAMMPS clump drop: the clump never reached the sheet")
    clear = looks[(looks > touched[0]) & (low[looks] >= 0.0)]
    if not len(clear):
        raise RuntimeError("LAMMPS clump drop: the clump did not leave the sheet in the time run")
    k = clear[0]
    if vz[k] <= 0.0:
        return 0.0
    best, apex = low[k], zc[k]
    for n in range(k + 1, len(step)):
        if low[n] < 0.0:
            break
        best, apex = max(best, low[n]), max(apex, zc[n])
        if vz[n] < 0.0 and zc[n] < apex - reach:
            break
    return float(best * 1e3)


def clump_drop_measurements(aspect_ratio: float = 1.5, spheres: int = 3, e: float = 0.437, heights_mm=None,
                            repeats: int = 5, noise_sd: float | None = None, seed: int = 0):
    """A drop measurement table made by LAMMPS with a clump (clump_drop_rebound_mm): a new
    uniformly random orientation for every repeat at every height (synth's default heights),
    plus Gaussian noise per repeat (synth's default s.d.)."""
    from ..granule import random_quaternion
    from ..synth import DEFAULT_CONDITIONS, NOISE_SD

    heights = [c["drop_height_mm"] for c in DEFAULT_CONDITIONS["drop"]] if heights_mm is None else heights_mm
    turns = np.random.default_rng([seed, 7])
    values = [({"drop_height_mm": float(h)},
               [clump_drop_rebound_mm(h, aspect_ratio, random_quaternion(turns), spheres, e) for _ in range(repeats)])
              for h in heights]
    return _repeat_table("drop", "rebound_height_mm", values, NOISE_SD["drop"] if noise_sd is None else noise_sd,
                         repeats, np.random.default_rng([seed, 5]))


def bed_deck(sim, steps: int, newton: str = "on") -> tuple[str, str]:
    """(deck, data file name) of the speed race's settled bed (zbgym.dem.scenes.bed_simulation)
    as a LAMMPS user would set it up: the same law (sds rolling at type A's steady torque),
    skin and time step, the bed's floor and side walls as `wall/gran` planes, ranks side by
    side (`processors * * 1`: a split in z would give the upper rank an almost empty half),
    `newton` pair on (LAMMPS's default) or off; 500 warm-up steps, then `steps` timed ones."""
    from ..dem.materials import effective_shear_modulus, effective_youngs_modulus
    from ..dem.scenes import BED_INTERACTION, BED_MATERIAL

    side = float(sim.w_geom0[2, 0])  # the +x wall
    m = BED_MATERIAL
    xt = tangential_damping_ratio(effective_youngs_modulus(m, m), effective_shear_modulus(m, m))
    e, mu, mu_r = BED_INTERACTION.restitution, BED_INTERACTION.static_friction, BED_INTERACTION.rolling_friction
    # sds saturates at mu_roll R_eff F_n: R_eff = R/2 between equal spheres, R on a wall.
    law_pp = granular_law(m.youngs_modulus, e, m.poisson_ratio, xt, mu, 2 * mu_r, 1000.0, 0.0)
    law_w = granular_law(m.youngs_modulus, e, m.poisson_ratio, xt, mu, mu_r, 1000.0, 0.0)
    data = "bed.data"
    deck = granular_deck(law_pp, sim.dt, sim.skin, f"""fix wz all wall/gran granular {law_w} zplane 0.0 NULL
fix wx all wall/gran granular {law_w} xplane 0.0 {side}
fix wy all wall/gran granular {law_w} yplane 0.0 {side}
fix g all gravity 9.81 vector 0 0 -1
thermo 1000
run 500
run {steps}""", data_file=data, newton=newton)
    # ranks side by side: the processor grid is set before the box is read
    deck = deck.replace("read_data", "processors * * 1\nread_data", 1)
    return deck, data


def bed_box(sim):
    """The bed's walls in x and y, and z from just below the floor to 3 diameters above the
    highest granule: the box a LAMMPS user would give a settled bed (not the zbgym domain's
    empty headroom, which would leave a rank split in z nearly idle)."""
    from ..dem.scenes import BED_DIAMETER

    side = float(sim.w_geom0[2, 0])
    pad = 0.5 * BED_DIAMETER
    top = float(sim.b_pos[:, 2].max()) + 3 * BED_DIAMETER
    return (-pad, -pad, -pad), (side + pad, side + pad, top)


def bed_run(sim, steps: int, ranks: int, newton: str = "on") -> dict:
    """bed_deck(sim) run in LAMMPS from the bed's positions and velocities: particle-steps per
    second of the timed run (LAMMPS's own "Loop time"), its version, atoms, processor grid,
    box and deck, and the granules' positions at the end (id-sorted, as zbgym's)."""
    from ..dem.scenes import BED_DIAMETER, BED_MATERIAL

    deck, data = bed_deck(sim, steps, newton)
    deck += "\nwrite_dump all custom final.dump id x y z modify format float %.12g\n"
    lo, hi = bed_box(sim)
    log, out = run_deck(deck, {data: data_text(sim.b_pos, sim.b_vel, BED_DIAMETER, BED_MATERIAL.density, lo, hi)},
                        ranks=ranks)
    seconds, n = loop_time(log)
    version = next((line.strip() for line in log.splitlines() if line.startswith("LAMMPS (")), "LAMMPS (unknown)")
    atoms = re.findall(r"(\d+) atoms", log)
    grid = re.findall(r"(\d+ by \d+ by \d+) MPI processor grid", log)
    return {"rate": len(sim.b_pos) * n / seconds, "steps": n, "version": version,
            "atoms": int(atoms[-1]) if atoms else None, "grid": grid[-1] if grid else None,
            "box": [list(lo), list(hi)], "deck": deck, "positions": read_dump(out["final.dump"])[:, 1:4]}


def repose_deck(setup, ranks_side_by_side: bool = True, newton: str = "off",
                laws: tuple[str, str] | None = None) -> tuple[str, dict[str, str]]:
    """The repose test of `setup` (zbgym.benches.repose.prepare) as a LAMMPS deck and its data
    file: the same granules at the same places, the same laws (particle-particle and
    particle-silicone), time step, skin and stiffness; the same procedure: settle the fill
    until still (mean kinetic energy per granule below 1 mm/s's, checked every 10 ms, at least
    0.1 s), lift the cylinder until its rim clears every granule inside it, stop it, settle
    again. Spheres are atoms; clumps (one sphere count, a shape's) are molecules under fix
    rigid/small (clump_data_text). The sheet and the cylinder are `wall/gran/region` walls (a block, a tube with open
    ends) with the particle-silicone law; rolling is `sds` (its saturation matches type A in
    steady rolling); "still" counts translational plus rotational energy, as zbgym does.
    `newton` as in granular_deck. `laws`: the (pair, wall) laws as `pair_coeff` and
    `wall/gran granular` write them, for a material card's deck (zbgym.export.contact_laws);
    by default the bed race's (sds at a fixed stiffness, undamped). Returns (deck, {file name:
    text}); the deck writes `final.dump` (id x y z radius)."""
    from ..benches.repose import MAX_SETTLE_TIME, MIN_PHASE_TIME
    from ..study import GRANULE_ID, SILICONE_ID

    sim = setup.sim
    clumps = not np.all(sim.b_inv_i_sphere > 0)
    if clumps and len(np.unique(np.diff(sim.b_sph_start))) != 1:
        raise ValueError("the LAMMPS repose deck writes clumps of one sphere count (a shape template)")
    if sim.config.law.rolling != "A" or sim.config.law.normal != "hertz" or sim.config.law.damping != "coeff_restitution":
        raise ValueError("the LAMMPS repose deck maps zbgym's default law only (Hertz, restitution damping, type A)")
    t, g, w = sim.table, GRANULE_ID, SILICONE_ID
    granule = sim.materials[g]
    r = float(sim.s_radius.max())  # the box and its margins: the largest sphere
    # sds saturates at mu_roll R_eff F_n: R_eff = R/2 between equal spheres, R on a wall.
    law_pp = granular_law(granule.youngs_modulus, t.restitution[g, g], granule.poisson_ratio,
                          tangential_damping_ratio(t.e_star[g, g], t.g_star[g, g]), t.mu_s[g, g],
                          2 * t.mu_r[g, g], 1000.0, 0.0)
    e_wall, nu_wall = equivalent_wall(t.e_star[g, w], t.g_star[g, w])
    law_w = granular_law(e_wall, t.restitution[g, w], nu_wall, tangential_damping_ratio(t.e_star[g, w], t.g_star[g, w]),
                         t.mu_s[g, w], t.mu_r[g, w], 1000.0, 0.0)
    if laws is not None:
        law_pp, law_w = laws
    half = float(sim.w_geom0[1, 9])  # the sheet's half side
    # Granules that fall off the sheet leave the box below it and are dropped ("lost"), as
    # zbgym drops those 2 radii below the sheet.
    lo = (-half - 0.05, -half - 0.05, -2 * r)
    hi = (half + 0.05, half + 0.05, float(sim.s_pos[:, 2].max()) + 4 * r)
    data = "fill.data"
    files = {}
    if clumps:
        # Each clump a molecule of its spheres under fix rigid/small, its mass, centre and
        # inertia those of the union (body.txt; summed over its atoms LAMMPS would count the
        # spheres' overlaps twice), gravity on the body at its centre (rigid/small's keyword,
        # the gravity fix itself on an empty group). A clump that falls off the sheet leaves
        # whole: fix evaporate takes its molecule once an atom is 2 radii below the sheet
        # (zbgym takes it once its centre is), and the box reaches below that.
        lo = (lo[0], lo[1], -2 * r - 0.05)
        text, files["body.txt"] = clump_data_text(sim, lo, hi)
        per = int(sim.b_sph_start[1] - sim.b_sph_start[0])
        gravity = ("group none empty\nfix g none gravity 9.81 vector 0 0 -1\n"
                   "fix move all rigid/small molecule infile body.txt gravity g\n"
                   f"region below block INF INF INF INF INF {-2 * r:.10g} units box\n"
                   f"fix gone all evaporate {setup.check_steps} 1000000000 below 1 molecule yes")
        energy = ("compute kin all ke/rigid move\ncompute rot all erotate/rigid move\n"
                  f"variable ke_each equal (c_kin+c_rot)/(atoms/{per})")
    else:
        text = data_text(sim.b_pos, sim.b_vel, 2 * sim.s_radius, granule.density, lo, hi)
        gravity = "fix g all gravity 9.81 vector 0 0 -1"
        energy = "compute kin all ke\ncompute rot all erotate/sphere\nvariable ke_each equal (c_kin+c_rot)/atoms"
    n_check = setup.check_steps
    n_min = int(math.ceil(MIN_PHASE_TIME / sim.dt))
    n_max = int(math.ceil(MAX_SETTLE_TIME / sim.dt))
    rc, lift = setup.cylinder_radius, setup.lift_speed
    settle = f"""run {n_min}
fix still all halt {n_check} v_ke_each < {setup.still_ke:.10g} error continue
run {n_max - n_min}
unfix still"""
    body = f"""{gravity}
region sheet block {-half:.10g} {half:.10g} {-half:.10g} {half:.10g} -0.01 0.0 side out units box
fix sheet all wall/gran/region granular {law_w} region sheet
variable t_lift equal 1e30
variable dz equal {lift:.10g}*(time>v_t_lift)*(time-v_t_lift)
region tube cylinder z 0 0 {rc:.10g} 0 {setup.tube_height:.10g} side in open 1 open 2 move NULL NULL v_dz units box
fix lining all wall/gran/region granular {law_w} region tube
{energy}
variable inside atom (x*x+y*y)<({rc:.10g}+radius)^2
variable top_in atom v_inside*(z+radius)
compute top all reduce max v_top_in
variable cleared equal v_dz>c_top
thermo {n_check}
thermo_style custom step time atoms v_ke_each v_dz c_top
thermo_modify lost ignore
# fill: settle until still
{settle}
# lift until the rim clears every granule inside, then stop the cylinder
variable t_lift equal $(time)
fix rim all halt {n_check} v_cleared > 0.5 error continue
run 100000000
unfix rim
variable dz equal $(v_dz)
# pile: settle until still
{settle}
write_dump all custom final.dump id x y z radius modify format float %.12g
"""
    deck = granular_deck(law_pp, sim.dt, sim.skin, body, data_file=data, newton=newton, clumps=clumps)
    if ranks_side_by_side:
        deck = deck.replace("read_data", "processors * * 1\nread_data", 1)
    return deck, {data: text, **files}


def clump_data_text(sim, box_lo, box_hi) -> tuple[str, str]:
    """(data file, fix rigid/small infile) of `sim`'s bodies as clumps: atom_style hybrid sphere
    molecular, each sphere an atom of its body's molecule, at its place and with its velocity
    (the body's at the sphere) and spin (the body's); an atom's density is its body's mass over
    its spheres' summed volume (the per-atom masses are not the body's: the infile holds the
    union's mass, centre and world inertia, velocity and angular momentum)."""
    from ..dem.simulation import _quat_matrix

    nb, ns = sim.n_bodies, len(sim.s_radius)
    vol = 4.0 / 3.0 * np.pi * sim.s_radius**3
    body_vol = np.bincount(sim.s_body, weights=vol, minlength=nb)
    density = sim.b_mass[sim.s_body] / body_vol[sim.s_body]
    arm = sim.s_pos - sim.b_pos[sim.s_body]
    w = sim.b_omega[sim.s_body]
    vel = sim.b_vel[sim.s_body] + np.cross(w, arm)
    lines = ["LAMMPS data file written by zbgym (clumps)", "", f"{ns} atoms", "1 atom types", ""]
    for a, name in enumerate("xyz"):
        lines.append(f"{box_lo[a]:.10g} {box_hi[a]:.10g} {name}lo {name}hi")
    lines += ["", "Atoms # hybrid", ""]
    lines += [f"{i + 1} 1 {p[0]:.12g} {p[1]:.12g} {p[2]:.12g} {2 * sim.s_radius[i]:.12g} {density[i]:.12g} "
              f"{sim.s_body[i] + 1}" for i, p in enumerate(sim.s_pos)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {v[0]:.12g} {v[1]:.12g} {v[2]:.12g} {o[0]:.12g} {o[1]:.12g} {o[2]:.12g}"
              for i, (v, o) in enumerate(zip(vel, w))]
    rows = [str(nb)]
    for b in range(nb):
        R = _quat_matrix(sim.b_quat[b])
        i = R @ np.linalg.inv(sim.b_inv_inertia[b]) @ R.T
        x, v, L = sim.b_pos[b], sim.b_vel[b], sim.b_angmom[b]
        rows.append(f"{b + 1} {sim.b_mass[b]:.17g} {x[0]:.17g} {x[1]:.17g} {x[2]:.17g} {i[0, 0]:.17g} {i[1, 1]:.17g} "
                    f"{i[2, 2]:.17g} {i[0, 1]:.17g} {i[0, 2]:.17g} {i[1, 2]:.17g} {v[0]:.17g} {v[1]:.17g} {v[2]:.17g} "
                    f"{L[0]:.17g} {L[1]:.17g} {L[2]:.17g} 0 0 0")
    return "\n".join(lines) + "\n", "\n".join(rows) + "\n"


def repose_run(setup, ranks: int = 2, newton: str = "off") -> dict:
    """Run `repose_deck(setup)` in LAMMPS: wall seconds (the sum of its runs' loop times),
    steps, particle-steps, the height the cylinder was lifted, the granules left, and the
    angle of repose of its final pile measured as zbgym measures its own (benches.silhouette).
    The deck has no strike-off: a fill given by its height (setup.levelled) is refused."""
    from ..benches import silhouette

    if setup.levelled:
        raise ValueError("the LAMMPS repose deck fills a counted n_granules; a fill given by fill_height_mm "
                         "(struck off at the rim in zbgym) is not scripted")

    deck, files = repose_deck(setup, newton=newton)
    log, out = run_deck(deck, files, ranks=ranks, timeout=3600)
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms", log)
    rows = read_dump(out["final.dump"])
    views = silhouette.measure(rows[:, 1:4], rows[:, 4])  # each sphere's radius (id x y z radius)
    version = next((line.strip() for line in log.splitlines() if line.startswith("LAMMPS (")), "LAMMPS (unknown)")
    lifted = re.findall(r"^variable dz equal ([0-9.eE+-]+)\s*$", log, flags=re.M)
    return {"lifted_mm": float(lifted[-1]) * 1e3 if lifted else math.nan,
            "seconds": float(sum(float(t) for t, _, _ in loops)), "steps": int(sum(int(n) for _, n, _ in loops)),
            "particle_steps": int(sum(int(n) * int(a) for _, n, a in loops)),
            "granules": len(rows), "angle_deg": float(np.mean([v.angle_deg for v in views])),
            "ranks": ranks, "version": version, "deck": deck}


def roll_distance_mm(slope_angle_deg: float = 45.0, slope_length_mm: float = 40.0, mu_r: float = 0.0136,
                     e: float = 0.437, mu_s: float = 0.758, k_roll: float = 1000.0, dt: float | None = None,
                     run_time: float = 20.0) -> float:
    """The roll bench in LAMMPS, with LAMMPS's own rolling law: the study's sphere released at
    rest on a silicone slope `slope_length_mm` above its foot rolls down onto the flat sheet
    and stops; the distance from the foot to its final contact point, in mm. The slope is a
    `wall/gran/region` plane through the foot, the sheet a `wall/gran` plane; rolling is `sds`
    (a spring of stiffness k_roll, N/m, saturating at mu_roll R F_n): in steady rolling the
    same torque as zbgym's type A, elastic below it, so data that zbgym's law did not make."""
    from ..dem.materials import effective_shear_modulus, effective_youngs_modulus, rayleigh_time_step
    from ..study import GRANULE, GRANULE_DIAMETER, SILICONE

    r = GRANULE_DIAMETER / 2
    e_star = effective_youngs_modulus(GRANULE, SILICONE)
    g_star = effective_shear_modulus(GRANULE, SILICONE)
    e_wall, nu_wall = equivalent_wall(e_star, g_star)
    law = granular_law(e_wall, e, nu_wall, tangential_damping_ratio(e_star, g_star), mu_s, mu_r, k_roll, 0.0)
    dt = 0.2 * rayleigh_time_step(r, GRANULE) if dt is None else dt
    b = math.radians(slope_angle_deg)
    length = slope_length_mm * 1e-3
    down = np.array([math.cos(b), 0.0, -math.sin(b)])
    normal = np.array([math.sin(b), 0.0, math.cos(b)])
    start = -down * length + normal * r
    lo = (-length - 0.05, -0.5, -0.01)
    hi = (5.0, 0.5, float(start[2]) + 0.05)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp, "in.data")
        write_data(data, [tuple(start)], [(0.0, 0.0, 0.0)], GRANULE_DIAMETER, GRANULE.density, lo, hi)
        deck = granular_deck(law, dt, 0.3 * r, f"""fix sheet all wall/gran granular {law} zplane 0.0 NULL
region slope plane 0 0 0 {normal[0]:.12g} 0 {normal[2]:.12g} side in units box
fix face all wall/gran/region granular {law} region slope
fix g all gravity 9.81 vector 0 0 -1
run {int(run_time / dt)}
write_dump all custom final.txt id x y z vx vy vz modify format float %.15g""")
        _, files = run_deck(deck, {"in.data": data.read_text()})
    row = read_dump(files["final.txt"])[0]
    if math.hypot(*row[4:7]) > 1e-4:
        raise RuntimeError(f"LAMMPS roll: the sphere still moves at {math.hypot(*row[4:7]):.3g} m/s after {run_time:g} s")
    return float(row[1] * 1e3)


def roll_measurements(mu_r: float = 0.0136, k_roll: float = 1000.0, lengths_mm=None, repeats: int = 5,
                      noise_sd: float | None = None, seed: int = 0):
    """A roll measurement table (zbgym.measurements format) made by LAMMPS with `sds` rolling,
    not by zbgym: the distance at each slope length (synth's default conditions) plus Gaussian
    noise per repeat (synth's default s.d.)."""
    from ..synth import DEFAULT_CONDITIONS, NOISE_SD

    lengths = [c["slope_length_mm"] for c in DEFAULT_CONDITIONS["roll"]] if lengths_mm is None else lengths_mm
    values = [({"slope_length_mm": float(x), "slope_angle_deg": 45.0},
               roll_distance_mm(slope_length_mm=x, mu_r=mu_r, k_roll=k_roll)) for x in lengths]
    return _repeat_table("roll", "rolling_distance_mm", values, NOISE_SD["roll"] if noise_sd is None else noise_sd,
                         repeats, np.random.default_rng([seed, 6]))
