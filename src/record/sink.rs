//! Where a recording goes: an `.rrd` file (the default, works headless), a
//! spawned viewer, or a running viewer at a URL.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The URL `--connect` uses without a value: a viewer on this machine.
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// A recording's destination.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Sink {
    /// An `.rrd` file. It is written under a temporary name beside it and
    /// renamed when the recording finishes, so a crash never leaves a half
    /// file under the final name.
    File(PathBuf),
    /// Spawn the `rerun` viewer (needs the `rerun` command on `PATH`:
    /// `pip install rerun-sdk==0.36.3`) and stream to it.
    Spawn,
    /// Stream to a running viewer, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
}

impl Sink {
    /// How the sink is named in errors: the path, `--spawn` or the URL.
    pub fn target(&self) -> String {
        match self {
            Sink::File(path) => path.display().to_string(),
            Sink::Spawn => "--spawn".into(),
            Sink::Connect(url) => url.clone(),
        }
    }

    /// The recording's file, if the sink is one.
    pub fn file(&self) -> Option<&Path> {
        match self {
            Sink::File(path) => Some(path),
            _ => None,
        }
    }
}

/// The temporary name a file recording is written under until it finishes:
/// `FILE.rrd` -> `FILE.rrd.partial`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// The command-line options choosing a sink, for subcommands and examples
/// to `#[command(flatten)]`. At most one of them may be given.
#[derive(Clone, Debug, Default, PartialEq, Eq, clap::Args)]
pub struct SinkArgs {
    /// Record to this `.rrd` file (open it with `rerun FILE.rrd`).
    #[arg(long = "record", value_name = "FILE.rrd", conflicts_with_all = ["spawn", "connect"])]
    pub record: Option<PathBuf>,
    /// Spawn a rerun viewer and stream the recording to it (needs the
    /// `rerun` command: `pip install rerun-sdk==0.36.3`).
    #[arg(long, conflicts_with = "connect")]
    pub spawn: bool,
    /// Stream to a running rerun viewer at URL.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_CONNECT_URL)]
    pub connect: Option<String>,
}

impl SinkArgs {
    /// The sink the options ask for, or `None` if none was given.
    pub fn sink(&self) -> Option<Sink> {
        if let Some(path) = &self.record {
            Some(Sink::File(path.clone()))
        } else if self.spawn {
            Some(Sink::Spawn)
        } else {
            self.connect.clone().map(Sink::Connect)
        }
    }

    /// The sink the options ask for, or a file at `default_file` (what
    /// `train` does with `DIR/recording.rrd`).
    pub fn sink_or(&self, default_file: impl Into<PathBuf>) -> Sink {
        self.sink()
            .unwrap_or_else(|| Sink::File(default_file.into()))
    }

    /// Check the options at the edge: a `--record` path must name an
    /// `.rrd` file, a `--connect` URL must be a rerun URL.
    pub fn validate(&self) -> Result<()> {
        if let Some(path) = &self.record {
            if path.extension().and_then(|e| e.to_str()) != Some("rrd") {
                return Err(Error::Invalid {
                    field: "--record".into(),
                    value: path.display().to_string(),
                    reason: "must name an .rrd file".into(),
                });
            }
        }
        if let Some(url) = &self.connect {
            if !url.starts_with("rerun") {
                return Err(Error::Invalid {
                    field: "--connect".into(),
                    value: url.clone(),
                    reason: format!("must be a rerun URL such as {DEFAULT_CONNECT_URL}"),
                });
            }
        }
        Ok(())
    }
}

/// Whether the `rerun` viewer command is on `PATH`.
pub fn viewer_installed() -> bool {
    let Some(path) = std::env::var_os("PATH") else {
        return false;
    };
    std::env::split_paths(&path).any(|dir| {
        let candidate = dir.join("rerun");
        candidate.is_file()
    })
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
