"""The ask/tell interface every calibrator follows (scikit-optimize's shape).

A calibrator searches a box of physical parameter values for the point where a noisy
simulated observable equals a target. `ask(n)` proposes n points (lists of native floats in
physical units, in the order of `names`), `tell(xs, ys)` records the observables simulated
there, `recommend()` gives the current best estimate with an uncertainty.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Recommendation:
    parameters: dict  # name -> value (physical units)
    uncertainty: dict  # name -> one standard deviation, or None where not estimable
    predicted: float | None = None  # the observable the calibrator expects there
    note: str = ""
    solutions: np.ndarray | None = field(default=None, repr=False)  # (m, k) points that fit the target


class Calibrator:
    """Base class: bounds, target, seeded generator and the record of what was told."""

    name = "base"

    def __init__(self, space: dict, target: float, seed: int | None = None):
        if not space:
            raise ValueError("space must name at least one parameter with its (low, high) bounds")
        self.names = list(space)
        self.bounds = np.array([space[n] for n in self.names], dtype=np.float64)
        if self.bounds.shape != (len(self.names), 2) or np.any(self.bounds[:, 0] >= self.bounds[:, 1]):
            raise ValueError("every bound must be a (low, high) pair with low < high")
        self.target = float(target)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.X = np.zeros((0, len(self.names)))
        self.y = np.zeros(0)

    @property
    def k(self) -> int:
        return len(self.names)

    @classmethod
    def min_budget(cls, k: int) -> int:
        """Fewest evaluations after which recommend() rests on the calibrator's own method
        (not only its initial design) for k parameters."""
        return 1

    # helpers for subclasses
    def to_unit(self, X):
        return (np.asarray(X, dtype=np.float64) - self.bounds[:, 0]) / (self.bounds[:, 1] - self.bounds[:, 0])

    def from_unit(self, U):
        return self.bounds[:, 0] + np.asarray(U, dtype=np.float64) * (self.bounds[:, 1] - self.bounds[:, 0])

    def _native(self, X) -> list[list[float]]:
        X = np.clip(np.atleast_2d(X), self.bounds[:, 0], self.bounds[:, 1])
        return [[float(v) for v in row] for row in X]

    def ask(self, n: int = 1) -> list[list[float]]:
        raise NotImplementedError

    def tell(self, xs, ys) -> None:
        X = np.atleast_2d(np.asarray(xs, dtype=np.float64))
        y = np.atleast_1d(np.asarray(ys, dtype=np.float64))
        if X.shape != (len(y), self.k):
            raise ValueError(f"tell needs {self.k} values per point and one observation per point")
        if not np.all(np.isfinite(y)):
            raise ValueError("observations must be finite")
        self.X = np.vstack([self.X, X])
        self.y = np.concatenate([self.y, y])

    def recommend(self) -> Recommendation:
        raise NotImplementedError

    def _best_evaluated(self, note="") -> Recommendation:
        """The evaluated point whose observable was closest to the target."""
        if len(self.y) == 0:
            centre = self.bounds.mean(axis=1)
            return Recommendation(dict(zip(self.names, map(float, centre))), {n: None for n in self.names},
                                  None, "nothing evaluated yet: the centre of the box")
        i = int(np.argmin(np.abs(self.y - self.target)))
        return Recommendation(dict(zip(self.names, map(float, self.X[i]))), {n: None for n in self.names},
                              float(self.y[i]), note)
