//! Stability cases: training.

use super::Case;

/// The training cases.
pub fn cases() -> Vec<Case> {
    vec![]
}
