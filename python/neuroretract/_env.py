"""The single environment: a thin :class:`gymnasium.Env` over the Rust core."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from . import _core
from ._common import PACKAGED_TABLE, action_space, check_kwargs, int_arg, observation_space, x_desired_arg

#: The registered ids, with the simulation and the default preset of each.
ENVS = {
    "neuroretract/Retract-v0": ("kinematic", "variational"),
    "neuroretract/RetractArm-v0": ("arm", "variational"),
    "neuroretract/Clinical-v0": ("kinematic", "clinical"),
    "neuroretract/ClinicalArm-v0": ("arm", "clinical"),
    "neuroretract/Surgery-v0": ("kinematic", "surgery"),
    "neuroretract/SurgeryArm-v0": ("arm", "surgery"),
}


def env_ids() -> list[str]:
    """The Gymnasium ids this package registers."""
    return list(ENVS)


class RetractEnv(gym.Env):
    """One retraction: the blade opens a fold of brain tissue to ``x_d``.

    Args:
        env: ``"kinematic"`` (seed Eq. 2) or ``"arm"`` (the rapier arm).
        preset: a task preset (``variational``, ``paper``, ``goal``,
            ``robust``, ``clinical``, ``clinical-robust``, ``surgery``); default
            ``default_preset``.
        config: a TOML file patching the preset, as ``neuroretract eval
            --config`` reads it (its own ``preset`` key wins; a run's
            ``config.toml`` is such a file).
        x_desired: override the target displacement, m.

    Observation: float32 features (``x / x_d``, ``F / F(x_d)``, and per
    task ``x_d / 10 mm`` or the clinical clock features). Action: ``u`` in
    [-1, 1]; ``a = (u + 1) / 2`` is the Rust actor's normalised action,
    mapped to a blade speed by the task's ``action_scaling``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        env: str = "kinematic",
        preset: str | None = None,
        config: Any = None,
        x_desired: float | None = None,
        *,
        default_preset: str = "variational",
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: this environment does not render")
        config, x_desired = check_kwargs(env, preset, config, x_desired)
        self._core = _core.Core(env, preset, config, x_desired, default_preset, PACKAGED_TABLE)
        self.render_mode = None
        self.observation_space = observation_space(self._core.obs_dim)
        self.action_space = action_space(self._core.action_dim)

    # -- Gymnasium API -------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode. ``seed`` fixes every draw (target, tissue, noise,
        the arm's reset); an unseeded reset after a seeded one uses the last
        seed plus 1, as ``neuroretract eval --seed S --episodes N`` does.
        ``options={"x_desired": m}`` aims this episode at another target."""
        if seed is not None:
            seed = int_arg("seed", seed)
        super().reset(seed=seed)
        if seed is None:
            seed = self._core.next_seed
            if seed is None:
                seed = int(self.np_random.integers(0, 2**63))
        x_d = None
        if options:
            unknown = set(options) - {"x_desired"}
            if unknown:
                raise ValueError(f"reset options {sorted(unknown)}: only 'x_desired' (m) is known")
            x_d = options.get("x_desired")
            if x_d is not None:
                x_d = x_desired_arg("options['x_desired']", x_d)
        return self._core.reset(int(seed), x_d)

    def step(self, action):
        """Apply action ``u`` in [-1, 1] (shape (1,)) for one control period;
        with the task's tilt control (``task.tilt.max_rad``) the action is
        ``(u, w)`` (shape (2,)), ``w`` the blade's tilt over its range."""
        return self._core.step(action)

    def close(self):
        pass

    # -- the Rust core's extras ---------------------------------------------

    def eq1_action(self) -> np.ndarray:
        """The action (float64, shape (1,)) whose blade speed is the seed's
        Eq. 1 law's at the current observation, as ``neuroretract eval
        --controller eq1`` commands it (saturated where the law asks for more
        than the action range reaches)."""
        return np.array([self._core.eq1_action()])

    def eq1_speed_m_s(self) -> float:
        """The Eq. 1 law's blade speed at the current observation, m/s."""
        return self._core.eq1_speed_m_s()

    def speed_of_action(self, u: float) -> float:
        """The blade speed (m/s, before the shield) action ``u`` commands now."""
        return self._core.speed_of_action(float(u))

    @property
    def features(self) -> np.ndarray:
        """The current observation in float64 (what the Rust agent reads)."""
        return self._core.features()

    @property
    def episode(self) -> dict:
        """The episode's books: J, return, steps, shield counts, success."""
        return self._core.episode()

    @property
    def preset(self) -> str:
        return self._core.preset

    @property
    def config_toml(self) -> str:
        """The resolved configuration as TOML."""
        return self._core.config_toml

    @property
    def task(self) -> dict:
        """The task's main constants in SI units."""
        c = self._core
        return {
            "preset": c.preset,
            "env": c.env_kind,
            "ts_s": c.ts_s,
            "v_max_m_s": c.v_max_m_s,
            "horizon_steps": c.horizon_steps,
            "pressure_limit_pa": c.pressure_limit_pa,
            "action_scaling": c.action_scaling,
            "clinical": c.is_clinical,
            "x_d_m": c.x_d_m,
        }
