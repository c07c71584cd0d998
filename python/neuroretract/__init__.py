"""Gymnasium environments over the neuroretract Rust co-simulation of robotic
brain retraction (kinematic model and rapier arm, Ogden tissue, safety
shield, the clinical task with ischaemia).

Importing the package registers four environments with Gymnasium::

    import gymnasium as gym
    import neuroretract  # registers neuroretract/Retract-v0, ...

    env = gym.make("neuroretract/Retract-v0")

``neuroretract.bench.score(policy, suite="surgery-deep")`` scores a policy
on a benchmark suite's held-out patients beside its yardsticks.

See python/README.md for the spaces, the ``info`` keys and the checkpoint
format.
"""

from . import _core
from ._env import RetractEnv, env_ids
from ._vector import RetractVectorEnv, TERMINATIONS, INTERVENTIONS, FAULTS
from ._agent import Agent, load_agent
from ._register import register_envs
from . import bench

PRESETS = tuple(p.strip() for p in _core.PRESETS.split(","))

register_envs()

__all__ = [
    "RetractEnv",
    "RetractVectorEnv",
    "Agent",
    "load_agent",
    "env_ids",
    "PRESETS",
    "TERMINATIONS",
    "INTERVENTIONS",
    "FAULTS",
    "bench",
]
__version__ = "0.1.0"
