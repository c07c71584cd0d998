//! Atomic file writes: the one place files are replaced whole. A leaf
//! module (the standard library only), so that checkpoints, training
//! states and run folders share it without depending on one another.

use std::fs;
use std::io::Write as _;
use std::path::Path;

/// Test hook: with this variable set to `NAME=MS`, an atomic write of a file
/// named `NAME` pauses `MS` milliseconds between its synced temporary file
/// and the rename, so a test can interrupt the write inside it
/// (`tests/spec/sweep.rs`).
pub const PAUSE_ENV: &str = "NEURORETRACT_TEST_WRITE_PAUSE_MS";

/// The test hook's pause for a file named `name`, ms.
fn pause_ms(name: &str) -> Option<u64> {
    let hook = std::env::var(PAUSE_ENV).ok()?;
    let (file, ms) = hook.split_once('=')?;
    (file == name).then(|| ms.parse().ok()).flatten()
}

/// The temporary file's name for `name`: `.NAME.tmp-PID`. A process killed
/// inside a write leaves one; [`remove_stale_temporaries`] clears them.
fn temporary_name(name: &str) -> String {
    format!(".{name}.tmp-{}", std::process::id())
}

/// Removes the temporary files that writes of `path` killed before their
/// rename left in its folder (any process's).
pub(crate) fn remove_stale_temporaries(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return;
    };
    let prefix = format!(".{}.tmp-", name.to_string_lossy());
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    if let Ok(entries) = fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = fs::remove_file(e.path());
            }
        }
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// synced, then renamed over `path` (a reader never sees a partial file).
pub fn write_atomic_io(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(temporary_name(&name));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        if let Some(ms) = pause_ms(&name) {
            std::thread::sleep(std::time::Duration::from_millis(ms));
        }
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}
