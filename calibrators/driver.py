"""One campaign loop for every calibrator and every zbgym environment."""
from __future__ import annotations

import pandas as pd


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
    while len(rows) < budget:
        xs = calibrator.ask(min(batch_size, budget - len(rows)))
        ys = []
        for x in xs:
            params = dict(zip(calibrator.names, x))
            _, reward, terminated, truncated, info = env.step(base.to_action(params))
            ys.append(info[observable])
            rows.append({"n": len(rows) + 1, **{f"x_{k}": v for k, v in params.items()},
                         observable: info[observable], "reward": reward, "seed": info["seed"]})
            if terminated or truncated:
                env.reset()
        calibrator.tell(xs, ys)
        rec = calibrator.recommend()
        for row in rows[-len(xs):]:
            row.update({f"rec_{k}": v for k, v in rec.parameters.items()})
            row["rec_predicted"] = rec.predicted
            if callback is not None:
                callback(row)
    return pd.DataFrame(rows)


def space_of(env) -> dict:
    """The calibrator's search box: the environment's physical ranges of its varied parameters."""
    return dict(env.unwrapped.ranges)
