"""Run the same systems in LAMMPS (GRANULAR package, PyPI `lammps[mpi]`), the independent
engine zbgym is checked against (SPEC section 6).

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


def lmp_executable() -> str | None:
    """Path of `lmp` next to this interpreter or on PATH, or None when LAMMPS is not installed."""
    here = Path(sys.executable).parent / "lmp"
    if here.exists():
        return str(here)
    return shutil.which("lmp")


def mpiexec_executable() -> str | None:
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else shutil.which("mpiexec")


def tangential_damping_ratio(e_star: float, g_star: float) -> float:
    """LAMMPS's xt that reproduces EDEM's tangential damping: sqrt(S_t / S_n) = sqrt(4 G*/E*)."""
    return float(np.sqrt(4.0 * g_star / e_star))


def granular_law(E, e, nu, xt, mu, mu_roll=0.0, k_roll=0.0, gamma_roll=0.0) -> str:
    law = (f"hertz/material {E:.10g} {e:.10g} {nu:.10g} tangential mindlin NULL {xt:.10g} {mu:.10g} "
           f"damping coeff_restitution")
    if mu_roll > 0.0:
        law += f" rolling sds {k_roll:.10g} {gamma_roll:.10g} {mu_roll:.10g}"
    return law


def granular_deck(pair_law, dt, skin, body="", data_file="in.data", rigid=False) -> str:
    """An input deck for equal spheres read from `data_file`, with `pair_style granular`,
    velocity-Verlet (nve/sphere) and a checked neighbour list; `body` holds the walls,
    gravity, runs and outputs of the case. `rigid`: all spheres are one rigid body (fix rigid
    single, no pair forces inside it, thermo output reduced to the step: a rigid body leaves
    the temperature compute no degrees of freedom)."""
    motion = "fix int all nve/sphere" if not rigid else "fix body all rigid single\nthermo_style custom step"
    exclude = " exclude type 1 1" if rigid else ""
    return f"""units si
atom_style sphere
atom_modify map array
boundary f f f
newton off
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
    omega = np.zeros((len(pos), 3)) if omega is None else np.asarray(omega, dtype=np.float64)
    n = len(pos)
    lines = ["LAMMPS data file written by zbgym", "", f"{n} atoms", "1 atom types", ""]
    for a, name in enumerate("xyz"):
        lines.append(f"{box_lo[a]:.10g} {box_hi[a]:.10g} {name}lo {name}hi")
    lines += ["", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {diameter:.10g} {density:.10g} {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}"
              for i, p in enumerate(pos)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {v[0]:.12g} {v[1]:.12g} {v[2]:.12g} {w[0]:.12g} {w[1]:.12g} {w[2]:.12g}"
              for i, (v, w) in enumerate(zip(vel, omega))]
    Path(path).write_text("\n".join(lines) + "\n")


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


def equivalent_wall(e_star: float, g_star: float) -> tuple[float, float]:
    """(E, nu) of a `fix wall/gran` whose contact with a particle of the same (E, nu) has the
    given E* and G*: LAMMPS's wall takes the particle's own values, E* = E / (2 (1 - nu^2)),
    G* = E / (4 (1 + nu) (2 - nu)); their ratio fixes nu."""
    r = g_star / e_star
    nu = (4 * r - 1) / (2 * r - 1)
    return 2 * (1 - nu * nu) * e_star, nu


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
    import pandas as pd

    from ..measurements import condition_columns
    from ..synth import DEFAULT_CONDITIONS, NOISE_SD

    heights = [c["drop_height_mm"] for c in DEFAULT_CONDITIONS["drop"]] if heights_mm is None else heights_mm
    sd = NOISE_SD["drop"] if noise_sd is None else noise_sd
    rng = np.random.default_rng([seed, 5])
    rows = []
    for h in heights:
        value = drop_rebound_mm(h, damping, coefficient)
        for r in range(repeats):
            row = {c: math.nan for c in condition_columns()}
            row.update({"test": "drop", "observable": "rebound_height_mm", "kind": "repeat", "sd": math.nan, "n": 1,
                        "value": max(0.0, value + sd * rng.standard_normal()), "repeat": r + 1,
                        "drop_height_mm": float(h)})
            rows.append(row)
    return pd.DataFrame(rows)
