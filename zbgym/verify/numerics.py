"""How far a bench's numerics err, in standard errors of a measurement's mean: the jitter of
its result over a contact parameter (what no smooth surface through the parameter's nodes can
follow) and its distance from the same runs at a finer step.

    from zbgym.benches import drop
    from zbgym.verify.numerics import step_error
    step_error("drop", "e_pw", np.linspace(0.42, 0.46, 21), {"drop_height_mm": 320.0}, drop.CONVERGED,
               reference=EngineConfig(impact_time_step_fraction=0.00125), se=0.2 / 5 ** 0.5)

`python scripts/step_error.py [--flights]` tabulates it (and flight_errors) for the drop and the roll (docs/engine.md,
"Impacts at a finer step").
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..benches import BENCHES


def jitter(x, values, log: bool = False) -> float:
    """The largest deviation of values(x) from a cubic fitted through them (on log values for
    a rolling distance, in its own units)."""
    v = np.asarray(values, dtype=float)
    y = np.log(v) if log else v
    r = y - np.polyval(np.polyfit(np.asarray(x, dtype=float), y, 3), x)
    return float(np.abs(r * v if log else r).max())


def scan(test: str, parameter: str, values, conditions: dict, config=None, seed: int = 0):
    """The bench's result at each parameter value, and the seconds per run."""
    run = BENCHES[test].run
    t0 = time.perf_counter()
    out = np.array([run({parameter: float(v)}, dict(conditions), seed=seed, config=config).value for v in values])
    return out, (time.perf_counter() - t0) / len(out)


def step_error(test: str, parameter: str, values, conditions: dict, config, reference, se: float,
               log: bool = False) -> dict:
    """Jitter over `values` and the largest distance from `reference` numerics, both in units
    of `se`, with the seconds per run of `config`."""
    ours, seconds = scan(test, parameter, values, conditions, config)
    fine, _ = scan(test, parameter, values, conditions, reference)
    x = np.log(values) if log else np.asarray(values, dtype=float)
    return {"jitter_se": jitter(x, ours, log) / se, "from_reference_se": float(np.abs(ours - fine).max()) / se,
            "value": float(ours[len(ours) // 2]), "seconds_per_run": seconds}


def flight_errors(log=print) -> list[dict]:
    """Per effect: the largest distance of the diagnosis's drop from the same drop at the impact
    step throughout (in standard errors), and the seconds per run of each."""
    from ..benches import drop
    from ..dem import EngineConfig
    from ..effects import EFFECTS
    from ..synth import NOISE_SD

    throughout = EngineConfig(time_step_fraction=drop.IMPACT_TIME_STEP_FRACTION)
    se = NOISE_SD["drop"] / math.sqrt(5)
    out = []
    for effect in (None, *EFFECTS):
        effects = None if effect is None else {effect: 0.5}
        for config in (drop.CONVERGED, throughout):  # compiled before timing
            drop.run(config=config, effects=effects)
        gaps, times = [], {0: 0.0, 1: 0.0}
        for height in (10.0, 40.0, 320.0):
            for seed in (1, 2, 3):
                values = []
                for k, config in enumerate((drop.CONVERGED, throughout)):
                    t0 = time.perf_counter()
                    values.append(drop.run(conditions={"drop_height_mm": height}, seed=seed, config=config,
                                           effects=effects).value)
                    times[k] += time.perf_counter() - t0
                gaps.append(abs(values[0] - values[1]) / se)
        row = {"effect": effect or "none", "largest_gap_se": max(gaps), "seconds_per_run": times[0] / len(gaps),
               "seconds_per_run_throughout": times[1] / len(gaps)}
        out.append(row)
        log(f"flights, {row['effect']:18s}: {row['largest_gap_se']:.3f} se from the impact step throughout; "
            f"{1e3 * row['seconds_per_run']:.1f} ms a run against {1e3 * row['seconds_per_run_throughout']:.1f} ms")
    return out
