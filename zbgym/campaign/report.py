"""The outputs of a calibration: results.json, material.json, report.md and its figures."""
from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..material import MaterialCard
from ..study import PARAMETER_NAMES, STUDY_CALIBRATED, STUDY_SWEEP_RANGES
from . import figures
from .fit import UNITS, describe, summary_lines


def repose_fidelity(r: dict) -> str:
    """What the repose stage's values fit: the converged piles, or the fast bench's."""
    if r.get("consistent"):
        return "fast (the measurement's own numerics)"
    return "paper" if r["corrected"] else "fast (uncorrected)"


def _fmt(v, digits=4):
    return "-" if v is None else f"{v:.{digits}g}"


def write_outputs(out: Path, stages, results, parameters: dict, spec: dict, label: str, counts: dict,
                  seconds: float, campaign_seconds: float, pool_desc: str, command, vtk, fit: dict | None = None,
                  interval_ends: dict | None = None, origin: str | None = None) -> dict:
    figs = out / "figures"
    tests, uncertainty, stage_json = [], {}, []
    for st, r in zip(stages, results):
        if st.test == "repose":
            names = list(st.varied)
            x = np.array([r["parameters"][n] for n in names])
            sset = figures.solution_set_figure(r["_surface"], names, st.target, figs / "repose_solution_set.png",
                                               points=[[h["parameters"][n] for n in names] for h in r["high_runs"]],
                                               recommended=x,
                                               title=f"angle = {st.target:.2f} deg"
                                                     + ("" if r["corrected"] else f" ({repose_fidelity(r)})"))
            link_png = None
            if r["high_runs"]:
                link_png = figures.link_figure(r["high_runs"], r["link"], st.target, r["target_low"],
                                               figs / "repose_link.png")
            pile = _pile_picture(r, x, st, figs)
            conv = figures.repose_convergence_figure(r["low"], r["high_runs"], st.target, r["target_low"],
                                                     figs / "repose_convergence.png")
            uncertainty.update(r["uncertainty"])
            sim = r["check"]["mean"] if r["check"] else None
            tests.append({"test": "repose", "observable": "angle_of_repose_deg", "measured": st.target,
                          "measured_sd": st.target_sd, "n_measured": st.n, "simulated": sim,
                          "simulated_se": r["check"]["se"] if r["check"] else None,
                          "predicted": r["predicted_angle"], "predicted_se": r["predicted_angle_se"],
                          "fidelity": repose_fidelity(r)})
            stage_json.append({k: v for k, v in r.items() if not k.startswith("_")}
                              | {"figures": {"solution_set": sset["figure"], "link": link_png, "pile": pile,
                                              "convergence": conv}})
        else:
            name = st.varied[0]
            png = figures.stage_figure(r["history"], name, r["observable"], st.target, st.target_se,
                                       r["parameters"][name], figs / f"{st.test}.png")
            uncertainty.update(r["uncertainty"])
            tests.append({"test": st.test, "observable": r["observable"], "measured": st.target,
                          "measured_sd": st.target_sd, "n_measured": st.n, "simulated": r["simulated"]})
            stage_json.append({k: v for k, v in r.items()} | {"figures": {"stage": png}})
    calibrated = {n: parameters[n] for n in PARAMETER_NAMES if n in parameters}
    full = {**STUDY_CALIBRATED, **calibrated}
    effect_spread = _effect_spread(interval_ends or {}, calibrated)
    dofs = {n: d for r in results for n, d in r.get("uncertainty_dof", {}).items()}
    interval95 = _intervals(calibrated, uncertainty, dofs, effect_spread, results)
    uncertainty = {n: _combine(uncertainty.get(n), effect_spread.get(n)) for n in PARAMETER_NAMES}
    by_test = {t["test"]: t for t in (fit or {}).get("tests", [])}
    for t in tests:  # "simulated" is the card's own: the stages' checks stay beside it
        f = by_test.get(t["test"])
        if f is not None:
            t["stage_check"] = {"simulated": t["simulated"], "simulated_se": t.get("simulated_se")}
            t.update(simulated=f["simulated"], simulated_se=f["simulated_se"], simulated_runs=f["runs"],
                     tolerance=f["tolerance"], z=f["z"], met=f["met"])
            if f.get("conditions"):
                t.update(sets=f["conditions"], chi2=f["chi2"], dof=f["dof"], p=f["p"])
    provenance = {"zbgym_version": __version__, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                  "data": label, "data_sha256": spec["data_sha256"], "calibrator": spec["calibrator"],
                  "seed": spec["seed"], "command": command,
                  "calibrated": sorted(calibrated), "from_study": sorted(set(PARAMETER_NAMES) - set(calibrated)),
                  "repose": next(({"corrected": r["corrected"], "fidelity": "paper" if r["corrected"] else "fast",
                                   "measured_at": "fast" if r.get("consistent") else "paper"}
                                  for r in results if r["test"] == "repose"), None)}
    provenance["effects_from"] = origin
    intervals = {k: list(v) for k, v in spec.get("effect_intervals", {}).items()}
    base = {}
    if spec.get("granule") is not None:  # a granule card's granule, its name the card's
        from ..granule_card import load_granule

        base = {"granule": load_granule(spec["granule"]), "name": spec["granule"].get("name", MaterialCard.name)}
        provenance["granule"] = spec["granule"]
    card = MaterialCard(full, uncertainty={n: uncertainty.get(n) for n in PARAMETER_NAMES}, provenance=provenance,
                        effects=dict(spec.get("effects", {})), effect_intervals=intervals, fit=fit, **base)
    card.save(out / "material.json")
    res = {"parameters": full, "uncertainty": card.uncertainty, "interval95": interval95,
           "effects": card.to_dict()["effects"], "effect_spread": effect_spread, "interval_ends": interval_ends or {},
           "fit": fit, "all_tests_met": None if fit is None else fit["all_met"], "effects_from": origin,
           "study": dict(STUDY_CALIBRATED), "calibrated": sorted(calibrated), "tests": tests,
           "stages": stage_json, "evaluations": counts, "seconds": seconds, "campaign_seconds": campaign_seconds,
           "workers": pool_desc,
           "spec": spec, "data": label, "command": command, "material": str(out / "material.json"),
           "report": str(out / "report.md")}
    if vtk is not None:  # the final check runs, with the card's granule and effects
        from ..vtk import write_bench_series

        folder, every = vtk if isinstance(vtk, tuple) else (vtk, None)
        res["vtk"] = write_bench_series(folder, full, every=every, material=card)
    (out / "results.json").write_text(json.dumps(res, indent=2, default=_plain) + "\n", encoding="utf-8")
    (out / "report.md").write_text(_markdown(res, stages), encoding="utf-8")
    return res


def _intervals(calibrated: dict, uncertainty: dict, dofs: dict, effect_spread: dict, results) -> dict:
    """Each calibrated parameter's 95 % interval: a single-granule one's value +- t u, with
    Student's t at the uncertainty's degrees of freedom (a spread from 5 repeats: 2.78, not
    1.96) and the effect's spread added in quadrature (D / 3.92 of a 95 % interval, known);
    a repose one's the solution set's span (one angle fixes a combination, not each)."""
    from scipy import stats

    out = {}
    spans = next((r["solution_set"]["span"] for r in results if r["test"] == "repose"), {})
    for n, v in calibrated.items():
        if n in spans:
            out[n] = spans[n]
            continue
        u = uncertainty.get(n)
        if u is None:
            out[n] = None
            continue
        dof = dofs.get(n) or math.inf
        t = float(stats.t.ppf(0.975, dof)) if math.isfinite(dof) else 1.959963984540054
        half = math.hypot(t * u, 1.959963984540054 * effect_spread.get(n, 0.0))
        out[n] = [v - half, v + half]
    return out


def _effect_spread(ends: dict, calibrated: dict) -> dict:
    """Per parameter, the standard deviation its value takes from the effects' strength
    intervals: the calibrated values at the interval's two ends differ by D; a 95 % interval
    spans about 2 x 1.96 s.d., so D / 3.92 (summed in quadrature over the effects)."""
    var = {}
    for sides in ends.values():
        lo, hi = sides["low"]["parameters"], sides["high"]["parameters"]
        for n in set(lo) & set(hi) & set(calibrated):
            var[n] = var.get(n, 0.0) + ((hi[n] - lo[n]) / 3.92) ** 2
    return {n: float(np.sqrt(v)) for n, v in var.items()}


def _combine(a, b):
    """Two independent standard deviations in quadrature (None: unknown, ignored)."""
    if a is None and b is None:
        return None
    return float(np.hypot(a or 0.0, b or 0.0))


def _plain(x):
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON: {type(x)}")


def _pile_picture(r, x, st, figs: Path):
    """The final pile of the paper run closest (in box units) to the calibrated point."""
    runs = [h for h in r["high_runs"] if h.get("picture") and Path(h["picture"]).exists()]
    if not runs:
        return None
    names = list(st.varied)
    span = np.array([st.ranges[n][1] - st.ranges[n][0] for n in names])
    d = [np.linalg.norm((np.array([h["parameters"][n] for n in names]) - x) / span) for h in runs]
    best = runs[int(np.argmin(d))]
    dest = figs / "repose_pile.png"
    shutil.copyfile(best["picture"], dest)
    return str(dest)


def _markdown(res: dict, stages) -> str:
    L = ["# Calibration report", ""]
    if res["fit"] is not None:  # what a person needs first: does the card fit?
        L += [summary_lines(res["fit"])[0].replace("fit: ", "**Fit at the card's values: ", 1) + "**", ""]
        L += [f"- {describe(t)}" + (f" (the stage's check runs on the solution set: {t['solution_set_check']['mean']:.3g}"
                                    f" +- {_fmt(t['solution_set_check']['se'], 2)} deg over "
                                    f"{t['solution_set_check']['runs']} runs)" if t.get("solution_set_check") else "")
              for t in res["fit"]["tests"]]
        L += ["", f"Rule: {res['fit']['rule']}.", ""]
    if res["effects"]:
        L.append("Effects in the model: " + "; ".join(
            f"{n} strength {e['strength']:.3g}" + (f" (interval {e['interval'][0]:.3g}-{e['interval'][1]:.3g})"
                                                  if e["interval"] else "")
            + f", {e['parameter']} {e['physical']:.4g}" for n, e in res["effects"].items())
            + (f"; from {res['effects_from']}" if res.get("effects_from") else "") + ".")
        L.append("")
    L.append(f"Data: `{res['data']}`. Calibrator: {res['spec']['calibrator']}, seed {res['spec']['seed']}, "
             f"{res['spec']['budget']} evaluations per single-parameter stage, repose "
             f"{res['spec']['repose_budget'][0]} fast + {res['spec']['repose_budget'][1]} paper runs, "
             f"batches of {res['spec']['batch']} on {res['workers']}. zbgym {__version__}.")
    if res["command"]:
        L.append(f"Reproduce: `{res['command']}`")
    L += ["", "## Parameters", "", "| parameter | calibrated | +- (1 s.d.) | 95 % interval | study | search box | stage |",
          "|---|---|---|---|---|---|---|"]
    stage_of = {n: st.test for st in stages for n in st.varied}
    box = {n: tuple(r) for ranges in res["spec"]["ranges"].values() for n, r in ranges.items()}
    for n in PARAMETER_NAMES:
        lo, hi = box.get(n, STUDY_SWEEP_RANGES[n])
        cal = n in res["calibrated"]
        iv = res["interval95"].get(n)
        iv = "-" if not iv else f"{iv[0]:.4g}-{iv[1]:.4g}"
        L.append(f"| {n} | {_fmt(res['parameters'][n]) if cal else '(study) ' + _fmt(res['parameters'][n])} | "
                 f"{_fmt(res['uncertainty'].get(n), 2)} | {iv} | {_fmt(res['study'][n])} | {lo:g}-{hi:g} | "
                 f"{stage_of.get(n, '-')} |")
    L += ["", "Uncertainties: single-parameter stages propagate the standard error of the measured mean "
          "through the response curve's slope (none where the file gives no spread); the repose parameters' "
          "are the spread of the solution set below (one angle fixes one combination of three parameters, "
          "not each)." + (" An effect's strength interval adds, in quadrature, each single-granule parameter's "
                          "spread between the interval's ends (D / 3.92 for the two ends' difference D): "
                          + ", ".join(f"{n} {v:.2g}" for n, v in res["effect_spread"].items()) + "; the repose "
                          "stage was run at the calibrated strength only." if res["effect_spread"] else ""),
          "", "## Simulated against measured", "",
          "| test | measured (mean +- s.d., n) | simulated at the card's values | the stage's own check | "
          "difference | z | met |", "|---|---|---|---|---|---|---|"]
    for t in res["tests"]:
        unit = UNITS[t["test"]]
        if t.get("sets"):
            L += _sets_rows(t, unit)
            continue
        meas = f"{t['measured']:.4g}" + (f" +- {t['measured_sd']:.3g}" if t["measured_sd"] else "") + f" (n = {t['n_measured']})"
        sim = ("not run" if t.get("simulated") is None else
               f"{t['simulated']:.4g}" + (f" +- {t['simulated_se']:.2g}" if t.get("simulated_se") else "")
               + f" ({t.get('simulated_runs', 1)} run{'s' if t.get('simulated_runs', 1) != 1 else ''})")
        own = t.get("stage_check", {})
        if t["test"] == "repose":
            where = ("fast piles at the stage's recommendation" if t.get("fidelity") == "fast"
                     else "paper runs spread over the solution set")
            check = (f"{own['simulated']:.3g} +- {_fmt(own.get('simulated_se'), 2)} ({where}); "
                     f"predicted at the card {t['predicted']:.3g} +- {t['predicted_se']:.2g}"
                     if own.get("simulated") is not None else
                     f"{t['predicted']:.3g} +- {t['predicted_se']:.2g} predicted ({t['fidelity']})")
        else:
            check = _fmt(own.get("simulated"))
        diff = None if t.get("simulated") is None else t["simulated"] - t["measured"]
        met = {True: "yes", False: "**no**", None: "not judged"}[t.get("met")]
        L.append(f"| {t['test']} | {meas} {unit} | {sim} {unit} | {check} {unit} | {_fmt(diff, 3)} {unit} | "
                 f"{_fmt(t.get('z'), 2)} | {met} |")
    c = res["evaluations"]
    L += ["", f"Evaluations: {c['run']} run, {c['reused']} read back from the store, {c['failed']} failed "
          f"({c['retried']} retried with another seed), {c['lost']} lost with a worker, {c['skipped']} skipped "
          f"(not told to the calibrator). Wall time of this run {res['seconds']:.0f} s; of the whole campaign, "
          f"from its start to its last stored evaluation, {res['campaign_seconds']:.0f} s.", ""]
    for s in res["stages"]:
        L.append(f"## Stage: {s['test']}")
        L.append("")
        if s["test"] == "repose":
            L += _repose_md(s)
            continue
        name = next(iter(s["parameters"]))
        more = (f" (its first check missed, so {s['extended']} more were run)" if s.get("extended") else "")
        L.append(f"{name} = {s['parameters'][name]:.5g} after {s['evaluations']} evaluations{more} ({s['calibrator']}): "
                 f"simulated {s['simulated']:.4g} against {s['target']:.4g} measured "
                 f"(tolerance {s['tolerance']:.3g}). Slope d(observable)/d({name}) = {_fmt(s['slope'], 3)}. "
                 + ("**At the edge of its range: widen it with --range.** " if s["at_edge"] else "")
                 + (s["note"] or ""))
        L += ["", f"![{s['test']}](figures/{s['test']}.png)", ""]
    return "\n".join(L) + "\n"


def _sets_rows(t: dict, unit: str) -> list[str]:
    """The table's rows of a test measured at several condition sets: one per set, then the
    test's verdict over them."""
    L = []
    for e in t["sets"]:
        where = ", ".join(f"{k}={v:g}" for k, v in e["conditions"].items())
        m = e["measured"]
        meas = f"{m['mean']:.4g}" + (f" +- {m['sd']:.3g}" if m["sd"] else "") + f" (n = {m['n']}) at {where}"
        sim = ("not run" if e["simulated"] is None else f"{e['simulated']:.4g}"
               + (f" +- {e['simulated_se']:.2g}" if e.get("simulated_se") else "") + f" ({e['runs']} runs)")
        L.append(f"| {t['test']} | {meas} {unit} | {sim} {unit} | - | {_fmt(e['difference'], 3)} {unit} | "
                 f"{_fmt(e.get('z'), 2)} | - |")
    met = {True: "yes", False: "**no**", None: "not judged"}[t.get("met")]
    how = (f"chi2 {t['chi2']:.3g} on {t['dof']} d.o.f., p = {t['p']:.2g}" if t.get("chi2") is not None
           else "every set within its tolerance" if t.get("met") else "-")
    L.append(f"| {t['test']} (all {len(t['sets'])} sets) | | | the stage's check: weighted ratio "
             f"{_fmt(t.get('stage_check', {}).get('simulated'))} (target 1) | | {how} | {met} |")
    return L


def _repose_md(s) -> list[str]:
    L = []
    p = s["parameters"]
    low = s["low"]
    where = "one point of the solution set" if s["solution_set"]["points"] else "the point nearest the target"
    L.append(f"Calibrated ({where}): e_pp {p['e_pp']:.4g}, mu_s_pp {p['mu_s_pp']:.4g}, "
             f"mu_r_pp {p['mu_r_pp']:.4g}; predicted {'paper' if s['corrected'] else 'fast'} angle there "
             f"{s['predicted_angle']:.3g} +- {s['predicted_angle_se']:.2g} deg"
             + (f", one paper run scattering by {s['paper_run_sd']:.2g} deg about it." if s["paper_run_sd"] else "."))
    L.append("")
    L.append(f"Low fidelity (`fast`): {low['runs']} runs ({low['ok']} ok); one run scatters by {low['noise_sd']:.2f} deg, "
             f"cross-validated RMSE {low['cv_rmse']:.2f} deg (surface error {low['surface_error']:.2f} deg).")
    if s["corrected"]:
        k = s["link"]
        slope = (f"a free slope b = {k['b']:.2f} +- {k['b_se']:.2f} (F-test p = {k['slope_p']:.2g})" if k["slope_fitted"]
                 else "b = 1 (constant offset" + (
                     f"; the free slope the F-test found, b = {k['refused_slope'][0]:.2f} +- {k['refused_slope'][1]:.2f} "
                     f"(p = {k['slope_p']:.2g}), is not credibly positive: fast does not predict paper at these runs, "
                     "and the discrepancy term carries what they say)" if k.get("refused_slope")
                     else f"; a free slope is not supported, F-test p = {k['slope_p']:.2g})" if k["slope_p"] is not None
                     else "; too few runs to test a slope)"))
        L.append(f"Link to `paper` from {k['runs']} paper runs: paper = a + b fast, a = {k['a']:.2f} +- {k['a_se']:.2f} deg, "
                 f"{slope}; the paper runs scatter about it by {k['residual_sd']:.2f} deg. The target mapped to the "
                 f"fast scale: {s['target_low']:.2f} deg.")
        if s.get("discrepancy"):
            dd = s["discrepancy"]
            L.append(f"Discrepancy term through the {dd['runs']} paper runs' residuals: s.d. {dd['sd']:.2f} deg, "
                     f"correlation length {dd['length']:.2f} of the box, one run's scatter {dd['scatter_sd']:.2f} deg.")
        if s["check"]:
            ch = s["check"]
            fast = ch.get("fidelity") == "fast"
            what = "fast piles at the recommendation" if fast else "paper runs at calibrated combinations"
            L.append(f"Check: {ch['runs']} {what} average {ch['mean']:.2f}"
                     + (f" +- {ch['se']:.2f}" if ch["se"] else "") + f" deg against {s['target']:.2f} measured"
                     + (f" (z = {ch['z']:.1f})" if ch["z"] is not None else "")
                     + (f"; the first check missed, so the calibrator ran {ch['extended']} fast piles more" if
                        ch.get("extended") else "") + ".")
            if fast and ch["confirmed"] is not None:
                L.append("Confirmed: the piles at the recommendation read the measured angle within two standard "
                         "errors." if ch["confirmed"] else
                         "**Not confirmed: the piles at the recommendation do not read the measured angle**; more fast "
                         "runs (--repose-evals FAST,0) are needed before these values are used.")
            elif ch["confirmed"] is False:
                why = ("as expected: the box does not reach the measured angle (below)." if not s["reach"]["reachable"]
                       else "the low-fidelity surface and the link do not carry to `paper` closely enough here; "
                            "more paper runs (--repose-evals FAST,PAPER) are needed before these values are used.")
                L.append("**Not confirmed: the paper runs on the predicted set do not read the measured angle**, " + why)
            elif ch["confirmed"]:
                L.append("Confirmed: the paper runs on the predicted set agree with the measurement within two "
                         "standard errors.")
    elif s.get("consistent"):
        L.append("Calibrated on `fast` piles at the file's own conditions: the file's repose was made at the fast "
                 "bench's numerics (--repose-fidelity fast, as `zbgym synth` makes it), so no link to `paper` is "
                 "needed; these values fit those numerics, not a converged pile.")
    else:
        L.append("**Uncorrected: no paper runs (--quick).** `fast` reads about 9 deg below `paper`; these "
                 "particle-particle values fit the fast bench, not the experiment. Run without --quick to calibrate.")
    rc = s["reach"]
    L.append("")
    L.append(f"Over the search box the predicted {'paper' if s['corrected'] else 'fast'} angle spans "
             f"{rc['min']:.1f} +- {rc['min_se']:.1f} to {rc['max']:.1f} +- {rc['max_se']:.1f} deg.")
    if not rc["reachable"]:
        low = ", ".join(f"{k} {v:.3g}" for k, v in rc["min_at"].items())
        L.append(f"**The measured {s['target']:.2f} deg lies outside what the box reaches** (lowest predicted at "
                 f"{low}): with the particle-wall values of the earlier stages the sphere model cannot give the "
                 "measured angle here. Widen the box with --range, or add the missing physics "
                 "(`zbgym diagnose`: e.g. the granule's shape).")
    if rc["at_edge"]:
        L.append(f"The calibrated point lies at the edge of the box in {', '.join(rc['at_edge'])}.")
    sset = s["solution_set"]
    spans = ", ".join(f"{n} {v[0]:.3g}-{v[1]:.3g}" for n, v in sset["span"].items() if v)
    L += ["", f"Parameter combinations that fit as well (predicted angle within its standard error of the measured): "
          f"{sset['fraction_of_box'] * 100:.1f} % of the box" + (f"; {spans}." if spans else "."),
          "One angle fixes one combination of the three parameters: mu_s_pp and mu_r_pp trade off along a "
          "curve that moves with e_pp. Any point of the set reproduces the angle equally; another bench test "
          "(e.g. a shear or discharge test) is needed to tell them apart.", "",
          "![solution set](figures/repose_solution_set.png)", ""]
    L += ["![convergence](figures/repose_convergence.png)", ""]
    if s["figures"].get("link"):
        L += ["![link](figures/repose_link.png)", ""]
    if s["figures"].get("pile"):
        L += ["Final pile of the paper run nearest the calibrated point:", "", "![pile](figures/repose_pile.png)", ""]
    return L
