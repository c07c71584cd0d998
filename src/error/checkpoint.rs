//! Errors of agent checkpoints and training-state files, each naming the file.

use std::path::PathBuf;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read or written.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The bytes are not a valid safetensors file (e.g. truncated).
    #[error("checkpoint {path} is not a valid safetensors file: {reason}")]
    Format {
        /// File concerned.
        path: PathBuf,
        /// Parser message.
        reason: String,
    },
    /// Metadata is missing or describes another architecture.
    #[error(
        "checkpoint {path}: metadata `{key}` is {}, expected {expected}{}",
        found.as_deref().map_or_else(|| "missing".to_string(), |f| format!("`{f}`")),
        architecture_hint(key)
    )]
    Architecture {
        /// File concerned.
        path: PathBuf,
        /// Metadata key that differs.
        key: String,
        /// Value in the file (`None` when absent).
        found: Option<String>,
        /// Value this agent needs.
        expected: String,
    },
    /// A tensor the agent needs is absent.
    #[error("checkpoint {path}: tensor `{tensor}` is missing")]
    MissingTensor {
        /// File concerned.
        path: PathBuf,
        /// Tensor name.
        tensor: String,
    },
    /// A tensor has the wrong shape or element type.
    #[error("checkpoint {path}: tensor `{tensor}` is {found}, expected {expected}")]
    Tensor {
        /// File concerned.
        path: PathBuf,
        /// Tensor name.
        tensor: String,
        /// dtype and shape found.
        found: String,
        /// dtype and shape expected.
        expected: String,
    },
}

/// What a differing architecture key usually means, for its message.
fn architecture_hint(key: &str) -> &'static str {
    match key {
        "format" | "train_state" | "content_digest" => "",
        k if k.starts_with("state.") => "",
        _ => {
            " (the checkpoint was trained with other settings: another preset, network, \
             memory window or the tilt control)"
        }
    }
}
