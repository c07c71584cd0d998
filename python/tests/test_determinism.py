"""reset(seed=...) makes an episode a pure function of the seed and actions."""

import gymnasium as gym
import numpy as np
import pytest


def trajectory(env_id, seed, steps, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1234)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, size=1).astype(np.float32))
        out.append(np.concatenate([obs, [r, info["pressure_pa"], info["j"]]]))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return out


@pytest.mark.parametrize("env_id,kwargs,steps", [
    ("neuroretract/Retract-v0", {"preset": "robust"}, 500),
    ("neuroretract/RetractArm-v0", {"preset": "robust"}, 30),
    ("neuroretract/Clinical-v0", {"preset": "clinical-robust"}, 60),
    ("neuroretract/Surgery-v0", {}, 200),
])
def test_same_seed_same_trajectory(env_id, kwargs, steps):
    a = trajectory(env_id, 3, steps, **kwargs)
    b = trajectory(env_id, 3, steps, **kwargs)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c = trajectory(env_id, 4, steps, **kwargs)
    # A randomised preset: another seed is another tissue and noise.
    assert any(not np.array_equal(x, y) for x, y in zip(a, c))


def test_reset_reuses_nothing():
    env = gym.make("neuroretract/Retract-v0")
    o1, _ = env.reset(seed=0)
    o1c = o1.copy()
    o2, *_ = env.step(np.array([1.0], dtype=np.float32))
    assert o1 is not o2
    np.testing.assert_array_equal(o1, o1c)


def test_unseeded_first_reset_is_random():
    xs = {gym.make("neuroretract/Retract-v0", preset="goal").reset()[1]["x_d_m"] for _ in range(5)}
    assert len(xs) > 1
