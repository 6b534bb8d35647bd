"""Roll-v0: calibrate the particle-wall rolling friction mu_r_pw on the rolling test."""
from ..benches import roll
from ..data import measurement
from .bench_env import BenchEnv


class RollEnv(BenchEnv):
    """Target: the measured rolling distance, 241.3 mm (or `target=` in mm)."""

    bench = roll
    target_default = measurement("roll", "rolling_distance")
