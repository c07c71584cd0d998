//! The library's error type. Variants carry the file, field and value at
//! fault; `main` is the only place that prints them (exit code 2 for bad
//! input, 1 for a runtime failure: [`Error::exit_code`]).

mod arm;
mod checkpoint;

pub use arm::ArmError;
pub use checkpoint::CheckpointError;

/// Everything that can go wrong before or while running a retraction.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        message: String,
    },
    /// A malformed CSV table.
    #[error("{path}: line {line}: {message}")]
    Csv {
        /// The file.
        path: String,
        /// 1-based line number (0: the file as a whole).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A malformed configuration file.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: String,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A setting out of its valid range.
    #[error("invalid {field} = {value}: {reason}")]
    Invalid {
        /// Dotted field name, as in the config file (`task.ts_s`).
        field: String,
        /// The offending value.
        value: String,
        /// The rule it breaks.
        reason: String,
    },
    /// A result could not be written once work had started (a runtime
    /// failure: exit code 1).
    #[error("{path}: cannot write: {message}")]
    Write {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Work that ran and failed: a sweep job whose training or evaluation
    /// failed (a runtime failure: exit code 1). Its record names the cause.
    #[error("{what} failed: {message}")]
    Failed {
        /// What failed (`sweep job 2`, `sweep jobs [2, 5]`).
        what: String,
        /// The cause, and where the failure's record is.
        message: String,
    },
    /// A recording or a plot could not be written or sent.
    #[error("{target}: {message}")]
    Record {
        /// Where it was going: a file path, `--spawn`, or the `--connect` URL.
        target: String,
        /// What went wrong.
        message: String,
    },
    /// A preset name that does not exist.
    #[error("unknown preset `{name}` (expected one of: {expected})")]
    UnknownPreset {
        /// The name given.
        name: String,
        /// The presets there are, comma-separated.
        expected: String,
    },
    /// The arm description or co-simulation settings.
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// A checkpoint file.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
}

impl Error {
    /// A setting out of its valid range: [`Error::Invalid`] naming the
    /// dotted `field`, its `value` and the rule it breaks.
    pub fn invalid(
        field: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// A malformed configuration file: [`Error::Config`] naming the file and,
    /// in `message`, the field.
    pub fn config(path: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Config {
            path: path.into(),
            message: message.into(),
        }
    }

    /// This error as found in `source` (a configuration file, or the
    /// overrides' name): a range error ([`Error::Invalid`]) becomes an
    /// [`Error::Config`] naming the source, the field and the value; other
    /// errors already say where they are.
    pub(crate) fn in_source(self, source: &str) -> Self {
        match self {
            Error::Invalid {
                field,
                value,
                reason,
            } => Error::Config {
                path: source.into(),
                message: format!("invalid {field} = {value}: {reason}"),
            },
            e => e,
        }
    }

    /// A file that could not be read or written: [`Error::Io`].
    pub fn io(path: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Io {
            path: path.into(),
            message: message.into(),
        }
    }

    /// The command line's exit code for this error: 1 for a runtime failure
    /// (a result or recording that could not be written or sent once work
    /// had started), 2 for bad input (everything else: a file, field or
    /// value the user gave).
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Write { .. } | Error::Record { .. } | Error::Failed { .. } => 1,
            _ => 2,
        }
    }
}

/// Shorthand for library results.
pub type Result<T, E = Error> = std::result::Result<T, E>;
