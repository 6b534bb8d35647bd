"""Gaussian-process Bayesian optimisation with scikit-optimize.

Two ways to use the GP, both with a noise term (the simulator is noisy) and an initial
Latin-hypercube design:

- mode="observable" (default): the GP (Matern 5/2 on the unit box plus white noise, one
  correlation length for all parameters by default, floored at a tenth of the box: see
  _gp and MIN_LENGTH_SCALE) models the observable itself, which is smooth. The
  recommendation minimises the posterior expected squared distance to the target,
  (mu(x) - target)^2 + sigma(x)^2, sigma the s.d. of the mean (not of one simulation), with
  the spread of the posterior solution set (|mu - target| <= sigma) as its uncertainty. The
  next point (acquisition):
  - "expected-loss" (default): the recommendation itself. Any point of the solution set will
    do, so the evaluations go where the answer will be read and pin its mean down; on a
    noisy bench they pile up there as near-replicates, which also lets the GP tell the
    scatter from the trend.
  - "knowledge-gradient": the point whose run is expected to lower the recommendation's loss
    most (knowledge_gradient). It does not re-run a point already known to read off the
    target, which the expected loss can do when its first good-looking point is off. On the
    surrogate Repose (scripts/surrogate_repose.py --calibrators gp-kg --seeds 96) it ends level with
    "expected-loss" (median error 0.31 against 0.32 deg, paired Wilcoxon p = 0.67) with more
    campaigns astray (10 against 4), and on the deterministic benches it refines more slowly
    (Roll: 0.25 % after 20 evaluations against 0.03 %, one seed of 5 above 1 %), so it is
    not the default.
  - "lcb": the lower confidence bound of the distance, |mu(x) - target| - kappa sigma(x),
    which explores the solution set (wider, slower to settle on a noisy bench).
- mode="error": scikit-optimize's own Optimizer minimises |observable - target| / |target|
  (the study's objective, with a kink at the solution), acquisition configurable.

Batches (ask(n > 1)) use the constant liar: each proposal is told its own predicted value
before the next is chosen (scikit-optimize's "cl_min" strategy in error mode). In observable
mode the first point of a batch follows the acquisition and the others the lcb, at least
BATCH_SPACING apart: after a liar at the recommendation the expected loss would ask for the
same point again.
"""
from __future__ import annotations

import warnings

import numpy as np
from skopt import Optimizer
from skopt.learning import GaussianProcessRegressor
from skopt.learning.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
from skopt.sampler import Lhs
from skopt.space import Space

from .base import Calibrator, Recommendation


# Shortest correlation length the GP may fit, as a fraction of the box. Maximum likelihood on
# 10-20 noisy points will otherwise explain scatter as signal: the expected-loss acquisition
# piles evaluations up within ~0.005 of the box around the recommendation, and a Repose
# campaign then fitted a length of 0.01 in e_pp (the former floor) and ~100 in the other two,
# so that tiny e_pp differences "explained" its near-replicates' 1.5 deg scatter and the mean
# was carried unchanged to mu_s_pp 0.45 (it predicted 17.5 deg; the run there gave 5.5). The
# Repose reference surface (384 runs) fits lengths of 0.48-1.6 of the box, and Roll's ~1/mu_r
# response, the most curved of the benches, 0.42-0.71 without a floor (its 5 stored GP
# campaigns), so 0.1 removes only what is noise. (With the lcb acquisition, which spreads its
# points, a floor of 0.3 had not paid on the surrogate Repose.)
MIN_LENGTH_SCALE = 0.1
ACQUISITIONS = ("expected-loss", "knowledge-gradient", "lcb")
KG_NODES = 16  # Gauss-Hermite nodes for the knowledge gradient's expectation over the outcome
KG_SET = 500  # points over which the knowledge gradient takes its minimum (and candidates)
BATCH_SPACING = 0.05  # least distance (unit box) between the points of one batch


def _gp(k, seed, min_length_scale=MIN_LENGTH_SCALE, per_parameter=False):
    """The GP: Matern 5/2 on the unit box, one correlation length for all parameters unless
    per_parameter (ARD). One length: on 10-20 noisy points maximum likelihood over three
    lengths has several optima close in likelihood, and the fit hopped between them from one
    evaluation to the next; the recommendation then jumped for a step to a point degrees off
    (scripts/surrogate_repose.py, 48 seeds: 19 campaigns > 2 deg off after their 10th
    evaluation with three lengths, 3 with one; final median error 0.44 against 0.38 deg). The box is the user's scale for each parameter, so one length
    in box units is a fair prior; the data still set the trend in each direction."""
    start = max(0.3, min_length_scale)
    kernel = (ConstantKernel(1.0, (1e-3, 1e3))
              * Matern(length_scale=[start] * k if per_parameter else start,
                       length_scale_bounds=(min_length_scale, 1e2), nu=2.5)
              + WhiteKernel(1e-4, (1e-8, 1e0)))
    return GaussianProcessRegressor(kernel=kernel, normalize_y=True, n_restarts_optimizer=2,
                                    random_state=int(seed) if seed is not None else None)


def _predict(gp, C):
    """Posterior mean and s.d. of the noise-free observable. The kernel's white-noise term
    is part of predict()'s variance at new points (scikit-optimize removes it only when
    the GP is built with `noise=`), but one simulation's scatter is not uncertainty about
    the mean, so it is taken out."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "predicted variances smaller than 0" at data points
        mu, sd = gp.predict(C, return_std=True)
    var = np.nan_to_num(sd) ** 2 - _noise_sd(gp) ** 2
    return mu, np.sqrt(np.maximum(var, 0.0))


def _noise_sd(gp):
    """Observation noise s.d. in the observable's units: the fitted WhiteKernel level (the
    kernel's second term), scaled back from normalised y."""
    level = float(gp.kernel_.k2.noise_level)
    return float(np.sqrt(level) * np.atleast_1d(gp.y_train_std_)[0])


def knowledge_gradient(gp, S, target):
    """For each point c of S, how much one simulation there is expected to lower the loss of
    the recommendation, which is min over S of L(x) = (mu(x) - target)^2 + sd(x)^2.

    After a simulation y at c, mu(x) moves by b(x) Z (Z ~ N(0, 1), b(x) = cov(x, c) /
    sqrt(sd(c)^2 + noise^2)) and sd(x)^2 falls by b(x)^2, so L(x) becomes (mu(x) + b(x) Z -
    target)^2 + sd(x)^2 - b(x)^2, whose expectation is L(x) again: a run pays only through the
    min, by letting the recommendation move. The knowledge gradient of c is min L - E_Z[min L
    after a run at c] >= 0 (Frazier, Powell & Dayanik 2009, here for this loss), the
    expectation by Gauss-Hermite quadrature. Unlike the expected loss it does not re-run a
    point whose mean is already pinned down off the target: that run would hardly move it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mu, cov = gp.predict(S, return_cov=True)
    noise_var = _noise_sd(gp) ** 2
    cov = cov - np.eye(len(S)) * noise_var  # predict() adds the white-noise term on the diagonal
    var = np.maximum(np.diag(cov), 0.0)
    # B[a, c]: how far mu(a) moves per unit Z after a run at c
    B = cov / np.sqrt(np.maximum(var + noise_var, 1e-300))[None, :]
    z, w = np.polynomial.hermite_e.hermegauss(KG_NODES)
    w = w / w.sum()
    dev = (mu - target)[:, None]
    after = np.zeros(len(S))
    for zj, wj in zip(z, w):
        after += wj * np.min((dev + B * zj) ** 2 + var[:, None] - B**2, axis=0)
    return np.maximum(np.min(dev[:, 0] ** 2 + var) - after, 0.0)


class GPBO(Calibrator):
    name = "gpbo"

    @classmethod
    def min_budget(cls, k: int) -> int:
        return max(3, 2 * k + 1) + 1  # the initial design, then one model-based point

    def __init__(self, space, target, seed=None, mode="observable", n_initial=None,
                 acquisition="expected-loss", kappa=1.0, acq_func="EI", n_candidates=2000,
                 min_length_scale=MIN_LENGTH_SCALE, per_parameter_lengths=False):
        """acquisition and kappa: observable mode's next point (module docstring); acq_func:
        scikit-optimize's acquisition in error mode; per_parameter_lengths: one correlation
        length per parameter (ARD) instead of one for all (see _gp)."""
        super().__init__(space, target, seed)
        if mode not in ("observable", "error"):
            raise ValueError("mode must be 'observable' or 'error'")
        if acquisition not in ACQUISITIONS:
            raise ValueError(f"acquisition must be one of {', '.join(ACQUISITIONS)}, got {acquisition!r}")
        self.mode = mode
        self.acquisition = acquisition
        if not 1e-3 <= min_length_scale <= 10:
            raise ValueError(f"min_length_scale must be in [0.001, 10] (a fraction of the box), got {min_length_scale}")
        self.min_length_scale = float(min_length_scale)
        self.per_parameter_lengths = bool(per_parameter_lengths)
        self.n_initial = int(n_initial if n_initial is not None else max(3, 2 * self.k + 1))
        self.kappa = float(kappa)
        self.n_candidates = int(n_candidates)
        self._seed = int(self.rng.integers(0, 2**31 - 1))
        self.space = Space([(float(lo), float(hi)) for lo, hi in self.bounds])
        if mode == "error":
            self.opt = Optimizer(self.space, base_estimator="GP", n_initial_points=self.n_initial,
                                 initial_point_generator="lhs", acq_func=acq_func, random_state=self._seed)
        else:
            self._initial = [list(map(float, x)) for x in
                             Lhs(criterion="maximin", iterations=200).generate(self.space.dimensions, self.n_initial,
                                                                               random_state=self._seed)]
        self._candidates = self.rng.uniform(size=(self.n_candidates, self.k))
        self._model = None

    # -- observable mode ---------------------------------------------------------------------
    def _fit(self, U, y):
        gp = _gp(self.k, self._seed, self.min_length_scale, self.per_parameter_lengths)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # kernel bounds reached on tiny data sets
            gp.fit(U, y)
        return gp

    def _propose(self, U, y, acquisition, pending=()):
        """The next point in the unit box. `pending`: points already proposed in this batch
        (unit box); candidates within BATCH_SPACING of them are left out, so that a batch
        spends its parallel runs on different points (the liar alone does not always move
        the lcb's minimum off a noisy model's first pick)."""
        gp = self._fit(U, y)
        C = np.vstack([self._candidates, np.clip(U[np.argmin(np.abs(y - self.target))] +
                                                 0.05 * self.rng.standard_normal((200, self.k)), 0, 1)])
        if acquisition == "knowledge-gradient":
            S = C[-KG_SET:]  # the local candidates and the last of the global ones
            return S[int(np.argmax(knowledge_gradient(gp, S, self.target)))], gp
        mu, sd = _predict(gp, C)
        if acquisition == "expected-loss":
            score = (mu - self.target) ** 2 + sd**2
        else:
            score = np.abs(mu - self.target) - self.kappa * sd
        for p in pending:
            score[np.linalg.norm(C - p, axis=1) < BATCH_SPACING] = np.inf
        return C[int(np.argmin(score))], gp

    def ask(self, n: int = 1) -> list[list[float]]:
        if self.mode == "error":
            return self._native(self.opt.ask(n_points=n, strategy="cl_min") if n > 1 else [self.opt.ask()])
        out = []
        X_known, y_known = list(self.X), list(self.y)  # told points plus constant liars
        for _ in range(n):
            i = len(self.y) + len(out)
            if i < self.n_initial:
                out.append(self._initial[i])
                continue
            if len(y_known) < 2:  # initial points still being evaluated: explore
                out.append(list(self.from_unit(self.rng.uniform(size=self.k))))
                continue
            pending = self.to_unit(np.array(X_known[len(self.y):])) if len(X_known) > len(self.y) else ()
            u, gp = self._propose(self.to_unit(np.array(X_known)), np.array(y_known),
                                  "lcb" if len(pending) else self.acquisition, pending)
            x = self.from_unit(u)
            out.append(list(x))
            X_known.append(x)
            y_known.append(float(_predict(gp, u[None])[0][0]))  # the liar: its own prediction
        return self._native(out)

    def tell(self, xs, ys):
        super().tell(xs, ys)
        if self.mode == "error":
            X = np.atleast_2d(np.asarray(xs, dtype=np.float64))
            err = np.abs(np.atleast_1d(ys) - self.target) / abs(self.target)
            self.opt.tell([list(map(float, x)) for x in X], [float(e) for e in err])

    def recommend(self) -> Recommendation:
        if len(self.y) < max(3, self.n_initial):
            return self._best_evaluated("initial design: the evaluated point closest to the target")
        U = self.to_unit(self.X)
        C = np.vstack([self._candidates, U])
        if self.mode == "error":
            model = self.opt.models[-1] if self.opt.models else None
            if model is None:
                return self._best_evaluated("no model yet")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                mean = model.predict(self.space.transform(self.from_unit(C).tolist()))
            i = int(np.argmin(mean))
            x = self.from_unit(C[i])
            return Recommendation(dict(zip(self.names, map(float, x))), {n: None for n in self.names},
                                  None, "minimum of the GP of the relative error")
        gp = self._fit(U, self.y)
        mu, sd = _predict(gp, C)
        dev = np.abs(mu - self.target)
        # The point whose mean is expected closest to the target, (mu - target)^2 + sd^2: the
        # Bayes choice under squared loss. Where many points fit (several parameters, one
        # observable) it prefers those the data pin down over extrapolated corners.
        i = int(np.argmin(dev**2 + sd**2))
        # The solution set: where the target lies within one posterior s.d. of the mean.
        sol = self.from_unit(C[dev <= sd + 1e-12])
        if len(sol) > 1:
            unc = {n: float(s) for n, s in zip(self.names, sol.std(axis=0))}
        elif self.k == 1:  # a set too narrow for the candidates: the mean's s.d. over its slope
            h = 1e-4
            slope = (_predict(gp, C[i:i + 1] + h)[0][0] - _predict(gp, C[i:i + 1] - h)[0][0]) / (2 * h)
            span = self.bounds[0, 1] - self.bounds[0, 0]
            unc = {self.names[0]: float(sd[i] / abs(slope) * span) if slope != 0 else None}
        else:
            unc = {n: None for n in self.names}
        note = f"GP posterior mean meets the target; {len(sol)} candidates within one posterior s.d."
        if self.k > 1:
            note += "; several parameters from one observable are not identifiable: see .solutions"
        return Recommendation(dict(zip(self.names, map(float, self.from_unit(C[i])))), unc,
                              float(mu[i]), note, sol)
