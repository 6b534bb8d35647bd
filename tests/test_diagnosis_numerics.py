"""The diagnosis's numerics: each bench's step error well below the measurement noise, smooth
in the parameter."""
from __future__ import annotations

import math

import numpy as np
import pytest

from zbgym.benches import drop
from zbgym.dem import EngineConfig
from zbgym.synth import NOISE_SD
from zbgym.verify.numerics import jitter


# ---------------------------------------------------------------- numerics below the noise

def _se(test):
    return NOISE_SD[test] / math.sqrt(5)  # of a 5-repeat mean at the default noise


def test_the_diagnosis_drop_numerics_put_the_step_error_well_below_the_noise():
    """At the diagnosis's numerics (the impact at 0.5 % of Rayleigh) every rebound from 10 to
    320 mm, over e_pw, is within 0.15 standard errors of a 5-repeat mean of its value with the
    impact at a quarter of that step; at one step of 5 % it is not (measured 0.11 at most,
    against 0.64)."""
    worst_new = worst_old = 0.0
    reference = EngineConfig(impact_time_step_fraction=drop.IMPACT_TIME_STEP_FRACTION / 4)
    for e in (0.2, 0.437, 0.8):
        for height in (10.0, 40.0, 160.0, 320.0):
            def rebound(config):
                return drop.run({"e_pw": e}, {"drop_height_mm": height}, config=config).value

            fine = rebound(reference)
            worst_new = max(worst_new, abs(rebound(drop.CONVERGED) - fine) / _se("drop"))
            worst_old = max(worst_old, abs(rebound(EngineConfig(time_step_fraction=0.05)) - fine) / _se("drop"))
    assert worst_new < 0.15 < 0.3 < worst_old


def test_the_diagnosis_drop_numerics_are_smooth_in_the_parameter():
    """A contact that ends within a step errs by where in the step it ends, so at one coarse
    step the rebound jitters with e_pw, and the sphere's surface, interpolated between its
    nodes, then misses its own bench (docs/diagnosis.md, "False alarms"). Measured from 320 mm
    over e_pw 0.42-0.46: 0.06 standard errors at most at the diagnosis's numerics, 0.44 at one
    step of 5 %."""
    es = np.linspace(0.42, 0.46, 21)

    def scanned(config):
        return jitter(es, [drop.run({"e_pw": float(e)}, {"drop_height_mm": 320.0}, config=config).value
                            for e in es]) / _se("drop")

    assert scanned(drop.CONVERGED) < 0.1 < 0.3 < scanned(EngineConfig(time_step_fraction=0.05))


@pytest.mark.parametrize("effect", ["shape", "air_drag"])
def test_the_drops_flights_at_the_default_step_lose_nothing(effect):
    """The diagnosis's drop flies at the default step and takes the impact at a finer one; a
    clump's flight turns it and drag bends it, so its apex is stepped: within 0.05 standard
    errors of the same drop at the impact step throughout (measured 0.02 at most)."""
    throughout = EngineConfig(time_step_fraction=drop.IMPACT_TIME_STEP_FRACTION)
    for seed in (1, 2):
        ours, fine = (drop.run(conditions={"drop_height_mm": 320.0}, seed=seed, effects={effect: 0.5}, config=c).value
                      for c in (drop.CONVERGED, throughout))
        assert abs(ours - fine) / _se("drop") < 0.05


def test_the_diagnosis_roll_numerics_are_smooth_in_the_parameter_and_converged():
    """The roll's hops at the slope's foot at a finer step (roll.CONVERGED): over mu_r_pw the
    120 mm distance jitters by 0.004 standard errors at most, against 0.11 at the default step
    throughout, and lies within 0.1 of its value with the foot at a quarter of that step."""
    from zbgym.benches import roll

    mus = np.exp(np.linspace(math.log(0.0125), math.log(0.0148), 15))

    def distances(config, length=120.0, mu=mus):
        return [roll.run({"mu_r_pw": float(m)}, {"slope_length_mm": length}, config=config).value for m in mu]

    new, old = distances(roll.CONVERGED), distances(None)
    assert jitter(np.log(mus), new, log=True) / _se("roll") < 0.02
    assert jitter(np.log(mus), old, log=True) / _se("roll") > 0.05
    reference = EngineConfig(impact_time_step_fraction=roll.IMPACT_TIME_STEP_FRACTION / 4)
    for length in (40.0, 120.0):
        ours, fine = distances(roll.CONVERGED, length, mus[::7]), distances(reference, length, mus[::7])
        assert np.max(np.abs(np.subtract(ours, fine))) / _se("roll") < 0.1
