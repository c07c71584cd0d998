"""The vector environment: parallel results equal serial ones, autoreset as
declared."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import neuroretract
from neuroretract import RetractEnv, RetractVectorEnv


def serial(n, steps, actions, mode, seed, **kwargs):
    """N single environments with Gymnasium's autoreset semantics by hand."""
    envs = [RetractEnv(**kwargs) for _ in range(n)]
    obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])
    pending = [False] * n
    out = []
    for t in range(steps):
        o_t, r_t, te_t, tr_t, j_t, final_t = [], [], [], [], [], []
        for i, e in enumerate(envs):
            if mode is AutoresetMode.NEXT_STEP and pending[i]:
                o, _ = e.reset()
                r, te, tr, j, fin = 0.0, False, False, 0.0, None
            else:
                o, r, te, tr, info = e.step(actions[t, i])
                j, fin = info["j"], None
                if mode is AutoresetMode.SAME_STEP and (te or tr):
                    fin = o
                    o, _ = e.reset()
            pending[i] = te or tr
            o_t.append(o), r_t.append(r), te_t.append(te), tr_t.append(tr), j_t.append(j), final_t.append(fin)
        out.append((np.stack(o_t), np.array(r_t), np.array(te_t), np.array(tr_t), np.array(j_t), final_t))
    return obs, out


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("threads", [1, 2])
def test_parallel_equals_serial_kinematic(mode, threads):
    n, steps = 6, 450  # horizon 200: every env resets at least twice
    rng = np.random.default_rng(0)
    # Mostly forward, sometimes an overshoot-prone full speed: both
    # truncations and terminations happen.
    actions = rng.uniform(-0.2, 1.0, size=(steps, n, 1)).astype(np.float32)
    venv = RetractVectorEnv(n, preset="goal", num_threads=threads, autoreset_mode=mode)
    assert venv.metadata["autoreset_mode"] is mode
    assert venv.num_threads == threads
    obs0, info0 = venv.reset(seed=100)
    ref_obs0, ref = serial(n, steps, actions, mode, 100, preset="goal")
    np.testing.assert_array_equal(obs0, ref_obs0)
    assert obs0.dtype == np.float32 and obs0.shape == (n, 3)
    dones = 0
    for t in range(steps):
        obs, rew, term, trunc, info = venv.step(actions[t])
        r_obs, r_rew, r_term, r_trunc, r_j, r_final = ref[t]
        np.testing.assert_array_equal(obs, r_obs)
        np.testing.assert_array_equal(rew, r_rew)
        np.testing.assert_array_equal(term, r_term)
        np.testing.assert_array_equal(trunc, r_trunc)
        np.testing.assert_array_equal(info["j"], r_j)
        assert info["_j"].all()
        if mode is AutoresetMode.SAME_STEP:
            for i, f in enumerate(r_final):
                assert info["_final_obs"][i] == (f is not None)
                if f is not None:
                    np.testing.assert_array_equal(info["final_obs"][i], f)
                    assert info["_final_info"][i] and info["final_info"]["_j"][i]
                    assert info["final_info"]["j"][i] == r_j[i] > 0
        dones += int((term | trunc).sum())
    assert dones >= 2 * n


def test_parallel_equals_serial_arm():
    n, steps = 2, 25
    rng = np.random.default_rng(1)
    actions = rng.uniform(0.0, 1.0, size=(steps, n, 1))
    venv = RetractVectorEnv(n, env="arm", num_threads=2)
    venv.reset(seed=5)
    _, ref = serial(n, steps, actions, AutoresetMode.NEXT_STEP, 5, env="arm")
    for t in range(steps):
        obs, rew, term, trunc, info = venv.step(actions[t])
        np.testing.assert_array_equal(obs, ref[t][0])
        np.testing.assert_array_equal(rew, ref[t][1])


def test_next_step_autoreset_semantics():
    """NEXT_STEP: the step after a done one is a reset (reward 0, not done,
    the action ignored) with the next seed."""
    venv = RetractVectorEnv(2, autoreset_mode=AutoresetMode.NEXT_STEP)
    venv.reset(seed=0)
    full = np.ones((2, 1))
    for _ in range(500):
        obs, rew, term, trunc, info = venv.step(full)
        if (term | trunc).any():
            break
    # Full admissible speed stops on the target: both run to the horizon.
    assert trunc.all() and not term.any()
    assert info["termination_code"].tolist() == [0, 0]
    assert info["is_success"].all()
    obs, rew, term, trunc, info = venv.step(full)
    assert info["reset"].all() and not (term | trunc).any()
    np.testing.assert_array_equal(rew, 0.0)
    np.testing.assert_array_equal(obs[:, 0], -1.0)  # 2 x / x_d - 1 = -1 after a reset
    np.testing.assert_array_equal(info["j"], 0.0)


def test_eq1_vector_matches_single_eq1():
    venv = RetractVectorEnv(4, preset="goal")
    venv.reset(seed=40)
    js = np.zeros(4)
    done = np.zeros(4, dtype=bool)
    while not done.all():
        obs, rew, term, trunc, info = venv.step(venv.eq1_actions())
        newly = (term | trunc) & ~done
        js[newly] = info["j"][newly]
        done |= term | trunc
    for i in range(4):
        env = gym.make("neuroretract/Retract-v0", preset="goal")
        env.reset(seed=40 + i)
        while True:
            _, _, te, tr, inf = env.step(env.unwrapped.eq1_action())
            if te or tr:
                break
        assert inf["j"] == js[i]


def test_make_vec_uses_the_rust_vector_env():
    venv = gym.make_vec("neuroretract/Retract-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, RetractVectorEnv)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, 2) and venv.single_action_space.shape == (1,)
    assert venv.action_space.shape == (3, 1)
    obs, *_ = venv.step(venv.action_space.sample())
    assert obs in venv.observation_space


def test_unseeded_reset_continues_the_seeds():
    venv = RetractVectorEnv(3, preset="goal")
    venv.reset(seed=10)
    _, info = venv.reset()
    single = [RetractEnv(preset="goal").reset(seed=11 + i)[1]["x_d_m"] for i in range(3)]
    np.testing.assert_array_equal(info["x_d_m"], single)


def test_vector_bad_input():
    with pytest.raises(ValueError, match="num_envs = 0"):
        RetractVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        RetractVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="nope"):
        RetractVectorEnv(2, preset="nope")
    venv = RetractVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions: shape \[3, 1\] for 2 environments"):
        venv.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="3 seeds for 2"):
        venv.reset(seed=[1, 2, 3])


def test_the_gil_is_released_while_stepping():
    """A Python thread runs while the vector arm environment steps: the Rust
    steps run with the GIL released."""
    import sys
    import threading
    import time

    # A thread that notes the time whenever it runs (at most every 0.5 ms).
    seen = []
    stop = threading.Event()

    def note():
        last = 0.0
        while not stop.is_set():
            now = time.perf_counter()
            if now - last > 5e-4:
                seen.append(now)
                last = now

    # The clinical arm: a 1 s step is 1000 physics substeps, about 15 ms;
    # four environments on one thread, about 60 ms a batch.
    venv = RetractVectorEnv(4, env="arm", preset="clinical", num_threads=1)
    venv.reset(seed=0)
    actions = np.full((4, 1), 1.0)
    t = threading.Thread(target=note)
    t.start()
    windows = []
    start = time.perf_counter()
    while time.perf_counter() - start < 0.8 or len(windows) < 5:
        t0 = time.perf_counter()
        venv.step(actions)
        windows.append((t0, time.perf_counter()))
    stop.set()
    t.join()
    # Were the GIL held through a step, the other thread could run only in
    # the switch intervals at its two ends (the holder may yield between
    # reading the clock and calling, and between returning and reading it):
    # never in the step's interior, more than two intervals from either end.
    # Released, the thread runs alongside on the other core (or in the
    # scheduler's slices of this one, however loaded the machine).
    margin = 2.0 * sys.getswitchinterval() + 2e-3
    long = [(a, b) for a, b in windows if b - a > 3.0 * margin]
    assert len(long) >= 3, windows
    inside = sum(any(a + margin < s < b - margin for s in seen) for a, b in long)
    assert inside >= len(long) / 2, (inside, len(long), margin)


@pytest.mark.parametrize("preset", ["variational", "clinical"])
def test_single_and_vector_info_carry_the_same_keys(preset):
    # One field table gives both: the single environment's info at the end
    # of an episode and the vector environment's columns carry the same
    # keys, but for the termination, fault and intervention, which are
    # names in the one and codes (and the reset flag) in the other.
    env = RetractEnv(preset=preset)
    env.reset(seed=0)
    while True:
        _, _, te, tr, single = env.step(env.eq1_action())
        if te or tr:
            break
    venv = RetractVectorEnv(2, preset=preset)
    venv.reset(seed=0)
    _, _, _, _, vec = venv.step(venv.eq1_actions())
    names = {"termination", "fault", "shield_intervention"}
    codes = {"termination_code", "fault_code", "shield_intervention_code", "reset"}
    columns = {k for k in vec if not k.startswith("_")}
    assert set(single) - names == columns - codes
    for k in ("sensed_x_m", "sensed_force_n", "v_m_s", "episode_peak_pressure_pa"):
        assert k in columns
    if preset == "clinical":
        for k in ("ischaemic_dose_min", "peak_load_min", "injury", "completed"):
            assert k in columns and k in single
