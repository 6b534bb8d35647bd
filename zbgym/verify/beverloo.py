"""The hopper scene against Beverloo's correlation, W = C rho_b sqrt(g) (D - k d)^n (n = 5/2):
discharges through several orifice diameters D, each rate fitted over its steady part
(zbgym.scene.probes.steady_rate), the bulk density rho_b measured in the settled bed, then the
correlation fitted by weighted least squares, once with the exponent free (n, C, k) and once at
n = 5/2 (C, k), each with its standard errors from the fit's covariance.

    python scripts/beverloo.py [--ratios 5,6.5,8,10,12] [--count N] [--seeds 0,1] [--json]
"""
from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import curve_fit

from ..scene.examples import hopper_scene
from ..scene.scene import CylinderRegion, Probe

G = 9.81
RATIOS = (5.0, 6.5, 8.0, 10.0, 12.0)  # orifice diameter / granule diameter
HOPPER_DIAMETER = 0.18  # m: 2.9 times the largest orifice
HOPPER_HEIGHT = 0.2
COUNT = 16000
SETTLE = 0.3  # s
DURATION = 0.6  # s of discharge
STIFFNESS_SCALE = 0.1  # the hopper example's softened granule (zbgym.scene.examples.hopper_scene)
# Where the bulk density is read: a cylinder in the settled bed, clear of the walls and the top.
DENSITY_REGION = CylinderRegion((0.0, 0.0, 0.02), 0.05, 0.05)


def discharge(orifice: float, count: int = COUNT, seed: int = 0, duration: float = DURATION,
              height: float = HOPPER_HEIGHT, stiffness_scale: float = STIFFNESS_SCALE) -> dict:
    """One discharge: the steady rate (kg/s) and its standard error, the bulk density (kg/m^3)
    and the height of the settled bed, and the run's cost. `height`: the hopper's wall, which
    the fill's lattice must fit under (a deeper fill needs a taller hopper); `stiffness_scale`:
    the granule's Young's modulus over the study's (1: the granule itself, at a step 3.2 times
    finer than 0.1's)."""
    scene = hopper_scene(orifice_diameter=orifice, count=count, duration=duration, settle=SETTLE, seed=seed,
                         diameter=HOPPER_DIAMETER, height=height, stiffness_scale=stiffness_scale)
    scene.probe(Probe("bed", "mass", region=DENSITY_REGION))
    t0 = time.perf_counter()
    result = scene.run()
    seconds = time.perf_counter() - t0
    df = result.samples
    settled = df[df["time_s"] <= SETTLE + 1e-9].iloc[-1]
    volume = math.pi * DENSITY_REGION.radius**2 * DENSITY_REGION.height
    s = result.summary
    rho_b = float(settled["bed_kg"]) / volume
    fill_kg = count * scene.granule.material.density * scene.granule.mean_volume()
    return {"orifice_m": orifice, "rate_kg_s": s["orifice"]["steady_rate_kg_s"],
            "rate_sd_kg_s": s["orifice"]["steady_rate_sd_kg_s"], "bulk_density_kg_m3": rho_b,
            # the settled bed's height as the fill's mass over its bulk density over the floor's area
            "bed_height_m": fill_kg / (rho_b * math.pi * (HOPPER_DIAMETER / 2) ** 2),
            "passed_kg": s["orifice"]["passed_kg"], "granules": count, "seconds": seconds,
            "time_step_s": s["time_step_s"], "stiffness_scale": stiffness_scale}


def _model(x, c, k, n):
    d_orifice, d, rho_b = x
    return c * rho_b * math.sqrt(G) * np.clip(d_orifice - k * d, 1e-9, None) ** n


def replicate_scatter(runs: list[dict]) -> tuple[float, int]:
    """The fill-to-fill scatter of a rate, relative to its orifice's mean, pooled over the
    orifices run with more than one fill (seed), and its degrees of freedom (0: no replicates).
    A rate's own standard error (steady_rate's, from one discharge) misses it: measured ten
    times smaller (docs/scenes.md, "Beverloo's correlation")."""
    by = {}
    for r in runs:
        by.setdefault(round(r["orifice_m"], 12), []).append(r["rate_kg_s"])
    ss, dof = 0.0, 0
    for w in by.values():
        if len(w) > 1:
            rel = np.asarray(w) / np.mean(w)
            ss += float(((rel - 1.0) ** 2).sum())
            dof += len(w) - 1
    return (math.sqrt(ss / dof) if dof else 0.0), dof


def fit(runs: list[dict], d: float) -> dict:
    """Beverloo's C, k (and n) fitted to the discharges, weighted by each rate's error: its own
    standard error and, with replicate fills, the fill-to-fill scatter (replicate_scatter), the
    parameters' errors then absolute; without replicates from the residuals."""
    D = np.array([r["orifice_m"] for r in runs])
    W = np.array([r["rate_kg_s"] for r in runs])
    sd = np.array([r["rate_sd_kg_s"] for r in runs])
    rho = np.array([r["bulk_density_kg_m3"] for r in runs])
    rel, dof = replicate_scatter(runs)
    absolute = dof > 0
    if absolute:
        sd = np.sqrt(sd**2 + (rel * W) ** 2)
    x = (D, np.full_like(D, d), rho)
    out = {"replicate_rel_sd": rel, "replicate_dof": dof}
    p, cov = curve_fit(lambda x, c, k, n: _model(x, c, k, n), x, W, p0=(0.58, 1.5, 2.5), sigma=sd,
                       absolute_sigma=absolute, maxfev=20000)
    e = np.sqrt(np.diag(cov))
    out.update(exponent=float(p[2]), exponent_sd=float(e[2]), C=float(p[0]), C_sd=float(e[0]), k=float(p[1]),
               k_sd=float(e[1]))
    p2, cov2 = curve_fit(lambda x, c, k: _model(x, c, k, 2.5), x, W, p0=(0.58, 1.5), sigma=sd,
                         absolute_sigma=absolute, maxfev=20000)
    e2 = np.sqrt(np.diag(cov2))
    out.update(C_at_5_2=float(p2[0]), C_at_5_2_sd=float(e2[0]), k_at_5_2=float(p2[1]), k_at_5_2_sd=float(e2[1]))
    return out


def study(ratios=RATIOS, count: int = COUNT, seeds=(0,), progress=None, height: float = HOPPER_HEIGHT,
          stiffness_scale: float = STIFFNESS_SCALE) -> dict:
    """Discharges at each ratio for each fill seed, and one fit to all of them (a seed's fill
    is another hopper of the same design)."""
    from ..study import STUDY_GRANULE

    d = STUDY_GRANULE.diameter
    runs = []
    for seed in seeds:
        for ratio in ratios:
            runs.append({"ratio": ratio, "seed": seed, **discharge(ratio * d, count, seed, height=height,
                                                                   stiffness_scale=stiffness_scale)})
            if progress:
                progress(runs[-1])
    per_seed = {str(s): fit([r for r in runs if r["seed"] == s], d) for s in seeds} if len(seeds) > 1 else {}
    return {"granule_diameter_m": d, "hopper_diameter_m": HOPPER_DIAMETER, "hopper_height_m": height,
            "stiffness_scale": stiffness_scale,
            "seeds": list(seeds), "runs": runs, **fit(runs, d), "per_seed": per_seed}
