"""The unmodelled-effects catalogue (docs/study.md, candidate unmodelled effects): each effect is a switch on the physics.

An effect has a strength S in [0, 1] (0 = absent, the study's sphere model) mapped linearly
onto a documented physical range, and is set either way: `{"air_drag": 0.5}` or by its
physical parameter, `{"drag_coefficient": 5.0}`. `apply` turns a set of effects into the
granule description and engine settings every bench takes, so an effect acts the same way in
all four benches. An effect is one `Effect` declaration: its physical parameter and range,
how it changes the granule, the contact law or the body forces (`change`), the strengths the
diagnosis simulates it at, whether the diagnosis needs the repose to trust it, and whether it
is nested. `apply`, the diagnosis, the synthesis and the material card read only those;
`register` adds one (docs/effects.md shows a worked example, tests/test_effects.py checks
every declared effect against every consumer).

| effect | physical parameter(s) at S = 1 | what changes |
|---|---|---|
| shape | aspect_ratio 2 (1 + S), spheres 3 | a 3-sphere clump, random orientation per repeat (not nested: see below) |
| size_spread | size_sd 0.2 (0.2 S) | log-normal diameters, mean 5.127 mm |
| cohesion | work_of_adhesion 0.02 J/m^2 (0.02 S): pull-off 0.17 x a granule's weight | JKR normal sub-model on every granule contact (nested: see below) |
| restitution_speed | speed_exponent 0.2 (0.2 S) | power-law dashpot; e(40 mm drop) stays e |
| rolling_type_c | rolling_damping 1 (S) | type C rolling instead of type A (not nested: any S > 0 switches) |
| air_drag | drag_coefficient 10 (10 S) | 1/2 rho C_d A v^2 on each body |

Shape is not nested in the sphere model: as S -> 0 the clump becomes three coincident
spheres, not one. Their three wall contacts act in parallel, each damped for the whole
body's mass (as in EDEM and LAMMPS's fix rigid), so an impact loses more: at S = 0.001 a
160 mm drop rebounds 6.97 mm against the sphere's 30.0 mm; the mean rebound then stays near
7-11 mm up to S = 1 while the repeats' spread grows (0.35 mm at S = 0.05, 2.3 at 0.5, 6.0 at
1). Measured with `zbgym.benches.drop` at the converged step; reproduced by LAMMPS's fix
rigid to 0.2 % (tests/test_vs_lammps.py).

Cohesion is nested: as Gamma -> 0 JKR becomes Hertz, but for its caps on friction and
rolling (the elastic force plus twice the pull-off, Thornton, as LAMMPS's jkr, where Hertz
caps them at the damped normal force), which differ only while the normal velocity is not
zero. At S = 0.001 a 160 mm drop and a 40 mm roll stay within 0.31 and 0.04 of a repeat's noise
of the sphere's, and the 120 mm roll within 0.6, as air drag's (nested) within 1.8
(tests/test_effects.py checks every effect's flag this way).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

from .dem import EngineConfig
from .granule import Granule

# The diagnosis's strength grids (full, quick): the default, and one for an effect that moves
# most near S = 0 (a node at 0.05: a clump's mean rebound falls from the sphere's to a third of
# it already at S = 0.05 and then barely moves, so nodes from 0.25 up would misplace a weak
# shape; cohesion keeps it too).
STRENGTHS = ((0.25, 0.5, 0.75, 1.0), (0.5, 1.0))
LOW_STRENGTHS = ((0.05, 0.25, 0.5, 0.75, 1.0), (0.05, 0.25, 0.5, 1.0))
CLUMP_SPHERES = 3


@dataclass(frozen=True)
class Change:
    """What an effect changes, as the benches take it: the granule, the contact law, the
    body forces (each replaced by `change`)."""

    granule: Granule
    law: object  # dem.ContactLaw
    forces: object  # dem.BodyForces


@dataclass(frozen=True)
class Effect:
    name: str
    parameter: str  # the physical parameter S maps onto
    unit: str
    low: float  # its value at S = 0
    high: float  # its value at S = 1
    description: str
    # change(physical value, Change) -> Change: the effect switched on at that value.
    change: Callable
    # Draws something new per repeat (a shape's orientation, a size): a model with it on has
    # run-to-run scatter even for one granule.
    random: bool = False
    # S -> 0 gives back the sphere model continuously (False: any S > 0 switches a model).
    nested: bool = True
    # The strengths the diagnosis simulates (full grid, quick grid), each ascending in (0, 1].
    strengths: tuple = STRENGTHS
    # The blind checks could not tell it from noise without the repose (docs/diagnosis.md,
    # "False alarms"): a verdict for it without a repose measurement is flagged.
    needs_repose: bool = False

    def physical(self, strength: float) -> float:
        return self.low + strength * (self.high - self.low)

    def strength(self, value: float) -> float:
        return (value - self.low) / (self.high - self.low)


def _law(c: Change, **fields) -> Change:
    coefficients = {**c.law.coefficients, **fields.pop("coefficients", {})}
    return replace(c, law=replace(c.law, coefficients=coefficients, **fields))


EFFECTS: dict[str, Effect] = {}


def register(effect: Effect) -> Effect:
    """Add an effect to the catalogue (every consumer reads it from there); its name and
    physical parameter must be new."""
    if effect.name in EFFECTS or effect.parameter in _BY_PARAMETER:
        raise ValueError(f"effect {effect.name!r} or its parameter {effect.parameter!r} is already declared")
    for grid in effect.strengths:
        if not grid or list(grid) != sorted(set(grid)) or not (0.0 < grid[0] and grid[-1] <= 1.0):
            raise ValueError(f"effect {effect.name}: a strength grid must ascend within (0, 1], got {grid}")
    EFFECTS[effect.name] = effect
    _BY_PARAMETER[effect.parameter] = effect
    return effect


def unregister(name: str) -> None:
    """Take a registered effect out again (a test's own effect)."""
    effect = EFFECTS.pop(name)
    del _BY_PARAMETER[effect.parameter]


def _shaped(granule: Granule, aspect_ratio: float) -> Granule:
    """The shape effect's clump. It makes a sphere into a clump; a granule that has a shape of
    its own (a granule card's) is refused rather than silently replaced (applied to the clump it
    made itself, as a material card's reload does, it changes nothing)."""
    made = (aspect_ratio, CLUMP_SPHERES)
    if not granule.is_sphere and (granule.aspect_ratio, granule.spheres) != made:
        raise ValueError("the shape effect makes a sphere into a line clump; this granule has its own shape "
                         f"(aspect_ratio {granule.aspect_ratio:g}, {granule.spheres} spheres); leave the effect out")
    return replace(granule, aspect_ratio=aspect_ratio, spheres=CLUMP_SPHERES)


_BY_PARAMETER: dict[str, Effect] = {}
for _effect in (
    Effect("shape", "aspect_ratio", "", 1.0, 2.0,
           "multi-sphere clump (3 spheres on a line) of length/width 1 + S, random orientation per repeat",
           lambda v, c: replace(c, granule=_shaped(c.granule, v)),
           random=True, nested=False, strengths=LOW_STRENGTHS),
    Effect("size_spread", "size_sd", "", 0.0, 0.2,
           "log-normal diameters about 5.127 mm with relative s.d. 0.2 S",
           lambda v, c: replace(c, granule=replace(c.granule, size_sd=v)), random=True, needs_repose=True),
    Effect("cohesion", "work_of_adhesion", "J/m^2", 0.0, 0.02,
           "JKR adhesion, work of adhesion Gamma = 0.02 S J/m^2 (EDEM surface energy Gamma / 2)",
           lambda v, c: _law(replace(c, granule=replace(c.granule, work_of_adhesion=v)), normal="jkr"),
           strengths=LOW_STRENGTHS),
    Effect("restitution_speed", "speed_exponent", "", 0.0, 0.2,
           "restitution falling with impact speed, 1 - e ~ v^(0.2 S); S = 1 is Kuwabara-Kono",
           lambda v, c: _law(c, damping="power", coefficients={"speed_exponent": v})),
    # Not nested, and its surfaces cannot start lower: with almost no damping a roll never ends.
    Effect("rolling_type_c", "rolling_damping", "", 0.0, 1.0,
           "type C (elastic-plastic spring-dashpot) rolling with damping ratio S instead of type A",
           lambda v, c: _law(c, rolling="C", coefficients={"rolling_damping": v}), nested=False, needs_repose=True),
    Effect("air_drag", "drag_coefficient", "", 0.0, 10.0,
           "quadratic air drag, C_d = 10 S on the equivalent sphere's frontal area",
           lambda v, c: replace(c, forces=replace(c.forces, drag_coefficient=v))),
):
    register(_effect)


def resolve(effects: dict | None) -> dict[str, float]:
    """Effect name -> strength in [0, 1], from names or physical parameters; errors name the
    accepted values."""
    out: dict[str, float] = {}
    for key, value in (effects or {}).items():
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"effect {key}={value!r} is not a number") from None
        if key in EFFECTS:
            effect, s = EFFECTS[key], v
            if not (0.0 <= s <= 1.0):
                raise ValueError(f"effect strength {key}={value} is outside [0, 1]")
        elif key in _BY_PARAMETER:
            effect = _BY_PARAMETER[key]
            lo, hi = sorted((effect.low, effect.high))
            if not (lo <= v <= hi):
                raise ValueError(f"{key}={value} is outside its accepted range [{lo:g}, {hi:g}] {effect.unit}".rstrip())
            s = effect.strength(v)
        else:
            raise ValueError(f"unknown effect {key!r}; effects: {', '.join(EFFECTS)}; or a physical "
                             f"parameter: {', '.join(_BY_PARAMETER)}")
        if effect.name in out:
            raise ValueError(f"effect {effect.name} given twice")
        out[effect.name] = s
    return out


def apply(effects: dict | None, granule: Granule, config: EngineConfig | None) -> tuple[Granule, EngineConfig]:
    """The granule and engine settings with the effects switched on (strength 0: unchanged),
    each by its own declared change, in the catalogue's order."""
    strengths = resolve(effects)
    config = config or EngineConfig()
    c = Change(granule, config.law, config.body_forces)
    for name, effect in EFFECTS.items():
        if strengths.get(name, 0.0) > 0.0:
            c = effect.change(effect.physical(strengths[name]), c)
    return c.granule, replace(config, law=c.law, body_forces=c.forces)
