"""`zbgym calibrate`: the whole calibration from a measurement file to a report and a material
card, resumable, on local processes or a Dask cluster.

    from zbgym.campaign import calibrate
    result = calibrate(out="calib", workers=2)              # the shipped measurements
    result = calibrate("mine.csv", calibrator="rsm", quick=True, out="calib-quick")

Stages (zbgym.campaign.stages): drop -> e_pw, slip -> mu_s_pw, roll -> mu_r_pw, each a
campaign of `budget` evaluations of one calibrator (zbgym.campaign.driver), then repose ->
e_pp, mu_s_pp, mu_r_pp by the multi-fidelity stage (zbgym.campaign.multifidelity), each
stage with the values calibrated before it fixed. Then the fit (zbgym.campaign.fit): every
test run at the card's own values and judged against its measurement. Every evaluation goes
to DIR/campaign.sqlite before it is used; `resume=True` continues a stopped campaign and ends
with the same numbers. Everything is checked before any run starts (ValueError).

`effects` ({name: strength}, zbgym.effects) calibrates a model with unmodelled effects on,
in every stage and in the fit; the card carries them. `effect_intervals` ({name: (lo, hi)},
e.g. a diagnosis's interval of the strength) enters the uncertainties: the single-granule
stages are run again at each end of the interval, and each parameter's spread between the
ends is added to its uncertainty (zbgym.campaign.effect, docs/calibration.md).
"""
from __future__ import annotations

import hashlib
import math
import sys
import time
from pathlib import Path

from calibrators import CALIBRATORS

from .. import __version__
from ..effects import EFFECTS
from ..synth import NUMERICS
from ..effects import resolve as resolve_effects
from ..measurements import MeasurementError, load_measurements, study_measurements
from ..pool import WorkerPool
from .driver import (RANDOM_REPEATS, SEED_STRIDE, build_calibrator, calibrator_for, env_target, evaluate_points,
                     local_fit, local_scatter, run_stage)
from .evaluate import Evaluator
from .fit import REPOSE_RUNS, Z_MET, fit_kwargs, fit_points, fit_status, fit_tasks
from .multifidelity import CHECK_PILES, run_repose_stage
from .stages import ORDER, parse_ranges, stages_from
from .store import CampaignStore

DEFAULT_CALIBRATOR = "gpbo"  # the competition's winner (docs/calibrators.md)
BUDGET = {"full": 12, "quick": 8}  # evaluations per single-parameter stage
MAX_BUDGET = 499  # seeds base + n (n < 2 x 499 when extended) stay below the checks' base + 998, + 999
REPOSE_BUDGET = {"full": (40, 10), "quick": (16, 0)}  # (fast runs, paper runs)
# What the file's repose measurement is: a real pile, matched through the multi-fidelity stage
# at the converged `paper` numerics; or a pile made at the `fast` bench's numerics (a
# synthetic file's, `zbgym synth`), matched by fast piles at the file's conditions alone.
REPOSE_FIDELITIES = ("paper", "fast")
STORE = "campaign.sqlite"


def _data(path):
    """(table, label, sha256) of the measurement file, or the shipped study file."""
    from importlib import resources

    if path is None:
        ref = resources.files("zbgym.data") / "study_measurements.csv"
        return study_measurements(), "zbgym/data/study_measurements.csv (shipped)", \
            hashlib.sha256(ref.read_bytes()).hexdigest()
    p = Path(path)
    try:
        table = load_measurements(p)
    except MeasurementError:
        raise
    except OSError as err:
        raise ValueError(f"--data {path}: {err.strerror}") from None
    return table, str(p), hashlib.sha256(p.read_bytes()).hexdigest()


def check_effects(effects=None, effect_intervals=None) -> tuple[dict, dict]:
    """(effects, intervals) validated: strengths in [0, 1] by name or physical parameter, each
    interval a pair in [0, 1] holding its strength. Raises ValueError."""
    fx = {k: v for k, v in resolve_effects(effects).items() if v > 0.0}
    intervals = {}
    for name, iv in (effect_intervals or {}).items():
        if name not in fx:
            raise ValueError(f"an interval is given for the effect {name!r}, which is not switched on")
        lo, hi = (float(v) for v in iv)
        if not (0.0 <= lo <= fx[name] <= hi <= 1.0):
            raise ValueError(f"the interval {lo:g}-{hi:g} of {name} must hold its strength {fx[name]:g} and lie "
                             "in [0, 1]")
        intervals[name] = (lo, hi)
    return fx, intervals


def check(data=None, calibrator=DEFAULT_CALIBRATOR, budget=None, repose_budget=None, workers=1, batch=None,
          quick=False, seed=0, ranges=None, tests=ORDER, effects=None, effect_intervals=None, fit_runs=None,
          repose_fidelity="paper", granule=None):
    """Every input validated; returns (stages, spec, table label). Raises ValueError. The grid
    calibrator fits one parameter: with it, the repose stage uses rsm (the study's pairing).
    `repose_fidelity` "fast": the file's repose was made at the fast bench's numerics (as
    `zbgym synth` makes it), so the stage and the fit run fast piles at its conditions and
    no paper pile (REPOSE_FIDELITIES). `granule`: a granule card (zbgym.granule_card) the model
    is made of, the study's sphere when None."""
    if calibrator not in CALIBRATORS:
        raise ValueError(f"unknown calibrator {calibrator!r}; choose from {', '.join(CALIBRATORS)}")
    mode = "quick" if quick else "full"
    budget = BUDGET[mode] if budget is None else budget
    if repose_fidelity not in REPOSE_FIDELITIES:
        raise ValueError(f"repose fidelity must be one of {', '.join(REPOSE_FIDELITIES)}, got {repose_fidelity!r}")
    consistent = repose_fidelity == "fast"
    if consistent and repose_budget is not None and repose_budget[1] != 0:
        raise ValueError(f"--repose-evals {repose_budget[0]},{repose_budget[1]}: with --repose-fidelity fast the "
                         "stage runs no paper pile; give FAST,0")
    n_low, n_high = REPOSE_BUDGET[mode] if repose_budget is None else repose_budget
    n_high = 0 if consistent else n_high
    if not isinstance(budget, int) or not 1 <= budget <= MAX_BUDGET:
        # a stage's evaluation seeds (base + n, twice the budget if extended) stay below its checks'
        raise ValueError(f"--evals must be a whole number in [1, {MAX_BUDGET}], got {budget!r}")
    if not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    batch = workers if batch is None else batch
    if not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch must be a whole number >= 1, got {batch!r}")
    unknown = [t for t in tests if t not in ORDER]
    if unknown or not tests:
        raise ValueError(f"unknown tests {unknown}; choose from {', '.join(ORDER)}")
    fx, intervals = check_effects(effects, effect_intervals)
    if granule is not None:
        from ..effects import apply as apply_effects
        from ..granule_card import card_fields, load_granule

        granule = card_fields(granule)
        apply_effects(fx, load_granule(granule), None)  # an effect the card's granule cannot take, refused here
    fit_runs = (REPOSE_RUNS["full"] if consistent else REPOSE_RUNS[mode]) if fit_runs is None else fit_runs
    if not isinstance(fit_runs, int) or not 0 <= fit_runs <= 64:
        raise ValueError(f"fit runs must be a whole number in [0, 64], got {fit_runs!r}")
    table, label, digest = _data(data)
    stages = stages_from(table, parse_ranges(ranges), tests, repose_fidelity)
    for st in stages:
        cal = calibrator_for(calibrator, len(st.varied))
        need = CALIBRATORS[cal].min_budget(len(st.varied))
        if st.test != "repose" and budget < need:
            raise ValueError(f"--evals {budget} is below {cal}'s minimum of {need} evaluations for the "
                             f"{st.test} stage")
        if st.test == "repose":
            design = 2 * len(st.varied) + 2
            if n_low < max(need, design) + 1:
                raise ValueError(f"--repose-evals {n_low},{n_high}: the repose stage needs at least "
                                 f"{max(need, design) + 1} low-fidelity runs ({cal}'s minimum or the "
                                 f"{design}-point design, plus one)")
            if n_high < 0:
                raise ValueError("--repose-evals: paper runs must be >= 0")
    _check_environments(stages, repose_fidelity)
    spec = {"data_sha256": digest, "calibrator": calibrator, "budget": budget, "repose_budget": [n_low, n_high],
            "seed": seed, "batch": batch, "ranges": {st.test: {k: list(v) for k, v in st.ranges.items()}
                                                     for st in stages},
            "tests": [st.test for st in stages], "zbgym_version": __version__,
            "effects": fx, "effect_intervals": {k: list(v) for k, v in intervals.items()}, "fit_runs": fit_runs,
            "repose_fidelity": repose_fidelity, **({"granule": granule} if granule is not None else {})}
    return stages, spec, label


def _check_environments(stages, spec_fidelity: str = "paper"):
    """Targets, boxes and conditions as each stage's environment and bench will take them."""
    import gymnasium as gym

    from ..benches.base import resolve_conditions
    from ..sweep import declared_conditions

    for st in stages:
        for pt in st.points or [st]:
            env = gym.make(st.env_id, target=pt.target, ranges=dict(st.ranges))
            env.close()
            if st.env is None:
                fidelity = spec_fidelity if st.test == "repose" else None
                resolve_conditions(st.test, declared_conditions(st.test, fidelity), pt.conditions)


def calibrate(data=None, calibrator=DEFAULT_CALIBRATOR, budget=None, repose_budget=None, workers=1,
              scheduler=None, out="calibration", resume=False, quick=False, seed=0, ranges=None, batch=None,
              tests=ORDER, progress=None, command=None, vtk=None, effects=None, effect_intervals=None,
              fit_runs=None, origin=None, repose_fidelity="paper", granule=None) -> dict:
    """Run (or resume) a calibration campaign; returns the results dict (results.json).
    `fit_runs`: repose piles at the card's values (default 4; --quick 0); `origin`: where the
    effects came from (a diagnosis folder), for the report."""
    t0 = time.perf_counter()
    stages, spec, label = check(data, calibrator, budget, repose_budget, workers, batch, quick, seed, ranges, tests,
                                effects, effect_intervals, fit_runs, repose_fidelity, granule)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    held = out / STORE
    if resume and not held.exists():
        raise ValueError(f"--resume: {out} holds no campaign ({STORE} not found)")
    pool = WorkerPool(workers, scheduler)  # an unreachable scheduler fails here, before any run
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    store = CampaignStore(held)
    try:
        store.claim(spec, resume)
    except ValueError:
        store.close()
        pool.close()
        raise
    show = progress if progress is not None else sys.stderr.isatty()
    evaluator = Evaluator(store, pool)
    fx = spec["effects"]
    try:
        fixed, results_stages = _run_stages(stages, calibrator, spec, fx, evaluator, show, out, tag="")
        ends = _interval_ends(stages, calibrator, spec, evaluator, show, out)
        fit = _fit(stages, fixed, spec, results_stages, evaluator, show)
        campaign_seconds = store.elapsed()
    finally:
        store.close()
        pool_desc = pool.description
        pool.close()
    from .report import write_outputs

    return write_outputs(out, stages, results_stages, fixed, spec, label, evaluator.counts,
                         time.perf_counter() - t0, campaign_seconds, pool_desc, command, vtk, fit=fit,
                         interval_ends=ends, origin=origin)


def _run_stages(stages, calibrator, spec, effects: dict, evaluator, show, out: Path, tag: str):
    """The stages in order, each with the values calibrated before it fixed; returns (the
    calibrated values, the stages' results). `tag` names a rerun at an effect strength other
    than the campaign's (its evaluations are stored under stage names of their own)."""
    fixed = {}
    results_stages = []
    for st in stages:
        base = SEED_STRIDE * spec["seed"] + 1000 * ORDER.index(st.test)
        cal_name = calibrator_for(calibrator, len(st.varied))
        bar = _bar(show, st, spec, tag)
        try:
            if st.test == "repose":
                n_low, n_high = spec["repose_budget"]
                res = run_repose_stage(st, cal_name, n_low, n_high, spec["batch"], evaluator, dict(fixed),
                                       spec["seed"], base, pictures_dir=out / "figures", bar=bar, effects=effects,
                                       consistent=spec["repose_fidelity"] == "fast", granule=spec.get("granule"))
                results_stages.append({"test": "repose", "calibrator": cal_name, **res})
                fixed.update(res["parameters"])
                continue
            kwargs = stage_kwargs(st, fixed, effects, spec.get("granule"))
            target, tolerance, observable = env_target(st.env_id, kwargs)
            cal = build_calibrator(cal_name, dict(st.ranges), target, spec["seed"])
            repeats = RANDOM_REPEATS if _random_granule(spec, effects) else 1
            history = run_stage(st.test + tag, st.env_id, kwargs, cal, spec["budget"], spec["batch"], evaluator,
                                base, bar, repeats)
            rec = cal.recommend()
            name = st.varied[0]
            # The stage's check: one run at the calibrated value with the stage's own fixed values
            # (the fit at the card's values follows the stages).
            check_row = evaluate_points(evaluator, st.test + tag, st.env_id, kwargs, [rec.parameters], [base + 999],
                                        repeats)[0]
            extended = 0
            if _check_missed(check_row, target, tolerance, st, history, rec.parameters[name]):
                # A budget spent before the check met the target (a drawn granule's noisy runs can
                # mislead the first evaluations): the same calibrator goes on for one budget more.
                extended = spec["budget"]
                if bar is not None:
                    bar.total += extended
                    bar.refresh()
                run_stage(st.test + tag, st.env_id, kwargs, cal, extended, spec["batch"], evaluator, base, bar,
                          repeats, history)
                rec = cal.recommend()
                check_row = evaluate_points(evaluator, st.test + tag, st.env_id, kwargs, [rec.parameters],
                                            [base + 998], repeats)[0]
        finally:
            if bar is not None:
                bar.close()
        value = rec.parameters[name]
        slope, fit_se = local_fit(history, name, value)
        # The measured mean's standard error; for a randomised granule the stage's own (the
        # value was read off runs that scatter); and how far the calibrator stopped from the
        # target (its check run's miss: a budget spent before the tolerance was reached).
        miss = abs(check_row["value"] - target) if check_row["status"] == "ok" else 0.0
        unc = (math.sqrt(st.target_se**2 + fit_se**2 + miss**2) / abs(slope)) if (st.target_se and slope) else None
        # its degrees of freedom (Welch-Satterthwaite): the measured part's; the others known
        dof = (None if unc is None else math.inf if not math.isfinite(st.target_dof) else
               (st.target_se**2 + fit_se**2 + miss**2) ** 2 / (st.target_se**4 / st.target_dof))
        results_stages.append({
            "test": st.test, "calibrator": cal_name, "observable": observable, "parameters": dict(rec.parameters),
            "uncertainty": {name: unc}, "uncertainty_dof": {name: dof}, "slope": slope, "target": target,
            "tolerance": tolerance,
            "target_se": st.target_se, "measured_sd": st.target_sd, "n_measured": st.n,
            "conditions": st.conditions, "simulated": check_row["value"], "check_status": check_row["status"],
            "evaluations": len(history), "extended": extended, "runs_per_evaluation": repeats,
            "failed": sum(h["status"] != "ok" for h in history),
            "note": rec.note, "history": history,
            "at_edge": bool(min(abs(value - st.ranges[name][0]), abs(value - st.ranges[name][1]))
                            <= 0.01 * (st.ranges[name][1] - st.ranges[name][0])),
        })
        if st.multi:
            results_stages[-1]["points"] = [
                {"conditions": pt.conditions, "measured": pt.target, "measured_se": pt.target_se, "n": pt.n,
                 "weight": w, "simulated": v} for pt, w, v in zip(st.points, st.weights(), check_row["values"])]
        fixed.update(rec.parameters)
    return fixed, results_stages


def _check_missed(check_row: dict, target: float, tolerance: float, st, history: list, value: float) -> bool:
    """Whether a stage's check run at its recommendation missed the target by more than both
    the stage's tolerance and Z_MET standard errors of the difference (the measured mean's and
    the check's own: one evaluation's scatter about the stage's local quadratic), away from
    the search box's edges (where more evaluations cannot help)."""
    if check_row["status"] != "ok":
        return False
    lo, hi = st.ranges[st.varied[0]]
    if min(value - lo, hi - value) <= 0.01 * (hi - lo):
        return False
    miss = abs(check_row["value"] - target)
    _, _, scatter = local_scatter(history, st.varied[0], value)
    return miss > tolerance and miss > Z_MET * math.sqrt((st.target_se or 0.0) ** 2 + scatter ** 2)


def _random_granule(spec: dict, effects: dict) -> bool:
    """Whether a run draws its granule (an effect's shape or sizes, or a granule card's)."""
    if any(EFFECTS[e].random for e in effects):
        return True
    if spec.get("granule") is not None:
        from ..granule_card import load_granule

        return load_granule(spec["granule"]).random
    return False


def stage_kwargs(st, fixed: dict, effects: dict, granule: dict | None = None):
    """A single-granule stage's environment keyword arguments: one dict, or for a
    multi-condition stage one per condition set with its "_weight" (driver.evaluate_points)."""
    def one(target, conditions):
        kw = {"target": target, "ranges": st.ranges, "fixed_parameters": dict(fixed), "conditions": dict(conditions)}
        if effects:
            kw["effects"] = dict(effects)
        if granule is not None:
            kw["granule"] = granule
        if st.env is None and st.test in NUMERICS:
            kw["config"] = NUMERICS[st.test]  # impacts at the converged step, as synth and diagnose run them
        return kw

    if not st.multi:
        return one(st.target, st.conditions)
    return [{**one(pt.target, pt.conditions), "_weight": w} for pt, w in zip(st.points, st.weights())]


def _interval_ends(stages, calibrator, spec, evaluator, show, out) -> dict:
    """The single-granule stages again at each end of every effect's strength interval:
    {effect: {"low": {strength, parameters}, "high": {...}}}. The repose stage is not rerun
    (two more multi-fidelity stages would triple its cost); its parameters keep the solution
    set's spread at the calibrated strength."""
    single = [st for st in stages if st.test != "repose"]
    ends = {}
    for name, (lo, hi) in spec["effect_intervals"].items():
        ends[name] = {}
        for side, s in (("low", lo), ("high", hi)):
            fx = {**spec["effects"], name: s}
            if s <= 0.0:
                fx.pop(name)
            fixed, _ = _run_stages(single, calibrator, spec, fx, evaluator, show, out, tag=f"@{name}={s:.6g}")
            ends[name][side] = {"strength": s, "parameters": fixed}
    return ends


def _fit(stages, fixed: dict, spec: dict, results_stages, evaluator, show) -> dict:
    """Every test at the card's values (zbgym.campaign.fit), judged against its measurement."""
    from ..study import STUDY_CALIBRATED

    card = {**STUDY_CALIBRATED, **fixed}
    fx = spec["effects"]
    random_granule = _random_granule(spec, fx)
    fidelity = spec["repose_fidelity"]
    granule = spec.get("granule")
    tasks = fit_tasks(stages, card, fx, random_granule, spec["fit_runs"], SEED_STRIDE * spec["seed"], fidelity,
                      granule)
    flat = [t for ts in tasks.values() for t in ts]
    bar, told = None, evaluator.on_row
    if show and flat:
        from tqdm import tqdm

        bar = tqdm(total=len(flat), desc="fit at the card's values", unit=" run", file=sys.stderr)
        evaluator.on_row = lambda row: bar.update(1)  # as each run lands (a pile takes minutes)
    rows = {}
    try:
        done = evaluator.run(flat)  # one batch: the pool runs them all at once
    finally:
        evaluator.on_row = told
        if bar is not None:
            bar.close()
    k = 0
    for test, ts in tasks.items():
        rows[test] = done[k:k + len(ts)]
        k += len(ts)
    tolerances = {st.test: [env_target(st.env_id, fit_kwargs(st, card, fx, pt, fidelity, granule))[1]
                            for pt in fit_points(st)]
                  for st in stages}
    tolerances = {t: v if len(v) > 1 else v[0] for t, v in tolerances.items()}
    spreads, reasons = {}, {}
    for r in results_stages:
        if r["test"] == "repose":
            if r.get("check"):
                spreads["repose"] = {"runs": r["check"]["runs"], "mean": r["check"]["mean"], "se": r["check"]["se"],
                                     "z": r["check"]["z"], "what": "paper runs spread over the solution set"}
            if spec["fit_runs"] == 0:
                reasons["repose"] = ("no pile at the card's values (--fit-runs 0; --quick's default): "
                                     + ("its values fit the fast bench only" if not r["corrected"] else
                                        "only the solution set's check runs"))
    return fit_status(stages, rows, tolerances, fx, spreads, reasons, fidelity)


def _bar(show, st, spec, tag=""):
    if not show:
        return None
    from tqdm import tqdm

    # a repose stage at the file's fast numerics runs its check piles as well (multifidelity.CHECK_PILES)
    total = (spec["budget"] if st.test != "repose" else
             sum(spec["repose_budget"]) + (CHECK_PILES if spec["repose_fidelity"] == "fast" else 0))
    return tqdm(total=total, desc=f"{st.test}{tag} ({', '.join(st.varied)})", unit=" eval", file=sys.stderr)

