"""A machine-design task as a Gymnasium environment: choose a hopper's orifice so that the
calibrated granule discharges at a target rate (zbgym/Hopper-v0).

- Action: Box(-1, 1, (1,), float32), mapped linearly onto the orifice diameter's range (m;
  default 5 to 12 granule diameters, `ranges={"orifice_diameter_m": (lo, hi)}` overrides).
- Observation: Box(2,) float32: [the last discharge's steady rate, target], kg/s; 0 until the
  first step.
- Reward: -|rate - target| / target, as the bench environments; terminated below `tolerance`,
  truncated by the registered budget.
- Each step is one discharge of the hopper scene (zbgym.scene.examples.hopper_scene) with a
  fill seed drawn from the environment's generator: the same seed and actions, the same rewards.
- fidelity: "default" (3000 granules in a 120 mm hopper, 0.3 s of discharge, 7-9 s a
  step on two cores) or "tiny" (120 granules in a 50 mm hopper: for tests and smoke runs).
- material / granule: a calibrated card and a granule card, as the bench environments take.
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..scene.examples import hopper_scene

_SEED_HIGH = 2**31 - 1
OBSERVABLE = "discharge_rate_kg_s"
RATE_RANGE = (0.0, 20.0)  # kg/s
FIDELITIES = {
    "default": dict(count=3000, diameter=0.12, height=0.2, settle=0.25, duration=0.3),
    "tiny": dict(count=120, diameter=0.05, height=0.05, settle=0.06, duration=0.08),
}


class HopperEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}
    observable = OBSERVABLE

    def __init__(self, target: float = 0.1, ranges: dict | None = None, tolerance: float = 0.02,
                 fidelity: str = "default", material=None, granule=None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if fidelity not in FIDELITIES:
            raise ValueError(f"fidelity must be one of {sorted(FIDELITIES)}, got {fidelity!r}")
        self.render_mode, self.fidelity = render_mode, fidelity
        self.material, self.granule = material, granule
        scene = hopper_scene(count=1, card=material, granule=granule)  # the granule's size, the card checked
        d = scene.granule.diameter
        self.hopper_diameter = FIDELITIES[fidelity]["diameter"]
        default = (5 * d, min(12 * d, 0.6 * self.hopper_diameter))
        unknown = set(ranges or {}) - {"orifice_diameter_m"}
        if unknown:
            raise ValueError(f"ranges given for what this environment does not vary: {sorted(unknown)}")
        lo, hi = (ranges or {}).get("orifice_diameter_m", default)
        if not (0 < lo < hi < self.hopper_diameter):
            raise ValueError(f"orifice_diameter_m range must satisfy 0 < low < high < {self.hopper_diameter:g} m "
                             f"(the hopper's diameter), got ({lo}, {hi})")
        self.ranges = {"orifice_diameter_m": (float(lo), float(hi))}
        if not (math.isfinite(target) and RATE_RANGE[0] < target <= RATE_RANGE[1]):
            raise ValueError(f"target must be a discharge rate in (0, {RATE_RANGE[1]:g}] kg/s, got {target!r}")
        if not tolerance >= 0:
            raise ValueError(f"tolerance must be >= 0, got {tolerance!r}")
        self.target, self.tolerance = float(target), float(tolerance)
        self.absolute_tolerance = self.tolerance * self.target
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(np.float32(RATE_RANGE[0]), np.float32(RATE_RANGE[1]), shape=(2,),
                                            dtype=np.float32)
        self._rate, self._positions = None, None

    def to_parameters(self, action) -> dict:
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)[0])
        lo, hi = self.ranges["orifice_diameter_m"]
        return {"orifice_diameter_m": lo + (a + 1.0) / 2.0 * (hi - lo)}

    def _get_obs(self):
        return np.array([0.0 if self._rate is None else self._rate, self.target], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._rate, self._positions = None, None
        return self._get_obs(), {"target": self.target, "tolerance": self.absolute_tolerance, "observable": OBSERVABLE}

    def step(self, action):
        params = self.to_parameters(action)
        seed = int(self.np_random.integers(0, _SEED_HIGH))
        f = FIDELITIES[self.fidelity]
        scene = hopper_scene(orifice_diameter=params["orifice_diameter_m"], count=f["count"], card=self.material,
                             granule=self.granule, duration=f["duration"], settle=f["settle"], seed=seed,
                             diameter=f["diameter"], height=f["height"])
        result = scene.run()
        s = result.summary["orifice"]
        # No steady part (a clog, or too little passed): the rate is what passed over the discharge.
        rate = s["steady_rate_kg_s"] if math.isfinite(s["steady_rate_kg_s"]) else s["passed_kg"] / f["duration"]
        rate = float(np.clip(rate, *RATE_RANGE))
        # What render draws: the granules where the discharge left them (a Simulation does not pickle).
        self._rate, self._positions, self._orifice = rate, result.simulation.s_pos.copy(), params["orifice_diameter_m"]
        error = abs(rate - self.target) / self.target
        sd = s["steady_rate_sd_kg_s"]
        info = {"parameters": params, OBSERVABLE: rate,
                "details": {"rate_sd_kg_s": sd if math.isfinite(sd) else None, "passed_kg": s["passed_kg"]},
                "relative_error": float(error), "seed": seed, "target": self.target,
                "tolerance": self.absolute_tolerance, "observable": OBSERVABLE}
        return self._get_obs(), float(-error), bool(error < self.tolerance), False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        fig, ax = plt.subplots(figsize=(6.4, 3.2), dpi=100)
        FigureCanvasAgg(fig)
        r = self.hopper_diameter / 2
        o = self._orifice / 2 if self._positions is not None else 0.0
        height = FIDELITIES[self.fidelity]["height"]
        for side in (-1, 1):  # the hopper's section: wall and bottom, the orifice between
            ax.plot([side * r, side * r, side * o], [height, 0, 0], color="0.4", lw=1.5)
        if self._positions is not None:
            ax.scatter(self._positions[:, 0], self._positions[:, 2], s=4, color="tab:brown")
            ax.set_title(f"orifice {self._orifice * 1e3:.1f} mm: {self._rate * 1e3:.1f} g/s "
                         f"(target {self.target * 1e3:.1f})", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        fig.tight_layout()
        fig.canvas.draw()
        frame = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        plt.close(fig)
        return frame
