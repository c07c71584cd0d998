"""The contact map's shear layer against a finite-element solution.

A rigid, frictionless flat blade (half-width a = 10 mm, the URDF blade's
20 mm across) pressed w0 = 10 um into a fold of depth H (linear elastic,
plane strain across the blade, on a frictionless base, free at its far
sides): scikit-fem, linear triangles refined towards the surface. Prints,
for each depth H and Poisson ratio:

- k_FEM: the layer's stiffness under a blade covering the whole surface
  (Pa/m), the map's local law in the small-strain limit;
- the FEM's force under the 20 mm blade against k_FEM 2a w0: the excess is
  the edges' share, 2 sqrt(k G) w0 in a Pasternak foundation, so the decay
  length that reproduces it is lambda = (F / (k w0) - 2a) / 2;
- lambda / H (the map's `decay_length_over_l0`; default 1/3, Vlasov's
  linear mode);
- the FEM's centre pressure over the mean (a Pasternak strip gives
  1 / (1 + lambda / a); the elastic half-space 2 / pi = 0.64).

    pip install scikit-fem          # 12.0.2 was used
    python scripts/fem_punch.py
    python scripts/fem_punch.py --json bench/results/fem_punch.json [--force]

With `--json`, it also writes the rows as a report (with the command,
commit, machine and date) that `neuroretract bench pages` renders into
`docs/results/pressure_map.md`; an existing file is refused unless
`--force`, and the file is written whole or not at all.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import skfem
from skfem import Basis, ElementTriP1, ElementVector, MeshTri, asm, condense, solve
from skfem.models.elasticity import lame_parameters, linear_elasticity

A_M = 0.010  # blade half-width, m
W0_M = 1e-5  # indentation, m
E_PA = 3.0 * 842.0  # shear modulus of Miller-Chinzei's law times 3; cancels in the ratios


def graded(lo: float, hi: float, fine: float, n: int, at: float) -> np.ndarray:
    """Points from lo to hi, spacing `fine` near `at`, growing geometrically."""
    pts = [at]
    h = fine
    x = at
    while x < hi:
        x = min(hi, x + h)
        pts.append(x)
        h *= 1.06
    x = at
    h = fine
    while x > lo:
        x = max(lo, x - h)
        pts.insert(0, x)
        h *= 1.06
    return np.array(pts)


def layer(H: float, nu: float, half_width: float | None):
    """Total force per unit length (N/m) and the surface pressures (Pa) under
    a punch of `half_width` (None: the whole surface)."""
    W = 8.0 * max(H, A_M) + A_M
    h = 0.1e-3
    # x: fine across the blade and at its edges.
    xs = np.unique(np.concatenate([
        graded(-W, W, h, 0, -A_M),
        graded(-W, W, h, 0, A_M),
        np.arange(-A_M, A_M + 1e-12, h),
    ]))
    xs = xs[np.concatenate([[True], np.diff(xs) > 0.5 * h])]
    ys = -graded(0.0, H, h, 0, 0.0)[::-1]
    ys = np.unique(np.clip(ys, -H, 0.0))
    m = MeshTri.init_tensor(xs, ys)
    e = ElementVector(ElementTriP1())
    ib = Basis(m, e)
    lam, mu = lame_parameters(E_PA, nu)
    K = asm(linear_elasticity(lam, mu), ib)
    top = ib.get_dofs(lambda x: np.isclose(x[1], 0.0))
    bottom = ib.get_dofs(lambda x: np.isclose(x[1], -H))
    if half_width is None:
        punch = top
    else:
        punch = ib.get_dofs(lambda x: np.isclose(x[1], 0.0) & (np.abs(x[0]) <= half_width + 1e-9))
    py = punch.all("u^2")
    by = bottom.all("u^2")
    # One horizontal pin at the base's centre removes the rigid slide.
    centre = ib.get_dofs(lambda x: np.isclose(x[1], -H) & np.isclose(x[0], xs[np.argmin(np.abs(xs))]))
    D = np.unique(np.concatenate([py, by, centre.all("u^1")]))
    u = np.zeros(K.shape[0])
    u[py] = -W0_M
    u = solve(*condense(K, x=u, D=D))
    r = K @ u
    # The fold pushes back: reactions at the punch's vertical dofs.
    f = -r[py]
    xy = ib.doflocs[:, py]
    order = np.argsort(xy[0])
    x, f = xy[0][order], f[order]
    # Nodal force over the node's tributary length: the pressure.
    edges = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
    p = f / np.diff(edges)
    return f.sum(), x, p, W


def commit() -> str:
    """The working tree's commit, `-dirty` when a tracked file outside
    `bench/` differs (as `neuroretract::bench::commit`); "unknown" outside
    a checkout."""
    root = Path(__file__).resolve().parent.parent

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True)
        except (OSError, subprocess.CalledProcessError):
            return None
        return out.stdout.strip()

    head = git("rev-parse", "--short", "HEAD")
    if head is None:
        return "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)bench")
    return f"{head}-dirty" if dirty else head


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cores": cores or 1, "cpu": cpu}


def write_atomic(path: Path, text: str) -> None:
    """`text` at `path`, whole or not at all (a temporary file renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", type=Path, help="also write the rows as a report to this file")
    parser.add_argument("--force", action="store_true", help="write over an existing --json file")
    args = parser.parse_args()
    if args.json is not None and args.json.exists() and not args.force:
        print(f"fem_punch.py: --json {args.json}: already exists; pass --force to write over it", file=sys.stderr)
        sys.exit(2)
    t0 = time.perf_counter()
    rows = []
    print("| H (mm) | nu | k_FEM (Pa/m) | F / (k 2a w0) | lambda (mm) | lambda / H | FEM centre / mean | Pasternak centre / mean at that lambda | FEM edge pressure / centre (0.1 mm from the edge) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for H in (0.020, 0.060):
        for nu in (0.45, 0.49):
            F_wide, _, _, W = layer(H, nu, None)
            k = F_wide / (2.0 * W) / W0_M
            F, x, p, _ = layer(H, nu, A_M)
            lam = (F / (k * W0_M) - 2.0 * A_M) / 2.0
            centre = p[np.argmin(np.abs(x))]
            mean = F / (2.0 * A_M)
            near_edge = p[np.argmin(np.abs(x - (A_M - 1e-4)))]
            print(
                f"| {H * 1e3:.0f} | {nu} | {k:.4g} | {F / (k * 2 * A_M * W0_M):.3f} | {lam * 1e3:.2f} | "
                f"{lam / H:.3f} | {centre / mean:.3f} | {1 / (1 + lam / A_M):.3f} | {near_edge / centre:.2f} |"
            )
            rows.append({
                "layer_depth_m": H,
                "poisson_ratio": nu,
                "force_over_k_2a_w0": F / (k * 2 * A_M * W0_M),
                "decay_length_m": lam,
                "centre_over_mean": centre / mean,
                "foundation_centre_over_mean": 1 / (1 + lam / A_M),
            })
    if args.json is not None:
        report = {
            "provenance": {
                "command": "python " + " ".join(["scripts/fem_punch.py", *sys.argv[1:]]),
                "commit": commit(),
                "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M"),
                "machine": machine(),
            },
            "scikit_fem": skfem.__version__,
            "wall_s": time.perf_counter() - t0,
            "rows": rows,
        }
        write_atomic(args.json, json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
