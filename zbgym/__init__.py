"""zbgym: DEM calibration of Sichuan pepper granules.

Importing zbgym registers its Gymnasium environments: zbgym/Drop-v0, zbgym/Slip-v0,
zbgym/Roll-v0, zbgym/Repose-v0 (the bench tests) and zbgym/Hopper-v0 (a hopper's design).
"""
__version__ = "0.1.0"

# Default evaluation budgets (max_episode_steps): the study spent 45 simulations on each
# single-parameter test and 32 on the angle of repose; a calibrator should need far fewer.
ENV_IDS = {
    "zbgym/Drop-v0": ("zbgym.envs.drop:DropEnv", 20),
    "zbgym/Slip-v0": ("zbgym.envs.slip:SlipEnv", 20),
    "zbgym/Roll-v0": ("zbgym.envs.roll:RollEnv", 20),
    "zbgym/Repose-v0": ("zbgym.envs.repose:ReposeEnv", 30),
    # A machine-design task: the orifice of a hopper for a target discharge rate.
    "zbgym/Hopper-v0": ("zbgym.envs.hopper:HopperEnv", 20),
}


def register_envs() -> None:
    """Register the environments with Gymnasium; calling it again changes nothing."""
    from gymnasium.envs.registration import register, registry

    for env_id, (entry_point, budget) in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, max_episode_steps=budget)


register_envs()
