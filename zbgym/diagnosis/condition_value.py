"""What a condition not yet measured would add to a diagnosis (for example a second cylinder
diameter in the repose): the verdict's model and the sphere, each at the parameters the
diagnosis fitted, simulated there, and their difference against the error it would be read
with.

Each model was fitted to the measured conditions, so what a measurement at the new condition
can tell them apart by is the contrast: how far their predictions part there, less how far
they part at the measured conditions (nothing, where one condition was fitted by the test's
own parameter, as a repose of one cylinder is). Its square over its variance, lambda, is the
non-centrality the new condition adds to the likelihood-ratio statistic of the effect if the
effect is real (about lambda + 1 on average, against about 1 if it is not); the refit of the
test's parameter on both conditions takes some of it back where the two models' slopes in
that parameter differ, so lambda is an upper estimate. The variance: the new condition's
measured mean ((noise^2 + sd^2) / repeats), both simulated means there (sd^2 / seeds each),
and the measured condition's mean.

    python scripts/condition_value.py DIAG --test repose --condition cylinder_diameter_mm=40 --seeds 4 --json
"""
from __future__ import annotations

import math

import numpy as np

from ..sweep import sweep
from .surface import CALIBRATION, bench_conditions, condition_seeds


def fitted_models(result: dict, test: str, effect: str | None = None) -> dict:
    """{"none": (parameters, effects), effect: (...)} of a diagnosis result (diagnosis.json):
    the sphere at its fitted parameter of `test`, the effect (default the verdict) at its fitted
    parameter and strength, both on the diagnosis's base model."""
    effect = effect or result["verdict"]
    if effect == "none":
        raise ValueError("the verdict is none: name the candidate to compare with the sphere (--effect)")
    entry = next((r for r in result["ranking"] if r["effect"] == effect), None)
    if entry is None or not entry.get("simulated_in_every_test", True):
        raise ValueError(f"{effect} was not simulated in every test of the diagnosis; choose one of: "
                         + ", ".join(r["effect"] for r in result["ranking"] if r.get("simulated_in_every_test", True)))
    if result["verdict"] != effect:
        raise ValueError(f"only the verdict's fit ({result['verdict']}) is kept in the result; {effect} is not it")
    fit = result["after"]
    if test not in result["where"]["tests"]:
        raise ValueError(f"the diagnosis did not fit {test}; it fitted: {', '.join(result['where']['tests'])}")
    base = result.get("base") or {}
    base_parameters, base_effects = dict(base.get("parameters") or {}), dict(base.get("effects") or {})
    parameter = CALIBRATION[test].parameter
    sphere = ({**base_parameters, parameter: float(result["where"]["tests"][test]["value"])}, base_effects)
    model = ({**base_parameters, parameter: float(fit["tests"][test]["value"])},
             {**base_effects, effect: float(entry["strength"])})
    return {"none": sphere, effect: model}


def condition_value(result: dict, table, test: str, condition: dict, seeds: int = 4, repeats: int | None = None,
                    effect: str | None = None, workers=1, cache=None, progress: bool | None = None) -> dict:
    """The contrast a measurement of `test` at `condition` (the file's condition columns; those
    not given as the file's first condition of the test) would
    add between the sphere and `effect` (default the verdict), each at its fitted values, for
    a diagnosis `result` (diagnosis.json) of the measurement `table`: `seeds` runs of each
    there; `repeats` of the new measurement (default the measured conditions' most). Returns
    the models' means and s.d.s there, their difference there and at the measured conditions,
    the contrast, its standard error, lambda and the runs' core-seconds."""
    from .stats import pool

    if test not in CALIBRATION:
        raise ValueError(f"unknown test {test!r}; choose one of: {', '.join(CALIBRATION)}")
    if not 2 <= seeds <= 100:
        raise ValueError(f"seeds must be 2-100 (runs per model, for their s.d.), got {seeds}")
    models = fitted_models(result, test, effect)
    effect = next(e for e in models if e != "none")
    noise = float(result["noise_sd"][test])
    data = pool(test, table[table["test"] == test].to_dict("records"), noise)
    unknown = set(condition) - set(data.conditions[0])
    if unknown:
        raise ValueError(f"unknown condition(s) of {test}: {', '.join(sorted(unknown))}; "
                         f"its conditions: {', '.join(data.conditions[0])}")
    condition = {**data.conditions[0], **{k: float(v) for k, v in condition.items()}}  # the rest as measured
    fidelity = result.get("fidelity") if test == "repose" else None
    bench = bench_conditions(test, condition, fidelity) if fidelity else bench_conditions(test, condition)
    values, seconds = {}, 0.0
    for name, (parameters, effects) in models.items():
        df = sweep(test, [bench], [condition_seeds(test, condition, seeds)], parameters=parameters, effects=effects,
                   fidelity=fidelity, config=CALIBRATION[test].config, workers=workers, out=cache,
                   progress=progress)
        bad = df[df["status"] != "ok"]
        if len(bad):
            raise RuntimeError(f"{len(bad)} of {name}'s runs at {condition} failed: {bad['error'].iloc[0]}")
        values[name], seconds = df["value"].to_numpy(dtype=float), seconds + float(df["seconds"].sum())
    sd = math.sqrt(np.mean([v.var(ddof=1) for v in values.values()]))  # every model's scatter alike
    # At the measured conditions: how far the two fits part already (their simulated means),
    # and the error of that difference: the measured mean's, and both simulated means'.
    sphere = {tuple(sorted(r["condition"].items())): r["simulated"] for r in result["where"]["tests"][test]["residuals"]}
    fitted = {tuple(sorted(r["condition"].items())): r["simulated"] for r in result["after"]["tests"][test]["residuals"]}
    old_gap = float(np.mean([fitted[k] - sphere[k] for k in sphere]))
    cal = CALIBRATION[test]
    k_sphere, k_effect = cal.seeds, cal.candidate_seeds or cal.seeds
    old_var = float(np.mean((noise**2 + sd**2) / data.n + sd**2 / k_sphere + sd**2 / k_effect)) / data.m
    n = repeats or int(data.n.max())
    new_gap = float(values[effect].mean() - values["none"].mean())
    contrast = new_gap - old_gap
    var = (noise**2 + sd**2) / n + 2 * sd**2 / seeds + old_var
    return {"test": test, "condition": dict(condition), "effect": effect, "seeds": seeds, "repeats": n,
            "sphere": _summary(values["none"], models["none"]), effect: _summary(values[effect], models[effect]),
            "difference_there": new_gap, "difference_at_measured": old_gap,
            "contrast": contrast, "contrast_se": math.sqrt(var), "lambda": contrast**2 / var,
            "noise_sd": noise, "scatter_sd": sd, "core_seconds": seconds}


def _summary(values, model) -> dict:
    return {"mean": float(values.mean()), "sd": float(values.std(ddof=1)), "runs": int(len(values)),
            "parameters": model[0], "effects": model[1]}
