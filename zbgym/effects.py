"""The unmodelled-effects catalogue (SPEC section 5): each effect is a switch on the physics.

An effect has a strength S in [0, 1] (0 = absent, the study's sphere model) mapped linearly
onto a documented physical range, and is set either way: `{"air_drag": 0.5}` or by its
physical parameter, `{"drag_coefficient": 5.0}`. `apply` turns a set of effects into the
granule description and engine settings every bench takes, so an effect acts the same way in
all four benches. Adding an effect is one `Effect` entry here.

| effect | physical parameter(s) at S = 1 | what changes |
|---|---|---|
| shape | aspect_ratio 2 (1 + S), spheres 3 | a 3-sphere clump, random orientation per repeat (not nested: see below) |
| size_spread | size_sd 0.2 (0.2 S) | log-normal diameters, mean 5.127 mm |
| cohesion | work_of_adhesion 0.02 J/m^2 (0.02 S): pull-off 0.17 x a granule's weight | JKR normal sub-model on every granule contact (not nested: see below) |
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

Cohesion is not nested either: its JKR sub-model caps friction and rolling at the elastic
force plus twice the pull-off (Thornton, as LAMMPS's jkr), where Hertz caps them at the
damped normal force, so even as Gamma -> 0 the roll changes: at S = 0.001 the 40 mm roll
ends 21 mm (2 repeats' noise) from the sphere's 1223 mm (tests/test_effects.py checks every
effect's flag this way).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from .dem import EngineConfig
from .granule import Granule


@dataclass(frozen=True)
class Effect:
    name: str
    parameter: str  # the physical parameter S maps onto
    unit: str
    low: float  # its value at S = 0
    high: float  # its value at S = 1
    description: str
    # Draws something new per repeat (a shape's orientation, a size): a model with it on has
    # run-to-run scatter even for one granule.
    random: bool = False
    # S -> 0 gives back the sphere model continuously (False: any S > 0 switches a model).
    nested: bool = True

    def physical(self, strength: float) -> float:
        return self.low + strength * (self.high - self.low)

    def strength(self, value: float) -> float:
        return (value - self.low) / (self.high - self.low)


EFFECTS = {e.name: e for e in (
    Effect("shape", "aspect_ratio", "", 1.0, 2.0,
           "multi-sphere clump (3 spheres on a line) of length/width 1 + S, random orientation per repeat",
           random=True, nested=False),
    Effect("size_spread", "size_sd", "", 0.0, 0.2,
           "log-normal diameters about 5.127 mm with relative s.d. 0.2 S", random=True),
    Effect("cohesion", "work_of_adhesion", "J/m^2", 0.0, 0.02,
           "JKR adhesion, work of adhesion Gamma = 0.02 S J/m^2 (EDEM surface energy Gamma / 2)",
           nested=False),
    Effect("restitution_speed", "speed_exponent", "", 0.0, 0.2,
           "restitution falling with impact speed, 1 - e ~ v^(0.2 S); S = 1 is Kuwabara-Kono"),
    Effect("rolling_type_c", "rolling_damping", "", 0.0, 1.0,
           "type C (elastic-plastic spring-dashpot) rolling with damping ratio S instead of type A",
           nested=False),
    Effect("air_drag", "drag_coefficient", "", 0.0, 10.0,
           "quadratic air drag, C_d = 10 S on the equivalent sphere's frontal area"),
)}
CLUMP_SPHERES = 3
_BY_PARAMETER = {e.parameter: e for e in EFFECTS.values()}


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
    """The granule and engine settings with the effects switched on (strength 0: unchanged)."""
    s = {k: v for k, v in resolve(effects).items() if v > 0.0}
    config = config or EngineConfig()
    law, forces = config.law, config.body_forces
    if "shape" in s:
        granule = replace(granule, aspect_ratio=EFFECTS["shape"].physical(s["shape"]), spheres=CLUMP_SPHERES)
    if "size_spread" in s:
        granule = replace(granule, size_sd=EFFECTS["size_spread"].physical(s["size_spread"]))
    if "cohesion" in s:
        granule = replace(granule, work_of_adhesion=EFFECTS["cohesion"].physical(s["cohesion"]))
        law = replace(law, normal="jkr")
    if "restitution_speed" in s:
        law = replace(law, damping="power", coefficients={
            **law.coefficients, "speed_exponent": EFFECTS["restitution_speed"].physical(s["restitution_speed"])})
    if "rolling_type_c" in s:
        law = replace(law, rolling="C", coefficients={
            **law.coefficients, "rolling_damping": EFFECTS["rolling_type_c"].physical(s["rolling_type_c"])})
    if "air_drag" in s:
        forces = replace(forces, drag_coefficient=EFFECTS["air_drag"].physical(s["air_drag"]))
    return granule, replace(config, law=law, body_forces=forces)
