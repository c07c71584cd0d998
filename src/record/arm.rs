//! The arm co-simulation as a recording: the URDF's visual geometry as the
//! static scene, and one [`Frame`] per control step of an [`ArmEnv`]
//! episode (link poses from rapier, the fold's displacement, the contact
//! point and force).

use nalgebra::{Isometry3, Vector3};
use rapier3d_urdf::urdf_rs;

use super::layout::{Frame, LinkPose, LinkVisual, Pose, Scene, Shape};
use crate::arm::{urdf_pose, ArmWorld, BLADE_LINK};
use crate::control::{rollout, Controller, Rollout};
use crate::env::{ArmEnv, Env, FixedTarget, Obs, Step, Wrapper};

fn pose_of(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose {
        translation_m: [t.x as f32, t.y as f32, t.z as f32],
        rotation_xyzw: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
    }
}

/// Display colour of a URDF material name (the project URDF's names; any
/// other is grey).
fn material_rgba(robot: &urdf_rs::Robot, name: &str) -> [u8; 4] {
    let rgba = robot
        .materials
        .iter()
        .find(|m| m.name == name)
        .and_then(|m| m.color.as_ref())
        .map(|c| c.rgba.0);
    match rgba {
        Some([r, g, b, a]) => [
            (r.clamp(0.0, 1.0) * 255.0) as u8,
            (g.clamp(0.0, 1.0) * 255.0) as u8,
            (b.clamp(0.0, 1.0) * 255.0) as u8,
            (a.clamp(0.0, 1.0) * 255.0) as u8,
        ],
        None => [170, 170, 180, 255],
    }
}

/// The static scene of `world`: every link's boxes and cylinders from the
/// URDF `<visual>` elements (meshes and spheres are skipped), the fold's box
/// at rest and a skull plate beyond the deformation limit.
pub fn arm_scene(world: &ArmWorld) -> Scene {
    let robot = &world.model().robot;
    let links = robot
        .links
        .iter()
        .map(|link| {
            let mut color = [170, 170, 180, 255];
            let shapes = link
                .visual
                .iter()
                .filter_map(|v| {
                    if let Some(m) = &v.material {
                        color = match &m.color {
                            Some(c) => {
                                let [r, g, b, a] = c.rgba.0;
                                [
                                    (r * 255.0) as u8,
                                    (g * 255.0) as u8,
                                    (b * 255.0) as u8,
                                    (a * 255.0) as u8,
                                ]
                            }
                            None => material_rgba(robot, &m.name),
                        };
                    }
                    let pose = pose_of(&urdf_pose(&v.origin));
                    let shape = match &v.geometry {
                        urdf_rs::Geometry::Box { size } => Shape::Box {
                            half_extents_m: [
                                (size[0] * 0.5) as f32,
                                (size[1] * 0.5) as f32,
                                (size[2] * 0.5) as f32,
                            ],
                        },
                        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
                            radius_m: *radius as f32,
                            length_m: *length as f32,
                        },
                        _ => return None,
                    };
                    Some((shape, pose))
                })
                .collect();
            LinkVisual {
                link: link.name.clone(),
                shapes,
                color_rgba: color,
            }
        })
        .collect();
    let (fold_rest, size) = (world.skull_pose(), world.params().fold.size_m);
    let axis = world.line().axis.into_inner();
    let half = |s: f64| (s * 0.5) as f32;
    let fold = vec![(
        Shape::Box {
            half_extents_m: [half(size[0]), half(size[1]), half(size[2])],
        },
        pose_of(&fold_rest),
    )];
    // The skull plate the physics has, beyond the fold's travel.
    let (plate, plate_half) = world.skull_plate();
    let skull = vec![(
        Shape::Box {
            half_extents_m: plate_half.map(|h| h as f32),
        },
        pose_of(&plate),
    )];
    // Framed on the blade and the fold, with the arm's links within
    // `FRAMING_ARM_REACH_M` of them (the wrist and forearm at the start
    // pose) in view: the whole arm would make the blade a few pixels.
    let contact = world.sensing().contact_point_m;
    let fold_centre = fold_rest.translation.vector;
    let target = [
        0.5 * (contact[0] + fold_centre.x),
        0.5 * (contact[1] + fold_centre.y),
        0.5 * (contact[2] + fold_centre.z),
    ];
    let mut keep: Vec<[f64; 3]> = world
        .link_poses()
        .into_iter()
        .map(|(_, t, _)| t.map(f64::from))
        .filter(|p| {
            let d = [p[0] - target[0], p[1] - target[1], p[2] - target[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() <= FRAMING_ARM_REACH_M
        })
        .collect();
    keep.push(plate.translation.vector.into());
    let eye = crate::record::Eye3D::framing(target, axis.into(), &keep, 0.15);
    Scene {
        eye,
        links,
        fold,
        skull,
        axis: [axis.x as f32, axis.y as f32, axis.z as f32],
        blade_link: BLADE_LINK.into(),
    }
}

impl crate::env::BuiltEnv {
    /// The 3D scene a recording of this environment draws.
    pub fn scene(&self) -> Scene {
        match self {
            crate::env::BuiltEnv::Kinematic(_) => Scene::kinematic(),
            crate::env::BuiltEnv::Arm(e) => arm_scene(e.world()),
        }
    }
}

/// How far from the blade and the fold the arm's links are kept in the
/// opening 3D view, m.
pub const FRAMING_ARM_REACH_M: f64 = 0.3;

/// The 3D state of `world` now, at `t_s` since the episode's start.
pub fn arm_frame(world: &ArmWorld, t_s: f64) -> Frame {
    let s = world.sensing();
    let links = world
        .link_poses()
        .into_iter()
        .map(|(link, translation_m, rotation_xyzw)| LinkPose {
            link,
            translation_m,
            rotation_xyzw,
        })
        .collect();
    let p: Vector3<f64> = Vector3::from(s.contact_point_m);
    Frame {
        t_s,
        links,
        fold_displacement_m: s.fold_x_m,
        contact_point_m: [p.x as f32, p.y as f32, p.z as f32],
        force_n: if s.in_contact { s.force_true_n } else { 0.0 },
    }
}

/// An [`ArmEnv`] that films itself: one frame after the reset and one after
/// every control step (any driver of an [`crate::env::Env`] films through
/// it; [`filmed_rollout`] is the plain episode's).
pub struct Filming<'a> {
    env: &'a mut ArmEnv,
    frames: Vec<Frame>,
}

impl<'a> Filming<'a> {
    /// `env`, filmed from its next reset.
    pub fn new(env: &'a mut ArmEnv) -> Self {
        Self {
            env,
            frames: Vec::new(),
        }
    }

    /// The frames since the last reset: that one's, then one per step.
    pub fn into_frames(self) -> Vec<Frame> {
        self.frames
    }
}

impl Filming<'_> {
    fn film(&mut self) {
        let t_s = self.env.core().steps() as f64 * self.env.task().ts_s;
        self.frames.push(arm_frame(self.env.world(), t_s));
    }
}

impl Wrapper for Filming<'_> {
    type Inner = ArmEnv;
    fn inner(&self) -> &ArmEnv {
        self.env
    }
    fn inner_mut(&mut self) -> &mut ArmEnv {
        self.env
    }
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        self.frames.clear();
        let obs = self.env.reset_to(x_d_m, seed);
        self.film();
        obs
    }
    fn reset(&mut self, seed: u64) -> Obs {
        // The task's target draw, then the filmed reset.
        let x_d_m = self.env.task().target_for_seed(seed);
        Wrapper::reset_to(self, x_d_m, seed)
    }
    fn step(&mut self, action_m_s: f64) -> Step {
        let step = self.env.step(action_m_s);
        self.film();
        step
    }
    fn step_tilted(&mut self, action_m_s: f64, tilt_rad: f64) -> Step {
        let step = self.env.step_tilted(action_m_s, tilt_rad);
        self.film();
        step
    }
}

/// One episode of `controller` on `env` (at `x_d_m` if given, else the
/// task's draw for `seed`), with its frames for [`super::Recorder::record_episode`].
pub fn filmed_rollout(
    env: &mut ArmEnv,
    controller: &mut dyn Controller,
    seed: u64,
    x_d_m: Option<f64>,
) -> (Rollout, Vec<Frame>) {
    let mut filming = Filming::new(env);
    let r = match x_d_m {
        Some(x_d) => rollout(&mut FixedTarget::new(&mut filming, x_d), controller, seed),
        None => rollout(&mut filming, controller, seed),
    };
    (r, filming.frames)
}
