//! Stability cases: geometry.

use super::Case;

/// The geometry cases.
pub fn cases() -> Vec<Case> {
    vec![]
}
