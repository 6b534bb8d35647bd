"""The reference study's measurements, shipped with the package, and the one API to read them."""
from __future__ import annotations

from functools import lru_cache
from importlib import resources

import pandas as pd

_FILE = "reference_measurements.csv"


@lru_cache(maxsize=1)
def _table() -> pd.DataFrame:
    with resources.files(__name__).joinpath(_FILE).open("r", encoding="utf-8") as fh:
        return pd.read_csv(fh)


def load_measurements() -> pd.DataFrame:
    """All measurements: columns test, quantity, value, unit, repeats, sd, note (a copy)."""
    return _table().copy()


def measurement(test: str, quantity: str) -> float:
    """One measured value, e.g. measurement("repose", "angle_of_repose") -> 17.559 (deg)."""
    t = _table()
    row = t[(t["test"] == test) & (t["quantity"] == quantity)]
    if row.empty:
        known = ", ".join(f"{a}/{b}" for a, b in zip(t["test"], t["quantity"]))
        raise KeyError(f"no measurement {test}/{quantity}; known: {known}")
    return float(row["value"].iloc[0])
