"""The Optuna study: trials call the Rust trainer in-process, two worker
processes share one SQLite study, and a trial's score is what the Rust
trial (and the `sweep` command) measures for the same settings."""

from __future__ import annotations

import json
import subprocess
import sys

import optuna
import pytest

import neuroretract
from neuroretract import _core

from conftest import REPO

FAST = {"train.max_episodes": 15, "train.stop_eval_j_ratio": 0.5}


def test_train_eval_is_the_rust_trial_and_is_deterministic():
    a = _core.train_eval("variational", FAST, seed=3, eval_episodes=2)
    b = _core.train_eval("variational", FAST, seed=3, eval_episodes=2)
    assert a["J_ratio"] == b["J_ratio"] and a["success_rate"] == b["success_rate"]
    assert a["train_episodes"] == 15 and a["episodes"] == 2
    assert a["J_ratio"] > 0.9


def test_the_sweep_command_measures_the_same_trial(cli, tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'preset = "variational"\nseeds = [3]\neval_episodes = 2\n[grid]\n'
        '"train.max_episodes" = [15]\n"train.stop_eval_j_ratio" = [0.5]\n'
    )
    out = tmp_path / "out"
    subprocess.run([str(cli), "sweep", "plan", str(sweep), "--out", str(out)], check=True, cwd=REPO)
    line = subprocess.run(
        [str(cli), "sweep", "run", str(out), "--index", "0"],
        check=True, capture_output=True, text=True, cwd=REPO,
    ).stdout
    ran = json.loads(line)
    mine = _core.train_eval("variational", FAST, seed=3, eval_episodes=2)
    assert ran["J_ratio"] == mine["J_ratio"]


def test_bad_overrides_are_value_errors_naming_the_key():
    with pytest.raises(ValueError, match="train.agent.tau"):
        _core.train_eval("variational", {"train.agent.tau": 2.0})
    with pytest.raises(ValueError, match="nope"):
        _core.train_eval("variational", {"task.nope": 1})
    with pytest.raises(ValueError, match="override"):
        _core.train_eval("variational", {"train.agent.tau": [0.1]})


def test_two_workers_share_one_sqlite_study(tmp_path):
    db = tmp_path / "study.db"
    storage = f"sqlite:///{db}"
    space = json.dumps({"train.agent.tau": ["log", 0.002, 0.05]})
    args = [
        sys.executable, "-m", "neuroretract.tune",
        "--preset", "variational", "--storage", storage, "--study-name", "shared",
        "--n-trials", "3", "--eval-episodes", "2",
        "--space", space, "--set", json.dumps(FAST),
    ]
    # The study exists before the workers start (two creating it at once race).
    optuna.create_study(storage=storage, study_name="shared", direction="minimize")
    workers = [
        subprocess.Popen(args + ["--sampler-seed", str(k)], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for k in range(2)
    ]
    outs = [w.communicate(timeout=300) for w in workers]
    for w, (out, err) in zip(workers, outs):
        assert w.returncode == 0, err
        assert json.loads(out.strip().splitlines()[-1])["study"] == "shared"
    study = optuna.load_study(study_name="shared", storage=storage)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 6, [t.state for t in study.trials]
    for t in done:
        assert 0.002 <= t.params["train.agent.tau"] <= 0.05
        assert t.user_attrs["J_ratio"] > 0.9
        # The score is the trial's J_ratio plus the failure penalty.
        penalty = 10.0 * (1.0 - t.user_attrs["success_rate"])
        assert abs(t.value - (t.user_attrs["J_ratio"] + penalty)) < 1e-12
