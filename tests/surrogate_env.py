"""A cheap stand-in for the repose bench with a known answer, behind the same environment
interface: the `fast` angle is a smooth function of (e_pp, mu_s_pp, mu_r_pp) plus scatter,
and `paper` reads OFFSET deg higher with less scatter. The campaign's multi-fidelity stage
must recover the offset and calibrate on the paper scale."""
from __future__ import annotations

import types

import gymnasium as gym
import numpy as np

from zbgym.benches.base import BenchResult
from zbgym.envs.bench_env import BenchEnv

ENV_ID = "zbgym-test/SurrogateRepose-v0"
# The same with an offset that is not constant: paper - fast = OFFSET + TILT (e_pp - 0.45) / 0.35
# (+-TILT deg across the box), which no link a + b fast can follow.
TILTED_ENV_ID = "zbgym-test/SurrogateReposeTilted-v0"
TILT = 4.0
OFFSET = 9.0
SCATTER = {"fast": 0.8, "paper": 0.4}


def true_angle(p: dict, fidelity: str, tilt: float = 0.0) -> float:
    """The noise-free angle (deg)."""
    s = (p["mu_s_pp"] - 0.41) / 0.49
    r = (p["mu_r_pp"] - 0.011) / 0.089
    base = 2.0 + 7.0 * s + 6.0 * r + 1.5 * s * r - 1.0 * (p["e_pp"] - 0.45)
    return base + ((OFFSET + tilt * (p["e_pp"] - 0.45) / 0.35) if fidelity == "paper" else 0.0)


def run(parameters=None, conditions=None, seed=0, fidelity="fast", material=None, tilt=0.0):
    p = dict(parameters)
    value = true_angle(p, fidelity, tilt) + SCATTER[fidelity] * np.random.default_rng([seed, 3]).standard_normal()
    return BenchResult("repose", "angle_of_repose_deg", float(value), p, dict(conditions or {}), seed, {})


BENCH = types.SimpleNamespace(NAME="repose", OBSERVABLE="angle_of_repose_deg", OBSERVABLE_RANGE=(0.0, 90.0),
                              VARIED=("e_pp", "mu_s_pp", "mu_r_pp"), run=run)


class SurrogateReposeEnv(BenchEnv):
    bench = BENCH
    target_default = 17.559

    def __init__(self, fidelity="fast", **kwargs):
        super().__init__(fidelity=fidelity, absolute_tolerance=0.25, **kwargs)


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=SurrogateReposeEnv, max_episode_steps=30)
    gym.register(TILTED_ENV_ID, entry_point=SurrogateReposeEnv, max_episode_steps=30, kwargs={"tilt": TILT})
