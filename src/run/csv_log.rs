//! Append-only CSV logs of a run (RUN/log.csv, RUN/eval.csv): the header is written when the
//! file is new, and every row is flushed at once so that a killed run loses nothing.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A CSV file written row by row (header first when the file is new), flushed on every row so
/// that a killed run loses nothing.
pub struct CsvLog {
    file: std::fs::File,
    path: PathBuf,
}

impl CsvLog {
    pub fn open(path: &Path, header: &str) -> Result<Self> {
        let new = !path.exists();
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        if new {
            writeln!(file, "{header}").map_err(|e| Error::io(path, e))?;
        }
        Ok(CsvLog {
            file,
            path: path.to_path_buf(),
        })
    }

    pub fn row(&mut self, fields: &[String]) -> Result<()> {
        writeln!(self.file, "{}", fields.join(",")).map_err(|e| Error::io(&self.path, e))?;
        self.file.flush().map_err(|e| Error::io(&self.path, e))
    }
}
