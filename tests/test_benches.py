"""The drop, slip and roll benches against analytic references."""
import math

import pytest

from zbgym.benches import BENCHES, drop, roll, slip
from zbgym.dem import EngineConfig
from zbgym.effects import EFFECTS


@pytest.mark.parametrize("mu", [0.3, 0.5, 0.758])
def test_slide_angle_is_atan_mu(mu):
    r = slip.run({"mu_s_pw": mu})
    assert r.value == pytest.approx(math.degrees(math.atan(mu)), abs=0.5)
    # The documented lag of the 1 mm/s criterion accounts for the offset.
    assert r.value - r.details["criterion_lag_deg"] == pytest.approx(math.degrees(math.atan(mu)), abs=0.05)
    assert not r.details["tipping"]


@pytest.mark.parametrize("effect", sorted(n for n, e in EFFECTS.items() if e.random))
def test_a_boards_slip_angle_does_not_depend_on_its_granules(effect):
    # A rigid board slides at Coulomb's angle whatever its granules' shapes or sizes; the
    # diagnosis runs 4 boards per node of a random effect on that ground
    # (diagnosis.surface.CALIBRATION). Measured: 0.0001-0.004 deg of scatter over 12 seeds,
    # against synth's 0.3 deg of noise per repeat.
    sphere = slip.run({"mu_s_pw": 0.3}).value
    values = [slip.run({"mu_s_pw": 0.3}, seed=s, effects={effect: 1.0}).value for s in range(4)]
    assert len(set(values)) > 1  # other granules in every run
    assert max(abs(v - sphere) for v in values) < 0.01


def test_elastic_drop_comes_back_to_its_release_height():
    assert drop.run({"e_pw": 1.0}).value == pytest.approx(40.0, rel=1e-3)


@pytest.mark.parametrize("e", [0.3, 0.437, 0.6])
def test_drop_rebound_follows_restitution(e):
    # h = e^2 h0, less what gravity takes during the long (2.8 ms) contact with the soft sheet.
    r = drop.run({"e_pw": e})
    assert 0.85 * e**2 * 40 < r.value < e**2 * 40
    assert r.details["contact_time_s"] == pytest.approx(2.8e-3, rel=0.15)


@pytest.mark.parametrize("effects, height", [(None, 320.0), (None, 5.0), ({"shape": 0.5}, 160.0),
                                             ({"air_drag": 1.0}, 500.0), ({"cohesion": 1.0}, 10.0)],
                         ids=["sphere-320", "sphere-5", "clump-160", "drag-500", "cohesive-10"])
def test_drop_looks_only_where_a_look_can_decide(monkeypatch, effects, height):
    # The fall is taken in one compiled call up to a chunk before the sheet could be reached
    # (drop._falling_chunks); a look after every chunk must give the same result, bit for bit.
    config = drop.CONVERGED
    fast = drop.run({"e_pw": 0.3}, {"drop_height_mm": height}, seed=2, effects=effects, config=config)
    monkeypatch.setattr(drop, "_falling_chunks", lambda z, vz, g, dt, chunk=drop._CHUNK: 1)
    slow = drop.run({"e_pw": 0.3}, {"drop_height_mm": height}, seed=2, effects=effects, config=config)
    assert fast.value == slow.value and fast.details == slow.details


@pytest.mark.parametrize("height_mm", [5.0, 40.0, 500.0])
@pytest.mark.parametrize("dt", [5e-6, 2e-5])
def test_drop_falls_in_one_call_no_further_than_the_sheet(height_mm, dt):
    # Velocity Verlet places a body falling from rest exactly: z - g t^2 / 2 after t. The
    # steps granted must end above the sheet, within two chunks of touching it.
    g, z = 9.81, height_mm * 1e-3
    steps = drop._falling_chunks(z, 0.0, g, dt) * drop._CHUNK
    touch = math.sqrt(2 * z / g) / dt
    assert z - 0.5 * g * (steps * dt) ** 2 > 0.0
    assert touch - 2 * drop._CHUNK <= steps < touch
    # Already moving down at 1 m/s: the sheet comes sooner.
    assert drop._falling_chunks(z, -1.0, g, dt) < drop._falling_chunks(z, 0.0, g, dt)
    assert drop._falling_chunks(-1e-6, -1.0, g, dt) == 1


def test_drop_is_monotonic_in_restitution():
    values = [drop.run({"e_pw": e}).value for e in (0.3, 0.4, 0.5, 0.6, 0.7)]
    assert values == sorted(values)


def test_rolling_distance_on_a_gentle_slope_matches_energy_and_the_foot():
    # Energy on the slope gives v^2 = 10/7 g L (sin b - mu_r cos b). At the foot the sphere's
    # spin v/R no longer matches its horizontal speed v cos b; sliding friction brings it to
    # rolling at v' = v (5 cos b + 2) / 7; then it rolls 7/10 v'^2 / (mu_r g).
    b, L, mu_r = math.radians(10), 40.0, 0.05
    r = roll.run({"mu_r_pw": mu_r}, {"slope_angle_deg": 10})
    expected = ((5 * math.cos(b) + 2) / 7) ** 2 * L * (math.sin(b) - mu_r * math.cos(b)) / mu_r
    assert r.value == pytest.approx(expected, rel=0.03)
    assert r.value < r.details["loss_free_distance_mm"]
    assert abs(r.details["lateral_drift_mm"]) < 1e-9


def test_rolling_distance_falls_with_rolling_friction():
    values = [roll.run({"mu_r_pw": m}).value for m in (0.011, 0.015, 0.019)]
    assert values[0] > values[1] > values[2]


@pytest.mark.parametrize("name", sorted(BENCHES))
def test_bench_validates_its_input(name):
    m = BENCHES[name]
    with pytest.raises(ValueError, match="unknown parameter"):
        m.run({"nope": 1.0})
    with pytest.raises(ValueError, match="unknown condition"):
        m.run(None, {"nope": 1.0})
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        m.run({"e_pw": 0.0})
    cond, c = next(iter(m.CONDITIONS.items()))
    with pytest.raises(ValueError, match="accepted range"):
        m.run(None, {cond: c.high * 2})


@pytest.mark.parametrize("name", sorted(BENCHES))
def test_bench_is_deterministic(name):
    m = BENCHES[name]
    kw = {"fidelity": "tiny"} if name == "repose" else {}
    a, b = m.run(seed=1, **kw), m.run(seed=1, **kw)
    assert a.value == b.value and a.details == b.details


# A cohesive board's onset wanders by up to 0.012 deg between steps of 5 % and 200 % of
# Rayleigh, without a trend (74.105, 74.105, 74.094, 74.101, 74.101, 74.102 deg at 5, 10, 20,
# 50, 100, 200 %; mu_s_pw = 1.2, JKR at full strength): still a tenth of the criterion's lag.
@pytest.mark.parametrize("effects, tol", [({}, 0.002), ({"shape": 1.0}, 0.002), ({"cohesion": 1.0}, 0.02)],
                         ids=["sphere", "clump", "cohesive"])
def test_slip_angle_is_converged_in_the_time_step(effects, tol):
    # The bench's own step (slip.STEP_FRACTION of Rayleigh) against the engine's default 20 %:
    # the interpolated onset must agree far inside the criterion's 0.14 deg lag and the
    # noise of a measured slip angle (0.3 deg). Without the interpolation the 100-step
    # sampling alone moved it by 0.004-0.01 deg.
    own = slip.run({"mu_s_pw": 1.2}, seed=3, effects=effects)
    rayleigh = own.details["time_step_s"] / slip.STEP_FRACTION
    fine = slip.run({"mu_s_pw": 1.2}, seed=3, effects=effects, config=EngineConfig(time_step=0.2 * rayleigh))
    assert own.details["time_step_s"] >= 5 * fine.details["time_step_s"] * 0.999
    assert own.value == pytest.approx(fine.value, abs=tol)
