"""The calibration driver: an ask/tell calibrator against a Gymnasium environment, in batches
of parallel evaluations that are stored before they are told.

The driver learns the target and its tolerance (in the observable's unit) from the
environment's reset(), proposes physical parameters in the environment's box
(the stage's search box, passed to the environment as its `ranges`), evaluates each through reset(seed)/step (zbgym.campaign.evaluate),
and tells the calibrator the observable reported in `info`. Replaying a campaign is exact:
the calibrator's proposals depend only on its seed and what it was told, an evaluation's key
only on what defines it, and stored values are read back bit for bit, so a resumed campaign
asks the same points, finds them stored, and ends where an uninterrupted one ends.
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from calibrators import CALIBRATORS
from calibrators.driver import ask_tell

from .evaluate import make_task

# Evaluation seeds: stage s, evaluation n -> SEED_STRIDE * (campaign seed) + 1000 s + n.
SEED_STRIDE = 100_000


def build_calibrator(name: str, space: dict, target: float, seed: int):
    """The registered calibrator with its default settings (those the competition ranks)."""
    return CALIBRATORS[name](space, target, seed)


def calibrator_for(name: str, k: int) -> str:
    """The calibrator a stage of k parameters uses: grid + curve fit fits one parameter, so
    with it a multi-parameter stage uses rsm (the study's own pairing)."""
    return "rsm" if name == "grid" and k > 1 else name


def env_target(env_id: str, env_kwargs: dict) -> tuple[float, float, str]:
    """(target, tolerance in the observable's unit, observable name) from the env's reset."""
    env = gym.make(env_id, **env_kwargs)
    _, info = env.reset(seed=0)
    env.close()
    return float(info["target"]), float(info["tolerance"]), str(info["observable"])


def run_stage(stage_name: str, env_id: str, env_kwargs: dict, calibrator, budget: int, batch: int,
              evaluator, seed_base: int, bar=None) -> list[dict]:
    """Run `calibrator` for `budget` evaluations; returns the history (one dict per
    evaluation, in order: n, parameters, value, status, recommendation after the batch)."""
    target, tolerance, observable = env_target(env_id, env_kwargs)
    history = []
    best = [math.inf]

    def evaluate(xs):
        tasks = [make_task(stage_name, env_id, env_kwargs, dict(zip(calibrator.names, x)),
                           seed_base + len(history) + i) for i, x in enumerate(xs)]
        return evaluator.run(tasks)

    def after(xs, rows):
        rec = calibrator.recommend()
        for x, r in zip(xs, rows):
            if r["status"] == "ok":
                best[0] = min(best[0], abs(r["value"] - target))
            history.append({"n": len(history) + 1, "parameters": dict(zip(calibrator.names, x)),
                            "value": r["value"], "status": r["status"], "error": r["error"], "key": r["key"],
                            "seconds": r["seconds"], "recommendation": dict(rec.parameters),
                            "predicted": rec.predicted})
        if bar is not None:
            bar.update(len(xs))
            bar.set_postfix_str(f"best |sim - target| {best[0]:.3g} (tolerance {tolerance:.3g})")

    ask_tell(calibrator, evaluate, budget, batch, after)
    return history


def local_slope(history: list[dict], name: str, at: float) -> float | None:
    """d(observable)/d(parameter) at `at` from the evaluations nearest it (a quadratic through
    the five nearest distinct points; a line through two or three)."""
    pts = sorted({(h["parameters"][name], h["value"]) for h in history if h["status"] == "ok"})
    if len(pts) < 2:
        return None
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    near = np.argsort(np.abs(x - at), kind="stable")[:5]
    deg = 2 if len(near) >= 4 else 1
    if np.ptp(x[near]) == 0:
        return None
    coef = np.polyfit(x[near] - at, y[near], deg)
    return float(coef[-2])
