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


def env_target(env_id: str, env_kwargs) -> tuple[float, float, str]:
    """(target, tolerance in the observable's unit, observable name) from the env's reset; for
    a list of condition sets' keyword arguments, those of their weighted ratio (target 1)."""
    if isinstance(env_kwargs, list):
        per = [env_target(env_id, kw) for kw in env_kwargs]
        weights = [kw["_weight"] for kw in env_kwargs]
        tolerance = sum(w * tol / abs(t) for w, (t, tol, _) in zip(weights, per))
        return 1.0, tolerance, f"{per[0][2]} / measured, weighted over {len(per)} condition sets"
    env = gym.make(env_id, **env_kwargs)
    _, info = env.reset(seed=0)
    env.close()
    return float(info["target"]), float(info["tolerance"]), str(info["observable"])


def _plain_kwargs(kw: dict) -> dict:
    return {k: v for k, v in kw.items() if k != "_weight"}


REPEAT_SEED_STEP = 10_007  # a repeat's seed: the evaluation's + r * this (apart from every stage's seeds)
RANDOM_REPEATS = 4  # bench runs averaged per evaluation where the granule is drawn per run


def evaluate_points(evaluator, stage_name: str, env_id: str, env_kwargs, points: list[dict], seeds: list[int],
                    repeats: int = 1):
    """One row per point: its evaluation, or for a list of condition sets' keyword arguments
    (each with its "_weight") one evaluation per condition set at the same seed (common random
    numbers: a shape's orientation is drawn alike at every height), combined into one row whose
    value is sum_c w_c sim_c / T_c (ok only when every condition set's run is). `repeats` > 1
    (a granule drawn per run: a size, an orientation): each condition set's sim is the mean of
    that many runs at seeds seed + r REPEAT_SEED_STEP, so the calibrator reads an average, not
    one draw."""
    if not isinstance(env_kwargs, list) and repeats == 1:
        return evaluator.run([make_task(stage_name, env_id, env_kwargs, p, s) for p, s in zip(points, seeds)])
    sets = env_kwargs if isinstance(env_kwargs, list) else [{**env_kwargs, "_weight": None}]
    m = len(sets)
    tasks = [make_task(stage_name, env_id, _plain_kwargs(kw), p, s + r * REPEAT_SEED_STEP)
             for p, s in zip(points, seeds) for kw in sets for r in range(repeats)]
    rows = evaluator.run(tasks)
    out = []
    per = m * repeats
    for i in range(len(points)):
        part = rows[per * i:per * (i + 1)]
        ok = all(r["status"] == "ok" for r in part)
        means = ([float(np.mean([r["value"] for r in part[repeats * c:repeats * (c + 1)]])) for c in range(m)]
                 if ok else [None] * m)
        if not ok:
            value = None
        elif isinstance(env_kwargs, list):
            value = sum(kw["_weight"] * v / kw["target"] for kw, v in zip(sets, means))
        else:
            value = means[0]
        bad = next((r for r in part if r["status"] != "ok"), None)
        out.append({"value": value, "status": "ok" if ok else bad["status"], "error": "" if ok else bad["error"],
                    "key": ",".join(r["key"] for r in part), "seconds": sum(r["seconds"] for r in part),
                    "seed": seeds[i], "values": means, "repeats": repeats})
    return out


def run_stage(stage_name: str, env_id: str, env_kwargs, calibrator, budget: int, batch: int,
              evaluator, seed_base: int, bar=None, repeats: int = 1, history: list | None = None) -> list[dict]:
    """Run `calibrator` for `budget` evaluations; returns the history (one dict per
    evaluation, in order: n, parameters, value, status, recommendation after the batch).
    `env_kwargs`: the environment's keyword arguments, or a list of them, one per condition set
    with its "_weight" (evaluate_points). `history`: a stage's evaluations so far, to go on
    from (the same calibrator, already told them); the new ones are appended to it."""
    target, tolerance, observable = env_target(env_id, env_kwargs)
    history = [] if history is None else history
    best = [min((abs(h["value"] - target) for h in history if h["status"] == "ok"), default=math.inf)]

    def evaluate(xs):
        return evaluate_points(evaluator, stage_name, env_id, env_kwargs, [dict(zip(calibrator.names, x)) for x in xs],
                               [seed_base + len(history) + i for i in range(len(xs))], repeats)

    def after(xs, rows):
        rec = calibrator.recommend()
        for x, r in zip(xs, rows):
            if r["status"] == "ok":
                best[0] = min(best[0], abs(r["value"] - target))
            history.append({"n": len(history) + 1, "parameters": dict(zip(calibrator.names, x)),
                            "value": r["value"], "status": r["status"], "error": r["error"], "key": r["key"],
                            "seconds": r["seconds"], "recommendation": dict(rec.parameters),
                            "predicted": rec.predicted, **({"values": r["values"]} if "values" in r else {})})
        if bar is not None:
            bar.update(len(xs))
            bar.set_postfix_str(f"best |sim - target| {best[0]:.3g} (tolerance {tolerance:.3g})")

    ask_tell(calibrator, evaluate, budget, batch, after)
    return history


def local_slope(history: list[dict], name: str, at: float) -> float | None:
    """d(observable)/d(parameter) at `at` from the evaluations nearest it (a quadratic through
    the five nearest distinct points; a line through two or three)."""
    pts = sorted({(h["parameters"][name], h["value"]) for h in history if h["status"] == "ok"})
    return local_slope_of(pts, at)


def local_fit(history: list[dict], name: str, at: float) -> tuple[float | None, float]:
    """(slope, the standard error of the fitted observable at `at`): the slope of local_slope,
    and the evaluations' own scatter (a randomised granule: a size, an orientation per run)
    as it carries to a quadratic's value at `at` through the SE_POINTS nearest evaluations
    (their residuals' degrees of freedom, not the slope's two, set how well it is known); 0
    for a deterministic bench or too few points."""
    slope, se, _ = local_scatter(history, name, at)
    return slope, se


def local_scatter(history: list[dict], name: str, at: float) -> tuple[float | None, float, float]:
    """local_fit's (slope, standard error at `at`) and the scatter of one evaluation about the
    quadratic (the residuals' s.d.; 0 with too few points)."""
    pts = sorted({(h["parameters"][name], h["value"]) for h in history if h["status"] == "ok"})
    slope = local_slope_of(pts, at)
    if slope is None or len(pts) < 5:
        return slope, 0.0, 0.0
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    near = np.argsort(np.abs(x - at), kind="stable")[:SE_POINTS]
    u, v = x[near] - at, y[near]
    V = np.vander(u, 3)
    coef, *_ = np.linalg.lstsq(V, v, rcond=None)
    residual = v - V @ coef
    s2 = float(residual @ residual) / (len(u) - 3)
    # the fitted value at u = 0 is the intercept: its variance s^2 [(V^T V)^-1]_{last, last}
    return slope, math.sqrt(s2 * float(np.linalg.pinv(V.T @ V)[-1, -1])), math.sqrt(s2)


SE_POINTS = 8


def local_slope_of(pts: list, at: float) -> float | None:
    """The slope at `at` of a quadratic through the five (x, y) points nearest it (a line
    through two or three)."""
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
