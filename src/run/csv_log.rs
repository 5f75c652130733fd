//! Append-only CSV logs of a run (RUN/log.csv, RUN/eval.csv): the header is written when the
//! file is new, and every row is flushed at once so that a killed run loses nothing. A resumed
//! run first drops the rows written after the checkpoint it resumes from (it writes those steps
//! again) and a torn last line, so that its logs read as one run; a log written by an older
//! version with other columns is rewritten under the new header, each row's values moved to
//! their column by name (a new column empty), so that rows appended after it line up.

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
            let kept = under_header(&rows_up_to_step(&text, step_column, step), header);
            if kept != text {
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

/// `text` (complete lines, header first) under `header`: as it is when its header is that one
/// (or it is empty); else every row's fields moved to the column of the same name in `header`,
/// a column the old header lacks left empty, one `header` lacks dropped.
fn under_header(text: &str, header: &str) -> String {
    let Some(old) = text.lines().next() else {
        return text.to_string();
    };
    if old == header {
        return text.to_string();
    }
    let old: Vec<&str> = old.split(',').collect();
    let from: Vec<Option<usize>> = header
        .split(',')
        .map(|name| old.iter().position(|c| *c == name))
        .collect();
    let mut out = format!("{header}\n");
    for line in text.lines().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        let row: Vec<&str> = from
            .iter()
            .map(|i| i.and_then(|i| fields.get(i).copied()).unwrap_or(""))
            .collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{rows_up_to_step, under_header, CsvLog};

    #[test]
    fn an_older_log_is_rewritten_under_the_new_header_by_column_name() {
        let old = "step,loss,eikonal_loss,alpha\n10,0.5,0.1,50\n20,0.4,,100\n";
        assert_eq!(
            under_header(old, "step,loss,eikonal_loss,sparseness_loss,alpha"),
            "step,loss,eikonal_loss,sparseness_loss,alpha\n10,0.5,0.1,,50\n20,0.4,,,100\n"
        );
        // The same header, or no text: unchanged.
        assert_eq!(under_header(old, "step,loss,eikonal_loss,alpha"), old);
        assert_eq!(under_header("", "step"), "");
        // Through the resume: the old rows moved, the next row appended under the new header.
        let path = std::env::temp_dir().join(format!("idr-csv-old-{}.csv", std::process::id()));
        std::fs::write(&path, old).unwrap();
        let mut log = CsvLog::open_after_step(&path, "step,loss,new,alpha", 0, 10).unwrap();
        log.row(&["20".into(), "0.3".into(), "0.01".into(), "100".into()])
            .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(text, "step,loss,new,alpha\n10,0.5,,50\n20,0.3,0.01,100\n");
    }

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
