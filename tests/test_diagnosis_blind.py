"""The blind studies of the diagnosis (diagnosis/blind.py): cases judged up front, a failed
file kept out and retried, rescoring, false-alarm and detection tables, flagged verdicts."""
from __future__ import annotations


import numpy as np
import pytest

from zbgym.effects import EFFECTS as ALL_EFFECTS
from zbgym.measurements import read_measurements
from .helpers import SCRIPTS


@pytest.mark.parametrize("cases, candidates, message", [
    ([("none", 0.0), ("gravity", 0.5)], None, "unknown effect 'gravity'"),
    ([("shape", 0.5), ("air_drag", 1.5)], None, "must be in [0, 1]"),
    ([("shape", 0.5)], ["shape", "spin"], "unknown effect 'spin'"),
    ([("shape", 0.5)], [], "no candidate effects")])
def test_named_cases_are_judged_before_any_run(cases, candidates, message, monkeypatch):
    from zbgym.diagnosis import blind

    monkeypatch.setattr(blind, "synthesize", lambda *a, **k: pytest.fail("ran before judging every case"))
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        blind.listed_study(cases, ("drop",), candidates=candidates)


def test_the_studies_conditions_are_synths_unless_the_repose_cylinders_are_given(monkeypatch, tmp_path):
    from zbgym.diagnosis import blind
    from zbgym.synth import DEFAULT_CONDITIONS

    tests = ("drop", "roll", "repose")
    assert blind.study_conditions(tests) == [(t, c) for t in tests for c in DEFAULT_CONDITIONS[t]]
    chosen = blind.study_conditions(tests, ["40", "50"])
    assert [c for t, c in chosen if t == "repose"] == [{"cylinder_diameter_mm": 40.0}, {"cylinder_diameter_mm": 50.0}]
    assert [c for t, c in chosen if t != "repose"] == [c for t in ("drop", "roll") for c in DEFAULT_CONDITIONS[t]]
    assert blind.study_conditions(("drop",), ["40"]) == [("drop", c) for c in DEFAULT_CONDITIONS["drop"]]
    with pytest.raises(ValueError, match="must be positive"):
        blind.study_conditions(tests, ["40", "-5"])
    # blind_study hands them to every case's file.
    seen = []
    monkeypatch.setattr(blind, "run_case", lambda case, *a, conditions=None, **k: seen.append(conditions) or {
        **case, "verdict": "none", "right": case["truth"] == "none", "statistic": 0.0, "threshold": 1.0,
        "named_statistic": None, "truth_statistic": None, "strength_found": 0.0, "strength_interval": None,
        "gap_reduction": 0.0, "seconds": 0.0, "tests": "drop,roll,repose"})
    blind.blind_study(3, 0, tests, scratch=tmp_path, progress=False, conditions=chosen)
    assert seen == [chosen] * 3


def test_a_case_whose_file_fails_is_kept_out_of_the_scores_and_tried_again(monkeypatch, tmp_path):
    import pandas as pd

    from zbgym.diagnosis import blind

    plan = blind.draw_cases(4, 0)
    bad = plan[2]["case"]
    tried = []

    def synthesize(effects, tests, seed, **kw):
        tried.append(seed)
        if seed == bad:
            raise RuntimeError("synth: 1 repose runs failed, e.g. at seed 7: overlap of 96% ...")
        return read_measurements(["test,drop_height_mm,observable,value,repeat",
                                  f"drop,160,rebound_height_mm,{30 + seed},1"])

    monkeypatch.setattr(blind, "synthesize", synthesize)
    monkeypatch.setattr(blind, "score", lambda case, table, tests, *a, **k: {
        **case, "verdict": case["truth"], "right": True, "statistic": 9.0, "threshold": 3.0, "named_statistic": 9.0,
        "truth_statistic": 9.0, "strength_found": case["strength"], "gap_reduction": 0.8, "seconds": 1.0,
        "strength_interval": [case["strength"] + d for d in ((-0.05, 0.05) if case["case"] % 2 else (0.05, 0.1))],
        "tests": ",".join(tests)})
    results, summary = blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False)
    named = [c for c in plan if c["case"] != bad and c["truth"] != "none"]
    assert named and summary["interval_coverage"] == np.mean([c["case"] % 2 == 1 for c in named])
    assert summary["cases"] == 3 and [f["case"] for f in summary["failed_cases"]] == [bad]
    assert "overlap of 96%" in summary["failed_cases"][0]["error"]
    assert sum(summary["confusion"][t][v] for t in summary["confusion"] for v in summary["confusion"][t]) == 3
    kept = pd.read_csv(tmp_path / "cases.csv")
    assert list(kept.columns) == list(blind.CASE_COLUMNS) and len(kept) == 4
    assert kept.loc[kept["case"] == bad, "verdict"].item() == blind.FAILED
    # A rerun resumes the finished cases and tries the failed one again.
    tried.clear()
    _, again = blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False)
    assert tried == [bad]
    assert again["interval_coverage"] == summary["interval_coverage"]  # the kept rows' intervals read back


def test_a_rescore_diagnoses_each_cases_kept_file_again(monkeypatch, tmp_path):
    # The blind check keeps every case's file; --rescore diagnoses the kept files again (a
    # repose file takes minutes to write) and must see exactly the tables first diagnosed.
    from zbgym.diagnosis import blind

    seen = []

    def score(case, table, tests, *a, **k):
        seen.append((case["case"], table["value"].tolist(), table["drop_height_mm"].tolist()))
        return {**case, "verdict": "none", "right": case["truth"] == "none", "statistic": 1.0, "threshold": 3.0,
                "named_statistic": None, "truth_statistic": None, "strength_found": 0.0, "strength_interval": None,
                "gap_reduction": 0.0, "seconds": 1.0, "tests": ",".join(tests)}

    monkeypatch.setattr(blind, "score", score)
    first, _ = blind.blind_study(3, 5, ("drop",), scratch=tmp_path, progress=False)
    made = sorted(p.name for p in (tmp_path / "files").iterdir())
    assert len(made) == 3 and all(p.startswith(f"case{k:03d}_") for k, p in enumerate(made))
    written, seen[:] = list(seen), []
    monkeypatch.setattr(blind, "synthesize", lambda *a, **k: pytest.fail("a kept file was written again"))
    again, _ = blind.blind_study(3, 5, ("drop",), scratch=tmp_path, progress=False, rescore=True)
    assert seen == written and len(written[0][1]) == 30  # synth's 6 heights x 5 repeats, to the bit
    assert again.equals(first)
    # A file is reused only for the same case: another seed's cases are new files.
    monkeypatch.undo()
    monkeypatch.setattr(blind, "score", score)
    blind.blind_study(1, 6, ("drop",), scratch=tmp_path / "other", progress=False)
    assert blind.case_file(tmp_path, blind.draw_cases(1, 6)[0], ("drop",), 6000) != tmp_path / "files" / made[0]


def test_a_false_alarm_study_draws_only_none_and_gives_each_rate_an_exact_interval(monkeypatch, tmp_path):
    import subprocess

    import pandas as pd
    import sys

    from zbgym.diagnosis import blind

    assert {c["truth"] for c in blind.draw_cases(60, 3, none_share=1.0)} == {"none"}
    assert "none" not in {c["truth"] for c in blind.draw_cases(60, 3, none_share=0.0)}
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        blind.draw_cases(3, 0, none_share=1.5)
    # Clopper-Pearson: 1 false alarm in 13 cases allows a rate from 0.2 % to 36 %.
    assert blind.share_interval(1, 13) == [pytest.approx(0.001946, abs=1e-6), pytest.approx(0.360297, abs=1e-6)]
    assert blind.share_interval(0, 13) == [0.0, pytest.approx(1 - 0.025 ** (1 / 13), abs=1e-9)]
    assert blind.share_interval(0, 0) is None

    written = []

    def synthesize(effects, tests, seed, **kw):
        written.append(seed)
        return read_measurements(["test,drop_height_mm,observable,value,repeat",
                                  f"drop,160,rebound_height_mm,{30 + seed % 7},1"])

    def score(case, table, tests, *a, **k):  # case 1 a false alarm, named shape
        verdict = "shape" if case["case"] == 1 else "none"
        return {**case, "verdict": verdict, "right": verdict == case["truth"], "statistic": 1.0, "threshold": 3.0,
                "named_statistic": None, "truth_statistic": None, "strength_found": 0.0, "strength_interval": None,
                "gap_reduction": 0.0, "seconds": 1.0, "tests": ",".join(tests)}

    monkeypatch.setattr(blind, "synthesize", synthesize)
    monkeypatch.setattr(blind, "score", score)
    # A cases.csv kept from before the seed column: its case is not known to be this seed's.
    old = [c for c in blind.CASE_COLUMNS if c != "synth_seed"]
    pd.DataFrame([{**score({"case": 0, "truth": "none", "strength": 0.0}, None, ("drop",))}]).reindex(
        columns=old).to_csv(tmp_path / "cases.csv", index=False)
    _, summary = blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == [blind.case_seed({"case": k}, 0) for k in range(4)]
    assert list(pd.read_csv(tmp_path / "cases.csv", nrows=0).columns) == old + ["synth_seed"]  # the column added
    assert summary["none_cases"] == 4 and summary["false_alarm_rate"] == 0.25
    assert summary["false_alarm_interval"] == blind.share_interval(1, 4) and summary["false_alarms_named"] == {"shape": 1}
    assert summary["accuracy_interval"] is None  # no effect drawn
    assert summary["none_p_values"] is None  # the scores above carry no p-values
    # Calibrated p-values lie at or below each level in that share; an atom at 1 where nothing fits
    # better than the sphere. A bootstrap that understates the tail gives too many small ones.
    even = pd.DataFrame({"truth": "none", "verdict": "none",
                         "p_value_any": np.r_[(np.arange(140) + 0.5) / 200, np.ones(60)]})
    q = blind.null_p_values(even)
    assert q["cases"] == 200 and q["at_one"] == 60
    assert [q["at_or_below"][k][0] for k in ("0.01", "0.05", "0.1", "0.25", "0.5")] == [2, 10, 20, 50, 100]
    assert q["at_or_below"]["0.05"][1] == blind.share_interval(10, 200)
    skewed = blind.null_p_values(even.assign(p_value_any=even["p_value_any"] ** 2))
    assert skewed["at_or_below"]["0.05"][0] == 45
    # The same scratch folder with another seed: the kept none cases are not this seed's files.
    written.clear()
    blind.blind_study(4, 0, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == []  # resumed
    blind.blind_study(4, 1, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == [blind.case_seed({"case": k}, 1) for k in range(4)]
    written.clear()
    blind.blind_study(4, 1, ("drop",), scratch=tmp_path, progress=False, none_share=1.0)
    assert written == []  # and a rerun of that seed resumes
    script = SCRIPTS / "blind_diagnosis.py"
    done = subprocess.run([sys.executable, str(script), "--none-share", "1.5"], capture_output=True, text=True)
    assert done.returncode == 2 and "--none-share must be in [0, 1]" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("quick", [True, False])
@pytest.mark.parametrize("effect", list(ALL_EFFECTS))
def test_a_verdict_the_blind_checks_cannot_trust_is_flagged(effect, quick):
    from zbgym.diagnosis import verdict_notes
    from zbgym.diagnosis.surface import strength_nodes
    from zbgym.effects import EFFECTS

    assert verdict_notes(None, ["drop"], quick) == []
    strong = {"effect": effect, "strength": 0.9}
    flagged = verdict_notes(strong, ["drop", "roll"], quick)
    assert len(flagged) == EFFECTS[effect].needs_repose
    if flagged:
        assert effect in flagged[0] and "--tests drop,roll,repose" in flagged[0]
    assert verdict_notes(strong, ["drop", "roll", "repose"], quick) == []
    # At the lowest node of an effect that is not nested the interval is cut by the grid.
    low = min(strength_nodes(effect, quick))
    at_edge = verdict_notes({"effect": effect, "strength": low}, ["drop", "repose"], quick)
    assert len(at_edge) == (not ALL_EFFECTS[effect].nested)
    if at_edge:
        assert f"lowest node ({low:g})" in at_edge[0]
        assert ("full grid's lowest node" in at_edge[0]) == (min(strength_nodes(effect, False)) < low)


def test_the_detection_table_counts_each_cases_files_with_exact_intervals(tmp_path):
    import subprocess
    import sys

    import pandas as pd

    from zbgym.diagnosis import blind

    verdicts = {("air_drag", 0.02): ["none", "air_drag", "none", "cohesion"],
                ("air_drag", 0.06): ["air_drag"] * 4, ("none", 0.0): ["none", "none", "shape", "none"]}
    rows = pd.DataFrame([{"tests": "drop,roll", "truth": t, "strength": s, "verdict": v, "right": v == t}
                         for (t, s), vs in verdicts.items() for v in vs])
    table = blind.detection_table(rows).set_index(["truth", "strength"])
    weak, strong, none = table.loc[("air_drag", 0.02)], table.loc[("air_drag", 0.06)], table.loc[("none", 0.0)]
    assert (weak["files"], weak["detected"], weak["right"]) == (4, 2, 1)
    assert weak["right_interval"] == blind.share_interval(1, 4) and weak["detected_interval"] == blind.share_interval(2, 4)
    assert (strong["right"], strong["right_share"]) == (4, 1.0) and strong["right_interval"][1] == 1.0
    assert (none["detected"], none["right"]) == (1, 3)  # a none file detected is a false alarm
    png = tmp_path / "power.png"
    blind.plot_detection(blind.detection_table(rows), png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    script = SCRIPTS / "diagnose_cases.py"
    done = subprocess.run([sys.executable, str(script), "--case", "none", "--repeat", "0"], capture_output=True, text=True)
    assert done.returncode == 2 and "--repeat must be >= 1" in done.stderr and "Traceback" not in done.stderr
