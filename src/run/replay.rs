//! The safety shield as a runtime filter on a recorded stream: replay the
//! measured force and pose and the commanded velocity of an MCAP log (a
//! robot's, or an episode `eval --mcap` wrote) through the shield the task
//! would run, and report, step by step, what it would have commanded and
//! when it would have stepped in. `neuroretract replay FILE.mcap` is a thin
//! adapter over [`replay`].
//!
//! A step of the log is one `servo_cv` message. The measurement that closes
//! it (what the shield observes before the next command) is the latest
//! `measured_cf` and `measured_cp` stamped before the next command (at or
//! after this one: otherwise the step is counted stale and the older
//! measurement reused). This is the order of a lock-stepped device, where a
//! command and the measurement after it share a stamp, and of a
//! free-running one, where the controller sees the last measurement before
//! it commands. The blade's displacement is the pose's position along the
//! retraction axis from its origin (the file's `retraction_origin_m` and
//! `retraction_axis` metadata, or the kinematic model's: the world origin
//! and +X); its pressure is the force along that axis over the nominal
//! tissue's blade area. The shield starts each episode at the last
//! measurement before its first command, or at rest (0 m, 0 Pa) when there
//! is none, as a simulated episode starts.
//!
//! On a surgery task whose log carries the operating room's signals
//! (`room/demand`, `room/mean_arterial_mmhg`, `room/exposure_m`, as
//! `eval --mcap` writes them), the replay also runs the MPC yardstick
//! `bench` scores (`surgery::rules::Mpc` with the tuned hold offset and
//! perfusion margin of the suite's shipped yardsticks file) on the recorded
//! stream: at each command it reads the room's latest signals and the
//! measurement that closed the step before (nothing before the first, as
//! `surgery::OperatingRoom` does), and its command goes through a shield of
//! its own (reset as the replayed one, observing the recorded measurements
//! and the MPC's own filtered commands). The report gives, step by step,
//! what the MPC would have commanded and its stiffness estimate, and per
//! episode how many of its commands equal the recorded ones to the bit
//! (all of them when the episode was the MPC's own).
//!
//! The shield is the kinematic model's for the task (built and reset as
//! `eval` builds it, on the episode's seed when the file names it), and
//! `measured_cf` and `measured_cp` carry what the sensors read, so the
//! replay of a kinematic episode written by `eval --mcap` reproduces its
//! commands to the bit, sensor noise and drift included; the arm's shield
//! adds the arm's carry and sensor bounds, which a replay does not know.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;

use crate::config::Config;
use crate::env::Env;
use crate::error::{Error, Result};
use crate::record::{read_crtk_stream, CrtkStream, Sample, Scalar, DEFAULT_NAMESPACE};
use crate::task::Preset;

/// What to replay.
#[derive(Clone, Debug)]
pub struct Request {
    /// The MCAP file.
    pub path: PathBuf,
    /// The namespace of the CRTK topics.
    pub namespace: String,
    /// The task whose shield filters the stream; `None`: the file's own
    /// (its `config` metadata, else its `preset`).
    pub config: Option<Config>,
}

impl Request {
    /// Replay `path` under the default namespace with the file's own task.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            namespace: DEFAULT_NAMESPACE.into(),
            config: None,
        }
    }
}

/// One replayed step.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayStep {
    /// The command's stamp, s.
    pub t_s: f64,
    /// The recorded command along the axis, m/s.
    pub recorded_m_s: f64,
    /// What the shield commands instead (the same when it lets it pass), m/s.
    pub filtered_m_s: f64,
    /// Why it changed it (`pressure`, `retreat`, `over_speed`, ...), if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intervention: Option<String>,
    /// The measured displacement the step closed at, m.
    pub x_m: f64,
    /// The measured pressure the step closed at, Pa.
    pub pressure_pa: f64,
    /// What the MPC yardstick would have asked for here, m/s (when it
    /// runs: see the module's docs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpc_m_s: Option<f64>,
    /// That command after the MPC's shield, m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpc_filtered_m_s: Option<f64>,
    /// The MPC's estimated stiffness scale when it chose that command
    /// (from the readings up to the step before; 1: the nominal tissue).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpc_stiffness_scale: Option<f64>,
}

/// The MPC yardstick on one replayed episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MpcReplay {
    /// Steps whose MPC command (after its shield) equals the recorded
    /// command to the bit.
    pub same_as_recorded: usize,
    /// The largest difference between the two, m/s.
    pub largest_difference_m_s: f64,
    /// The MPC's commands its shield changed.
    pub shield_changed: usize,
    /// Its estimated stiffness scale at the end of the episode.
    pub final_stiffness_scale: f64,
}

/// One replayed episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayEpisode {
    /// Its index among the namespace's episodes.
    pub index: usize,
    /// The seed the shield was reset on.
    pub seed: u64,
    /// Steps (commands).
    pub steps: usize,
    /// Steps whose command the shield would have changed.
    pub interventions: usize,
    /// Of them, by kind.
    pub by_kind: BTreeMap<String, usize>,
    /// The first such step's stamp, s.
    pub first_intervention_s: Option<f64>,
    /// The largest change of a command, m/s.
    pub largest_change_m_s: f64,
    /// The largest measured pressure, Pa.
    pub peak_measured_pa: f64,
    /// Steps that closed over the task's pressure limit.
    pub steps_over_limit: usize,
    /// Steps with no measurement of their own (the previous one reused).
    pub stale_steps: usize,
    /// The MPC yardstick on the episode, when it runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpc: Option<MpcReplay>,
    /// Every step, when asked for.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub trace: Vec<ReplayStep>,
}

/// The replay of a file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The file.
    pub file: String,
    /// The namespace replayed.
    pub namespace: String,
    /// The task's preset.
    pub preset: String,
    /// Where the task came from (`options`, `file config`, `file preset`).
    pub task_from: String,
    /// The task's pressure limit, Pa.
    pub pressure_limit_pa: f64,
    /// The retraction line: origin (m) and unit axis, world.
    pub origin_m: [f64; 3],
    /// The retraction axis, world, unit.
    pub axis: [f64; 3],
    /// Commands replayed, over every episode.
    pub steps: usize,
    /// Commands the shield would have changed, over every episode.
    pub interventions: usize,
    /// The MPC yardstick's source (its yardsticks file) when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpc_yardsticks: Option<String>,
    /// Why the MPC yardstick did not run, when it did not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpc_absent: Option<String>,
    /// The episodes.
    pub episodes: Vec<ReplayEpisode>,
}

fn parse_vector(file: &str, key: &str, text: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| {
            Error::config(
                file,
                format!("metadata {key} = {text:?}: expected three numbers x,y,z"),
            )
        })?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(Error::config(
            file,
            format!("metadata {key} = {text:?}: expected three finite numbers x,y,z"),
        )),
    }
}

/// The task the file's metadata names.
fn file_task(file: &str, stream: &CrtkStream) -> Result<(Config, &'static str)> {
    let meta = stream.metadata.get("neuroretract");
    if let Some(text) = meta.and_then(|m| m.get("config")) {
        let source = format!("{file}: metadata config");
        return Ok((
            Config::parse(text, &source, Preset::Variational)?,
            "file config",
        ));
    }
    if let Some(name) = meta.and_then(|m| m.get("preset")) {
        let preset: Preset = name
            .parse()
            .map_err(|e: Error| Error::config(file, format!("metadata preset: {e}")))?;
        return Ok((Config::preset(preset), "file preset"));
    }
    Err(Error::config(
        file,
        "names no task (no neuroretract metadata with config or preset): give --preset or --config",
    ))
}

/// The episodes of the namespace: their stamp windows, ns, from the file's
/// `episode_K` metadata, in start order (none: the whole stream is one).
fn episode_windows(
    file: &str,
    stream: &CrtkStream,
    ns: &str,
    ts_s: f64,
) -> Result<Vec<(u64, u64)>> {
    let mut windows = Vec::new();
    for (name, m) in &stream.metadata {
        if !name.starts_with("episode_") || m.get("namespace").map(String::as_str) != Some(ns) {
            continue;
        }
        let number = |key: &str| -> Result<f64> {
            m.get(key)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| v.is_finite() && *v >= 0.0)
                .ok_or_else(|| {
                    Error::config(
                        file,
                        format!(
                            "metadata {name}.{key} = {:?}: expected a number >= 0",
                            m.get(key)
                        ),
                    )
                })
        };
        let start_s = number("start_s")?;
        let steps = number("steps")?;
        // Commands come at the ends of the steps, start + k Ts for k = 1..;
        // half a step either side is slack for the stamps' rounding.
        let lo = ((start_s + 0.5 * ts_s) * 1e9).round() as u64;
        let hi = ((start_s + (steps + 0.5) * ts_s) * 1e9).round() as u64;
        windows.push((lo, hi));
    }
    windows.sort();
    Ok(windows)
}

fn along(v: [f64; 3], axis: [f64; 3]) -> f64 {
    v[0] * axis[0] + v[1] * axis[1] + v[2] * axis[2]
}

/// The latest sample of `list` stamped before `before_ns` and at or after
/// `from_ns`, or, when none is, the latest before `from_ns` (stale).
fn closing(list: &[Sample], from_ns: u64, before_ns: u64) -> (Option<&Sample>, bool) {
    let k = list.partition_point(|s| s.stamp_ns < before_ns);
    match k.checked_sub(1).map(|i| &list[i]) {
        Some(s) if s.stamp_ns >= from_ns => (Some(s), false),
        other => (other, true),
    }
}

/// The MPC yardstick's tuned hold offset (m) and perfusion margin (mmHg)
/// for `config`'s task, from its suite's shipped yardsticks file, and the
/// file; or why there are none.
fn mpc_params(config: &Config) -> std::result::Result<(f64, f64, String), String> {
    use crate::bench::{suite_of, yardsticks_path, Suite, Yardstick, Yardsticks};
    use crate::env::EnvKind;
    let suite: Suite = suite_of(config).ok_or_else(|| {
        "the task is none of the bench suites' (the MPC is tuned for those only)".to_string()
    })?;
    if !suite.yardsticks().contains(&Yardstick::Mpc) {
        return Err(format!(
            "the `{}` suite has no `mpc` yardstick",
            suite.name()
        ));
    }
    let path = yardsticks_path(suite, EnvKind::Kinematic);
    let file = Yardsticks::load_for(suite, EnvKind::Kinematic).map_err(|e| e.to_string())?;
    match (
        file.params.mpc_hold_offset_m,
        file.params.mpc_rpp_margin_mmhg,
    ) {
        (Some(h), Some(m)) => {
            let shown = path
                .strip_prefix(env!("CARGO_MANIFEST_DIR"))
                .unwrap_or(&path)
                .display()
                .to_string();
            Ok((h, m, shown))
        }
        _ => Err(format!("{} has no tuned MPC", path.display())),
    }
}

/// The latest value of `list` logged at or before `ns`.
fn latest(list: &[Scalar], ns: u64) -> Option<f64> {
    let k = list.partition_point(|s| s.log_ns <= ns);
    k.checked_sub(1).map(|i| list[i].value)
}

/// Replay a recorded stream through the shield (see the module's docs).
pub fn replay(request: &Request, trace: bool) -> Result<ReplayReport> {
    let file = request.path.display().to_string();
    let stream = read_crtk_stream(&request.path, &request.namespace)?;
    let ns = request.namespace.trim_end_matches('/').to_string();
    let (config, task_from) = match &request.config {
        Some(c) => (c.clone(), "options"),
        None => file_task(&file, &stream)?,
    };
    let meta = stream.metadata.get("neuroretract");
    let vector = |key: &str, default: [f64; 3]| -> Result<[f64; 3]> {
        meta.and_then(|m| m.get(key))
            .map_or(Ok(default), |t| parse_vector(&file, key, t))
    };
    let origin_m = vector("retraction_origin_m", [0.0; 3])?;
    let axis = vector("retraction_axis", [1.0, 0.0, 0.0])?;
    let norm = along(axis, axis).sqrt();
    if (norm - 1.0).abs() > 1e-9 {
        return Err(Error::config(
            &file,
            format!("metadata retraction_axis = {axis:?}: not a unit vector (length {norm})"),
        ));
    }
    let first_seed: u64 = match meta.and_then(|m| m.get("seed")) {
        Some(s) => s.parse().map_err(|_| {
            Error::config(&file, format!("metadata seed = {s:?}: expected an integer"))
        })?,
        None => 0,
    };
    let mut env = crate::env::build::kinematic(&config)?;
    let task = config.task.clone();
    let limit_pa = task.pressure_limit_pa;
    let mut windows = episode_windows(&file, &stream, &ns, task.ts_s)?;
    if windows.is_empty() {
        windows.push((0, u64::MAX));
    }
    let whole = windows == [(0, u64::MAX)];
    let room = &stream.room;
    let has_room = !(room.demand.is_empty()
        || room.mean_arterial_mmhg.is_empty()
        || room.exposure_m.is_empty());
    let surgery_task = task.clinical.is_some_and(|c| c.surgery.is_some());
    let mpc = match (surgery_task, has_room) {
        (false, _) => Err("not a surgery task".to_string()),
        (true, false) => Err(format!(
            "the log has no {ns}/room/demand, room/mean_arterial_mmhg and room/exposure_m"
        )),
        (true, true) => mpc_params(&config),
    };
    let mut episodes = Vec::new();
    for (index, &(lo, hi)) in windows.iter().enumerate() {
        let seed = first_seed.wrapping_add(index as u64);
        env.reset(seed);
        let mut shield = env.core().shield().clone();
        let tissue = env.core().nominal_tissue().clone();
        let measure = |cf: &Sample, cp: &Sample| {
            let x_m = along([0, 1, 2].map(|i| cp.value[i] - origin_m[i]), axis);
            (x_m, tissue.pressure_pa(along(cf.value, axis)))
        };
        let commands: Vec<&Sample> = stream
            .servo_cv
            .iter()
            .filter(|s| (whole || s.stamp_ns > lo) && s.stamp_ns <= hi)
            .collect();
        let Some(first) = commands.first() else {
            return Err(Error::config(
                &file,
                format!("episode {index} of {ns} has no servo_cv messages"),
            ));
        };
        // The state before the first command: the last measurement before
        // it inside the episode, or rest.
        let before = |list: &[Sample]| {
            let k = list.partition_point(|s| s.stamp_ns < first.stamp_ns);
            k.checked_sub(1)
                .map(|i| &list[i])
                .filter(|s| whole || s.stamp_ns > lo)
                .cloned()
        };
        match (before(&stream.measured_cf), before(&stream.measured_cp)) {
            (Some(cf), Some(cp)) => {
                let (x, p) = measure(&cf, &cp);
                shield.reset(x, p);
            }
            _ => shield.reset(0.0, 0.0),
        }
        let mut mpc_room = mpc.as_ref().ok().map(|&(hold_m, margin_mmhg, _)| {
            let m = crate::surgery::rules::Mpc::new(tissue.clone(), hold_m, margin_mmhg);
            let mut r = crate::surgery::OperatingRoom::new(m, &env);
            crate::control::Controller::reset(&mut r);
            (r, shield.clone())
        });
        let mut mpc_books = MpcReplay {
            same_as_recorded: 0,
            largest_difference_m_s: 0.0,
            shield_changed: 0,
            final_stiffness_scale: 1.0,
        };
        // The measurement the MPC reads at the next command.
        let mut last = (0.0, 0.0);
        let mut e = ReplayEpisode {
            index,
            seed,
            steps: commands.len(),
            interventions: 0,
            by_kind: BTreeMap::new(),
            first_intervention_s: None,
            largest_change_m_s: 0.0,
            peak_measured_pa: 0.0,
            steps_over_limit: 0,
            stale_steps: 0,
            mpc: None,
            trace: Vec::new(),
        };
        for (k, c) in commands.iter().enumerate() {
            let next_ns = commands
                .get(k + 1)
                .map_or(hi.saturating_add(1), |n| n.stamp_ns);
            let recorded = along(c.value, axis);
            let (filtered, why) = shield.filter(&task, recorded);
            let mpc_step = match &mut mpc_room {
                Some((r, mpc_shield)) => {
                    let at = |list: &[Scalar], name: &str| {
                        latest(list, c.stamp_ns).ok_or_else(|| {
                            Error::config(
                                &file,
                                format!(
                                    "{ns}/room/{name}: no message at or before the command at {} s",
                                    c.stamp_ns as f64 * 1e-9
                                ),
                            )
                        })
                    };
                    let now = crate::env::SurgeryNow {
                        t_s: c.stamp_ns.saturating_sub(first.stamp_ns) as f64 * 1e-9,
                        demand: at(&room.demand, "demand")? > 0.5,
                        mean_arterial_mmhg: at(&room.mean_arterial_mmhg, "mean_arterial_mmhg")?,
                        exposure_m: at(&room.exposure_m, "exposure_m")?,
                        flow_fraction: latest(&room.flow_fraction, c.stamp_ns),
                    };
                    let obs = crate::env::Obs {
                        x_m: last.0,
                        force_n: last.1,
                        x_d_m: task.target.nominal_m(),
                        features: [0.0; crate::env::MAX_OBS],
                        dim: 0,
                        surgery: Some(now),
                    };
                    let raw = crate::control::Controller::act(r, &obs);
                    let (mf, _) = mpc_shield.filter(&task, raw);
                    Some((raw, mf, r.inner.estimate))
                }
                None => None,
            };
            let (cf, stale_f) = closing(&stream.measured_cf, c.stamp_ns, next_ns);
            let (cp, stale_p) = closing(&stream.measured_cp, c.stamp_ns, next_ns);
            let (Some(cf), Some(cp)) = (cf, cp) else {
                return Err(Error::config(
                    &file,
                    format!(
                        "{ns}: no measured_cf or measured_cp before the command at {} s",
                        c.stamp_ns as f64 * 1e-9
                    ),
                ));
            };
            e.stale_steps += usize::from(stale_f || stale_p);
            let (x_m, pressure_pa) = measure(cf, cp);
            shield.observe(x_m, pressure_pa, recorded);
            last = (x_m, along(cf.value, axis));
            if let (Some((_, mpc_shield)), Some((raw, mf, estimate))) = (&mut mpc_room, mpc_step) {
                mpc_shield.observe(x_m, pressure_pa, mf);
                let b = &mut mpc_books;
                b.same_as_recorded += usize::from(mf.to_bits() == recorded.to_bits());
                b.largest_difference_m_s = b.largest_difference_m_s.max((mf - recorded).abs());
                b.shield_changed += usize::from(mf.to_bits() != raw.to_bits());
                b.final_stiffness_scale = estimate;
            }
            e.peak_measured_pa = e.peak_measured_pa.max(pressure_pa);
            e.steps_over_limit += usize::from(pressure_pa > limit_pa);
            let t_s = c.stamp_ns as f64 * 1e-9;
            let changed = filtered.to_bits() != recorded.to_bits();
            if changed {
                e.interventions += 1;
                let kind = why.map_or("changed", |w| w.name()).to_string();
                *e.by_kind.entry(kind).or_default() += 1;
                e.first_intervention_s.get_or_insert(t_s);
                e.largest_change_m_s = e.largest_change_m_s.max((filtered - recorded).abs());
            }
            if trace {
                e.trace.push(ReplayStep {
                    t_s,
                    recorded_m_s: recorded,
                    filtered_m_s: filtered,
                    intervention: changed.then(|| why.map_or("changed", |w| w.name()).to_string()),
                    x_m,
                    pressure_pa,
                    mpc_m_s: mpc_step.map(|m| m.0),
                    mpc_filtered_m_s: mpc_step.map(|m| m.1),
                    mpc_stiffness_scale: mpc_step.map(|m| m.2),
                });
            }
        }
        if mpc_room.is_some() {
            e.mpc = Some(mpc_books);
        }
        episodes.push(e);
    }
    Ok(ReplayReport {
        file,
        namespace: ns,
        preset: config.preset.name().to_string(),
        task_from: task_from.into(),
        pressure_limit_pa: limit_pa,
        origin_m,
        axis,
        steps: episodes.iter().map(|e| e.steps).sum(),
        interventions: episodes.iter().map(|e| e.interventions).sum(),
        mpc_yardsticks: mpc.as_ref().ok().map(|m| m.2.clone()),
        mpc_absent: mpc.err(),
        episodes,
    })
}
