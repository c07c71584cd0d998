//! Everything rerun sees, in one entity layout: the static scene (`world/arm/<link>`, `world/tissue/*`), each
//! recorded episode (link transforms, fold displacement, the force arrow and
//! the `plots/*` series on timelines `sim_time` and `episode`) and the
//! training curves (`training/*` on `episode`).
//!
//! The simulation fills plain data ([`Scene`], [`Frame`], [`LinkPose`]);
//! the recorder takes a finished episode and, on its own thread, sends one
//! column batch per entity.
//! Plot series are in display units: mm, N, mm/s, mmHg.
//!
//! Episodes can also be written as MCAP files with ROS 2 messages
//! (`write_mcap`, with the `rerun` feature), for Foxglove, PlotJuggler and
//! rerun.
//!
//! ```no_run
//! use neuroretract::config::Config;
//! use neuroretract::control::{rollout, Eq1};
//! use neuroretract::env::KinematicEnv;
//! use neuroretract::record::{RecordOptions, Recorder, Scene, Sink};
//! use neuroretract::task::Preset;
//!
//! let config = Config::preset(Preset::Variational);
//! let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build()?);
//! let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
//! let mut recorder = Recorder::open(
//!     Sink::File("runs/eq1.rrd".into()),
//!     Scene::kinematic(),
//!     RecordOptions::for_task(&config.task),
//! )?;
//! recorder.record_episode(0, &r, None)?;
//! recorder.finish()?;
//! # Ok::<(), neuroretract::Error>(())
//! ```

mod arm;
mod layout;
#[cfg(feature = "rerun")]
mod mcap;
#[cfg(feature = "rerun")]
mod mcap_read;
mod options;
pub mod plot;
#[cfg(feature = "rerun")]
mod recorder;
mod sink;
#[cfg(feature = "rerun")]
mod writer;

#[cfg(feature = "rerun")]
pub use self::mcap::{
    check_mcap_target, encode_mcap, lay_end_to_end, mcap_metadata, topic as mcap_topic, write_mcap,
    CdrWriter, JointSpec, McapEpisode, McapLayout, Stamp, DEFAULT_NAMESPACE, WORLD_FRAME,
};
#[cfg(feature = "rerun")]
pub use self::mcap_read::{read_crtk_stream, CrtkStream, RoomStream, Sample, Scalar};
pub use arm::{arm_frame, arm_scene, filmed_rollout, Filming, FRAMING_ARM_REACH_M};
pub use layout::{
    entity, timeline, Eye3D, Frame, LinkPose, LinkVisual, Pose, Scene, Shape, TrainingPoint,
    FRAMING_HALF_ANGLE_RAD,
};
pub use options::RecordOptions;
#[cfg(feature = "rerun")]
pub use recorder::{default_blueprint, Recorder, ViewerLayout};
pub use sink::{figure_path, partial_path, viewer_installed, Sink, SinkArgs, DEFAULT_CONNECT_URL};
#[cfg(feature = "rerun")]
pub use writer::kinematic_frames;
