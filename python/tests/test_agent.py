"""load_agent: the numpy policy acts like the Rust agent."""

import gymnasium as gym
import numpy as np
import pytest

import neuroretract
from neuroretract import _core, load_agent
from conftest import run_cli


@pytest.mark.parametrize("preset", ["paper", "variational"])
def test_numpy_policy_matches_rust_policy(run_dirs, preset):
    agent = load_agent(run_dirs[preset])
    assert agent.output == {"paper": "relu_clamp", "variational": "tanh_scaled"}[preset]
    assert agent.hidden == {"paper": [10, 10, 10], "variational": [32, 32]}[preset]
    rng = np.random.default_rng(0)
    obs = np.concatenate([
        rng.uniform(-0.2, 1.5, size=(3000, agent.obs_dim)),
        rng.normal(0.0, 5.0, size=(1000, agent.obs_dim)),
    ])
    rust_a = _core.policy_actions(str(agent.path), obs)
    np_a = agent.normalised(obs)
    # Not a trivial comparison: the outputs vary over the observations.
    assert np.ptp(rust_a) > 1e-3
    np.testing.assert_allclose(np_a, rust_a, rtol=0, atol=1e-12)
    u = agent(obs)
    assert u.shape == (len(obs), 1)
    np.testing.assert_allclose(u[:, 0], 2 * rust_a - 1, rtol=0, atol=2e-12)
    one = agent(obs[0])
    assert one.shape == (1,) and one[0] == u[0, 0]


def test_perturbed_weights_are_caught(run_dirs):
    """The comparison can fail: a changed weight shows."""
    agent = load_agent(run_dirs["variational"])
    obs = np.random.default_rng(1).uniform(0, 1.2, size=(500, agent.obs_dim))
    rust_a = _core.policy_actions(str(agent.path), obs)
    agent._layers[-1][1][0] += 1e-6  # the output bias: moves every action
    assert np.abs(agent.normalised(obs) - rust_a).max() > 1e-9


@pytest.mark.parametrize("preset", ["paper", "variational"])
def test_agent_episode_matches_cli_eval(cli, run_dirs, preset):
    """The numpy agent driving gymnasium.make on the run's own config gives
    the J of `neuroretract eval --agent RUN`."""
    run = run_dirs[preset]
    agent = load_agent(run)
    assert agent.config_path == run / "config.toml"
    ref = run_cli(cli, "eval", "--agent", str(run), "--seed", "0", "--json")
    env = gym.make("neuroretract/Retract-v0", config=agent.config_path)
    env.reset(seed=0)
    while True:
        _, _, term, trunc, info = env.step(agent(env.unwrapped.features))
        if term or trunc:
            break
    ep = env.unwrapped.episode
    assert ep["steps"] == ref["steps"]
    assert ep["j"] == pytest.approx(ref["J"], rel=1e-9)
    assert info["x_m"] == pytest.approx(ref["x_end"], rel=1e-9)
    assert ep["is_success"] == ref["success"]


def test_load_agent_bad_input(tmp_path, run_dirs):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_agent(tmp_path / "nowhere")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x05\x00")
    with pytest.raises(ValueError, match="bad.safetensors"):
        load_agent(bad)
    trunc = tmp_path / "trunc.safetensors"
    trunc.write_bytes((run_dirs["paper"] / "agent.safetensors").read_bytes()[:200])
    with pytest.raises(ValueError, match="trunc.safetensors"):
        load_agent(trunc)
    with pytest.raises(ValueError, match="reads 2 features"):
        load_agent(run_dirs["paper"])(np.zeros(3))
    with pytest.raises(FileNotFoundError, match="nowhere"):
        _core.policy_actions(str(tmp_path / "nowhere.safetensors"), np.zeros((1, 2)))


def test_a_damaged_checkpoint_is_refused_by_both_loaders(tmp_path, run_dirs):
    # A tensor byte changed after the file was written (its digest no
    # longer matches), and a NaN weight in a file whose digest is recomputed
    # (well-formed, damaged numbers): numpy's loader and the Rust core's
    # refuse both, naming the file.
    from neuroretract._agent import content_digest
    import json
    import struct

    good = (run_dirs["variational"] / "agent.safetensors").read_bytes()
    (n,) = struct.unpack("<Q", good[:8])
    header = json.loads(good[8 : 8 + n])
    assert header["__metadata__"]["content_digest"].startswith("fnv1a64:")
    changed = bytearray(good)
    changed[-3] ^= 0x10
    path = tmp_path / "changed.safetensors"
    path.write_bytes(bytes(changed))
    with pytest.raises(ValueError, match="changed.safetensors.*content_digest"):
        load_agent(path)
    with pytest.raises(ValueError, match="changed.safetensors"):
        _core.policy_actions(str(path), np.zeros((1, 2)))

    body = bytearray(good[8 + n :])
    begin, _ = header["actor.fc1.weight"]["data_offsets"]
    body[begin : begin + 8] = struct.pack("<d", float("nan"))
    meta = header.pop("__metadata__")
    meta["content_digest"] = content_digest(
        (name, t["shape"], bytes(body[t["data_offsets"][0] : t["data_offsets"][1]])) for name, t in header.items()
    )
    text = json.dumps({"__metadata__": meta, **header}).encode()
    text += b" " * (-len(text) % 8)
    path = tmp_path / "nan.safetensors"
    path.write_bytes(struct.pack("<Q", len(text)) + text + bytes(body))
    with pytest.raises(ValueError, match="nan.safetensors.*actor.fc1.weight.*finite"):
        load_agent(path)
    with pytest.raises(ValueError, match="nan.safetensors.*actor.fc1.weight.*finite"):
        _core.policy_actions(str(path), np.zeros((1, 2)))
