"""neuroretract.bench.score: a Python policy scored on a suite's held-out
patients as `neuroretract bench` scores a controller."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from neuroretract import bench

from conftest import REPO


def yardstick_file(suite: str) -> dict:
    return json.loads((REPO / "bench" / f"{suite}.json").read_text())


def column(file: dict, name: str) -> dict:
    return next(c for c in file["scores"] if c["yardstick"] == name)


@pytest.mark.parametrize(
    "suite,patients", [("goal", 300), ("clinical", 50), ("surgery-deep", 200)]
)
def test_a_constant_policy_scores_exactly_the_constant_action_yardstick(suite, patients):
    # The best constant action a = k/32 is u = 2a - 1 exactly: the Python
    # policy and the Rust yardstick command the same speeds, so every
    # patient's J is the cached one to the bit.
    file = yardstick_file(suite)
    a = file["params"]["constant_action"]
    u = 2.0 * a - 1.0
    assert 0.5 * (u + 1.0) == a
    card = bench.score(
        lambda obs: np.full(len(obs), u), suite=suite, patients=patients, verbose=False
    )
    cached = column(file, "constant-action")
    mine = card["patient_scores"]
    assert [p["seed"] for p in mine] == list(range(1_000_000, 1_000_000 + patients))
    assert [p["j"] for p in mine] == cached["j"][:patients]
    assert [p["success"] for p in mine] == cached["success"][:patients]
    assert [p["breaches"] for p in mine] == cached["breaches"][:patients]
    assert [p["peak_pressure_pa"] for p in mine] == cached["peak_pressure_pa"][:patients]
    if "lost_s" in cached:
        assert [p["lost_s"] for p in mine] == cached["lost_s"][:patients]
    line = card["controllers"][0]
    ours = next(c for c in card["controllers"] if c["name"] == "constant-action")
    assert line["name"] == "policy" and line["j_mean"] == ours["j_mean"]
    wins = next(w for w in line["wins"] if w["against"] == "constant-action")
    assert (wins["better"], wins["tied"], wins["worse"]) == (0, patients, 0)
    assert [c["name"] for c in card["controllers"][1:]] == bench.yardsticks(suite)


def test_the_command_line_scores_the_yardstick_as_the_file_holds_it(cli):
    # `bench --controller constant-action` runs the yardstick now: the same
    # line as the cached one and as the Python constant policy's.
    file = yardstick_file("surgery")
    u = 2.0 * file["params"]["constant_action"] - 1.0
    out = subprocess.run(
        [str(cli), "bench", "surgery", "--controller", "constant-action", "--patients", "100",
         "--json"],
        cwd=REPO, capture_output=True, text=True, timeout=600, check=True,
    )
    report = json.loads(out.stdout)
    card = bench.score(lambda obs: np.full(len(obs), u), suite="surgery", patients=100,
                       verbose=False)
    run_now = report["controllers"][0]
    assert run_now["name"] == "constant-action (run now)"
    assert run_now["j_mean"] == card["controllers"][0]["j_mean"]
    assert run_now["j_p50"] == card["controllers"][0]["j_p50"]


def test_an_sb3_style_model_is_called_through_predict_deterministically():
    calls = []

    class Model:
        def predict(self, obs, deterministic=False):
            calls.append(deterministic)
            return np.zeros((len(obs), 1), dtype=np.float32), None

    card = bench.score(Model(), suite="seed", patients=5, verbose=False)
    assert calls and all(calls)
    assert card["controllers"][0]["patients"] == 5


def test_the_policy_sees_the_environments_observations():
    seen = []

    def policy(obs):
        seen.append(obs.copy())
        return np.zeros(len(obs))

    bench.score(policy, suite="surgery", patients=3, batch=2, verbose=False)
    assert seen[0].dtype == np.float32 and seen[0].shape[0] == 2
    # Two batches: patients 1000000-1000001, then 1000002 alone.
    assert any(o.shape[0] == 1 for o in seen)
    import gymnasium as gym

    import neuroretract  # noqa: F401

    env = gym.make("neuroretract/Surgery-v0")
    assert seen[0].shape[1] == env.observation_space.shape[0]


def test_the_suites_configuration_is_the_deep_asset():
    # The SB3 example trains on assets/surgery_deep.toml: the suite's task.
    from neuroretract import _core

    asset = _core.resolve_config(config=str(REPO / "assets" / "surgery_deep.toml"),
                                 default_preset="surgery")
    assert asset == bench.suite_config("surgery-deep")
    # And Surgery-v0 with no config is the `surgery` suite's task.
    assert _core.resolve_config(preset="surgery") == bench.suite_config("surgery")


@pytest.mark.parametrize(
    "policy,match",
    [
        (lambda obs: np.zeros((len(obs), 3)), r"suite `surgery`, patient seed 1000000, step 0: .*shape \[4, 3\]"),
        (lambda obs: np.zeros(len(obs) + 1), r"shape \[5\] for 4 observations"),
        (lambda obs: "fast", r"step 0: the policy's output is not an array"),
    ],
)
def test_a_policy_of_the_wrong_shape_is_refused_by_suite_seed_and_step(policy, match):
    with pytest.raises(ValueError, match=match):
        bench.score(policy, suite="surgery", patients=4, verbose=False)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_action_is_refused_naming_the_patient_and_step(bad):
    steps = [0]

    def policy(obs):
        u = np.zeros(len(obs))
        if steps[0] == 7:
            u[2] = bad
        steps[0] += 1
        return u

    with pytest.raises(ValueError, match=r"suite `surgery`, patient seed 1000002, step 7: .*not finite"):
        bench.score(policy, suite="surgery", patients=4, verbose=False)


def test_a_policy_that_raises_names_where():
    def policy(obs):
        raise RuntimeError("boom")

    with pytest.raises(ValueError, match=r"suite `goal`, patient seed 1000000, step 0: the policy raised") as e:
        bench.score(policy, suite="goal", patients=2, verbose=False)
    assert isinstance(e.value.__cause__, RuntimeError)


@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        ({"suite": "surgery-deeper"}, ValueError, r"unknown suite .*surgery-deep"),
        ({"suite": "goal", "patients": 0}, ValueError, r"patients = 0"),
        ({"suite": "goal", "patients": True}, TypeError, r"patients = True"),
        ({"suite": "goal", "patients": 1001}, ValueError, r"holds 1000 patients.*recompute=True"),
        ({"suite": "goal", "env": "mujoco"}, ValueError, r"mujoco"),
        ({"suite": "goal", "batch": 0}, ValueError, r"batch = 0"),
        ({"suite": "goal", "recompute": 1}, TypeError, r"recompute = 1"),
    ],
)
def test_bad_arguments_are_refused_before_any_step(kwargs, error, match):
    calls = []

    def policy(obs):
        calls.append(1)
        return np.zeros(len(obs))

    with pytest.raises(error, match=match):
        bench.score(policy, verbose=False, **kwargs)
    assert calls == []


def test_a_policy_that_is_not_callable_is_refused():
    with pytest.raises(TypeError, match="neither callable nor has a predict"):
        bench.score(3.0, suite="goal", patients=2, verbose=False)


def test_the_figure_is_written_and_an_existing_one_kept(tmp_path):
    png = tmp_path / "card.png"
    bench.score(lambda obs: np.zeros(len(obs)), suite="goal", patients=20, png=png,
                verbose=False)
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["card.png"]
    with pytest.raises(ValueError, match="card.png.*force"):
        bench.score(lambda obs: np.ones(len(obs)), suite="goal", patients=20, png=png,
                    verbose=False)
    assert png.read_bytes() == data
    bench.score(lambda obs: np.ones(len(obs)), suite="goal", patients=20, png=png, force=True,
                verbose=False)
    assert png.read_bytes() != data


def test_the_surgery_cost_terms_are_lost_time_and_the_criterions_harm():
    # A patient the best constant action infarcts (by the criterion): over
    # the procedure, cost_harm_s adds up to the harm weight once and
    # cost_lost_time_s to the lost working time, and the episode's J is
    # the bench's.
    import gymnasium as gym

    import neuroretract  # noqa: F401

    file = yardstick_file("surgery-deep")
    col = column(file, "constant-action")
    k = col["infarct_criterion"].index(1.0)
    seed = col["first_seed"] + k
    u = 2.0 * file["params"]["constant_action"] - 1.0
    env = gym.make("neuroretract/Surgery-v0", config=str(REPO / "assets" / "surgery_deep.toml"))
    env.reset(seed=seed)
    harm = lost = 0.0
    while True:
        *_, term, trunc, info = env.step(np.array([u], dtype=np.float32))
        harm += info["cost_harm_s"]
        lost += info["cost_lost_time_s"]
        if term or trunc:
            break
    assert info["infarct_criterion"] == 1.0
    assert harm == pytest.approx(3600.0, rel=1e-12)
    assert lost == pytest.approx(info["lost_time_s"], rel=1e-9, abs=1e-9)
    assert info["j"] == col["j"][k]


def test_the_scorecard_is_written_as_json_and_as_a_results_page(tmp_path):
    out, page = tmp_path / "card.json", tmp_path / "card.md"
    card = bench.score(lambda obs: np.zeros(len(obs)), suite="goal", patients=20, out=out,
                       page=page, command="python score_mine.py", name="mine", verbose=False)
    written = json.loads(out.read_text())
    del card["patient_scores"]
    assert written == card
    text = page.read_text()
    assert text.startswith("# Bench: `goal`\n\nGenerated by `python score_mine.py` at commit `")
    mine = next(c for c in card["controllers"] if c["name"] == "mine")
    mantissa, exponent = f"{mine['j_mean']['value']:.4e}".split("e")
    assert f"| mine | {mantissa}e{int(exponent)} [" in text  # Rust's {:.4e}
    # An existing page is refused before any patient runs, and both files are kept.
    before = (out.read_bytes(), page.read_bytes())
    calls = []
    with pytest.raises(ValueError, match="card.md.*force"):
        bench.score(lambda obs: calls.append(1) or np.ones(len(obs)), suite="goal", patients=20,
                    page=page, verbose=False)
    assert calls == [] and (out.read_bytes(), page.read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["card.json", "card.md"]
