"""Evaluations of a campaign: one Gymnasium step each, run in the worker pool, stored before use.

An evaluation is defined by its stage, the environment id and keyword arguments, the
physical parameters proposed and the seed: `reset(seed=seed)` then one `step` at the action
of those parameters. The driver reads only what the Gymnasium API returns: the observation
([simulated observable, target]) and `info` (the observable by name, the target and its
tolerance in the observable's unit, the diagnostics).

Failure rule (counted in the report): an evaluation the engine stops (a blow-up, a granule
that never comes to rest) is stored as `failed` with the engine's message and retried once
with another seed (seed + RETRY_SEED_STEP); if that fails too, the point is skipped: the
calibrator is not told, and the evaluations count against the budget. A worker process that
dies is replaced and its unfinished evaluations resubmitted, at most LOST_WORKER_RETRIES
times; after that they are stored as `lost` and skipped.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import time

from .. import __version__
from ..pool import WorkerLost

RETRY_SEED_STEP = 1_000_003
LOST_WORKER_RETRIES = 2
# Fault injection (the resume test's): with this variable set to N, the process that stores the
# evaluations kills itself (SIGKILL: no clean-up, as `kill -9`) right after storing its N-th.
KILL_AFTER_ENV = "ZBGYM_KILL_AFTER_EVALUATIONS"


def task_key(task: dict) -> str:
    text = json.dumps({k: task[k] for k in ("stage", "env", "env_kwargs", "parameters", "seed")},
                      sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def make_task(stage: str, env_id: str, env_kwargs: dict, parameters: dict, seed: int, attempt: int = 0,
              picture: str | None = None) -> dict:
    task = {"stage": stage, "env": env_id, "env_kwargs": env_kwargs, "parameters": dict(parameters),
            "seed": int(seed), "attempt": attempt, "picture": picture}
    task["key"] = task_key(task)
    return task


def evaluate(task: dict) -> dict:
    """One evaluation as a store row (module level: it runs in worker processes)."""
    import gymnasium as gym
    import numpy as np

    import zbgym  # noqa: F401  (registers the environments in a fresh worker)
    from ..dem import SimulationError

    kwargs = dict(task["env_kwargs"])
    if task.get("picture"):
        kwargs["render_mode"] = "rgb_array"
    env = gym.make(task["env"], **kwargs)
    base = env.unwrapped
    row = {"key": task["key"], "stage": task["stage"], "env": task["env"],
           "fidelity": kwargs.get("fidelity"), "seed": task["seed"], "parameters": task["parameters"],
           "attempt": task["attempt"], "version": __version__}
    t0 = time.perf_counter()
    try:
        env.reset(seed=task["seed"])
        obs, _, _, _, info = env.step(base.to_action(task["parameters"]))
    except (SimulationError, RuntimeError, ValueError) as err:
        # ValueError: an input the bench can only judge while running (a fill that settles
        # above the cylinder); the inputs it can judge up front are checked before any run.
        row.update(value=None, status="failed", error=f"{type(err).__name__}: {err}", info={})
    else:
        name = info["observable"]
        row.update(value=float(info[name]), status="ok", error="",
                   info={"observable": name, "target": info["target"], "tolerance": info["tolerance"],
                         "observation": [float(v) for v in obs], "parameters_used": info["parameters"],
                         "bench_seed": info["seed"], "details": info["details"]})
        if task.get("picture"):
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            plt.imsave(task["picture"], np.asarray(env.render()))
    env.close()
    row["seconds"] = time.perf_counter() - t0
    return row


class Evaluator:
    """Runs tasks through the pool, storing each row as it finishes; stored rows are read back,
    never rerun. `counts` tallies what happened, for the report."""

    def __init__(self, store, pool, on_row=None):
        self.store = store
        self.pool = pool
        self.on_row = on_row
        self.counts = {"run": 0, "reused": 0, "failed": 0, "retried": 0, "lost": 0, "skipped": 0}
        self._kill_after = int(os.environ.get(KILL_AFTER_ENV, "0") or 0)

    def _run(self, tasks: list[dict]) -> dict:
        """key -> row for every task, running those not stored yet."""
        rows = {}
        todo = []
        for t in tasks:
            stored = self.store.get(t["key"])
            if stored is not None:
                rows[t["key"]] = stored
                self.counts["reused"] += 1
            else:
                todo.append(t)
        losses = 0
        while todo:
            try:
                for i, row in self.pool.map(evaluate, todo):
                    self.store.put(row)  # on disk before anything uses it
                    rows[row["key"]] = row
                    self.counts["run"] += 1
                    if self._kill_after and self.counts["run"] >= self._kill_after:
                        os.kill(os.getpid(), signal.SIGKILL)
                    if self.on_row is not None:
                        self.on_row(row)
            except WorkerLost as err:
                losses += 1
                todo = [t for t in todo if t["key"] not in rows]
                if losses > LOST_WORKER_RETRIES:
                    for t in todo:
                        row = {"key": t["key"], "stage": t["stage"], "env": t["env"],
                               "fidelity": t["env_kwargs"].get("fidelity"), "seed": t["seed"],
                               "parameters": t["parameters"], "attempt": t["attempt"], "value": None,
                               "status": "lost", "error": str(err), "info": {}, "seconds": 0.0,
                               "version": __version__}
                        self.store.put(row)
                        rows[t["key"]] = row
                        self.counts["lost"] += 1
                    todo = []
                continue
            todo = []
        return rows

    def run(self, tasks: list[dict]) -> list[dict]:
        """The final row of each task in order: its own if ok, else that of its retry (a
        failure is retried once with another seed); failed ones keep status != "ok"."""
        rows = self._run(tasks)
        final = [rows[t["key"]] for t in tasks]
        retry = [(i, t) for i, (t, r) in enumerate(zip(tasks, final)) if r["status"] == "failed" and t["attempt"] == 0]
        self.counts["failed"] += sum(r["status"] == "failed" for r in final)
        if retry:
            again = [make_task(t["stage"], t["env"], t["env_kwargs"], t["parameters"], t["seed"] + RETRY_SEED_STEP,
                               attempt=1, picture=t.get("picture")) for _, t in retry]
            self.counts["retried"] += len(again)
            rows2 = self._run(again)
            for (i, _), t2 in zip(retry, again):
                final[i] = rows2[t2["key"]]
                if final[i]["status"] == "failed":
                    self.counts["failed"] += 1
        self.counts["skipped"] += sum(r["status"] != "ok" for r in final)
        return final
