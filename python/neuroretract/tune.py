"""Hyperparameter search over ``[train]`` keys with Optuna, the rl-zoo way.

Each trial trains in-process through the Rust trainer
(``neuroretract._core.train_eval``, the GIL released) on one or more seeds
and is scored by the mean ``J / J_eq1`` of the kept agent on its own task,
plus 10 per unit of failed evaluation episodes (a failing agent never wins).
Several worker processes share one study through a storage URL: SQLite on
one machine (``sqlite:///tune.db``), PostgreSQL across machines
(``postgresql://user:pass@host/db``)::

    python -m neuroretract.tune --preset variational --storage sqlite:///tune.db \\
        --study-name tau --n-trials 20 &
    python -m neuroretract.tune --preset variational --storage sqlite:///tune.db \\
        --study-name tau --n-trials 20

The search space (``--space``, JSON) maps dotted keys to
``["float", low, high]``, ``["log", low, high]``, ``["int", low, high]`` or
``["choice", [values]]``; fixed settings go in ``--set`` (JSON, e.g.
``{"train.max_episodes": 200}``).
"""

from __future__ import annotations

import argparse
import json
import sys

from . import _core

#: The default space: the learner's step sizes, target update rate and
#: exploration noise.
DEFAULT_SPACE = {
    "train.agent.actor_adam.lr": ["log", 1e-4, 3e-3],
    "train.agent.critic_adam.lr": ["log", 3e-4, 3e-3],
    "train.agent.tau": ["log", 2e-3, 5e-2],
    "train.noise.sigma": ["float", 0.03, 0.3],
}

#: The score added per unit of failed evaluation episodes.
FAILURE_PENALTY = 10.0


def suggest(trial, space: dict) -> dict:
    """Draw one value per key of ``space`` from an Optuna trial."""
    params = {}
    for key, spec in space.items():
        kind = spec[0]
        if kind == "float":
            params[key] = trial.suggest_float(key, float(spec[1]), float(spec[2]))
        elif kind == "log":
            params[key] = trial.suggest_float(key, float(spec[1]), float(spec[2]), log=True)
        elif kind == "int":
            params[key] = trial.suggest_int(key, int(spec[1]), int(spec[2]))
        elif kind == "choice":
            params[key] = trial.suggest_categorical(key, list(spec[1]))
        else:
            raise ValueError(
                f"--space: key {key!r} has kind {kind!r} "
                "(expected float, log, int or choice)"
            )
    return params


def objective_for(preset: str, seeds, eval_episodes: int, space: dict, fixed: dict):
    """The Optuna objective: mean score over ``seeds``."""

    def objective(trial) -> float:
        overrides = dict(fixed)
        overrides.update(suggest(trial, space))
        scores, ratios, successes = [], [], []
        for seed in seeds:
            r = _core.train_eval(preset, overrides, seed=seed, eval_episodes=eval_episodes)
            ratios.append(r["J_ratio"])
            successes.append(r["success_rate"])
            scores.append(r["J_ratio"] + FAILURE_PENALTY * (1.0 - r["success_rate"]))
        trial.set_user_attr("J_ratio", sum(ratios) / len(ratios))
        trial.set_user_attr("success_rate", sum(successes) / len(successes))
        return sum(scores) / len(scores)

    return objective


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m neuroretract.tune", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--preset", default="variational")
    p.add_argument("--storage", default="sqlite:///tune.db", help="Optuna storage URL")
    p.add_argument("--study-name", default="neuroretract")
    p.add_argument("--n-trials", type=int, default=20, help="trials this worker runs")
    p.add_argument("--seeds", default="0", help="comma-separated training seeds per trial")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--space", default=None, help="JSON search space (see the module doc)")
    p.add_argument("--set", dest="fixed", default="{}", help="JSON fixed overrides")
    p.add_argument("--sampler-seed", type=int, default=None)
    a = p.parse_args(argv)
    try:
        import optuna
    except ImportError:
        print("neuroretract.tune needs optuna: pip install optuna", file=sys.stderr)
        return 2
    try:
        space = json.loads(a.space) if a.space else DEFAULT_SPACE
        fixed = json.loads(a.fixed)
        seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
    except (ValueError, json.JSONDecodeError) as e:
        print(f"neuroretract.tune: bad argument: {e}", file=sys.stderr)
        return 2
    if a.n_trials < 1 or not seeds:
        print("neuroretract.tune: --n-trials and --seeds need at least one", file=sys.stderr)
        return 2
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=a.sampler_seed)
    study = optuna.create_study(
        storage=a.storage,
        study_name=a.study_name,
        direction="minimize",
        load_if_exists=True,
        sampler=sampler,
    )
    study.optimize(
        objective_for(a.preset, seeds, a.eval_episodes, space, fixed),
        n_trials=a.n_trials,
    )
    best = study.best_trial
    print(
        json.dumps(
            {
                "study": a.study_name,
                "trials": len(study.trials),
                "best_value": best.value,
                "best_J_ratio": best.user_attrs.get("J_ratio"),
                "best_params": best.params,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
