"""Score a policy on a benchmark suite beside the suite's yardsticks, as
``neuroretract bench SUITE`` does on the command line::

    import numpy as np
    from neuroretract import bench

    card = bench.score(lambda obs: np.zeros(len(obs)), suite="surgery-deep")
    card["controllers"][0]["j_mean"]["value"]   # the policy's mean J, s

    # A Stable-Baselines3 model (its ``predict``, deterministic):
    card = bench.score(model, suite="surgery-deep", patients=1000)

The policy sees what the Gymnasium environments show (a ``B x obs_dim``
float32 batch of observations, one row per patient) and returns one action
per row in ``[-1, 1]`` (``B`` or ``B x action_dim`` numbers), mapped to the
blade as the environments map it. The patients are the suite's held-out
ones (episode seeds from 1000000); the yardsticks' scores on them are read
from the repository's ``bench/SUITE.json`` (``recompute=True`` scores them
again). The scorecard is the command line's JSON report as a dict.
"""

from __future__ import annotations

import json
import sys
from typing import Any, Callable

from . import _core

#: The suites, in the command line's order.
SUITES = tuple(_core.bench_suites())


def yardsticks(suite: str) -> list[str]:
    """The yardsticks ``suite`` is scored against, in the scorecard's order
    (the oracle last, on the surgery suites: it is solved for the first 50
    held-out patients only)."""
    return list(_core.bench_yardsticks(suite))


def suite_config(suite: str) -> str:
    """The configuration of ``suite``'s task as TOML: write it to a file and
    pass ``config=`` to ``gym.make`` to train on the suite's task."""
    return _core.bench_suite_config(suite)


def _command_line() -> str:
    """This process's command line, as a results page names it."""
    return " ".join(["python", *sys.argv]) if sys.argv and sys.argv[0] else "python"


def _batch_policy(policy: Any) -> Callable:
    predict = getattr(policy, "predict", None)
    if callable(predict):
        # Stable-Baselines3: predict(obs, deterministic=True) -> (actions, state).
        return lambda obs: predict(obs, deterministic=True)[0]
    if callable(policy):
        return policy
    raise TypeError(
        f"policy: a {type(policy).__name__} is neither callable nor has a predict method "
        "(pass a function of a batch of observations or a Stable-Baselines3 model)"
    )


def score(
    policy: Any,
    suite: str = "surgery-deep",
    patients: int | None = None,
    env: str = "kinematic",
    *,
    batch: int | None = None,
    recompute: bool = False,
    name: str = "policy",
    png: str | None = None,
    force: bool = False,
    verbose: bool = True,
    out: str | None = None,
    page: str | None = None,
    command: str | None = None,
) -> dict:
    """Score ``policy`` on the first ``patients`` held-out patients of
    ``suite`` (default 1000 in the kinematic model, 20 through the arm) and
    return the scorecard: the policy first, then every yardstick, each with
    its mean and p05/p50/p95 ``J`` (bootstrap 95% intervals), success, harm,
    breaches, lost time and per-patient wins against every yardstick; and
    under ``"patient_scores"`` the policy's score on each patient (its seed,
    ``j``, ``success``, ``lost_s``, the infarct probabilities, ``breaches``
    and ``peak_pressure_pa``).

    ``batch`` patients (default 1000) step together, one policy call per
    control step. Prints the scorecard's table unless ``verbose=False``.
    ``png`` draws the distribution of ``J`` per controller to that file
    (an existing file only with ``force=True``). ``out`` writes the
    scorecard as JSON (the command line's ``--out``) and ``page`` as a
    results page in Markdown (``--page``) naming ``command`` (default: this
    process's command line) and the commit; an existing file is kept unless
    ``force=True``, and every output is checked before any patient runs.
    Raises ``ValueError`` naming the suite, the patient's seed and the step
    for an output of the wrong shape or a non-finite action.
    """
    for key, value in (("recompute", recompute), ("force", force)):
        if not isinstance(value, bool):
            raise TypeError(f"{key} = {value!r}: expected a bool")
    text, table, per_patient = _core.bench_score(
        suite, _batch_policy(policy), patients, env, batch, recompute, str(name),
        None if png is None else str(png), force,
        None if out is None else str(out), None if page is None else str(page),
        command if command is not None else _command_line(),
    )
    if verbose:
        print(table, end="")
    card = json.loads(text)
    card["patient_scores"] = json.loads(per_patient)
    return card


__all__ = ["SUITES", "score", "suite_config", "yardsticks"]
