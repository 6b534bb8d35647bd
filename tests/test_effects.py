"""Every effect in every bench: it runs, strength 0 is the sphere model exactly, and the
granule description (shape, sizes) is what it says."""
import math

import numpy as np
import pytest

from zbgym import effects
from zbgym.benches import BENCHES
from zbgym.granule import Granule
from zbgym.study import GRANULE, GRANULE_DIAMETER, STUDY_CALIBRATED, STUDY_GRANULE

# Repose at `tiny` is too small for a real pile, but it runs every phase of the procedure.
KW = {"repose": {"fidelity": "tiny"}}
# Strength 0.5, except cohesion on the slip board: at 0.5 it holds the board even upright.
STRENGTH = {("cohesion", "slip"): 0.2}


# Where each effect moves a bench's observable by more than 1 % at S = 0.5 (0.2 for cohesion on
# the slip board), and where physics says it cannot: the slip onset is tan(angle) = mu whatever
# the granules' shape, sizes, damping or drag, only adhesion (extra normal force) moves it; a
# vertical drop involves no rolling; restitution_speed keeps e at the 40 mm drop, the benches'
# default height (it moves the 160 mm drop, test_effects_move_the_drop_rebound); a Hertz
# impact or roll with a fixed restitution is nearly scale-free, so a size spread moves them
# by tenths of a percent. (Measured: drop 30 / 8 / 3.9 %, roll 95 / 26 / 32 / 40 %, slip 13 %;
# every other change below 0.5 %.)
MOVES = {"shape": {"drop", "roll"}, "size_spread": set(), "cohesion": {"drop", "roll", "slip"},
         "restitution_speed": set(), "rolling_type_c": {"roll"}, "air_drag": {"drop", "roll"}}


@pytest.mark.parametrize("bench", sorted(BENCHES))
@pytest.mark.parametrize("effect", sorted(effects.EFFECTS))
def test_every_effect_runs_in_every_bench_and_moves_what_its_physics_moves(effect, bench):
    m = BENCHES[bench]
    s = STRENGTH.get((effect, bench), 0.5)
    r = m.run(seed=2, effects={effect: s}, **KW.get(bench, {}))
    lo, hi = m.OBSERVABLE_RANGE
    assert math.isfinite(r.value) and lo <= r.value <= hi
    if bench == "repose":  # `tiny` is no real pile: its angle is no measure of an effect
        return
    sphere = m.run(seed=2).value
    assert (abs(r.value / sphere - 1.0) > 0.01) == (bench in MOVES[effect]), (r.value, sphere)
    assert m.run(seed=2, effects={effect: s}).value == r.value  # same seed, same bits


@pytest.mark.parametrize("effect", sorted(effects.EFFECTS))
def test_strength_zero_is_the_sphere_model(effect):
    for bench in ("drop", "roll"):
        m = BENCHES[bench]
        assert m.run(seed=1, effects={effect: 0.0}).value == m.run(seed=1).value


@pytest.mark.parametrize("effect", sorted(effects.EFFECTS))
def test_an_effect_is_nested_exactly_when_a_weak_one_is_near_the_sphere(effect):
    """`Effect.nested` (the diagnosis puts the sphere at strength 0 of a nested effect's
    surface) must be what the physics does: at S = 0.001 a nested effect's 160 mm drop and
    40 mm roll stay within half a repeat's noise (synth.NOISE_SD) of the sphere's. A 3-sphere
    clump does not: three coincident spheres strike the sheet together, three contacts each
    damped for the whole body (measured: 6.97 mm against 30.0 mm). Type C rolling switches
    the law: with almost no damping the granule rocks on and the roll never ends."""
    from zbgym.dem import EngineConfig
    from zbgym.synth import NOISE_SD

    cfg = EngineConfig(time_step_fraction=0.05)
    gaps = []
    for bench, conditions in (("drop", {"drop_height_mm": 160}), ("roll", {"slope_length_mm": 40})):
        m = BENCHES[bench]
        sphere = m.run(conditions=conditions, config=cfg).value
        try:
            weak = m.run(conditions=conditions, config=cfg, seed=1, effects={effect: 0.001}).value
        except RuntimeError:  # the bench's own verdict: the granule never came to rest
            weak = math.inf
        gaps.append(abs(weak - sphere) / NOISE_SD[bench])
    assert (max(gaps) < 0.5) == effects.EFFECTS[effect].nested, gaps


# The 160 mm rebound at S = 1, against the sphere's 29.9 mm: drag, a restitution that falls
# with impact speed (the 160 mm impact is twice the reference's speed), a clump's three
# contacts damped for the whole mass, and adhesion holding the granule back all lower it
# (measured: 21.9, 23.3, 8.6 and 27.7 mm).
@pytest.mark.parametrize("effect, at_most", [("air_drag", 0.8), ("restitution_speed", 0.85), ("shape", 0.4),
                                             ("cohesion", 0.95)])
def test_effects_lower_the_drop_rebound(effect, at_most):
    base = BENCHES["drop"].run(conditions={"drop_height_mm": 160}).value
    assert BENCHES["drop"].run(conditions={"drop_height_mm": 160}, effects={effect: 1.0}, seed=3).value < at_most * base


def test_air_drag_lowers_the_rebound_more_from_higher_drops():
    drop = BENCHES["drop"]
    ratio = [drop.run(conditions={"drop_height_mm": h}, effects={"air_drag": 1.0}).value
             / drop.run(conditions={"drop_height_mm": h}).value for h in (20, 320)]
    assert ratio[1] < ratio[0] < 1.0


def test_size_distribution_has_the_stated_moments():
    g = Granule(GRANULE, GRANULE_DIAMETER, size_sd=0.15)
    d = g.draw_diameters(np.random.default_rng(0), 200_000)
    assert d.mean() == pytest.approx(GRANULE_DIAMETER, rel=2e-3)
    assert d.std() / d.mean() == pytest.approx(0.15, rel=1e-2)
    assert d.min() > 0


@pytest.mark.parametrize("aspect_ratio", [1.3, 2.0])
def test_clump_has_the_volume_of_its_equivalent_sphere_and_the_stated_elongation(aspect_ratio):
    g = Granule(GRANULE, GRANULE_DIAMETER, aspect_ratio=aspect_ratio, spheres=3)
    body = g.body((0, 0, 0), 0)
    sphere_mass = GRANULE.density * math.pi / 6 * GRANULE_DIAMETER**3
    assert body.mass == pytest.approx(sphere_mass, rel=1e-12)
    offsets, radii = g.spheres_at(GRANULE_DIAMETER)
    length = np.ptp(offsets[:, 0]) + 2 * radii.max()
    assert length / (2 * radii.max()) == pytest.approx(aspect_ratio, rel=1e-9)
    # The inertia of the union (grid integral) against a rod-like bound: the long axis is
    # the axis of least inertia.
    w = np.linalg.eigvalsh(body.inertia)
    assert w[0] < w[1] == pytest.approx(w[2], rel=1e-3)


def test_rigid_union_keeps_mass_and_centre():
    from zbgym.granule import rigid_union

    g = Granule(GRANULE, GRANULE_DIAMETER, aspect_ratio=1.5, spheres=3)
    parts = [g.body((x, 0, 0), 0) for x in (0.0, 0.01)]
    u = rigid_union(parts, 0)
    assert u.mass == pytest.approx(2 * parts[0].mass)
    assert np.allclose(u.position, (0.005, 0, 0))
    assert len(u.radii) == 6


def test_adhesion_without_jkr_is_refused():
    from dataclasses import replace

    from zbgym.benches import drop

    with pytest.raises(ValueError, match="jkr"):
        drop.run(granule=replace(STUDY_GRANULE, work_of_adhesion=0.01))


# -- the declarations: every consumer reads them ---------------------------------------------
@pytest.mark.parametrize("effect", sorted(effects.EFFECTS))
def test_every_declared_effect_is_handled_by_every_consumer(effect, tmp_path):
    from zbgym.diagnosis import verdict_notes
    from zbgym.diagnosis.surface import strength_nodes
    from zbgym.dem import EngineConfig
    from zbgym.material import MaterialCard, load_material

    e = effects.EFFECTS[effect]
    # apply: the declared change happens, at the declared physical value, and nothing at S = 0.
    g, c = effects.apply({effect: 0.5}, STUDY_GRANULE, None)
    assert (g, c) != (STUDY_GRANULE, EngineConfig())
    assert effects.apply({e.parameter: e.physical(0.5)}, STUDY_GRANULE, None) == (g, c)
    assert effects.apply({effect: 0.0}, STUDY_GRANULE, None) == (STUDY_GRANULE, EngineConfig())
    # the diagnosis: its grids are the declaration's; a verdict is flagged as declared.
    full, quick = e.strengths
    assert strength_nodes(effect, False) == full and strength_nodes(effect, True) == quick
    notes = verdict_notes({"effect": effect, "strength": 0.9}, ["drop", "roll"], False)
    assert any("without the repose" in n for n in notes) == e.needs_repose
    # the material card: a card with the effect carries its granule and law, and reloads equal.
    card = MaterialCard(dict(STUDY_CALIBRATED), effects={effect: 0.5})
    assert (card.granule, card.law) == (g, c.law) and card.drag_coefficient == c.body_forces.drag_coefficient
    again = load_material(card.save(tmp_path / "card.json"), warn=False)
    assert (again.effects, again.granule, again.law) == (card.effects, card.granule, card.law)


# A seventh effect, declared here and nowhere else (docs/effects.md, "Adding an effect"): a
# denser gas around the granules, which acts through the drag.
def _heavier_air(value, change):
    from dataclasses import replace

    return replace(change, forces=replace(change.forces, air_density=value))


@pytest.fixture
def seventh_effect():
    e = effects.register(effects.Effect("dense_air", "air_density", "kg/m^3", 1.204, 100.0,
                                        "a denser gas around the granules", _heavier_air))
    yield e
    effects.unregister(e.name)


def test_an_effect_declared_in_a_test_module_reaches_the_benches_the_diagnosis_and_the_card(seventh_effect, tmp_path):
    from zbgym.benches import drop
    from zbgym.diagnosis.surface import strength_nodes
    from zbgym.material import MaterialCard, load_material

    on = {"air_drag": 0.5, "dense_air": 0.5}
    g, config = effects.apply(on, STUDY_GRANULE, None)
    assert config.body_forces.air_density == pytest.approx(seventh_effect.physical(0.5))
    # Drag grows with the gas's density: the rebound falls further.
    assert drop.run(seed=0, effects=on).value < drop.run(seed=0, effects={"air_drag": 0.5}).value
    assert effects.resolve({"air_density": 50.0}) == {"dense_air": pytest.approx((50.0 - 1.204) / (100.0 - 1.204))}
    assert strength_nodes("dense_air", True) == effects.STRENGTHS[1]
    card = MaterialCard(dict(STUDY_CALIBRATED), effects=on)
    assert load_material(card.save(tmp_path / "card.json"), warn=False).effects == on
    with pytest.raises(ValueError, match="already declared"):
        effects.register(seventh_effect)
    with pytest.raises(ValueError, match="ascend within"):
        effects.register(effects.Effect("bad", "bad_p", "", 0.0, 1.0, "", _heavier_air, strengths=((0.5, 0.2), (1.0,))))


def test_a_card_with_the_seventh_effect_runs_it(seventh_effect):
    from zbgym.material import MaterialCard

    card = MaterialCard(dict(STUDY_CALIBRATED), effects={"air_drag": 0.5, "dense_air": 0.5})
    assert card.engine_config().body_forces.air_density == pytest.approx(seventh_effect.physical(0.5))
