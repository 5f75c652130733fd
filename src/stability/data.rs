//! Stability cases: data.

use super::Case;

/// The data cases.
pub fn cases() -> Vec<Case> {
    vec![]
}
