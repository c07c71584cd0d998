//! What the recorder draws, as plain data: the entity paths of the layout
//! ([`entity`], [`timeline`]), the static scene, and the per-frame
//! poses a simulation fills in. Nothing here depends on a physics engine, so
//! the arm co-simulation and the kinematic environment feed the same types.

/// Entity paths of the recording layout.
pub mod entity {
    /// Root of the 3D scene; carries `ViewCoordinates` Z-up (static).
    pub const WORLD: &str = "world";
    /// Parent of one entity per arm link: `world/arm/<link>`.
    pub const ARM: &str = "world/arm";
    /// The tissue fold (static geometry, per-frame transform).
    pub const FOLD: &str = "world/tissue/fold";
    /// The skull the fold is anchored to (static).
    pub const SKULL: &str = "world/tissue/skull";
    /// The contact force on the blade, an arrow at the contact point.
    pub const FORCE_ARROW: &str = "world/blade/force";
    /// Blade displacement along the retraction axis, mm.
    pub const X: &str = "plots/x";
    /// Tissue force on the blade, N.
    pub const FORCE: &str = "plots/force";
    /// Contact pressure, mmHg.
    pub const PRESSURE: &str = "plots/pressure";
    /// The task's pressure limit (20 mmHg by default), mmHg, one row per step.
    pub const PRESSURE_LIMIT: &str = "plots/pressure_limit";
    /// Commanded (clamped) blade speed, mm/s.
    pub const VELOCITY_COMMAND: &str = "plots/velocity/command";
    /// Measured blade speed over the step, mm/s.
    pub const VELOCITY_MEASURED: &str = "plots/velocity/measured";
    /// The Eq. 1 law's speed at the same state, mm/s.
    pub const EQ1_VELOCITY: &str = "plots/eq1/velocity";
    /// Reward of the step.
    pub const REWARD: &str = "plots/reward";
    /// Clinical: regional perfusion pressure (mean arterial pressure minus
    /// the contact pressure), mmHg.
    pub const PERFUSION: &str = "plots/clinical/perfusion";
    /// Clinical: the tissue's ischaemic load, min of complete ischaemia.
    pub const ISCHAEMIC_LOAD: &str = "plots/clinical/ischaemic_load";
    /// Clinical: the cumulative ischaemic dose, min.
    pub const ISCHAEMIC_DOSE: &str = "plots/clinical/ischaemic_dose";
    /// Clinical: the working exposure and the edge of its tolerance, mm
    /// (constant lines beside `plots/x`; on the surgery benchmark the
    /// phase's exposure, one row per step).
    pub const EXPOSURE: &str = "plots/x_exposure";
    /// Clinical: the lower edge of the working window, mm.
    pub const EXPOSURE_EDGE: &str = "plots/x_working_edge";
    /// Clinical: releases and the first exposure, as text events (on the
    /// surgery benchmark also the demand's phases and the criterion).
    pub const EVENTS: &str = "plots/clinical/events";
    /// Surgery: the mean arterial pressure the arterial line shows, mmHg.
    pub const MAP: &str = "plots/surgery/map";
    /// Surgery: the perfusion threshold of the human criterion (10 mmHg by
    /// default), mmHg, a constant line beside the perfusion.
    pub const RPP_THRESHOLD: &str = "plots/surgery/rpp_threshold";
    /// Surgery: the surgeon needs the exposure (1) or pauses (0).
    pub const DEMAND: &str = "plots/surgery/demand";
    /// Surgery: the criterion's running stretch of perfusion under the
    /// threshold, min, beside the patient's limit.
    pub const LOW_RPP: &str = "plots/surgery/low_perfusion";
    /// Undiscounted return of each training episode.
    pub const EPISODE_REWARD: &str = "training/episode_reward";
    /// Moving average of the episode return over the averaging window.
    pub const AVERAGE_REWARD: &str = "training/average_reward";
    /// `J / J_eq1` of the periodic greedy evaluation.
    pub const EVAL_J_RATIO: &str = "training/eval_J_ratio";
    /// Mean critic loss over the episode's updates.
    pub const CRITIC_LOSS: &str = "training/critic_loss";

    /// The entity of arm link `link`: `world/arm/<link>`.
    pub fn link(link: &str) -> String {
        format!("{ARM}/{link}")
    }
}

/// Timeline names.
pub mod timeline {
    /// Simulated time, s. Recorded episodes are laid end to end on it, so
    /// episode `k` starts where the previously recorded one ended.
    pub const SIM_TIME: &str = "sim_time";
    /// Episode index (sequence).
    pub const EPISODE: &str = "episode";
}

/// A primitive visual shape, in its own frame (URDF conventions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box centred on its frame.
    Box {
        /// Half sizes along the frame's x, y, z, m.
        half_extents_m: [f32; 3],
    },
    /// A cylinder centred on its frame, its axis along the frame's z.
    Cylinder {
        /// Radius, m.
        radius_m: f32,
        /// Length along z, m.
        length_m: f32,
    },
}

/// A rigid pose: translation then rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Translation, m.
    pub translation_m: [f32; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f32; 4],
}

impl Pose {
    /// No translation, no rotation.
    pub const IDENTITY: Pose = Pose {
        translation_m: [0.0; 3],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };

    /// A pure translation, m.
    pub(crate) fn from_translation_m(translation_m: [f32; 3]) -> Self {
        Self {
            translation_m,
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// The visual geometry of one arm link, logged once as static on
/// `world/arm/<link>`.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkVisual {
    /// The URDF link name (the entity's last path part).
    pub link: String,
    /// Shapes with their pose in the link frame (the URDF `<visual><origin>`).
    pub shapes: Vec<(Shape, Pose)>,
    /// Display colour, RGBA.
    pub color_rgba: [u8; 4],
}

/// The pose of one link in the world frame at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkPose {
    /// The URDF link name, as in [`LinkVisual::link`].
    pub link: String,
    /// Link origin in the world frame, m.
    pub translation_m: [f32; 3],
    /// Link orientation in the world frame, unit quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f32; 4],
}

/// Where the 3D view opens: the viewer's orbit eye and the point it turns
/// about, in the world frame (Z up), m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eye3D {
    /// Eye position, m.
    pub position_m: [f32; 3],
    /// Point looked at, m.
    pub look_target_m: [f32; 3],
}

/// Half of the view angle `Eye3D::framing` fits the scene in, rad: below
/// half the viewer's vertical field of view, so what must show stays clear
/// of the edges at any window shape near square.
pub const FRAMING_HALF_ANGLE_RAD: f64 = 0.45;

impl Eye3D {
    /// An eye looking at `target` (the blade and the fold, the part a
    /// reviewer looks at) from above and beside the retraction `axis`, on
    /// the side away from `keep_in_view`'s centre (so the arm does not hide
    /// the blade), as close as keeps every point of `keep_in_view` within
    /// [`FRAMING_HALF_ANGLE_RAD`] of the view's centre; no closer than
    /// `min_distance_m`.
    pub(crate) fn framing(
        target: [f64; 3],
        axis: [f64; 3],
        keep_in_view: &[[f64; 3]],
        min_distance_m: f64,
    ) -> Self {
        use nalgebra::Vector3;
        let t = Vector3::from(target);
        let a = Vector3::from(axis)
            .try_normalize(1e-12)
            .unwrap_or(Vector3::x());
        let up = Vector3::z();
        let side = up.cross(&a).try_normalize(1e-12).unwrap_or(Vector3::y());
        let n = keep_in_view.len().max(1) as f64;
        let centre = keep_in_view
            .iter()
            .map(|p| Vector3::from(*p))
            .sum::<Vector3<f64>>()
            / n;
        let sign = if (centre - t).dot(&side) > 0.0 {
            -1.0
        } else {
            1.0
        };
        // A three-quarter view: mostly from the side, raised, a little from
        // behind the blade.
        let dir = (side * sign + up * 0.6 - a * 0.35).normalize();
        let fits = |d: f64| {
            let eye = t + dir * d;
            let view = (t - eye).normalize();
            keep_in_view.iter().all(|p| {
                let to = Vector3::from(*p) - eye;
                to.norm() > 1e-9 && view.angle(&to) <= FRAMING_HALF_ANGLE_RAD
            })
        };
        let mut d = min_distance_m.max(1e-3);
        while !fits(d) && d < 20.0 {
            d *= 1.05;
        }
        let eye = t + dir * d;
        let f = |v: Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        Self {
            position_m: f(eye),
            look_target_m: f(t),
        }
    }
}

/// Everything static in the 3D scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Where the 3D view opens.
    pub eye: Eye3D,
    /// One entry per arm link.
    pub links: Vec<LinkVisual>,
    /// The fold's geometry in its own frame (at zero displacement its frame
    /// is the world frame).
    pub fold: Vec<(Shape, Pose)>,
    /// The skull's geometry in the world frame.
    pub skull: Vec<(Shape, Pose)>,
    /// Unit retraction axis in the world frame (+X).
    pub axis: [f32; 3],
    /// The link that carries the blade: the one a kinematic recording moves.
    pub blade_link: String,
}

/// Fold colour, RGBA.
#[cfg(feature = "rerun")]
const FOLD_RGBA: [u8; 4] = [231, 150, 160, 200];
/// Skull colour, RGBA.
#[cfg(feature = "rerun")]
const SKULL_RGBA: [u8; 4] = [225, 220, 200, 255];
/// Blade colour, RGBA.
const BLADE_RGBA: [u8; 4] = [150, 160, 175, 255];

impl Scene {
    /// The scene of the kinematic environment (seed Eq. 2, no arm): a blade
    /// (20 x 40 x 2 mm spatula, its thin side along +X, its origin on the
    /// contact face), a fold 10 mm deep in front of it that moves with it,
    /// and a skull plate beyond the deformation limit.
    pub fn kinematic() -> Self {
        Self {
            links: vec![LinkVisual {
                link: "blade".into(),
                shapes: vec![(
                    Shape::Box {
                        half_extents_m: [0.001, 0.020, 0.010],
                    },
                    Pose::from_translation_m([-0.001, 0.0, 0.0]),
                )],
                color_rgba: BLADE_RGBA,
            }],
            fold: Self::default_fold(),
            skull: Self::default_skull(),
            axis: [1.0, 0.0, 0.0],
            blade_link: "blade".into(),
            // The blade, the fold and the skull plate fill the view.
            eye: Eye3D::framing(
                [0.01, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                &[
                    [-0.005, -0.025, -0.015],
                    [0.04, 0.035, 0.025],
                    [0.04, -0.035, 0.025],
                    [-0.005, 0.025, -0.015],
                ],
                0.08,
            ),
        }
    }

    /// The arm co-simulation's scene: its links, the default fold and skull.
    pub fn with_links(links: Vec<LinkVisual>, blade_link: impl Into<String>) -> Self {
        Self {
            links,
            blade_link: blade_link.into(),
            ..Self::kinematic()
        }
    }

    /// A fold 10 x 50 x 30 mm whose near face is the contact plane `x = 0`.
    pub(crate) fn default_fold() -> Vec<(Shape, Pose)> {
        vec![(
            Shape::Box {
                half_extents_m: [0.005, 0.025, 0.015],
            },
            Pose::from_translation_m([0.005, 0.0, 0.0]),
        )]
    }

    /// A skull plate 8 mm thick, 30 mm beyond the contact plane.
    pub(crate) fn default_skull() -> Vec<(Shape, Pose)> {
        vec![(
            Shape::Box {
                half_extents_m: [0.004, 0.035, 0.025],
            },
            Pose::from_translation_m([0.034, 0.0, 0.0]),
        )]
    }

    /// Colours of the fold and the skull, RGBA.
    #[cfg(feature = "rerun")]
    pub(crate) fn tissue_colors() -> ([u8; 4], [u8; 4]) {
        (FOLD_RGBA, SKULL_RGBA)
    }
}

/// The 3D state at one instant: link poses, fold displacement, contact.
/// A simulation may supply several per control step (substeps).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Time since the episode's start, s.
    pub t_s: f64,
    /// World poses of the links (any subset of the scene's links).
    pub links: Vec<LinkPose>,
    /// Fold displacement along the retraction axis, m.
    pub fold_displacement_m: f64,
    /// Contact point between blade and fold in the world frame, m.
    pub contact_point_m: [f32; 3],
    /// Contact force magnitude on the blade, N (drawn along `-axis`).
    pub force_n: f64,
}

/// One training episode's figures, for the `training/*` series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainingPoint {
    /// Episode index.
    pub episode: u64,
    /// Undiscounted return of the episode.
    pub episode_reward: f64,
    /// Moving average of the return over the averaging window.
    pub average_reward: f64,
    /// `J / J_eq1` of a greedy evaluation run after this episode, if any.
    pub eval_j_ratio: Option<f64>,
    /// Mean critic loss over this episode's updates, if any.
    pub critic_loss: Option<f64>,
}
