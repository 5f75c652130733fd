//! Stability cases: trace.

use super::Case;

/// The trace cases.
pub fn cases() -> Vec<Case> {
    vec![]
}
