"""Registration with Gymnasium."""

import gymnasium as gym

from ._env import ENVS


def register_envs() -> None:
    """Register every environment (idempotent)."""
    for env_id, (sim, preset) in ENVS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="neuroretract._env:RetractEnv",
            vector_entry_point="neuroretract._vector:RetractVectorEnv",
            kwargs={"env": sim, "default_preset": preset},
            # The Rust task truncates at its own horizon (task.horizon_steps).
            max_episode_steps=None,
            nondeterministic=False,
        )
