"""Synthetic measurements: what a laboratory would measure if the granule were the sphere model
plus some unmodelled effects, written as a measurement file (zbgym.measurements).

    from zbgym.synth import synthesize
    table = synthesize({"air_drag": 0.5}, tests=("drop", "roll"), repeats=5, seed=1)

Each repeat is one bench run with its own seed (a shape or size spread draws another granule
and orientation each time) plus Gaussian measurement noise of the test's `NOISE_SD`, clipped to
the observable's range. The table holds test, conditions, observable, value and repeat only:
nothing in it names the effects. Same arguments, same numbers, bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .benches import BENCHES
from .benches import drop, roll
from .benches.repose import conditions_for
from .measurements import condition_columns, experiment_conditions
from .sweep import grid, sweep

# The conditions a synthetic campaign measures at by default: each test at several values of
# the condition its candidate effects act through (docs/study.md).
DEFAULT_CONDITIONS = {
    "drop": grid(drop_height_mm=[10.0, 20.0, 40.0, 80.0, 160.0, 320.0]),
    "roll": grid(slope_length_mm=[20.0, 40.0, 80.0, 120.0]),
    "slip": grid(lift_speed_mm_s=[5.0, 10.0, 20.0, 40.0]),
    "repose": grid(cylinder_diameter_mm=[30.0, 40.0, 50.0]),
}
DEFAULT_TESTS = ("drop", "roll", "slip")  # repose costs minutes per run; ask for it by name
# Measurement noise, standard deviation per repeat: a 500 fps camera's height reading (drop),
# a protractor on the plate (slip), a tape over metres of sheet and where a real granule
# comes to rest on it (roll: about 1 % of the study's distances), the silhouette fit (repose).
NOISE_SD = {"drop": 0.2, "slip": 0.3, "roll": 10.0, "repose": 0.3}
# Real piles are converged: a file made or diagnosed at `fast` numerics (a 5 mm/s lift, a 120 mm
# sheet) reads 4-9 deg lower than at `paper` (2 mm/s, 180 mm), by more at 40 mm than at 50, and
# the diagnosis read that bias as an effect (docs/diagnosis.md, "The repose at converged numerics").
REPOSE_FIDELITY = "paper"
# The `fast` preset's granules are 100 times softer than the real ones; clumps (whose spheres
# are smaller than the granule) and mixed sizes (small granules under large ones) then overlap
# past the engine's 50 % limit while the fill settles. Ten times softer holds for every effect
# (docs/measurements.md), at about five times the cost.
REPOSE_STIFFNESS_SCALE = 0.1
MAX_REPEATS = 100
# Numerics of the synthetic laboratory: the drop's and the roll's impacts at their finer steps
# (the others converge at their defaults), so that what the data show is physics, not the step.
NUMERICS = {"drop": drop.CONVERGED, "roll": roll.CONVERGED}


def material_model(material, parameters: dict | None, effects: dict | None) -> tuple[dict, dict]:
    """(parameters, effects) of a synthetic laboratory whose granule is a material card's:
    its six parameters and effects, the given ones on top. A card whose granule or law is not
    what its effects make (a hand-written clump) cannot be expressed as effects, and is refused."""
    from . import effects as fx
    from .material import MaterialCard, load_material

    card = load_material(material, warn=False)
    plain = MaterialCard(dict(card.parameters), effects=dict(card.effects))
    if plain.granule != card.granule or plain.law != card.law:
        raise ValueError("synth --material: the card's granule or contact law is not what its effects make "
                         f"({', '.join(card.effects) or 'no effects'}); synth builds its model from effects only")
    given = fx.resolve(effects)
    return {**card.parameters, **(parameters or {})}, {**card.effects, **given}


def repeat_seeds(seed: int, repeats: int) -> list[int]:
    """The bench seeds of a campaign's repeats: distinct for every (seed, repeat)."""
    return [MAX_REPEATS * seed + r for r in range(repeats)]


def simulation_conditions(test: str, given: dict, fidelity: str) -> dict:
    """The bench conditions of a measurement's conditions. Repose fills to a stated height, so
    a wider cylinder holds more granules (the preset's count fills its own cylinder only), at
    REPOSE_STIFFNESS_SCALE (or a preset's own scale if that is stiffer)."""
    if test != "repose":
        return dict(given)
    out = dict(given)
    preset = conditions_for(fidelity)
    out.setdefault("fill_height_mm", preset["fill_height_mm"].default)
    out.setdefault("stiffness_scale", max(REPOSE_STIFFNESS_SCALE, preset["stiffness_scale"].default))
    return out


def synthesize(effects: dict | None, tests=DEFAULT_TESTS, conditions: list[tuple[str, dict]] | None = None,
               repeats: int = 5, noise_sd: dict | None = None, seed: int = 0, parameters: dict | None = None,
               fidelity: str = REPOSE_FIDELITY, workers=1, progress: bool | None = None,
               material=None, granule=None) -> pd.DataFrame:
    """A measurement table (kind "repeat") of `tests` at `conditions` ([(test, {name: value})];
    default DEFAULT_CONDITIONS), `repeats` per condition, with the named effects switched on.
    The model's contact parameters are `parameters` over the study's (each bench's defaults);
    `material` (a card, zbgym.material) supplies its parameters and effects beneath the given ones;
    `granule` a granule card (zbgym.granule_card) the model's granule, the study's sphere when None."""
    tests = tuple(tests)
    if material is not None:
        parameters, effects = material_model(material, parameters, effects)
    # (names and values are judged by the benches' resolve_parameters as the runs are planned,
    # before any runs)
    for t in tests:
        if t not in BENCHES:
            raise ValueError(f"unknown test {t!r}; tests: {', '.join(BENCHES)}")
    if not isinstance(repeats, int) or not 1 <= repeats <= MAX_REPEATS:
        raise ValueError(f"repeats must be a whole number in [1, {MAX_REPEATS}], got {repeats!r}")
    if not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    sd = dict(NOISE_SD)
    for t, v in (noise_sd or {}).items():
        if t not in BENCHES:
            raise ValueError(f"noise sd for unknown test {t!r}; tests: {', '.join(BENCHES)}")
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"noise sd of {t} must be a number >= 0, got {v!r}")
        sd[t] = float(v)
    if conditions is None:
        conditions = [(t, c) for t in tests for c in DEFAULT_CONDITIONS[t]]
    else:
        conditions = [(t, c) for t, c in conditions if t in tests]
        missing = [t for t in tests if t not in {t for t, _ in conditions}]
        if missing:
            raise ValueError(f"the conditions give no condition set for {', '.join(missing)}")
    seeds = repeat_seeds(seed, repeats)
    rng = np.random.default_rng([seed, 2])  # the noise, apart from the benches' own streams
    cols = condition_columns()
    rows = []
    for test in tests:
        sets = [simulation_conditions(test, c, fidelity) for t, c in conditions if t == test]
        df = sweep(test, sets, seeds, parameters=parameters, effects=effects, config=NUMERICS.get(test),
                   fidelity=fidelity if test == "repose" else None, workers=workers, progress=progress,
                   granule=granule)
        failed = df[df["status"] != "ok"]
        if len(failed):
            raise RuntimeError(f"synth: {len(failed)} {test} runs failed, e.g. at seed {failed['seed'].iloc[0]}: "
                               f"{failed['error'].iloc[0]}")
        lo, hi = BENCHES[test].OBSERVABLE_RANGE
        declared = experiment_conditions(test)
        for r in df.to_dict("records"):
            noisy = min(hi, max(lo, r["value"] + sd[test] * rng.standard_normal()))
            row = {"test": test, "observable": r["observable"], "kind": "repeat", "value": float(noisy),
                   "sd": math.nan, "n": 1, "repeat": seeds.index(int(r["seed"])) + 1}
            row.update({c: (float(r[c]) if c in declared else math.nan) for c in cols})
            rows.append(row)
    return pd.DataFrame(rows, columns=["test", "observable", "kind", "value", "sd", "n", "repeat", *cols])
