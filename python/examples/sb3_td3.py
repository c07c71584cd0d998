"""Stable-Baselines3's TD3 on neuroretract/Retract-v0, scored as the command
line scores an agent: J / J_eq1, the episode's cost over the Eq. 1 law's on
the same seed (`neuroretract eval --agent RUN` prints it as `J_ratio`).

    pip install ./python "stable-baselines3>=2.4" torch   # SB3 2.4+ speaks Gymnasium 1.x
    python python/examples/sb3_td3.py --steps 60000 [--preset goal] [--seed 0]

Not run in CI (torch is too large). TD3 sees the float32 observation and
acts in [-1, 1], the same action the Rust agent's output maps to.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import neuroretract  # noqa: F401  (registers the environments)


def episode_j(env, act, seed: int) -> tuple[float, bool]:
    """J of one episode with `act(obs, env) -> action`, and its success."""
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, term, trunc, info = env.step(act(obs, env))
        if term or trunc:
            return info["j"], bool(info["is_success"])


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=60_000, help="training steps (200 per episode)")
    p.add_argument("--preset", default="variational")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=5)
    args = p.parse_args()

    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    env = gym.make("neuroretract/Retract-v0", preset=args.preset)
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=200_000,
        learning_starts=1_000,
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

    eval_env = gym.make("neuroretract/Retract-v0", preset=args.preset)
    ratios, successes = [], 0
    for k in range(args.eval_episodes):
        seed = 1000 + k
        j, ok = episode_j(eval_env, lambda o, e: model.predict(o, deterministic=True)[0], seed)
        j_eq1, _ = episode_j(eval_env, lambda o, e: e.unwrapped.eq1_action(), seed)
        ratios.append(j / j_eq1)
        successes += ok
        print(f"seed {seed}: x_d {eval_env.unwrapped.task['x_d_m'] * 1e3:.2f} mm  "
              f"J {j:.4e}  J_eq1 {j_eq1:.4e}  J/J_eq1 {j / j_eq1:.4f}  success {ok}")
    print(f"TD3, {args.steps} steps in {wall:.0f} s on {args.preset}: "
          f"J/J_eq1 median {np.median(ratios):.4f}, worst {max(ratios):.4f}, "
          f"success {successes}/{args.eval_episodes}")


if __name__ == "__main__":
    main()
