"""The contact law against analytic results: realised restitution, Hertz contact time,
Coulomb slide angle, rolling-friction stopping distance."""
import math

import numpy as np
import pytest

from zbgym.dem import (Interaction, Simulation, effective_youngs_modulus,
                       hertz_contact_time, make_sphere)
from zbgym.dem.materials import overlap_share
from zbgym.scene.examples import STEEL
from zbgym.study import GRANULE, SILICONE

from .helpers import R, engine_config, sphere_on_plane

E_LEVELS = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
SPEED = 0.886  # m/s, the impact speed of the 40 mm drop


def wall_impact(e, clamp=False, frac=0.2, wall=SILICONE, speed=SPEED):
    """Realised restitution and contact time of a granule hitting a plane, without gravity."""
    sim = sphere_on_plane(e=e, wall=wall, velocity=(0, 0, -speed), gravity=(0, 0, 0),
                          clamp_normal=clamp, time_step_fraction=frac)
    steps_in_contact = 0
    while not (sim.b_pos[0, 2] > R and sim.b_vel[0, 2] > 0):
        sim.run(1)
        steps_in_contact += sim.b_pos[0, 2] < R
    return sim.b_vel[0, 2] / speed, steps_in_contact * sim.dt


def pair_impact(e, clamp=False, frac=0.05, speed=1.0):
    """Realised restitution of a head-on impact of two granules, without gravity."""
    a = make_sphere((-R, 0, 0), R, 0, GRANULE.density, velocity=(speed / 2, 0, 0))
    b = make_sphere((R, 0, 0), R, 0, GRANULE.density, velocity=(-speed / 2, 0, 0))
    sim = Simulation([a, b], [], [GRANULE], {(0, 0): Interaction(e, 0.0)}, ((-0.05,) * 3, (0.05,) * 3),
                     engine_config(gravity=(0, 0, 0), time_step_fraction=frac, clamp_normal=clamp))
    while not (sim.b_pos[1, 0] - sim.b_pos[0, 0] > 2 * R and sim.b_vel[1, 0] > sim.b_vel[0, 0]):
        sim.run(1)
    return (sim.b_vel[1, 0] - sim.b_vel[0, 0]) / speed


@pytest.mark.parametrize("e", E_LEVELS)
def test_sphere_wall_restitution(e):
    # Granule on silicone, 5 % of Rayleigh (at the default 20 %: -1.7 % at e = 0.1, -0.3 %
    # at 0.3, within 0.1 % from 0.5 up; docs/engine.md).
    realised, _ = wall_impact(e, frac=0.05)
    assert realised == pytest.approx(e, rel=0.01)


@pytest.mark.parametrize("e", E_LEVELS)
def test_sphere_sphere_restitution(e):
    # Granule on granule: only ~16 steps per contact at 20 % of Rayleigh, so 1 % is used
    # here (the dashpot sees the half-step velocity; its lag is first order in dt).
    assert pair_impact(e, frac=0.01) == pytest.approx(e, rel=0.01)


@pytest.mark.parametrize("e, expected", [(0.3, 0.40), (0.5, 0.55), (0.7, 0.72)])
def test_clamping_raises_the_realised_restitution(e, expected):
    # docs/study.md: clamping the total normal force at zero gives about 0.3 -> 0.40, 0.5 -> 0.55, 0.7 -> 0.72.
    realised, _ = wall_impact(e, clamp=True)
    assert realised > e * 1.02
    assert realised == pytest.approx(expected, abs=0.01)
    assert pair_impact(e, clamp=True) == pytest.approx(expected, abs=0.015)


@pytest.mark.parametrize("speed", [0.1, 0.886, 1.4])
def test_hertz_contact_time(speed):
    # An elastic (e = 1) impact lasts T_h = 2.87 (m*^2 / (R* E*^2 v))^(1/5).
    realised, duration = wall_impact(1.0, frac=0.02, speed=speed)
    m = GRANULE.density * 4 / 3 * math.pi * R**3
    t_h = hertz_contact_time(m, R, effective_youngs_modulus(GRANULE, SILICONE), speed)
    assert realised == pytest.approx(1.0, abs=1e-3)
    assert duration == pytest.approx(t_h, rel=0.02)


def launched_roller(mu_r, v0, model):
    sim = sphere_on_plane(e=0.5, mu_s=0.8, mu_r=mu_r, z=R - 2.9e-5, rolling_model=model)
    sim.run_for(0.05)  # let the normal contact settle to its static overlap
    # the rolling radius: the granule takes its share of the overlap (almost none on silicone)
    r_roll = R - overlap_share(GRANULE, SILICONE) * (R - sim.b_pos[0, 2])
    sim.set_body_velocity(0, (v0, 0, 0), (0, v0 / r_roll, 0))
    return sim, r_roll


def test_overlap_shares_follow_the_compliances():
    assert overlap_share(GRANULE, GRANULE) == 0.5
    for wall in (SILICONE, STEEL):
        assert overlap_share(GRANULE, wall) + overlap_share(wall, GRANULE) == pytest.approx(1.0, abs=1e-15)
    c_g, c_s = (1 - GRANULE.poisson_ratio**2) / GRANULE.youngs_modulus, (1 - SILICONE.poisson_ratio**2) / SILICONE.youngs_modulus
    assert overlap_share(GRANULE, SILICONE) == pytest.approx(c_g / (c_g + c_s), rel=1e-12)
    assert overlap_share(GRANULE, SILICONE) < 0.005 and overlap_share(GRANULE, STEEL) > 0.999


@pytest.mark.parametrize("wall", ["silicone", "steel", "granule"])
def test_a_rolling_granule_turns_about_where_its_surface_gives_way(wall):
    """Rolling without slip on a plane (no rolling friction), the contact point is at rest:
    v = omega (R - s delta), with s the granule's share of the overlap delta. On silicone (s =
    0.004) the granule rolls on its own radius; on steel (s = 1) on its centre's height; on
    its own material half-way. The static overlap here is 1.1 % of R on silicone, so a point
    taken at the wall (s = 1) there reads 1 % off."""
    material = {"silicone": SILICONE, "steel": STEEL, "granule": GRANULE}[wall]
    sim = sphere_on_plane(e=0.5, mu_s=0.8, wall=material, z=R * 0.999, rolling_model="none")
    sim.run_for(0.05)  # settled on its static overlap
    delta = R - sim.b_pos[0, 2]
    sim.set_body_velocity(0, (0.2, 0, 0), (0, 0.2 / R, 0))  # a little slip, which friction takes out
    sim.run_for(0.05)
    arm = sim.b_vel[0, 0] / sim.b_omega[0, 1]
    share = overlap_share(GRANULE, material)
    assert arm == pytest.approx(R - share * delta, rel=2e-5)
    if wall == "silicone":
        assert delta > 0.01 * R and abs(arm - (R - delta)) > 0.01 * R


@pytest.mark.parametrize("model", ["A", "C"])
@pytest.mark.parametrize("mu_r", [0.01, 0.05])
def test_steady_rolling_deceleration(model, mu_r):
    # Torque mu_r R F_n on a sphere rolling on a plane: a = 5/7 mu_r g. Type C's spring
    # saturates at mu_r R* F_n (R* = R on a wall), so in steady rolling it must match type A.
    # (Launched at full spin, type C first loses extra energy to its dashpot while its spring
    # builds up, so its stopping distance is not the constant-torque one.)
    sim, _ = launched_roller(mu_r, 0.3, model)
    sim.run_for(0.1)
    t0, v0 = sim.time, sim.b_vel[0, 0]
    sim.run_for(0.2)
    a = (v0 - sim.b_vel[0, 0]) / (sim.time - t0)
    assert a == pytest.approx(5 / 7 * mu_r * 9.81, rel=0.02)


@pytest.mark.parametrize("mu_r", [0.01, 0.05])
@pytest.mark.parametrize("v0", [0.1, 0.3])
def test_rolling_stop_distance_type_a(mu_r, v0):
    # Constant-torque rolling friction: a sphere rolling at v0 stops after 7/10 v0^2 / (mu_r g).
    sim, r_roll = launched_roller(mu_r, v0, "A")
    x0 = sim.b_pos[0, 0]
    while np.linalg.norm(sim.b_vel[0]) > 1e-6 or np.linalg.norm(sim.b_omega[0]) * R > 1e-6:
        sim.run(200)
        assert sim.time < 60
    distance = sim.b_pos[0, 0] - x0
    assert distance == pytest.approx(0.7 * v0**2 / (mu_r * 9.81), rel=0.02)
    # Exactly: the kinetic energy, with the spin about the rolling radius R - delta, over the
    # work per metre mu_r m g (the torque's arm and the rolling radius are the same length).
    exact = 0.5 * v0**2 * (1 + 0.4 * (R / r_roll) ** 2) / (mu_r * 9.81)
    assert distance == pytest.approx(exact, rel=2e-3)
