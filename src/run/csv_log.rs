//! Append-only CSV logs of a run (RUN/log.csv, RUN/eval.csv): the header is written when the
//! file is new, and every row is flushed at once so that a killed run loses nothing. A resumed
//! run first drops the rows written after the checkpoint it resumes from (it writes those steps
//! again) and a torn last line, so that its logs read as one run.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::atomic::write_atomic;
use crate::error::{Error, Result};

/// A CSV file written row by row (header first when the file is new), flushed on every row so
/// that a killed run loses nothing.
pub struct CsvLog {
    file: std::fs::File,
    path: PathBuf,
}

impl CsvLog {
    /// Opens `path` to append rows, writing `header` first when the file is absent or empty
    /// (as a run killed between creating it and writing the header leaves it).
    pub fn open(path: &Path, header: &str) -> Result<Self> {
        let new = std::fs::metadata(path).map_or(true, |m| m.len() == 0);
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

    /// Opens `path` to go on after step `step`: rows whose column `step_column` holds a
    /// later step (written after the checkpoint a run resumes from) and a last line without
    /// its newline (a killed write) are dropped first, the file replaced atomically.
    pub fn open_after_step(
        path: &Path,
        header: &str,
        step_column: usize,
        step: usize,
    ) -> Result<Self> {
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            let kept = rows_up_to_step(&text, step_column, step);
            if kept.len() != text.len() {
                write_atomic(path, kept.as_bytes())?;
            }
        }
        Self::open(path, header)
    }

    pub fn row(&mut self, fields: &[String]) -> Result<()> {
        writeln!(self.file, "{}", fields.join(",")).map_err(|e| Error::io(&self.path, e))?;
        self.file.flush().map_err(|e| Error::io(&self.path, e))
    }
}

/// The complete lines of `text` (header included) except rows whose column `step_column`
/// parses as a step after `step`; a row that does not parse is kept.
fn rows_up_to_step(text: &str, step_column: usize, step: usize) -> String {
    let complete = match text.rfind('\n') {
        Some(end) => &text[..=end],
        None => "",
    };
    complete
        .split_inclusive('\n')
        .enumerate()
        .filter(|(i, line)| {
            *i == 0
                || line
                    .trim_end()
                    .split(',')
                    .nth(step_column)
                    .and_then(|v| v.parse::<usize>().ok())
                    .is_none_or(|s| s <= step)
        })
        .map(|(_, line)| line)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{rows_up_to_step, CsvLog};

    #[test]
    fn an_empty_log_gets_its_header() {
        let path = std::env::temp_dir().join(format!("idr-csv-log-{}.csv", std::process::id()));
        std::fs::write(&path, "").unwrap();
        let mut log = CsvLog::open_after_step(&path, "step,x", 0, 3).unwrap();
        log.row(&["1".into(), "a".into()]).unwrap();
        let first = std::fs::read_to_string(&path).unwrap();
        // A torn header (no newline) is dropped and written again.
        std::fs::write(&path, "ste").unwrap();
        CsvLog::open_after_step(&path, "step,x", 0, 3).unwrap();
        let second = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(first, "step,x\n1,a\n");
        assert_eq!(second, "step,x\n");
    }

    #[test]
    fn later_steps_and_a_torn_line_are_dropped() {
        let text = "step,x\n10,a\n20,b\nbad,c\n30,d\n40,e\n5";
        assert_eq!(rows_up_to_step(text, 0, 20), "step,x\n10,a\n20,b\nbad,c\n");
        assert_eq!(rows_up_to_step("s,step\n1.0,7\n", 1, 6), "s,step\n");
        assert_eq!(rows_up_to_step("s,step\n1.0,7\n", 1, 7), "s,step\n1.0,7\n");
        assert_eq!(rows_up_to_step("", 0, 1), "");
    }
}
