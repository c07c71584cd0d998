"""MuJoCo's step of the project's arm, for a same-day speed comparison.

The scene is the one `benches/arm_episode.rs` times: the project URDF
(`urdf/retractor_arm.urdf`, six revolute joints and the fixed blade), a
40 x 20 x 60 mm, 50 g box fold on a slide along the retraction axis (+Y)
held by a spring, the blade face touching it at (0.35, 0, 0.12) m with the
blade's long edge down, 1 ms steps, gravity -Z, the implicit-fast
integrator. Every 20 ms a damped least-squares resolved-rate law (as the
project's arm runs) sets the joint rates that move the blade face along +Y
at 5 mm/s for 4 s, into the fold; MuJoCo's integrated-velocity servos track
them, and the 20 physics steps between control steps run in MuJoCo's own
loop (`mj_step(nstep=20)`), so Python costs one call per control step. The
script prints the wall time of the 4 s episode, the real-time factor and
the cost per physics step, with the arm held still and with the law.

Run (outside CI; MuJoCo comes from the package index):

    python -m venv /tmp/mj && /tmp/mj/bin/pip install mujoco numpy
    /tmp/mj/bin/python scripts/mujoco_arm_episode.py [--episodes N]

Run it beside `cargo bench --bench arm_episode` on the same idle machine:
the host's speed varies from day to day, the ratio much less.
"""

import argparse
import json
import pathlib
import platform
import time

import mujoco
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
URDF = ROOT / "urdf" / "retractor_arm.urdf"
DT_S = 0.001
TS_S = 0.02
EPISODE_S = 4.0
BLADE_START_M = np.array([0.35, 0.0, 0.12])
SPEED_M_S = 0.005
FOLD_SIZE_M = (0.04, 0.02, 0.06)
FOLD_MASS_KG = 0.05
FOLD_STIFFNESS_N_M = 200.0
# critical damping of the fold's mass on its spring
FOLD_DAMPING_N_S_M = 2.0 * (FOLD_STIFFNESS_N_M * FOLD_MASS_KG) ** 0.5
SERVO_KP_NM_RAD = 2000.0
SERVO_KV_NMS_RAD = 40.0
IK_SEED_RAD = np.array([0.0, 0.4, 1.6, 0.0, 1.1, 0.0])


def arm_spec():
    spec = mujoco.MjSpec.from_file(str(URDF))
    spec.option.timestep = DT_S
    spec.option.gravity = [0.0, 0.0, -9.81]
    # Servo damping on light wrist links needs the implicit integrator.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # The URDF loader fuses fixed links; the blade's box becomes a geom of
    # tool_link. A site marks the blade face centre (blade frame +Y face).
    tool = spec.body("tool_link")
    site = tool.add_site()
    site.name = "blade_face"
    site.pos = [0.0, 0.001, 0.10]
    # The project's arm runs stiff joint velocity servos bounded by the
    # URDF effort; here stiff servos on an integrated velocity reference
    # with joint damping, and gravity compensation.
    for b in spec.bodies:
        b.gravcomp = 1.0
    for j in spec.joints:
        j.damping = [SERVO_KV_NMS_RAD, 0.0, 0.0]
        act = spec.add_actuator()
        act.name = j.name
        act.target = j.name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_intvelocity(kp=SERVO_KP_NM_RAD)
        act.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def solve_start(model, data):
    """Joint angles putting the blade face at the start point, its normal +Y
    and its long edge (blade +Z) down, by damped least squares."""
    data.qpos[:6] = IK_SEED_RAD
    sid = model.site("blade_face").id
    jp = np.zeros((3, model.nv))
    jr = np.zeros((3, model.nv))
    for _ in range(500):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        r = data.site_xmat[sid].reshape(3, 3)
        e_p = BLADE_START_M - data.site_xpos[sid]
        # orientation error: blade +Y to world +Y, blade +Z to world -Z
        e_r = 0.5 * (np.cross(r[:, 1], [0, 1, 0]) + np.cross(r[:, 2], [0, 0, -1]))
        e = np.concatenate([e_p, e_r])
        if np.linalg.norm(e) < 1e-10:
            break
        mujoco.mj_jacSite(model, data, jp, jr, sid)
        j = np.vstack([jp[:, :6], jr[:, :6]])
        dq = j.T @ np.linalg.solve(j @ j.T + 1e-6 * np.eye(6), e)
        data.qpos[:6] += dq
    return data.qpos[:6].copy()


def build():
    spec = arm_spec()
    model = spec.compile()
    data = mujoco.MjData(model)
    q0 = solve_start(model, data)
    # The fold: its near face at the blade face, on a slide along +Y.
    fold = spec.worldbody.add_body()
    fold.name = "fold"
    fold.pos = BLADE_START_M + np.array([0.0, 0.5 * FOLD_SIZE_M[1], 0.0])
    slide = fold.add_joint()
    slide.type = mujoco.mjtJoint.mjJNT_SLIDE
    slide.axis = [0.0, 1.0, 0.0]
    slide.stiffness = [FOLD_STIFFNESS_N_M, 0.0, 0.0]
    slide.damping = [FOLD_DAMPING_N_S_M, 0.0, 0.0]
    slide.range = [0.0, 0.02]
    slide.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    g = fold.add_geom()
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = [0.5 * s for s in FOLD_SIZE_M]
    g.mass = FOLD_MASS_KG
    # The fold touches the blade only (as the project's blade-fold pair):
    # bit 2 is the blade's and the fold's, bit 1 the links'.
    g.contype = 2
    g.conaffinity = 2
    for geom in spec.body("tool_link").geoms:
        if geom.type == mujoco.mjtGeom.mjGEOM_BOX:
            geom.contype = 3
            geom.conaffinity = 3
    model = spec.compile()
    return model, q0


def episode(model, data, q0, control):
    mujoco.mj_resetData(model, data)
    data.qpos[:6] = q0
    data.act[:6] = q0
    mujoco.mj_forward(model, data)
    sid = model.site("blade_face").id
    jp = np.zeros((3, model.nv))
    jr = np.zeros((3, model.nv))
    substeps = round(TS_S / DT_S)
    control_steps = round(EPISODE_S / TS_S)
    v = np.array([0.0, SPEED_M_S if control else 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(control_steps):
        mujoco.mj_jacSite(model, data, jp, jr, sid)
        j = np.vstack([jp[:, :6], jr[:, :6]])
        data.ctrl[:6] = j.T @ np.linalg.solve(j @ j.T + 1e-6 * np.eye(6), v)
        mujoco.mj_step(model, data, nstep=substeps)
    steps = control_steps * substeps
    return steps, data.site_xpos[sid][1], data.qpos[6]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument(
        "--json",
        action="store_true",
        help="end with one JSON line of the medians (what `experiments arm_speed` reads)",
    )
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error(f"--episodes: must be at least 1, got {args.episodes}")
    medians_ms = {}
    model, q0 = build()
    data = mujoco.MjData(model)
    print(f"MuJoCo {mujoco.__version__}: nq {model.nq}, nbody {model.nbody}, ngeom {model.ngeom}")
    for control in (False, True):
        episode(model, data, q0, control)
        best = []
        for _ in range(args.episodes):
            t = time.perf_counter()
            steps, y, fold = episode(model, data, q0, control)
            best.append(time.perf_counter() - t)
        wall = float(np.median(best))
        medians_ms["law" if control else "held"] = wall * 1e3
        label = "with the resolved-rate law" if control else "held still"
        print(
            f"{label}: {wall * 1e3:.2f} ms per 4 s episode (median of {args.episodes}), "
            f"{EPISODE_S / wall:.0f}x real time, {wall / steps * 1e6:.2f} us per step; "
            f"blade at y {y * 1e3:.2f} mm, fold at {fold * 1e3:.2f} mm, contacts {data.ncon}"
        )
    if args.json:
        print(json.dumps({
            "mujoco": mujoco.__version__,
            "python": platform.python_version(),
            "episodes": args.episodes,
            "held_still_ms": medians_ms["held"],
            "resolved_rate_ms": medians_ms["law"],
        }))


if __name__ == "__main__":
    main()
