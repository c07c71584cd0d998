"""A trained agent's policy in numpy, read straight from ``agent.safetensors``.

The file is safetensors: an 8-byte little-endian header length, a JSON
header (tensor name -> dtype, shape, byte offsets; ``__metadata__`` with the
architecture), then the raw little-endian tensor bytes. The policy reads the
``actor.*`` tensors only; see python/README.md for the names.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np

FORMAT = "neuroretract-agent-v1"


class Agent:
    """The greedy policy of a checkpoint as a numpy callable.

    ``agent(obs)`` maps observation features (shape ``(obs_dim,)`` or
    ``(N, obs_dim)``) to the environment's action ``u = 2 a - 1`` in [-1, 1]
    (float64, shape ``(act_dim,)`` or ``(N, act_dim)``), where ``a`` in
    [0, 1] is the Rust actor's output; :meth:`normalised` returns ``a``.
    ``act_dim`` is 1, or 2 for an agent trained with the tilt control (the
    speed's action, then the tilt's, as the environment's 2-D action). Fed the float64
    features (``env.unwrapped.features``), it acts like the Rust agent in
    ``neuroretract eval --agent``.
    """

    def __init__(self, path: Path, weights: list[tuple[np.ndarray, np.ndarray]], metadata: dict):
        self.path = path
        self.metadata = metadata
        self.obs_dim = int(metadata["obs_dim"])
        self.hidden = [int(w) for w in metadata["actor_hidden"].split(",") if w]
        self.output = metadata["actor_output"]
        self.act_dim = int(metadata.get("act_dim", "1"))
        self._layers = weights
        run_config = path.parent / "config.toml"
        #: The run's resolved configuration, if beside the checkpoint (pass it
        #: as ``config=`` to ``gymnasium.make`` to evaluate on its own task).
        self.config_path = run_config if run_config.is_file() else None

    def normalised(self, obs) -> np.ndarray:
        """The actor's output ``a`` in [0, 1], shape ``(N,)`` for ``(N, obs_dim)``
        (``(N, 2)`` for an agent of two actions)."""
        x = np.asarray(obs, dtype=np.float64)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise ValueError(
                f"observation of shape {np.shape(obs)}: the agent {self.path} reads {self.obs_dim} features"
            )
        h = x
        for w, b in self._layers[:-1]:
            h = np.maximum(h @ w.T + b, 0.0)
        w, b = self._layers[-1]
        z = h @ w.T + b
        if self.act_dim == 1:
            z = z[:, 0]
        if self.output == "relu_clamp":
            a = np.clip(z, 0.0, 1.0)
        else:  # tanh_scaled
            a = 0.5 * (np.tanh(z) + 1.0)
        if not single:
            return a
        return a[0:1] if self.act_dim == 1 else a[0]

    def __call__(self, obs) -> np.ndarray:
        a = self.normalised(obs)
        u = 2.0 * a - 1.0
        if self.act_dim > 1 or np.ndim(obs) == 1:
            return u
        return u.reshape(-1, 1)

    def __repr__(self) -> str:
        return f"Agent({str(self.path)!r}, obs_dim={self.obs_dim}, act_dim={self.act_dim}, hidden={self.hidden}, output={self.output!r})"


#: The largest magnitude a checkpoint's number may have (the Rust loaders'
#: ``neuroretract::agent::checkpoint::MAX_ABS_VALUE``).
MAX_ABS_VALUE = 1e30


def read_safetensors(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Every tensor of a safetensors file (float64 only) and its metadata."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such checkpoint (a run folder holds agent.safetensors)") from None
    if len(data) < 8:
        raise ValueError(f"{path}: not a safetensors file ({len(data)} bytes)")
    (n,) = struct.unpack("<Q", data[:8])
    if 8 + n > len(data):
        raise ValueError(f"{path}: not a safetensors file (header of {n} bytes past the end)")
    try:
        header = json.loads(data[8 : 8 + n])
    except ValueError as e:
        raise ValueError(f"{path}: not a safetensors file (header: {e})") from None
    meta = header.pop("__metadata__", None) or {}
    body = memoryview(data)[8 + n :]
    tensors = {}
    for name, t in header.items():
        if t.get("dtype") != "F64":
            raise ValueError(f"{path}: tensor {name!r} is {t.get('dtype')}, expected F64")
        begin, end = t["data_offsets"]
        shape = tuple(t["shape"])
        if not (0 <= begin <= end <= len(body)) or end - begin != 8 * int(np.prod(shape, dtype=np.int64)):
            raise ValueError(f"{path}: tensor {name!r} has offsets {begin}..{end} for shape {shape}")
        tensors[name] = np.frombuffer(body[begin:end], dtype="<f8").reshape(shape).astype(np.float64)
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(~(np.abs(tensors[name]) <= MAX_ABS_VALUE))
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"{path}: tensor {name!r} holds {tensors[name].flat[k]} at element {k}, "
                f"expected finite values of magnitude at most {MAX_ABS_VALUE:g} (no training stores more)"
            )
    recorded = meta.get("content_digest")
    if recorded is not None:
        found = content_digest((name, t["shape"], bytes(body[t["data_offsets"][0] : t["data_offsets"][1]])) for name, t in header.items())
        if found != recorded:
            raise ValueError(f"{path}: metadata 'content_digest' is {recorded!r}, expected {found!r}, the digest of the tensors in the file: they were changed after it was written")
    return tensors, meta


def content_digest(tensors) -> str:
    """The file's content digest as the Rust writer computes it: FNV-1a, 64
    bits, over each tensor's name, shape and bytes in name order (lengths as
    little-endian u64)."""
    h = 0xCBF29CE484222325
    mask = (1 << 64) - 1

    def eat(b: bytes) -> None:
        nonlocal h
        for byte in b:
            h = ((h ^ byte) * 0x100000001B3) & mask

    for name, shape, data in sorted(tensors, key=lambda t: t[0].encode()):
        raw = name.encode()
        eat(struct.pack("<Q", len(raw)) + raw)
        eat(struct.pack("<Q", len(shape)) + b"".join(struct.pack("<Q", d) for d in shape))
        eat(struct.pack("<Q", len(data)) + data)
    return f"fnv1a64:{h:016x}"


def load_agent(run_dir: str | os.PathLike) -> Agent:
    """The policy of a run folder (its ``agent.safetensors``) or of a
    ``.safetensors`` file, as a numpy callable ``obs -> action``."""
    path = Path(run_dir)
    if path.is_dir():
        path = path / "agent.safetensors"
    tensors, meta = read_safetensors(path)
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: metadata 'format' is {meta.get('format')!r}, expected {FORMAT!r}")
    for key in ("obs_dim", "actor_hidden", "actor_output"):
        if key not in meta:
            raise ValueError(f"{path}: metadata {key!r} is missing")
    if meta["actor_output"] not in ("relu_clamp", "tanh_scaled"):
        raise ValueError(f"{path}: metadata 'actor_output' is {meta['actor_output']!r}, expected relu_clamp or tanh_scaled")
    try:
        hidden = [int(w) for w in meta["actor_hidden"].split(",") if w]
        n_in = int(meta["obs_dim"])
    except ValueError:
        raise ValueError(f"{path}: metadata obs_dim {meta['obs_dim']!r} / actor_hidden {meta['actor_hidden']!r} are not integers") from None
    act_dim = meta.get("act_dim", "1")
    if act_dim not in ("1", "2"):
        raise ValueError(f"{path}: metadata 'act_dim' is {act_dim!r}, expected 1 or 2")
    names = [f"fc{i + 1}" for i in range(len(hidden))] + ["act1"]
    widths = hidden + [int(act_dim)]
    layers = []
    for name, n_out in zip(names, widths):
        w = tensors.get(f"actor.{name}.weight")
        b = tensors.get(f"actor.{name}.bias")
        if w is None or b is None:
            missing = f"actor.{name}.weight" if w is None else f"actor.{name}.bias"
            raise ValueError(f"{path}: tensor {missing!r} is missing")
        if w.shape != (n_out, n_in) or b.shape != (n_out,):
            raise ValueError(
                f"{path}: actor.{name} is {w.shape} + {b.shape}, expected ({n_out}, {n_in}) + ({n_out},)"
            )
        layers.append((w, b))
        n_in = n_out
    return Agent(path, layers, meta)
