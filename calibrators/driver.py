"""The one ask/tell campaign loop (`ask_tell`), and `calibrate`: it against a zbgym environment."""
from __future__ import annotations

import pandas as pd


def ask_tell(calibrator, evaluate, budget: int, batch: int = 1, after=None) -> int:
    """The campaign loop every zbgym campaign runs: ask `batch` points (fewer at the end of the
    budget), evaluate them, tell the calibrator those that gave a value, until `budget`
    evaluations are done; returns how many.

    `evaluate(xs)` returns one result per point, a dict whose "value" is the observable, or
    None (or a "status" other than "ok") where the evaluation failed: in process, in the
    worker pool or from the store, the loop does not know. `after(xs, results)` sees each
    batch once the calibrator is told (a recommendation, a progress bar, a history)."""
    done = 0
    while done < budget:
        xs = calibrator.ask(min(batch, budget - done))
        results = evaluate(xs)
        ok = [(x, r["value"]) for x, r in zip(xs, results)
              if r.get("status", "ok") == "ok" and r.get("value") is not None]
        if ok:
            calibrator.tell([x for x, _ in ok], [v for _, v in ok])
        if after is not None:
            after(xs, results)
        done += len(xs)
    return done


def calibrate(env, calibrator, budget: int, batch_size: int = 1, seed: int | None = 0,
              callback=None) -> pd.DataFrame:
    """Run `calibrator` against `env` for `budget` evaluations, `batch_size` proposals at a time.

    The calibrator sees only what the environment reports: the observable (info[OBSERVABLE])
    at each proposed point. Returns one row per evaluation: n, the parameters, the observable,
    the reward, and the recommendation after it was told (rec_<name>, rec_predicted).
    `callback(row)` is called after each evaluation (e.g. a progress bar).
    """
    if budget < 1 or batch_size < 1:
        raise ValueError("budget and batch_size must be >= 1")
    base = env.unwrapped
    observable = base.bench.OBSERVABLE
    env.reset(seed=seed)
    rows = []

    def evaluate(xs):
        out = []
        for x in xs:
            params = dict(zip(calibrator.names, x))
            _, reward, terminated, truncated, info = env.step(base.to_action(params))
            out.append({"value": info[observable]})
            rows.append({"n": len(rows) + 1, **{f"x_{k}": v for k, v in params.items()},
                         observable: info[observable], "reward": reward, "seed": info["seed"]})
            if terminated or truncated:
                env.reset()
        return out

    def after(xs, results):
        rec = calibrator.recommend()
        for row in rows[-len(xs):]:
            row.update({f"rec_{k}": v for k, v in rec.parameters.items()})
            row["rec_predicted"] = rec.predicted
            if callback is not None:
                callback(row)

    ask_tell(calibrator, evaluate, budget, batch_size, after)
    return pd.DataFrame(rows)


def space_of(env) -> dict:
    """The calibrator's search box: the environment's physical ranges of its varied parameters."""
    return dict(env.unwrapped.ranges)
