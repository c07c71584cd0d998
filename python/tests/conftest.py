"""Shared fixtures: the real `neuroretract` command line, found through
NEURORETRACT_BIN (python/ci.sh sets it). A missing binary fails the tests
that need it; it never skips them."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli() -> Path:
    value = os.environ.get("NEURORETRACT_BIN")
    if not value:
        pytest.fail(
            "NEURORETRACT_BIN is not set: build the command line with `cargo build --release` "
            "and point NEURORETRACT_BIN at target/release/neuroretract (python/ci.sh does)"
        )
    path = Path(value)
    if not (path.is_file() and os.access(path, os.X_OK)):
        pytest.fail(f"NEURORETRACT_BIN = {value}: no executable there")
    return path


def run_cli(cli: Path, *args: str, cwd: Path = REPO) -> dict:
    """Run the command line with --json and parse its report."""
    out = subprocess.run(
        [str(cli), *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )
    if out.returncode != 0:
        raise AssertionError(f"{cli} {' '.join(args)} failed ({out.returncode}):\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="session")
def run_dirs(cli, tmp_path_factory) -> dict[str, Path]:
    """Two short training runs by the real trainer: `paper` (the seed's
    10-10-10 ReLU actor, clamped output) and `variational` (32-32, tanh
    output)."""
    dirs = {}
    for preset in ("paper", "variational"):
        out = tmp_path_factory.mktemp(f"run_{preset}")
        subprocess.run(
            [str(cli), "train", "--preset", preset, "--max-episodes", "10", "--seed", "1",
             "--out", str(out), "--force"],
            cwd=REPO, check=True, capture_output=True, timeout=600,
        )
        assert (out / "agent.safetensors").is_file()
        dirs[preset] = out
    return dirs
