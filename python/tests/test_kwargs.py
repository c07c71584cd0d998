"""The keyword arguments: preset, config (TOML), x_desired; the defaults of
each registered id; spaces and info keys."""

import gymnasium as gym
import numpy as np
import pytest

import neuroretract
from conftest import REPO


@pytest.mark.parametrize("env_id,preset,dim", [
    ("neuroretract/Retract-v0", "variational", 2),
    ("neuroretract/RetractArm-v0", "variational", 2),
    ("neuroretract/Clinical-v0", "clinical", 5),
    ("neuroretract/ClinicalArm-v0", "clinical", 5),
])
def test_defaults(env_id, preset, dim):
    env = gym.make(env_id)
    u = env.unwrapped
    assert u.preset == preset
    assert env.observation_space.shape == (dim,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (1,)
    assert env.action_space.low[0] == -1 and env.action_space.high[0] == 1
    assert u.task["env"] == ("arm" if "Arm" in env_id else "kinematic")


def test_preset_kwarg():
    assert gym.make("neuroretract/Retract-v0", preset="paper").unwrapped.task["action_scaling"] == "range"
    goal = gym.make("neuroretract/Retract-v0", preset="goal")
    assert goal.observation_space.shape == (3,)
    clinical = gym.make("neuroretract/Retract-v0", preset="clinical")
    assert clinical.unwrapped.task["ts_s"] == 1.0 and clinical.observation_space.shape == (5,)
    # The Clinical ids take other presets too.
    assert gym.make("neuroretract/Clinical-v0", preset="clinical-robust").unwrapped.preset == "clinical-robust"


def test_config_kwarg(tmp_path):
    cfg = tmp_path / "slow.toml"
    cfg.write_text("[task]\nv_max_m_s = 0.02\nhorizon_steps = 50\n")
    env = gym.make("neuroretract/Retract-v0", config=cfg)
    assert env.unwrapped.task["v_max_m_s"] == 0.02
    env.reset(seed=0)
    steps = 0
    while True:
        *_, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        steps += 1
        assert info["v_cmd_m_s"] <= 0.02
        if term or trunc:
            break
    assert steps == 50 and trunc
    # The file's own preset key wins over the default.
    cfg2 = tmp_path / "goal.toml"
    cfg2.write_text('preset = "goal"\n')
    assert gym.make("neuroretract/Retract-v0", config=str(cfg2)).unwrapped.preset == "goal"


def test_paper_preset_from_any_directory(tmp_path, monkeypatch):
    """The paper preset's force table is packaged: it loads outside the repo."""
    monkeypatch.chdir(tmp_path)
    env = gym.make("neuroretract/Retract-v0", preset="paper")
    env.reset(seed=0)
    *_, info = env.step(np.array([0.0], dtype=np.float32))
    assert info["force_n"] > 0


def test_paper_config_file_from_any_directory(tmp_path, monkeypatch):
    """A config file naming the default table path (a paper run's
    config.toml does) also loads outside the repository."""
    monkeypatch.chdir(tmp_path)
    for text in ('preset = "paper"\n',
                 'preset = "paper"\n[tissue]\ntable_csv = "assets/ogden_miller_chinzei.csv"\n'):
        (tmp_path / "paper.toml").write_text(text)
        env = gym.make("neuroretract/Retract-v0", config="paper.toml")
        assert env.unwrapped.preset == "paper"
        env.reset(seed=0)


def test_packaged_table_is_the_repository_asset():
    from neuroretract._common import PACKAGED_TABLE
    with open(PACKAGED_TABLE, "rb") as f:
        assert f.read() == (REPO / "assets" / "ogden_miller_chinzei.csv").read_bytes()


def test_x_desired_kwarg():
    env = gym.make("neuroretract/Retract-v0", x_desired=0.0075)
    _, info = env.reset(seed=0)
    assert info["x_d_m"] == 0.0075
    # Goal preset draws targets: x_desired fixes it.
    env = gym.make("neuroretract/Retract-v0", preset="goal", x_desired=0.006)
    for s in range(3):
        assert env.reset(seed=s)[1]["x_d_m"] == 0.006
    # reset(options=...) aims one episode elsewhere.
    assert env.reset(seed=0, options={"x_desired": 0.011})[1]["x_d_m"] == 0.011


def test_action_mapping_is_the_tasks_scaling():
    """u in [-1, 1] is a = (u + 1) / 2 on the task's own scaling."""
    env = gym.make("neuroretract/Retract-v0", preset="paper")  # range: v = a v_max
    env.reset(seed=0)
    u = env.unwrapped
    vmax = u.task["v_max_m_s"]
    for a in (0.0, 0.25, 0.5, 1.0):
        assert u.speed_of_action(2 * a - 1) == pytest.approx(a * vmax, rel=1e-15)
    assert u.speed_of_action(3.0) == vmax  # clipped to the action range
    env = gym.make("neuroretract/Retract-v0")  # target_fraction
    env.reset(seed=0)
    u = env.unwrapped
    assert u.speed_of_action(1.0) == pytest.approx(min(0.05, 0.010 / 0.02))
    assert u.speed_of_action(-1.0) == 0.0


def test_info_keys():
    env = gym.make("neuroretract/Retract-v0")
    _, info = env.reset(seed=0)
    assert {"seed", "x_d_m", "j_star"} <= set(info)
    *_, info = env.step(np.array([1.0], dtype=np.float32))
    for k in ("x_m", "force_n", "pressure_pa", "peak_pressure_pa", "cost_j", "j", "v_cmd_m_s",
              "termination", "fault", "shield_intervention", "shield_interventions",
              "shield_retreats", "limit_breaches", "sensed_x_m", "sensed_force_n"):
        assert k in info, k
    assert info["termination"] is None and info["cost_j"] > 0 and info["j"] == info["cost_j"]
    # The cost terms of the step add up to its share of J.
    seen = np.zeros(3)
    for _ in range(60):
        *_, info = env.step(np.array([0.3], dtype=np.float32))
        terms = info["cost_force"] + info["cost_error"] + info["cost_speed"]
        assert terms == pytest.approx(info["cost_j"], rel=1e-12)
        assert min(info["cost_force"], info["cost_error"], info["cost_speed"]) >= 0
        seen += [info["cost_force"], info["cost_error"], info["cost_speed"]]
    assert (seen > 0).all()
    # The clinical task adds its books.
    env = gym.make("neuroretract/Clinical-v0")
    env.reset(seed=0)
    *_, info = env.step(np.array([1.0], dtype=np.float32))
    for k in ("work_s", "lost_time_s", "releases", "infarct_probability", "ischaemic_dose_min", "injury"):
        assert k in info, k
    # Opening (not yet working): each 1 s step loses 1 s; the harm adds up
    # to 3600 s times the infarct probability.
    harm = info["cost_harm_s"]
    assert info["cost_lost_time_s"] == 1.0 and info["work_s"] == 0.0
    for _ in range(200):
        *_, info = env.step(np.array([1.0], dtype=np.float32))
        assert info["cost_lost_time_s"] + info["cost_harm_s"] == info["cost_j"]
        harm += info["cost_harm_s"]
    assert info["work_s"] > 0
    assert harm == pytest.approx(3600.0 * info["infarct_probability"], rel=1e-9, abs=1e-12)


def test_shield_intervention_reported():
    """Full speed on the paper preset (range scaling) overshoots unless
    stopped; the shield and the termination show in info."""
    env = gym.make("neuroretract/Retract-v0", preset="clinical")
    env.reset(seed=0)
    seen = set()
    for _ in range(30):
        *_, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        seen.add(info["shield_intervention"])
    assert "pressure" in seen or "retreat" in seen
    assert info["shield_interventions"] >= 1
    env = gym.make("neuroretract/Retract-v0", preset="paper")
    env.reset(seed=0)
    while True:
        *_, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        if term or trunc:
            break
    assert term and info["termination"] == "overshoot" and info["is_success"] is False
