"""The `zbgym` command.

    zbgym bench drop|slip|roll|repose --set NAME=VALUE ... [--condition NAME=VALUE ...]
          [--effect NAME=S | PARAMETER=VALUE ...] [--fidelity paper|fast|tiny] [--seed N]
          [--json] [--png FILE]

Exit codes: 0 success; 2 bad input (one line naming the problem and the accepted range);
1 a simulation that failed (the message says why).
"""
from __future__ import annotations

import argparse
import json
import sys

from .dem import SimulationError
from .study import PARAMETER_NAMES


class UsageError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(message)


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
    from .benches import BENCHES

    p = _Parser(prog="zbgym", description="DEM calibration of Sichuan pepper granules")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    b = sub.add_parser("bench", help="run one bench test and print its observable")
    b.add_argument("bench", help=f"one of: {', '.join(BENCHES)}")
    b.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help=f"contact parameter ({', '.join(PARAMETER_NAMES)})")
    b.add_argument("--condition", action="append", metavar="NAME=VALUE", help="condition variable of the bench")
    from .effects import EFFECTS

    b.add_argument("--effect", action="append", metavar="NAME=S",
                   help=f"switch on an unmodelled effect at strength S in [0, 1] ({', '.join(EFFECTS)}), "
                        "or set its physical parameter by name (e.g. drag_coefficient=4.7)")
    b.add_argument("--seed", default="0", help="random seed (integer >= 0)")
    b.add_argument("--fidelity", default=None, help="repose only: paper (default), fast or tiny")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--png", metavar="FILE", help="write the bench's picture (repose: side view with fitted lines)")
    return p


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
    if a.fidelity is not None:
        if a.bench != "repose":
            raise UsageError("--fidelity applies to the repose bench only")
        extra["fidelity"] = a.fidelity
    if a.bench == "repose":
        extra["progress"] = sys.stderr.isatty()
    if a.png:
        _check_writable(a.png)
    try:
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


def _check_writable(path):
    """Fail before a long run, not after it, when the picture cannot be written."""
    from pathlib import Path

    folder = Path(path).expanduser().resolve().parent
    if not folder.is_dir():
        raise UsageError(f"--png {path}: folder {folder} does not exist")
    if not str(path).lower().endswith(".png"):
        raise UsageError(f"--png {path}: the file name must end in .png")


def main(argv=None) -> int:
    parser = build_parser()
    try:
        a = parser.parse_args(argv)
        if a.command is None:
            parser.print_help()
            return 2
        return cmd_bench(a)
    except UsageError as exc:
        print(f"zbgym: error: {exc}", file=sys.stderr)
        return 2
    except (SimulationError, RuntimeError) as exc:
        print(f"zbgym: simulation failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
