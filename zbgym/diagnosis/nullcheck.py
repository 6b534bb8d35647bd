"""Is the bootstrap calibrated, and if not, why: family-wise p-values (`p_value_any`) of data
sets drawn under the sphere model at the study's parameters, straight from the diagnosis's own
runs, without writing files.

    python scripts/null_check.py --files 300 --source bench --workers 2

`source`:
- "bench": the bench's value at the truth plus the measurement noise, what `zbgym synth`
  writes (for these deterministic benches the same data, drawn faster);
- "surface": the sphere's interpolated surface at the truth with the bootstrap's own variance
  (noise, simulation and interpolation), what the bootstrap draws from, so that its p-values
  lie at or below each level in about that share (up to the atom at p = 1).
An excess with "bench" that "surface" lacks is a mismatch between the bench and its surface
at the truth, which the candidates fit (docs/diagnosis.md, "False alarms").
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..study import STUDY_CALIBRATED
from ..sweep import sweep
from .procedure import check_inputs, p_value_any, screen
from .blind import null_p_values
from .stats import TestData
from .surface import CALIBRATION, Surface, run_plan

SOURCES = ("bench", "surface")
DETERMINISTIC = ("drop", "roll", "slip")  # the sphere's run does not depend on its seed


def null_check(files: int, source: str = "bench", tests=("drop", "roll"), quick: bool = True, workers=1,
               cache_dir=None, seed: int = 0, progress: bool = True, effects=None) -> tuple[pd.DataFrame, dict]:
    """p_value_any of `files` data sets at synth's default conditions (5 repeats, default
    noise), each diagnosed on `tests` among `effects` (default every candidate); returns one
    row per data set and a summary: blind.null_p_values' shares and, per test and condition,
    how far the sphere's surface at the truth lies from its bench, in standard errors of the
    mean (the mismatch that "bench" data carry and the bootstrap's draws do not)."""
    from ..synth import synthesize

    if source not in SOURCES:
        raise ValueError(f"unknown source {source!r}; sources: {', '.join(SOURCES)}")
    if not isinstance(files, int) or files < 1:
        raise ValueError(f"files must be a whole number >= 1, got {files!r}")
    tests = tuple(tests)
    for t in tests:
        if t not in DETERMINISTIC:
            raise ValueError(f"the null check covers tests whose sphere runs are deterministic "
                             f"({', '.join(DETERMINISTIC)}), not {t!r}")
    # A file's conditions and repeats (its values are replaced below).
    table = synthesize(None, tests, repeats=5, seed=0, workers=1)
    tests, _, effects, noise, data0, plan = check_inputs(table, effects, quick=quick, tests=list(tests))
    runs = run_plan(plan, workers, cache_dir, progress)
    surfaces = {e: {t: Surface(t, e, runs[t], plan.bench_conditions(t), quick) for t in tests}
                for e in ("none", *effects)}
    truth = {}
    for t in tests:
        cal, d = CALIBRATION[t], data0[t]
        s = surfaces["none"][t]
        mean, _, mean_var = s.evaluate(np.array([float(cal.to_axis(STUDY_CALIBRATED[cal.parameter]))]), np.array([0.0]))
        bench = sweep(t, plan.bench_conditions(t)[: d.m], [0], config=cal.config, workers=1, progress=False)
        truth[t] = {"surface": mean[: d.m, 0, 0], "variance": mean_var[: d.m, 0, 0] + s.numerical_variance()[: d.m],
                    "bench": bench["value"].to_numpy()}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=files, desc="null data sets", unit=" sets")
    rows = []
    for k in range(files):
        rng = np.random.default_rng([seed, k, 6])
        data = {}
        for t in tests:
            d, sd = data0[t], noise[t]
            z = rng.standard_normal(d.m)
            if source == "bench":
                ybar = truth[t]["bench"] + sd / np.sqrt(d.n) * z
            else:
                ybar = truth[t]["surface"] + np.sqrt(sd**2 / d.n + truth[t]["variance"]) * z
            s2 = sd**2 * rng.chisquare(d.n - 1) / (d.n - 1)
            data[t] = TestData(t, d.conditions, ybar, s2, d.n, sd)
        sphere, sphere_fit, models, fits, threshold, boot, _ = screen(surfaces, data, effects, quick, k)
        lr = np.array([2 * (f.loglik - sphere_fit.loglik) for f in fits])
        rows.append({"set": k, "source": source, "statistic": float(lr.max()), "threshold": threshold,
                     "largest": effects[int(lr.argmax())], "p_value_any": p_value_any(boot, float(lr.max()))})
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    results = pd.DataFrame(rows)
    mismatch = {t: ((truth[t]["surface"] - truth[t]["bench"]) / (noise[t] / np.sqrt(data0[t].n))).tolist()
                for t in tests}
    return results, {"source": source, "tests": list(tests), "quick": quick, "seed": seed,
                     "surface_minus_bench_se": mismatch,
                     "above_threshold": int((results["statistic"] > results["threshold"]).sum()),
                     "none_p_values": null_p_values(results)}
