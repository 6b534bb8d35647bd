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


def granular_deck(pair_law, dt, skin, body="", data_file="in.data") -> str:
    """An input deck for equal spheres read from `data_file`, with `pair_style granular`,
    velocity-Verlet (nve/sphere) and a checked neighbour list; `body` holds the walls,
    gravity, runs and outputs of the case."""
    return f"""units si
atom_style sphere
atom_modify map array
boundary f f f
newton off
comm_modify vel yes
read_data {data_file}
pair_style granular
pair_coeff * * {pair_law}
fix int all nve/sphere
timestep {dt:.12g}
neighbor {skin:.10g} bin
neigh_modify delay 0 every 1 check yes
{body}
"""


def write_data(path, pos, vel, diameter, density, box_lo, box_hi):
    """A LAMMPS data file (atom_style sphere) of equal spheres."""
    n = len(pos)
    lines = ["LAMMPS data file written by zbgym", "", f"{n} atoms", "1 atom types", ""]
    for a, name in enumerate("xyz"):
        lines.append(f"{box_lo[a]:.10g} {box_hi[a]:.10g} {name}lo {name}hi")
    lines += ["", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {diameter:.10g} {density:.10g} {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}"
              for i, p in enumerate(pos)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {v[0]:.12g} {v[1]:.12g} {v[2]:.12g} 0 0 0" for i, v in enumerate(vel)]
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
