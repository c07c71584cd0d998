"""Bad input is a clear Python exception naming the value, never a crash."""

import gymnasium as gym
import numpy as np
import pytest

import neuroretract
from neuroretract import RetractEnv, RetractVectorEnv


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


def _tilt_config(tmp_path):
    cfg = tmp_path / "tilt.toml"
    cfg.write_text('preset = "clinical"\n[task.tilt]\nmax_rad = 0.0873\n')
    return cfg


SHAPES = [(), (1,), (2,), (3,), (1, 1), (1, 2), (2, 1), (3, 1), (1, 3), (3, 2), (2, 3), (6,), (3, 2, 1), (0,), (3, 3)]


@pytest.mark.parametrize("tilt", [False, True])
def test_every_action_shape_but_the_right_ones_is_refused(tmp_path, tilt):
    """The single environment takes shape (A,) (and a bare number for one
    action); the vector one (N, A) (and (N,) for one action); every other
    shape is a ValueError naming it, the environment untouched."""
    cfg = _tilt_config(tmp_path) if tilt else None
    a_dim = 2 if tilt else 1
    env = RetractEnv(config=cfg, preset=None if tilt else "clinical")
    env.reset(seed=0)
    for shape in SHAPES:
        ok = shape == (a_dim,) or (a_dim == 1 and shape == ())
        a = np.zeros(shape)
        if ok:
            env.step(a)
        else:
            with pytest.raises(ValueError, match="action = "):
                env.step(a)
    n = 3
    venv = RetractVectorEnv(n, config=cfg, preset=None if tilt else "clinical")
    venv.reset(seed=0)
    accepted = {(n, a_dim)} | ({(n,)} if a_dim == 1 else set())
    for shape in SHAPES:
        a = np.zeros(shape)
        if shape in accepted:
            venv.step(a)
        else:
            with pytest.raises(ValueError, match=r"actions: shape \[" + ", ".join(map(str, shape))):
                venv.step(a)


def test_a_nan_tilt_is_a_fault_counted_like_a_nan_speed(tmp_path):
    env = RetractEnv(config=_tilt_config(tmp_path))
    env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, 0.5]))
    tilt_before = obs[-2]
    obs, r, term, trunc, info = env.step(np.array([0.5, np.nan]))
    assert info["fault"] == "nan_action", info
    assert obs[-2] == tilt_before, "the tilt is held"
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    assert env.episode["nan_actions"] == 1
    venv = RetractVectorEnv(2, config=_tilt_config(tmp_path))
    venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.array([[0.5, 0.0], [0.5, np.nan]]))
    codes = info["fault_code"]
    assert codes[0] == 0 and neuroretract.FAULTS[codes[1]] == "nan_action", codes


@pytest.mark.parametrize("call,needle,exc", [
    (lambda: RetractEnv().reset(seed=2**70), "seed = 1180591620717411303424", ValueError),
    (lambda: RetractEnv().reset(seed=-1), "seed = -1", ValueError),
    (lambda: RetractEnv().reset(seed=1.5), "seed = 1.5", TypeError),
    (lambda: RetractVectorEnv(3).reset(seed=2**64 - 2), "seed = 18446744073709551614", ValueError),
    (lambda: RetractVectorEnv(2).reset(seed=[0, 2**70]), r"seed\[1\] = ", ValueError),
    (lambda: RetractVectorEnv(2, num_threads=0), "num_threads = 0", ValueError),
    (lambda: RetractVectorEnv(2**70), "num_envs = ", ValueError),
    (lambda: neuroretract._core.train_eval("variational", seed=-1), "seed = -1", ValueError),
    (lambda: neuroretract._core.train_eval("variational", seed=2**64), "seed = 18446744073709551616", ValueError),
    (lambda: neuroretract._core.train_eval("variational", eval_episodes=0), "eval_episodes = 0", ValueError),
    (lambda: neuroretract._core.train_eval("variational", eval_episodes="3"), "eval_episodes = '3'", TypeError),
])
def test_integer_arguments_out_of_range_name_the_argument(call, needle, exc):
    with pytest.raises(exc, match=needle):
        call()
