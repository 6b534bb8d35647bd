"""Where a calibration's unmodelled effects and their strengths come from.

- `--effect NAME=S`: the strength is the user's, fixed (no interval).
- `--from-diagnosis DIR`: the verdict of `zbgym diagnose` in DIR (its diagnosis.json) with its
  strength and the strength's interval; a verdict of `none` is the sphere.
- `--effect NAME` alone: the strength is calibrated by the diagnosis's own estimator with
  NAME as its only candidate: the profile likelihood over the strength, each test's contact
  parameter refitted at every strength, summed over every test the calibration fits that the
  file holds (zbgym.diagnosis), the repose included: one strength serves all four tests, so
  all four inform it. The repose's piles are made at the calibration's repose fidelity (the
  numerics the file's repose was measured at), and the candidate's piles are made whatever its
  cheap tests say (the full design: a strength needs them, a verdict may not). With `--quick`
  at paper fidelity the repose is left out of the estimate, as `--quick` makes no paper pile
  anywhere. Its runs are kept in DIR/strength_diagnosis, so `--resume` reads them back and finds the same strength.

The strength then enters every stage as fixed; its interval enters the uncertainties
(zbgym.campaign.campaign._interval_ends).
"""
from __future__ import annotations

import json
from pathlib import Path

from ..effects import EFFECTS
from ..synth import REPOSE_FIDELITY

STRENGTH_FOLDER = "strength_diagnosis"


def from_diagnosis(folder) -> tuple[dict, dict, str]:
    """(effects, intervals, origin) of the diagnosis in `folder`. Raises ValueError."""
    path = Path(folder) / "diagnosis.json"
    if not Path(folder).is_dir():
        raise ValueError(f"--from-diagnosis {folder}: not a folder")
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except OSError:
        raise ValueError(f"--from-diagnosis {folder}: no diagnosis.json (the folder of `zbgym diagnose --out`)") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"--from-diagnosis {folder}: diagnosis.json is not JSON ({err.msg})") from None
    verdict = d.get("verdict")
    if verdict == "none":
        return {}, {}, f"{folder} (verdict none: the sphere)"
    if verdict not in EFFECTS:
        raise ValueError(f"--from-diagnosis {folder}: verdict {verdict!r} is not an effect; effects: "
                         f"{', '.join(EFFECTS)} or none")
    entry = next((r for r in d.get("ranking", []) if r.get("effect") == verdict), None)
    if entry is None or entry.get("strength") is None:
        raise ValueError(f"--from-diagnosis {folder}: the verdict {verdict} has no strength in its ranking")
    s = float(entry["strength"])
    iv = entry.get("strength_interval")
    intervals = {verdict: (min(float(iv[0]), s), max(float(iv[1]), s))} if iv else {}
    return {verdict: s}, intervals, f"{folder} (verdict {verdict}, strength {s:.3g})"


def estimate_strength(table, name: str, out, workers: int = 1, quick: bool = False, seed: int = 0,
                      label: str = "the measurements", granule=None, tests=None,
                      fidelity: str = REPOSE_FIDELITY) -> tuple[dict, dict, str]:
    """(effects, intervals, origin) with the strength of `name` estimated by the diagnosis with
    it as the only candidate, over `tests` (default: the four) that the file holds; `fidelity`:
    the repose's numerics."""
    from ..diagnosis import diagnose

    if name not in EFFECTS:
        raise ValueError(f"--effect {name}: unknown effect; effects: {', '.join(EFFECTS)}")
    tests = strength_tests(table, tests, quick, fidelity)
    if not tests:
        raise ValueError(f"--effect {name} without a strength: the strength is estimated from the calibrated tests "
                         "the file holds, and it holds none of them; give it as --effect NAME=S")
    folder = Path(out) / STRENGTH_FOLDER
    folder.parent.mkdir(parents=True, exist_ok=True)
    res = diagnose(table, effects=[name], quick=quick, workers=workers, out_dir=folder, seed=seed, progress=None,
                   name=label, tests=tests, granule=granule, fidelity=fidelity, design="full")
    entry = res["ranking"][0]
    s = float(entry["strength"])
    iv = entry["strength_interval"]
    stat = entry["statistic"]
    left = " (the repose left out: --quick makes no paper pile)" if quick and "repose" in set(table["test"]) \
        and "repose" not in tests and fidelity == "paper" else ""
    origin = (f"strength estimated from {', '.join(tests)}{left} ({folder}: statistic {stat:.1f} against the sphere, "
              f"threshold {res['threshold']:.2f})")
    if s <= 0.0:
        raise ValueError(f"--effect {name}: the data put its strength at 0 (the sphere fits as well); "
                         "calibrate without it, or fix a strength with --effect NAME=S")
    return {name: s}, {name: (min(float(iv[0]), s), max(float(iv[1]), s))}, origin


def strength_tests(table, tests=None, quick: bool = False, fidelity: str = REPOSE_FIDELITY) -> list[str]:
    """The tests a strength is estimated from: those of `tests` (default the four) that the
    file holds, in the diagnosis's order; not the repose with `quick` at paper numerics."""
    from ..diagnosis import DEFAULT_TESTS

    wanted = set(tests or (*DEFAULT_TESTS, "repose")) - ({"repose"} if quick and fidelity == "paper" else set())
    held = set(table["test"])
    return [t for t in (*DEFAULT_TESTS, "repose") if t in wanted and t in held]
