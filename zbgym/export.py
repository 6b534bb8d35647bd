"""A material card in another engine's terms: `zbgym export lammps material.json`.

LAMMPS (GRANULAR package) runs the same law on an MPI cluster, the path for a machine model
that outgrows one computer. The lines written:

- `pair_style granular` and `pair_coeff` for granule on granule: `hertz/material E e nu`
  (LAMMPS forms E* and G* of the pair from each type's E and nu as zbgym does),
  `tangential mindlin NULL xt mu`, with xt = sqrt(4 G*/E*) so that LAMMPS's tangential
  damping (xt times the normal one) equals EDEM's, `damping coeff_restitution`; the
  power-law dashpot at speed exponent 0.2 as `damping viscoelastic` (the same law), JKR
  adhesion as `jkr E eta nu Gamma/2` with viscoelastic damping (_normal);
- a string variable `zb_wall` holding the granule-on-silicone law for `fix wall/gran`, in
  the form of an equivalent wall: LAMMPS's wall takes the particle's own E and nu, so E and
  nu are chosen to give the granule-silicone pair's E* and G*
  (zbgym.verify.lammps.equivalent_wall);
- rolling `sds k_roll gamma_roll mu_roll` with mu_roll = mu_r R_i / R_eff (R_eff = R/2 for
  two granules, R on a wall), so that its torque limit, mu_roll R_eff F_n, equals type A's,
  mu_r R_i F_n; and twisting `sds` with the same limit (type A opposes the whole relative
  spin, its part about the contact normal too: without it a clump at rest on the roll bench
  kept circling at 0.17 mm/s in LAMMPS).

What LAMMPS cannot express exactly is written as comments: sds is a spring-dashpot-slider,
elastic below its limit (zbgym's type A is a constant torque opposing the spin); the springs
are made as stiff as the time step carries (SPRING_TURN_PER_STEP) so that they slide almost
at once, and critically damped so that a granule at rest does not rock on them. A law with
no LAMMPS line (rolling type C, normal-force clamping), a clump or a size spread is refused
here; `zbgym export lammps CARD --bench drop|roll|slip|repose --out DIR` (zbgym.decks) writes
a whole bench for any granule.
"""
from __future__ import annotations

import math

from . import __version__
from .dem.materials import effective_shear_modulus, effective_youngs_modulus, rayleigh_time_step
from .material import MaterialCard, MaterialError
from .dem.model import (REFERENCE_IMPACT_SPEED, equivalent_wall, lammps_counterparts, power_dashpot_constant,
                        tangential_damping_ratio)


# The rolling and twisting springs' stiffness, as the angle a granule turns per step on them
# at their natural frequency (omega dt): type A has no spring, so the stiffer the better, up to
# what the explicit step carries. Measured on the drop deck of a shape 0.3 card (seeds 0-3):
# springs of E* R_eff put LAMMPS 0.04-6 % off zbgym; 10 times stiffer, up to 1 % off; at 0.4,
# within 0.03 % (docs/calibration.md).
SPRING_TURN_PER_STEP = 0.4
PILE_CONTACTS = 6


def _rolling(law: str, mu_r: float, r_i: float, r_eff: float, mass: float, dt: float, pair: bool) -> str:
    """sds with zbgym's type A torque limit. Type A is a constant torque with no spring, so the
    springs are as stiff as the time step allows (SPRING_TURN_PER_STEP for a sphere of the
    granule's mass and the lobe's radius, whose inertia is the smallest a lobe can have: a
    clump or a board turns slower) and critically damped, so that a granule at rest does not
    rock on them (undamped, a clump crept at 0.17 mm/s on the roll bench's sheet). Steady
    rolling slides at the limit, where the damper adds nothing."""
    if law == "none" or mu_r == 0.0:
        return ""
    mu_roll = mu_r * r_i / r_eff
    inertia = 0.4 * mass * r_i * r_i
    rate = SPRING_TURN_PER_STEP / dt  # the springs' natural frequency (rad/s)
    if pair:
        # Two granules turn against each other; in a pile a granule sits on about
        # PILE_CONTACTS others at once, whose springs and dampers add: each is set so that all
        # of them together turn it at `rate`.
        inertia /= 2.0
        rate /= math.sqrt(PILE_CONTACTS)
    # Rolling: LAMMPS's torque is R_eff times the spring's force, so the spring turns the
    # granule at rate with k_roll R_eff^2 = rate^2 I, its damper critical for that inertia.
    k_roll = rate * rate * inertia / (r_eff * r_eff)
    gamma_roll = 2.0 * math.sqrt(k_roll * inertia) / r_eff
    # Type A opposes the whole relative spin, its part about the normal too: LAMMPS's twisting
    # sds with the same limit, M_t = mu_twist F_n with mu_twist = mu_r R_i (a length).
    k_twist = rate * rate * inertia
    return (f" rolling sds {k_roll:.10g} {gamma_roll:.10g} {mu_roll:.10g}"
            f" twisting sds {k_twist:.10g} {2.0 * math.sqrt(k_twist * inertia):.10g} {mu_r * r_i:.10g}")


def _check_law(card: MaterialCard) -> None:
    missing, _ = lammps_counterparts(card.law)
    if missing:
        raise MaterialError(f"export lammps: the card's contact law has no LAMMPS line for: {'; '.join(missing)}")


def unsupported(card: MaterialCard, granule_ok: bool = False) -> list[str]:
    """What the card holds that LAMMPS runs only approximately (comments of a deck, from the
    sub-models' declarations); raises MaterialError for what it cannot run at all."""
    _check_law(card)
    g = card.granule
    if not granule_ok and (not g.is_sphere or g.size_sd > 0):
        raise MaterialError("export lammps: the card's granule is a clump or has a size spread; the material "
                            "lines are written for a single-size sphere (a bench deck takes any granule: --bench)")
    return lammps_counterparts(card.law)[1]


def contact_laws(card: MaterialCard, r: float, bench: str | None = None, dt: float | None = None,
                 material=None, mass: float | None = None,
                 spring_mass: float | None = None) -> tuple[str, str]:
    """(pair law, wall law) for granule spheres of radius r, on `bench`'s surfaces (the
    granule card's material for them, zbgym.granule.WALL_SURFACES) or the card's wall, at
    time step dt (default: zbgym's, 20 % of the Rayleigh step; the rolling springs follow it).
    `material`: the granule's material as a bench runs it, where that differs from the card's
    (the repose presets' softened granule). `mass`: the body whose contacts these are (a drawn
    granule, a clump, the slip's board; default the card's mean granule), as zbgym and LAMMPS
    damp each contact with its body's mass; `spring_mass`: the body the rolling springs are
    set for, if not that one (a fill of several sizes sets them for its smallest, the quickest
    to turn)."""
    law = card.law
    p = card.parameters
    m, w = material or card.granule.material, card.granule.wall(bench, card.wall)
    e_pp, g_pp = effective_youngs_modulus(m, m), effective_shear_modulus(m, m)
    e_pw, g_pw = effective_youngs_modulus(m, w), effective_shear_modulus(m, w)
    xt_pp, xt_pw = tangential_damping_ratio(e_pp, g_pp), tangential_damping_ratio(e_pw, g_pw)
    e_wall, nu_wall = equivalent_wall(e_pw, g_pw)
    body = m.density * card.granule.mean_volume() if mass is None else mass
    springs = body if spring_mass is None else spring_mass
    dt = 0.2 * rayleigh_time_step(r, m) if dt is None else dt
    gamma = card.granule.work_of_adhesion
    normal_pp, damping = _normal(law, m.youngs_modulus, p["e_pp"], m.poisson_ratio, gamma, e_pp, r / 2, body / 2)
    normal_pw, _ = _normal(law, e_wall, p["e_pw"], nu_wall, gamma, e_pw, r, body)
    pair = (f"{normal_pp} tangential mindlin NULL {xt_pp:.10g} {p['mu_s_pp']:.10g} {damping}"
            + _rolling(law.rolling, p["mu_r_pp"], r, r / 2, springs, dt, pair=True))
    wall = (f"granular {normal_pw} tangential mindlin NULL {xt_pw:.10g} {p['mu_s_pw']:.10g} {damping}"
            + _rolling(law.rolling, p["mu_r_pw"], r, r, springs, dt, pair=False))
    return pair, wall


# zbgym's power-law dashpot C delta^n at n = 1/2 (speed exponent 0.2, Kuwabara-Kono) is LAMMPS's
# viscoelastic damping, eta m* a v_n (a = sqrt(R* delta) for Hertz, JKR's contact radius for JKR).
KUWABARA_KONO = 0.2


def _normal(law, youngs: float, e: float, poisson: float, work_of_adhesion: float, e_star: float,
            r_eff: float, m_eff: float) -> tuple[str, str]:
    """(normal model with its coefficients, damping model) of one contact type. Hertz with
    EDEM's dashpot: hertz/material at e with coeff_restitution (the same law). The power-law
    dashpot at n = 1/2, and any dashpot under JKR (LAMMPS's coeff_restitution refuses a
    cohesive model): viscoelastic, with eta from zbgym's D_ref (model.power_dashpot_constant),
    so that an impact at the reference speed restitutes e; exact for the power law at n = 1/2,
    EDEM's dashpot matched at that speed only. A power law at another exponent without JKR:
    coeff_restitution at e, exact at the reference speed only (as the sub-models' notes say)."""
    jkr = law.normal == "jkr"
    power = law.damping == "power"
    exponent = law.coefficient("speed_exponent") if power else None
    if not jkr and (not power or exponent != KUWABARA_KONO):
        return f"hertz/material {youngs:.10g} {e:.10g} {poisson:.10g}", "damping coeff_restitution"
    v_ref = law.coefficient("reference_speed") if power else REFERENCE_IMPACT_SPEED
    d_ref = power_dashpot_constant(float(e), KUWABARA_KONO)
    # zbgym: C = D_ref m* v_ref / d0^(3/2) sqrt(delta), d0 = (m* v_ref^2 / k)^(2/5), k = 4/3 E* sqrt(R*)
    d0 = (m_eff * v_ref * v_ref / (4.0 / 3.0 * e_star * math.sqrt(r_eff))) ** 0.4
    eta = d_ref * v_ref / (d0**1.5 * math.sqrt(r_eff))
    if jkr:
        # LAMMPS's jkr takes the surface energy, half the work of adhesion zbgym's JKR takes
        return (f"jkr {youngs:.10g} {eta:.10g} {poisson:.10g} {work_of_adhesion / 2:.10g}",
                "damping viscoelastic")
    return f"hertz/material {youngs:.10g} {eta:.10g} {poisson:.10g}", "damping viscoelastic"


def lammps_lines(card: MaterialCard) -> str:
    notes = unsupported(card)  # refuses what has no line here; says what LAMMPS runs only approximately
    g = card.granule
    m, w = g.material, card.wall
    r = g.diameter / 2
    rayleigh = rayleigh_time_step(r, m)
    dt = 0.2 * rayleigh
    pair, wall = contact_laws(card, r, dt=dt)
    prov = card.provenance
    return f"""# zbgym {__version__}: material card "{card.name}" as LAMMPS input (GRANULAR package)
# calibrated from {prov.get('data', 'unknown data')} by {prov.get('calibrator', 'unknown')} (seed {prov.get('seed', '-')})
# Units si, atom_style sphere; atom type 1 = granule. Use with:
#   units si / atom_style sphere / comm_modify vel yes / newton off / fix ... nve/sphere
#   set type 1 diameter {g.diameter:.10g}   and   set type 1 density {m.density:.10g}
#   fix floor all wall/gran ${{zb_wall}} zplane 0.0 NULL     (a silicone sheet at z = 0)
# Time step: zbgym uses 20 % of the Rayleigh step, {dt:.4g} s for this granule; the rolling and
# twisting springs below are as stiff as that step carries (a larger step needs them softer).
# mu_roll = mu_r R_i / R_eff and mu_twist = mu_r R_i give type A's torque limits. The wall is an
# equivalent wall: E and nu chosen so that LAMMPS's particle-wall E* and G* equal those of the
# granule on silicone (E {w.youngs_modulus:.4g} Pa, nu {w.poisson_ratio:.4g}).
{"".join(f"# Not exact in LAMMPS: {n}" + chr(10) for n in notes)}pair_style granular
pair_coeff 1 1 {pair}
variable zb_wall string "{wall}"
""" + "".join(f'# the {b} bench\'s surfaces, of {mat.name} (E {mat.youngs_modulus:.4g} Pa, nu {mat.poisson_ratio:.4g}):\n'
              f'variable zb_wall_{b} string "{contact_laws(card, r, b)[1]}"\n' for b, mat in g.walls)


def wall_law(card: MaterialCard, r: float | None = None) -> str:
    """The `fix wall/gran` law of the card (what ${zb_wall} expands to) for granule spheres of
    radius r (default: the card's equivalent sphere)."""
    _check_law(card)
    return contact_laws(card, card.granule.diameter / 2 if r is None else r)[1]
