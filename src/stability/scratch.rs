//! Temporary folders for the stability cases and the tests, removed when dropped: unique per process and call, under
//! the system's temporary folder. (Written out instead of the `tempfile` crate: as a
//! dev-dependency it changes the features of shared dependencies, so `cargo test --release`
//! rebuilt the burn stack after `cargo build --release`.)

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A folder removed (with its contents) when dropped.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        // Nothing to do about a folder that cannot be removed: the system cleans its temp dir.
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A new empty folder.
pub fn tempdir() -> std::io::Result<TempDir> {
    static COUNT: AtomicUsize = AtomicUsize::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let path = std::env::temp_dir().join(format!(
        "idr-scratch-{}-{}-{nanos}",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir(&path)?;
    Ok(TempDir(path))
}
