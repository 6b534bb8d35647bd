"""Grid plus curve fit, the study's single-parameter method, made sequential.

Stage 1 evaluates `levels` evenly spaced values with `repeats` each. A polynomial of the
observable against the parameter (degree 1 to 3, chosen by adjusted R^2 among those the data
can support) is inverted at the target; its uncertainty is the standard error of the fitted
curve at the solution divided by the curve's slope there. Later stages put a finer grid of the
same size around the current solution (a third of the previous span), so a larger budget
keeps buying accuracy.
"""
from __future__ import annotations

import numpy as np

from .base import Calibrator, Recommendation


class GridCurveFit(Calibrator):
    name = "grid"

    @classmethod
    def min_budget(cls, k: int) -> int:
        return 5  # one pass of the default 5 levels

    def __init__(self, space, target, seed=None, levels=5, repeats=1, max_degree=3):
        super().__init__(space, target, seed)
        if self.k != 1:
            raise ValueError("grid + curve fit calibrates one parameter")
        if levels < 2 or repeats < 1:
            raise ValueError("levels must be >= 2 and repeats >= 1")
        self.levels, self.repeats, self.max_degree = int(levels), int(repeats), int(max_degree)
        self._queue: list[float] = []
        self._span = tuple(self.bounds[0])

    def _stage(self):
        lo, hi = self._span
        grid = np.linspace(lo, hi, self.levels)
        self._queue = [float(x) for x in grid for _ in range(self.repeats)]

    def ask(self, n: int = 1) -> list[list[float]]:
        out = []
        for _ in range(n):
            if not self._queue:
                if len(self.y) >= self.levels * self.repeats:
                    self._zoom()
                self._stage()
            out.append([self._queue.pop(0)])
        return self._native(out)

    def _zoom(self):
        x = self.recommend().parameters[self.names[0]]
        lo, hi = self.bounds[0]
        half = (self._span[1] - self._span[0]) / 6
        a, b = max(lo, x - half), min(hi, x + half)
        self._span = (a, b) if b > a else (lo, hi)

    def fit(self):
        """(coefficients, degree, R^2, residual standard deviation, covariance) of the best fit."""
        x, y = self.X[:, 0], self.y
        best = None
        for deg in range(1, min(self.max_degree, len(np.unique(x)) - 1) + 1):
            if len(x) <= deg + 1:
                break
            V = np.vander(x, deg + 1)
            coef, *_ = np.linalg.lstsq(V, y, rcond=None)
            resid = y - V @ coef
            ss_res, ss_tot = float(resid @ resid), float(((y - y.mean()) ** 2).sum())
            dof = len(x) - deg - 1
            r2 = 1 - ss_res / ss_tot if ss_tot > 0 else 1.0
            adj = 1 - (1 - r2) * (len(x) - 1) / dof
            s2 = ss_res / dof
            cov = s2 * np.linalg.pinv(V.T @ V)
            if best is None or adj > best[5] + 1e-9:
                best = (coef, deg, r2, np.sqrt(s2), cov, adj)
        return best

    def recommend(self) -> Recommendation:
        if len(np.unique(self.X[:, 0])) < 3:
            return self._best_evaluated("too few levels for a curve: the closest evaluated point")
        coef, deg, r2, s, cov, _ = self.fit()
        lo, hi = self.bounds[0]
        roots = np.roots(np.concatenate([coef[:-1], [coef[-1] - self.target]]))
        real = [float(r.real) for r in roots if abs(r.imag) < 1e-9 and lo <= r.real <= hi]
        name = self.names[0]
        if not real:
            grid = np.linspace(lo, hi, 2001)
            x = float(grid[np.argmin(np.abs(np.polyval(coef, grid) - self.target))])
            note = f"degree-{deg} fit (R^2 = {r2:.4f}) does not reach the target inside the range: its closest point"
        else:
            x = min(real, key=lambda r: abs(r - np.mean(self.X[:, 0])))
            note = f"degree-{deg} polynomial, R^2 = {r2:.4f}, inverted at the target"
        slope = np.polyval(np.polyder(coef), x)
        v = np.vander([x], deg + 1)[0]
        se = float(np.sqrt(max(v @ cov @ v, 0.0)))
        unc = float(se / abs(slope)) if slope != 0 else None
        return Recommendation({name: x}, {name: unc}, float(np.polyval(coef, x)), note)
