"""The bench tests of the calibration, one module each: geometry, procedure, measurement.

Each module has NAME, OBSERVABLE, VARIED, DEFAULT_PARAMETERS, CONDITIONS and
run(parameters, conditions, seed, config) -> BenchResult. A module may also have REVISION,
raised when its numerics change, which is part of every sweep run's cache key.
"""
from . import drop, repose, roll, slip
from .base import BenchResult, Condition

BENCHES = {m.NAME: m for m in (drop, slip, roll, repose)}

__all__ = ["BENCHES", "BenchResult", "Condition"]
