//! One home for run folders. Every command that writes a run (`train`, the
//! `train_arm` main job, the sweeps) prepares its folder, writes its files
//! atomically, records its resolved configuration and logs its progress
//! here.
//!
//! A run folder holds `config.toml` (the resolved task, tissue and `[train]`
//! settings: `eval --agent DIR` and `--resume` read it), `agent.safetensors`,
//! `summary.json`, `progress.jsonl` (one JSON object per training episode and
//! per greedy evaluation, written as training goes), and recordings and
//! figures.
//!
//! Errors: a folder that already holds a run (without `force`) or that
//! cannot be created is bad input ([`Error::Invalid`], [`Error::Io`]); a file
//! that cannot be written once work has started is a runtime failure
//! ([`Error::Write`]).

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::agent::Ddpg;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::record::TrainingPoint;
use crate::train::{EpisodeLog, EvalLog, Observer, TrainConfig};

/// Files whose presence marks a folder as holding a run.
pub const RUN_MARKERS: [&str; 3] = ["agent.safetensors", "summary.json", "config.toml"];

/// The per-episode training log's file name.
pub const PROGRESS_LOG: &str = "progress.jsonl";

/// Refuse a folder that holds anything unless `force`: a run writes its
/// files (`agent.safetensors`, `summary.json`, `config.toml`,
/// `progress.jsonl`, `last.safetensors`, the recording and its figures)
/// only into a new or empty folder, so nothing it did not create is
/// replaced. With `force` the run's files are written over and other files
/// are left alone. Create the folder and check it is writable. Nothing is
/// written on error.
pub fn prepare(dir: &Path, force: bool) -> Result<()> {
    if !force {
        if let Some((existing, what)) = first_entry(dir) {
            return Err(Error::invalid(
                "--out",
                dir.display().to_string(),
                format!(
                    "{what} ({}); pass --force to write over it, or choose a new folder",
                    existing.display()
                ),
            ));
        }
    }
    fs::create_dir_all(dir).map_err(|e| Error::Io {
        path: dir.display().to_string(),
        message: format!("cannot create the output folder: {e}"),
    })?;
    let probe = dir.join(".write-probe");
    fs::write(&probe, b"").map_err(|e| Error::Io {
        path: dir.display().to_string(),
        message: format!("output folder is not writable: {e}"),
    })?;
    let _ = fs::remove_file(probe);
    Ok(())
}

/// A run marker of `dir` if it has one ("already holds a run"), else its
/// first entry by name ("is not empty"); `None` for a missing or empty
/// folder. A path that is a file is its own entry.
fn first_entry(dir: &Path) -> Option<(PathBuf, &'static str)> {
    if let Some(marker) = RUN_MARKERS.iter().map(|f| dir.join(f)).find(|p| p.exists()) {
        return Some((marker, "already holds a run"));
    }
    if dir.is_file() {
        return Some((dir.to_path_buf(), "is not empty"));
    }
    let mut entries: Vec<PathBuf> = fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    entries.into_iter().next().map(|e| (e, "is not empty"))
}

/// Refuse to write over any of `paths` that exists, unless `force`: the
/// error names the option (`flag`), the file and `--force`. Commands call it
/// with every file they will write, before they start.
pub fn refuse_existing<'a>(
    flag: &str,
    paths: impl IntoIterator<Item = &'a Path>,
    force: bool,
) -> Result<()> {
    if force {
        return Ok(());
    }
    match paths.into_iter().find(|p| p.exists()) {
        Some(p) => Err(Error::invalid(
            flag,
            p.display().to_string(),
            "already exists; pass --force to write over it",
        )),
        None => Ok(()),
    }
}

/// Refuse a `--record` file that exists, or whose figures beside it
/// (`NAME_episode.png`, `NAME_training.png`) exist, unless `force`.
pub fn refuse_existing_recording(recording: &Path, force: bool) -> Result<()> {
    let files = [
        recording.to_path_buf(),
        crate::record::figure_path(recording, "episode"),
        crate::record::figure_path(recording, "training"),
    ];
    refuse_existing("--record", files.iter().map(PathBuf::as_path), force)
}

/// Create a folder (and its parents) for results; an error names it.
pub(crate) fn prepare_folder(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir).map_err(|e| Error::Io {
        path: dir.display().to_string(),
        message: format!("cannot create the folder: {e}"),
    })
}

pub use crate::atomic::write_atomic_io;

/// [`write_atomic_io`], its failure an [`Error::Write`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_io(path, bytes).map_err(|e| write_error(path, e))
}

/// `value` as pretty JSON at `path`, atomically.
pub(crate) fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| write_error(path, e))?;
    write_atomic(path, text.as_bytes())
}

/// An agent checkpoint at `path`, atomically; failure is an [`Error::Write`].
pub fn save_agent(agent: &Ddpg, path: &Path) -> Result<()> {
    crate::agent::checkpoint::save(agent, path).map_err(|e| write_error(path, e))
}

/// [`save_agent`] with the run's resolved configuration in the checkpoint's
/// metadata (key `config`, the text of its `config.toml`).
pub(crate) fn save_agent_with_config(
    agent: &Ddpg,
    config: &Config,
    train_cfg: &TrainConfig,
    path: &Path,
) -> Result<()> {
    let text = config_toml(config, train_cfg);
    crate::agent::checkpoint::save_with_config(agent, Some(&text), path)
        .map_err(|e| write_error(path, e))
}

fn write_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The resolved configuration as one TOML file: the task, the tissue, the
/// randomisation and a `[train]` table.
pub fn config_toml(config: &Config, train_cfg: &TrainConfig) -> String {
    let mut table = toml::Table::try_from(config).expect("a config serialises");
    table.insert(
        "train".into(),
        toml::Value::Table(toml::Table::try_from(train_cfg).expect("serialises")),
    );
    toml::to_string(&table).expect("a table serialises")
}

/// Write `dir/config.toml`; its path.
pub(crate) fn write_config(
    dir: &Path,
    config: &Config,
    train_cfg: &TrainConfig,
) -> Result<PathBuf> {
    let path = dir.join("config.toml");
    write_atomic(&path, config_toml(config, train_cfg).as_bytes())?;
    Ok(path)
}

/// One line of `progress.jsonl`.
#[derive(Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
enum ProgressLine<'a> {
    Episode(&'a EpisodeLog),
    Eval(&'a EvalLog),
}

/// Writes `progress.jsonl` as training goes: one JSON object per episode
/// (`"event": "episode"`: episode, env and gradient steps, reward, windowed
/// average, critic and actor losses, mean Q, wall time) and per greedy
/// evaluation (`"event": "eval"`: `J`, `J_eq1`, `J_ratio`, success), each
/// flushed as it is written, so a killed run keeps its curve. `offset` is
/// added to the episode numbers (a second training phase continues the
/// first's). The first write error is kept ([`ProgressLog::finish`]) and
/// stops the log; training goes on.
pub struct ProgressLog {
    path: PathBuf,
    file: Option<fs::File>,
    offset: usize,
    error: Option<Error>,
}

impl ProgressLog {
    /// A new log at `dir/progress.jsonl`, replacing an earlier one, or
    /// appending to it when `append` (a resumed run in place).
    pub fn create(dir: &Path, append: bool) -> Result<Self> {
        let path = dir.join(PROGRESS_LOG);
        let file = fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(&path)
            .map_err(|e| write_error(&path, e))?;
        Ok(Self {
            path,
            file: Some(file),
            offset: 0,
            error: None,
        })
    }

    /// The log of a run resumed exactly in place after `episodes` episodes:
    /// the lines of later episodes (written by the killed run after its
    /// last checkpoint) are dropped, since the resumed run writes them again;
    /// the curve points the kept lines hold are returned. A missing log
    /// starts empty.
    pub fn resume(dir: &Path, episodes: usize) -> Result<(Self, Vec<TrainingPoint>)> {
        let path = dir.join(PROGRESS_LOG);
        let text = match fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(write_error(&path, e)),
        };
        let mut kept = String::new();
        let mut points: Vec<TrainingPoint> = Vec::new();
        for line in text.lines() {
            // A line cut short by the kill does not parse: dropped.
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                continue;
            };
            let Some(episode) = v["episode"].as_u64().filter(|&e| e < episodes as u64) else {
                continue;
            };
            kept.push_str(line);
            kept.push('\n');
            match v["event"].as_str() {
                Some("episode") => points.push(TrainingPoint {
                    episode,
                    episode_reward: v["reward"].as_f64().unwrap_or(f64::NAN),
                    average_reward: v["average_reward"].as_f64().unwrap_or(f64::NAN),
                    eval_j_ratio: None,
                    critic_loss: v["critic_loss"].as_f64(),
                }),
                Some("eval") => {
                    if let Some(p) = points.last_mut().filter(|p| p.episode == episode) {
                        p.eval_j_ratio = v["J_ratio"].as_f64();
                    }
                }
                _ => {}
            }
        }
        write_atomic(&path, kept.as_bytes())?;
        Ok((Self::create(dir, true)?, points))
    }

    /// Shift the episode numbers of what follows by `offset`.
    pub fn set_offset(&mut self, offset: usize) {
        self.offset = offset;
    }

    /// Where the log is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn line(&mut self, line: &ProgressLine) {
        let Some(f) = self.file.as_mut() else {
            return;
        };
        let mut text = serde_json::to_string(line).unwrap_or_default();
        text.push('\n');
        if let Err(e) = f.write_all(text.as_bytes()).and_then(|()| f.flush()) {
            self.error = Some(write_error(&self.path, e));
            self.file = None;
        }
    }

    /// The first write error, if any.
    pub fn finish(self) -> Result<()> {
        self.error.map_or(Ok(()), Err)
    }
}

impl Observer for ProgressLog {
    fn on_episode(&mut self, log: &EpisodeLog) {
        let log = EpisodeLog {
            episode: log.episode + self.offset,
            ..log.clone()
        };
        self.line(&ProgressLine::Episode(&log));
    }
    fn on_eval(&mut self, log: &EvalLog) {
        let log = EvalLog {
            episode: log.episode + self.offset,
            ..log.clone()
        };
        self.line(&ProgressLine::Eval(&log));
    }
}
