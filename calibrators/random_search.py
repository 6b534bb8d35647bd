"""Random search: uniform proposals; the baseline every other calibrator must beat."""
from __future__ import annotations

from .base import Calibrator, Recommendation


class RandomSearch(Calibrator):
    name = "random"

    def ask(self, n: int = 1) -> list[list[float]]:
        return self._native(self.from_unit(self.rng.uniform(size=(n, self.k))))

    def recommend(self) -> Recommendation:
        return self._best_evaluated("the evaluated point closest to the target")
