"""The surgery benchmark through Gymnasium: the observation shows the demand
and the arterial line, the info carries the procedure's books."""

import gymnasium as gym
import numpy as np

import neuroretract  # noqa: F401  (registers the ids)


def test_surgery_observation_and_books():
    env = gym.make("neuroretract/Surgery-v0")
    obs, info = env.reset(seed=0)
    assert env.unwrapped.preset == "surgery"
    assert obs.shape == (6,)
    # Feature 2 is the demand (+1 working, -1 pause), feature 3 the mean
    # arterial pressure, (MAP - 85) / 35, feature 5 the exposure over the
    # deepest (10 mm over 10 mm by default: 2 r - 1 = 1).
    assert obs[2] in (-1.0, 1.0)
    assert -1.5 < obs[3] < 1.5
    assert obs[5] == 1.0
    demands, steps = set(), 0
    term = trunc = False
    while not (term or trunc):
        # Hold inside the working window (u = 0 is its lower edge).
        obs, r, term, trunc, info = env.step(np.array([0.2], dtype=np.float32))
        demands.add(float(obs[2]))
        steps += 1
        assert np.isfinite(r)
    # The procedure runs 60 min of 1 s steps and has pauses.
    assert steps == 3600 and term and not trunc
    assert demands == {-1.0, 1.0}
    assert info["completed"]
    assert 0 < info["demand_s"] < 3600
    assert info["lost_time_s"] < 60
    assert info["infarct_criterion"] in (0.0, 1.0)
    assert info["limit_breaches"] == 0
