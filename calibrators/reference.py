"""A reference surface of a noisy observable, for judging calibrators (not for calibrating).

A noisy bench (Repose: about 1-3 deg between packings) cannot be judged point by point:
resolving a 0.25 deg error by repeats at one point takes ~(sd / 0.1)^2 simulations. The
reference pools many fresh simulations spread over the whole box (a scrambled Sobol design,
independent of every campaign) into a Gaussian-process posterior mean of the noise-free
observable, with its own standard error, so that any recommended point can be scored.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.stats import qmc
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
from sklearn.model_selection import KFold


def sobol_design(bounds, n: int, seed: int = 0) -> np.ndarray:
    """n points of a scrambled Sobol sequence in the box `bounds` ((k, 2), physical units)."""
    bounds = np.asarray(bounds, dtype=np.float64)
    with warnings.catch_warnings():
        # A prefix of a Sobol sequence is still low-discrepancy; powers of 2 are only best.
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(d=len(bounds), scramble=True, seed=seed).random(n)
    return bounds[:, 0] + u * (bounds[:, 1] - bounds[:, 0])


def focused_design(surface: "ReferenceSurface", target: float, n: int, band: float, seed: int = 1) -> np.ndarray:
    """n further design points where `surface` puts the observable within `band` of `target`:
    the first such points of a scrambled Sobol sequence (space-filling inside the band), or,
    if the band holds fewer, the candidates closest to the target. Spending the second stage
    of a reference there sharpens it where calibrators' recommendations land."""
    candidates = sobol_design(surface.bounds, max(4096, 32 * n), seed=seed)
    mu, _ = surface.predict(candidates)
    gap = np.abs(mu - target)
    inside = np.nonzero(gap <= band)[0]
    pick = inside[:n] if len(inside) >= n else np.argsort(gap, kind="stable")[:n]
    return candidates[pick]


class ReferenceSurface:
    """GP fit (anisotropic Matern 5/2 plus white noise) of y against x in a box."""

    def __init__(self, bounds, X, y, seed: int = 0):
        self.bounds = np.asarray(bounds, dtype=np.float64)
        self.X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        self.y = np.asarray(y, dtype=np.float64)
        if len(self.X) != len(self.y) or len(self.y) < 2 * self.X.shape[1] + 2:
            raise ValueError("the reference needs one observation per point and at least 2k + 2 points")
        self.seed = seed
        self.gp = self._fit(self.X, self.y)

    def _unit(self, X):
        return (np.atleast_2d(X) - self.bounds[:, 0]) / (self.bounds[:, 1] - self.bounds[:, 0])

    def _fit(self, X, y):
        k = X.shape[1]
        kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * Matern([0.5] * k, (1e-2, 1e2), nu=2.5)
                  + WhiteKernel(0.1, (1e-6, 1e1)))
        gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=5, random_state=self.seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # length scales at their bounds for flat directions
            gp.fit(self._unit(X), y)
        return gp

    def predict(self, X):
        """Posterior mean of the noise-free observable and its standard error at X."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "predicted variances smaller than 0" at data points
            mu, sd = self.gp.predict(self._unit(X), return_std=True)
        # predict()'s variance includes one simulation's scatter (the white-noise term at the
        # new point); the error of the mean itself is what is left.
        var = sd**2 - self.noise_sd**2
        return mu, np.sqrt(np.maximum(var, 0.0))

    @property
    def noise_sd(self) -> float:
        """Fitted scatter of one simulation about the mean, in the observable's units."""
        return float(np.sqrt(self.gp.kernel_.k2.noise_level) * self.gp._y_train_std)

    def cross_validate(self, folds: int = 8) -> dict:
        """k-fold check: RMSE of held-out observations against the surface refitted without
        them, and the part not explained by one simulation's scatter (the surface's own error)."""
        resid = np.empty_like(self.y)
        for train, test in KFold(folds, shuffle=True, random_state=self.seed).split(self.X):
            gp = self._fit(self.X[train], self.y[train])
            resid[test] = self.y[test] - gp.predict(self._unit(self.X[test]))
        rmse = float(np.sqrt(np.mean(resid**2)))
        return {"cv_rmse": rmse, "noise_sd": self.noise_sd,
                "surface_error": float(np.sqrt(max(rmse**2 - self.noise_sd**2, 0.0)))}
