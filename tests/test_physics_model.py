"""The switchable physics: effects off reproduce the former engine bit for bit; each
sub-model and body force against its analytic result."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from zbgym import effects
from zbgym.dem import BodyForces, ContactLaw, EngineConfig, Interaction, Plane, Simulation, make_sphere
from zbgym.dem.contact import jkr_force_from_overlap, jkr_separation_overlap
from zbgym.dem.model import (dimensionless_restitution, jkr_pull_off_force, power_dashpot_constant,
                             power_law_restitution)
from zbgym.study import GRANULE, SILICONE

from . import effects_off_cases
from .helpers import R


def test_every_effect_off_reproduces_the_former_engine_bit_for_bit():
    stored = json.loads((Path(__file__).parent / "data" / "effects_off_reference.json").read_text())
    assert effects_off_cases.compute() == stored


def test_contact_law_rejects_unknown_sub_models_and_coefficients():
    with pytest.raises(ValueError, match="normal sub-model must be one of"):
        ContactLaw(normal="dmt")
    with pytest.raises(ValueError, match="belongs to none of the chosen sub-models"):
        ContactLaw(coefficients={"speed_exponent": 0.1})
    with pytest.raises(ValueError, match=r"accepted range \[0, 0.2\]"):
        ContactLaw(damping="power", coefficients={"speed_exponent": 0.5})


def test_history_width_is_the_sum_of_the_sub_models():
    assert ContactLaw().history_width == 3
    assert ContactLaw(rolling="C", normal="jkr").history_width == 7
    # Every sub-model's history columns get their own offset in the assembled table.
    from zbgym.dem.materials import InteractionTable
    from zbgym.dem.model import M_H_NORMAL, M_H_ROLLING, M_H_TANGENTIAL, M_WIDTH, assemble

    model, _ = assemble(ContactLaw(rolling="C", normal="jkr"), InteractionTable([GRANULE], {(0, 0): Interaction(0.5, 0.3)}))
    assert sorted([model[M_H_TANGENTIAL], model[M_H_ROLLING], model[M_H_NORMAL]]) == [0, 3, 6]
    assert model[M_WIDTH] == 7


# -- air drag -------------------------------------------------------------------------------
def test_air_drag_against_the_exact_fall_of_a_sphere_with_quadratic_drag():
    cd, rho_air = 5.0, 1.204
    m = GRANULE.density * 4 / 3 * math.pi * R**3
    b = 0.5 * rho_air * cd * math.pi * R**2
    g = 9.81
    vt = math.sqrt(m * g / b)  # terminal speed
    body = make_sphere((0, 0, 1.0), R, 0, GRANULE.density)
    sim = Simulation([body], [], [GRANULE], {(0, 0): Interaction(0.5, 0.0)}, ((-1, -1, -5), (1, 1, 2)),
                     EngineConfig(body_forces=BodyForces(drag_coefficient=cd, air_density=rho_air),
                                  time_step=1e-5))
    t = 0.4
    sim.run(int(round(t / sim.dt)))
    fall = 1.0 - sim.b_pos[0, 2]
    exact = vt**2 / g * math.log(math.cosh(g * t / vt))
    free = 0.5 * g * t**2
    # The drag's share of the fall (about 6 % here) is right to 0.2 %.
    assert (free - fall) == pytest.approx(free - exact, rel=2e-3)
    assert -sim.b_vel[0, 2] == pytest.approx(vt * math.tanh(g * t / vt), rel=1e-5)


# -- speed-dependent restitution ------------------------------------------------------------
def test_power_dashpot_reduces_to_edem_at_zero_exponent():
    # n = 1/4 is EDEM's law: D = sqrt(5) (-beta), and the restitution is e exactly.
    from zbgym.dem import damping_beta

    for e in (0.2, 0.437, 0.8):
        assert power_dashpot_constant(e, 0.0) == pytest.approx(-math.sqrt(5) * damping_beta(e), rel=1e-8)
        assert dimensionless_restitution(-math.sqrt(5) * damping_beta(e), 0.25) == pytest.approx(e, rel=1e-8)


def _wall_rebound(law, speed, frac=0.02):
    body = make_sphere((0, 0, R), R, 0, GRANULE.density, velocity=(0, 0, -speed))
    inter = Interaction(0.437, 0.0)
    sim = Simulation([body], [Plane((0, 0, 0), (0, 0, 1), 1)], [GRANULE, SILICONE], {(0, 0): inter, (0, 1): inter},
                     ((-1, -1, -0.01), (1, 1, 1)),
                     EngineConfig(law=law, body_forces=BodyForces(gravity=(0, 0, 0)), time_step_fraction=frac,
                                  max_overlap_fraction=0.95))
    while not (sim.b_pos[0, 2] > R and sim.b_vel[0, 2] > 0):
        sim.run(1)
    return sim.b_vel[0, 2] / speed


@pytest.mark.parametrize("speed", [0.3, 0.886, 3.0])
def test_speed_dependent_restitution_follows_its_law(speed):
    p = 0.2  # Kuwabara-Kono
    law = ContactLaw(damping="power", rolling="none", coefficients={"speed_exponent": p})
    expected = power_law_restitution(0.437, p, speed / 0.886)
    assert _wall_rebound(law, speed) == pytest.approx(expected, rel=0.01)


def test_speed_dependent_restitution_keeps_e_at_the_reference_drop_and_falls_with_speed():
    law = ContactLaw(damping="power", rolling="none", coefficients={"speed_exponent": 0.2})
    assert power_law_restitution(0.437, 0.2, 1.0) == pytest.approx(0.437, rel=1e-8)
    e = [power_law_restitution(0.437, 0.2, v / 0.886) for v in (0.3, 1.0, 3.0)]
    assert e[0] > e[1] > e[2]
    # Weak damping: 1 - e grows as v^(1/5) (Kuwabara-Kono).
    weak = [1 - power_law_restitution(0.98, 0.2, r) for r in (1.0, 32.0)]
    assert weak[1] / weak[0] == pytest.approx(32 ** 0.2, rel=0.03)
    assert _wall_rebound(law, 0.886) == pytest.approx(0.437, rel=0.01)


# -- JKR cohesion ---------------------------------------------------------------------------
def test_jkr_force_overlap_curve_and_pull_off():
    gamma, r_eff, e_star = 0.05, R / 2, 8.0e6
    # The curve: delta(a) = a^2/R - sqrt(2 pi Gamma a / E*), F(a) = 4 E* a^3/(3R) - sqrt(8 pi Gamma E* a^3).
    for a in np.linspace(2e-5, 3e-4, 7):
        delta = a * a / r_eff - math.sqrt(2 * math.pi * gamma * a / e_star)
        a_got, f = jkr_force_from_overlap(gamma, r_eff, e_star, delta)
        assert a_got == pytest.approx(a, rel=1e-9)
        assert f == pytest.approx(4 * e_star * a**3 / (3 * r_eff) - math.sqrt(8 * math.pi * gamma * e_star * a**3), rel=1e-9)
    # Pull-off: the most tensile force on the stable branch is 3/2 pi Gamma R*.
    d_break = jkr_separation_overlap(gamma, r_eff, e_star)
    forces = [jkr_force_from_overlap(gamma, r_eff, e_star, d)[1] for d in np.linspace(d_break, 0, 2001)]
    assert -min(forces) == pytest.approx(jkr_pull_off_force(gamma, r_eff), rel=1e-4)


def test_jkr_solve_from_the_previous_root_finds_the_cold_starts_root():
    # The kernel starts each step's JKR solve from the contact's previous root (history):
    # from a root at a smaller or larger overlap, near the break included, it must land on
    # the same stable root as a cold start.
    from zbgym.dem.contact import jkr_normal

    gamma, r_eff, e_star = 0.05, R / 2, 8.0e6
    d_break = jkr_separation_overlap(gamma, r_eff, e_star)
    overlaps = np.concatenate([np.linspace(0.999 * d_break, 0, 9), np.geomspace(1e-9, 1e-4, 9)])
    for new in overlaps:
        cold = jkr_normal(e_star, r_eff, new, gamma)
        assert cold[3] ** 2 == pytest.approx(cold[2], rel=1e-15)
        for old in overlaps:
            x_prev = jkr_normal(e_star, r_eff, old, gamma)[3]
            warm = jkr_normal(e_star, r_eff, new, gamma, x_prev)
            assert warm[2] == pytest.approx(cold[2], rel=1e-12), (old, new)
            assert warm[0] == pytest.approx(cold[0], rel=1e-9, abs=1e-15 * abs(jkr_pull_off_force(gamma, r_eff)))


def test_jkr_pair_holds_together_past_zero_overlap_and_breaks_at_its_separation():
    # Two granules pulled apart slowly (no gravity, no damping): the engine's force follows
    # the JKR curve, and the contact ends at the breaking overlap, not at zero.
    gamma = 0.05
    law = ContactLaw(normal="jkr", rolling="none")
    a = make_sphere((-R, 0, 0), R, 0, GRANULE.density)
    b = make_sphere((R, 0, 0), R, 0, GRANULE.density)
    sim = Simulation([a, b], [], [GRANULE], {(0, 0): Interaction(1.0, 0.0, 0.0, gamma)}, ((-0.05,) * 3, (0.05,) * 3),
                     EngineConfig(law=law, body_forces=BodyForces(gravity=(0, 0, 0)), time_step_fraction=0.05))
    r_eff = R / 2
    e_star = sim.coef[0, 0, 0]
    d_break = jkr_separation_overlap(gamma, r_eff, e_star)
    for delta in (2e-5, 0.0, 0.5 * d_break, 0.95 * d_break):
        half = R - delta / 2
        sim.b_pos[0] = (-half, 0, 0)
        sim.b_pos[1] = (half, 0, 0)
        sim.set_body_velocity(0, (0, 0, 0))
        expected = jkr_force_from_overlap(gamma, r_eff, e_star, delta)[1]
        # b_force of body 1 along +x is the normal force on it (repulsive > 0).
        assert sim.b_force[1, 0] == pytest.approx(expected, rel=1e-6, abs=1e-12)
    sim.b_pos[0] = (-(R - 1.05 * d_break / 2), 0, 0)
    sim.b_pos[1] = (R - 1.05 * d_break / 2, 0, 0)
    sim.set_body_velocity(0, (0, 0, 0))
    assert sim.b_force[1, 0] == 0.0


def test_effects_resolve_by_strength_or_physical_parameter():
    assert effects.resolve({"air_drag": 0.5}) == {"air_drag": 0.5}
    assert effects.resolve({"drag_coefficient": 5.0}) == {"air_drag": 0.5}
    with pytest.raises(ValueError, match="unknown effect"):
        effects.resolve({"magnetism": 0.5})
    with pytest.raises(ValueError, match=r"outside \[0, 1\]"):
        effects.resolve({"shape": 1.5})
    with pytest.raises(ValueError, match="given twice"):
        effects.resolve({"air_drag": 0.5, "drag_coefficient": 1.0})


def test_every_effect_on_reproduces_the_stored_kernel_bit_for_bit():
    from . import kernel_cases

    stored = json.loads((Path(__file__).parent / "data" / "kernel_reference.json").read_text())
    assert kernel_cases.compute() == stored


# -- the sub-model declarations: every consumer reads them -----------------------------------
from zbgym.dem.model import SLOTS, SUB_MODELS  # noqa: E402

DECLARED = [(slot, name) for slot in SLOTS for name in SUB_MODELS[slot]]


def _one_contact(law_codes, cf):
    """contact_force (Python) on a sliding, spinning, overlapping contact with history."""
    from zbgym.dem.contact import contact_force

    h = (1e-6, -2e-6, 0.0, 1e-9, 2e-9, 0.0, 0.0)
    return np.array(contact_force.py_func(h, law_codes, cf, 0.0, 0.0, 1.0, 2e-5, 0.01, 0.02, -0.3, 5.0, -3.0, 1.0,
                                          1.2e-3, 2e-5, 2.5e-3, 1e8, 1e8, 1e-7))


@pytest.mark.parametrize("slot, name", DECLARED, ids=[f"{s}-{n}" for s, n in DECLARED])
def test_every_declared_sub_model_is_handled_by_every_consumer(slot, name):
    from zbgym.dem.materials import InteractionTable
    from zbgym.dem.model import COLUMNS, M_DAMPING, M_NORMAL, M_ROLLING, M_TANGENTIAL, assemble, lammps_counterparts
    sm = SUB_MODELS[slot][name]
    law = ContactLaw(**{slot: name})
    table = InteractionTable([GRANULE], {(0, 0): Interaction(0.5, 0.3, 0.02, work_of_adhesion=0.01)})
    model, coef = assemble(law, table)
    at = {"normal": M_NORMAL, "damping": M_DAMPING, "tangential": M_TANGENTIAL, "rolling": M_ROLLING}[slot]
    assert model[at] == sm.code and law.history_width == sum(law.sub_model(s).history for s in SLOTS)
    # its columns are filled, and only when it is chosen
    default = assemble(ContactLaw(), table)[1]
    for column in sm.columns:
        c = COLUMNS.index(column)
        assert np.all(coef[:, :, c] != 0) and np.all(default[:, :, c] == 0), column
    # the contact law dispatches on its code: finite, and not another sub-model's result
    codes = tuple(int(v) for v in model)
    out = _one_contact(codes, tuple(coef[0, 0]))
    assert np.all(np.isfinite(out))
    for other in SUB_MODELS[slot]:
        if other != name:
            m2, c2 = assemble(ContactLaw(**{slot: other}), table)
            assert not np.array_equal(out, _one_contact(tuple(int(v) for v in m2), tuple(c2[0, 0]))), other
    # the vectorised path: chosen exactly when declared; a vectorised sub-model is in one of the
    # laws tests/test_engine.py holds to the contact-by-contact bits on a settling bed
    from zbgym.dem.scenes import bed_simulation

    from .test_engine import VECTOR_LAWS

    assert bed_simulation(8, config=EngineConfig(law=law)).chunked_law == sm.vectorised == law.vectorised
    if sm.vectorised:
        assert any(getattr(vlaw, slot) == name for vlaw, _ in VECTOR_LAWS.values())
    # the LAMMPS export: refused by name exactly when it declares no counterpart
    missing, notes = lammps_counterparts(law)
    assert any(m.startswith(f"{slot} {name}") for m in missing) == (sm.lammps is None)
    assert (sm.lammps_note in notes) == (sm.lammps is not None and bool(sm.lammps_note))


@pytest.mark.parametrize("slot", SLOTS)
def test_a_declared_sub_model_without_a_kernel_branch_is_refused_at_set_up(slot, monkeypatch):
    from zbgym.dem.contact import KERNEL_CODES
    from zbgym.dem.model import SubModel
    from zbgym.dem.scenes import bed_simulation

    for name, sm in SUB_MODELS[slot].items():  # every declaration has its branch
        assert sm.code in KERNEL_CODES[slot], name
    monkeypatch.setitem(SUB_MODELS[slot], "untried", SubModel(99, vectorised=False))
    with pytest.raises(ValueError, match=f"{slot} sub-model 'untried' \\(code 99\\) has no branch"):
        bed_simulation(8, config=EngineConfig(law=ContactLaw(**{slot: "untried"})))
