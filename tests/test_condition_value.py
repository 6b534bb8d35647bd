"""What a condition not yet measured would add (zbgym.diagnosis.condition_value), with the
bench replaced by known piles: the contrast is the models' difference there less their
difference at the measured condition, and lambda its square over the variance of the new mean,
both simulated means and the measured condition's mean."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from zbgym.diagnosis import condition_value as cv
from zbgym.measurements import read_measurements

MEASURED = {"lift_speed_mm_s": 2.0, "cylinder_diameter_mm": 60.0, "fill_height_mm": 100.0, "sheet_side_mm": 180.0}


def result(verdict="shape"):
    res = lambda sim: [{"condition": MEASURED, "measured": 17.5, "simulated": sim, "residual": 0.1}]  # noqa: E731
    return {"verdict": verdict, "fidelity": "paper", "noise_sd": {"repose": 0.3}, "base": {"effects": {}, "parameters": {}},
            "ranking": [{"effect": "shape", "strength": 0.08, "simulated_in_every_test": True},
                        {"effect": "cohesion", "strength": 0.1, "simulated_in_every_test": False}],
            "where": {"tests": {"repose": {"value": 0.04, "residuals": res(17.4)}}},
            "after": {"tests": {"repose": {"value": 0.02, "residuals": res(17.6)}}}}


TABLE = read_measurements(["test,lift_speed_mm_s,cylinder_diameter_mm,fill_height_mm,sheet_side_mm,observable,mean,sd,n",
                           "repose,0.5,60,100,180,angle_of_repose_deg,17.56,0.4,5"], "t.csv")
PILES = {"none": [15.0, 15.5, 16.0, 15.5], "shape": [16.5, 17.0, 17.5, 17.0]}  # s.d. 0.408 each


@pytest.fixture
def fake_sweep(monkeypatch):
    calls = []

    def sweep(test, conditions, seeds, parameters, effects, **kw):
        calls.append((conditions[0], parameters, effects, len(seeds[0])))
        v = PILES["shape" if effects.get("shape") else "none"]
        return pd.DataFrame({"value": v, "status": "ok", "error": "", "seconds": 10.0})

    monkeypatch.setattr(cv, "sweep", sweep)
    return calls


def test_the_contrast_and_its_lambda(fake_sweep):
    out = cv.condition_value(result(), TABLE, "repose", {"cylinder_diameter_mm": 40.0, "fill_height_mm": 100.0,
                                                          "lift_speed_mm_s": 0.5}, seeds=4)
    (cond, p_s, e_s, k), (_, p_w, e_w, _) = fake_sweep
    assert p_s == {"mu_r_pp": 0.04} and e_s == {} and p_w == {"mu_r_pp": 0.02} and e_w == {"shape": 0.08} and k == 4
    assert cond["cylinder_diameter_mm"] == 40.0 and cond["lift_speed_mm_s"] == 2.0  # no slower than paper's lift
    assert out["difference_there"] == pytest.approx(1.5) and out["difference_at_measured"] == pytest.approx(0.2)
    assert out["contrast"] == pytest.approx(1.3)
    sd2 = np.var(PILES["none"], ddof=1)
    var = (0.09 + sd2) / 5 + 2 * sd2 / 4 + (0.09 + sd2) / 5 + sd2 / 3 + sd2 / 2
    assert out["contrast_se"] == pytest.approx(math.sqrt(var)) and out["lambda"] == pytest.approx(1.69 / var)
    assert out["repeats"] == 5 and out["core_seconds"] == pytest.approx(80.0)


def test_it_refuses_what_it_cannot_compare(fake_sweep):
    cond = {"cylinder_diameter_mm": 40.0}
    with pytest.raises(ValueError, match="verdict is none"):
        cv.condition_value(result("none"), TABLE, "repose", cond)
    with pytest.raises(ValueError, match="not simulated in every test"):
        cv.condition_value(result(), TABLE, "repose", cond, effect="cohesion")
    with pytest.raises(ValueError, match="unknown test"):
        cv.condition_value(result(), TABLE, "pile", cond)
    with pytest.raises(ValueError, match="unknown condition.*cylinder_height"):
        cv.condition_value(result(), TABLE, "repose", {"cylinder_height_mm": 90.0})
    with pytest.raises(ValueError, match="seeds must be 2-100"):
        cv.condition_value(result(), TABLE, "repose", cond, seeds=1)
    assert not fake_sweep  # refused before any run
