"""Eq. 1 through gymnasium.make gives the trajectory and J that the real
`neuroretract eval --controller eq1` gives for the same seed."""

import gymnasium as gym
import numpy as np
import pytest

import neuroretract  # noqa: F401  (registers the environments)
from conftest import run_cli


def eq1_episode(env_id, seed, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    core = env.unwrapped
    v_max = core.task["v_max_m_s"]
    xs = []
    # What the command line's shield counts: our interventions, plus the
    # steps where the law asks for more than v_max (the command line sends
    # that speed and the shield clamps it, an `over_speed` intervention; an
    # action in [-1, 1] reaches v_max at most, so ours is not clamped).
    counted = 0
    while True:
        saturated = core.eq1_speed_m_s() > v_max
        _, _, term, trunc, info = env.step(core.eq1_action())
        counted += info["shield_intervention"] is not None or saturated
        xs.append(info["x_m"])
        if term or trunc:
            break
    ep = core.episode
    ep["cli_interventions"] = counted
    return ep, info, xs


CASES = [
    # (env id, gym kwargs, CLI args, seed)
    ("neuroretract/Retract-v0", {}, [], 0),
    ("neuroretract/Retract-v0", {}, [], 7),
    ("neuroretract/Retract-v0", {"x_desired": 0.0125}, ["--x-desired", "0.0125"], 0),
    ("neuroretract/Retract-v0", {"preset": "paper"}, ["--preset", "paper"], 0),
    ("neuroretract/Retract-v0", {"preset": "goal"}, ["--preset", "goal"], 3),
    ("neuroretract/Retract-v0", {"preset": "robust"}, ["--preset", "robust"], 11),
    ("neuroretract/RetractArm-v0", {}, ["--env", "arm"], 0),
    ("neuroretract/RetractArm-v0", {"preset": "robust"}, ["--env", "arm", "--preset", "robust"], 2),
]


@pytest.mark.parametrize("env_id,kwargs,cli_args,seed", CASES)
def test_eq1_matches_cli(cli, env_id, kwargs, cli_args, seed):
    ref = run_cli(cli, "eval", "--controller", "eq1", "--seed", str(seed), "--json", *cli_args)
    ep, last, xs = eq1_episode(env_id, seed, **kwargs)
    assert ep["x_d_m"] == ref["x_d"]
    assert ep["steps"] == ref["steps"]
    # The same floating-point path: J agrees to the last bits.
    assert ep["j"] == pytest.approx(ref["J"], rel=1e-12, abs=0)
    assert ep["j"] == pytest.approx(ref["J_eq1"], rel=1e-12, abs=0)
    assert ep["j_star"] == ref["J_star"]
    assert last["x_m"] == pytest.approx(ref["x_end"], rel=1e-12, abs=1e-15)
    assert ep["is_success"] == ref["success"]
    assert last["termination"] == ref["termination"]
    assert ep["peak_pressure_pa"] == pytest.approx(ref["peak_pressure_Pa"], rel=1e-12)
    assert ep["cli_interventions"] == ref["shield_interventions"]
    assert ep["shield_interventions"] <= ref["shield_interventions"]
    assert ep["shield_retreats"] == ref["shield_retreats"]
    assert ep["limit_breaches"] == ref["limit_breaches"]
    assert ep["episode_return"] == pytest.approx(ref["episode_return"], rel=1e-9, abs=1e-12)
    assert np.all(np.isfinite(xs))


def test_eq1_clinical_matches_cli(cli):
    """The clinical task: 1 s steps, position actions (Eq. 1 through the
    shield, as in the README's clinical table)."""
    ref = run_cli(cli, "eval", "--preset", "clinical", "--controller", "eq1", "--seed", "0", "--json")
    ep, last, _ = eq1_episode("neuroretract/Clinical-v0", 0)
    assert ep["steps"] == ref["steps"]
    assert ep["j"] == pytest.approx(ref["J"], rel=1e-12)
    assert ep["is_success"] == ref["success"]
    assert last["lost_time_s"] == pytest.approx(ref["lost_time_s"], rel=1e-12)
    assert last["infarct_probability"] == pytest.approx(ref["infarct_probability"], rel=1e-9)
    assert last["releases"] == ref["releases"]
    assert ep["peak_pressure_pa"] == pytest.approx(ref["peak_pressure_Pa"], rel=1e-12)
    assert ep["cli_interventions"] == ref["shield_interventions"]
    assert ep["shield_retreats"] == ref["shield_retreats"]


def test_eq1_differs_from_another_controller(cli):
    """The comparison can fail: a constant action does not reproduce Eq. 1."""
    ref = run_cli(cli, "eval", "--controller", "eq1", "--seed", "0", "--json")
    env = gym.make("neuroretract/Retract-v0")
    env.reset(seed=0)
    while True:
        _, _, term, trunc, _ = env.step(np.array([0.2], dtype=np.float32))
        if term or trunc:
            break
    assert env.unwrapped.episode["j"] != pytest.approx(ref["J"], rel=1e-3)


def test_seed_sequence_matches_cli_episodes(cli):
    """reset(seed=s) then reset() is episode s + 1, as `eval --seed s
    --episodes N` seeds its episodes (goal preset: the target is drawn)."""
    env = gym.make("neuroretract/Retract-v0", preset="goal")
    _, i0 = env.reset(seed=20)
    _, i1 = env.reset()
    _, j1 = gym.make("neuroretract/Retract-v0", preset="goal").reset(seed=21)
    assert i1["seed"] == 21 and i1["x_d_m"] == j1["x_d_m"] != i0["x_d_m"]
    ref = run_cli(cli, "eval", "--preset", "goal", "--controller", "eq1", "--seed", "21", "--json")
    assert ref["x_d"] == i1["x_d_m"]
