"""The rotating drum against LAMMPS: the same granules at the same places in a closed drum (axis
y), the same laws, time step and skin, settled for the same time and turned at the same rate;
the dynamic angle of repose of the free surface read the same way from both engines' frames.

zbgym's drum is the shipped mesh (a 128-gon with its end plates, zbgym.scene.examples); LAMMPS's
is a `wall/gran/region` cylinder with its caps, turned by `rotate`. Rolling is `sds` in LAMMPS
(its saturation is type A in steady rolling), as in the repose deck (zbgym.verify.lammps).

    python scripts/drum_vs_lammps.py [--rpm 10,20] [--granules 4000] [--duration 3] [--frames 12] [--json]
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..dem.model import equivalent_wall, tangential_damping_ratio
from ..scene.examples import drum_scene
from .lammps import data_text, granular_deck, granular_law, read_dump, run_deck

SETTLE = 0.3  # s before the drum turns
FRAMES = 12  # frames read, spread over the last third of the run
SURFACE_BINS = 12  # bins across the middle of the free surface


def surface_angle(pos: np.ndarray, radius: float) -> float:
    """The dynamic angle of repose (deg) of a drum's bed (axis y): the top granule's height in
    SURFACE_BINS bins of x across the middle 60 % of the surface's width, a straight line fitted
    through them."""
    x, z = pos[:, 0], pos[:, 2]
    lo, hi = np.quantile(x, 0.2), np.quantile(x, 0.8)
    edges = np.linspace(lo, hi, SURFACE_BINS + 1)
    xs, zs = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (x >= a) & (x < b)
        if inside.sum() >= 3:
            top = np.argsort(z[inside])[-3:]  # the mean of the top three: one loose granule does not set it
            xs.append(float(np.mean(x[inside][top])))
            zs.append(float(np.mean(z[inside][top])) + radius)
    if len(xs) < 4:
        return math.nan
    slope = np.polyfit(xs, zs, 1)[0]
    return math.degrees(math.atan(abs(slope)))


def _frames_times(duration: float, frames: int = FRAMES) -> np.ndarray:
    return SETTLE + duration * (2 / 3 + np.arange(1, frames + 1) / (3 * frames))


def zbgym_drum(rpm: float, granules: int, duration: float, seed: int = 0, frames: int = FRAMES) -> dict:
    scene = drum_scene(rpm=rpm, count=granules, settle=SETTLE, duration=duration, seed=seed)
    sim = scene.build()
    start = sim.b_pos.copy()
    t0 = time.perf_counter()
    sim.run(int(round(SETTLE / sim.dt)))
    scene._start_motions(sim)
    angles = []
    for t in _frames_times(duration, frames):
        sim.run(int(round((t - sim.time) / sim.dt)))
        angles.append(surface_angle(sim.b_pos, float(sim.s_radius[0])))
    return {"angles_deg": angles, "angle_deg": float(np.mean(angles)), "seconds": time.perf_counter() - t0,
            "scene": scene, "sim_start": start, "dt": sim.dt, "skin": sim.skin}


def lammps_drum_deck(scene, start: np.ndarray, dt: float, skin: float, rpm: float, duration: float,
                     frames: int = FRAMES) -> tuple[str, dict]:
    """The drum of `scene` (zbgym.scene.examples.drum_scene, built) as a LAMMPS deck and its data file."""
    sim = scene.sim
    t, g = sim.table, 0
    w = next(k for k, m in enumerate(sim.materials) if m.name == "steel")
    granule = sim.materials[g]
    r = float(sim.s_radius[0])
    if not (np.all(sim.b_inv_i_sphere > 0) and np.ptp(sim.s_radius) == 0.0):
        raise ValueError("the LAMMPS drum deck needs equal spheres")
    # sds saturates at mu_roll R_eff F_n: R_eff = R/2 between equal spheres, R on a wall.
    law_pp = granular_law(granule.youngs_modulus, t.restitution[g, g], granule.poisson_ratio,
                          tangential_damping_ratio(t.e_star[g, g], t.g_star[g, g]), t.mu_s[g, g], 2 * t.mu_r[g, g],
                          1000.0, 0.0)
    e_wall, nu_wall = equivalent_wall(t.e_star[g, w], t.g_star[g, w])
    law_w = granular_law(e_wall, t.restitution[g, w], nu_wall, tangential_damping_ratio(t.e_star[g, w], t.g_star[g, w]),
                         t.mu_s[g, w], t.mu_r[g, w], 1000.0, 0.0)
    drum = scene.meshes[0][0]
    radius = float(np.max(np.hypot(drum.vertices[:, 0], drum.vertices[:, 2])))
    half = float(np.max(drum.vertices[:, 1]))
    omega = rpm * 2 * math.pi / 60
    lo, hi = (-radius - 0.01, -half - 0.01, -radius - 0.01), (radius + 0.01, half + 0.01, radius + 0.01)
    runs, now = [], SETTLE
    for tf in _frames_times(duration, frames):
        runs.append(int(round((tf - now) / dt)))
        now += runs[-1] * dt
    frames = "\n".join(f"run {n}\nwrite_dump all custom frame{k}.dump id x y z modify format float %.12g"
                       for k, n in enumerate(runs))
    body = f"""fix g all gravity 9.81 vector 0 0 -1
variable t0 equal 1e30
variable theta equal {omega:.12g}*(time>v_t0)*(time-v_t0)
region drum cylinder y 0 0 {radius:.10g} {-half:.10g} {half:.10g} side in rotate v_theta 0 0 0 0 1 0 units box
fix lining all wall/gran/region granular {law_w} region drum
thermo 1000
run {int(round(SETTLE / dt))}
variable t0 equal $(time)
{frames}
"""
    deck = granular_deck(law_pp, dt, skin, body, data_file="drum.data")
    return deck, {"drum.data": data_text(start, np.zeros_like(start), 2 * r, granule.density, lo, hi)}


def race(rpms=(10.0, 20.0), granules: int = 4000, duration: float = 3.0, seed: int = 0, frames: int = FRAMES) -> dict:
    out = []
    for rpm in rpms:
        z = zbgym_drum(rpm, granules, duration, seed, frames)
        deck, files = lammps_drum_deck(z["scene"], z["sim_start"], z["dt"], z["skin"], rpm, duration, frames)
        t0 = time.perf_counter()
        log, got = run_deck(deck, files, timeout=3600)
        lmp_s = time.perf_counter() - t0
        r = float(z["scene"].sim.s_radius[0])
        angles = [surface_angle(read_dump(got[f"frame{k}.dump"])[:, 1:4], r) for k in range(frames)]
        out.append({"rpm": rpm, "zbgym_angle_deg": z["angle_deg"], "zbgym_angles_deg": z["angles_deg"],
                    "lammps_angle_deg": float(np.mean(angles)), "lammps_angles_deg": angles,
                    "difference_deg": z["angle_deg"] - float(np.mean(angles)),
                    # the difference's standard error, from each engine's frame-to-frame scatter
                    "difference_se_deg": float(np.sqrt(np.var(z["angles_deg"], ddof=1) / frames
                                                       + np.var(angles, ddof=1) / frames)),
                    "zbgym_s": z["seconds"], "lammps_s": lmp_s})
    return {"granules": granules, "duration_s": duration, "settle_s": SETTLE, "frames": frames, "rates": out,
            "max_abs_difference_deg": float(max(abs(r["difference_deg"]) for r in out))}
