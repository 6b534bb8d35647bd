"""Slip-v0: calibrate the particle-wall static friction mu_s_pw on the inclined-plane slip test."""
from ..benches import slip
from ..data import measurement
from .bench_env import BenchEnv


class SlipEnv(BenchEnv):
    """Target: the measured slip angle, 37.04 deg (or `target=` in deg)."""

    bench = slip
    target_default = measurement("slip", "slip_angle")
