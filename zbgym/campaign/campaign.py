"""`zbgym calibrate`: the whole calibration from a measurement file to a report and a material
card, resumable, on local processes or a Dask cluster.

    from zbgym.campaign import calibrate
    result = calibrate(out="calib", workers=2)              # the shipped measurements
    result = calibrate("mine.csv", calibrator="rsm", quick=True, out="calib-quick")

Stages (zbgym.campaign.stages): drop -> e_pw, slip -> mu_s_pw, roll -> mu_r_pw, each a
campaign of `budget` evaluations of one calibrator (zbgym.campaign.driver), then repose ->
e_pp, mu_s_pp, mu_r_pp by the multi-fidelity stage (zbgym.campaign.multifidelity), each
stage with the values calibrated before it fixed. Every evaluation goes to
DIR/campaign.sqlite before it is used; `resume=True` continues a stopped campaign and ends
with the same numbers. Everything is checked before any run starts (ValueError).
"""
from __future__ import annotations

import hashlib
import sys
import time
from pathlib import Path

from calibrators import CALIBRATORS

from .. import __version__
from ..measurements import MeasurementError, load_measurements, study_measurements
from ..pool import WorkerPool
from .driver import SEED_STRIDE, build_calibrator, calibrator_for, env_target, local_slope, run_stage
from .evaluate import Evaluator, make_task
from .multifidelity import run_repose_stage
from .stages import ORDER, parse_ranges, stages_from
from .store import CampaignStore

DEFAULT_CALIBRATOR = "gpbo"  # the competition's winner (docs/calibrators.md)
BUDGET = {"full": 12, "quick": 8}  # evaluations per single-parameter stage
REPOSE_BUDGET = {"full": (40, 10), "quick": (16, 0)}  # (fast runs, paper runs)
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


def check(data=None, calibrator=DEFAULT_CALIBRATOR, budget=None, repose_budget=None, workers=1, batch=None,
          quick=False, seed=0, ranges=None, tests=ORDER):
    """Every input validated; returns (stages, spec, table label). Raises ValueError. The grid
    calibrator fits one parameter: with it, the repose stage uses rsm (the study's pairing)."""
    if calibrator not in CALIBRATORS:
        raise ValueError(f"unknown calibrator {calibrator!r}; choose from {', '.join(CALIBRATORS)}")
    mode = "quick" if quick else "full"
    budget = BUDGET[mode] if budget is None else budget
    n_low, n_high = REPOSE_BUDGET[mode] if repose_budget is None else repose_budget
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
    table, label, digest = _data(data)
    stages = stages_from(table, parse_ranges(ranges), tests)
    for st in stages:
        cal = calibrator_for(calibrator, len(st.varied))
        need = CALIBRATORS[cal].min_budget(len(st.varied))
        if st.test != "repose" and budget < need:
            raise ValueError(f"--budget {budget} is below {cal}'s minimum of {need} evaluations for the "
                             f"{st.test} stage")
        if st.test == "repose":
            design = 2 * len(st.varied) + 2
            if n_low < max(need, design) + 1:
                raise ValueError(f"--repose-budget {n_low},{n_high}: the repose stage needs at least "
                                 f"{max(need, design) + 1} low-fidelity runs ({cal}'s minimum or the "
                                 f"{design}-point design, plus one)")
            if n_high < 0:
                raise ValueError("--repose-budget: paper runs must be >= 0")
    _check_environments(stages)
    spec = {"data_sha256": digest, "calibrator": calibrator, "budget": budget, "repose_budget": [n_low, n_high],
            "seed": seed, "batch": batch, "ranges": {st.test: {k: list(v) for k, v in st.ranges.items()}
                                                     for st in stages},
            "tests": [st.test for st in stages], "zbgym_version": __version__}
    return stages, spec, label


def _check_environments(stages):
    """Targets, boxes and conditions as each stage's environment and bench will take them."""
    import gymnasium as gym

    from ..benches.base import resolve_conditions
    from ..sweep import declared_conditions

    for st in stages:
        env = gym.make(st.env_id, target=st.target, ranges=dict(st.ranges))
        env.close()
        if st.env is None:
            resolve_conditions(st.test, declared_conditions(st.test, "paper" if st.test == "repose" else None),
                               st.conditions)


def calibrate(data=None, calibrator=DEFAULT_CALIBRATOR, budget=None, repose_budget=None, workers=1,
              scheduler=None, out="calibration", resume=False, quick=False, seed=0, ranges=None, batch=None,
              tests=ORDER, progress=None, command=None, vtk=None) -> dict:
    """Run (or resume) a calibration campaign; returns the results dict (results.json)."""
    t0 = time.perf_counter()
    stages, spec, label = check(data, calibrator, budget, repose_budget, workers, batch, quick, seed, ranges, tests)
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
    fixed = {}
    results_stages = []
    try:
        for st in stages:
            base = SEED_STRIDE * spec["seed"] + 1000 * ORDER.index(st.test)
            cal_name = calibrator_for(calibrator, len(st.varied))
            bar = _bar(show, st, spec)
            try:
                if st.test == "repose":
                    n_low, n_high = spec["repose_budget"]
                    res = run_repose_stage(st, cal_name, n_low, n_high, spec["batch"], evaluator, dict(fixed),
                                           spec["seed"], base, pictures_dir=out / "figures", bar=bar)
                    results_stages.append({"test": "repose", "calibrator": cal_name, **res})
                    fixed.update(res["parameters"])
                    continue
                kwargs = {"target": st.target, "ranges": st.ranges, "fixed_parameters": dict(fixed),
                          "conditions": dict(st.conditions)}
                target, tolerance, observable = env_target(st.env_id, kwargs)
                cal = build_calibrator(cal_name, dict(st.ranges), target, spec["seed"])
                history = run_stage(st.test, st.env_id, kwargs, cal, spec["budget"], spec["batch"], evaluator,
                                    base, bar)
            finally:
                if bar is not None:
                    bar.close()
            rec = cal.recommend()
            name = st.varied[0]
            value = rec.parameters[name]
            # The final check: one run at the calibrated value (the benches are deterministic).
            check_row = evaluator.run([make_task(st.test, st.env_id, kwargs, rec.parameters, base + 999)])[0]
            slope = local_slope(history, name, value)
            unc = (st.target_se / abs(slope)) if (st.target_se and slope) else None
            results_stages.append({
                "test": st.test, "calibrator": cal_name, "observable": observable, "parameters": dict(rec.parameters),
                "uncertainty": {name: unc}, "slope": slope, "target": target, "tolerance": tolerance,
                "target_se": st.target_se, "measured_sd": st.target_sd, "n_measured": st.n,
                "conditions": st.conditions, "simulated": check_row["value"], "check_status": check_row["status"],
                "evaluations": len(history), "failed": sum(h["status"] != "ok" for h in history),
                "note": rec.note, "history": history,
                "at_edge": bool(min(abs(value - st.ranges[name][0]), abs(value - st.ranges[name][1]))
                                <= 0.01 * (st.ranges[name][1] - st.ranges[name][0])),
            })
            fixed.update(rec.parameters)
        campaign_seconds = store.elapsed()
    finally:
        store.close()
        pool_desc = pool.description
        pool.close()
    from .report import write_outputs

    return write_outputs(out, stages, results_stages, fixed, spec, label, evaluator.counts,
                         time.perf_counter() - t0, campaign_seconds, pool_desc, command, vtk)


def _bar(show, st, spec):
    if not show:
        return None
    from tqdm import tqdm

    total = spec["budget"] if st.test != "repose" else sum(spec["repose_budget"])
    return tqdm(total=total, desc=f"{st.test} ({', '.join(st.varied)})", unit=" eval", file=sys.stderr)

