"""Gymnasium environments, one per bench test and a hopper design task (registered by `import zbgym`)."""
from .bench_env import BenchEnv
from .drop import DropEnv
from .hopper import HopperEnv
from .repose import ReposeEnv
from .roll import RollEnv
from .slip import SlipEnv

__all__ = ["BenchEnv", "DropEnv", "HopperEnv", "ReposeEnv", "RollEnv", "SlipEnv"]
