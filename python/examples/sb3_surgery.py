"""Stable-Baselines3's TD3 on neuroretract/Surgery-v0, scored as
`experiments/src/surgery_learner.rs` scores our agent: the procedure's J (lost
working time plus 1 h per infarct by the criterion, s) on held-out patients
(seeds 1,000,000 on, the same patients as the Rust example's).

    pip install ./python "stable-baselines3>=2.4" torch
    python python/examples/sb3_surgery.py [--deep] [--steps 108000] [--seed 0] [--patients 100]

Not run in CI (torch is too large). Each training episode is a new patient
(an unseeded reset draws one). TD3 sees the five float32 features of the
operating room (position over the exposure, force, demand, MAP, time since
the last release) with no memory, as our memoryless agent does.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import gymnasium as gym
import numpy as np

import neuroretract  # noqa: F401  (registers the environments)

DEEP = pathlib.Path(__file__).resolve().parents[2] / "assets" / "surgery_deep.toml"


def procedure(env, act, seed: int) -> dict:
    """One procedure with `act(obs) -> action`; its closing info."""
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, term, trunc, info = env.step(act(obs))
        if term or trunc:
            return info


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=108_000, help="training steps (3600 per procedure)")
    p.add_argument("--deep", action="store_true", help="the deep variant (assets/surgery_deep.toml)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--patients", type=int, default=100, help="held-out patients scored")
    args = p.parse_args()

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

    eval_env = gym.make("neuroretract/Surgery-v0", **kwargs)
    js, infarcts, lost = [], [], []
    for k in range(args.patients):
        info = procedure(eval_env, lambda o: model.predict(o, deterministic=True)[0], 1_000_000 + k)
        js.append(info["j"])
        infarcts.append(info["infarct_criterion"])
        lost.append(info["lost_time_s"])
    js = np.array(js)
    print(
        f"TD3 (SB3, nets 64-64), {args.steps} steps in {wall:.0f} s on "
        f"{'the deep variant' if args.deep else 'the defaults'}, {args.patients} held-out patients: "
        f"J p05 {np.percentile(js, 5):.0f} s, p50 {np.median(js):.0f} s, p95 {np.percentile(js, 95):.0f} s, "
        f"mean {js.mean():.0f} s; infarct (criterion) {np.mean(infarcts):.3f}; lost mean {np.mean(lost):.0f} s"
    )


if __name__ == "__main__":
    main()
