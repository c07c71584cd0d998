//! The recorder: the layout of [`super::layout`] written to a
//! [`rerun::RecordingStream`]. Each episode is buffered and sent as one
//! column batch per entity (`send_columns`), never one call per sample, so a
//! recorded episode costs a fixed handful of chunks however long it is.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rerun::blueprint::{Blueprint, Horizontal, Spatial3DView, Tabs, TimeSeriesView, Vertical};
use rerun::{RecordingStream, RecordingStreamBuilder, TimeColumn};

use super::layout::{entity, timeline, Frame, LinkPose, Pose, Scene, Shape, TrainingPoint};
use super::sink::{partial_path, viewer_installed, Sink};
use crate::control::Rollout;
use crate::error::{Error, Result};
use crate::task::Task;
use crate::tissue::pa_to_mmhg;

/// Recorder settings: plain data with defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordOptions {
    /// The rerun application id (groups recordings in the viewer).
    /// Default `neuroretract`.
    pub application_id: String,
    /// Length of the force arrow per newton of contact force, m/N.
    /// Default 0.05 (0.5 N draws a 25 mm arrow).
    pub force_arrow_m_per_n: f32,
    /// Most 3D frames kept per second of simulated time, Hz: frames a
    /// simulation supplies within physics substeps are thinned to this
    /// rate. `None` keeps every frame. Default `None`.
    pub frame_rate_hz: Option<f64>,
    /// The pressure limit drawn on the pressure plot, Pa. Default 20 mmHg.
    pub pressure_limit_pa: f64,
    /// Training points buffered before they are sent as one batch.
    /// Default 100.
    pub training_batch: usize,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            application_id: "neuroretract".into(),
            force_arrow_m_per_n: 0.05,
            frame_rate_hz: None,
            pressure_limit_pa: 20.0 * crate::tissue::PA_PER_MMHG,
            training_batch: 100,
        }
    }
}

impl RecordOptions {
    /// The defaults, with the pressure limit of `task`.
    pub fn for_task(task: &Task) -> Self {
        Self {
            pressure_limit_pa: task.pressure_limit_pa,
            ..Self::default()
        }
    }
}

/// The default blueprint: the 3D scene beside the position, force, velocity
/// and pressure time series; the training curves in a second tab.
pub fn default_blueprint() -> Blueprint {
    let series = |name: &str, contents: &[&str]| -> rerun::blueprint::ContainerLike {
        TimeSeriesView::new(name)
            .with_origin("/")
            .with_contents(contents.iter().map(|c| c.to_string()))
            .into()
    };
    let episode = Horizontal::new([
        Spatial3DView::new("retraction")
            .with_origin(entity::WORLD)
            .into(),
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
    let training = Vertical::new([
        series(
            "episode reward",
            &[entity::EPISODE_REWARD, entity::AVERAGE_REWARD],
        ),
        series("eval J / J_eq1", &[entity::EVAL_J_RATIO]),
        series("critic loss", &[entity::CRITIC_LOSS]),
    ])
    .with_name("training");
    Blueprint::new(Tabs::new([episode.into(), training.into()]))
}

/// Records episodes and training curves in the DESIGN.md layout.
///
/// Open it once, call [`Recorder::record_episode`] for each episode worth
/// keeping and [`Recorder::record_training`] once per training episode, then
/// [`Recorder::finish`]. Dropping it without `finish` leaves a file
/// recording under its `.partial` name.
pub struct Recorder {
    rec: RecordingStream,
    sink: Sink,
    partial: Option<PathBuf>,
    options: RecordOptions,
    scene: Scene,
    sim_time_offset_s: f64,
    episodes: usize,
    training: Vec<TrainingPoint>,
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
    /// Open `sink`, send the default blueprint and log the static scene.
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
        let builder = RecordingStreamBuilder::new(app_id)
            .enabled(true)
            .with_blueprint(default_blueprint());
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
        let mut recorder = Self {
            rec,
            sink,
            partial,
            options,
            scene,
            sim_time_offset_s: 0.0,
            episodes: 0,
            training: Vec::new(),
        };
        recorder.log_static()?;
        Ok(recorder)
    }

    /// The sink this recorder writes to.
    pub fn sink(&self) -> &Sink {
        &self.sink
    }

    /// Episodes recorded so far.
    pub fn episodes_recorded(&self) -> usize {
        self.episodes
    }

    fn err(&self, e: impl std::fmt::Display) -> Error {
        record_error(&self.sink, e)
    }

    fn log_static(&mut self) -> Result<()> {
        let rec = &self.rec;
        let err = |e: rerun::RecordingStreamError| record_error(&self.sink, e);
        rec.log_static(entity::WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(err)?;
        for link in &self.scene.links {
            log_shapes(
                rec,
                &entity::link(&link.link),
                &link.shapes,
                link.color_rgba,
                &link.link,
            )
            .map_err(err)?;
        }
        let (fold_rgba, skull_rgba) = Scene::tissue_colors();
        log_shapes(rec, entity::FOLD, &self.scene.fold, fold_rgba, "fold").map_err(err)?;
        log_shapes(rec, entity::SKULL, &self.scene.skull, skull_rgba, "skull").map_err(err)?;
        let styles: [(&str, &str, [u8; 3]); 12] = [
            (entity::X, "x (mm)", [31, 119, 180]),
            (entity::FORCE, "force (N)", [214, 39, 40]),
            (entity::PRESSURE, "pressure (mmHg)", [148, 103, 189]),
            (entity::PRESSURE_LIMIT, "limit (mmHg)", [200, 0, 0]),
            (entity::VELOCITY_COMMAND, "command (mm/s)", [31, 119, 180]),
            (entity::VELOCITY_MEASURED, "measured (mm/s)", [44, 160, 44]),
            (entity::EQ1_VELOCITY, "Eq. 1 (mm/s)", [255, 127, 14]),
            (entity::REWARD, "reward", [127, 127, 127]),
            (entity::EPISODE_REWARD, "episode reward", [160, 190, 230]),
            (entity::AVERAGE_REWARD, "average reward", [31, 119, 180]),
            (entity::EVAL_J_RATIO, "J / J_eq1", [214, 39, 40]),
            (entity::CRITIC_LOSS, "critic loss", [127, 127, 127]),
        ];
        for (path, name, [r, g, b]) in styles {
            rec.log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names([name])
                    .with_colors([rerun::Color::from_rgb(r, g, b)]),
            )
            .map_err(err)?;
        }
        Ok(())
    }

    /// Record one episode: its per-step scalars and its 3D frames, as one
    /// batch per entity. `frames` are the simulation's own (link poses from
    /// the arm, possibly several per control step); with `None` the blade
    /// link and the fold move along the retraction axis with the recorded
    /// displacement (the kinematic environment). The episode is laid on
    /// `sim_time` after the previously recorded one.
    pub fn record_episode(
        &mut self,
        episode: u64,
        rollout: &Rollout,
        frames: Option<&[Frame]>,
    ) -> Result<()> {
        let t0 = self.sim_time_offset_s;
        let n = rollout.steps.len();
        let step_times: Vec<f64> = rollout.steps.iter().map(|s| t0 + s.t_s).collect();
        let episode_i64 = i64::try_from(episode).map_err(|_| Error::Invalid {
            field: "episode".into(),
            value: episode.to_string(),
            reason: "must fit in a signed 64-bit sequence".into(),
        })?;
        let indexes = |times: &[f64]| {
            [
                TimeColumn::new_duration_secs(timeline::SIM_TIME, times.iter().copied()),
                TimeColumn::new_sequence(
                    timeline::EPISODE,
                    std::iter::repeat_n(episode_i64, times.len()),
                ),
            ]
        };
        let limit_mmhg = pa_to_mmhg(self.options.pressure_limit_pa);
        let series: [(&str, Vec<f64>); 8] = [
            (
                entity::X,
                rollout.steps.iter().map(|s| s.x_m * 1e3).collect(),
            ),
            (
                entity::FORCE,
                rollout.steps.iter().map(|s| s.force_n).collect(),
            ),
            (
                entity::PRESSURE,
                rollout
                    .steps
                    .iter()
                    .map(|s| pa_to_mmhg(s.pressure_pa))
                    .collect(),
            ),
            (entity::PRESSURE_LIMIT, vec![limit_mmhg; n]),
            (
                entity::VELOCITY_COMMAND,
                rollout.steps.iter().map(|s| s.v_cmd_m_s * 1e3).collect(),
            ),
            (
                entity::VELOCITY_MEASURED,
                rollout.steps.iter().map(|s| s.v_m_s * 1e3).collect(),
            ),
            (
                entity::EQ1_VELOCITY,
                rollout.steps.iter().map(|s| s.v_eq1_m_s * 1e3).collect(),
            ),
            (
                entity::REWARD,
                rollout.steps.iter().map(|s| s.reward).collect(),
            ),
        ];
        for (path, values) in series {
            let columns = rerun::Scalars::new(values)
                .columns_of_unit_batches()
                .map_err(|e| self.err(e))?;
            self.rec
                .send_columns(path, indexes(&step_times), columns)
                .map_err(|e| self.err(e))?;
        }

        let synthesized;
        let frames = match frames {
            Some(frames) => frames,
            None => {
                synthesized = kinematic_frames(&self.scene, rollout);
                &synthesized
            }
        };
        let frames = thin(frames, self.options.frame_rate_hz);
        self.record_frames(t0, &frames, &indexes)?;

        let duration_s = rollout.steps.last().map_or(0.0, |s| s.t_s);
        let last_frame_s = frames.last().map_or(0.0, |f| f.t_s);
        self.sim_time_offset_s = t0 + duration_s.max(last_frame_s);
        self.episodes += 1;
        Ok(())
    }

    fn record_frames(
        &self,
        t0: f64,
        frames: &[&Frame],
        indexes: &impl Fn(&[f64]) -> [TimeColumn; 2],
    ) -> Result<()> {
        if frames.is_empty() {
            return Ok(());
        }
        let axis = self.scene.axis;
        let along = |d: f32| [axis[0] * d, axis[1] * d, axis[2] * d];
        let times: Vec<f64> = frames.iter().map(|f| t0 + f.t_s).collect();

        // Links: one batch per link over the frames that carry its pose.
        let slot: HashMap<&str, usize> = self
            .scene
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.link.as_str(), i))
            .collect();
        let mut per_link: Vec<(Vec<f64>, Vec<[f32; 3]>, Vec<[f32; 4]>)> =
            vec![Default::default(); self.scene.links.len()];
        for (frame, &t) in frames.iter().zip(&times) {
            for LinkPose {
                link,
                translation_m,
                rotation_xyzw,
            } in &frame.links
            {
                if let Some(&i) = slot.get(link.as_str()) {
                    per_link[i].0.push(t);
                    per_link[i].1.push(*translation_m);
                    per_link[i].2.push(*rotation_xyzw);
                }
            }
        }
        for (link, (t, translations, rotations)) in self.scene.links.iter().zip(per_link) {
            if t.is_empty() {
                continue;
            }
            let columns = rerun::Transform3D::update_fields()
                .with_many_translation(translations)
                .with_many_quaternion(rotations.into_iter().map(rerun::Quaternion::from_xyzw))
                .columns_of_unit_batches()
                .map_err(|e| self.err(e))?;
            self.rec
                .send_columns(entity::link(&link.link), indexes(&t), columns)
                .map_err(|e| self.err(e))?;
        }

        let fold = rerun::Transform3D::update_fields()
            .with_many_translation(frames.iter().map(|f| along(f.fold_displacement_m as f32)))
            .columns_of_unit_batches()
            .map_err(|e| self.err(e))?;
        self.rec
            .send_columns(entity::FOLD, indexes(&times), fold)
            .map_err(|e| self.err(e))?;

        let scale = self.options.force_arrow_m_per_n;
        let arrows = rerun::Arrows3D::update_fields()
            .with_origins(frames.iter().map(|f| f.contact_point_m))
            .with_vectors(frames.iter().map(|f| along(-(f.force_n as f32) * scale)))
            .with_colors(std::iter::repeat_n(
                rerun::Color::from_rgb(214, 39, 40),
                frames.len(),
            ))
            .with_radii(std::iter::repeat_n(0.0008_f32, frames.len()))
            .columns_of_unit_batches()
            .map_err(|e| self.err(e))?;
        self.rec
            .send_columns(entity::FORCE_ARROW, indexes(&times), arrows)
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Buffer one training episode's figures; every
    /// [`RecordOptions::training_batch`] points they are sent as one batch
    /// per `training/*` entity.
    pub fn record_training(&mut self, point: TrainingPoint) -> Result<()> {
        self.training.push(point);
        if self.training.len() >= self.options.training_batch.max(1) {
            self.flush_training()?;
        }
        Ok(())
    }

    fn flush_training(&mut self) -> Result<()> {
        if self.training.is_empty() {
            return Ok(());
        }
        let points = std::mem::take(&mut self.training);
        let episode_of = |p: &TrainingPoint| i64::try_from(p.episode).unwrap_or(i64::MAX);
        let all: Vec<&TrainingPoint> = points.iter().collect();
        let send = |path: &str, rows: &[&TrainingPoint], value: fn(&TrainingPoint) -> f64| {
            if rows.is_empty() {
                return Ok(());
            }
            let columns = rerun::Scalars::new(rows.iter().map(|p| value(p)))
                .columns_of_unit_batches()
                .map_err(|e| self.err(e))?;
            let index =
                TimeColumn::new_sequence(timeline::EPISODE, rows.iter().map(|p| episode_of(p)));
            self.rec
                .send_columns(path, [index], columns)
                .map_err(|e| self.err(e))
        };
        send(entity::EPISODE_REWARD, &all, |p| p.episode_reward)?;
        send(entity::AVERAGE_REWARD, &all, |p| p.average_reward)?;
        let evals: Vec<&TrainingPoint> =
            points.iter().filter(|p| p.eval_j_ratio.is_some()).collect();
        send(entity::EVAL_J_RATIO, &evals, |p| {
            p.eval_j_ratio.unwrap_or(f64::NAN)
        })?;
        let losses: Vec<&TrainingPoint> =
            points.iter().filter(|p| p.critic_loss.is_some()).collect();
        send(entity::CRITIC_LOSS, &losses, |p| {
            p.critic_loss.unwrap_or(f64::NAN)
        })?;
        Ok(())
    }

    /// Send what is buffered, close the sink and, for a file, move the
    /// finished recording to its final name. Returns that file, if any.
    pub fn finish(mut self) -> Result<Option<PathBuf>> {
        self.flush_training()?;
        self.rec.flush_blocking().map_err(|e| self.err(e))?;
        // Dropping the file sink writes the footer and joins its writer.
        self.rec.finalize_deferred_sinks();
        match (self.partial.take(), self.sink.file()) {
            (Some(tmp), Some(path)) => {
                std::fs::rename(&tmp, path).map_err(|e| self.err(e))?;
                Ok(Some(path.to_path_buf()))
            }
            _ => Ok(None),
        }
    }
}

fn log_shapes(
    rec: &RecordingStream,
    path: &str,
    shapes: &[(Shape, Pose)],
    rgba: [u8; 4],
    label: &str,
) -> rerun::RecordingStreamResult<()> {
    let color = rerun::Color::from_unmultiplied_rgba(rgba[0], rgba[1], rgba[2], rgba[3]);
    let (mut b_c, mut b_h, mut b_q) = (Vec::new(), Vec::new(), Vec::new());
    let (mut c_c, mut c_r, mut c_l, mut c_q) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (shape, pose) in shapes {
        let q = rerun::Quaternion::from_xyzw(pose.rotation_xyzw);
        match *shape {
            Shape::Box { half_extents_m } => {
                b_c.push(pose.translation_m);
                b_h.push(half_extents_m);
                b_q.push(q);
            }
            Shape::Cylinder { radius_m, length_m } => {
                c_c.push(pose.translation_m);
                c_r.push(radius_m);
                c_l.push(length_m);
                c_q.push(q);
            }
        }
    }
    if !b_c.is_empty() {
        let n = b_c.len();
        rec.log_static(
            path,
            &rerun::Boxes3D::from_centers_and_half_sizes(b_c, b_h)
                .with_quaternions(b_q)
                .with_colors(std::iter::repeat_n(color, n))
                .with_fill_mode(rerun::FillMode::Solid)
                .with_labels([label]),
        )?;
    }
    if !c_c.is_empty() {
        let n = c_c.len();
        rec.log_static(
            path,
            &rerun::Cylinders3D::from_lengths_and_radii(c_l, c_r)
                .with_centers(c_c)
                .with_quaternions(c_q)
                .with_colors(std::iter::repeat_n(color, n))
                .with_fill_mode(rerun::FillMode::Solid),
        )?;
    }
    Ok(())
}

/// The frames of a kinematic episode: the blade link and the fold displaced
/// by the recorded `x` along the axis, at the start and after every step.
pub fn kinematic_frames(scene: &Scene, rollout: &Rollout) -> Vec<Frame> {
    let axis = scene.axis;
    let frame = |t_s: f64, x_m: f64, force_n: f64| {
        let d = x_m as f32;
        let p = [axis[0] * d, axis[1] * d, axis[2] * d];
        Frame {
            t_s,
            links: vec![LinkPose {
                link: scene.blade_link.clone(),
                translation_m: p,
                rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            }],
            fold_displacement_m: x_m,
            contact_point_m: p,
            force_n,
        }
    };
    std::iter::once(frame(0.0, 0.0, 0.0))
        .chain(rollout.steps.iter().map(|s| frame(s.t_s, s.x_m, s.force_n)))
        .collect()
}

/// Keep at most one frame per `1 / rate` seconds (always the first and last).
fn thin(frames: &[Frame], rate_hz: Option<f64>) -> Vec<&Frame> {
    let Some(rate) = rate_hz.filter(|r| r.is_finite() && *r > 0.0) else {
        return frames.iter().collect();
    };
    let period = 1.0 / rate;
    let mut out: Vec<&Frame> = Vec::with_capacity(frames.len());
    let mut next_t = f64::NEG_INFINITY;
    for (i, f) in frames.iter().enumerate() {
        if f.t_s >= next_t - 1e-12 || i + 1 == frames.len() {
            out.push(f);
            next_t = f.t_s + period;
        }
    }
    out
}

/// The path of a figure written beside a recording:
/// `DIR/NAME.rrd` + `episode` -> `DIR/NAME_episode.png`.
pub fn figure_path(recording: &Path, figure: &str) -> PathBuf {
    let stem = recording
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording".into());
    recording.with_file_name(format!("{stem}_{figure}.png"))
}
