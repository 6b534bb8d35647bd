"""The stages of a calibration and their targets, from a measurement file.

As in the study: drop -> e_pw, slip -> mu_s_pw, roll -> mu_r_pw, then repose -> e_pp,
mu_s_pp, mu_r_pp, each stage with the values calibrated before it fixed. A stage's target is
the mean of its test's measurements, pooled over repeats and summary rows
(zbgym.diagnosis.stats.pool), with its standard error where the file gives a spread.
A calibration uses one condition set per test (the bench's environment has one target);
a file with several is for `zbgym diagnose`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..benches import BENCHES
from ..diagnosis.stats import pool
from ..study import STUDY_SWEEP_RANGES, validate_parameter

ORDER = ("drop", "slip", "roll", "repose")
ENV_IDS = {"drop": "zbgym/Drop-v0", "slip": "zbgym/Slip-v0", "roll": "zbgym/Roll-v0", "repose": "zbgym/Repose-v0"}
# Search boxes: the study's sweep ranges, except where a sphere cannot reach the measurement
# inside them (SPEC section 4): the roll test needs mu_r_pw far above the study's 0.011-0.019,
# and the repose angle needs mu_r_pp above 0.018 (docs/calibrators.md).
DEFAULT_RANGES = {**STUDY_SWEEP_RANGES, "mu_r_pw": (0.02, 0.2), "mu_r_pp": (0.011, 0.1)}
# Conditions of the experiment a bench takes from the file. The repose experiment's lift
# (0.5 mm/s) is replaced by the converged `paper` lift (2 mm/s: the angle does not change
# beyond its scatter below it, docs/repose.md); its geometry is the file's.
REPOSE_GEOMETRY = ("cylinder_diameter_mm", "fill_height_mm", "sheet_side_mm")
# A fill of n = 0.60 A h / v granules settles to 1.0-1.15 h (more with more friction).
REPOSE_CYLINDER_HEADROOM = 1.5


@dataclass
class Stage:
    test: str
    varied: tuple
    ranges: dict
    target: float
    target_se: float | None  # standard error of the mean measured value (None: the file gives no spread)
    target_sd: float | None  # spread of one measurement
    n: int
    conditions: dict = field(default_factory=dict)  # passed to the bench (repose: geometry only)
    env: str | None = None  # another Gymnasium id with the same interface (e.g. a surrogate)

    @property
    def env_id(self) -> str:
        return self.env or ENV_IDS[self.test]


def parse_ranges(given: dict | None) -> dict:
    """The search boxes with the user's overrides ({name: (low, high)}), validated."""
    ranges = dict(DEFAULT_RANGES)
    for name, (lo, hi) in (given or {}).items():
        if name not in DEFAULT_RANGES:
            raise ValueError(f"--range {name}: unknown parameter; known: {', '.join(DEFAULT_RANGES)}")
        lo, hi = validate_parameter(name, lo), validate_parameter(name, hi)
        if not lo < hi:
            raise ValueError(f"--range {name}={lo:g},{hi:g}: low must be below high")
        ranges[name] = (lo, hi)
    return ranges


def stages_from(table, ranges: dict, tests=ORDER) -> list[Stage]:
    """One stage per test in the file, in the study's order. Raises ValueError for a test with
    several condition sets, or for a file without any test."""
    out = []
    for test in tests:
        rows = table[table["test"] == test].to_dict("records")
        if not rows:
            continue
        data = pool(test, rows, 0.0)
        if data.m != 1:
            listing = "; ".join(", ".join(f"{k}={v:g}" for k, v in c.items()) for c in data.conditions)
            raise ValueError(f"the {test} rows hold {data.m} condition sets ({listing}); a calibration takes one "
                             "per test (zbgym diagnose reads several)")
        n = int(data.n[0])
        s2 = float(data.s2[0])
        sd = math.sqrt(s2) if math.isfinite(s2) else None
        conditions = dict(data.conditions[0])
        if test == "repose":
            conditions = {k: v for k, v in conditions.items() if k in REPOSE_GEOMETRY}
            # The cylinder's height is a numerical setting (the lift stops once its rim clears
            # the pile): tall enough for a loosely packed fill, whatever the friction.
            conditions["cylinder_height_mm"] = min(500.0, REPOSE_CYLINDER_HEADROOM * conditions["fill_height_mm"])
        module = BENCHES[test]
        out.append(Stage(test, tuple(module.VARIED), {k: ranges[k] for k in module.VARIED}, float(data.ybar[0]),
                         None if sd is None else sd / math.sqrt(n), sd, n, conditions))
    if not out:
        raise ValueError("the measurement file holds no test to calibrate")
    return out
