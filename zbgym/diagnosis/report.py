"""The diagnosis written out: report.md, diagnosis.json and the figures beside them."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..measurements import experiment_conditions
from .stats import predictions
from .surface import CALIBRATION, observable_unit

CLAIM = "input.json"  # which file and options this folder's runs belong to


def claim(out_dir, fingerprint: dict) -> None:
    """Take the output folder for this diagnosis, or refuse one that holds another's runs."""
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"--out {out_dir}: not a folder")
    if not folder.parent.is_dir():
        raise ValueError(f"--out {out_dir}: its parent folder does not exist")
    path = folder / CLAIM
    if path.exists():
        held = json.loads(path.read_text())
        if {k: held.get(k) for k in ("sha256", "options")} != {k: fingerprint[k] for k in ("sha256", "options")}:
            raise ValueError(f"--out {out_dir} holds another diagnosis (of {held.get('file')}, "
                             f"options {held.get('options')}); choose an empty folder")
        return
    if folder.exists() and any(folder.iterdir()):
        raise ValueError(f"--out {out_dir} is not empty and holds no diagnosis; choose an empty folder")
    folder.mkdir(exist_ok=True)
    path.write_text(json.dumps(fingerprint, indent=1))


def _axis(test, conditions):
    """The condition that varies most across a test's measured conditions (its figure's x)."""
    names = list(experiment_conditions(test))
    spans = [np.ptp([c[n] for c in conditions]) for n in names]
    return names[int(np.argmax(spans))]


def plot_fits(result, out_dir, sphere, sphere_fit, winner, data, plan) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for test, d in data.items():
        axis = _axis(test, d.conditions)
        fig, ax = plt.subplots(figsize=(5.5, 3.8))
        x = np.array([c[axis] for c in d.conditions])
        # Drop and roll as ratios to their condition (rebound / height, distance / length),
        # where the sphere model is nearly flat and an effect's signature shows.
        ratio = axis in ("drop_height_mm", "slope_length_mm")
        scale = x if ratio else 1.0
        se = np.sqrt(np.where(d.has_s, np.nan_to_num(d.s2), d.noise_sd**2) / d.n)
        ax.errorbar(x, d.ybar / scale, yerr=2 * se / scale, fmt="o", color="black", capsize=3,
                    label="measured (mean, 2 s.e.)")
        sims = np.array([c[axis] for c in plan.tests[test]])
        same = [all(c[n] == d.conditions[0][n] for n in c if n != axis) for c in plan.tests[test]]
        order = [i for i in np.argsort(sims) if same[i]]
        curves = [("sphere model", sphere, sphere_fit, "tab:blue")]
        if winner is not None:
            curves.append((f"with {winner['effect']} (S = {winner['strength']:.2f})", winner["_model"],
                           winner["_fit"], "tab:red"))
        for label, m, f, colour in curves:
            mean, sd, _ = predictions(m, f, test)
            xs = sims[order]
            k = xs if ratio else 1.0
            if len(xs) > 1:
                ax.plot(xs, mean[order] / k, "-", color=colour, label=label)
                if sd[order].any():
                    ax.fill_between(xs, (mean - sd)[order] / k, (mean + sd)[order] / k, color=colour, alpha=0.15,
                                    lw=0)
            else:
                # One condition: a line through one point draws nothing; a marker and its scatter do.
                ax.errorbar(xs, mean[order] / k, yerr=sd[order] / k, fmt="s", color=colour, capsize=3, label=label)
        if axis in ("drop_height_mm", "lift_speed_mm_s"):
            ax.set_xscale("log")
        ax.set_xlabel(axis)
        ax.set_ylabel({"drop_height_mm": "rebound / drop height", "slope_length_mm": "rolling distance / slope length"}
                      .get(axis, f"{test}: observable ({observable_unit(test)})") if ratio else
                      f"{test}: observable ({observable_unit(test)})")
        ax.legend(fontsize=8)
        ax.set_title(f"{test}: measured and calibrated (band: simulated scatter)", fontsize=9)
        fig.tight_layout()
        name = f"fit_{test}.png"
        fig.savefig(Path(out_dir) / name, dpi=110)
        plt.close(fig)
        files.append(name)
    ranking = result["ranking"]
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    ax.barh([r["effect"] + (" (bound)" if r.get("statistic_is_bound") else "") for r in ranking][::-1],
            [max(r["statistic"], 0.0) for r in ranking][::-1], color="tab:gray")
    ax.axvline(result["threshold"], color="tab:red", ls="--", label=f"threshold ({result['level']:.0%} bootstrap)")
    ax.set_xscale("symlog")
    ax.set_xlabel("likelihood-ratio statistic against the sphere model")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(Path(out_dir) / "ranking.png", dpi=110)
    plt.close(fig)
    return files + ["ranking.png"]


def _f(x, fmt=".3g"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def markdown(result, figures) -> str:
    w = result["where"]
    lines = [f"# Diagnosis of {result.get('file', 'the measurements')}", "",
             f"**Verdict: {result['verdict']}**" + (" (no effect beats the sphere model beyond noise)"
                                                    if result["verdict"] == "none" else ""), "",
             f"Tests: {', '.join(result['tests'])}"
             + (f"; left out (not asked for: `--tests`): {', '.join(result['skipped_tests'])}" if result["skipped_tests"] else "")
             + f". {result['runs']} bench runs, {result['seconds']:.0f} s"
             + (", quick grids" if result["quick"] else "") + ".",
             "Measurement noise assumed (s.d. per repeat): "
             + ", ".join(f"{t} {v:g}" for t, v in result["noise_sd"].items()) + ".", ""]
    lines += ["## Where: the sphere model, calibrated", "",
              "| test | parameter | fitted | lack of fit chi2 (dof, p) | F vs pure error (p) | repeats' s.d. / model's |",
              "|---|---|---|---|---|---|"]
    for test, t in w["tests"].items():
        lof, sp = t["lack_of_fit"], t["spread"]
        flag = " (edge of search)" if t["at_edge_of_search"] else (" (outside the study's range)"
                                                                   if t["outside_study_range"] else "")
        lines.append(f"| {test} | {t['parameter']} | {t['value']:.4g}{flag} | {lof['chi2']:.1f} ({lof['dof']}, "
                     f"{_f(lof['p_value'])}) | {_f(lof['f'])} ({_f(lof['f_p_value'])}) | "
                     f"{_f(sp['sd_ratio'] if sp else None)} |")
    lines += ["", "Conditions that carry the gap (|standardized residual| > 2):", ""]
    lines += [f"- {x['test']} at {_cond(x['condition'])}: {x['residual']:+.1f}" for x in w["located"][:12]] or ["- none"]
    trend = [(t, tr) for t, v in w["tests"].items() for tr in v["trends"] if tr["trend"]]
    lines += ["", "Residual trends: " + ("; ".join(f"{t} against {tr['condition']} (p = {tr['p_value']:.2g})"
                                                   for t, tr in trend) or "none"), ""]
    lines += ["## Which: the candidates", "",
              f"Threshold for any effect at all: {result['threshold']:.2f} (the {result['level']:.0%} quantile of the "
              f"largest statistic over all candidates, {result['bootstrap_draws']} parametric-bootstrap draws under "
              f"the fitted sphere model)."
              + _p_any(result),
              "",
              "| effect | statistic | bootstrap p | held-out gap | gap reduction | strength [95 % interval] |",
              "|---|---|---|---|---|---|"]
    for r in result["ranking"]:
        bound = r.get("statistic_is_bound")
        strength = ("n/a" if r["strength"] is None else
                    f"{r['strength']:.2f} [{r['strength_interval'][0]:.2f}, {r['strength_interval'][1]:.2f}]"
                    + (f" (from {', '.join(t for t in result['tests'] if t not in r['not_simulated_in'])})"
                       if bound else ""))
        lines.append(f"| {r['effect']}{'' if r['nested'] else ' (not nested)'} | "
                     f"{'at most ' if bound else ''}{r['statistic']:.1f} | {_f(r['p_value'], '.3f')} | "
                     f"{_f(r['heldout_gap'])} | {_f(r['gap_reduction'], '.0%')} | {strength} |")
    if result.get("design") == "sequential":
        lines += ["", _sequential_lines(result)]
    won = next((r for r in result["ranking"] if r["effect"] == result["verdict"]), None)
    if won and won.get("strength_nodes_added"):
        lines += ["", f"{won['effect']}'s strength and interval are read from its surfaces with strength nodes "
                      f"added at {', '.join(f'{s:g}' for s in won['strength_nodes_added'])} in "
                      f"{', '.join(t for t in result['tests'] if not CALIBRATION[t].costly)} (between the grid's "
                      f"nodes the interpolation would bias them); its statistic there: "
                      f"{won['statistic_refined']:.1f}."]
    if won and won.get("surface_refits"):
        lo, hi = won["strength_interval_profile"]
        lines += ["", f"{won['effect']}'s interval includes its surfaces' own Monte Carlo error: the fit repeated on "
                      f"{won['surface_refits']} bootstrap samples of their runs, added in quadrature to the profile "
                      f"likelihood's interval [{lo:.2f}, {hi:.2f}]."]
    for tie in result["ties"]:
        s = tie["separating_condition"]
        if s is None:  # a candidate the sequential design did not simulate in every test
            lines += ["", f"Possible tie: {tie['effects'][1]} was not simulated in {', '.join(tie['not_simulated_in'])}, "
                          f"and its bound comes within the tie margin of {tie['effects'][0]}'s statistic "
                          f"(`--design full` simulates it)."]
            continue
        lines += ["", f"Tie: {tie['effects'][0]} and {tie['effects'][1]} explain the data about equally well "
                      f"(statistics {tie['statistic_difference']:.1f} apart, signatures' cosine "
                      f"{tie['signature_cosine']:.2f}); {s['test']} at {_cond(s['condition'])} would separate "
                      f"them ({s[tie['effects'][0]]:.4g} against {s[tie['effects'][1]]:.4g})."]
    b, a = result["gap_before"], result["gap_after"]
    lines += ["", "## How far", "", "| | chi2 of the means | gap (root mean deviance per condition, means and spreads) | held-out rms (standardized) |",
              "|---|---|---|---|",
              f"| sphere model | {b['chi2']:.1f} | {b['deviance_gap']:.2f} | {_f(b['heldout_rms_standardized'])} |",
              f"| {result['verdict']} | {a['chi2']:.1f} | {a['deviance_gap']:.2f} | "
              f"{_f(a['heldout_rms_standardized'])} |", ""]
    lines += ["| test | passes lack of fit before | after | held-out rms before | after |", "|---|---|---|---|---|"]
    for test in result["tests"]:
        tb, ta = b["tests"][test], a["tests"][test]
        lines.append(f"| {test} | {tb['passes_lack_of_fit']} | {ta['passes_lack_of_fit']} | "
                     f"{_f(tb.get('heldout_rms'))} ({_f(tb.get('heldout_rms_relative'), '.1%')}) | "
                     f"{_f(ta.get('heldout_rms'))} ({_f(ta.get('heldout_rms_relative'), '.1%')}) |")
    lines += [""] + [f"![{f}]({f})" for f in figures]
    if result["notes"]:
        lines += ["", "Notes:"] + [f"- {n}" for n in result["notes"]]
    return "\n".join(lines) + "\n"


def _sequential_lines(result) -> str:
    """The sequential design's rounds in words (zbgym.diagnosis.sequential)."""
    costly = sorted({t for r in result["ranking"] for t in r.get("not_simulated_in", [])}) or \
        [t for t in result["tests"] if CALIBRATION[t].costly]
    parts = []
    for k, r in enumerate(result["rounds"]):
        who = ", ".join(["the sphere"] + r["simulated"])
        parts.append(f"round {k + 1}: {who} simulated in {', '.join(costly)}, threshold {r['threshold']:.2f}, "
                     f"{r['runs']} runs so far, " + (f"open: {', '.join(r['open'])}" if r["open"] else "settled"))
    return ("Sequential design (`--design full` simulates every candidate in every test): a candidate not "
            f"simulated in {', '.join(costly)} enters by its bound, the most its statistic could be whatever those "
            "runs showed, and the threshold is the bootstrap's for the rule as run (docs/diagnosis.md). "
            + "; ".join(parts) + f". {result['runs_design']} runs against the full design's "
            f"{result['runs_full_design']} (the winner's refinement, if any, on top).")


def _cond(c):
    return ", ".join(f"{k} {v:g}" for k, v in c.items())


def _p_any(result) -> str:
    """The family-wise p of the largest statistic, in words (none when no candidate was scored)."""
    p, draws = result.get("p_value_any"), result["bootstrap_draws"]
    if p is None:
        return ""
    said = f"below {1 / draws:.2g} (no draw reaches it)" if p == 0 else f"{p:.3f} (the share of draws reaching it)"
    what = ("largest statistic (or bound, for a candidate the sequential design did not simulate in every test)"
            if result.get("design") == "sequential" else "largest statistic")
    return f" The {what} here has a family-wise bootstrap p {said}."


def write_report(result, out_dir, sphere, sphere_fit, winner, data, plan):
    figures = plot_fits(result, out_dir, sphere, sphere_fit, winner, data, plan)
    (Path(out_dir) / "report.md").write_text(markdown(result, figures))
    (Path(out_dir) / "diagnosis.json").write_text(json.dumps(result, indent=1, default=float))
