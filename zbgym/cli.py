"""The `zbgym` command.

    zbgym bench drop|slip|roll|repose --set NAME=VALUE ... [--condition NAME=VALUE ...]
          [--effect NAME=S | PARAMETER=VALUE ...] [--fidelity paper|fast|tiny] [--seed N]
          [--json] [--png FILE]
    zbgym synth --effect NAME[=S] | none [--effect ...] [--set NAME=V ...] [--material CARD] [--tests LIST]
          [--conditions FILE] [--repeats 5] [--noise-sd TEST=SD ...] [--seed N]
          [--fidelity fast] [--workers N] --out FILE [--json]
    zbgym diagnose FILE [--effects all|LIST] [--tests LIST] [--fidelity F] [--design sequential|full] [--budget N] [--workers N]
                   [--scheduler ADDRESS] [--out DIR] [--quick] [--plan] [--material CARD]
          [--noise-sd TEST=SD ...] [--seed N] [--json]
    zbgym calibrate [--data FILE] [--calibrator gpbo|rsm|grid|random] [--evals N]
          [--repose-evals FAST,PAPER] [--workers N] [--scheduler ADDRESS] [--out DIR] [--resume]
          [--quick] [--seed N] [--range NAME=LO,HI ...] [--tests LIST] [--vtk DIR] [--json]
          [--effect NAME[=S] ... | --from-diagnosis DIR] [--fit-runs N] [--strict]
    zbgym export lammps MATERIAL.json [--out FILE]
    zbgym export lammps MATERIAL.json --bench drop|roll|slip|repose --out DIR [--seed N] [--condition NAME=VALUE ...] [--json]
    zbgym run SCENE.toml [--out DIR] [--vtk DIR] [--vtk-every S] [--duration S] [--seed N] [--json]
    zbgym compete [--tests drop,slip,roll,repose] [--calibrators LIST] [--seeds N] [--evals N] ...

Exit codes: 0 success; 2 bad input (one line naming the problem and the accepted range);
1 a simulation that failed (the message says why); 3 `calibrate --strict` with a test not met.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path

from .dem import SimulationError
from .study import PARAMETER_NAMES


class UsageError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(message)


class Renamed(argparse.Action):
    """A former option name, hidden from --help, refused in one line that names its successor."""

    def __init__(self, option_strings, dest, new="", why="", **kwargs):
        super().__init__(option_strings, dest, nargs="?", help=argparse.SUPPRESS, **kwargs)
        self.new, self.why = new, why

    def __call__(self, parser, namespace, values, option_string=None):
        raise UsageError(f"{option_string} is now {self.new} ({self.why}); --budget caps bench runs, in diagnose only")


def _pairs(items: list[str] | None, what: str) -> dict[str, str]:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name:
            raise UsageError(f"{what} expects NAME=VALUE, got {item!r}")
        if not value:
            raise UsageError(f"{what} {name}= is missing its value")
        if name in out:
            raise UsageError(f"{what} {name} given twice")
        out[name] = value
    return out


def _numbers(pairs: dict[str, str], what: str) -> dict[str, float]:
    out = {}
    for name, value in pairs.items():
        try:
            v = float(value)
        except ValueError:
            raise UsageError(f"{what} {name}={value!r} is not a number") from None
        out[name] = v  # NaN and ranges are judged by the bench's own validation
    return out


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = OneLineParser(prog="zbgym", description="DEM calibration of Sichuan pepper granules")
    p.add_argument("--version", action="version", version=f"zbgym {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=OneLineParser)
    _bench_parser(sub)
    _synth_parser(sub)
    _diagnose_parser(sub)
    _calibrate_parser(sub)
    sub.add_parser("compete", help="the calibrator competition (zbgym compete --help)", add_help=False)

    _export_parser(sub)
    i = sub.add_parser("init", help="write a granule card and a measurement file to fill (zbgym init DIR)")
    i.add_argument("folder", metavar="DIR", help="the folder to write granule.toml and measurements.csv into")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    return p

def _bench_parser(sub):
    """zbgym bench."""
    from .effects import EFFECTS

    from .benches import BENCHES

    b = sub.add_parser("bench", help="run one bench test and print its observable")
    b.add_argument("bench", help=f"one of: {', '.join(BENCHES)}")
    b.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help=f"contact parameter ({', '.join(PARAMETER_NAMES)})")
    b.add_argument("--condition", action="append", metavar="NAME=VALUE", help="condition variable of the bench")

    b.add_argument("--effect", action="append", metavar="NAME=S",
                   help=f"switch on an unmodelled effect at strength S in [0, 1] ({', '.join(EFFECTS)}), "
                        "or set its physical parameter by name (e.g. drag_coefficient=4.7)")
    b.add_argument("--seed", default="0", help="random seed (integer >= 0; default %(default)s)")
    b.add_argument("--material", metavar="FILE", help="a material card (material.json of zbgym calibrate): its "
                                                      "parameters, granule and contact law; --set overrides")
    b.add_argument("--granule", metavar="FILE", help="a granule card (.toml or .json, docs/granules.md; `zbgym init` "
                                                     "writes one): the granule instead of the study's sphere")
    b.add_argument("--vtk", metavar="DIR", help="write ParaView frames of the run into DIR (BENCH.pvd, BENCH_walls.pvd)")
    b.add_argument("--vtk-every", metavar="S", help="seconds between ParaView frames, of simulated time (default: "
                   "drop 0.002, slip 0.05, roll 0.01, repose 0.1)")
    b.add_argument("--fidelity", default=None, help="the repose bench's preset of numerics: paper (default), fast or tiny")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--png", metavar="FILE", help="write the bench's picture (repose: side view with fitted lines)")


def _synth_parser(sub):
    """zbgym synth."""
    from .effects import EFFECTS
    from .synth import NOISE_SD, REPOSE_FIDELITY

    from .synth import DEFAULT_TESTS

    s = sub.add_parser("synth", help="write a synthetic measurement file: the sphere model plus effects, with noise")
    s.add_argument("--effect", action="append", metavar="NAME[=S]",
                   help=f"effect at strength S in [0, 1] (NAME alone: S = 1), or a physical parameter by name, "
                        f"or 'none'; effects: {', '.join(EFFECTS)} (with --material: on top of the card's)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help=f"contact parameter of the model ({', '.join(PARAMETER_NAMES)}; default: the study's)")
    s.add_argument("--material", metavar="FILE", help="a material card: its parameters and effects are the model "
                                                      "(--set and --effect go on top)")
    s.add_argument("--granule", metavar="FILE", help="a granule card (.toml or .json, docs/granules.md; `zbgym init` "
                                                     "writes one): the granule instead of the study's sphere")
    s.add_argument("--tests", default=",".join(DEFAULT_TESTS), help="comma-separated tests (default %(default)s)")
    s.add_argument("--conditions", metavar="FILE", help="CSV of condition sets: test and condition columns")
    s.add_argument("--repeats", default="5", help="repeats per condition, 1-100 (default 5)")
    s.add_argument("--noise-sd", action="append", metavar="TEST=SD",
                   help="measurement noise s.d. per repeat, in the observable's unit (default "
                        + ", ".join(f"{k}={v:g}" for k, v in NOISE_SD.items()) + ")")
    s.add_argument("--seed", default="0", help="random seed (integer >= 0; default %(default)s)")
    s.add_argument("--fidelity", default=REPOSE_FIDELITY, help=f"the repose bench's preset of numerics: paper, fast or tiny (default {REPOSE_FIDELITY})")
    s.add_argument("--workers", default="1", help="runs at once, in processes (default 1)")
    s.add_argument("--out", required=True, metavar="FILE", help="the measurement file to write (CSV)")
    s.add_argument("--json", action="store_true", help="print one JSON object")


def _diagnose_parser(sub):
    """zbgym diagnose."""
    from .effects import EFFECTS
    from .synth import NOISE_SD, REPOSE_FIDELITY

    d = sub.add_parser("diagnose", help="where the sim-to-real gap lies and which unmodelled effect closes it")
    d.add_argument("file", help="a measurement file (docs/measurements.md)")
    d.add_argument("--effects", default="all", help=f"candidate effects, comma-separated, or all ({', '.join(EFFECTS)}; default %(default)s)")
    d.add_argument("--budget", default=None, help="most bench runs allowed (N), or their price in core-seconds "
                   "(900s, 30min, 2h), refused before any run (default: no limit)")
    d.add_argument("--workers", default="1", help="runs at once, in processes (default 1)")
    d.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (tcp://HOST:PORT): run the simulations there")
    d.add_argument("--out", default="diagnosis", metavar="DIR", help="folder of the report and runs (default %(default)s)")
    d.add_argument("--quick", action="store_true", help="coarser grids, fewer seeds and bootstrap draws")
    d.add_argument("--tests", default=None, metavar="LIST",
                   help="tests to diagnose, comma-separated (default: the file's, repose only when named)")
    d.add_argument("--fidelity", default=REPOSE_FIDELITY, help="the repose bench's preset of numerics: "
                   f"paper, fast or tiny (default {REPOSE_FIDELITY})")
    d.add_argument("--design", default="sequential", choices=("sequential", "full"),
                   help="how the repose's piles are spent: sequential (default: candidate by candidate, while they "
                        "can change the verdict) or full (every candidate's at once)")
    d.add_argument("--noise-sd", action="append", metavar="TEST=SD",
                   help="measurement noise s.d. per repeat (default " + ", ".join(f"{k}={v:g}" for k, v in NOISE_SD.items()) + ")")
    d.add_argument("--seed", default="0", help="seed of the bootstrap (integer >= 0; default %(default)s)")
    d.add_argument("--plan", action="store_true",
                   help="simulate nothing: print the bench runs it would make, how many DIR/runs holds, and the "
                        "rest's cost estimated from the cached runs' times")
    d.add_argument("--material", metavar="FILE", help="a material card: the candidates are added to its model (its "
                                                      "parameters and effects) instead of the study's sphere")
    d.add_argument("--granule", metavar="FILE", help="a granule card (.toml or .json, docs/granules.md; `zbgym init` "
                                                     "writes one): the granule instead of the study's sphere")
    d.add_argument("--json", action="store_true", help="print one JSON object")


def _calibrate_parser(sub):
    """zbgym calibrate."""
    from .effects import EFFECTS

    from calibrators import CALIBRATORS

    from .campaign import BUDGET, DEFAULT_CALIBRATOR, REPOSE_BUDGET

    c = sub.add_parser("calibrate", help="calibrate the six contact parameters: report, results.json, material.json")
    c.add_argument("--data", metavar="FILE", help="measurement file (docs/measurements.md); default: the shipped study data")
    c.add_argument("--calibrator", default=DEFAULT_CALIBRATOR, help=f"one of {', '.join(CALIBRATORS)} (default %(default)s)")
    c.add_argument("--evals", dest="budget", default=None, metavar="N",
                   help=f"evaluations of the calibrator per test, each a single-parameter stage (default "
                        f"{BUDGET['full']}; --quick {BUDGET['quick']})")
    c.add_argument("--budget", action=Renamed, new="--evals", why="evaluations per test")
    c.add_argument("--repose-budget", action=Renamed, new="--repose-evals", why="the repose stage's evaluations")
    c.add_argument("--repose-evals", dest="repose_budget", default=None, metavar="FAST,PAPER",
                   help="evaluations of the repose stage at low and high fidelity (default "
                        f"{','.join(map(str, REPOSE_BUDGET['full']))}; --quick {','.join(map(str, REPOSE_BUDGET['quick']))})")
    c.add_argument("--workers", default=None, help="local processes, one engine thread each (default: the cores)")
    c.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (tcp://HOST:PORT): run the evaluations there")
    c.add_argument("--out", default="calibration", metavar="DIR", help="output folder (default %(default)s)")
    c.add_argument("--resume", action="store_true", help="continue the campaign stored in --out")
    c.add_argument("--quick", action="store_true", help="smaller budgets and no paper runs (repose uncorrected)")
    c.add_argument("--seed", default="0", help="campaign seed (integer >= 0; default %(default)s)")
    c.add_argument("--range", action="append", metavar="NAME=LO,HI", help="search range of one parameter")
    c.add_argument("--tests", default="drop,slip,roll,repose", help="stages to run, comma-separated (default %(default)s)")
    c.add_argument("--batch", default=None, help="evaluations proposed at once (default: --workers)")
    c.add_argument("--vtk", metavar="DIR", help="write ParaView frames of a run of each bench at the card into DIR")
    c.add_argument("--vtk-every", metavar="S", help="seconds between ParaView frames, of simulated time (default: "
                   "drop 0.002, slip 0.05, roll 0.01, repose 0.1)")
    c.add_argument("--effect", action="append", metavar="NAME[=S]",
                   help=f"calibrate with an unmodelled effect on ({', '.join(EFFECTS)}): =S fixes its strength in "
                        "[0, 1]; NAME alone estimates it from the calibrated tests, the repose included (the "
                        "diagnosis's estimator); repeatable")
    c.add_argument("--from-diagnosis", metavar="DIR",
                   help="the effect, its strength and interval from a `zbgym diagnose` folder (verdict none: the sphere)")
    c.add_argument("--fit-runs", default=None, metavar="N",
                   help="repose piles at the card's values for its fit, at the repose fidelity (default 4; --quick 0 unless --repose-fidelity fast)")
    c.add_argument("--granule", metavar="FILE", help="a granule card (.toml or .json, docs/granules.md; `zbgym init` "
                                                     "writes one): the granule instead of the study's sphere")
    c.add_argument("--repose-fidelity", default="paper", metavar="FIDELITY",
                   help="what the file's repose was measured at: paper (a real pile: the multi-fidelity stage, "
                        "default) or fast (a file made by `zbgym synth` at the fast numerics: fast piles at its "
                        "conditions only, and the fit's piles too)")
    c.add_argument("--plan", action="store_true",
                   help="simulate nothing: print the runs the calibration would make and their cost, priced by "
                        "the runs DIR's store holds or by the shipped table of measured run times")
    c.add_argument("--strict", action="store_true", help="exit 3 when any test is not met at the card's values")
    c.add_argument("--json", action="store_true", help="print one JSON object")


def _export_parser(sub):
    """zbgym export."""

    r = sub.add_parser("run", help="run a scene: a machine part (STL meshes) with the granule in it (docs/scenes.md)")
    r.add_argument("scene", help="a scene file (TOML, format zbgym-scene/1)")
    r.add_argument("--out", metavar="DIR", help="write samples.csv, summary.json and samples.png here "
                                                "(default: the scene file's name beside it)")
    r.add_argument("--vtk", metavar="DIR", help="write ParaView frames of the run into DIR (scene.pvd, scene_walls.pvd)")
    r.add_argument("--vtk-every", metavar="S", help="seconds between ParaView frames, of simulated time (default: the "
                   "scene's sample interval)")
    r.add_argument("--duration", metavar="S", help="run this long after settling instead of the file's duration_s")
    r.add_argument("--seed", help="the fill's seed instead of the file's")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    e = sub.add_parser("export", help="write a material card for another engine")
    e.add_argument("engine", help="lammps")
    e.add_argument("material", help="a material card (material.json)")
    e.add_argument("--out", metavar="FILE|DIR", help="write to FILE instead of standard output (with --bench: "
                                                     "the folder of the deck, required)")
    e.add_argument("--bench", help="write a complete, runnable LAMMPS input of this bench with the card's model "
                                   "(drop, roll, slip, or repose for a sphere card); it prints `zbgym-observable NAME VALUE`")
    e.add_argument("--condition", action="append", metavar="NAME=VALUE", help="with --bench: a condition of the bench")
    e.add_argument("--seed", default="0", help="with --bench: the repeat whose granule is drawn (a shape's "
                                               "orientation, a size), as `zbgym bench --seed` (default 0)")
    e.add_argument("--json", action="store_true", help="with --bench: print one JSON object")


def _whole(text, what, low, high=None):
    try:
        v = int(text)
        if v < low or (high is not None and v > high):
            raise ValueError
    except ValueError:
        span = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise UsageError(f"{what} must be a whole number {span}, got {text!r}") from None
    return v


def _synth_effects(items: list[str]) -> dict[str, float]:
    if items == ["none"]:
        return {}
    if "none" in items:
        raise UsageError("--effect none cannot be combined with other effects")
    return _numbers(_pairs([i if "=" in i else f"{i}=1" for i in items], "--effect"), "--effect")


def cmd_synth(a) -> int:
    from pathlib import Path

    from . import effects as fx
    from .measurements import MeasurementError, read_conditions, write_measurements
    from .synth import synthesize

    if not a.effect and not a.material:
        raise UsageError("synth needs the model: --effect NAME[=S] (or none) and/or --material FILE")
    effects = _synth_effects(a.effect) if a.effect else {}
    parameters = _numbers(_pairs(a.set, "--set"), "--set")
    material = _card(a.material) if a.material else None
    granule = _granule(a.granule) if a.granule else None
    if granule is not None and material is not None:
        raise UsageError("--granule and --material exclude each other: the card holds its granule")
    tests = [t.strip() for t in a.tests.split(",") if t.strip()]
    repeats = _whole(a.repeats, "--repeats", 1, 100)
    seed = _whole(a.seed, "--seed", 0)
    workers = _whole(a.workers, "--workers", 1, 64)
    noise = _numbers(_pairs(a.noise_sd, "--noise-sd"), "--noise-sd")
    out = Path(a.out)
    if not out.expanduser().resolve().parent.is_dir():
        raise UsageError(f"--out {a.out}: folder {out.resolve().parent} does not exist")
    conditions = None
    if a.conditions:
        try:
            with open(a.conditions, newline="", encoding="utf-8-sig") as fh:
                conditions = read_conditions(fh, a.conditions)
        except OSError as err:
            raise UsageError(f"--conditions {a.conditions}: {err.strerror}") from None
        except MeasurementError as err:
            raise UsageError(str(err)) from None
    try:
        fx.resolve(effects)  # names and ranges before anything runs
        table = synthesize(effects, tests, conditions, repeats, noise, seed, parameters=parameters,
                           fidelity=a.fidelity, workers=workers, progress=None, material=material, granule=granule)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    write_measurements(table, out)
    if a.json:
        counts = table.groupby("test").size().to_dict()
        print(json.dumps({"out": str(out), "rows": len(table), "rows_per_test": counts,
                          "repeats": repeats, "seed": seed}))
    else:
        print(f"wrote {len(table)} measurements ({', '.join(f'{k}: {v}' for k, v in table.groupby('test').size().items())}) to {out}")
    return 0


def cmd_bench(a) -> int:
    from .benches import BENCHES

    if a.bench not in BENCHES:
        raise UsageError(f"unknown bench {a.bench!r}; choose one of: {', '.join(BENCHES)}")
    module = BENCHES[a.bench]
    try:
        seed = int(a.seed)
        if seed < 0:
            raise ValueError
    except ValueError:
        raise UsageError(f"--seed must be an integer >= 0, got {a.seed!r}") from None
    params = _numbers(_pairs(a.set, "--set"), "--set")
    conds = _numbers(_pairs(a.condition, "--condition"), "--condition")
    extra = {"effects": _numbers(_pairs(a.effect, "--effect"), "--effect")}
    if a.material:
        extra["material"] = _card(a.material)
    if a.granule:
        if a.material:
            raise UsageError("--granule and --material exclude each other: the card holds its granule")
        extra["granule"] = _granule(a.granule)
    if a.fidelity is not None:
        if a.bench != "repose":
            raise UsageError("--fidelity applies to the repose bench only")
        extra["fidelity"] = a.fidelity
    if a.bench == "repose":
        extra["progress"] = sys.stderr.isatty()
    if a.png:
        _check_writable(a.png)
    every = _vtk_every(a)
    try:
        if a.vtk:
            from .vtk import BENCH_EVERY, record

            with record(a.vtk, every=every or BENCH_EVERY[a.bench], name=a.bench) as rec:
                result = module.run(params, conds, seed=seed, **extra)
            print(f"wrote {len(rec.frames)} frames: {rec.folder / (a.bench + '.pvd')}", file=sys.stderr)
        else:
            result = module.run(params, conds, seed=seed, **extra)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if a.png:
        from .benches.pictures import save_png

        save_png(result, a.png)
    if a.json:
        out = result.to_dict()
        out["effects"] = extra["effects"]
        print(json.dumps(out))
    else:
        shown = ", ".join(f"{k}={v:g}" for k, v in result.parameters.items())
        cond = ", ".join(f"{k}={v:g}" for k, v in result.conditions.items())
        print(f"{result.observable} = {result.value:.4f}")
        print(f"  parameters: {shown}")
        print(f"  conditions: {cond}; seed {result.seed}")
    return 0


def _vtk_every(a) -> float | None:
    """--vtk-every S: a positive number of seconds, given only with --vtk."""
    if a.vtk_every is None:
        return None
    if a.vtk is None:
        raise UsageError("--vtk-every needs --vtk DIR")
    try:
        every = float(a.vtk_every)
    except ValueError:
        every = math.nan
    if not (math.isfinite(every) and every > 0):
        raise UsageError(f"--vtk-every must be a positive number of seconds, got {a.vtk_every!r}")
    return every


def _card(path):
    """The material card at `path` (bad input: a UsageError); it warns here, once, naming the
    tests it does not fit."""
    from .material import MaterialError, load_material

    try:
        return load_material(path)
    except MaterialError as err:
        raise UsageError(str(err)) from None


def cmd_init(a) -> int:
    from .granule_card import init_folder

    try:
        written = init_folder(a.folder)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if a.json:
        print(json.dumps({"written": [str(p) for p in written]}))
    else:
        print(f"wrote {written[0]} (your granule) and {written[1]} (fill in the value column); then:\n"
              f"  zbgym calibrate --data {written[1]} --granule {written[0]} --out calib")
    return 0


def _granule(path):
    """The granule card at `path` as its fields (bad input: a UsageError)."""
    from .granule_card import GranuleCardError, card_fields, shape_report

    try:
        fields = card_fields(path)
        r = shape_report(path)  # the fill is cached: no second fill
        if r is not None and "triangles" in r:  # a scan: how well the spheres stand for it
            print(f"zbgym: note: {path}: {r['spheres']} spheres fill the mesh of {r['triangles']} triangles; "
                  f"volume {r['volume_error']:+.1%}, principal inertia within {r['inertia_error']:.1%} per unit mass "
                  "(docs/granules.md)", file=sys.stderr)
        return fields
    except GranuleCardError as err:
        raise UsageError(str(err)) from None


def _check_writable(path):
    """Fail before a long run, not after it, when the picture cannot be written."""
    from pathlib import Path

    folder = Path(path).expanduser().resolve().parent
    if not folder.is_dir():
        raise UsageError(f"--png {path}: folder {folder} does not exist")
    if not str(path).lower().endswith(".png"):
        raise UsageError(f"--png {path}: the file name must end in .png")


def cmd_diagnose(a) -> int:
    from .diagnosis import diagnose
    from .measurements import MeasurementError, load_measurements

    try:
        table = load_measurements(a.file)
    except MeasurementError as err:
        raise UsageError(str(err)) from None
    effects = None if a.effects == "all" else [e.strip() for e in a.effects.split(",") if e.strip()]
    budget, core_budget = _diagnosis_budget(a.budget)
    workers = _whole(a.workers, "--workers", 1, 64)
    seed = _whole(a.seed, "--seed", 0)
    noise = _numbers(_pairs(a.noise_sd, "--noise-sd"), "--noise-sd")
    tests = None if a.tests is None else [t.strip() for t in a.tests.split(",") if t.strip()]
    material = _card(a.material) if a.material else None
    granule = _granule(a.granule) if a.granule else None
    if granule is not None and material is not None:
        raise UsageError("--granule and --material exclude each other: the card holds its granule")
    if a.plan:
        return _diagnosis_plan(a, table, effects, tests, budget, workers, material, noise, granule, core_budget)
    try:
        result = diagnose(table, effects=effects, quick=a.quick, workers=workers, out_dir=a.out, noise_sd=noise,
                          budget=budget, seed=seed, progress=None, name=a.file, tests=tests, fidelity=a.fidelity,
                          scheduler=a.scheduler, material=material, granule=granule, core_budget=core_budget,
                          design=a.design)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if a.json:
        keys = ("verdict", "ranking", "located", "gap_before", "gap_after", "ties", "threshold", "tests",
                "skipped_tests", "notes", "seconds", "runs", "design", "rounds", "settled", "runs_design",
                "runs_full_design", "runs_refinement")
        print(json.dumps({k: result[k] for k in keys} | {"report": f"{a.out}/report.md"}))
    else:
        top = result["ranking"][0]
        strength = "" if top["strength"] is None else f", strength {top['strength']:.2f}"
        print(f"verdict: {result['verdict']} (threshold {result['threshold']:.2f}; best {top['effect']} "
              f"statistic {'at most ' if top.get('statistic_is_bound') else ''}{top['statistic']:.1f}{strength})")
        if result["design"] == "sequential":
            simulated = result["rounds"][-1]["simulated"]
            print(f"repose piles: the sphere's{', ' + ', '.join(simulated) if simulated else ''} "
                  f"({result['runs_design']} of the full design's {result['runs_full_design']} runs"
                  f"{'' if result['settled'] else '; not settled, see the notes'})")
        b, w = result["gap_before"], result["gap_after"]
        print(f"gap (root mean deviance per condition): {b['deviance_gap']:.2f} before, {w['deviance_gap']:.2f} after")
        print(f"report: {a.out}/report.md ({result['seconds']:.0f} s, {result['runs']} bench runs)")
    return 0


_DURATION = {"s": 1.0, "min": 60.0, "h": 3600.0}


def _diagnosis_budget(text):
    """--budget N (bench runs) or a price in core-seconds (900s, 30min, 2h): (runs, core-seconds)."""
    if text is None:
        return None, None
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*(s|min|h)\s*", str(text))
    runs = int(text) if re.fullmatch(r"\s*[0-9]+\s*", str(text)) else 0
    value = float(m.group(1)) * _DURATION[m.group(2)] if m else 0.0
    if runs < 1 and not value > 0:
        raise UsageError(f"--budget must be a whole number of bench runs >= 1 or a price > 0 in core-seconds "
                         f"(900s, 30min, 2h), got {text!r}")
    return (runs, None) if runs else (None, value)


def _diagnosis_plan(a, table, effects, tests, budget, workers, material=None, noise=None, granule=None,
                    core_budget=None) -> int:
    """--plan: the runs and their price, the input judged exactly as the run judges it."""
    from pathlib import Path

    from .diagnosis import plan_diagnosis

    cache = Path(a.out) / "runs"
    try:
        p = plan_diagnosis(table, effects=effects, quick=a.quick, tests=tests, fidelity=a.fidelity, budget=budget,
                           cache_dir=cache if cache.is_dir() else None, workers=workers, material=material,
                           noise_sd=noise, granule=granule, core_budget=core_budget, design=a.design)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    costs = p.pop("costs")
    if a.json:
        rows = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
                for r in costs.to_dict("records")]  # unpriced: null, not NaN (not JSON)
        print(json.dumps(p | {"cache": str(cache), "per_effect": rows}, default=float))
        return 0
    print(f"tests {', '.join(p['tests'])}; candidates {', '.join(p['effects'])}; "
          f"{'quick' if p['quick'] else 'full'} grids; runs cached in {cache}")
    print(costs.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    priced = p["to_run"] - p["unpriced_runs"]
    by = (f"{priced - p['priced_by_table']} by cached runs, {p['priced_by_table']} by the shipped table of run times"
          if p["priced_by_table"] else "by cached runs")
    cost = (f"the {priced} priced ({by}) about {p['estimated_core_seconds']:.0f} core-s, at least "
            f"{p['estimated_seconds_at_least']:.0f} s on {workers} worker(s)" if priced else "")
    if p["unpriced_runs"]:
        cost += ("; " if cost else "") + (f"{p['unpriced_runs']} not priced (no cached run of their test and "
                                          f"effect in {cache})")
    print(f"{p['runs']} bench runs, {p['cached']} cached ({p['spent_core_seconds']:.0f} core-s when made), "
          f"{p['to_run']} to run" + (f": {cost}" if p["to_run"] else "")
          + "; a winner's strength refinement comes on top")
    if "first_round" in p:
        f = p["first_round"]
        print(f"sequential design: its first round (rows 'first round') {f['to_run']} runs to make, about "
              f"{f['estimated_core_seconds']:.0f} core-s; the rows 'if needed' only where their candidate can change "
              f"the verdict; at worst the {p['to_run']} above")
        from .diagnosis.stats import LEVEL

        e = p["expected"]
        per = ", ".join(f"{k} {v:.0f}" for k, v in sorted(e["if_effect_core_seconds"].items(), key=lambda kv: kv[1]))
        print(f"expected: a file of no effect about {e['if_none_core_seconds']:.0f} core-s (the first round and "
              f"{1 - LEVEL:.0%} of the dearest candidate's piles: a sphere file opens one that often); a file that "
              f"shows one effect about (core-s) {per}")
    return 0


def cmd_calibrate(a) -> int:
    import os

    from .campaign import calibrate
    from .measurements import MeasurementError

    workers = (os.cpu_count() or 1) if a.workers is None else _whole(a.workers, "--workers", 1, 256)
    budget = None if a.budget is None else _whole(a.budget, "--evals", 1)
    vtk_every = _vtk_every(a)
    batch = None if a.batch is None else _whole(a.batch, "--batch", 1, 256)
    seed = _whole(a.seed, "--seed", 0)
    repose_budget = None
    if a.repose_budget is not None:
        parts = a.repose_budget.split(",")
        if len(parts) != 2:
            raise UsageError(f"--repose-evals expects FAST,PAPER (two whole numbers), got {a.repose_budget!r}")
        repose_budget = (_whole(parts[0], "--repose-evals FAST", 1), _whole(parts[1], "--repose-evals PAPER", 0))
    ranges = {}
    for name, value in _pairs(a.range, "--range").items():
        try:
            lo, hi = (float(v) for v in value.split(","))
        except ValueError:
            raise UsageError(f"--range {name}={value!r}: expected LO,HI, e.g. mu_r_pw=0.02,0.2") from None
        ranges[name] = (lo, hi)
    tests = tuple(t.strip() for t in a.tests.split(",") if t.strip())
    fit_runs = None if a.fit_runs is None else _whole(a.fit_runs, "--fit-runs", 0, 64)
    effects, intervals, origin, estimate = _calibration_effects(a)
    granule = _granule(a.granule) if a.granule else None
    command = "zbgym " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("zbgym") else None
    try:
        from .campaign import check
        from .campaign.campaign import _data

        # every option judged before any run, the strength's own diagnosis included
        check(a.data, a.calibrator, budget, repose_budget, workers, batch, a.quick, seed, ranges, tests,
              {**effects, **{n: 0.5 for n in estimate}}, None, fit_runs, a.repose_fidelity, granule)
        if a.plan:
            return _calibration_plan(a, budget, repose_budget, workers, batch, seed, ranges, tests,
                                     {**effects, **{n: 0.5 for n in estimate}}, intervals, fit_runs, granule, estimate)
        if estimate:
            from .campaign.effect import estimate_strength

            table, label, _ = _data(a.data)
            for name in estimate:
                fx, iv, why = estimate_strength(table, name, a.out, workers, a.quick, seed, label, granule,
                                                tests, a.repose_fidelity)
                effects, intervals = {**effects, **fx}, {**intervals, **iv}
                origin = "; ".join(filter(None, [origin, f"{name}: {why}"]))
                print(f"{name}: strength {fx[name]:.3g} (interval {iv[name][0]:.3g}-{iv[name][1]:.3g}), {why}",
                      file=sys.stderr)
        res = calibrate(a.data, a.calibrator, budget, repose_budget, workers, a.scheduler, a.out, a.resume,
                        a.quick, seed, ranges, batch, tests, progress=None, command=command,
                        vtk=None if a.vtk is None else (a.vtk, vtk_every),
                        effects=effects, effect_intervals=intervals, fit_runs=fit_runs, origin=origin,
                        repose_fidelity=a.repose_fidelity, granule=granule)
    except MeasurementError as err:
        raise UsageError(str(err)) from None
    except ValueError as err:
        raise UsageError(str(err)) from None
    from .campaign.fit import summary_lines

    if a.json:
        keys = ("parameters", "uncertainty", "interval95", "effects", "study", "calibrated", "tests", "fit", "all_tests_met",
                "evaluations", "seconds", "workers", "material", "report")
        print(json.dumps({k: res[k] for k in keys}, default=str))
    else:
        print("parameters: " + ", ".join(f"{k}={v:.4g}" for k, v in res["parameters"].items()))
        if res["effects"]:
            print("effects: " + ", ".join(f"{k} {v['strength']:.3g}" for k, v in res["effects"].items()))
        print(f"report: {res['report']}; material card: {res['material']} ({res['seconds']:.0f} s)")
        for line in summary_lines(res["fit"]):  # last: what fits and what does not
            print(line)
    if a.strict and not res["all_tests_met"]:
        print(f"zbgym: --strict: not met at the card's values: {', '.join(res['fit']['not_met'])}", file=sys.stderr)
        return 3
    return 0


def _strength_plan(a, name: str, tests, workers, granule) -> dict:
    """The price of --effect NAME's strength estimate (zbgym.campaign.effect): the diagnosis's
    plan with NAME alone, the full design, over the calibrated tests, its runs cached under
    --out as estimate_strength keeps them."""
    from .campaign.campaign import _data
    from .campaign.effect import STRENGTH_FOLDER, strength_tests
    from .diagnosis import plan_diagnosis

    table = _data(a.data)[0]
    used = strength_tests(table, tests, a.quick, a.repose_fidelity)
    p = plan_diagnosis(table, effects=[name], quick=a.quick, tests=used, fidelity=a.repose_fidelity,
                       cache_dir=Path(a.out) / STRENGTH_FOLDER / "runs", workers=workers, granule=granule,
                       design="full")
    return {"effect": name, "tests": used, **{k: p[k] for k in ("runs", "to_run", "estimated_core_seconds",
                                                                 "unpriced_runs")}}


def _calibration_plan(a, budget, repose_budget, workers, batch, seed, ranges, tests, effects, intervals,
                      fit_runs, granule, estimate) -> int:
    """calibrate --plan: the campaign's runs and their price (zbgym.campaign.plan), and the
    strength estimates' diagnoses before it."""
    from .campaign.plan import plan_calibration

    p = plan_calibration(a.data, workers, a.out, calibrator=a.calibrator, budget=budget,
                         repose_budget=repose_budget, batch=batch, quick=a.quick, seed=seed, ranges=ranges,
                         tests=tests, effects=effects, effect_intervals=intervals, fit_runs=fit_runs,
                         repose_fidelity=a.repose_fidelity, granule=granule)
    estimates = [_strength_plan(a, name, tests, workers, granule) for name in estimate]
    note = "".join(f"; the strength of {e['effect']} is estimated first by a diagnosis of the {', '.join(e['tests'])} "
                   f"rows: {e['to_run']} runs to make, about {e['estimated_core_seconds']:.0f} core-s more"
                   for e in estimates)
    if a.json:
        print(json.dumps({**p, "strength_estimates": estimates, "note": note.lstrip("; ")}))
        return 0
    print(f"calibration of {p['data']}: {p['runs']} runs")
    for r in p["rows"]:
        print(f"  {r['part']:<42} {r['runs']:>6} runs x {r['seconds_per_run']:.3g} s ({r['priced_by']}) = "
              f"{r['core_seconds']:.0f} core-s{' (worst case only)' if r['worst_case_only'] else ''}")
    print(f"about {p['core_seconds']:.0f} core-s, at least {p['seconds_at_least']:.0f} s on {workers} worker(s)"
          f"{note}; at worst (every stage's check missing) {p['worst_case_core_seconds']:.0f} core-s; "
          "retries of failed runs come on top")
    return 0


def _calibration_effects(a) -> tuple[dict, dict, str | None, list]:
    """(fixed effects, intervals, origin, effects whose strength is to be estimated) of
    calibrate's --effect and --from-diagnosis, judged before any run."""
    from .effects import EFFECTS, resolve

    if a.effect and a.from_diagnosis:
        raise UsageError("--effect and --from-diagnosis exclude each other: the diagnosis names the effect")
    if a.from_diagnosis:
        from .campaign.effect import from_diagnosis

        try:
            return (*from_diagnosis(a.from_diagnosis), [])
        except ValueError as err:
            raise UsageError(str(err)) from None
    fixed, estimate = {}, []
    for item in a.effect or []:
        if "=" in item:
            fixed.update(_numbers(_pairs([item], "--effect"), "--effect"))
        elif item.strip() in EFFECTS:
            if item.strip() in estimate:
                raise UsageError(f"--effect {item} given twice")
            estimate.append(item.strip())
        else:
            raise UsageError(f"--effect {item!r}: unknown effect; effects: {', '.join(EFFECTS)} (NAME, or NAME=S "
                             "with S in [0, 1])")
    try:
        fixed = resolve(fixed)
    except ValueError as err:
        raise UsageError(f"--effect: {err}") from None
    clash = set(fixed) & set(estimate)
    if clash:
        raise UsageError(f"--effect {', '.join(sorted(clash))} given both with and without a strength")
    if len(estimate) > 1:
        raise UsageError(f"--effect: one strength at a time can be estimated (got {', '.join(estimate)}); "
                         "fix the others with NAME=S")
    return fixed, {}, None, estimate


def cmd_export(a) -> int:
    from .material import MaterialError, load_material
    from .export import lammps_lines

    if a.engine != "lammps":
        raise UsageError(f"unknown engine {a.engine!r}; choose: lammps")
    if a.bench is not None:
        return _export_deck(a)
    if a.condition:
        raise UsageError("--condition applies with --bench only")
    try:
        text = lammps_lines(load_material(a.material))
    except MaterialError as err:
        raise UsageError(str(err)) from None
    if a.out:
        try:
            with open(a.out, "w", encoding="utf-8") as fh:
                fh.write(text)
        except OSError as err:
            raise UsageError(f"--out {a.out}: {err.strerror}") from None
    else:
        print(text, end="")
    return 0


def _export_deck(a) -> int:
    from pathlib import Path

    from .decks import BENCHES, bench_deck
    from .material import MaterialError

    if a.bench not in BENCHES:
        raise UsageError(f"--bench {a.bench!r}: decks are written for {', '.join(BENCHES)}")
    if not a.out:
        raise UsageError("--bench needs --out DIR, the folder the deck is written to")
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {a.out}: exists and is not a folder")
    if not out.expanduser().resolve().parent.is_dir():
        raise UsageError(f"--out {a.out}: its parent folder does not exist")
    seed = _whole(a.seed, "--seed", 0)
    conds = _numbers(_pairs(a.condition, "--condition"), "--condition")
    card = _card(a.material)
    try:
        deck = bench_deck(card, a.bench, conds, seed)
    except (MaterialError, ValueError) as err:
        raise UsageError(str(err)) from None
    files = deck.write(out)
    if a.json:
        print(json.dumps({"bench": deck.bench, "observable": deck.observable, "files": [str(f) for f in files],
                          "not_exact": deck.notes, "run": f"cd {out} && lmp -in in.deck"}))
    else:
        print(f"wrote {', '.join(str(f) for f in files)}; run: cd {out} && lmp -in in.deck "
              f"(prints zbgym-observable {deck.observable} VALUE)")
        for note in deck.notes:
            print(f"not exact in LAMMPS: {note}")
    return 0


def cmd_run(a) -> int:
    from .scene import SceneError, load_scene

    try:
        scene = load_scene(a.scene)
        if a.duration is not None:
            try:
                scene.duration = float(a.duration)
                if not (scene.duration > 0 and math.isfinite(scene.duration)):
                    raise ValueError
            except ValueError:
                raise UsageError(f"--duration must be a positive number of seconds, got {a.duration!r}") from None
        if a.seed is not None:
            scene.seed = _whole(a.seed, "--seed", 0, 2**31 - 1)
        vtk_every = _vtk_every(a)
        try:
            scene.build()  # every refusal (a fill that does not fit, a mesh outside the domain) before the run
        except ValueError as exc:
            raise SceneError(f"{a.scene}: {exc}") from None
    except (SceneError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    out = Path(a.out) if a.out else Path(a.scene).with_suffix("")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    result = scene.run(progress=sys.stderr.isatty(), vtk_dir=a.vtk, vtk_every=vtk_every)
    result.samples.to_csv(out / "samples.csv", index=False)
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n", encoding="utf-8")
    from .scene.pictures import samples_figure

    samples_figure(result.samples, out / "samples.png")
    if a.json:
        print(json.dumps(result.summary))
    else:
        s = result.summary
        print(f"{s['granules_at_start']} granules, {s['simulated_s']:.3f} s simulated; {s['removed_granules']} left "
              f"through the outlets ({s['removed_kg'] * 1e3:.1f} g)")
        for name, v in s.items():
            if isinstance(v, dict) and "steady_rate_kg_s" in v:
                print(f"{name}: {v['passed_kg'] * 1e3:.1f} g through, steady rate {v['steady_rate_kg_s'] * 1e3:.2f} "
                      f"+- {v['steady_rate_sd_kg_s'] * 1e3:.2f} g/s")
            elif isinstance(v, dict) and "mean_power_w" in v:
                print(f"{name}: mean power {v['mean_power_w']:.4g} W, mean torque {v['mean_torque_nm']} N m")
        print(f"samples: {out / 'samples.csv'}, {out / 'samples.png'}; summary: {out / 'summary.json'}")
    return 0


def main(argv=None) -> int:
    try:
        return _main(argv)
    except BrokenPipeError:
        # the reader left (`zbgym ... --json | head`): end quietly, and keep Python's own
        # flush at exit from raising again on the closed stdout
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


def _main(argv) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] == ["compete"]:  # its own options (zbgym/compete.py)
        from .compete import main as compete

        return compete(args[1:])
    parser = build_parser()
    if argv is None:  # run as the command, not called: a `kill` stops the worker processes too
        from .pool import exit_on_sigterm

        exit_on_sigterm()
    import warnings

    with warnings.catch_warnings():  # each call shows its own warnings, as one line each
        warnings.simplefilter("default")
        warnings.showwarning = _one_line_warning
        return _dispatch(parser, args)


def _resume_hint(args: list) -> str:
    """How to continue the interrupted command from what it stored."""
    command = " ".join(["zbgym", *args])
    if args[:1] == ["calibrate"]:
        return f"the finished evaluations are stored; continue with: {command}" + ("" if "--resume" in args else " --resume")
    if args[:1] == ["diagnose"]:
        return f"the finished runs are kept in its folder's runs/; run the same command again to continue: {command}"
    if args[:1] == ["synth"]:
        return "nothing was written; run it again"
    return "nothing was kept"


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """A warning on the command line is one line on stderr, named as the command's."""
    print(f"zbgym: warning: {message}", file=sys.stderr)


def _dispatch(parser, args) -> int:
    try:
        a = parser.parse_args(args)
        if a.command is None:  # `zbgym` alone: what it can do
            parser.print_help()
            return 0
        return {"bench": cmd_bench, "synth": cmd_synth, "diagnose": cmd_diagnose, "calibrate": cmd_calibrate,
                "export": cmd_export, "init": cmd_init, "run": cmd_run}[a.command](a)
    except UsageError as exc:
        print(f"zbgym: error: {exc}", file=sys.stderr)
        return 2
    except (SimulationError, RuntimeError) as exc:
        print(f"zbgym: simulation failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # Ctrl-C: what finished is stored (calibrate's campaign.sqlite, diagnose's runs);
        # say how to go on from it instead of a traceback.
        print(f"zbgym: interrupted; {_resume_hint(args)}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
