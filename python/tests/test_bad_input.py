"""Bad input is a clear Python exception naming the value, never a crash."""

import gymnasium as gym
import numpy as np
import pytest

import neuroretract
from neuroretract import RetractEnv


def test_bad_preset():
    with pytest.raises(ValueError, match=r'unknown preset "nope".*clinical-robust'):
        gym.make("neuroretract/Retract-v0", preset="nope")
    with pytest.raises(TypeError, match="preset = 3"):
        gym.make("neuroretract/Retract-v0", preset=3)


def test_missing_config(tmp_path):
    missing = tmp_path / "missing.toml"
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        gym.make("neuroretract/Retract-v0", config=missing)
    with pytest.raises(OSError, match=str(tmp_path)):
        gym.make("neuroretract/Retract-v0", config=tmp_path)  # a directory


@pytest.mark.parametrize("text,needle", [
    ("[task\nv_max_m_s = 1", "bad.toml"),
    ("[task]\nv_max = 0.01\n", "task.v_max"),
    ("[task]\nv_max_m_s = -0.01\n", "task.v_max_m_s"),
    ("[task]\nv_max_m_s = \"fast\"\n", "task.v_max_m_s"),
    ('preset = "nope"\n', "nope"),
    ("[tissue]\nparameter_set = \"unobtainium\"\n", "unobtainium"),
])
def test_bad_config(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=needle):
        gym.make("neuroretract/Retract-v0", config=path)


def test_bad_table_path(tmp_path):
    path = tmp_path / "table.toml"
    path.write_text('preset = "paper"\n[tissue]\ntable_csv = "no/such/table.csv"\n')
    with pytest.raises(FileNotFoundError, match="no/such/table.csv"):
        gym.make("neuroretract/Retract-v0", config=path)


@pytest.mark.parametrize("x", [-0.01, 0.0, float("nan"), float("inf")])
def test_bad_x_desired(x):
    with pytest.raises(ValueError, match=f"x_desired = {x}"):
        gym.make("neuroretract/Retract-v0", x_desired=x)


def test_x_desired_beyond_the_deformation_limit():
    with pytest.raises(ValueError, match="x_desired = 0.05.*deformation limit"):
        gym.make("neuroretract/Retract-v0", x_desired=0.05)
    with pytest.raises(TypeError, match="x_desired = '10mm'"):
        gym.make("neuroretract/Retract-v0", x_desired="10mm")


def test_bad_env_kind_and_render_mode():
    with pytest.raises(ValueError, match="env = 'gpu'"):
        RetractEnv(env="gpu")
    with pytest.raises(ValueError, match="render_mode"):
        RetractEnv(render_mode="human")


def test_bad_actions():
    env = RetractEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.5]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action = "):
        env.step(np.array([0.5, 0.5]))
    with pytest.raises(ValueError, match="action = 'fast'"):
        env.step("fast")
    with pytest.raises(ValueError, match="reset options"):
        env.reset(options={"speed": 1})
    with pytest.raises(ValueError, match="x_desired"):
        env.reset(options={"x_desired": -1.0})


def test_nan_action_is_a_stop_not_a_crash():
    env = RetractEnv()
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.array([np.nan], dtype=np.float32))
    assert info["fault"] == "nan_action" and info["x_m"] == 0.0
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    assert env.episode["nan_actions"] == 1


def test_step_after_the_end():
    env = RetractEnv(config=None, x_desired=0.01)
    env.reset(seed=0)
    while True:
        *_, term, trunc, _ = env.step(np.array([1.0]))
        if term or trunc:
            break
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(np.array([1.0]))
    env.reset()
    env.step(np.array([1.0]))
