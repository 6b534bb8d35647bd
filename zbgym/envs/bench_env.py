"""A calibration campaign on one bench test as a Gymnasium environment.

The bench (zbgym.benches) is the task, the DEM engine the simulator; this class only maps
actions to parameters and results to observations and rewards.

- Action: Box(-1, 1, (k,), float32), mapped linearly onto the physical range of each varied
  parameter (default: the study's sweep ranges; `ranges=` overrides).
- Observation: Box(2,) float32: [simulated observable of the last evaluation, target], in
  the observable's unit, bounded by the bench's OBSERVABLE_RANGE; the first entry is 0 until
  the first step.
- Reward: -|simulated - target| / |target|, a plain float.
- An episode is one campaign: terminated when the error falls below the tolerance,
  truncated by the registered `max_episode_steps` (the evaluation budget). The tolerance is
  `tolerance` (relative) or `absolute_tolerance` (in the observable's unit; Repose: 0.25 deg),
  so a calibrator reads the target's accuracy in the observable's unit whatever the target.
- info: the physical parameters used, the observable (under its name, and its name under
  "observable"), every diagnostic, the relative error, the target and the tolerance in the observable's unit, and the bench seed
  (the packing or orientation seed) of the evaluation.
- material: a material card (zbgym.material, e.g. the material.json of `zbgym calibrate`)
  supplies the granule, the contact law and the parameters the environment does not vary.
- granule: a granule card (zbgym.granule_card: a path, its fields or a Granule), the study's
  sphere by default.
- reset(seed=...) seeds every random element: each step draws its bench seed from the
  environment's generator, so the same seed and actions give the same rewards.
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..benches import pictures
from ..study import STUDY_SWEEP_RANGES, validate_parameter

_SEED_HIGH = 2**31 - 1


class BenchEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}
    bench = None  # the bench module (subclasses set it)
    target_default: float = math.nan

    def __init__(self, target: float | None = None, ranges: dict | None = None, tolerance: float = 0.01,
                 fixed_parameters: dict | None = None, conditions: dict | None = None,
                 render_mode: str | None = None, absolute_tolerance: float | None = None,
                 material=None, **bench_kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.varied = tuple(self.bench.VARIED)
        self.ranges = {}
        for name in self.varied:
            lo, hi = (ranges or {}).get(name, STUDY_SWEEP_RANGES[name])
            lo, hi = validate_parameter(name, lo), validate_parameter(name, hi)
            if not lo < hi:
                raise ValueError(f"range of {name} must have low < high, got ({lo}, {hi})")
            self.ranges[name] = (lo, hi)
        unknown = set(ranges or {}) - set(self.varied)
        if unknown:
            raise ValueError(f"ranges given for parameters this environment does not vary: {sorted(unknown)}")
        self.target = float(self.target_default if target is None else target)
        if not (math.isfinite(self.target) and self.target != 0.0):
            raise ValueError(f"target must be a finite non-zero number, got {target!r}")
        if absolute_tolerance is not None:
            if not absolute_tolerance >= 0.0:
                raise ValueError(f"absolute_tolerance must be >= 0, got {absolute_tolerance!r}")
            tolerance = float(absolute_tolerance) / abs(self.target)
        if not tolerance >= 0.0:
            raise ValueError(f"tolerance must be >= 0, got {tolerance!r}")
        self.tolerance = float(tolerance)
        # The target's accuracy in the observable's unit (what a calibrator compares with).
        self.absolute_tolerance = self.tolerance * abs(self.target)
        if bench_kwargs.get("granule") is not None:
            from ..granule_card import load_granule

            bench_kwargs["granule"] = load_granule(bench_kwargs["granule"])  # a card's path or fields
        if material is not None:
            from ..material import load_material

            bench_kwargs["material"] = load_material(material)  # its parameters lie under the varied ones
        self.fixed_parameters = dict(fixed_parameters or {})
        clash = set(self.fixed_parameters) & set(self.varied)
        if clash:
            raise ValueError(f"parameters both varied and fixed: {sorted(clash)}")
        self.conditions = dict(conditions or {})
        self.bench_kwargs = bench_kwargs
        k = len(self.varied)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(k,), dtype=np.float32)
        lo, hi = self.bench.OBSERVABLE_RANGE
        if not lo <= self.target <= hi:
            raise ValueError(f"target {self.target} is outside the observable's range [{lo}, {hi}]")
        self.observation_space = spaces.Box(np.float32(lo), np.float32(hi), shape=(2,), dtype=np.float32)
        self._last = None

    @property
    def observable(self) -> str:
        """The name of what a step measures (the info key of its value)."""
        return self.bench.OBSERVABLE

    # -- mapping ----------------------------------------------------------------------------
    def to_parameters(self, action) -> dict:
        """Physical parameter values of an action in [-1, 1]^k (clipped)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        if a.shape != (len(self.varied),):
            raise ValueError(f"action must have shape ({len(self.varied)},), got {np.shape(action)}")
        params = dict(self.fixed_parameters)
        for name, x in zip(self.varied, a):
            lo, hi = self.ranges[name]
            params[name] = float(lo + (x + 1.0) / 2.0 * (hi - lo))
        return params

    def to_action(self, parameters: dict) -> np.ndarray:
        """The action that maps onto the given physical values of the varied parameters."""
        return np.array([2.0 * (parameters[n] - self.ranges[n][0]) / (self.ranges[n][1] - self.ranges[n][0]) - 1.0
                         for n in self.varied], dtype=np.float32)

    # -- Gymnasium API ------------------------------------------------------------------------
    def _get_obs(self):
        value = 0.0 if self._last is None else self._last.value
        return np.array([value, self.target], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._last = None
        # What a calibrator needs before its first step: the target and its accuracy.
        return self._get_obs(), {"target": self.target, "tolerance": self.absolute_tolerance,
                                 "observable": self.bench.OBSERVABLE}

    def step(self, action):
        params = self.to_parameters(action)
        bench_seed = int(self.np_random.integers(0, _SEED_HIGH))
        result = self.bench.run(params, self.conditions, seed=bench_seed, **self.bench_kwargs)
        self._last = result
        error = abs(result.value - self.target) / abs(self.target)
        info = {"parameters": dict(result.parameters), self.bench.OBSERVABLE: float(result.value),
                "details": dict(result.details), "relative_error": float(error), "seed": bench_seed,
                "target": self.target, "tolerance": self.absolute_tolerance, "observable": self.bench.OBSERVABLE}
        return self._get_obs(), float(-error), bool(error < self.tolerance), False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._last is None:
            return np.full((320, 640, 3), 255, dtype=np.uint8)
        return pictures.render(self._last)
