//! The arm description: standard URDF with mass on every moving link, and
//! clear errors naming the file and link for bad descriptions.

use std::path::Path;

use neuroretract::arm::{ArmError, ArmModel, ArmParams, ArmWorld, DEFAULT_URDF, DEFAULT_URDF_PATH};
use rapier3d_urdf::urdf_rs;

#[test]
fn project_urdf_parses_with_urdf_rs_and_every_moving_link_has_mass() {
    let robot = urdf_rs::read_file(DEFAULT_URDF_PATH).expect("urdf-rs reads the file");
    let roots: Vec<_> = robot
        .links
        .iter()
        .filter(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
        .collect();
    assert_eq!(roots.len(), 1, "one root link");
    for j in &robot.joints {
        let link = robot
            .links
            .iter()
            .find(|l| l.name == j.child.link)
            .expect("child exists");
        assert!(
            link.inertial.mass.value > 0.0,
            "link {} has mass",
            link.name
        );
        let i = &link.inertial.inertia;
        assert!(
            i.ixx > 0.0 && i.iyy > 0.0 && i.izz > 0.0,
            "link {} has inertia",
            link.name
        );
        if j.joint_type != urdf_rs::JointType::Fixed {
            assert!(
                j.limit.lower < j.limit.upper && j.limit.velocity > 0.0 && j.limit.effort > 0.0,
                "joint {} limits",
                j.name
            );
        }
    }
    let movable = robot
        .joints
        .iter()
        .filter(|j| j.joint_type == urdf_rs::JointType::Revolute)
        .count();
    assert_eq!(movable, 6, "a 6-DOF arm");
}

#[test]
fn model_finds_the_blade_chain_and_face() {
    let m = ArmModel::default_arm();
    assert_eq!(m.chain.dof(), 6);
    assert_eq!(
        m.chain.segments.last().map(|s| s.child_link.as_str()),
        Some("blade")
    );
    // 20 x 2 x 40 mm plate, face normal along its 2 mm edge.
    assert!((m.blade_size_m[0] - 0.020).abs() < 1e-12 && (m.blade_size_m[2] - 0.040).abs() < 1e-12);
    assert!((m.blade_normal.y - 1.0).abs() < 1e-12);
    let total = m.moving_mass_kg();
    assert!(
        (3.0..8.0).contains(&total),
        "a few kg of moving arm, got {total}"
    );
    // Reach from the shoulder joint to the blade tip at the zero pose.
    let st = m.chain.evaluate(&[0.0; 6]);
    let reach = st.tool_point.z - 0.20 + 0.02;
    assert!((0.5..=0.7 + 1e-9).contains(&reach), "reach {reach}");
}

#[test]
fn jacobian_matches_finite_differences() {
    let m = ArmModel::default_arm();
    let q = [0.3, 0.5, 1.2, -0.4, 0.9, 0.2];
    let st = m.chain.evaluate(&q);
    for i in 0..6 {
        let mut qp = q;
        qp[i] += 1e-7;
        let sp = m.chain.evaluate(&qp);
        let dp = (sp.tool_point - st.tool_point) / 1e-7;
        let dr = (sp.tool_link_pose.rotation * st.tool_link_pose.rotation.inverse()).scaled_axis()
            / 1e-7;
        for k in 0..3 {
            assert!(
                (dp[k] - st.jacobian[(k, i)]).abs() < 1e-6,
                "linear J[{k},{i}]"
            );
            assert!(
                (dr[k] - st.jacobian[(3 + k, i)]).abs() < 1e-6,
                "angular J[{k},{i}]"
            );
        }
    }
}

fn err_of(text: &str) -> ArmError {
    ArmModel::from_urdf_str(text, Path::new("bad.urdf")).expect_err("must be rejected")
}

#[test]
fn missing_file_is_a_read_error_naming_the_file() {
    let e = ArmModel::load("/nonexistent/arm.urdf").expect_err("missing");
    assert!(matches!(e, ArmError::UrdfRead { .. }));
    assert!(e.to_string().contains("/nonexistent/arm.urdf"));
}

#[test]
fn malformed_xml_is_a_parse_error_naming_the_file() {
    let e = err_of("<robot name='x'><link name='a'>");
    assert!(matches!(e, ArmError::UrdfParse { .. }), "{e}");
    assert!(e.to_string().contains("bad.urdf"));
}

#[test]
fn no_blade_link_is_an_error() {
    let e = err_of(&DEFAULT_URDF.replace("\"blade\"", "\"spatula\""));
    assert!(
        matches!(e, ArmError::MissingLink { ref link, .. } if link == "blade"),
        "{e}"
    );
    assert!(e.to_string().contains("bad.urdf"));
}

#[test]
fn massless_moving_link_is_an_error_naming_the_link() {
    let e = err_of(&DEFAULT_URDF.replace("<mass value=\"0.9\"/>", "<mass value=\"0\"/>"));
    assert!(
        matches!(e, ArmError::MasslessLink { ref link, .. } if link == "forearm_link"),
        "{e}"
    );
    assert!(e.to_string().contains("forearm_link") && e.to_string().contains("bad.urdf"));
}

#[test]
fn inverted_limits_are_an_error_naming_the_joint() {
    let e = err_of(&DEFAULT_URDF.replace(
        "lower=\"-2.62\" upper=\"2.62\"",
        "lower=\"2.62\" upper=\"-2.62\"",
    ));
    assert!(
        matches!(e, ArmError::InvertedLimits { ref joint, .. } if joint == "elbow"),
        "{e}"
    );
}

#[test]
fn unreachable_start_pose_is_an_error() {
    let params = ArmParams {
        start_position_m: [2.0, 0.0, 0.1],
        ..Default::default()
    };
    let e = ArmWorld::new(ArmModel::default_arm(), params)
        .err()
        .expect("out of reach");
    assert!(matches!(e, ArmError::Unreachable { .. }), "{e}");
}
