//! The recorder: the layout of [`super::layout`] written to a
//! [`rerun::RecordingStream`] from a thread of its own. The caller hands
//! over a finished episode (a copy of its [`Rollout`], a few kB) and goes
//! on; the recorder's thread turns it into one column batch per entity
//! (`send_columns`), never one call per sample, and rerun's own threads
//! encode and write it.

use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

use rerun::blueprint::components::Eye3DKind;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, Horizontal, Spatial3DView, Tabs, TextLogView, TimeSeriesView,
    Vertical,
};
use rerun::external::re_sdk_types::blueprint::archetypes::{EyeControls3D, TimeAxis};
use rerun::log::LogMsg;
use rerun::RecordingStreamBuilder;

use super::layout::{entity, timeline, Eye3D, Frame, Scene, TrainingPoint};
use super::options::RecordOptions;
use super::sink::{partial_path, viewer_installed, Sink};
use super::writer::Writer;
use crate::control::Rollout;
use crate::error::{Error, Result};

/// The viewer layout a recording opens with: the blueprint, and the 3D
/// view's eye (a view property the SDK's builder does not set: it is logged
/// into the same blueprint store by [`ViewerLayout::send`]).
pub struct ViewerLayout {
    /// Containers and views.
    pub blueprint: Blueprint,
    /// Blueprint entity of the 3D view's eye, `view/<id>/EyeControls3D`.
    pub eye_path: Option<rerun::EntityPath>,
    /// The eye the 3D view opens with.
    pub eye: EyeControls3D,
    /// Blueprint entities of the time-series views that open on the whole
    /// timeline, `view/<id>/TimeAxis` (the surgery tab: the viewer's own
    /// default shows a minute around the time cursor of an hour-long
    /// procedure).
    pub whole_time_axes: Vec<rerun::EntityPath>,
}

impl ViewerLayout {
    /// Send the layout to `rec` and make it the active and default
    /// blueprint: the blueprint's messages (serialised by the SDK into a
    /// scratch stream) and the eye, in one blueprint store, then one
    /// activation command.
    pub fn send(
        &self,
        rec: &rerun::RecordingStream,
        app_id: &rerun::ApplicationId,
    ) -> std::result::Result<(), String> {
        let err = |e: rerun::RecordingStreamError| e.to_string();
        let (scratch, storage) = RecordingStreamBuilder::new(app_id.clone())
            .memory()
            .map_err(err)?;
        self.blueprint
            .send(
                &scratch,
                BlueprintActivation {
                    make_active: true,
                    make_default: true,
                },
            )
            .map_err(err)?;
        let mut msgs = storage.take();
        let cmd = msgs
            .iter()
            .find_map(|m| match m {
                LogMsg::BlueprintActivationCommand(c) => Some(c.clone()),
                _ => None,
            })
            .ok_or("the blueprint produced no activation command")?;
        msgs.retain(|m| {
            !matches!(m, LogMsg::BlueprintActivationCommand(_)) && m.store_id() == &cmd.blueprint_id
        });
        let (bp, bp_storage) = RecordingStreamBuilder::new(app_id.clone())
            .recording_id(cmd.blueprint_id.recording_id().clone())
            .blueprint()
            .memory()
            .map_err(err)?;
        bp.set_time_sequence("blueprint", 0);
        if let Some(path) = &self.eye_path {
            bp.log(path.clone(), &self.eye).map_err(err)?;
        }
        let infinite = rerun::external::re_sdk_types::datatypes::TimeRangeBoundary::Infinite;
        let whole = TimeAxis::new().with_view_range(rerun::blueprint::components::TimeRange(
            rerun::external::re_sdk_types::datatypes::TimeRange {
                start: infinite,
                end: infinite,
            },
        ));
        for path in &self.whole_time_axes {
            bp.log(path.clone(), &whole).map_err(err)?;
        }
        bp.flush_blocking().map_err(|e| e.to_string())?;
        msgs.extend(
            bp_storage
                .take()
                .into_iter()
                .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
        );
        rec.send_blueprint(msgs, cmd);
        Ok(())
    }
}

/// The default layout: the 3D scene (opening at `eye`) beside the
/// position, force, velocity and pressure time series; the clinical series
/// and the training curves in tabs of their own and, with `surgery`, the
/// surgery benchmark's tab (the demand's phases, the blood pressure, the
/// perfusion against the criterion, the pressure against the ceiling and
/// the releases), shown first.
pub fn default_blueprint(eye: &Eye3D, surgery: bool) -> ViewerLayout {
    let series = |name: &str, contents: &[&str]| -> rerun::blueprint::ContainerLike {
        TimeSeriesView::new(name)
            .with_origin("/")
            .with_contents(contents.iter().map(|c| c.to_string()))
            .into()
    };
    let view3d: rerun::blueprint::ContainerLike = Spatial3DView::new("retraction")
        .with_origin(entity::WORLD)
        .into();
    let eye_path = match &view3d {
        rerun::blueprint::ContainerLike::View(v) => Some(
            v.blueprint_path()
                .join(&rerun::EntityPath::from_single_string("EyeControls3D")),
        ),
        _ => None,
    };
    let eye = EyeControls3D::new()
        .with_kind(Eye3DKind::Orbital)
        .with_position(eye.position_m)
        .with_look_target(eye.look_target_m)
        .with_eye_up([0.0_f32, 0.0, 1.0]);
    let episode = Horizontal::new([
        view3d,
        Vertical::new([
            series("position (mm)", &[entity::X]),
            series("force (N)", &[entity::FORCE]),
            series(
                "velocity (mm/s)",
                &["plots/velocity/**", entity::EQ1_VELOCITY],
            ),
            series(
                "pressure (mmHg)",
                &[entity::PRESSURE, entity::PRESSURE_LIMIT],
            ),
        ])
        .into(),
    ])
    .with_name("episode")
    .with_column_shares([1.2, 1.0]);
    let clinical = Horizontal::new([
        Vertical::new([
            series(
                "position and exposure (mm)",
                &[entity::X, entity::EXPOSURE, entity::EXPOSURE_EDGE],
            ),
            series(
                "pressure and limit (mmHg)",
                &[entity::PRESSURE, entity::PRESSURE_LIMIT],
            ),
            series("perfusion (mmHg)", &[entity::PERFUSION]),
            series(
                "ischaemic load and dose (min)",
                &[entity::ISCHAEMIC_LOAD, entity::ISCHAEMIC_DOSE],
            ),
        ])
        .into(),
        TextLogView::new("releases")
            .with_origin(entity::EVENTS)
            .into(),
    ])
    .with_name("clinical")
    .with_column_shares([3.0, 1.0]);
    let surgery_series: Vec<rerun::blueprint::ContainerLike> = [
        (
            "position and the phase's exposure (mm)",
            &[entity::X, entity::EXPOSURE, entity::EXPOSURE_EDGE][..],
        ),
        (
            "surgeon's demand (1 = needs the exposure)",
            &[entity::DEMAND][..],
        ),
        (
            "pressure and ceiling (mmHg)",
            &[entity::PRESSURE, entity::PRESSURE_LIMIT][..],
        ),
        (
            "mean arterial and perfusion pressure (mmHg)",
            &[entity::MAP, entity::PERFUSION, entity::RPP_THRESHOLD][..],
        ),
        (
            "perfusion under the threshold (min)",
            &[entity::LOW_RPP][..],
        ),
    ]
    .into_iter()
    .map(|(name, contents)| series(name, contents))
    .collect();
    let whole_time_axes = if surgery {
        surgery_series
            .iter()
            .filter_map(|c| match c {
                rerun::blueprint::ContainerLike::View(v) => Some(
                    v.blueprint_path()
                        .join(&rerun::EntityPath::from_single_string("TimeAxis")),
                ),
                _ => None,
            })
            .collect()
    } else {
        Vec::new()
    };
    let surgery_tab = Horizontal::new([
        Vertical::new(surgery_series).into(),
        TextLogView::new("phases and releases")
            .with_origin(entity::EVENTS)
            .into(),
    ])
    .with_name("surgery")
    .with_column_shares([2.2, 1.3]);
    let training = Vertical::new([
        series(
            "episode reward",
            &[entity::EPISODE_REWARD, entity::AVERAGE_REWARD],
        ),
        series("eval J / J_eq1", &[entity::EVAL_J_RATIO]),
        series("critic loss", &[entity::CRITIC_LOSS]),
    ])
    .with_name("training");
    // Episodes play on `sim_time` (seconds); the training curves live on
    // `episode` and show on it whichever timeline is active.
    let tabs: Vec<rerun::blueprint::ContainerLike> = if surgery {
        vec![surgery_tab.into(), episode.into(), training.into()]
    } else {
        vec![episode.into(), clinical.into(), training.into()]
    };
    let blueprint = Blueprint::new(Tabs::new(tabs))
        .with_time_panel(rerun::blueprint::TimePanel::new().with_timeline(timeline::SIM_TIME));
    ViewerLayout {
        blueprint,
        eye_path,
        eye,
        whole_time_axes,
    }
}

/// Work for the recorder's thread.
enum Job {
    Episode {
        episode: u64,
        rollout: Box<Rollout>,
        frames: Option<Vec<Frame>>,
    },
    Training(Vec<TrainingPoint>),
}

/// Records episodes and training curves in the layout of [`super::entity`].
///
/// Open it once, call [`Recorder::record_episode`] for each episode worth
/// keeping and [`Recorder::record_training`] once per training episode, then
/// [`Recorder::finish`]. Dropping it without `finish` leaves a file
/// recording under its `.partial` name.
pub struct Recorder {
    sink: Sink,
    partial: Option<PathBuf>,
    tx: Option<SyncSender<Job>>,
    worker: Option<JoinHandle<(Writer, Option<Error>)>>,
    training_batch: usize,
    training: Vec<TrainingPoint>,
    episodes: usize,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("sink", &self.sink)
            .field("episodes", &self.episodes)
            .finish_non_exhaustive()
    }
}

fn record_error(sink: &Sink, e: impl std::fmt::Display) -> Error {
    Error::Record {
        target: sink.target(),
        message: e.to_string(),
    }
}

impl Recorder {
    /// Open `sink`, send the default blueprint, log the static scene and
    /// start the recorder's thread.
    ///
    /// Errors: a file that cannot be created, `--spawn` without the
    /// `rerun` command installed, a `--connect` URL that does not parse.
    pub fn open(sink: Sink, scene: Scene, options: RecordOptions) -> Result<Self> {
        let app_id =
            rerun::ApplicationId::try_new(options.application_id.clone()).map_err(|e| {
                Error::Invalid {
                    field: "application_id".into(),
                    value: options.application_id.clone(),
                    reason: e.to_string(),
                }
            })?;
        let surgery = options.clinical.is_some_and(|c| c.surgery.is_some());
        let layout = default_blueprint(&scene.eye, surgery);
        let builder = RecordingStreamBuilder::new(app_id.clone()).enabled(true);
        let mut partial = None;
        let rec = match &sink {
            Sink::File(path) => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|e| record_error(&sink, e))?;
                }
                let tmp = partial_path(path);
                let rec = builder.save(&tmp).map_err(|e| record_error(&sink, e))?;
                partial = Some(tmp);
                rec
            }
            Sink::Spawn => {
                if !viewer_installed() {
                    return Err(record_error(
                        &sink,
                        "the rerun viewer is not on PATH; install it with \
                         `pip install rerun-sdk==0.36.3`, or record to a file with --record",
                    ));
                }
                builder.spawn().map_err(|e| record_error(&sink, e))?
            }
            Sink::Connect(url) => builder
                .connect_grpc_opts(url.as_str())
                .map_err(|e| record_error(&sink, e))?,
        };
        // Before any data, as `with_blueprint` would.
        layout
            .send(&rec, &app_id)
            .map_err(|e| record_error(&sink, e))?;
        let training_batch = options.training_batch.max(1);
        let (tx, rx) = sync_channel::<Job>(options.queue_episodes.max(1));
        let mut writer = Writer::new(rec, sink.target(), scene, options);
        writer.log_static()?;
        let worker = std::thread::Builder::new()
            .name("neuroretract-record".into())
            .spawn(move || {
                let mut first_error = None;
                for job in rx {
                    let result = match job {
                        Job::Episode {
                            episode,
                            rollout,
                            frames,
                        } => writer.episode(episode, &rollout, frames),
                        Job::Training(points) => writer.training(&points),
                    };
                    if let Err(e) = result {
                        first_error.get_or_insert(e);
                    }
                }
                (writer, first_error)
            })
            .map_err(|e| record_error(&sink, e))?;
        Ok(Self {
            sink,
            partial,
            tx: Some(tx),
            worker: Some(worker),
            training_batch,
            training: Vec::new(),
            episodes: 0,
        })
    }

    /// The sink this recorder writes to.
    pub fn sink(&self) -> &Sink {
        &self.sink
    }

    /// Episodes handed to the recorder so far.
    pub fn episodes_recorded(&self) -> usize {
        self.episodes
    }

    fn send(&self, job: Job) -> Result<()> {
        let gone = || record_error(&self.sink, "the recorder's thread has stopped");
        self.tx
            .as_ref()
            .ok_or_else(gone)?
            .send(job)
            .map_err(|_| gone())
    }

    /// Record one episode: its per-step scalars and its 3D frames, one
    /// batch per entity. `frames` are the simulation's own (link poses from
    /// the arm, possibly several per control step, thinned to
    /// [`RecordOptions::frame_rate_hz`]); with `None` the blade link and
    /// the fold move along the retraction axis with the recorded
    /// displacement (the kinematic environment). The episode is laid on
    /// `sim_time` after the previously recorded one; `episode` is its index
    /// on the `episode` timeline.
    ///
    /// Returns once the episode is queued; it waits only when
    /// [`RecordOptions::queue_episodes`] episodes are already waiting.
    /// Errors met while writing are reported by [`Recorder::finish`].
    pub fn record_episode(
        &mut self,
        episode: u64,
        rollout: &Rollout,
        frames: Option<Vec<Frame>>,
    ) -> Result<()> {
        self.send(Job::Episode {
            episode,
            rollout: Box::new(rollout.clone()),
            frames,
        })?;
        self.episodes += 1;
        Ok(())
    }

    /// Buffer one training episode's figures; every
    /// [`RecordOptions::training_batch`] points they are sent as one batch
    /// per `training/*` entity.
    pub fn record_training(&mut self, point: TrainingPoint) -> Result<()> {
        self.training.push(point);
        if self.training.len() >= self.training_batch {
            let points = std::mem::take(&mut self.training);
            self.send(Job::Training(points))?;
        }
        Ok(())
    }

    /// Send what is buffered, wait for the recorder's thread, close the
    /// sink and, for a file, move the finished recording to its final name.
    /// Returns that file, if any. The first error met while writing, if
    /// any, is returned here (and the file keeps its `.partial` name).
    pub fn finish(mut self) -> Result<Option<PathBuf>> {
        if !self.training.is_empty() {
            let points = std::mem::take(&mut self.training);
            self.send(Job::Training(points))?;
        }
        drop(self.tx.take());
        let worker = self
            .worker
            .take()
            .ok_or_else(|| record_error(&self.sink, "the recorder's thread has stopped"))?;
        let (writer, first_error) = worker
            .join()
            .map_err(|_| record_error(&self.sink, "the recorder's thread panicked"))?;
        if let Some(e) = first_error {
            return Err(e);
        }
        writer.rec.flush_blocking().map_err(|e| writer.err(e))?;
        // Dropping the file sink writes the footer and joins its writer.
        writer.rec.finalize_deferred_sinks();
        match (self.partial.take(), self.sink.file()) {
            (Some(tmp), Some(path)) => {
                std::fs::rename(&tmp, path).map_err(|e| writer.err(e))?;
                Ok(Some(path.to_path_buf()))
            }
            _ => Ok(None),
        }
    }
}
