"""Drop-v0: calibrate the particle-wall restitution e_pw on the drop test."""
from ..benches import drop
from ..data import measurement
from .bench_env import BenchEnv

TARGETS = {"mean": ("drop", "rebound_height_mean"), "max": ("drop", "rebound_height_max")}


class DropEnv(BenchEnv):
    """target: "mean" (default: 4.69 mm, the mean of the five measured rebounds), "max"
    (6.0 mm, the largest, which the study calibrated against) or a number in mm."""

    bench = drop

    def __init__(self, target="mean", **kwargs):
        if isinstance(target, str):
            if target not in TARGETS:
                raise ValueError(f"target must be 'mean', 'max' or a number of mm, got {target!r}")
            self.target_choice = target
            target = measurement(*TARGETS[target])
        else:
            self.target_choice = "value"
        super().__init__(target=target, **kwargs)
