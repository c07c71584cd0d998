"""N environments stepped in Rust, in parallel, with the GIL released."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from ._common import PACKAGED_TABLE, action_space, check_kwargs, int_arg, observation_space

#: ``info["termination_code"]`` -> reason (index 0: none).
TERMINATIONS = tuple(_core.TERMINATIONS)
#: ``info["shield_intervention_code"]`` -> what the shield changed (0: nothing).
INTERVENTIONS = tuple(_core.INTERVENTIONS)
#: ``info["fault_code"]`` -> fault (0: none).
FAULTS = tuple(_core.FAULTS)

_MODES = {AutoresetMode.NEXT_STEP: "next_step", AutoresetMode.SAME_STEP: "same_step"}


class RetractVectorEnv(VectorEnv):
    """``num_envs`` retraction environments stepped by a Rust thread pool.

    Sub-environment ``i`` is a :class:`neuroretract.RetractEnv` built from the
    same arguments; ``reset(seed=s)`` seeds it with ``s + i`` (as Gymnasium's
    ``SyncVectorEnv`` does) and each later episode of it with its last seed
    plus 1, so its trajectories equal a single environment's.

    Autoreset: ``NEXT_STEP`` (default, Gymnasium's) or ``SAME_STEP``
    (``autoreset_mode=``); declared in ``metadata["autoreset_mode"]``. Under
    ``SAME_STEP`` the terminal observation is in ``info["final_obs"]`` (a
    float32 array, rows valid where ``info["_final_obs"]``) and the finished
    steps' info in ``info["final_info"]``.

    ``info`` holds one array per key (see python/README.md) and the usual
    ``_key`` masks (all true: every environment reports every key).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        env: str = "kinematic",
        preset: str | None = None,
        config: Any = None,
        x_desired: float | None = None,
        *,
        default_preset: str = "variational",
        num_threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: this environment does not render")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in _MODES:
            raise ValueError(f"autoreset_mode = {autoreset_mode!r}: expected AutoresetMode.NEXT_STEP or SAME_STEP")
        num_envs = int_arg("num_envs", num_envs, 1, 65536)
        if num_threads is not None:
            num_threads = int_arg("num_threads", num_threads, 1, 1024)
        config, x_desired = check_kwargs(env, preset, config, x_desired)
        self._core = _core.VecCore(
            int(num_envs), env, preset, config, x_desired, default_preset, PACKAGED_TABLE,
            num_threads, _MODES[mode],
        )
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.num_envs = int(num_envs)
        self.single_observation_space = observation_space(self._core.obs_dim)
        self.single_action_space = action_space(self._core.action_dim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._masks: dict[int, dict[str, np.ndarray]] = {}
        self._seeds: np.ndarray | None = None

    @property
    def num_threads(self) -> int:
        return self._core.num_threads

    def _with_masks(self, info: dict) -> dict:
        """Add the ``_key`` masks (all true, shared read-only arrays): one
        ``dict.update`` per step once the key set is known."""
        # The key set depends only on the mode and the task: cache by size.
        masks = self._masks.get(len(info))
        if masks is None:
            ones = np.ones(self.num_envs, dtype=bool)
            ones.flags.writeable = False
            masks = {"_" + k: ones for k in info if not k.startswith("_") and "_" + k not in info}
            self._masks[len(info)] = masks
        info.update(masks)
        return info

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError(f"reset options {sorted(options)}: the vector environment takes none")
        if seed is None:
            if self._seeds is None:
                base = int(self.np_random.integers(0, 2**62))
                seeds = [base + i for i in range(self.num_envs)]
            else:
                seeds = None
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            # Environment i takes seed + i: the last must fit in 64 bits.
            seed = int_arg("seed", seed, 0, 2**64 - self.num_envs)
            super().reset(seed=seed)
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            try:
                items = list(seed)
            except TypeError:
                raise TypeError(f"seed = {seed!r}: expected an integer, a list of integers or None") from None
            seeds = [int_arg(f"seed[{i}]", s) for i, s in enumerate(items)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: {len(seeds)} seeds for {self.num_envs} environments")
        obs, info = self._core.reset(seeds)
        self._seeds = np.asarray(self._core.seeds(), dtype=np.uint64)
        return obs, self._with_masks(info)

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float64)
        obs, rew, term, trunc, info = self._core.step(a)
        if "_final_obs" in info:
            # SAME_STEP, as Gymnasium's SyncVectorEnv lays it out: the
            # finished environments' step info under "final_info" (here the
            # step's own arrays, masked by which environments finished).
            done = info["_final_obs"]
            step_info = {k: v for k, v in info.items() if not k.startswith("_") and k != "final_obs"}
            for k in list(step_info):
                step_info["_" + k] = done
            info["final_info"] = step_info
            info["_final_info"] = done
        return obs, rew, term, trunc, self._with_masks(info)

    def eq1_actions(self) -> np.ndarray:
        """Every environment's Eq. 1 action, shape (num_envs, 1)."""
        return self._core.eq1_actions().reshape(self.num_envs, 1)

    @property
    def features(self) -> np.ndarray:
        """Every environment's current observation in float64 (num_envs x dim)."""
        return self._core.features()

    def close_extras(self, **kwargs):
        pass
