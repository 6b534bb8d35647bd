"""Calibrators on a surrogate Repose: the reference surface's mean plus its fitted scatter.

A real Repose campaign costs minutes per evaluation; this stand-in costs only the calibrator's
own work, so model choices can be compared over many seeds. The surrogate is built from the
reference simulations the competition saved (repose_reference.csv): a GP mean of the angle
over the box, and each "simulation" returns that mean plus Gaussian noise of the fitted
scatter. The true error of a recommendation is exact here (the mean is known). It is a check
of the calibrators' statistics, not of the physics; the competition itself runs the bench.

    python scripts/surrogate_repose.py [--reference docs/calibrators/repose/repose_reference.csv]
        [--seeds 12] [--budget 20] [--json]

Compares GP-BO as shipped (length-scale floor calibrators.gp.MIN_LENGTH_SCALE), GP-BO with
the floor raised to 0.3 of the box (a smoother model), and random search.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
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
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.seeds < 1 or a.budget < 8:
        print("error: --seeds must be >= 1 and --budget >= 8", file=sys.stderr)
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
    space = dict(zip(NAMES, map(tuple, surface.bounds)))
    makers = {f"gp (floor {MIN_LENGTH_SCALE:g}, shipped)": lambda s: GPBO(space, TARGET, s),
              "gp (floor 0.3)": lambda s: GPBO(space, TARGET, s, min_length_scale=0.3),
              "random": lambda s: RandomSearch(space, TARGET, s)}
    at = sorted({n for n in (8, 12, 16, 20, a.budget) if n <= a.budget})
    results = []
    for name, make in makers.items():
        E = np.array([campaign(surface, make, s, a.budget)
                      for s in tqdm(range(a.seeds), desc=name, file=sys.stderr)])
        results.append({"calibrator": name, "median_error_deg": {n: float(np.median(E[:, n - 1])) for n in at},
                        "final_error_iqr_deg": [float(q) for q in np.percentile(E[:, -1], [25, 75])]})
    if a.json:
        print(json.dumps({"noise_sd_deg": surface.noise_sd, "seeds": a.seeds, "results": results}))
        return 0
    print(f"surrogate Repose: scatter {surface.noise_sd:.2f} deg, {a.seeds} seeds; median error (deg) after n evaluations")
    print("| calibrator | " + " | ".join(f"n = {n}" for n in at) + " | final IQR |")
    print("|---|" + "---|" * (len(at) + 1))
    for r in results:
        q = r["final_error_iqr_deg"]
        print(f"| {r['calibrator']} | " + " | ".join(f"{r['median_error_deg'][n]:.2f}" for n in at)
              + f" | {q[0]:.2f} - {q[1]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
