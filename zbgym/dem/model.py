"""The physics description: a contact law assembled from sub-models, plus body forces.

In the spirit of LAMMPS's `pair_style granular`, a `ContactLaw` names one sub-model per
slot (normal, damping, tangential, rolling), each with named coefficients; `BodyForces`
holds gravity and air drag. `assemble` turns both into the tables the kernel reads:
`model` (int64: sub-model codes and history offsets, layout M_*) and `coef` (float64
[material, material, column], columns C_*). A sub-model is declared once, in SUB_MODELS: its
code, history width, global coefficients, the per-pair columns it fills (`fill`), whether
the vectorised path covers it, and its LAMMPS counterpart. The tables, the history layout,
the vectorised-path choice (`ContactLaw.vectorised`) and the LAMMPS export's checks are
derived from the declarations; its numba function lives in contact.py, dispatched on its
code in `contact_force` (tests/test_physics_model.py holds every declaration to every
consumer).

Sub-models (the contact law of docs/study.md, and its candidate unmodelled effects):
- normal `hertz`: 4/3 E* sqrt(R*) delta^1.5.
  normal `jkr`: Johnson-Kendall-Roberts adhesion with work of adhesion Gamma (J/m^2, per
  material pair: `Interaction.work_of_adhesion`). delta = a^2/R* - sqrt(2 pi Gamma a / E*),
  F = 4 E* a^3 / (3 R*) - sqrt(8 pi Gamma E* a^3); pull-off force 3/2 pi Gamma R*; a contact
  once made holds past zero overlap until delta = -3/4 c (c R*/4)^(1/3), c = sqrt(2 pi Gamma / E*)
  (the unstable end of the JKR curve under displacement control). EDEM's "surface energy"
  gamma is half of Gamma (its pull-off force is 3 pi gamma R*).
- damping `coeff_restitution`: EDEM's dashpot -2 sqrt(5/6) beta sqrt(S_n m*) v_n; the
  restitution is e at every impact speed.
  damping `power`: a dashpot C delta^n v_n, n = 1/4 + p 5/4 with p = `speed_exponent` in
  [0, 0.2]: n = 1/4 is EDEM's law (speed-independent e), n = 1/2 (p = 0.2) is the
  viscoelastic Kuwabara-Kono dashpot (F_d proportional to S_n), for which 1 - e grows as
  v^(1/5) at small dissipation. C is set per contact so that the restitution at
  `reference_speed` (default: the 40 mm drop, 0.886 m/s) is the pair's restitution; the
  restitution at speed v is then `power_law_restitution(e, p, v / reference_speed)`.
- tangential `mindlin`: Mindlin no-slip spring and dashpot with Coulomb cap.
- rolling `none`, `A` (constant directional torque), `C` (elastic-plastic spring-dashpot,
  coefficient `rolling_damping`, eta_r).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

# -- the kernel's integer table -----------------------------------------------------------
M_NORMAL, M_DAMPING, M_TANGENTIAL, M_ROLLING, M_CLAMP = 0, 1, 2, 3, 4
M_H_NORMAL, M_H_TANGENTIAL, M_H_ROLLING, M_WIDTH = 5, 6, 7, 8
MODEL_LENGTH = 9  # kernels.py unpacks exactly this many into a tuple

# -- the kernel's per-pair coefficient columns ---------------------------------------------
COLUMNS = ("e_star", "g_star", "beta", "mu_s", "mu_r", "work_of_adhesion", "rolling_damping",
           "damping_exponent", "damping_d_ref", "reference_speed", "overlap_share")
(C_E_STAR, C_G_STAR, C_BETA, C_MU_S, C_MU_R, C_WORK_ADH, C_ROLL_DAMP,
 C_DAMP_EXP, C_DAMP_D_REF, C_V_REF, C_OVERLAP_SHARE) = range(len(COLUMNS))

NORMAL_HERTZ, NORMAL_JKR = 0, 1
DAMPING_RESTITUTION, DAMPING_POWER = 0, 1
TANGENTIAL_MINDLIN = 0
ROLLING_NONE, ROLLING_A, ROLLING_C = 0, 1, 2

REFERENCE_IMPACT_SPEED = math.sqrt(2 * 9.81 * 0.040)  # m/s: the study's 40 mm drop


@dataclass(frozen=True)
class SubModel:
    """One sub-model: its kernel code, the contact history it keeps (floats), its global
    coefficients with defaults and accepted ranges (low, high), the per-pair columns it fills
    (`fill(coef, law, table)`, beyond the columns every law reads), whether the vectorised law
    (contact.common_law_chunk) computes it, its LAMMPS counterpart in `pair_style granular`
    (None: none written) with what to know about it (the approximation, or why none), and
    what it does."""

    code: int
    history: int = 0
    coefficients: dict = field(default_factory=dict)  # name -> (default, low, high)
    columns: tuple = ()  # per-pair columns (COLUMNS) it reads beyond BASE_COLUMNS
    fill: object = None  # fill(coef, law, table) for those columns
    vectorised: bool = False
    lammps: str | None = None
    lammps_note: str = ""
    doc: str = ""


# The per-pair columns every law reads, filled from the interaction table.
BASE_COLUMNS = ("e_star", "g_star", "beta", "mu_s", "mu_r", "overlap_share")


def _fill_adhesion(coef, law, table):
    coef[:, :, C_WORK_ADH] = table.work_of_adhesion


def _fill_rolling_damping(coef, law, table):
    coef[:, :, C_ROLL_DAMP] = law.coefficient("rolling_damping")


def _fill_power_dashpot(coef, law, table):
    p = law.coefficient("speed_exponent")
    coef[:, :, C_DAMP_EXP] = 0.25 + 1.25 * p
    coef[:, :, C_V_REF] = law.coefficient("reference_speed")
    n = coef.shape[0]
    for a in range(n):
        for b in range(n):
            if table.defined[a, b]:
                coef[a, b, C_DAMP_D_REF] = power_dashpot_constant(float(table.restitution[a, b]), p)


SUB_MODELS = {
    "normal": {
        "hertz": SubModel(NORMAL_HERTZ, vectorised=True, lammps="hertz/material",
                          doc="Hertz, 4/3 E* sqrt(R*) delta^1.5"),
        # One float: the contact radius's root while the contact exists (it outlives zero overlap).
        "jkr": SubModel(NORMAL_JKR, 1, columns=("work_of_adhesion",), fill=_fill_adhesion,
                        lammps="jkr",
                        lammps_note="LAMMPS's jkr (surface energy Gamma/2) lets a stretched contact go at about half "
                                    "the separation zbgym's JKR does, and damps it as viscoelastic (zbgym's dashpot "
                                    "matched at the reference speed)",
                        doc="JKR adhesion; Gamma per pair (Interaction.work_of_adhesion)"),
    },
    "damping": {
        "coeff_restitution": SubModel(DAMPING_RESTITUTION, vectorised=True, lammps="damping coeff_restitution",
                                      doc="EDEM's dashpot: e at every speed"),
        "power": SubModel(DAMPING_POWER, 0, {"speed_exponent": (0.2, 0.0, 0.2),
                                             "reference_speed": (REFERENCE_IMPACT_SPEED, 1e-3, 100.0)},
                          columns=("damping_exponent", "damping_d_ref", "reference_speed"), fill=_fill_power_dashpot,
                          lammps="damping viscoelastic or coeff_restitution",
                          lammps_note="speed-dependent restitution (damping power): exact as LAMMPS's viscoelastic "
                                      "at speed exponent 0.2; at another exponent LAMMPS's coeff_restitution at e "
                                      "(under JKR viscoelastic at e), exact only at the reference speed",
                          doc="C delta^n dashpot: e falls with impact speed (Kuwabara-Kono at 0.2)"),
    },
    "tangential": {
        "mindlin": SubModel(TANGENTIAL_MINDLIN, 3, vectorised=True, lammps="tangential mindlin",
                            doc="Mindlin no-slip with Coulomb cap"),
    },
    "rolling": {
        "none": SubModel(ROLLING_NONE, vectorised=True, lammps="", doc="no rolling resistance"),
        "A": SubModel(ROLLING_A, vectorised=True, lammps="rolling sds, twisting sds",
                      lammps_note="rolling and twisting sds are spring-dashpot-sliders, elastic below their torque "
                                  "limits (as stiff as the step carries and critically damped, so they slide almost "
                                  "at once); zbgym's type A is a constant torque mu_r R_i F_n against the whole "
                                  "relative spin, LAMMPS caps its rolling and twisting parts apart",
                      doc="constant directional torque mu_r F_n R"),
        "C": SubModel(ROLLING_C, 3, {"rolling_damping": (0.3, 0.0, 10.0)}, columns=("rolling_damping",),
                      fill=_fill_rolling_damping, lammps_note="rolling type C has no LAMMPS equivalent here",
                      doc="elastic-plastic spring-dashpot (Ai et al. 2011)"),
    },
}
SLOTS = tuple(SUB_MODELS)


@dataclass(frozen=True)
class ContactLaw:
    """The contact law: one sub-model per slot and their coefficients (by name), chosen at
    set-up. `clamp_normal` clamps the total normal force at zero (off, as docs/study.md says)."""

    normal: str = "hertz"
    damping: str = "coeff_restitution"
    tangential: str = "mindlin"
    rolling: str = "A"
    coefficients: dict = field(default_factory=dict)
    clamp_normal: bool = False

    def __post_init__(self):
        known = {}
        for slot in SLOTS:
            name = getattr(self, slot)
            if name not in SUB_MODELS[slot]:
                raise ValueError(f"{slot} sub-model must be one of {sorted(SUB_MODELS[slot])}, got {name!r}")
            known.update(SUB_MODELS[slot][name].coefficients)
        for name, value in self.coefficients.items():
            if name not in known:
                raise ValueError(f"coefficient {name!r} belongs to none of the chosen sub-models "
                                 f"({', '.join(getattr(self, s) for s in SLOTS)}); theirs: {sorted(known) or 'none'}")
            _, lo, hi = known[name]
            if not (isinstance(value, (int, float)) and lo <= value <= hi):
                raise ValueError(f"{name} = {value!r} is outside its accepted range [{lo:g}, {hi:g}]")

    def sub_model(self, slot: str) -> SubModel:
        return SUB_MODELS[slot][getattr(self, slot)]

    def coefficient(self, name: str) -> float:
        for slot in SLOTS:
            c = self.sub_model(slot).coefficients
            if name in c:
                return float(self.coefficients.get(name, c[name][0]))
        raise KeyError(f"no chosen sub-model has a coefficient {name!r}")

    @property
    def history_width(self) -> int:
        return sum(self.sub_model(s).history for s in SLOTS)

    @property
    def vectorised(self) -> bool:
        """Whether the pair forces go through the vectorised law: every chosen sub-model is
        one it computes (contact by contact otherwise, the same bits)."""
        return all(self.sub_model(s).vectorised for s in SLOTS)


@dataclass(frozen=True)
class BodyForces:
    """Forces on every body: gravity (m/s^2) and quadratic air drag 1/2 rho C_d A |v| v on
    the frontal area A of the body's volume-equivalent sphere."""

    gravity: tuple = (0.0, 0.0, -9.81)
    drag_coefficient: float = 0.0  # C_d; 0.47 is a smooth sphere
    air_density: float = 1.204  # kg/m^3, dry air at 20 C

    def __post_init__(self):
        g = np.asarray(self.gravity, dtype=np.float64)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gravity must be a finite 3-vector, got {self.gravity!r}")
        if not (0.0 <= self.drag_coefficient <= 100.0):
            raise ValueError(f"drag_coefficient must lie in [0, 100], got {self.drag_coefficient!r}")
        if not (0.0 <= self.air_density <= 100.0):
            raise ValueError(f"air_density must lie in [0, 100] kg/m^3, got {self.air_density!r}")

    def drag_factor(self, mass: np.ndarray, density: np.ndarray) -> np.ndarray:
        """1/2 rho C_d A per body (kg/m), A = pi r_eq^2 of the volume-equivalent sphere."""
        v = 3.0 * np.asarray(mass, dtype=float) / (4.0 * math.pi * np.asarray(density, dtype=float))
        # math.cbrt per body, not np.cbrt: numpy's vectorised cbrt differs in the last bit between
        # CPUs (its AVX-512 and AVX2 kernels), which a drag then carries into every trajectory.
        r_eq = np.array([math.cbrt(x) for x in v.ravel()]).reshape(v.shape)
        return 0.5 * self.air_density * self.drag_coefficient * math.pi * r_eq**2


def assemble(law: ContactLaw, table) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's (model, coef) tables from a contact law and an InteractionTable."""
    model = np.zeros(MODEL_LENGTH, dtype=np.int64)
    offset = 0
    for slot, code_at, hist_at in (("tangential", M_TANGENTIAL, M_H_TANGENTIAL),
                                   ("rolling", M_ROLLING, M_H_ROLLING),
                                   ("normal", M_NORMAL, M_H_NORMAL),
                                   ("damping", M_DAMPING, None)):
        sm = law.sub_model(slot)
        model[code_at] = sm.code
        if hist_at is not None:
            model[hist_at] = offset
        offset += sm.history
    model[M_CLAMP] = int(bool(law.clamp_normal))
    model[M_WIDTH] = max(offset, 1)  # numba wants a non-empty second axis
    n = table.e_star.shape[0]
    coef = np.zeros((n, n, len(COLUMNS)))
    for name in BASE_COLUMNS:
        coef[:, :, COLUMNS.index(name)] = getattr(table, name)
    for slot in SLOTS:
        sm = law.sub_model(slot)
        if sm.fill is not None:
            sm.fill(coef, law, table)
    return model, coef


def jkr_pull_off_force(work_of_adhesion: float, r_eff: float) -> float:
    """3/2 pi Gamma R*: the largest pull a JKR contact holds under load control (N)."""
    return 1.5 * math.pi * work_of_adhesion * r_eff


# -- the speed-dependent dashpot --------------------------------------------------------
# With F_d = C delta^n v_n, scaling delta by d0 = (m* v^2 / k)^(2/5) (k = 4/3 E* sqrt(R*)) and
# time by d0 / v turns the impact into x'' = -x^1.5 - D x^n x', x(0) = 0, x'(0) = 1, with
# D = C d0^(n+1) / (m* v). The restitution is a function of D and n alone, and since
# d0^(n+1) / v grows as v^((4n - 1)/5), D(v) = D_ref (v / v_ref)^((4n - 1)/5) = D_ref (v/v_ref)^p.

def dimensionless_restitution(d: float, n: float) -> float:
    """Restitution of x'' = -x^1.5 - d x^n x' from x = 0, x' = 1 (no clamping: the contact
    ends when x returns to 0)."""
    from scipy.integrate import solve_ivp

    if d == 0.0:
        return 1.0

    def rhs(_, y):
        x = max(y[0], 0.0)
        return (y[1], -x**1.5 - d * x**n * y[1])

    def back(_, y):
        return y[0]

    back.terminal, back.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 1e3), (0.0, 1.0), method="DOP853", rtol=1e-11, atol=1e-14,
                    events=back, first_step=1e-6)
    if not sol.t_events[0].size:
        return 0.0
    return float(-sol.y_events[0][0][1])


@lru_cache(maxsize=256)
def power_dashpot_constant(restitution: float, speed_exponent: float) -> float:
    """D_ref: the dimensionless damping giving `restitution` at the reference speed."""
    from scipy.optimize import brentq

    n = 0.25 + 1.25 * speed_exponent
    if restitution >= 1.0:
        return 0.0
    hi = 1.0
    while dimensionless_restitution(hi, n) > restitution:
        hi *= 2.0
        if hi > 1e4:
            raise ValueError(f"restitution {restitution} is too small for the power-law dashpot")
    return float(brentq(lambda d: dimensionless_restitution(d, n) - restitution, 0.0, hi, xtol=1e-13, rtol=1e-13))


def power_law_restitution(restitution: float, speed_exponent: float, speed_ratio: float) -> float:
    """Restitution at speed_ratio x the reference speed, for the `power` damping sub-model
    whose restitution at the reference speed is `restitution`."""
    n = 0.25 + 1.25 * speed_exponent
    d = power_dashpot_constant(restitution, speed_exponent) * speed_ratio ** speed_exponent
    return dimensionless_restitution(d, n)


# -- the LAMMPS counterparts' formulas (export.py and the comparison tests) ----------------
def tangential_damping_ratio(e_star: float, g_star: float) -> float:
    """LAMMPS's xt that reproduces EDEM's tangential damping: sqrt(S_t / S_n) = sqrt(4 G*/E*)."""
    return float(np.sqrt(4.0 * g_star / e_star))


def equivalent_wall(e_star: float, g_star: float) -> tuple[float, float]:
    """(E, nu) of a `fix wall/gran` whose contact with a particle of the same (E, nu) has the
    given E* and G*: LAMMPS's wall takes the particle's own values, E* = E / (2 (1 - nu^2)),
    G* = E / (4 (1 + nu) (2 - nu)); their ratio fixes nu."""
    r = g_star / e_star
    nu = (4 * r - 1) / (2 * r - 1)
    return 2 * (1 - nu * nu) * e_star, nu


def lammps_counterparts(law: ContactLaw) -> tuple[list[str], list[str]]:
    """(what has no LAMMPS line, notes on what LAMMPS runs only approximately) of a law, from
    its sub-models' declarations."""
    missing, notes = [], []
    for slot in SLOTS:
        sm = law.sub_model(slot)
        if sm.lammps is None:
            missing.append(f"{slot} {getattr(law, slot)} ({sm.lammps_note or 'no LAMMPS counterpart'})")
        elif sm.lammps_note:
            notes.append(sm.lammps_note)
    if law.clamp_normal:
        missing.append("normal-force clamping (LAMMPS's granular models do not clamp)")
    return missing, notes
