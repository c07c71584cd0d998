//! `neuroretract urdf-info`: what the co-simulation reads from a URDF, and
//! the blade link's pose at given joint values (default: the start pose).

use std::path::PathBuf;

use serde_json::json;

use crate::arm::{ArmModel, ArmParams, ArmWorld};

/// Options of `urdf-info`.
#[derive(Debug, clap::Args)]
pub struct UrdfInfoArgs {
    /// URDF file (default: the project's `urdf/retractor_arm.urdf`).
    pub path: Option<PathBuf>,
    /// Joint values, rad, comma-separated in chain order (default: the
    /// inverse-kinematics start pose).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub joints: Option<Vec<f64>>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Run `urdf-info`.
pub fn run(args: UrdfInfoArgs) -> anyhow::Result<()> {
    let model = match &args.path {
        Some(path) => ArmModel::load(path)?,
        None => ArmModel::default_arm(),
    };
    let q = match args.joints {
        Some(q) => {
            let n = model.chain.dof();
            if q.len() != n || q.iter().any(|v| !v.is_finite()) {
                return Err(crate::Error::Invalid {
                    field: "--joints".into(),
                    value: format!("{q:?}"),
                    reason: format!(
                        "{n} finite joint values (rad) in chain order: {}",
                        model.joint_names().join(",")
                    ),
                }
                .into());
            }
            q
        }
        None => ArmWorld::new(model.clone(), ArmParams::default())?
            .start_joints_rad()
            .to_vec(),
    };
    let st = model.chain.evaluate(&q);
    let p = st.tool_link_pose.translation.vector;
    let r = st.tool_link_pose.rotation;
    let links: Vec<_> = model
        .robot
        .links
        .iter()
        .map(|l| json!({ "name": l.name, "mass_kg": l.inertial.mass.value }))
        .collect();
    let joints: Vec<_> = model
        .robot
        .joints
        .iter()
        .map(|j| {
            json!({
                "name": j.name,
                "type": format!("{:?}", j.joint_type).to_lowercase(),
                "parent": j.parent.link,
                "child": j.child.link,
                "axis": j.axis.xyz.0,
                "lower": j.limit.lower,
                "upper": j.limit.upper,
                "velocity": j.limit.velocity,
                "effort": j.limit.effort,
            })
        })
        .collect();
    let report = json!({
        "path": model.path.display().to_string(),
        "robot": model.robot.name,
        "links": links,
        "joints": joints,
        "actuated_joints": model.joint_names(),
        "joint_values": q,
        "blade_link_position": [p.x, p.y, p.z],
        "blade_link_quaternion_xyzw": [r.i, r.j, r.k, r.w],
        "blade_face_center": [st.tool_point.x, st.tool_point.y, st.tool_point.z],
        "moving_mass_kg": model.moving_mass_kg(),
    });
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{} ({})", model.robot.name, model.path.display());
        println!("links:");
        for l in &model.robot.links {
            println!("  {:<16} {:>8.4} kg", l.name, l.inertial.mass.value);
        }
        println!("joints (URDF order):");
        for j in &model.robot.joints {
            println!(
                "  {:<14} {:<9} axis {:?} limits [{:+.3}, {:+.3}] vel {:.2} effort {:.1}",
                j.name,
                format!("{:?}", j.joint_type).to_lowercase(),
                j.axis.xyz.0,
                j.limit.lower,
                j.limit.upper,
                j.limit.velocity,
                j.limit.effort
            );
        }
        println!("joint values (rad): {q:?}");
        println!(
            "blade link position (m): [{:.6}, {:.6}, {:.6}]",
            p.x, p.y, p.z
        );
        println!(
            "blade link quaternion (xyzw): [{:.6}, {:.6}, {:.6}, {:.6}]",
            r.i, r.j, r.k, r.w
        );
    }
    Ok(())
}
