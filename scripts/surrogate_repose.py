"""Calibrators on a surrogate Repose: the reference surface's mean plus its fitted scatter.

A real Repose campaign costs minutes per evaluation; this stand-in costs only the calibrator's
own work, so model choices can be compared over many seeds. The surrogate is built from the
reference simulations the competition saved (repose_reference.csv): a GP mean of the angle
over the box, and each "simulation" returns that mean plus Gaussian noise of the fitted
scatter. The true error of a recommendation is exact here (the mean is known). It is a check
of the calibrators' statistics, not of the physics; the competition itself runs the bench.

    python scripts/surrogate_repose.py [--reference docs/calibrators/repose/repose_reference.csv]
        [--seeds 12] [--budget 20] [--jobs 2] [--json]

Compares GP-BO as shipped (acquisition "expected-loss", length-scale floor
calibrators.gp.MIN_LENGTH_SCALE, one correlation length), the same with one length per
parameter, that with the former floor 0.01 too, the former default (acquisition "lcb",
floor 0.01, one length per parameter), and random search:
the median error after n evaluations, evaluations until the median stays within 0.25 deg,
a one-sided Mann-Whitney U of the final errors against random search, and how many seeds
recommend a point more than 2 deg off after their 10th evaluation (a model gone astray).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
from scipy.stats import mannwhitneyu
from threadpoolctl import threadpool_limits
from tqdm import tqdm

import zbgym  # noqa: F401  (registers the environments)
from calibrators import GPBO, RandomSearch
from calibrators.gp import MIN_LENGTH_SCALE
from calibrators.reference import ReferenceSurface

# The competition's box and target: the Repose environment's, with mu_r_pp widened as the
# benchmark's default --range does (scripts/benchmark_calibrators.py, DEFAULT_RANGES).
_ENV = gym.make("zbgym/Repose-v0", fidelity="fast", ranges={"mu_r_pp": (0.011, 0.1)}).unwrapped
TARGET = _ENV.target
NAMES = tuple(_ENV.varied)
BOX = dict(_ENV.ranges)


def surrogate(path):
    ref = pd.read_csv(path)
    X = ref[list(NAMES)].to_numpy(float)
    bounds = np.array([BOX[n] for n in NAMES])
    if np.any(X < bounds[:, 0] - 1e-12) or np.any(X > bounds[:, 1] + 1e-12):
        raise ValueError(f"{path}: reference points outside the competition's box {BOX}")
    return ReferenceSurface(bounds, X, ref["angle_of_repose_deg"].to_numpy(float))


def _space():
    return dict(BOX)


CALIBRATORS = {  # name -> calibrator for one seed (functions, so that workers can build them)
    f"gp (shipped: expected-loss, floor {MIN_LENGTH_SCALE:g}, one length)": lambda s: GPBO(_space(), TARGET, s),
    "gp (expected-loss, one length per parameter)": lambda s: GPBO(_space(), TARGET, s, per_parameter_lengths=True),
    "gp (expected-loss, floor 0.01, one length per parameter)":
        lambda s: GPBO(_space(), TARGET, s, min_length_scale=0.01, per_parameter_lengths=True),
    "gp (lcb, floor 0.01, one length per parameter: the former default)":
        lambda s: GPBO(_space(), TARGET, s, acquisition="lcb", min_length_scale=0.01, per_parameter_lengths=True),
    "random": lambda s: RandomSearch(_space(), TARGET, s),
}
_SURFACE = {}


def _campaign_task(reference, name, seed, budget):
    if reference not in _SURFACE:  # one fit per worker process
        _SURFACE[reference] = surrogate(reference)
    return campaign(_SURFACE[reference], CALIBRATORS[name], seed, budget)


def campaign(surface, make, seed, budget):
    cal = make(seed)
    rng = np.random.default_rng(10_000 + seed)  # the simulator's noise, apart from the calibrator's
    errors = []
    for _ in range(budget):
        x = cal.ask(1)
        cal.tell(x, [float(surface.predict(np.array(x))[0][0] + rng.normal(0, surface.noise_sd))])
        rec = cal.recommend()
        mu = surface.predict(np.array([[rec.parameters[n] for n in NAMES]]))[0][0]
        errors.append(abs(mu - TARGET))
    return errors


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", default="docs/calibrators/repose/repose_reference.csv")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--budget", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=1, help="campaigns run at once (processes)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    # One BLAS thread here as in the workers: the GP fits then round alike, and --jobs does
    # not change the numbers.
    threadpool_limits(1)
    if a.seeds < 1 or a.budget < 8 or a.jobs < 1:
        print("error: --seeds must be >= 1, --budget >= 8 and --jobs >= 1", file=sys.stderr)
        return 2
    if not Path(a.reference).is_file():
        print(f"error: no reference file {a.reference!r} (run scripts/benchmark_calibrators.py "
              "--envs Repose first)", file=sys.stderr)
        return 2
    try:
        surface = surrogate(a.reference)
    except (ValueError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    tasks = [(a.reference, name, s, a.budget) for name in CALIBRATORS for s in range(a.seeds)]
    bar = tqdm(total=len(tasks), desc="surrogate campaigns", file=sys.stderr)
    if a.jobs == 1:
        _SURFACE[a.reference] = surface
        errors = []
        for t in tasks:
            errors.append(_campaign_task(*t))
            bar.update(1)
    else:
        os.environ["OMP_NUM_THREADS"] = "1"  # one BLAS thread per worker
        with ProcessPoolExecutor(a.jobs, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_campaign_task, *t) for t in tasks]
            errors = []
            for f in futures:
                errors.append(f.result())
                bar.update(1)
    bar.close()
    E = {name: np.array(errors[i * a.seeds:(i + 1) * a.seeds]) for i, name in enumerate(CALIBRATORS)}
    at = sorted({n for n in (8, 12, 16, 20, a.budget) if n <= a.budget})
    results = []
    for name, e in E.items():
        median = np.median(e, axis=0)
        stays = [n for n in range(1, a.budget + 1) if np.all(median[n - 1:] <= 0.25)]
        p = (None if name == "random" else
             float(mannwhitneyu(e[:, -1], E["random"][:, -1], alternative="less").pvalue))
        results.append({"calibrator": name, "median_error_deg": {n: float(median[n - 1]) for n in at},
                        "final_error_iqr_deg": [float(q) for q in np.percentile(e[:, -1], [25, 75])],
                        "evals_to_target_median": stays[0] if stays else None, "vs_random_p": p,
                        "seeds_astray_after_10": int(np.sum(np.any(e[:, 10:] > 2.0, axis=1)))})
    if a.json:
        print(json.dumps({"noise_sd_deg": surface.noise_sd, "seeds": a.seeds, "results": results}))
        return 0
    print(f"surrogate Repose: scatter {surface.noise_sd:.2f} deg, {a.seeds} seeds; median error (deg) "
          "after n evaluations; evals until the median stays within 0.25 deg; p: final error < random;\n"
          "astray: seeds recommending a point > 2 deg off after their 10th evaluation")
    print("| calibrator | " + " | ".join(f"n = {n}" for n in at) + " | final IQR | evals to 0.25 | p | astray |")
    print("|---|" + "---|" * (len(at) + 4))
    for r in results:
        q = r["final_error_iqr_deg"]
        n25 = r["evals_to_target_median"]
        p = "-" if r["vs_random_p"] is None else f"{r['vs_random_p']:.2g}"
        print(f"| {r['calibrator']} | " + " | ".join(f"{r['median_error_deg'][n]:.2f}" for n in at)
              + f" | {q[0]:.2f} - {q[1]:.2f} | {n25 if n25 is not None else '-'} | {p} "
              f"| {r['seeds_astray_after_10']}/{a.seeds} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
