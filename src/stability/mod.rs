//! The stiff and extreme cases behind `idr bench stability`: each [`Case`] pushes one input to
//! an extreme (a scene scale of 1e3, a grazing ray, a softplus pre-activation of 1e4, a mask
//! with one pixel, …), says what should happen, and checks it. Every case is also a test
//! (`tests/stability.rs`, at [`Budget::Quick`]); the bench runs them at [`Budget::Full`] and
//! prints the table the README publishes (case | extreme | expected | observed | pass).

pub mod data;
pub mod geometry;
pub mod harness;
pub mod network;
pub mod raster;
pub mod scenes;
pub mod scratch;
pub mod trace;
pub mod training;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// How much work a case may do: the test suite's few seconds, or the bench's published size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    Quick,
    Full,
}

impl Budget {
    /// `quick` in the test suite, `full` in the bench.
    pub fn pick<T>(self, quick: T, full: T) -> T {
        match self {
            Budget::Quick => quick,
            Budget::Full => full,
        }
    }
}

/// What a case saw, and whether that is what it expected.
#[derive(Clone, Debug)]
pub struct Observed {
    pub text: String,
    pub pass: bool,
}

impl Observed {
    pub fn new(pass: bool, text: impl Into<String>) -> Self {
        Observed {
            text: text.into(),
            pass,
        }
    }
}

/// One row of the stability table.
pub struct Case {
    /// Short identifier (also the test's name).
    pub name: &'static str,
    /// What is pushed to the extreme.
    pub extreme: &'static str,
    /// What should happen.
    pub expected: &'static str,
    pub check: fn(Budget) -> crate::Result<Observed>,
}

/// A case's outcome.
#[derive(Clone, Debug)]
pub struct Row {
    pub name: &'static str,
    pub extreme: &'static str,
    pub expected: &'static str,
    pub observed: String,
    pub pass: bool,
    pub seconds: f64,
}

impl std::fmt::Display for Row {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} [{}]: {} — expected {}; observed {} ({:.1} s)",
            self.name,
            if self.pass { "pass" } else { "FAIL" },
            self.extreme,
            self.expected,
            self.observed,
            self.seconds
        )
    }
}

/// Every case, grouped by what it exercises.
pub fn cases() -> Vec<Case> {
    [
        network::cases(),
        trace::cases(),
        raster::cases(),
        geometry::cases(),
        data::cases(),
        scenes::cases(),
        training::cases(),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// The case named `name`.
pub fn case(name: &str) -> Option<Case> {
    cases().into_iter().find(|c| c.name == name)
}

/// Runs one case: an error or a panic is a failed row carrying its message.
pub fn run_case(case: &Case, budget: Budget) -> Row {
    let start = Instant::now();
    let outcome = catch_unwind(AssertUnwindSafe(|| (case.check)(budget)));
    let (observed, pass) = match outcome {
        Ok(Ok(o)) => (o.text, o.pass),
        Ok(Err(e)) => (format!("error: {e}"), false),
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown".into());
            (format!("panic: {message}"), false)
        }
    };
    Row {
        name: case.name,
        extreme: case.extreme,
        expected: case.expected,
        observed,
        pass,
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// The table as Markdown (pipes in cells escaped).
pub fn table(rows: &[Row]) -> String {
    let cell = |s: &str| s.replace('|', "\\|").replace('\n', " ");
    let mut out = String::from(
        "| case | extreme | expected | observed | pass | s |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        out += &format!(
            "| {} | {} | {} | {} | {} | {:.1} |\n",
            r.name,
            cell(r.extreme),
            cell(r.expected),
            cell(&r.observed),
            if r.pass { "yes" } else { "**no**" },
            r.seconds
        );
    }
    let passed = rows.iter().filter(|r| r.pass).count();
    out += &format!("\n{passed} of {} cases pass.\n", rows.len());
    out
}
