"""A calibration from a file with several condition sets per test (as `zbgym synth` and a
diagnosis make them): one stage over all its sets, the fit judged over them; the repose at the
file's own fast numerics (--repose-fidelity fast); the closed loop's scoring."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from zbgym.campaign.fit import P_MET, judge, judge_sets, welch_normal_score
from zbgym.campaign.stages import DEFAULT_RANGES, Point, Stage, stages_from
from zbgym.cli import main
from zbgym.measurements import load_measurements, write_measurements
from zbgym.synth import synthesize


def _cli(args, capsys):
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def _drop_file(tmp_path, effects, heights, seed=3, e_pw=0.5):
    table = synthesize(effects, ("drop",), conditions=[("drop", {"drop_height_mm": h}) for h in heights],
                       repeats=5, seed=seed, parameters={"e_pw": e_pw})
    path = tmp_path / "drop.csv"
    write_measurements(table, path)
    return path


def test_a_multi_condition_stage_weights_its_sets_by_relative_precision():
    pts = [Point({"drop_height_mm": 40.0}, 4.0, 0.1, 0.22, 5), Point({"drop_height_mm": 160.0}, 16.0, 0.1, 0.22, 5)]
    st = Stage("drop", ("e_pw",), {"e_pw": (0.3, 0.7)}, 1.0, None, None, 10, {}, points=pts)
    w = st.weights()
    # T^2 / se^2: the 160 mm set's relative error is 4 times smaller, so 16 times the weight
    assert w == pytest.approx([1 / 17, 16 / 17])
    st.points[0] = Point({"drop_height_mm": 40.0}, 4.0, None, None, 1)
    assert st.weights() == [0.5, 0.5]  # a set without spread: equal weights


def test_stages_from_a_file_with_several_heights(tmp_path):
    table = load_measurements(_drop_file(tmp_path, {}, [40.0, 160.0]))
    (st,) = stages_from(table, DEFAULT_RANGES, ("drop",))
    assert st.multi and st.target == 1.0 and [p.conditions["drop_height_mm"] for p in st.points] == [40.0, 160.0]
    w = st.weights()
    want = math.sqrt(sum((wi * p.target_se / p.target) ** 2 for wi, p in zip(w, st.points)))
    assert st.target_se == pytest.approx(want) and 0 < st.target_se < 0.05


def test_sets_are_judged_by_chi2_on_m_minus_1_degrees_of_freedom():
    def entry(t, se, s):
        return {**judge("drop", t, se, [s], 0.01 * t), "tolerance": 0.01 * t,
                "measured": {"mean": t, "sd": se * math.sqrt(5), "n": 5, "se": se}}

    sets = [entry(t, se, s) for t, se, s in [(4.0, 0.1, 4.25), (8.0, 0.1, 7.8), (16.0, 0.1, 16.1)]]
    j = judge_sets(sets)
    # each z through Student's t with 4 degrees of freedom (the simulation is one run of a sphere)
    scores = [stats.norm.isf(stats.t.sf(abs(z), 4)) * np.sign(z) for z in (2.5, -2.0, 1.0)]
    assert j["chi2"] == pytest.approx(sum(v * v for v in scores)) and j["dof"] == 2
    assert j["p"] == pytest.approx(stats.chi2.sf(j["chi2"], 2)) and j["met"] is (j["p"] >= P_MET)
    assert not j["met"]  # 2.5 and 2.0 standard errors off with 4-d.o.f. spreads: p ~ 0.01
    close = [entry(e["measured"]["mean"], 0.1, e["measured"]["mean"] * 1.005) for e in sets]
    assert judge_sets(close)["met"] and judge_sets(close)["judged_by"] == "tolerance"
    # a normal score is z itself without a spread's degrees of freedom to widen it
    e = {**sets[0], "measured": {**sets[0]["measured"], "se": 0.0}, "simulated_se": 0.1, "runs": 1}
    assert welch_normal_score(e, 5) == pytest.approx(e["z"])


def test_a_sphere_calibrated_on_several_heights_recovers_its_restitution(tmp_path, capsys):
    path = _drop_file(tmp_path, {}, [20.0, 80.0, 320.0], e_pw=0.5)
    rc, out, err = _cli(["calibrate", "--data", str(path), "--tests", "drop", "--quick", "--workers", "1",
                         "--out", str(tmp_path / "c"), "--json"], capsys)
    assert rc == 0, err
    res = json.loads(out)
    e, u = res["parameters"]["e_pw"], res["uncertainty"]["e_pw"]
    assert abs(e - 0.5) <= max(1.96 * u, 0.005) and u < 0.02
    (fit,) = res["fit"]["tests"]
    assert fit["met"] and len(fit["conditions"]) == 3 and fit["dof"] == 2
    # the 95 % interval: Student's t at the Welch-Satterthwaite degrees of freedom of the
    # weighted sets' spreads (3 sets of 5 repeats: between 4 and 12)
    lo, hi = res["interval95"]["e_pw"]
    t = (hi - lo) / 2 / u
    assert stats.t.ppf(0.975, 12) - 1e-9 <= t <= stats.t.ppf(0.975, 4) + 1e-9 and lo <= 0.5 <= hi
    assert [c["conditions"]["drop_height_mm"] for c in fit["conditions"]] == [20.0, 80.0, 320.0]
    report = (tmp_path / "c" / "report.md").read_text()
    assert "3 condition sets at the card" in report and "drop_height_mm=320" in report


def test_a_model_that_misses_the_heights_shape_is_not_met(tmp_path, capsys):
    # strong air drag slows the 320 mm fall, not the 20 mm one: one restitution cannot fit both
    path = _drop_file(tmp_path, {"air_drag": 1.0}, [20.0, 80.0, 320.0])
    rc, out, err = _cli(["calibrate", "--data", str(path), "--tests", "drop", "--quick", "--workers", "1",
                         "--out", str(tmp_path / "c"), "--json", "--strict"], capsys)
    assert rc == 3, err
    (fit,) = json.loads(out)["fit"]["tests"]
    assert fit["met"] is False and fit["p"] < 1e-3
    # with the effect on, the same file is met
    rc, out, err = _cli(["calibrate", "--data", str(path), "--tests", "drop", "--quick", "--workers", "1",
                         "--effect", "air_drag=1", "--out", str(tmp_path / "d"), "--json", "--strict"], capsys)
    assert rc == 0, err


@pytest.mark.parametrize("extra, message", [
    (["--repose-fidelity", "tiny"], "repose fidelity must be one of paper, fast"),
    (["--repose-fidelity", "fast", "--repose-evals", "16,4"], "with --repose-fidelity fast the stage runs no paper"),
])
def test_bad_repose_fidelity_options_are_exit_2(extra, message, tmp_path, capsys):
    rc, _, err = _cli(["calibrate", "--out", str(tmp_path / "o"), *extra], capsys)
    assert rc == 2 and message in err and err.count("\n") == 1


@pytest.mark.slow  # 16 fast piles, 4 checking them (and 20 more if they miss), 4 at the card: 2-4 min on 2 cores
def test_a_fast_repose_file_is_calibrated_and_judged_at_its_own_numerics(tmp_path, capsys):
    truth = {"e_pp": 0.3, "mu_s_pp": 0.6, "mu_r_pp": 0.03}
    table = synthesize({}, ("repose",), conditions=[("repose", {"cylinder_diameter_mm": 40.0})], repeats=4, seed=5,
                       parameters=truth, workers=2, fidelity="fast")
    path = tmp_path / "r.csv"
    write_measurements(table, path)
    rc, out, err = _cli(["calibrate", "--data", str(path), "--tests", "repose", "--quick", "--workers", "2",
                         "--repose-fidelity", "fast", "--out", str(tmp_path / "c"), "--json"], capsys)
    assert rc == 0, err
    res = json.loads(out)
    (fit,) = res["fit"]["tests"]
    # judged by fast piles at the card, at the file's conditions (its fill, its sheet)
    assert fit["runs"] == 4 and fit["fidelity"] == "fast" and fit["met"] is not None
    results = json.loads((tmp_path / "c" / "results.json").read_text())
    (stage,) = results["stages"]
    assert stage["consistent"] and stage["high_runs"] == []
    # checked by fast piles at the stage's recommendation, once more with a budget if they missed
    check = stage["check"]
    assert check["fidelity"] == "fast" and check["runs"] == 4 and check["extended"] in (0, 16)
    assert stage["low"]["runs"] == 16 + check["extended"]
    spans = stage["solution_set"]["span"]
    assert all(spans[n][0] <= v <= spans[n][1] for n, v in truth.items())
    assert "the file's repose was made at the fast bench's numerics" in (tmp_path / "c" / "report.md").read_text()


def test_the_plan_counts_the_campaigns_runs_and_prices_them_from_the_store(tmp_path, capsys):
    from zbgym.campaign.plan import plan_calibration, run_times

    assert (run_times()["seconds"] > 0).all()  # a price is never 0 or NaN
    p = plan_calibration(tests=("drop", "roll"), quick=True, out=tmp_path / "c")
    by = {r["part"]: r for r in p["rows"]}
    # quick: 8 evaluations and the check per stage; one fit run each (a sphere is deterministic)
    assert by["drop stage"]["runs"] == 9 and by["roll fit at the card"]["runs"] == 1
    assert {r["priced_by"] for r in p["rows"]} == {"table"} and p["core_seconds"] > 0
    # after the campaign ran, its own runs price the plan, and the counts are what it ran
    rc, out, err = _cli(["calibrate", "--tests", "drop,roll", "--quick", "--workers", "1", "--out", str(tmp_path / "c"),
                         "--json"], capsys)
    assert rc == 0, err
    ran = json.loads(out)["evaluations"]["run"]
    again = plan_calibration(tests=("drop", "roll"), quick=True, out=tmp_path / "c")
    assert again["runs"] == ran and {r["priced_by"] for r in again["rows"]} == {"store"}
    # a drawn granule's stages average 4 runs an evaluation, and the fit runs 8 seeds
    shaped = plan_calibration(tests=("drop",), quick=True, effects={"shape": 0.3})
    assert {r["part"]: r["runs"] for r in shaped["rows"]} == {"drop stage": 36, "drop stage if its check misses": 36,
                                                               "drop fit at the card": 8}
    # the extension is priced in the worst case only
    assert shaped["runs"] == 44 and shaped["worst_case_runs"] == 80
    assert shaped["worst_case_core_seconds"] > shaped["core_seconds"]
    rc, _, err = _cli(["calibrate", "--plan", "--evals", "0"], capsys)
    assert rc == 2 and "--evals" in err  # judged as the run judges it


def test_a_stage_whose_check_misses_goes_on_for_one_budget_more():
    from types import SimpleNamespace

    from zbgym.campaign.campaign import _check_missed

    st = SimpleNamespace(ranges={"e_pw": (0.1, 0.9)}, varied=["e_pw"], target_se=0.1)
    xs = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
    hist = [{"parameters": {"e_pw": x}, "value": 10 * x, "status": "ok"} for x in xs]
    ok = {"status": "ok", "value": 5.0}
    # 0.5 off: over the tolerance (0.05) and over 2 standard errors (0.2): extended
    assert _check_missed(ok, 4.5, 0.05, st, hist, 0.45)
    # within 2 standard errors, or within the tolerance, or a failed check: not
    assert not _check_missed(ok, 4.85, 0.05, st, hist, 0.45)
    assert not _check_missed(ok, 4.5, 0.6, st, hist, 0.45)
    assert not _check_missed({"status": "failed", "value": None}, 4.5, 0.05, st, hist, 0.45)
    # at the box's edge more evaluations cannot help
    assert not _check_missed(ok, 4.5, 0.05, st, hist, 0.9)
    assert not _check_missed(ok, 4.5, 0.05, st, hist, 0.1)
    # a drawn granule's evaluations scatter (here by about 0.5 about the line): the check's own
    # scatter enters, so the same 0.5 miss is noise, and a 2.0 miss is not
    noise = [0.5, -0.6, 0.4, -0.5, 0.6, -0.4]
    noisy = [{**h, "value": h["value"] + e} for h, e in zip(hist, noise)]
    assert not _check_missed(ok, 4.5, 0.05, st, noisy, 0.45)
    assert _check_missed(ok, 3.0, 0.05, st, noisy, 0.45)
    # a budget whose extension would reach the checks' seeds is refused before any run
    from zbgym.campaign.campaign import MAX_BUDGET, check

    with pytest.raises(ValueError, match="--evals must be a whole number in"):
        check(budget=MAX_BUDGET + 1, tests=("drop",))


def test_an_extended_stage_runs_its_budget_twice_and_resumes_to_the_same_card(tmp_path, monkeypatch):
    import zbgym.campaign.campaign as campaign

    monkeypatch.setattr(campaign, "_check_missed", lambda *a: True)
    res = campaign.calibrate(tests=("drop",), quick=True, out=tmp_path / "c", workers=1)
    (stage,) = json.loads((tmp_path / "c" / "results.json").read_text())["stages"]
    assert stage["extended"] == 8 and stage["evaluations"] == 16
    assert "after 16 evaluations (its first check missed, so 8 more were run)" in (tmp_path / "c" / "report.md").read_text()
    # the check and the extension replay from the store: nothing is run again, the card is the same
    again = campaign.calibrate(tests=("drop",), quick=True, out=tmp_path / "c", workers=1, resume=True)
    assert again["evaluations"]["run"] == 0
    assert again["parameters"] == res["parameters"]
