"""Runnable LAMMPS inputs of the bench tests with a material card's model:
`zbgym export lammps CARD --bench drop|roll|slip|repose --out DIR`.

Each deck is complete: units, the granule (a sphere as one atom; a clump as a molecule
template of its spheres under `fix rigid/small`, its mass and inertia those of the union of
its spheres, which the template states so that LAMMPS does not count the overlaps twice), the
card's law (zbgym.export: granule on silicone through `fix wall/gran`), gravity, the bench's
procedure at zbgym's time step and looks, and the observable computed inside the deck by the
bench's own definition. The deck ends by printing one line

    zbgym-observable rebound_height_mm 4.6123

so a script can compare it (`run_deck` below does). A random granule (a shape's orientation,
a size spread's diameter) is drawn as the bench draws it for `seed`, so the deck runs the
same granule as `zbgym bench drop --material CARD --seed N`. What LAMMPS cannot express is
named in the deck's comments and returned as `notes`.

The slip deck runs in the plate's frame: the plate is a fixed plane and gravity turns at the
plate's rate instead (from SETTLE_TIME on), so the board's velocity in the deck is its
velocity relative to the plate. The frame's own accelerations are left out: at the default
lift (omega = 0.033 rad/s) the centrifugal one is 2e-5 g at the board, the Euler one zero
after the start, and the plate's start (the bench's plate jumps to omega x under the board,
5 mm/s normal to it) is not there.

Tested against zbgym's benches (tests/test_vs_lammps.py): the drop, the roll and the slip of a
sphere card and of a shape card (the measured gaps: docs/calibration.md).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .benches.base import resolve_conditions
from .dem.materials import rayleigh_time_step
from .export import contact_laws, unsupported
from .material import MaterialCard

BENCHES = ("drop", "roll", "slip", "repose")
GRAVITY = 9.81  # m/s^2, the benches' (zbgym.dem.BodyForces)
OBSERVABLE_LINE = re.compile(r"^zbgym-observable (\S+) (\S+)$", re.M)


@dataclass
class Deck:
    bench: str
    observable: str
    files: dict  # file name -> text; "in.deck" is the input
    notes: list = field(default_factory=list)

    def write(self, folder) -> list[Path]:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        out = []
        for name, text in self.files.items():
            (folder / name).write_text(text, encoding="utf-8")
            out.append(folder / name)
        return out


def bench_deck(card: MaterialCard, bench: str, conditions: dict | None = None, seed: int = 0,
               time_step_fraction: float | None = None) -> Deck:
    """The LAMMPS deck of `bench` with the card's model, at its conditions (the bench's
    defaults unless given) and the granule the bench draws for `seed`, at zbgym's time step
    (EngineConfig.time_step_fraction of the smallest sphere's Rayleigh step unless given)."""
    from .benches import BENCHES as MODULES

    if bench not in BENCHES:
        raise ValueError(f"export lammps --bench {bench!r}: decks are written for {', '.join(BENCHES)}")
    module = MODULES[bench]
    if bench == "repose":
        from .benches.repose import conditions_for

        c = resolve_conditions(bench, conditions_for("paper"), conditions)
    else:
        c = resolve_conditions(bench, module.CONDITIONS, conditions)
    notes = unsupported(card, granule_ok=True)
    from .dem import EngineConfig

    # the bench's own step where it sets one (the slip's: module.STEP_FRACTION)
    default = getattr(module, "STEP_FRACTION", EngineConfig().time_step_fraction)
    fraction = default if time_step_fraction is None else float(time_step_fraction)
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"time_step_fraction must lie in (0, 1], got {time_step_fraction!r}")
    if bench == "repose":  # the bench's own numerics (its preset's step), from the conditions given
        return _repose(card, c, dict(conditions or {}), seed, notes)
    builder = {"drop": _drop, "roll": _roll, "slip": _slip}[bench]
    return builder(card, c, seed, notes, fraction)


def _granule(card: MaterialCard, seed: int):
    """(diameter, quaternion, world offsets, radii) of the bench's draw for `seed`."""
    g = card.granule
    rng = np.random.default_rng([seed, 1])  # the benches' draw: size, then orientation
    d = float(g.draw_diameters(rng, 1)[0])
    q = g.orientation(rng)
    offsets, radii = g.spheres_at(d, q)
    return d, q, offsets, radii


def _mass(card: MaterialCard, d: float, q) -> float:
    """The mass of the bench's granule for the seed (diameter d, turned q), whose contacts'
    dashpots and springs are set for it."""
    return float(card.granule.body((0.0, 0.0, 0.0), 0, d, q).mass)


def _time_step(card: MaterialCard, radii, fraction: float) -> float:
    return fraction * rayleigh_time_step(float(np.min(radii)), card.granule.material)


def _header(card: MaterialCard, bench: str, seed: int, conditions: dict, notes: list) -> str:
    prov = card.provenance
    lines = [f"# zbgym {__version__}: the {bench} bench with the material card \"{card.name}\"",
             f"# calibrated from {prov.get('data', 'unknown data')} (seed {prov.get('seed', '-')});"
             f" effects: {', '.join(f'{k} {v:g}' for k, v in card.effects.items()) or 'none (the sphere)'}",
             f"# conditions: {', '.join(f'{k} = {v:g}' for k, v in conditions.items())}; granule of seed {seed}",
             "# Run: lmp -in in.deck   (prints one line: zbgym-observable NAME VALUE)"]
    if card.fit:
        bad = card.not_met()
        lines.append("# fit of the card: " + ("every test met" if not bad else
                                               "NOT MET: " + ", ".join(t["test"] for t in bad)))
    lines += [f"# Not exact in LAMMPS: {n}" for n in notes]
    return "\n".join(lines)


def _body(card: MaterialCard, d, q, offsets, radii, com) -> tuple[str, dict]:
    """(lines creating the granule at `com`, extra files): one atom, or a molecule template of
    the clump's spheres under fix rigid/small with the union's mass and inertia."""
    m = card.granule.material
    if len(radii) == 1:
        return (f"create_atoms 1 single {com[0]:.12g} {com[1]:.12g} {com[2]:.12g} units box\n"
                f"set type 1 diameter {2 * radii[0]:.12g}\nset type 1 density {m.density:.12g}\n"
                f"fix g all gravity {GRAVITY} vector 0 0 -1\n"
                "fix move all nve/sphere"), {}
    return _rigid(card.granule.body((0.0, 0.0, 0.0), 0, d, q), com)


def _rigid(body, com, gravity: str = f"{GRAVITY} vector 0 0 -1") -> tuple[str, dict]:
    """(lines, files) of a rigid body of several spheres at `com`: a molecule template of its
    spheres (turned as the body lies) under fix rigid/small, with the union's mass and inertia."""
    from .granule import rotation_matrix

    rot = rotation_matrix(body.quaternion)
    i = rot @ body.inertia @ rot.T  # world frame: the template is written turned
    offsets = np.asarray(body.offsets) @ rot.T
    radii = np.asarray(body.radii)
    n = len(radii)
    mol = [f"zbgym clump: {n} spheres, union mass and inertia (not the sum over overlapping spheres)", "",
           f"{n} atoms", f"{body.mass:.17g} mass", "0 0 0 com",
           f"{i[0, 0]:.17g} {i[1, 1]:.17g} {i[2, 2]:.17g} {i[0, 1]:.17g} {i[0, 2]:.17g} {i[1, 2]:.17g} inertia",
           "", "Coords", ""]
    mol += [f"{k + 1} {o[0]:.17g} {o[1]:.17g} {o[2]:.17g}" for k, o in enumerate(offsets)]
    mol += ["", "Types", ""] + [f"{k + 1} 1" for k in range(n)]
    mol += ["", "Diameters", ""] + [f"{k + 1} {2 * r:.17g}" for k, r in enumerate(radii)]
    # Masses in proportion to the spheres' volumes (the template's mass, com and inertia above
    # are what fix rigid/small uses for the body).
    vol = 4.0 / 3.0 * np.pi * radii**3
    mol += ["", "Masses", ""] + [f"{k + 1} {body.mass * v / vol.sum():.17g}" for k, v in enumerate(vol)]
    # The body's mass, centre and inertia from `infile`: summed over its atoms LAMMPS would
    # count the spheres' overlaps twice.
    infile = (f"1\n1 {body.mass:.17g} {com[0]:.17g} {com[1]:.17g} {com[2]:.17g} {i[0, 0]:.17g} {i[1, 1]:.17g} "
              f"{i[2, 2]:.17g} {i[0, 1]:.17g} {i[0, 2]:.17g} {i[1, 2]:.17g} 0 0 0 0 0 0 0 0 0\n")
    lines = ("molecule clump clump.mol\n"
             # `rotate 0 ...`: as the template lies, already turned (create_atoms turns a
             # molecule at random otherwise)
             f"create_atoms 0 single {com[0]:.12g} {com[1]:.12g} {com[2]:.12g} mol clump 1 rotate 0 0 0 1 units box\n"
             "neigh_modify exclude molecule/intra all\n"
             # Gravity on the body at its centre of mass (fix rigid/small's gravity keyword, the fix
             # itself on an empty group): on the atoms it would act with their overlap-counted mass.
             "group none empty\n"
             f"fix g none gravity {gravity}\n"
             "fix move all rigid/small molecule infile body.txt gravity g")
    return lines, {"clump.mol": "\n".join(mol) + "\n", "body.txt": infile}


def _setup(card, lo, hi, dt, skin, pair: str) -> str:
    return f"""units si
atom_style hybrid sphere molecular
atom_modify map array
boundary f f f
newton off
comm_modify vel yes
region box block {lo[0]:.10g} {hi[0]:.10g} {lo[1]:.10g} {hi[1]:.10g} {lo[2]:.10g} {hi[2]:.10g} units box
create_box 1 box
pair_style granular
pair_coeff * * {pair}
timestep {dt:.12g}
neighbor {skin:.10g} bin
neigh_modify delay 0 every 1 check yes"""


def _drop(card: MaterialCard, c: dict, seed: int, notes: list, fraction: float) -> Deck:
    """The drop: released at rest with its lowest point `drop_height_mm` above the sheet; the
    greatest height of the lowest point after the first impact. Looks every 20 steps as the
    bench does; a sphere's apex from its first look clear of the sheet moving up (ballistic:
    z + vz^2 / 2g, exact under velocity Verlet), a clump's by a look after every step until it
    is back on the sheet or its centre has fallen a bounding radius below its apex."""
    from .benches.drop import _CHUNK

    d, q, offsets, radii = _granule(card, seed)
    h = c["drop_height_mm"] * 1e-3
    com = np.array([0.0, 0.0, h - float(np.min(offsets[:, 2] - radii))])
    reach = card.granule.bounding_radius(d)
    dt = _time_step(card, radii, fraction)
    pair, wall = contact_laws(card, float(radii[0]), "drop", dt, mass=_mass(card, d, q))
    lo, hi = (-0.1 - h, -0.1 - h, -reach), (0.1 + h, 0.1 + h, h + 4 * reach + 0.01)
    create, files = _body(card, d, q, offsets, radii, com)
    g = GRAVITY
    sphere = len(radii) == 1 and card.drag_coefficient == 0.0
    if card.drag_coefficient:
        notes.append("air drag (LAMMPS has no quadratic drag on a body here): the deck runs without it")
    flight = (f"""# ballistic from here: the apex follows from this state exactly
variable rebound equal $(c_low+vcm(all,z)^2/(2*{g}))""" if sphere else f"""variable best equal $(c_low)
variable apex equal $(xcm(all,z))
label flight
run 1 pre no post no
if "$(c_low) < 0.0" then "jump SELF landed"
if "$(c_low) > ${{best}}" then "variable best equal $(c_low)"
if "$(xcm(all,z)) > ${{apex}}" then "variable apex equal $(xcm(all,z))"
if "$(vcm(all,z)) < 0.0 && $(xcm(all,z)) < $(v_apex-{reach:.12g})" then "jump SELF landed"
jump SELF flight
label landed
variable rebound equal ${{best}}""")
    deck = f"""{_header(card, 'drop', seed, c, notes)}
{_setup(card, lo, hi, dt, 0.3 * float(np.min(radii)), pair)}
{create}
fix sheet all wall/gran {wall} zplane 0.0 NULL
variable zl atom z-radius
compute low all reduce min v_zl
thermo_style custom step c_low
thermo {_CHUNK}
thermo_modify norm no
run 0
# the fall, looking every {_CHUNK} steps as the bench does
label fall
run {_CHUNK} pre no post no
if "$(c_low) >= 0.0" then "jump SELF fall"
label impact
run {_CHUNK} pre no post no
if "$(c_low) < 0.0" then "jump SELF impact"
# the first look clear of the sheet: falling already means no rebound
if "$(vcm(all,z)) <= 0.0" then "print 'zbgym-observable rebound_height_mm 0'" "quit"
{flight}
print "zbgym-observable rebound_height_mm $(v_rebound*1000:%.12g)"
"""
    return Deck("drop", "rebound_height_mm", {"in.deck": deck, **files}, notes)


def _roll(card: MaterialCard, c: dict, seed: int, notes: list, fraction: float) -> Deck:
    """The roll: at rest touching the slope, `slope_length_mm` above its foot; the horizontal
    distance from the foot to the final contact point once at rest on the sheet (speed below
    0.1 mm/s for 0.05 s, looked at every 200 steps as the bench does)."""
    from .benches import roll

    d, q, offsets, radii = _granule(card, seed)
    r = card.granule.bounding_radius(d)
    beta = math.radians(c["slope_angle_deg"])
    length = c["slope_length_mm"] * 1e-3
    down = np.array([math.cos(beta), 0.0, -math.sin(beta)])
    normal = np.array([math.sin(beta), 0.0, math.cos(beta)])
    s = int(np.argmin(offsets @ normal - radii))
    start = -down * length - (offsets[s] - normal * radii[s])
    face = length + 4 * r + 0.01
    top = float(-down[2] * face) + 4 * r
    lo, hi = (-face - 0.02, -roll.SHEET_LENGTH / 2, -r), (roll.SHEET_LENGTH, roll.SHEET_LENGTH / 2, top)
    dt = _time_step(card, radii, fraction)
    pair, wall = contact_laws(card, float(radii[0]), "roll", dt, mass=_mass(card, d, q))
    create, files = _body(card, d, q, offsets, radii, start)
    chunk = roll._CHUNK
    rest_looks = int(math.ceil(roll.REST_TIME / (chunk * dt)))
    max_looks = int(roll.MAX_TIME / (chunk * dt))
    if card.drag_coefficient:
        notes.append("air drag (LAMMPS has no quadratic drag on a body here): the deck runs without it")
    notes.append("the slope is a plane through the foot (zbgym: a rectangle from the foot up); the bench's "
                 "finer impact step at the foot, if configured, is not used (the default numerics have none)")
    deck = f"""{_header(card, 'roll', seed, c, notes)}
{_setup(card, lo, hi, dt, 0.3 * float(np.min(radii)), pair)}
{create}
fix sheet all wall/gran {wall} zplane 0.0 NULL
region slope plane 0 0 0 {normal[0]:.12g} 0 {normal[2]:.12g} side in units box
fix face all wall/gran/region {wall} region slope
variable zl atom z-radius
compute low all reduce min v_zl
variable speed equal sqrt(vcm(all,x)^2+vcm(all,y)^2+vcm(all,z)^2)
thermo_style custom step c_low v_speed
thermo {chunk}
# looks every {chunk} steps: at rest when below {roll.REST_SPEED:g} m/s for {rest_looks} looks ({roll.REST_TIME:g} s)
variable still equal 0
variable looks loop {max_looks}
label look
run {chunk} pre no post no
if "${{speed}} < {roll.REST_SPEED:.10g}" then "variable still equal $(v_still+1)" else "variable still equal 0"
if "${{still}} >= {rest_looks}" then "jump SELF rest"
next looks
jump SELF look
print "zbgym: the granule still moves after {roll.MAX_TIME:g} s"
quit 1
label rest
# the final contact point: the mean x of the spheres touching the sheet; a granule at rest
# before it is wholly past the foot (on the slope, or wedged in the corner) travelled 0
variable touch atom "z < radius*1.01"
variable cxa atom "x*v_touch"
variable past atom "x-radius"
compute cx all reduce sum v_cxa v_touch
compute foot all reduce min v_past
thermo_style custom step c_cx[1] c_cx[2] c_foot
run 0 post no
if "$(c_foot) <= 0.0 || $(c_cx[2]) < 0.5" then "print 'zbgym-observable rolling_distance_mm 0'" "quit"
variable distance equal c_cx[1]/c_cx[2]
print "zbgym-observable rolling_distance_mm $(v_distance*1000:%.12g)"
"""
    return Deck("roll", "rolling_distance_mm", {"in.deck": deck, **files}, notes)


def _slip(card: MaterialCard, c: dict, seed: int, notes: list, fraction: float) -> Deck:
    """The slip: the board as the bench glues it for `seed`, settled SETTLE_TIME on the level
    plate, then the plate turning at lift_speed / plate_length; the plate angle when the
    board's speed along the plate first exceeds SLIDE_SPEED, interpolated between looks every
    SAMPLE_EVERY, as the bench does. In the plate's frame (module docstring)."""
    from .benches import slip

    length = c["plate_length_mm"] * 1e-3
    omega = c["lift_speed_mm_s"] * 1e-3 / length
    board = slip.make_board(card.granule, np.random.default_rng([seed, 1]), 0.0)
    radii = np.asarray(board.radii)
    com = np.asarray(board.position, dtype=np.float64)
    reach = float(np.max(np.linalg.norm(board.offsets, axis=1) + radii))
    dt = _time_step(card, radii, fraction)
    pair, wall = contact_laws(card, float(radii.min()), "slip", dt, mass=float(board.mass))
    lo, hi = (-0.1 - reach, -0.1 - reach, -reach), (0.1 + reach, 0.1 + reach, 4 * reach + 0.01)
    gravity = f"{GRAVITY} vector v_gx 0 v_gz"
    create, files = _rigid(board, com, gravity)
    sample = max(1, int(round(slip.SAMPLE_EVERY / dt)))
    max_looks = int(math.ceil((math.radians(slip.MAX_ANGLE_DEG) / omega) / (sample * dt)))
    if card.drag_coefficient:
        notes.append("air drag (LAMMPS has no quadratic drag on a body here): the deck runs without it")
    notes.append("in the plate's frame: gravity turns at the plate's rate; the frame's accelerations and the "
                 "plate's start (5 mm/s normal to the board at the default lift) are left out")
    deck = f"""{_header(card, 'slip', seed, c, notes)}
{_setup(card, lo, hi, dt, 0.3 * float(radii.min()), pair)}
# the board is one rigid body wider than the pair cutoff: its atoms must be ghosts of each other
comm_modify vel yes cutoff {2.5 * reach:.10g}
# the plate's angle: 0 while the board settles, then omega (t - {slip.SETTLE_TIME:g} s); gravity turns with it
variable th equal "{omega:.17g}*(time-{slip.SETTLE_TIME:g})*(time>{slip.SETTLE_TIME:g})"
variable gx equal -sin(v_th)
variable gz equal -cos(v_th)
{create}
fix plate all wall/gran {wall} zplane 0.0 NULL
variable speed equal sqrt(vcm(all,x)^2+vcm(all,y)^2)
thermo_style custom step time v_th v_speed
thermo {sample}
run {int(math.ceil(slip.SETTLE_TIME / dt))}
variable tprev equal $(time)
variable vprev equal $(v_speed)
variable looks loop {max_looks}
label look
run {sample} pre no post no
if "$(v_speed) > {slip.SLIDE_SPEED:.10g}" then "jump SELF slid"
variable tprev equal $(time)
variable vprev equal $(v_speed)
next looks
jump SELF look
print "zbgym: the board had not moved when the plate reached {slip.MAX_ANGLE_DEG:g} deg"
quit 1
label slid
# the crossing of {slip.SLIDE_SPEED:g} m/s, interpolated between the last two looks
variable tslip equal "v_tprev+({slip.SLIDE_SPEED:.10g}-v_vprev)/(v_speed-v_vprev)*(time-v_tprev)"
variable angle equal "{omega:.17g}*(v_tslip-{slip.SETTLE_TIME:g})*180/PI"
print "zbgym-observable slip_angle_deg $(v_angle:%.12g)"
"""
    return Deck("slip", "slip_angle_deg", {"in.deck": deck, **files}, notes)


def _repose(card: MaterialCard, c: dict, given: dict, seed: int, notes: list) -> Deck:
    """The repose at the `paper` preset (or its given conditions): the bench's own fill for
    `seed`, laws, step and procedure (zbgym.verify.lammps.repose_deck: settle, lift until the
    rim clears the pile, settle), then the pile's angle measured as the bench measures it, by
    zbgym (its last line runs `python3 -m zbgym.verify.pile_angle` on the final positions and
    radii: the silhouette fit is not LAMMPS's). Spheres, of one size or a spread, or clumps
    (molecules under fix rigid/small), with the default law only."""
    from .benches import repose
    from .verify.lammps import repose_deck

    if card.law.normal != "hertz" or card.law.rolling != "A" or card.law.damping != "coeff_restitution":
        raise ValueError("export lammps --bench repose: the deck is written for the default law (Hertz, restitution "
                         f"damping, type A); this card's ({', '.join(card.effects) or 'its law'}) is not mapped")
    setup = repose.prepare(card.parameters, given, seed, card.engine_config(), "paper", card.granule)
    if setup.levelled:
        raise ValueError("export lammps --bench repose: a fill given by fill_height_mm is struck off at the rim in "
                         "zbgym and not scripted in the deck; give --condition n_granules=N")
    from .study import GRANULE_ID

    material = setup.sim.materials[GRANULE_ID]
    radius = float(setup.sim.s_radius.min())
    # The card's laws for the granule as the preset runs it (its stiffness), at its step, the
    # rolling springs set for the fill's smallest granule (the quickest to turn).
    pair, wall = contact_laws(card, radius, "repose", setup.sim.dt, material, spring_mass=float(setup.sim.b_mass.min()))
    deck, files = repose_deck(setup, laws=(pair, wall[len("granular "):]))
    if np.ptp(setup.sim.s_radius) > 0:
        notes.append("between two granules of different sizes LAMMPS's rolling limit is mu_roll R* F_n, set to type "
                     "A's for two of one size (zbgym: mu_r R_i F_n), its twisting limit that of the smallest, and "
                     "a viscoelastic dashpot (JKR, the speed's restitution) that of the mean granule")
    notes.append("the angle is measured by zbgym from final.dump (python3 -m zbgym.verify.pile_angle)")
    deck = (f"{_header(card, 'repose', seed, c, notes)}\n{deck}"
            "shell python3 -m zbgym.verify.pile_angle final.dump\n")
    return Deck("repose", "angle_of_repose_deg", {"in.deck": deck, **files}, notes)


def run_deck(deck: Deck, timeout: float = 1800) -> float:
    """Run a deck in LAMMPS (zbgym.verify.lammps.run_deck) and read its observable."""
    from .verify.lammps import run_deck as run

    files = {k: v for k, v in deck.files.items() if k != "in.deck"}
    log, out = run(deck.files["in.deck"], files, timeout=timeout)
    m = OBSERVABLE_LINE.findall(log + out.get("stdout", ""))
    if not m or m[-1][0] != deck.observable:
        raise RuntimeError(f"LAMMPS deck of the {deck.bench} bench printed no zbgym-observable line")
    return float(m[-1][1])
