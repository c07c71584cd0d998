"""Throughput of the Python package against Gymnasium's Pendulum-v1, in one run.

    python python/bench.py [--seconds S]

Prints steps per second of:
  1. Pendulum-v1 through gymnasium.make (the yardstick);
  2. one kinematic environment (neuroretract/Retract-v0) stepped from Python
     through gymnasium.make (target: >= 3x Pendulum-v1);
  3. the vector kinematic environment at N = 256 (target: >= 50x Pendulum-v1);
  4. the vector arm environment on 2 threads against one arm environment
     (target: >= 1.7x), in alternating rounds (median ratio);
  5. neuroretract.bench.score of a Python policy (a numpy MLP, 64-64) on
     1000 surgery patients (target: <= 60 s), and the command line's
     `bench surgery --controller mpc` on the same 1000 (target: <= 30 s;
     NEURORETRACT_BIN or target/release/neuroretract).
Episodes end and reset as they come (the resets are in the figures). The
machine's load average is printed: other work on the cores lowers the
figures, the parallel ones most.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import time

# Run as `python python/bench.py`, this folder would shadow the installed
# package with its sources (which lack the compiled core): drop it.
_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _here]

import gymnasium as gym
import numpy as np

import neuroretract
from neuroretract import RetractVectorEnv


def rate_single(env, action, seconds):
    env.reset(seed=0)
    n = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(100):
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                env.reset()
        n += 100
        t = time.perf_counter()
        if t >= deadline:
            return n / (t - t0)


def rate_vector(venv, seconds):
    venv.reset(seed=0)
    actions = np.full((venv.num_envs, 1), 0.5, dtype=np.float32)
    batches = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(10):
            venv.step(actions)
        batches += 10
        t = time.perf_counter()
        if t >= deadline:
            return batches * venv.num_envs / (t - t0)


def cpu_busy_s() -> float | None:
    """Busy CPU time of the whole machine so far, s (Linux /proc/stat)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except OSError:
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def others_load(busy0, self0, wall0):
    """Cores kept busy by other processes on average since the start."""
    busy1 = cpu_busy_s()
    if busy0 is None or busy1 is None:
        return float("nan")
    t = os.times()
    mine = t.user + t.system - self0
    return max(0.0, (busy1 - busy0) - mine) / (time.perf_counter() - wall0)


def bench_speed():
    """Item 5: a Python policy and a named yardstick on 1000 surgery patients."""
    from neuroretract import bench

    rng = np.random.default_rng(0)
    dim = gym.make("neuroretract/Surgery-v0").observation_space.shape[0]
    w1, w2, w3 = (rng.normal(0, 0.3, s) for s in ((dim, 64), (64, 64), (64, 1)))

    def mlp(obs):
        return np.tanh(np.tanh(np.tanh(obs @ w1) @ w2) @ w3)

    t0 = time.perf_counter()
    bench.score(mlp, suite="surgery", patients=1000, verbose=False)
    t_py = time.perf_counter() - t0
    print(f"bench.score, numpy MLP 64-64, 1000 surgery patients  {t_py:8.1f} s"
          f"  (target <= 60 s)  {'ok' if t_py <= 60 else 'MISSED'}")
    root = pathlib.Path(__file__).resolve().parents[1]
    cli = os.environ.get("NEURORETRACT_BIN", str(root / "target" / "release" / "neuroretract"))
    if not os.access(cli, os.X_OK):
        print(f"bench --controller mpc: no command line at {cli} (cargo build --release)")
        return
    t0 = time.perf_counter()
    subprocess.run([cli, "bench", "surgery", "--controller", "mpc", "--patients", "1000"],
                   cwd=root, check=True, capture_output=True)
    t_cli = time.perf_counter() - t0
    print(f"neuroretract bench surgery --controller mpc, 1000     {t_cli:8.1f} s"
          f"  (target <= 30 s)  {'ok' if t_cli <= 30 else 'MISSED'}")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=3.0, help="time per measurement, s")
    args = p.parse_args()
    s = args.seconds
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    busy0, t0 = cpu_busy_s(), os.times()
    self0, wall0 = t0.user + t0.system, time.perf_counter()

    pend = gym.make("Pendulum-v1")
    r_pend = rate_single(pend, pend.action_space.sample(), s)
    print(f"Pendulum-v1 (gymnasium.make)                 {r_pend:12,.0f} steps/s")

    kin = gym.make("neuroretract/Retract-v0")
    r_kin = rate_single(kin, np.array([0.5], dtype=np.float32), s)
    print(f"Retract-v0, one env (gymnasium.make)         {r_kin:12,.0f} steps/s"
          f"  {r_kin / r_pend:6.1f}x Pendulum (target >= 3x)  {'ok' if r_kin >= 3 * r_pend else 'MISSED'}")

    for threads in (1, 2):
        venv = RetractVectorEnv(256, num_threads=threads)
        r_vec = rate_vector(venv, s)
        label = f"Retract vector, N=256, {threads} thread{'s' if threads > 1 else ' '}"
        verdict = f"(target >= 50x)  {'ok' if r_vec >= 50 * r_pend else 'MISSED'}" if threads == 2 else ""
        print(f"{label:<44} {r_vec:12,.0f} steps/s  {r_vec / r_pend:6.1f}x Pendulum {verdict}")

    # The arm: one environment against the vector one on 2 threads, in
    # alternating rounds, so that load from other processes that comes and
    # goes falls on both alike; the ratio is the median over the rounds.
    arm = gym.make("neuroretract/RetractArm-v0")
    varms = {n: RetractVectorEnv(n, env="arm", num_threads=2) for n in (2, 8)}
    rounds = 5
    singles, ratios = [], {n: [] for n in varms}
    for _ in range(rounds):
        r_arm = rate_single(arm, np.array([0.5], dtype=np.float32), s / rounds)
        singles.append(r_arm)
        for n, venv in varms.items():
            ratios[n].append(rate_vector(venv, s / rounds) / r_arm)
    r_arm = float(np.median(singles))
    print(f"RetractArm-v0, one env (gymnasium.make)      {r_arm:12,.0f} steps/s")
    for n in varms:
        q = float(np.median(ratios[n]))
        rs = " ".join(f"{r:.2f}" for r in ratios[n])
        print(f"RetractArm vector, N={n}, 2 threads           {q * r_arm:12,.0f} steps/s"
              f"  {q:6.2f}x one arm env (target >= 1.7x)  {'ok' if q >= 1.7 else 'MISSED'}"
              f"  (rounds: {rs})")
    bench_speed()
    print(f"load average after: {os.getloadavg()[0]:.2f}; other processes kept "
          f"{others_load(busy0, self0, wall0):.2f} cores busy on average during the run")


if __name__ == "__main__":
    main()
