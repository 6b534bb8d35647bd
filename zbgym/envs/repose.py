"""Repose-v0: calibrate e_pp, mu_s_pp, mu_r_pp on the angle of repose."""
from ..benches import repose
from ..data import measurement
from .bench_env import BenchEnv


class ReposeEnv(BenchEnv):
    """Target: the measured angle, 17.559 deg (or `target=` in deg). `fidelity` ("paper",
    "fast", "tiny") picks the bench preset; particle-wall values default to the study's
    calibrated ones (override with fixed_parameters=); tolerance defaults to 0.25 deg."""

    bench = repose
    target_default = measurement("repose", "angle_of_repose")

    def __init__(self, fidelity="fast", tolerance=0.25 / 17.559, **kwargs):
        super().__init__(fidelity=fidelity, tolerance=tolerance, **kwargs)
