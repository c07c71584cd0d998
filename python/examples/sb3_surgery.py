"""Stable-Baselines3's TD3 on neuroretract/Surgery-v0, scored with
`neuroretract.bench.score` on the suite's held-out patients beside its
yardsticks (the hold, the best constant action, the rules, the MPC, the
untrained policy and the oracle), as `neuroretract bench` scores any
controller.

    pip install ./python "stable-baselines3>=2.4" torch
    python python/examples/sb3_surgery.py [--deep] [--steps 108000] [--seed 0] [--patients 1000]
        [--png td3.png] [--page td3.md] [--out td3.json]

Not run in CI (torch is too large). Each training episode is a new patient
(an unseeded reset draws one). TD3 sees the float32 features of the
operating room (position over the exposure, force, demand, MAP, time since
the last release, the exposure asked for) with no memory, as our memoryless
agent does. `--deep` trains on assets/surgery_deep.toml, the `surgery-deep`
suite's task.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import gymnasium as gym
import numpy as np

import neuroretract  # noqa: F401  (registers the environments)
from neuroretract import bench

DEEP = pathlib.Path(__file__).resolve().parents[2] / "assets" / "surgery_deep.toml"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=108_000, help="training steps (3600 per procedure)")
    p.add_argument("--deep", action="store_true", help="the deep variant (assets/surgery_deep.toml)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--patients", type=int, default=1000, help="held-out patients scored")
    p.add_argument("--png", help="draw the distribution of J per controller to this file")
    p.add_argument("--page", help="write the scorecard as a results page (Markdown) to this file")
    p.add_argument("--out", help="write the scorecard as JSON to this file")
    args = p.parse_args()

    # Refuse existing outputs before training, not after it.
    for path in (args.png, args.page, args.out):
        if path is not None and pathlib.Path(path).exists():
            p.error(f"{path} exists; remove it first")

    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    kwargs = {"config": str(DEEP)} if args.deep else {}
    env = gym.make("neuroretract/Surgery-v0", **kwargs)
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=300_000,
        learning_starts=5_000,
        batch_size=256,
        gamma=0.99,
        tau=0.005,
        action_noise=NormalActionNoise(np.zeros(1), 0.2 * np.ones(1)),
        policy_kwargs={"net_arch": [64, 64]},
        seed=args.seed,
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    wall = time.perf_counter() - t0

    suite = "surgery-deep" if args.deep else "surgery"
    print(f"TD3 (SB3, nets 64-64), {args.steps} steps in {wall:.0f} s, scored on {suite}:")
    bench.score(model, suite=suite, patients=args.patients, name="TD3 (SB3)", png=args.png,
                out=args.out, page=args.page)


if __name__ == "__main__":
    main()
