"""The calibrator competition: sample efficiency on the zbgym environments.

For every calibrator and environment and seed, a campaign of --budget evaluations; after
each evaluation n, the true error of the calibrator's recommendation, estimated by fresh
simulations at the recommended point (not counted in the budget; single-granule benches are
deterministic, so one simulation is exact and cached; Repose uses 3 fresh packings). Reports
the median and interquartile range over seeds, the evaluations needed to reach the target
accuracy (1 % relative error; 0.25 deg for Repose) and stay there, a convergence plot (PNG)
and a Markdown table.

    python scripts/benchmark_calibrators.py [--envs Drop,Slip,Roll,Repose] [--seeds 10]
        [--budget 30] [--fidelity fast] [--out DIR] [--json]

Roll's default range (the study's 0.011-0.019) cannot reach the measured 241.3 mm with a
sphere (SPEC section 4); the benchmark widens it to 0.02-0.2 (--roll-range).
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

import zbgym  # noqa: F401
from calibrators import CCDRSM, GPBO, GridCurveFit, RandomSearch, calibrate, space_of

CALIBRATORS = {
    "grid": lambda space, target, seed: GridCurveFit(space, target, seed, levels=5),
    "ccd": lambda space, target, seed: CCDRSM(space, target, seed, center_points=3),
    "gp": lambda space, target, seed: GPBO(space, target, seed, mode="observable"),
    "gp-error": lambda space, target, seed: GPBO(space, target, seed, mode="error"),
    "random": lambda space, target, seed: RandomSearch(space, target, seed),
}


class TrueError:
    """Error of a parameter point, by fresh simulations (cached for deterministic benches)."""

    def __init__(self, env_id, kwargs, repeats, absolute):
        self.env = gym.make(env_id, **kwargs).unwrapped
        self.repeats, self.absolute = repeats, absolute
        self.cache = {}

    def __call__(self, params: dict) -> float:
        key = tuple(round(params[n], 12) for n in self.env.varied)
        if key not in self.cache:
            values = []
            for r in range(self.repeats):
                self.env.reset(seed=10_000 + r)
                info = self.env.step(self.env.to_action(params))[4]
                values.append(info[self.env.bench.OBSERVABLE])
            dev = abs(float(np.mean(values)) - self.env.target)
            self.cache[key] = dev if self.absolute else dev / abs(self.env.target)
        return self.cache[key]


def evals_to_target(errors, threshold):
    """First n from which the error stays at or below the threshold, or None."""
    ok = np.asarray(errors) <= threshold
    if not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return int(bad[-1] + 2) if len(bad) else 1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", default="Drop,Slip,Roll")
    ap.add_argument("--calibrators", default=",".join(CALIBRATORS))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--budget", type=int, default=30)
    ap.add_argument("--fidelity", default="fast", help="Repose preset")
    ap.add_argument("--roll-range", default="0.02,0.2")
    ap.add_argument("--out", default="docs/calibrators")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    envs = [e.strip() for e in a.envs.split(",")]
    cals = [c.strip() for c in a.calibrators.split(",")]
    for e in envs:
        if f"zbgym/{e}-v0" not in gym.registry:
            print(f"error: unknown environment {e!r}; choose from Drop, Slip, Roll, Repose", file=sys.stderr)
            return 2
    for c in cals:
        if c not in CALIBRATORS:
            print(f"error: unknown calibrator {c!r}; choose from {', '.join(CALIBRATORS)}", file=sys.stderr)
            return 2
    if a.seeds < 1 or a.budget < 2:
        print("error: --seeds must be >= 1 and --budget >= 2", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    lo, hi = (float(v) for v in a.roll_range.split(","))
    curves = []
    total = len(envs) * len(cals) * a.seeds
    bar = tqdm(total=total, desc="campaigns", file=sys.stderr)
    for e in envs:
        env_id = f"zbgym/{e}-v0"
        kwargs = {"max_episode_steps": a.budget + 1}
        if e == "Repose":
            kwargs["fidelity"] = a.fidelity
        if e == "Roll":
            kwargs["ranges"] = {"mu_r_pw": (lo, hi)}
        repose = e == "Repose"
        truth = TrueError(env_id, {k: v for k, v in kwargs.items() if k != "max_episode_steps"},
                          3 if repose else 1, absolute=repose)
        for c in cals:
            for seed in range(a.seeds):
                env = gym.make(env_id, **kwargs)
                cal = CALIBRATORS[c](space_of(env), env.unwrapped.target, seed)
                hist = calibrate(env, cal, a.budget, seed=seed)
                names = env.unwrapped.varied
                for _, row in hist.iterrows():
                    err = truth({n: row[f"rec_{n}"] for n in names})
                    curves.append({"env": e, "calibrator": c, "seed": seed, "n": int(row["n"]), "error": err})
                bar.update(1)
    bar.close()
    df = pd.DataFrame(curves)
    df.to_csv(out / "curves.csv", index=False)
    results = []
    for (e, c), g in df.groupby(["env", "calibrator"], sort=False):
        threshold = 0.25 if e == "Repose" else 0.01
        per_seed = [evals_to_target(s.sort_values("n")["error"].to_numpy(), threshold) for _, s in g.groupby("seed")]
        reached = [n for n in per_seed if n is not None]
        med = float(np.median([n if n is not None else np.inf for n in per_seed]))
        final = g[g.n == g.n.max()]["error"]
        results.append({"calibrator": c, "env": e,
                        "evals_to_target_median": med if np.isfinite(med) else None,
                        "reached": f"{len(reached)}/{len(per_seed)}",
                        "final_error_median": float(final.median()),
                        "final_error_iqr": [float(final.quantile(0.25)), float(final.quantile(0.75))],
                        "target_accuracy": "0.25 deg" if e == "Repose" else "1 %"})
    table = pd.DataFrame(results)
    md = ["| env | calibrator | evals to target (median) | seeds reaching it | final error (median) | IQR |",
          "|---|---|---|---|---|---|"]
    for r in results:
        unit = " deg" if r["env"] == "Repose" else ""
        scale = 1 if r["env"] == "Repose" else 100
        pct = "" if r["env"] == "Repose" else " %"
        n = "-" if r["evals_to_target_median"] is None else f"{r['evals_to_target_median']:.0f}"
        md.append(f"| {r['env']} | {r['calibrator']} | {n} | {r['reached']} | "
                  f"{r['final_error_median'] * scale:.3g}{unit}{pct} | "
                  f"{r['final_error_iqr'][0] * scale:.3g} - {r['final_error_iqr'][1] * scale:.3g}{unit}{pct} |")
    (out / "table.md").write_text("\n".join(md) + "\n")
    table.to_csv(out / "table.csv", index=False)
    _plot(df, envs, out / "convergence.png")
    if a.json:
        print(json.dumps({"results": [{k: r[k] for k in ("calibrator", "env", "evals_to_target_median",
                                                         "final_error_median")} for r in results]}))
    else:
        print("\n".join(md))
        print(f"\nwritten: {out / 'convergence.png'}, {out / 'table.md'}")
    return 0


def _plot(df, envs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.6), squeeze=False)
    for ax, e in zip(axes[0], envs):
        sub = df[df.env == e]
        for c, g in sub.groupby("calibrator", sort=False):
            q = g.groupby("n")["error"].quantile([0.25, 0.5, 0.75]).unstack()
            scale = 1 if e == "Repose" else 100
            ax.plot(q.index, q[0.5] * scale, label=c)
            ax.fill_between(q.index, q[0.25] * scale, q[0.75] * scale, alpha=0.15)
        ax.axhline(0.25 if e == "Repose" else 1.0, color="k", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("true error of the recommendation" + (" (deg)" if e == "Repose" else " (%)"))
        ax.set_title(e)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
