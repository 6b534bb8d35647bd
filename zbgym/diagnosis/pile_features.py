"""What one repose pile tells a diagnosis: the silhouette's features beyond its angle, and common
fill seeds across models, measured on piles rather than assumed.

The repose bench keeps, for every pile, its angle (the mean over the views of the two sides'
fitted lines), its height, and the radius where the fitted lines meet the sheet
(benches/repose.py: `details`). A feature helps the diagnosis only if it separates a candidate
from the sphere by more, per pile, than the angle does: with a pooled within-model covariance S
and the models' mean difference d, a pile's squared discrimination (Mahalanobis) is d' S^-1 d
over a feature set, against d_angle^2 / s_angle^2 for the angle alone. Their ratio is how many
angle-only piles one pile read in full is worth. Both are estimated from a few piles per model,
so the estimate is corrected for its small-sample bias (the two-sample Hotelling correction,
below), and reported with the raw one.

Common random numbers: the sphere and a candidate filled from the same seed start from the same
granule positions. Where their angles correlate (rho), the difference's variance is 2 s^2 (1 -
rho) instead of 2 s^2, and a diagnosis comparing models at shared seeds needs 1 - rho as many
piles; where rho is near 0 (a pile's packing forgets its seed once the law differs), shared
seeds buy nothing.

    from zbgym.diagnosis.pile_features import measure, summarise
    runs = measure({"none": {}, "rolling_type_c": {"rolling_type_c": 0.5}}, seeds=12, workers=2)
    print(summarise(runs))

scripts/pile_information.py runs it and writes the tables and a figure.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import f as fdist

from ..sweep import sweep
from .surface import bench_conditions

# The silhouette's features, as the bench's details name them, and the value column (the angle).
FEATURES = ("angle_deg", "pile_height_mm", "pile_radius_mm")


def measure(models: dict, seeds: int = 12, diameter_mm: float = 40.0, fill_mm: float = 61.3,
            lift_mm_s: float = 2.0, fidelity: str = "paper", workers=1, out=None,
            progress: bool | None = None) -> pd.DataFrame:
    """Piles of each model ({label: effects}) at one condition, as zbgym diagnose simulates a
    measurement (surface.bench_conditions), at the same fill seeds 0..seeds-1 for every model;
    one row per pile with its seed, model and FEATURES. `out`: a folder for the runs (a rerun
    resumes). A failed pile raises: a feature table with holes would bias the comparison."""
    conditions = [bench_conditions("repose", {"cylinder_diameter_mm": diameter_mm, "fill_height_mm": fill_mm,
                                              "lift_speed_mm_s": lift_mm_s}, fidelity)]
    labels = list(models)
    path = None
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        path = Path(out, "piles.csv")
    df = sweep("repose", conditions, seeds=list(range(seeds)), effects=[models[m] for m in labels],
               fidelity=fidelity, workers=workers, out=path, progress=progress)
    failed = df[df["status"] != "ok"]
    if len(failed):
        raise RuntimeError(f"{len(failed)} piles failed: {failed['error'].iloc[0]}")

    def switched_on(fx: dict) -> dict:
        return {k: v for k, v in fx.items() if v}

    rows = []
    for r in df.to_dict("records"):
        d = json.loads(r["details"])
        on = switched_on(json.loads(r["effects"]))
        label = next(m for m in labels if switched_on(models[m]) == on)
        rows.append({"model": label, "seed": int(r["seed"]), "angle_deg": float(r["value"]),
                     "pile_height_mm": d["pile_height_mm"], "pile_radius_mm": d["pile_radius_mm"],
                     "granules": d["granules"], "seconds": float(r["seconds"])})
    return pd.DataFrame(rows)


def discrimination(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(raw, bias-corrected) squared Mahalanobis distance per pile between the piles `a` and `b`
    (rows: piles, columns: features) under their pooled covariance. The raw one's mean is
    D^2 m / (m - p - 1) + p (1/n_a + 1/n_b) for m = n_a + n_b - 2 degrees of freedom and p
    features (two-sample Hotelling), so the corrected one inverts that: unbiased, so it can
    come out negative where the models hardly differ."""
    a, b = np.atleast_2d(a.T).T, np.atleast_2d(b.T).T
    na, nb, p = len(a), len(b), a.shape[1]
    m = na + nb - 2
    if m - p - 1 <= 0:
        raise ValueError(f"{p} features need more than {p + 3} piles in all, got {na + nb}")
    s = ((na - 1) * np.cov(a, rowvar=False, ddof=1).reshape(p, p)
         + (nb - 1) * np.cov(b, rowvar=False, ddof=1).reshape(p, p)) / m
    d = a.mean(axis=0) - b.mean(axis=0)
    raw = float(d @ np.linalg.solve(s, d))
    corrected = (m - p - 1) / m * raw - p * (1.0 / na + 1.0 / nb)
    return raw, float(corrected)


def summarise(piles: pd.DataFrame, reference: str = "none") -> dict:
    """The measured tables: per model and feature the mean and s.d.; per candidate against
    `reference`, the per-pile discrimination of the angle alone and of every feature set that
    holds it, their ratio (angle piles one pile is worth), the correlation of the angles at
    shared seeds with the gain it gives (1 / (1 - rho)), and the angle's s.d. against the
    reference's with the F test's p; and the features' correlation with the angle within the
    reference model."""
    stats = piles.groupby("model")[list(FEATURES)].agg(["mean", "std"])
    ref = piles[piles["model"] == reference].set_index("seed").sort_index()
    if ref.empty:
        raise ValueError(f"no piles of the reference model {reference!r}")
    sets = {"angle": ["angle_deg"], "angle+height": ["angle_deg", "pile_height_mm"],
            "angle+radius": ["angle_deg", "pile_radius_mm"], "all": list(FEATURES)}
    out = {"features": {m: {f: {"mean": float(stats.loc[m, (f, "mean")]), "sd": float(stats.loc[m, (f, "std")])}
                            for f in FEATURES} for m in stats.index},
           "within_reference_correlation": {f: float(np.corrcoef(ref["angle_deg"], ref[f])[0, 1])
                                            for f in FEATURES if f != "angle_deg"},
           "candidates": {}}
    for model in sorted(set(piles["model"]) - {reference}):
        cand = piles[piles["model"] == model].set_index("seed").sort_index()
        shared = ref.index.intersection(cand.index)
        row = {"piles": int(len(cand)), "reference_piles": int(len(ref))}
        for name, cols in sets.items():
            raw, corr = discrimination(cand[cols].to_numpy(float), ref[cols].to_numpy(float))
            row[f"d2_{name}"], row[f"d2_{name}_raw"] = corr, raw
        base = row["d2_angle"]
        for name in sets:
            if name != "angle":
                row[f"worth_{name}"] = row[f"d2_{name}"] / base if base > 0 else None
        rho = float(np.corrcoef(ref.loc[shared, "angle_deg"], cand.loc[shared, "angle_deg"])[0, 1])
        row["shared_seeds"] = int(len(shared))
        row["angle_correlation_shared_seeds"] = rho
        row["rho_se"] = float((1 - rho * rho) / np.sqrt(max(len(shared) - 3, 1)))
        row["crn_gain"] = 1.0 / (1.0 - rho) if rho < 1 else None
        # The diagnosis shares the sphere's scatter with every model (stats.Scatter): the
        # angle's s.d. ratio and the two-sided F test of equal variances say whether it may.
        va, vb = float(cand["angle_deg"].var(ddof=1)), float(ref["angle_deg"].var(ddof=1))
        f = va / vb
        cdf = float(fdist.cdf(f, len(cand) - 1, len(ref) - 1))
        row["angle_sd_ratio"] = float(np.sqrt(f))
        row["equal_scatter_p"] = float(min(1.0, 2 * min(cdf, 1 - cdf)))
        out["candidates"][model] = row
    return out


def figure(piles: pd.DataFrame, path) -> None:
    """Each pile's height and base radius against its angle, per model (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
    for model, g in piles.groupby("model"):
        for ax, f in zip(axes, ("pile_height_mm", "pile_radius_mm")):
            ax.scatter(g["angle_deg"], g[f], label=model, s=18)
    for ax, f in zip(axes, ("pile height (mm)", "base radius (mm)")):
        ax.set_xlabel("angle of repose (deg)")
        ax.set_ylabel(f)
    axes[0].legend(fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
