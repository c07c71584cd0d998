"""Gymnasium's own checker passes, with every warning an error."""

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import neuroretract

IDS = neuroretract.env_ids()


def test_registered():
    assert IDS == [
        "neuroretract/Retract-v0",
        "neuroretract/RetractArm-v0",
        "neuroretract/Clinical-v0",
        "neuroretract/ClinicalArm-v0",
        "neuroretract/Surgery-v0",
        "neuroretract/SurgeryArm-v0",
    ]
    for env_id in IDS:
        assert env_id in gym.registry


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_no_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id)
        # The checker asks for the unwrapped environment (it warns on a
        # wrapped one); made through gym.make it keeps its spec, so the
        # render-mode and close checks run too.
        check_env(env.unwrapped)
        env.close()


@pytest.mark.parametrize("preset", ["paper", "goal", "robust", "clinical-robust"])
def test_check_env_other_presets(preset):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("neuroretract/Retract-v0", preset=preset)
        check_env(env.unwrapped)


def test_wrapped_env_steps_without_warnings():
    """The passive checker gym.make adds sees nothing to warn about."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("neuroretract/Retract-v0")
        obs, info = env.reset(seed=0)
        for _ in range(5):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert obs.dtype.name == "float32" and obs in env.observation_space
