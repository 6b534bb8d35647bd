"""calibrate --effect NAME (no strength): the strength is estimated by the diagnosis with NAME
as its only candidate, from every test the calibration fits that the file holds, the repose
included, at the calibration's repose fidelity, with the candidate's piles made (the full
design). The diagnosis itself is tested in test_diagnosis*.py; here, what reaches it."""
import pytest

import zbgym.diagnosis as diagnosis
from zbgym.campaign.effect import estimate_strength, strength_tests
from zbgym.cli import main
from zbgym.measurements import study_measurements


class _Reached(Exception):
    """Raised by the stand-in diagnosis once it has seen its arguments."""


def _stand_in(seen, strength=None):
    def diagnose(table, **kw):
        seen.update(kw, rows=set(table["test"]))
        if strength is None:
            raise _Reached
        return {"ranking": [{"effect": kw["effects"][0], "strength": strength, "strength_interval": [0.0, 0.3],
                             "statistic": 9.0}], "threshold": 3.0}
    return diagnose


def test_strength_tests_are_the_calibrated_ones_the_file_holds():
    table = study_measurements()
    assert strength_tests(table) == ["drop", "roll", "slip", "repose"]
    assert strength_tests(table, ("drop", "slip", "roll")) == ["drop", "roll", "slip"]
    assert strength_tests(table[table["test"] != "repose"], ("repose", "drop")) == ["drop"]
    assert strength_tests(table[table["test"] == "slip"], ("drop",)) == []


@pytest.mark.parametrize("fidelity, quick", [("paper", []), ("fast", []), ("fast", ["--quick"])])
def test_calibrate_estimates_the_strength_from_all_four_tests(monkeypatch, tmp_path, fidelity, quick):
    seen = {}
    monkeypatch.setattr(diagnosis, "diagnose", _stand_in(seen))
    with pytest.raises(_Reached):
        main(["calibrate", *quick, "--workers", "1", "--effect", "shape", "--repose-fidelity", fidelity,
              "--out", str(tmp_path / "c")])
    assert seen["effects"] == ["shape"]
    assert seen["tests"] == ["drop", "roll", "slip", "repose"]
    assert seen["fidelity"] == fidelity
    assert seen["design"] == "full"  # a strength needs the candidate's piles, whatever its bound


@pytest.mark.parametrize("argv, used", [
    (["--tests", "drop,roll"], ["drop", "roll"]),  # the repose not calibrated
    (["--quick"], ["drop", "roll", "slip"]),  # --quick makes no paper pile
])
def test_the_repose_left_out_of_the_strength(monkeypatch, tmp_path, argv, used):
    seen = {}
    monkeypatch.setattr(diagnosis, "diagnose", _stand_in(seen))
    with pytest.raises(_Reached):
        main(["calibrate", *argv, "--workers", "1", "--effect", "air_drag", "--out", str(tmp_path / "c")])
    assert seen["tests"] == used


def test_estimate_returns_the_diagnosis_strength_and_interval(monkeypatch, tmp_path):
    seen = {}
    monkeypatch.setattr(diagnosis, "diagnose", _stand_in(seen, strength=0.12))
    fx, iv, origin = estimate_strength(study_measurements(), "shape", tmp_path)
    assert fx == {"shape": 0.12} and iv == {"shape": (0.0, 0.3)}
    assert "drop, roll, slip, repose" in origin
    monkeypatch.setattr(diagnosis, "diagnose", _stand_in(seen, strength=0.0))
    with pytest.raises(ValueError, match="strength at 0"):
        estimate_strength(study_measurements(), "shape", tmp_path)
    with pytest.raises(ValueError, match="holds none of them"):
        estimate_strength(study_measurements(), "shape", tmp_path, tests=("bogus",))


def test_plan_prices_the_strength_estimate_with_its_piles(capsys, tmp_path):
    import json

    def plan(*extra):
        assert main(["calibrate", "--plan", "--json", "--effect", "shape", "--out", str(tmp_path / "c"),
                     *extra]) == 0
        return json.loads(capsys.readouterr().out)["strength_estimates"][0]

    four, cheap = plan(), plan("--tests", "drop,slip,roll")
    assert four["effect"] == "shape" and four["tests"] == ["drop", "roll", "slip", "repose"]
    assert cheap["tests"] == ["drop", "roll", "slip"]
    # the candidate's clump piles at the study's geometry: minutes each, far above the cheap tests' runs
    assert four["estimated_core_seconds"] > cheap["estimated_core_seconds"] + 18 * 60
