"""Repose-v0: calibrate e_pp, mu_s_pp, mu_r_pp on the angle of repose."""
from ..benches import repose
from ..data import measurement
from .bench_env import BenchEnv

TOLERANCE_DEG = 0.25  # the default tolerance, in deg whatever the target


class ReposeEnv(BenchEnv):
    """Target: the measured angle, 17.559 deg (or `target=` in deg). `fidelity` ("paper",
    "fast", "tiny") picks the bench preset; particle-wall values default to the study's
    calibrated ones (override with fixed_parameters=); tolerance defaults to 0.25 deg."""

    bench = repose
    target_default = measurement("repose", "angle_of_repose")

    def __init__(self, fidelity="fast", tolerance=None, absolute_tolerance=None, **kwargs):
        if tolerance is None and absolute_tolerance is None:
            absolute_tolerance = TOLERANCE_DEG
        super().__init__(fidelity=fidelity, tolerance=0.01 if tolerance is None else tolerance,
                         absolute_tolerance=absolute_tolerance, **kwargs)
