"""Gymnasium environments, one per bench test (registered by `import zbgym`)."""
from .bench_env import BenchEnv
from .drop import DropEnv
from .repose import ReposeEnv
from .roll import RollEnv
from .slip import SlipEnv

__all__ = ["BenchEnv", "DropEnv", "ReposeEnv", "RollEnv", "SlipEnv"]
