"""Argument checks shared by the single and the vector environment."""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path

import numpy as np
from gymnasium import spaces

#: The package's copy of the `paper` preset's force table
#: (assets/ogden_miller_chinzei.csv in the repository), used when that
#: relative path does not exist in the working directory.
PACKAGED_TABLE = str(Path(__file__).resolve().parent / "data" / "ogden_miller_chinzei.csv")

#: Observation bound: the features are normalised (about 0-2 in use) but have
#: no bound the environment can guarantee (sensor noise, arm dynamics,
#: user targets), so the Box spans the finite float32 range.
OBS_BOUND = float(np.finfo(np.float32).max)


def check_kwargs(env, preset, config, x_desired):
    """Validate the keyword arguments' types; the values are checked in Rust."""
    if env not in ("kinematic", "arm"):
        raise ValueError(f"env = {env!r}: expected 'kinematic' or 'arm'")
    if preset is not None and not isinstance(preset, str):
        raise TypeError(f"preset = {preset!r}: expected a preset name (str) or None")
    if config is not None:
        if not isinstance(config, (str, os.PathLike)):
            raise TypeError(f"config = {config!r}: expected a path to a TOML file or None")
        config = os.fspath(config)
    if x_desired is not None:
        x_desired = x_desired_arg("x_desired", x_desired)
    return config, x_desired


def x_desired_arg(name: str, value) -> float:
    """``value`` as a target displacement in metres (positive, finite);
    otherwise an error naming the argument."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} = {value!r}: expected a target displacement in metres (float)")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value!r} m: must be a positive, finite target displacement in metres")
    return value


def int_arg(name: str, value, lo: int = 0, hi: int = 2**64 - 1) -> int:
    """``value`` as an int in ``[lo, hi]``; otherwise an error naming the
    argument (``TypeError`` for a non-integer, ``ValueError`` out of range)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} = {value!r}: expected an integer")
    value = int(value)
    if not lo <= value <= hi:
        raise ValueError(f"{name} = {value}: must be an integer from {lo} to {hi}")
    return value


def observation_space(dim: int) -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(dim,), dtype=np.float32)


def action_space(dim: int = 1) -> spaces.Box:
    """The speed in [-1, 1]; with the task's tilt control
    (``task.tilt.max_rad``) also the blade's tilt over its range."""
    return spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
