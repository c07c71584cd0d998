"""The blade's tilt as a second action (`task.tilt.max_rad`): a 2-D action
space, the tilt reaching the map (the observation's end-row imbalance), the
vector environment equal to the single ones, and a wrong shape refused."""

import numpy as np
import pytest

from neuroretract import RetractEnv, RetractVectorEnv

#: 5 deg of tilt; the fold inclined 3 deg (hidden).
TILT_MAX = 0.0873
INCLINE = 0.0524


def tilt_config(tmp_path):
    cfg = tmp_path / "tilt.toml"
    cfg.write_text(
        'preset = "clinical"\n'
        f"[task.tilt]\nmax_rad = {TILT_MAX}\nsurface_incline_rad = {INCLINE}\n"
    )
    return cfg


def test_the_tilt_is_a_second_action_that_evens_the_blade(tmp_path):
    env = RetractEnv(config=tilt_config(tmp_path))
    assert env.action_space.shape == (2,)
    assert env.observation_space.shape == (7,)
    env.reset(seed=0)
    # Open to the window, square: the inclined fold loads the tip.
    for _ in range(120):
        obs, _, term, trunc, _ = env.step(np.array([env.eq1_action()[0], 0.0]))
        assert not (term or trunc)
    square_imbalance = obs[-1]
    assert square_imbalance > 0.1
    # Tilted by minus the incline (w = -INCLINE / TILT_MAX), the ends press alike.
    obs, _, _, _, _ = env.step(np.array([0.0, -INCLINE / TILT_MAX], dtype=np.float32))
    assert abs(obs[-2] + INCLINE / TILT_MAX) < 1e-6  # the tilt feature
    assert abs(obs[-1]) < 1e-6


def test_without_the_tilt_control_the_action_stays_one_number(tmp_path):
    env = RetractEnv(preset="clinical")
    assert env.action_space.shape == (1,)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="one number"):
        env.step(np.array([0.0, 0.5]))
    tilted = RetractEnv(config=tilt_config(tmp_path))
    tilted.reset(seed=0)
    with pytest.raises(ValueError, match="two numbers"):
        tilted.step(np.array([0.0]))


def test_the_vector_environment_tilts_as_the_single_ones(tmp_path):
    cfg = tilt_config(tmp_path)
    n, steps = 3, 40
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.0, 1.0, size=(steps, n, 2))
    venv = RetractVectorEnv(n, config=cfg)
    assert venv.single_action_space.shape == (2,)
    assert venv.action_space.shape == (n, 2)
    vobs, _ = venv.reset(seed=11)
    envs = [RetractEnv(config=cfg) for _ in range(n)]
    sobs = np.stack([e.reset(seed=11 + i)[0] for i, e in enumerate(envs)])
    np.testing.assert_array_equal(vobs, sobs)
    for t in range(steps):
        vobs, vrew, _, _, _ = venv.step(actions[t])
        for i, e in enumerate(envs):
            o, r, _, _, _ = e.step(actions[t, i])
            np.testing.assert_array_equal(vobs[i], o)
            assert vrew[i] == r
    with pytest.raises(ValueError, match=r"expected shape \(3, 2\)"):
        venv.step(np.zeros(n))


def test_an_agent_of_two_actions_acts_in_python_as_in_the_cli(cli, tmp_path):
    """A run trained with the tilt control: its checkpoint holds two
    actions (`act_dim`), the numpy policy gives the Rust policy's (speed,
    tilt) pairs, and it drives the 2-D environment to the J of `eval
    --agent`."""
    import gymnasium as gym
    import subprocess

    from conftest import REPO, run_cli
    from neuroretract import _core, load_agent

    cfg = tmp_path / "tilt_variational.toml"
    cfg.write_text(
        'preset = "variational"\n'
        f"[task.tilt]\nmax_rad = {TILT_MAX}\nsurface_incline_rad = {INCLINE}\n"
    )
    run = tmp_path / "run"
    subprocess.run(
        [str(cli), "train", "--config", str(cfg), "--max-episodes", "10", "--seed", "1",
         "--out", str(run), "--force"],
        cwd=REPO, check=True, capture_output=True, timeout=600,
    )
    agent = load_agent(run)
    assert agent.act_dim == 2 and agent.metadata["act_dim"] == "2"
    obs = np.random.default_rng(2).uniform(-0.2, 1.5, size=(2000, agent.obs_dim))
    rust_a = _core.policy_actions(str(agent.path), obs)
    assert rust_a.shape == (2000, 2)
    np.testing.assert_allclose(agent.normalised(obs), rust_a, rtol=0, atol=1e-12)
    assert np.ptp(rust_a[:, 1]) > 1e-4  # the tilt output varies
    assert agent(obs[0]).shape == (2,) and agent(obs).shape == (2000, 2)

    ref = run_cli(cli, "eval", "--agent", str(run), "--seed", "0", "--json")
    env = gym.make("neuroretract/Retract-v0", config=agent.config_path)
    env.reset(seed=0)
    while True:
        _, _, term, trunc, _ = env.step(agent(env.unwrapped.features))
        if term or trunc:
            break
    ep = env.unwrapped.episode
    assert ep["steps"] == ref["steps"]
    assert ep["j"] == pytest.approx(ref["J"], rel=1e-9)
